"""Numerical predictor-corrector (NPC) of bank-angle control on the design's bang-bang structure.

The vertical channel of :class:`~aeroassist.guidance.bank.BankControl` in the closed loop (the
route of Lu, Cerimele, Tigges and Matz 2015, "Optimal aerocapture guidance", JGCD 38(4): for a
trimmed vehicle, constant drag, the optimal vertical lift ``u = C_L_trim cos sigma`` is
bang-bang between the plan bounds ``+-b``, ``b = (1 - margin) C_L_trim``).  The guidance does
not re-solve an optimal control problem: it keeps the design's *structure* -- which bound first
and how many switches, read from the design's ``C_L(e)`` by :func:`structure` (the report's
trimmed-drag design, :meth:`BankControl.design`: lift up, down, up) -- and solves, at every
update (``update_interval_s``, 2 s), the few numbers of that structure that make the
*predicted* exit the design's.

**Why one unknown at a time** (measured, session 5, nominal prograde and dispersed samples of
seed 7).  The predicted apogee is a cliff in the skim's numbers: from one state after the first
switch, a constant skim level of -0.5 exits at 165 km apogee, -0.3 at 3171 km (a skip); the
design's 723 km lies on the cliff's face.  The Gauss-Newton corrector of session 4 solved the
switches and later levels together for the exit speed and flight-path angle, and failed 28-38 %
of its updates on that face (flying a stale plan); half the dispersed flights skipped out.
The corrector now solves, in each phase, one number on a monotone residual, bracketed:

* *the dive* (before the first switch): the first switch energy, for the design's apogee with
  the skim held at only ``reserve * b`` (0.8: 0.36 at the defaults) -- the capture into the
  skim keeps that margin of lift, since the skim is then flown at ``-reserve * b`` *and* may
  deepen to the whole ``-C_L_trim`` (``current_trim_fraction``) when the hold is not enough;
* *the skim*: the last switch energy (the pull-up) for the apogee, a smooth knob, and one
  secant step per update of the last phase's level for the ΔV2 at that apogee;
* *the pull-up* (the last phase): its level, for the apogee.

A pass that does not exit counts as too slow, an unbound one as too fast.  An update that does
not converge returns the best *feasible* command it found (the end of the range nearest the
root -- the whole lift-up or lift-down --, or, in the dive, the side of the cliff that stays in:
a late pull-up can still fix a low apogee, nothing fixes a skip), with its
:class:`~aeroassist.solvers.result.Status` and message; the guide flies it (never the stale
plan, never an exception).  The later phases keep the plan's margin (``|u| <= b``); the
current phase may use the whole ``C_L_trim`` (documented deviation, kept from session 4:
prograde, the relative flow's dynamic pressure ``(V_rel/V)^2 ~ 0.9`` needs it).

**Predictor** (:class:`Predictor`).  The planar equations (7)-(9)
(:func:`~aeroassist.dynamics.time_domain.planar_rates`, the model written once) of the
*inertial* state with the trimmed drag, the vertical lift ``C_L_trim cos sigma`` of the truth's
rate- and acceleration-limited roll towards each phase's command (state ``(r, V, gamma, sigma,
sigma_dot)``), the dynamic pressure of the Earth-relative flow (:func:`wind_factor`) and the
density of the estimator (:class:`~aeroassist.guidance.estimation.DensityEstimator`:
``rho_model(h) exp(sum_j P_j xi^j)``, its drag modelled at the same relative speed, so ``P``
is the atmosphere's error, not the rotation's).  Integrated by a fixed-step RK4 (1 s;
CasADi-generated C, :func:`~aeroassist.solvers.fast.compile_functions`, :data:`CHUNK` steps per
call); a switch (an energy) and the exit (the top radius, climbing) are each landed on by the
RK4 step of the length that reaches it (secant).  Measured: one prediction of a whole pass
costs ~1-2 ms CPU; against DOP853 on the same equations see ``tests/test_bank.py``.  Two
measured mismatches with the truth were fixed: a roll without the acceleration limit led the
truth by ~0.5 rad 2 s into the first switch, and a constant density factor for the rotation
over-predicted the skim's dynamic pressure (both put the predicted vehicle 1.5 km lower than
the truth 30 s after the switch, where a skim is decided).

**Frames.**  The guidance sees the navigated *inertial* ``(r, V, gamma)`` (the truth converts
its Earth-relative state, :func:`~aeroassist.guidance.truth.fly`) and its own bank angle and
rate; the target is the design's inertial exit ((28) read as inertial: its apogee and ΔV2
whatever the orbit plane).  The prediction is posed in the non-rotating orbit plane; the
rotation enters through :func:`wind_factor`.  Between updates the vehicle flies the plan's
level of the phase of its measured energy.  Bank reversals (the lateral logic, :mod:`.bank`)
are not predicted; a reversal in progress is (the bank angle is given in the frame of the
command's sign).
"""

from __future__ import annotations

import math
import subprocess
import time
from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from .._cache import BoundedCache
from .._validate import in_range
from ..dynamics.time_domain import planar_rates
from ..orbits import apoapsis_radius, circularization_impulse
from ..solvers.fast import VMFunction, compile_functions
from ..solvers.result import MESSAGES, Status
from .estimation import DensityEstimator
from .laws import Guide, UpdateRecord, context

#: dΔV2/d(apogee altitude) at the report's exit (28), km/s per km (the residual's scale).
DV2_PER_APOGEE_KM = 2.7e-4
#: RK4 steps per compiled chunk of the predictor.
CHUNK = 40


@dataclass(frozen=True, slots=True)
class PredictorCorrector:
    """Options of the bank control's predictor-corrector (module docstring).

    Parameters
    ----------
    dt_s : float
        RK4 step of the predictor, s, in (0, 10].  Its error on the 573 s pass corrected from
        entry is 4.8 m/s at the default 1 s, 0.29 m/s at 0.5 s, 0.018 m/s at 0.25 s (against
        DOP853 on the same equations; the skim amplifies it, and it shrinks with the horizon).
    reserve : float
        The skim's hold as a fraction of the plan bound, in (0, 1] (module docstring): the
        first switch is solved with the skim at ``-reserve * b`` and the skim flown there,
        deepened to ``-current_trim_fraction * C_L_trim`` when the pull-up cannot bring the
        apogee down.  Measured on seed 7 prograde (samples 0-9): 0.8 exits all ten; 0.6 and
        1.0 (with the hold at ``-b``) skip some.
    current_trim_fraction : float
        The current phase's level bound as a fraction of ``C_L_trim``, in (0, 1] (default 1:
        the vehicle's whole vertical lift, ``cos sigma = +-1``; the plan's margin stays the
        later phases' reserve).  Prograde over the rotating Earth the relative flow's dynamic
        pressure is ``(V_rel/V)^2 ~ 0.9`` of the inertial design's, and the skim's lift-down at
        the plan bound ``(1 - margin) C_L_trim`` could not hold the vehicle down (the nominal
        flight skipped out at +183 km, 261 of 356 updates failed, with 0.9).
    update_interval_s : float
        Time between corrector updates, s, in (0, 60].
    max_iter, max_iter_first : int
        Predictions per update after the first one, and at the first update (from the
        design's switches), 1..200.
    tol_apogee_km : float
        Convergence tolerance of the predicted apogee altitude against the design's, km (0.1
        km is 0.03 m/s of ΔV2).
    min_time_to_go_s : float
        No update when the plan has less than this to the exit, s.
    t_max_s : float
        The prediction's time limit after the update, s.
    """

    dt_s: float = 1.0
    reserve: float = 0.8
    current_trim_fraction: float = 1.0
    update_interval_s: float = 2.0
    max_iter: int = 12
    max_iter_first: int = 40
    tol_apogee_km: float = 0.1
    min_time_to_go_s: float = 5.0
    t_max_s: float = 2000.0

    def __post_init__(self) -> None:
        in_range("npc dt", self.dt_s, 0.0, 10.0, lo_open=True, unit="s")
        in_range("npc reserve", self.reserve, 0.0, 1.0, lo_open=True)
        in_range("npc current trim fraction", self.current_trim_fraction, 0.0, 1.0,
                 lo_open=True)
        in_range("npc update interval", self.update_interval_s, 0.0, 60.0, lo_open=True,
                 unit="s")
        for name in ("max_iter", "max_iter_first"):
            v = getattr(self, name)
            if int(v) != v or not 1 <= v <= 200:
                raise ValueError(f"npc {name} = {v!r}: must be an integer in 1..200")
        for name in ("tol_apogee_km", "min_time_to_go_s", "t_max_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"npc {name} = {getattr(self, name)!r}: must be > 0")

    def describe(self) -> dict:
        """The options (stored with a Monte Carlo run)."""
        return {f: getattr(self, f) for f in self.__slots__}


def structure(design, *, min_fraction: float = 0.01):
    """The bang-bang structure of a design: the sign of each phase and the switch energies.

    A phase is a run of one sign of ``design.C_L`` lasting at least ``min_fraction`` of the
    flight time (shorter runs -- the relaxed optimum's chattering nodes -- join their
    neighbours); a switch is at the design's energy where the sign changes.

    Returns
    -------
    signs : list of float
        +1 (lift up) or -1 (lift down) of each phase, in order.
    switch_energies : list of float
        Energies e of the switches, km^2/s^2 (``len(signs) - 1`` of them, increasing).
    """
    t, cl, e = (np.asarray(a, float) for a in (design.t, design.C_L, design.e))
    s = np.where(cl >= 0.0, 1.0, -1.0)
    runs = []  # [sign, t_start, t_end, e_start]
    start = 0
    for i in range(1, s.size + 1):
        if i == s.size or s[i] != s[start]:
            runs.append([s[start], t[start], t[min(i, s.size - 1)], e[start]])
            start = i
    span = t[-1] - t[0]
    merged: list[list[float]] = []
    for run in runs:
        if merged and (run[0] == merged[-1][0] or run[2] - run[1] < min_fraction * span):
            merged[-1][2] = run[2]
        else:
            merged.append(run)
    return [float(m[0]) for m in merged], [float(m[3]) for m in merged[1:]]


def wind_factor(r, V, gamma, omega, inclination_rad):
    """``(V_rel / V)^2``: the Earth-relative flow's dynamic pressure over the inertial one's.

    The atmosphere turns with the Earth: at radius ``r`` its velocity ``omega x r`` has the
    component ``omega r cos(gamma) cos(i)`` along the inertial velocity of a vehicle in the
    plane of inclination ``i``, so ``V_rel^2 = V^2 - 2 V omega r cos(gamma) cos(i) + (omega
    r)^2 cos^2(phi)``, the last term taken at its mean over the orbit, ``cos^2(phi) = 1 -
    sin^2(i)/2`` (0.35 % of ``V^2`` at most).  Prograde at 8.7 km/s it is 0.895, and it falls
    with the speed (0.886 at 8 km/s): a constant density factor fitted to the drag measured
    early in the pass over-predicts the dynamic pressure of the skim (measured: 1.5 km of
    altitude in 30 s after the first switch).  Works on floats and CasADi expressions.
    """
    wr = omega * r
    ci = math.cos(inclination_rad)
    c2 = 1.0 - 0.5 * math.sin(inclination_rad) ** 2
    cg = ca.cos(gamma) if isinstance(gamma, (ca.SX, ca.MX)) else np.cos(gamma)
    return 1.0 - 2.0 * wr * cg * ci / V + wr * wr * c2 / (V * V)


class Predictor:
    """The compiled planar predictor of one plan problem (module docstring).

    The state is ``x = (r, V, gamma, sigma, sigma_dot)``: the inertial (7)-(9) and the bank
    angle and rate in the frame of the command's sign (the command is a magnitude; a reversal
    in progress starts from the other side).  The vehicle flies ``C_L_trim`` at ``sigma``
    (vertical lift ``C_L_trim cos sigma``, drag ``C_D_trim``, the dynamic pressure of
    :func:`wind_factor`), and ``sigma`` rolls towards the command ``arccos(u / C_L_trim)`` of
    the phase's vertical lift ``u`` by the truth's loop
    (:meth:`~aeroassist.guidance.bank.BankControl.bank_acceleration`: rate and acceleration
    limits, time constant ``tau_s``).  ``step(x, h, u, P)`` is one RK4 step of length ``h``
    (s) with density parameters ``P``; ``chunk`` is :data:`CHUNK` of them, returning every
    state (5, CHUNK).
    """

    def __init__(self, problem, bank, terms: int, h_ref: float = 110.0,
                 h_scale: float = 15.0) -> None:
        self.problem = problem
        self.mu = problem.earth.mu_km3_s2
        self.rE = problem.earth.radius_km
        self.r_top = problem.top_radius_km
        self.terms = int(terms)
        C_L_trim = bank.C_L_trim
        C_D_trim = problem.vehicle.drag_coefficient(C_L_trim)
        self.C_L_trim, self.C_D_trim = C_L_trim, C_D_trim
        veh = SimpleNamespace(drag_coefficient=lambda C_L: C_D_trim + 0.0 * C_L,
                              S_bar_km2_kg=problem.vehicle.S_bar_km2_kg)
        stand_in = SimpleNamespace(earth=problem.earth, atmosphere=problem.atmosphere,
                                   vehicle=veh, heating=problem.heating)
        #: the Earth's rotation as the orbit plane sees it (:func:`wind_factor`)
        self.omega = float(problem.earth.rotation_rad_s)
        self.inclination_rad = float(problem.orbits.inclination_rad)
        rate_max = math.radians(bank.max_rate_deg_s)
        acc_max = math.radians(bank.max_accel_deg_s2)
        tau = bank.tau_s
        x = ca.SX.sym("x", 5)
        h, u = ca.SX.sym("h"), ca.SX.sym("u")
        P = ca.SX.sym("P", self.terms)
        sigma_cmd = ca.acos(ca.fmin(ca.fmax(u / C_L_trim, -1.0), 1.0))

        def rates(z):
            xi = (z[0] - self.rE - h_ref) / h_scale
            log_k = P[0]
            for j in range(1, self.terms):
                log_k = log_k + P[j] * xi**j
            lift = C_L_trim * ca.cos(z[3])
            w = wind_factor(z[0], z[1], z[2], self.omega, self.inclination_rad)
            flight = planar_rates(stand_in, z[0], z[1], z[2], lift, ca.exp(log_k) * w)
            # the roll: the truth's rate- and acceleration-limited loop
            # (BankControl.bank_acceleration), the short way round.  Measured: a model
            # without the acceleration limit (rolling at the full rate at once) led the truth
            # by ~0.5 rad two seconds into the first switch and predicted a capture into the
            # skim that the truth, 1.5 km higher 30 s later, missed (nominal prograde)
            d = sigma_cmd - z[3]
            err = ca.atan2(ca.sin(d), ca.cos(d))
            a = ca.fabs(err)
            rate_cmd = ca.sign(err) * ca.fmin(rate_max, ca.fmin(ca.sqrt(2.0 * acc_max * a),
                                                                a / tau))
            acc = ca.fmin(ca.fmax((rate_cmd - z[4]) / tau, -acc_max), acc_max)
            return ca.vertcat(*flight, z[4], acc)

        def rk4(z):
            k1 = rates(z)
            k2 = rates(z + 0.5 * h * k1)
            k3 = rates(z + 0.5 * h * k2)
            k4 = rates(z + h * k3)
            return z + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

        step = ca.Function("npc_step", [x, h, u, P], [rk4(x)])
        z, cols = x, []
        for _ in range(CHUNK):
            z = step(z, h, u, P)
            cols.append(z)
        chunk = ca.Function("npc_chunk", [x, h, u, P], [ca.horzcat(*cols)])
        chunk = chunk.expand()
        #: the right-hand side (for an independent integration, the tests)
        self.rates = ca.Function("npc_rates", [x, u, P], [rates(x)])
        try:
            self.step, self.chunk = compile_functions((step, chunk), "npc")
            self.backend = "compiled C"
        except (OSError, RuntimeError, AttributeError, subprocess.CalledProcessError):
            self.step, self.chunk = VMFunction(step), VMFunction(chunk)
            self.backend = "virtual machine"
        self.evaluations = 0

    def energy(self, x) -> np.ndarray:
        """e = mu/r - V^2/2 (eqs. 16, 18) of states x (3, ...)."""
        return self.mu / x[0] - 0.5 * x[1] * x[1]

    def _land(self, xa, h_full, u, P, g):
        """The RK4 step from ``xa`` of the length in (0, h_full] where ``g(x) = 0`` (secant)."""
        ha, fa = 0.0, g(xa)
        hb = h_full
        xb = np.asarray(self.step(xa, hb, u, P)[0]).ravel()
        fb = g(xb)
        for _ in range(40):
            if abs(fb) < 1e-12 or fb == fa:
                break
            hc = min(max(hb - fb * (hb - ha) / (fb - fa), 0.0), h_full)
            xc = np.asarray(self.step(xa, hc, u, P)[0]).ravel()
            ha, fa, hb, fb, xb = hb, fb, hc, g(xc), xc
        return hb, xb

    def predict(self, t0, x0, levels, switches, P, *, dt, t_max, floor_km=50.0):
        """The predicted exit from the inertial ``x0 = (r, V, gamma)`` at time ``t0``.

        ``levels`` (n+1) are the vertical lifts of the phases, ``switches`` (n) the energies
        (km^2/s^2) where they switch (those at or below the current energy are passed).  RK4
        steps of ``dt``; a switch and the exit are landed on by a step of the right length.

        Returns
        -------
        dict or None
            ``t`` (s), ``r, V, gamma`` at the exit, ``apogee_km`` (altitude), ``delta_v2``;
            None when the predicted vehicle does not exit (below ``floor_km`` or by ``t_max``).
        """
        self.evaluations += 1
        x = np.asarray(x0, float).copy()
        t = float(t0)
        P = np.asarray(P, float)
        r_floor = self.rE + floor_km
        r_top = self.r_top
        e_now = float(self.energy(x))
        j = sum(1 for e in switches if e <= e_now)
        below = x[0] < r_top
        n_chunks = math.ceil(t_max / (dt * CHUNK))
        for _ in range(n_chunks):
            u = levels[j]
            X = np.asarray(self.chunk(x, dt, u, P)[0])
            if not np.all(np.isfinite(X)):
                return None
            r = X[0]
            # first sample past the next switch energy, and first crossing of the top climbing
            i_sw = CHUNK
            if j < len(switches):
                hit = np.nonzero(self.energy(X) >= switches[j])[0]
                if hit.size:
                    i_sw = int(hit[0])
            prev_r = np.concatenate([[x[0]], r[:-1]])
            was_below = np.maximum.accumulate(np.concatenate([[below], r[:-1] < r_top]))
            out = np.nonzero((r >= r_top) & ((prev_r < r_top) | was_below))[0]
            i_ex = int(out[0]) if out.size else CHUNK
            if i_ex < CHUNK and i_ex <= i_sw:
                xa = x if i_ex == 0 else X[:, i_ex - 1]
                hc, xe = self._land(xa, dt, u, P, lambda z: z[0] - r_top)
                return self._exit(t + i_ex * dt + hc, xe)
            if i_sw < CHUNK:
                xa = x if i_sw == 0 else X[:, i_sw - 1]
                e_s = switches[j]
                hc, x = self._land(xa, dt, u, P, lambda z, e_s=e_s: self.energy(z) - e_s)
                if x[0] < r_floor:
                    return None
                below = below or bool(np.any(r[:i_sw] < r_top)) or x[0] < r_top
                t += i_sw * dt + hc
                j += 1
                continue
            if r.min() < r_floor:
                return None
            below = below or bool(np.any(r < r_top))
            x = X[:, -1].copy()
            t += CHUNK * dt
        return None

    def _exit(self, t, x):
        r, V, g = (float(v) for v in x[:3])
        try:
            ra = apoapsis_radius(self.mu, r, V, g)
            dv2 = circularization_impulse(self.mu, r, V, g)
        except ValueError:  # not a bound orbit
            ra = dv2 = math.inf
        return {"t": t, "r": r, "V": V, "gamma": g, "apogee_km": ra - self.rE,
                "delta_v2": dv2}


_PREDICTORS = BoundedCache()


def predictor(problem, bank, terms: int) -> Predictor:
    """The cached :class:`Predictor` of (plan problem, bank control, density terms)."""
    key = (problem, bank.C_L_trim, bank.max_rate_deg_s, bank.max_accel_deg_s2, bank.tau_s,
           int(terms))
    return _PREDICTORS.get(key, lambda: Predictor(problem, bank, terms))


@dataclass(frozen=True, slots=True)
class Correction:
    """One corrector solve: the new ``switches`` and ``levels``, ``status``
    (:class:`~aeroassist.solvers.result.Status`), ``message``, ``nit`` (iterations),
    ``residual`` (the predicted apogee error over its tolerance), ``evaluations`` (predictions),
    the predicted ``exit`` (dict of :meth:`Predictor.predict`, or None), the ``unknown`` solved
    (``"s"`` the first switch energy, ``"u"`` the current level), its ``value`` and the
    residual's ``slope`` in it (the next update's first secant step)."""

    switches: tuple[float, ...]
    levels: tuple[float, ...]
    status: Status
    message: str
    nit: int
    residual: float
    evaluations: int
    exit: dict | None
    unknown: str = ""
    value: float = math.nan
    slope: float | None = None

    @property
    def converged(self) -> bool:
        """True when the predicted exit meets the tolerances."""
        return self.status == Status.SUCCESS


def _root(h, x, lo, hi, slope, tol, iters, prefer_low=False):
    """A root of the increasing ``h`` in ``[lo, hi]`` from ``x`` (the corrector's 1-D solve).

    ``h(v)`` returns ``(value, payload)``; ``-inf`` and ``+inf`` are allowed (a pass that does
    not exit, an unbound one).  The root is bracketed on the side the sign at ``x`` names
    (secant steps of ``slope``, else a difference over 2 % of the range, overshooting by half so
    they bracket), then found by the Illinois method (bisection when an end is infinite).

    Returns
    -------
    tuple
        ``(v, h(v), payload, status, predictions, slope)``: status SUCCESS (``|h| < tol``),
        INFEASIBLE (no sign change in range: ``v`` is the end nearest the root) or
        MAX_ITERATIONS (``v`` is the bracket's better end; with ``prefer_low`` its low end,
        where ``h < 0``: across a cliff -- the skip-out's -- the side from which the target
        can still be reached).
    """
    f, ex = h(x)
    nit = 1
    best = (x, f, ex)
    if abs(f) < tol:
        return x, f, ex, Status.SUCCESS, nit, slope
    a = b = None  # (v, f, payload) with f < 0 and f > 0
    if f < 0:
        a = best
    else:
        b = best
    width = hi - lo
    s = slope if slope is not None and slope > 0 and math.isfinite(slope) else None
    step = None
    last = best
    while a is None or b is None:
        end = lo if a is None else hi
        if last[0] == end or nit >= iters:
            break
        if s is not None and math.isfinite(last[1]):
            trial = last[0] - 1.5 * last[1] / s
        else:
            trial = last[0] + 0.02 * width * (-1.0 if a is None else 1.0)
        if step is not None and abs(trial - last[0]) < abs(2.0 * step):
            trial = last[0] + 2.0 * step
        trial = min(max(trial, lo), hi)
        step = trial - last[0]
        ft, ext = h(trial)
        nit += 1
        if math.isfinite(ft) and math.isfinite(last[1]) and (ft - last[1]) / step > 0:
            s = (ft - last[1]) / step
        last = (trial, ft, ext)
        if abs(ft) < tol:
            return trial, ft, ext, Status.SUCCESS, nit, s
        if ft < 0:
            a = last
        else:
            b = last
    if a is None or b is None:
        if (a is None and last[0] != lo) or (b is None and last[0] != hi):
            return last[0], last[1], last[2], Status.MAX_ITERATIONS, nit, s
        return last[0], last[1], last[2], Status.INFEASIBLE, nit, s
    side = 0
    while nit < iters:
        (va, fa, _), (vb, fb, _) = a, b
        if math.isfinite(fa) and math.isfinite(fb):
            v = vb - fb * (vb - va) / (fb - fa)
            if not va < v < vb:
                v = 0.5 * (va + vb)
        else:
            v = 0.5 * (va + vb)
        fv, exv = h(v)
        nit += 1
        if math.isfinite(fa) and math.isfinite(fb):
            s = (fb - fa) / (vb - va)
        if abs(fv) < tol:
            return v, fv, exv, Status.SUCCESS, nit, s
        if fv < 0:
            a = (v, fv, exv)
            if side == -1 and math.isfinite(b[1]):
                b = (b[0], 0.5 * b[1], b[2])
            side = -1
        else:
            b = (v, fv, exv)
            if side == 1 and math.isfinite(a[1]):
                a = (a[0], 0.5 * a[1], a[2])
            side = 1
        if b[0] - a[0] < 1e-9 * width:
            break
    v, fv, exv = a if prefer_low or abs(a[1]) < abs(b[1]) else b
    return v, fv, exv, Status.MAX_ITERATIONS, nit, s


def correct(pred: Predictor, opts: PredictorCorrector, t0, x0, levels, switches, P, *,
            bound: float, target: tuple[float, float, float],
            max_iter: int | None = None, current_bound: float | None = None,
            slope: float | None = None) -> Correction:
    """Solve the one unknown of the current phase (module docstring) at ``(t0, x0)``.

    Before the last switch the unknown is the last switch energy (the final pull-up), in
    ``[max(e0, previous switch), e2]``, the earlier switches held and each later lift-down
    phase held at the plan bound ``-bound`` (its job is to hold the vehicle in the skim; the
    exit energy is the pull-up's).  In the last phase the unknown is its level, in
    ``[-current_bound, current_bound]``.  The residual is the predicted apogee altitude minus
    the design's (a pass that does not exit counts as too slow, an unbound one as too fast); it
    decreases with the pull-up energy and increases with the level.  When even the latest
    pull-up is too fast (the skim's hold at ``-bound`` is not enough) the current lift-down
    phase flies ``-current_bound`` and the pull-up is solved again.  No root in range: the end
    nearest it is returned, a feasible command, with :attr:`Status.INFEASIBLE`.

    Parameters
    ----------
    pred : Predictor
    opts : PredictorCorrector
    t0 : float
        Time of the update, s.
    x0 : tuple of float
        The navigated inertial ``(r, V, gamma)`` and the bank angle (the predictor's state).
    levels, switches : sequence of float
        The plan to start from: phase levels (n+1) and switch energies (n).
    P : array
        Density parameters of the estimator.
    bound : float
        The plan's bound on the levels.
    target : tuple of float
        ``(V2, gamma2, apogee altitude)`` of the design's inertial exit.
    max_iter : int, optional
        Predictions (default ``opts.max_iter``).
    current_bound : float, optional
        The bound on the current phase's level (default ``bound``).
    slope : float, optional
        The residual's slope in the unknown at the previous update (the first secant step).

    Returns
    -------
    Correction
    """
    levels = list(map(float, levels))
    switches = list(map(float, switches))
    cur = bound if current_bound is None else float(current_bound)
    n = len(switches)
    e0 = float(pred.energy(np.asarray(x0, float)))
    k = sum(1 for e in switches if e <= e0)
    ev0 = pred.evaluations
    ra2 = float(target[2])
    dv22 = circularization_impulse(pred.mu, pred.r_top, target[0], target[1])
    tol = opts.tol_apogee_km
    iters = opts.max_iter if max_iter is None else max_iter
    e2 = pred.mu / pred.r_top - 0.5 * target[0] ** 2
    # the later lift-down phases hold the skim at the plan bound
    for j in range(max(k, 1), n):
        if levels[j] < 0.0:
            levels[j] = -opts.reserve * bound

    def apogee_error(lv, sw):
        ex = pred.predict(t0, x0, lv, sw, P, dt=opts.dt_s, t_max=opts.t_max_s)
        if ex is None:  # no exit: too much drag, too slow
            return -math.inf, ex
        return ex["apogee_km"] - ra2, ex  # +inf when unbound: too fast

    if k == 0 and n >= 2:  # the dive: the first switch (into the skim), increasing
        kind = "s"

        # the switch is solved with the skim held at only reserve * bound and flown at the
        # bound: the capture into the skim has that margin of lift (the apogee is then the
        # pull-up's to meet, a smooth knob; the switch is on the skip-out's cliff)
        weak = [(-opts.reserve * bound if (j >= 1 and u < 0.0) else u)
                for j, u in enumerate(levels)]

        def h(v):
            sw = list(switches)
            sw[0] = v
            return apogee_error(weak, sw)

        # across the skip-out's cliff keep the side that stays in (a later pull-up can still
        # correct a low apogee; nothing corrects a skip)
        v, f, ex, status, nit, s_out = _root(h, min(max(switches[0], e0), switches[1]), e0,
                                             switches[1], slope, tol, iters, prefer_low=True)
        switches[0] = value = v
    elif k < n:  # the skim: the pull-up energy for the apogee, its level for the ΔV2
        kind = "s"
        lo_e = max(e0, switches[n - 2] if n >= 2 else e0)
        hi_e = max(e2, lo_e)
        s_slope, u_slope = slope if isinstance(slope, tuple) else (None, None)
        budget = [iters]

        def pull_up(u, lv0):
            """The pull-up energy meeting the apogee with the last level ``u``, the skim's
            hold raised to the whole lift-down when it is not enough."""
            lv = list(lv0)
            lv[knob] = u
            total = 0
            while True:
                def h(v, lv=tuple(lv)):
                    sw = list(switches)
                    sw[n - 1] = -v
                    return apogee_error(list(lv), sw)

                v, f, ex, status, nit, s_out = _root(
                    h, -min(max(switches[n - 1], lo_e), hi_e), -hi_e, -lo_e, s_slope, tol,
                    max(budget[0] - total, 1))
                total += nit
                if (status == Status.INFEASIBLE and f > 0 and k >= 1 and lv[k] < 0.0
                        and lv[k] > -cur + 1e-12 and total < budget[0]):
                    lv[k] = -cur  # the hold is not enough: the whole lift-down
                    continue
                break
            budget[0] -= total
            return -v, lv, f, ex, status, total, s_out

        def dv2_of(ex):
            if ex is None or not math.isfinite(ex["delta_v2"]):
                return math.inf
            return (ex["delta_v2"] - dv22) / DV2_PER_APOGEE_KM

        knob = n
        u0 = levels[n]
        sv, lv, f, ex, status, nit, s_new = pull_up(u0, levels)
        g0 = dv2_of(ex)
        best = (abs(g0) if status == Status.SUCCESS else math.inf, sv, lv, f, ex, status)
        u_new = u_slope
        sign = 1.0 if u0 >= 0.0 else -1.0
        u_lo, u_hi = (-bound, cur) if sign > 0 else (-cur, bound)
        if status == Status.SUCCESS and abs(g0) > tol and math.isfinite(g0) and budget[0] > 2:
            # one secant step of the last level on the ΔV2 (at the matched apogee); the
            # closed loop repeats it every update
            ds = u_slope if u_slope is not None and u_slope != 0.0 else None
            if ds is None:
                u1 = u0 + (0.02 if u0 < u_hi - 0.02 else -0.02)
            else:
                u1 = u0 - g0 / ds
            u1 = min(max(u1, u_lo), u_hi)
            if u1 != u0:
                sv1, lv1, f1, ex1, st1, nit1, s1 = pull_up(u1, levels)
                nit += nit1
                g1 = dv2_of(ex1)
                if st1 == Status.SUCCESS and math.isfinite(g1):
                    if g1 != g0:
                        u_new = (g1 - g0) / (u1 - u0)
                    if abs(g1) < best[0]:
                        best = (abs(g1), sv1, lv1, f1, ex1, st1)
                        s_new = s1
        _, sv, lv, f, ex, status = best
        levels = lv
        switches[n - 1] = sv
        value = sv
        s_out = (s_new, u_new)
    else:  # the last phase: its level for the apogee
        kind = "u"

        def h(v):
            lv = list(levels)
            lv[k] = v
            return apogee_error(lv, switches)

        v, f, ex, status, nit, s_out = _root(h, min(max(levels[k], -cur), cur), -cur, cur,
                                             slope if not isinstance(slope, tuple) else None,
                                             tol, iters)
        levels[k] = v
        value = v
    if status == Status.SUCCESS:
        msg = "converged: the predicted apogee meets the tolerance"
    else:
        what = "pull-up energy" if kind == "s" else "level"
        msg = (MESSAGES[status] + f" (predictor-corrector, {nit} predictions, the {what} "
               f"{value:.4g} misses the design's apogee by {f:.4g} km: flying it)")
    return Correction(tuple(switches), tuple(levels), status, msg, nit, abs(f) / tol,
                      pred.evaluations - ev0, ex, kind, float(value), s_out)


class BankPredictorCorrectorGuide(Guide):
    """The closed-loop guide of bank control: the predictor-corrector (module docstring).

    Parameters
    ----------
    design : GuidanceDesign
        The bank design (:meth:`~aeroassist.guidance.bank.BankControl.design`).
    law : ClosedLoop
        Its density estimator's options (``density_terms``, ``density_prior``).
    bank : BankControl
    """

    def __init__(self, design, law, bank) -> None:
        super().__init__(context(design, law))
        problem = design.problem
        self.opts = opts = bank.corrector
        self.bank = bank
        self.update_interval_s = opts.update_interval_s
        self.bound = bank.plan_bound
        signs, self.design_switches = structure(design)
        self.signs = signs
        # the first phase at the bound; the later ones at reserve * bound (their levels become
        # the corrector's unknowns once the switches before them are passed)
        levels = [s * self.bound for s in signs]
        self.levels = tuple(levels)
        self.switches = tuple(self.design_switches)
        self.pred = predictor(problem, bank, law.density_terms)
        self._est = DensityEstimator(problem, terms=law.density_terms, h_ref=110.0,
                                     h_scale=15.0, prior=law.density_prior)
        mu = problem.earth.mu_km3_s2
        self.target = (problem.exit.speed_km_s, problem.exit.gamma_rad,
                       apoapsis_radius(mu, problem.top_radius_km, problem.exit.speed_km_s,
                                       problem.exit.gamma_rad) - problem.earth.radius_km)
        self.t_exit = float(design.t[-1])
        self.last: Correction | None = None
        self._guess = (self.levels, self.switches)
        self._slopes: dict[int, float] = {}
        #: (sigma, sigma_dot) of the vehicle at the update times the sign of the current
        #: command (the reversal logic's), rad, rad/s: set by the truth (the guidance knows its
        #: own attitude); None at entry
        self.bank_state: tuple[float, float] | None = None

    def measure(self, t, r, V, C_L, drag_accel):
        """Drag measurements for the density estimator, modelled at the Earth-relative speed
        of :func:`wind_factor` (the predictor applies the same factor), so the estimated
        factor is the atmosphere's, not the rotation's."""
        gamma = 0.0  # the skim's; cos(gamma) > 0.99 where the drag is measured
        w = wind_factor(np.asarray(r, float), np.asarray(V, float), gamma, self.pred.omega,
                        self.pred.inclination_rad)
        self._est.add(t, r, np.asarray(V, float) * np.sqrt(w), C_L, drag_accel)

    def _update(self, t, r, V, gamma) -> None:
        if self.t_exit - t < self.opts.min_time_to_go_s:
            return
        started = time.perf_counter()
        P = self._est.params(t)
        first = not self.records
        lv, sw = self._guess
        if self.bank_state is None:  # entering: at the commanded angle, not rolling
            sigma, rate = math.acos(self.control(t, (r, V, gamma)) / self.bank.C_L_trim), 0.0
        else:
            # in the frame of the current command's sign (the predictor's angle is the
            # magnitude it commands; a reversal in progress starts on the other side)
            sigma, rate = self.bank_state
            sigma = (sigma + math.pi) % (2.0 * math.pi) - math.pi
        x0 = (r, V, gamma, sigma, rate)
        c = correct(self.pred, self.opts, t, x0, lv, sw, P, bound=self.bound,
                    target=self.target,
                    current_bound=self.opts.current_trim_fraction * self.bank.C_L_trim,
                    max_iter=self.opts.max_iter_first if first else self.opts.max_iter,
                    slope=self._slopes.get(self._phase_key(c_e := self.energy(r, V))))
        h = r - self.ctx.rE
        self.records.append(UpdateRecord(
            t=float(t), e=c_e, altitude_km=float(h),
            params=tuple(float(x) for x in P), density_factor=float(self._est.factor(P, h)),
            converged=c.converged, status=int(c.status), message=c.message, nit=c.nit,
            residual=c.residual, exit_mode="predictor-corrector", steps=c.evaluations,
            kept_last_plan=False, time_s=time.perf_counter() - started))
        # converged or not, the corrector's plan is flown: a failed solve returns the best
        # feasible command it found (the bound nearest the root, or the bracket's better end),
        # never worse than the stale plan, whose prediction it started from
        self.switches, self.levels, self.last = c.switches, c.levels, c
        if c.exit is not None:
            self.t_exit = float(c.exit["t"])
        self._guess = (c.levels, c.switches)
        if c.slope is not None:
            self._slopes[self._phase_key(c_e)] = c.slope

    def _phase_key(self, e: float) -> int:
        """The phase of energy e in the current plan (the slopes' key)."""
        return sum(1 for s in self.switches if e >= s)

    def start(self, t, r, V, gamma):
        """The first correction, at entry."""
        self._update(t, r, V, gamma)

    def update(self, t, r, V, gamma):
        """A correction from the current navigated inertial state."""
        self._update(t, r, V, gamma)

    def control(self, t, x):
        """The plan's vertical lift at the navigated inertial state ``x = (r, V, gamma)``:
        the level of the phase of its energy."""
        e = self._mu / x[0] - 0.5 * x[1] * x[1]
        j = 0
        for s in self.switches:
            if e >= s:
                j += 1
        return self.levels[j]
