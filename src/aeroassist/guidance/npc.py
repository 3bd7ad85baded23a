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

**Unknowns.**  The energies of the switches ahead and the levels of the phases after the first
that are not passed (the first phase flies the bound of the design).  The current phase's level
may use the vehicle's whole ``C_L_trim`` (``current_trim_fraction``, 1: ``cos sigma = +-1``); a
later phase's level is kept within ``reserve * b`` (0.8), so it still has authority both ways
when it becomes current (at the bound it could correct one way only: the design's skim is at
``-b``, and a vehicle that drifts up there cannot be pushed down).  Measured: with the current
phase held at ``b`` too, the prograde nominal flight over the rotating Earth skipped out (the
relative flow's dynamic pressure is ``(V_rel/V)^2 ~ 0.9`` of the inertial design's, and the
skim's ``-b`` could not hold the vehicle down: +183 km apogee, 261 of 356 updates failed); with
``C_L_trim`` it exits at -0.22 km, +0.22 m/s, 2 of 398 updates failed.
With two or more unknowns the targets are the design's exit speed and flight-path angle; in the
last phase (one level) the least squares of its apogee and ΔV2 errors (scaled by
``tol_apogee_km`` and ``tol_delta_v2_km_s``).  Every planned later phase stays within
``|u| <= reserve * b`` and the design within ``b``: the margin is the plan's reserve.

**Predictor** (:class:`Predictor`).  The planar equations (7)-(9)
(:func:`~aeroassist.dynamics.time_domain.planar_rates`, the model written once) of the
*inertial* state with the trimmed drag, the vertical lift ``C_L_trim cos sigma`` of a modelled
roll towards each phase's command, and the density of the estimator (the lift closed loop's
:class:`~aeroassist.guidance.estimation.DensityEstimator`: ``rho_model(h) exp(sum_j P_j
xi^j)``), from the navigated inertial ``(r, V, gamma)`` and the bank angle at the update.
Integrated by a fixed-step RK4 (1 s; CasADi-generated C, :func:`~aeroassist.solvers.fast.
compile_functions`, :data:`CHUNK` steps per call); a switch (an energy) and the exit (the top
radius, climbing) are each landed on by the RK4 step of the length that reaches it (secant), so
the predicted exit is a smooth function of the unknowns.  Measured: one prediction of a whole
pass costs ~1-2 ms CPU and agrees with DOP853 (rtol 1e-11) on the same equations to 0.02 m/s
and 1.4e-6 rad (``tests/test_bank.py``).

**Corrector** (:func:`correct`).  Gauss-Newton with forward-difference Jacobians: the
minimum-norm step in scaled unknowns (switches per 0.1 km^2/s^2, levels per 0.05), unknowns at a
bound that the step pushes out held there, backtracking on the error, a Levenberg-Marquardt step
when that fails; when Newton fails from the plan, a bisection of the current level (or, in the
first phase, the next switch) on the sign of the predicted speed error (a pass that does not
exit counts as too slow) restarts it.  Converged when every scaled error is below 1
(``tol_V_km_s``, ``tol_gamma_rad``), or in the last phase at the least-squares optimum.  A
corrector that does not converge returns a failed :class:`Correction` with its
:class:`~aeroassist.solvers.result.Status` (one table, ``solvers/result.py``) and message; the
guide records it and flies on the last good plan -- never an exception.

**Frames.**  The guidance sees the navigated *inertial* ``(r, V, gamma)`` (the truth converts
its Earth-relative state, :func:`~aeroassist.guidance.truth.fly`) and its own bank angle; the
target is the design's inertial exit ((28) read as inertial: its apogee and ΔV2 whatever the
orbit plane).  The prediction is posed in the non-rotating orbit plane, where the rotation's
terms vanish; the Earth-relative flow's different dynamic pressure is in the measured drag and
so in the estimated density factor (as in the lift closed loop, :mod:`.laws`).  Between updates
the vehicle flies the plan's level of the phase of its measured energy.  Bank reversals (the
lateral logic, :mod:`.bank`) are not predicted; a reversal in progress is (the bank angle is
given in the frame of the command's sign).
"""

from __future__ import annotations

import math
import subprocess
import time
from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from .._validate import in_range
from ..dynamics.time_domain import planar_rates
from ..orbits import apoapsis_radius, circularization_impulse
from ..solvers.fast import VMFunction, compile_functions
from ..solvers.result import MESSAGES, Status
from .estimation import DensityEstimator
from .laws import Guide, UpdateRecord, context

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
        The last phase's nominal level as a fraction of the plan bound, in (0, 1].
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
        Corrector iterations per update and at the first update (from the design's switches),
        1..200.
    tol_V_km_s, tol_gamma_rad : float
        Convergence tolerances of the predicted exit speed and flight-path angle.
    tol_apogee_km, tol_delta_v2_km_s : float
        Scales of the last phase's apogee and ΔV2 errors (its least squares).
    min_time_to_go_s : float
        No update when the plan has less than this to the exit, s.
    t_max_s : float
        The prediction's time limit after the update, s.
    """

    dt_s: float = 1.0
    reserve: float = 0.8
    current_trim_fraction: float = 1.0
    update_interval_s: float = 2.0
    max_iter: int = 15
    max_iter_first: int = 60
    tol_V_km_s: float = 1e-5
    tol_gamma_rad: float = 1e-6
    tol_apogee_km: float = 0.02
    tol_delta_v2_km_s: float = 1e-5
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
        for name in ("tol_V_km_s", "tol_gamma_rad", "tol_apogee_km", "tol_delta_v2_km_s",
                     "min_time_to_go_s",
                     "t_max_s"):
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


class Predictor:
    """The compiled planar predictor of one plan problem (module docstring).

    The state is ``x = (r, V, gamma, sigma)``: the inertial (7)-(9) and the bank angle in the
    frame of the command's sign (the command is a magnitude; a reversal in progress starts from
    the other side).  The vehicle flies ``C_L_trim`` at ``sigma`` (vertical lift ``C_L_trim cos
    sigma``, drag ``C_D_trim``), and ``sigma`` rolls towards the command ``arccos(u /
    C_L_trim)`` of the phase's vertical lift ``u`` at ``rate_max tanh(err / (rate_max
    tau_p))`` (a smooth model of the truth's rate- and acceleration-limited loop, so a switch
    costs about the time the roll takes).  ``step(x, h, u, P)`` is one RK4 step of length ``h``
    (s) with density parameters ``P``; ``chunk`` is :data:`CHUNK` of them, returning every
    state (4, CHUNK).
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
        rate_max = math.radians(bank.max_rate_deg_s)
        # the model's time constant: 1 s puts a 128 deg switch (+-0.45 at trim 0.5) within 1 deg
        # of its command in 8.7 s, the truth's loop (20 deg/s, 5 deg/s^2) in 9.0 s (measured)
        tau_p = 1.0
        self.tau_p = tau_p
        x = ca.SX.sym("x", 4)
        h, u = ca.SX.sym("h"), ca.SX.sym("u")
        P = ca.SX.sym("P", self.terms)
        sigma_cmd = ca.acos(ca.fmin(ca.fmax(u / C_L_trim, -1.0), 1.0))

        def rates(z):
            xi = (z[0] - self.rE - h_ref) / h_scale
            log_k = P[0]
            for j in range(1, self.terms):
                log_k = log_k + P[j] * xi**j
            lift = C_L_trim * ca.cos(z[3])
            flight = planar_rates(stand_in, z[0], z[1], z[2], lift, ca.exp(log_k))
            # the roll: rate-limited and smooth (not the truth's stiff 0.5 s loop, which a
            # 1 s RK4 step cannot follow and whose kinks would spoil the corrector's
            # differences): sigma_dot = rate_max tanh(err / (rate_max tau_p)), the short way
            d = sigma_cmd - z[3]
            err = ca.atan2(ca.sin(d), ca.cos(d))
            return ca.vertcat(*flight, rate_max * ca.tanh(err / (rate_max * tau_p)))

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


_PREDICTORS: dict = {}


def predictor(problem, bank, terms: int) -> Predictor:
    """The cached :class:`Predictor` of (plan problem, bank control, density terms)."""
    key = (problem, bank.C_L_trim, bank.max_rate_deg_s, bank.max_accel_deg_s2, bank.tau_s,
           int(terms))
    p = _PREDICTORS.get(key)
    if p is None:
        if len(_PREDICTORS) > 8:
            _PREDICTORS.clear()
        p = _PREDICTORS[key] = Predictor(problem, bank, terms)
    return p


@dataclass(frozen=True, slots=True)
class Correction:
    """One corrector solve: the new ``switches`` and ``levels``, ``status``
    (:class:`~aeroassist.solvers.result.Status`), ``message``, ``nit`` (iterations),
    ``residual`` (largest scaled exit error), ``evaluations`` (predictions) and the predicted
    ``exit`` (dict of :meth:`Predictor.predict`, or None)."""

    switches: tuple[float, ...]
    levels: tuple[float, ...]
    status: Status
    message: str
    nit: int
    residual: float
    evaluations: int
    exit: dict | None

    @property
    def converged(self) -> bool:
        """True when the predicted exit meets the tolerances."""
        return self.status == Status.SUCCESS


def correct(pred: Predictor, opts: PredictorCorrector, t0, x0, levels, switches, P, *,
            bound: float, target: tuple[float, float, float],
            max_iter: int | None = None, current_bound: float | None = None) -> Correction:
    """Solve the unknowns of the structure (module docstring) at ``(t0, x0)``.

    The unknowns are every switch energy ahead and the level of every phase after the first
    that is not passed (``levels[0]``, the first phase's bound, is fixed).  With two or more
    the targets are the exit ``(V2, gamma2)``, with one the apogee; the step is the
    minimum-norm Gauss-Newton step in scaled unknowns (unknowns at a bound that the step pushes
    out are held there), with backtracking and a Levenberg-Marquardt fallback.

    Parameters
    ----------
    pred : Predictor
    opts : PredictorCorrector
    t0 : float
        Time of the update, s.
    x0 : tuple of float
        The navigated inertial ``(r, V, gamma)``.
    levels, switches : sequence of float
        The plan to start from: phase levels (n+1) and switch energies (n).
    P : array
        Density parameters of the estimator.
    bound : float
        The plan's bound on the levels.
    target : tuple of float
        ``(V2, gamma2, apogee altitude)`` of the design's inertial exit.
    max_iter : int, optional
        Iterations (default ``opts.max_iter``).
    current_bound : float, optional
        The bound on the current phase's level (default ``bound``).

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
    V2, g2, ra2 = target
    e2 = pred.mu / pred.r_top - 0.5 * V2 * V2  # the exit energy of the target
    dv22 = circularization_impulse(pred.mu, pred.r_top, V2, g2)
    # the unknowns: ("s", j) the switch energy j, ("u", j) the level of phase j
    unknowns = [("s", j) for j in range(k, n)] + [("u", j) for j in range(max(k, 1), n + 1)]
    scale = np.array([0.1 if kind == "s" else 0.05 for kind, _ in unknowns])
    fd = 1e-6
    two = len(unknowns) >= 2
    ev0 = pred.evaluations

    def unpack(theta):
        sw, lv = list(switches), list(levels)
        for (kind, j), v in zip(unknowns, theta):
            if kind == "s":
                sw[j] = float(v)
            else:
                lv[j] = float(v)
        return sw, lv

    def limits(theta):
        """Lower and upper bounds of each unknown (switches ordered, after e0, before e2)."""
        lo, hi = np.empty(theta.size), np.empty(theta.size)
        sw, _ = unpack(theta)
        for i, (kind, j) in enumerate(unknowns):
            if kind == "s":
                lo[i] = e0 if j == k else sw[j - 1]
                hi[i] = e2 if j == n - 1 else sw[j + 1]
            else:  # the current phase may use its bound, a later one keeps the reserve
                b = cur if j == k else opts.reserve * bound
                lo[i], hi[i] = -b, b
        return lo, hi

    def project(theta):
        th = np.array(theta, float)
        for i in range(len(unknowns)):  # in order: the switches stay ordered
            lo, hi = limits(th)
            th[i] = min(max(th[i], lo[i]), hi[i])
        return th

    def residual(theta):
        sw, lv = unpack(theta)
        ex = pred.predict(t0, x0, lv, sw, P, dt=opts.dt_s, t_max=opts.t_max_s)
        if ex is None:
            return None, None
        if two:
            F = np.array([(ex["V"] - V2) / opts.tol_V_km_s,
                          (ex["gamma"] - g2) / opts.tol_gamma_rad])
        else:  # the last phase: its level, least squares on the apogee and ΔV2
            F = np.array([(ex["apogee_km"] - ra2) / opts.tol_apogee_km,
                          (ex["delta_v2"] - dv22) / opts.tol_delta_v2_km_s])
        if not np.all(np.isfinite(F)):
            return None, ex
        return F, ex

    theta = project([switches[j] if kind == "s" else levels[j] for kind, j in unknowns])
    F, ex = residual(theta)
    if F is None:
        # bracketing fallback: the plan's prediction does not exit; scan the first unknown
        # over its range (the others held) and start from the best exit found
        # over its range (the others held), the levels first (the current phase's first),
        # and start from the best exit found
        order = [i for i, (kind, _) in enumerate(unknowns) if kind == "u"] + \
            [i for i, (kind, _) in enumerate(unknowns) if kind == "s"]
        best = None
        for i in order:
            lo, hi = limits(theta)
            for v in np.linspace(lo[i], hi[i], 13):
                th = theta.copy()
                th[i] = v
                th = project(th)
                Fv, exv = residual(th)
                if Fv is not None and (best is None
                                       or np.linalg.norm(Fv) < np.linalg.norm(best[1])):
                    best = (th, Fv, exv)
            if best is not None:
                break
        if best is not None:
            theta, F, ex = best
    if F is None:
        return Correction(tuple(switches), tuple(levels), Status.INTEGRATION_FAILED,
                          MESSAGES[Status.INTEGRATION_FAILED] + " (the predicted pass from "
                          "the last plan does not exit)", 0, math.inf,
                          pred.evaluations - ev0, ex)
    def newton(theta, F, ex, iters):
        """Gauss-Newton from ``theta``: (theta, F, exit, status, iterations, least squares)."""
        lam = 1e-3
        least_squares = False
        status = Status.MAX_ITERATIONS
        nit = 0
        while True:
            if np.max(np.abs(F)) < 1.0:
                status = Status.SUCCESS
                break
            if nit >= iters:
                break
            nit += 1
            J = np.empty((F.size, theta.size))  # per scaled unknown
            lo, hi = limits(theta)
            bad = False
            for i in range(theta.size):
                h = fd * scale[i]
                if theta[i] + h > hi[i]:
                    h = -h  # at an upper bound: difference backwards
                th = theta.copy()
                th[i] += h
                Fi, _ = residual(th)
                if Fi is None:  # that side does not exit: difference the other way
                    h = -h
                    th[i] = theta[i] + h
                    Fi, _ = residual(th)
                if Fi is None:
                    bad = True
                    break
                J[:, i] = (Fi - F) / h * scale[i]
            if bad:
                status = Status.INTEGRATION_FAILED
                break
            # minimum-norm Gauss-Newton step; unknowns held at a bound the step pushes out of
            held = np.zeros(theta.size, bool)
            d = np.zeros(theta.size)
            for _ in range(theta.size):
                free = ~held
                d[:] = 0.0
                if free.any():
                    d[free] = np.linalg.lstsq(J[:, free], -F, rcond=1e-12)[0]
                tol = 1e-12 * scale
                out = ~held & (((theta - lo) < tol) & (d < 0) | ((hi - theta) < tol) & (d > 0))
                if not out.any():
                    break
                held |= out
            grad = J.T @ F
            if not two and (abs(d[0]) < 1e-5 or np.linalg.norm(grad)
                            < 1e-4 * np.linalg.norm(J) * np.linalg.norm(F)):
                # the last phase's least-squares optimum (one level, two exit conditions): the
                # closest exit it can reach
                status = Status.SUCCESS
                least_squares = True
                break
            improved = False
            alpha = 1.0
            if np.all(np.isfinite(d)) and np.any(d != 0):
                for _ in range(10):
                    trial = project(theta + alpha * d * scale)
                    Ft, ext = residual(trial)
                    if Ft is not None and np.linalg.norm(Ft) < (1.0 - 1e-4 * alpha) * \
                            np.linalg.norm(F):
                        theta, F, ex = trial, Ft, ext
                        improved = True
                        break
                    alpha *= 0.5
            if not improved:  # Levenberg-Marquardt: a shorter step nearer the gradient's
                g, A = J.T @ F, J.T @ J
                for _ in range(10):
                    d = -np.linalg.solve(A + lam * np.diag(np.diag(A) + 1e-9), g)
                    trial = project(theta + d * scale)
                    Ft, ext = residual(trial)
                    if Ft is not None and np.linalg.norm(Ft) < np.linalg.norm(F):
                        theta, F, ex = trial, Ft, ext
                        lam = max(lam / 10.0, 1e-9)
                        improved = True
                        break
                    lam *= 10.0
            if not improved:
                if not two and np.linalg.norm(grad) < 1e-2 * np.linalg.norm(J) * np.linalg.norm(F):
                    status, least_squares = Status.SUCCESS, True  # no step reduces it: optimum
                    break
                status = Status.LINE_SEARCH_FAILED
                break
        return theta, F, ex, status, nit, least_squares

    def bracket(theta):
        """Bisection of the primary unknown (the current phase's level, or the next switch in
        the first phase) on the sign of the predicted exit speed error (no exit counts as too
        slow), the others held: a start for Newton when it fails from the plan."""
        i = next((m for m, (kind, j) in enumerate(unknowns) if kind == "u" and j == k), 0)
        lo_b, hi_b = limits(theta)
        a_, b_ = lo_b[i], hi_b[i]

        def speed_error(v):
            th = theta.copy()
            th[i] = v
            th = project(th)
            Fv, exv = residual(th)
            if exv is None:
                return -math.inf, th, Fv, exv
            return exv["V"] - V2, th, Fv, exv

        fa, fb = speed_error(a_)[0], speed_error(b_)[0]
        if not (fa < 0.0 < fb):
            return None
        best = None
        for _ in range(30):
            m = 0.5 * (a_ + b_)
            fm, th, Fm, exm = speed_error(m)
            if Fm is not None:
                best = (th, Fm, exm)
            if fm < 0.0:
                a_ = m
            else:
                b_ = m
            if abs(fm) < 10.0 * opts.tol_V_km_s:
                break
        return best

    iters = opts.max_iter if max_iter is None else max_iter
    theta, F, ex, status, nit, least_squares = newton(theta, F, ex, iters)
    if status != Status.SUCCESS:
        start = bracket(project([switches[j] if kind == "s" else levels[j]
                                 for kind, j in unknowns]))
        if start is not None:
            t2, F2, ex2, st2, nit2, ls2 = newton(*start, iters)
            nit += nit2
            if st2 == Status.SUCCESS or np.linalg.norm(F2) < np.linalg.norm(F):
                theta, F, ex, status, least_squares = t2, F2, ex2, st2, ls2
    sw, lv = unpack(theta)
    res = float(np.max(np.abs(F)))
    msg = ("converged: the predicted exit meets the tolerances" if status == Status.SUCCESS
           else MESSAGES[status])
    if least_squares:
        msg = ("converged: the last phase's level at its least-squares optimum of the "
               f"predicted apogee and ΔV2 errors (scaled {res:.3g})")
    if status != Status.SUCCESS:
        msg += (f" (predictor-corrector, {nit} iterations, scaled exit error {res:.3g})")
    return Correction(tuple(sw), tuple(lv), status, msg, nit, res, pred.evaluations - ev0, ex)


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
        levels = [s * self.bound * (1.0 if i == 0 else opts.reserve)
                  for i, s in enumerate(signs)]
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
        #: (sigma, sigma_dot) of the vehicle at the update times the sign of the current
        #: command (the reversal logic's), rad, rad/s: set by the truth (the guidance knows its
        #: own attitude); None at entry
        self.bank_state: tuple[float, float] | None = None

    def measure(self, t, r, V, C_L, drag_accel):
        """Drag measurements for the density estimator."""
        self._est.add(t, r, V, C_L, drag_accel)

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
        x0 = (r, V, gamma, sigma)
        del rate  # the model's roll has no rate state
        c = correct(self.pred, self.opts, t, x0, lv, sw, P, bound=self.bound,
                    target=self.target,
                    current_bound=self.opts.current_trim_fraction * self.bank.C_L_trim,
                    max_iter=self.opts.max_iter_first if first else self.opts.max_iter)
        h = r - self.ctx.rE
        self.records.append(UpdateRecord(
            t=float(t), e=self.energy(r, V), altitude_km=float(h),
            params=tuple(float(x) for x in P), density_factor=float(self._est.factor(P, h)),
            converged=c.converged, status=int(c.status), message=c.message, nit=c.nit,
            residual=c.residual, exit_mode="predictor-corrector", steps=c.evaluations,
            kept_last_plan=not c.converged, time_s=time.perf_counter() - started))
        if c.converged:
            self.switches, self.levels, self.last = c.switches, c.levels, c
            self.t_exit = float(c.exit["t"])
            self._guess = (c.levels, c.switches)  # a failed update changes nothing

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
