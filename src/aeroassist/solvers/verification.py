"""Assemble a :class:`Solution` from a solved TPBVP and verify it independently.

Verification (DESIGN: "a solve never lies"):

1. the planar time-domain equations (7)-(9) are re-integrated from the entry state with the
   solution's C_L flown as a function of energy, C_L(e), as the report intends; the errors of the
   state reached at e2 against the required exit state are recorded;
2. H is not constant (e appears explicitly), so instead ``dH/de = dH/de|partial`` is checked in
   integral form along the solution: ``H(e) - H(e1) = int_{e1}^{e} dH/de|partial de``;
3. the minimum principle, at every sample and independently of the control law: the solution's
   C_L is admissible and ``H(C_L)`` is not above the least H over the admissible set, found by
   brute force (a dense grid, the bounds, and far values on an infinite side) -- an extremal
   that maximises H, or a one-sided bound whose H has no minimiser, is not a success.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_simpson
from scipy.interpolate import CubicHermiteSpline

from ..dynamics.energy_domain import energy_model
from ..ocp.control_law import hamiltonian_control_part
from ..ocp.hamiltonian import ocp_model
from .result import Solution, Status, message_for


@dataclass(frozen=True, slots=True)
class VerificationTolerances:
    """Limits on the time-domain re-integration errors: the miss of the exit state, the dH/de
    check (indirect solutions), the relative violation of each path limit (direct solutions,
    0.5 %); and of the minimum-principle check (indirect solutions): ``H(C_L) - min H`` relative
    to the spread of H over the admissible set, and the violation of the C_L bounds."""

    exit_V_km_s: float = 1e-6
    exit_gamma_rad: float = 1e-6
    dH_de_relative: float = 1e-6
    path_relative: float = 5e-3
    control_relative: float = 1e-9
    control_bound: float = 1e-9


DEFAULT_TOLERANCES = VerificationTolerances()


class CostateTrajectory:
    """z(e) = (V, gamma, p_V, p_gamma) as a cubic Hermite interpolant through the ODE's slopes.

    Parameters
    ----------
    problem : TransferProblem
    e : array (n,)
        Energies of the samples, km^2/s^2.
    Z : array (4, n)
        The solution at ``e``; the slopes come from the TPBVP right-hand side, so the
        interpolant is C1 and fourth-order accurate.
    """

    def __init__(self, problem, e, Z) -> None:
        self.problem = problem
        self.model = ocp_model(problem)
        e = np.asarray(e, dtype=float)
        keep = np.concatenate([[True], np.diff(e) > 0.0])  # the spline needs increasing e
        self.e = e[keep]
        self.Z = np.asarray(Z, dtype=float)[:, keep]
        dZ = self.model.evaluate(self.model.rhs, self.e, self.Z)
        if not np.all(np.isfinite(dZ)):
            raise ValueError("CostateTrajectory: the state/co-state rates are not finite at "
                             "every sample (the samples leave the model's domain)")
        self._spline = CubicHermiteSpline(self.e, self.Z, dZ, axis=1)

    def __call__(self, e) -> np.ndarray:
        return self._spline(np.clip(e, self.e[0], self.e[-1]))

    def control(self, e):
        """C_L(e) from the control law at the interpolated state and co-state."""
        e_arr = np.atleast_1d(np.asarray(e, dtype=float))
        out = self.model.evaluate(self.model.control, e_arr, self(e_arr)).ravel()
        return out if np.ndim(e) else float(out[0])


class _Schedule:
    """C_L(e) for the time-domain integrator (scalar calls)."""

    def __init__(self, traj: CostateTrajectory) -> None:
        self.traj = traj
        self.fn = traj.model.control

    def __call__(self, e):
        return float(self.fn(e, self.traj(float(e))))


def hamiltonian_check(traj: CostateTrajectory, refine: int = 4) -> float:
    """Relative error of ``H(e) - H(e1) = int dH/de|partial`` along the solution (max over e).

    Evaluated on the solution's own samples (clustered where the solution changes fast), each
    interval split into ``refine`` parts through the Hermite interpolant, with Simpson's rule.
    """
    m = traj.model
    u = np.linspace(0.0, 1.0, refine + 1)[:-1]
    e = np.append((traj.e[:-1, None] + np.diff(traj.e)[:, None] * u).ravel(), traj.e[-1])
    Z = traj(e)
    H = m.evaluate(m.H_star, e, Z).ravel()
    dH = m.evaluate(m.dH_de, e, Z).ravel()
    integral = cumulative_simpson(dH, x=e, initial=0.0)
    scale = max(float(np.max(np.abs(H))), float(np.sum(np.abs(dH[:-1]) * np.diff(e))), 1e-300)
    return float(np.max(np.abs(H - H[0] - integral)) / scale)


#: The dense grid of the minimum-principle check: ``_GRID`` points between finite bounds, or on
#: [-_SPAN, _SPAN] (clipped to the finite bound) where a side is open; beyond it, far values
#: 10^k, k = 1.5 ... 12, on each open side (H -> h3 there: they stand for the limit at infinity).
_GRID = 2001
_SPAN = 20.0
_FAR = 10.0 ** np.arange(1.5, 12.01, 0.25)


def control_candidates(bounds) -> tuple[np.ndarray, np.ndarray]:
    """The brute-force candidates of the admissible set ``bounds`` (``(a, b)`` or None): the
    candidate C_L values and a mask of those that are "far" (beyond the dense grid on an open
    side, standing for the infimum at infinity)."""
    a, b = (-math.inf, math.inf) if bounds is None else (float(bounds[0]), float(bounds[1]))
    lo = a if math.isfinite(a) else (min(-_SPAN, b - 2 * _SPAN) if math.isfinite(b) else -_SPAN)
    hi = b if math.isfinite(b) else (max(_SPAN, a + 2 * _SPAN) if math.isfinite(a) else _SPAN)
    grid = np.linspace(lo, hi, _GRID)
    far = []
    if math.isinf(a):
        far.append(lo - _FAR)
    if math.isinf(b):
        far.append(hi + _FAR)
    far = np.concatenate(far) if far else np.empty(0)
    c = np.concatenate([grid, far])
    return c, np.arange(c.size) >= grid.size


def control_check(problem, e, Z, C_L, *, tolerances: VerificationTolerances = None) -> dict:
    """The minimum principle at every sample: admissibility of ``C_L`` and ``H(C_L) <= min H``.

    ``min H`` is taken by brute force over :func:`control_candidates` (never through the control
    law); H's control part ``(h1 + h2 C_L)/C_D`` (36) is what is compared, with h1, h2 from the
    model at each sample (e (n,), Z (4, n)).

    Returns
    -------
    dict
        ``control_gap``: the largest ``(H(C_L) - min H) / spread`` over the samples, where spread
        is the range of H over the candidates there (0 when the law is the minimiser, up to
        rounding); ``control_gap_e``: where; ``control_gap_far``: whether the better candidate
        there is a far value (H has no minimiser: its infimum lies at infinity);
        ``control_bound_violation``: the largest distance of C_L outside its bounds;
        ``control_passed``; ``control_detail``: a sentence for the message when it fails.
    """
    tol = tolerances or DEFAULT_TOLERANCES
    m = ocp_model(problem)
    veh = problem.vehicle
    e = np.asarray(e, dtype=float)
    C_L = np.asarray(C_L, dtype=float)
    h = m.evaluate(m.h123, e, Z)
    h1, h2 = h[0], h[1]
    bounds = problem.cl_bounds
    cand, far = control_candidates(bounds)
    n = e.size
    gap = np.empty(n)
    jbest = np.empty(n, dtype=int)
    for i in range(0, n, 512):  # in blocks: samples x candidates stays small
        sl = slice(i, i + 512)
        # samples along rows: the reductions run over contiguous memory (5x faster than
        # candidates x samples; the same values)
        f = hamiltonian_control_part(cand[None, :], h1[sl, None], h2[sl, None], veh.C_D0, veh.K)
        f_law = hamiltonian_control_part(C_L[sl], h1[sl], h2[sl], veh.C_D0, veh.K)
        j = np.argmin(f, axis=1)
        f_min = f[np.arange(f.shape[0]), j]
        spread = np.maximum(np.max(f, axis=1), f_law) - np.minimum(f_min, f_law)
        gap[sl] = (f_law - f_min) / np.maximum(spread, 1e-300)
        jbest[sl] = j
    gap = np.where(np.isfinite(gap), gap, np.inf)
    a, b = (-math.inf, math.inf) if bounds is None else bounds
    outside = np.maximum(np.maximum(a - C_L, C_L - b), 0.0)
    outside = np.where(np.isnan(C_L), np.inf, outside)
    k = int(np.argmax(gap))
    best, at_far = float(cand[jbest[k]]), bool(far[jbest[k]])
    out = {
        "control_gap": max(float(gap[k]), 0.0),
        "control_gap_e": float(e[k]),
        "control_gap_far": at_far,
        "control_bound_violation": float(np.max(outside)),
    }
    detail = ""
    if not out["control_bound_violation"] <= tol.control_bound:
        j = int(np.argmax(outside))
        detail = (f"C_L = {C_L[j]:.6g} at e = {e[j]:.6g} is outside the bounds "
                  f"[{a:g}, {b:g}]")
    elif not out["control_gap"] <= tol.control_relative:
        count = f"{int(np.sum(gap > tol.control_relative))} of {n} samples"
        if at_far:
            side = "min" if best < 0 else "max"
            detail = (f"at e = {e[k]:.6g} km^2/s^2 H(C_L = {C_L[k]:.6g}) exceeds its infimum, "
                      f"approached as C_L -> {'-' if best < 0 else '+'}inf, by {gap[k]:.3g} of "
                      f"its range; {count}; a finite C_L_{side} makes the problem well posed")
        else:
            detail = (f"at e = {e[k]:.6g} km^2/s^2 H(C_L = {C_L[k]:.6g}) exceeds H(C_L = "
                      f"{best:.6g}) by {gap[k]:.3g} of its range; {count}")
    out["control_passed"] = not detail
    out["control_detail"] = detail
    return out


def time_domain_check(problem, traj: CostateTrajectory) -> dict:
    """Re-integrate (7)-(9) in time with C_L(e) and compare the state at e2 with the exit state.

    :func:`reflight` (compiled CVODES on the time-domain equations, rtol = atol = 1e-12); a
    re-flight that fails (CVODES gives up) is a miss of infinity, status ``"failed"``.
    """
    from ._core import quiet_failures

    try:
        with quiet_failures():  # a failing re-flight's C-level dump is not shown; it is a miss
            return reflight(problem, traj.e, traj.Z)
    except RuntimeError:
        return {
            "exit_V_error": math.inf,
            "exit_gamma_error": math.inf,
            "exit_radius_error_km": math.inf,
            "time_domain_status": "failed",
            "time_domain_flight_time_s": math.nan,
            "time_domain_peak_qdot_w_cm2": math.nan,
        }


def reflight(problem, e, Z, *, rtol: float = 1e-12, atol: float = 1e-12, n_grid: int = 2000):
    """Fly the planar time-domain equations (7)-(9) with the solution's C_L(e): CVODES on CasADi
    expressions (no Python right-hand side), stopped where the energy reaches e2.

    ``C_L(e)`` is the control law (the one definition of
    :class:`~aeroassist.ocp.hamiltonian.OptimalControlModel`) at ``z(e)`` from a cubic B-spline
    through the solution's samples ``e`` (n,), ``Z`` (4, n), as :class:`CostateTrajectory` does
    with a Hermite spline; the flight is :func:`fly_schedule` up to 1.3 times the solution's
    flight time.  (~30 ms; scipy's DOP853 through a Python right-hand side took ~0.8 s, 4,145
    calls.)

    Returns
    -------
    dict
        As :func:`fly_schedule`.
    """
    import casadi as ca

    m = ocp_model(problem)
    e = np.asarray(e, dtype=float)
    keep = np.concatenate([[True], np.diff(e) > 0.0])
    e, Z = e[keep], np.asarray(Z, dtype=float)[:, keep]
    z_of_e = ca.interpolant("z_of_e", "bspline", [e.tolist()], Z.T.ravel().tolist())
    return fly_schedule(problem, lambda ec: m.control(ec, z_of_e(ec)), (float(e[0]), float(e[-1])),
                        1.3 * _flight_time_guess(m, e, Z), rtol=rtol, atol=atol, n_grid=n_grid)


def fly_schedule(problem, control, e_range: tuple[float, float], t_max: float, *,
                 rtol: float = 1e-12, atol: float = 1e-12, n_grid: int = 2000,
                 of: str = "energy", stop: str = "energy") -> dict:
    """Fly the planar time-domain equations (7)-(9) from the entry state with ``C_L =
    control(e)`` (a CasADi expression builder of the energy, clamped to ``e_range``; with ``of
    = "time"``: ``control(t)``, t the time from entry): CVODES on CasADi expressions, stopped
    where the energy reaches e2 (``stop = "exit"``: where the climbing pass crosses the top
    of the atmosphere).

    The equations of motion are :func:`~aeroassist.dynamics.time_domain.planar_rates` (the
    time-domain model, not the energy-domain residual any solver drives to zero).  The cost (30),
    ``int (c1 Qdot^2 + c2 D/m) dt`` with c1, c2 of (33), is a quadrature of the same
    integration.  The flight is integrated on a time grid of ``n_grid`` steps over ``[0,
    t_max]`` (time scaled by a parameter T) to the first sample past e2, then from the last
    sample before it with the remaining time found by the Illinois secant method on ``e(t) =
    e2``.

    Returns
    -------
    dict
        ``exit_V_error``, ``exit_gamma_error``, ``exit_radius_error_km`` (at e2),
        ``time_domain_status`` (``"energy"``: e2 reached, ``"exit"``: the top of the
        atmosphere; ``"time"``: not within ``t_max``),
        ``time_domain_flight_time_s``, ``time_domain_J`` (30), and the extremes over the grid (a
        parabola through the extreme sample and its neighbours)
        ``time_domain_peak_qdot_w_cm2``, ``time_domain_min_altitude_km``,
        ``time_domain_peak_load_g``, ``time_domain_peak_dynamic_pressure_kpa``.
    """
    import casadi as ca

    from ..dynamics.time_domain import aerodynamics, planar_rates
    from ._core import QUIET

    mu = problem.earth.mu_km3_s2
    if of not in ("energy", "time") or stop not in ("energy", "exit"):
        raise ValueError(f"fly_schedule: of = {of!r}, stop = {stop!r}: of is 'energy' or "
                         "'time', stop 'energy' or 'exit'")
    x = ca.MX.sym("x", 3)  # r, V, gamma
    par = ca.MX.sym("p", 2)  # the time span T of the integration and its start t0
    sig = ca.MX.sym("sigma")  # the integrator's variable: t = t0 + T sigma
    T = par[0]
    r, V, g = x[0], x[1], x[2]
    ex = mu / r - 0.5 * V * V  # eq. (16), (18)
    ec = ca.fmin(ca.fmax(ex, float(e_range[0])), float(e_range[1]))
    C_L = control(ec) if of == "energy" else control(par[1] + T * sig)
    rdot, Vdot, gdot = planar_rates(problem, r, V, g, C_L)
    a = aerodynamics(problem, r, V, C_L)
    cost = problem.c1_time_domain * a["qdot"] ** 2 + problem.cost.c2bar * a["D_m"]  # (30)
    dae = {"x": x, "p": par, "t": sig, "ode": T * ca.vertcat(rdot, Vdot, gdot),
           "quad": T * cost}
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 100000, **QUIET}
    tau = np.linspace(0.0, 1.0, n_grid + 1)
    F_grid = ca.integrator("reflight_grid", "cvodes", dae, 0.0, tau[1:].tolist(), opts)
    F_end = ca.integrator("reflight_end", "cvodes", dae, 0.0, 1.0, opts)
    path = ca.Function("path", [x, par, sig], [a["qdot"], a["altitude"], a["load_g"],
                                               a["dynamic_pressure_kpa"]])
    x0 = np.array([problem.top_radius_km, problem.entry.speed_km_s, problem.entry.gamma_rad])
    e2, r_top = problem.e2, problem.top_radius_km
    T_f = float(t_max)
    out = F_grid(x0=x0, p=[T_f, 0.0])
    X = np.hstack([x0[:, None], np.asarray(out["xf"])])
    Q = np.concatenate([[0.0], np.asarray(out["qf"]).ravel()])

    def miss(xs):  # the stopping function, > 0 past the stop
        if stop == "energy":
            return mu / xs[0] - 0.5 * xs[1] ** 2 - e2
        return xs[0] - r_top

    E = miss(X)
    past = np.nonzero(E >= 0.0)[0]
    if stop == "exit":  # the climb out, not the entry point
        past = past[past > int(np.argmin(X[0]))]
    status = stop
    if past.size == 0:
        status = "time"
        i = X.shape[1] - 1
        xe, t_end, J = X[:, -1], T_f, Q[-1]
    else:
        i = int(past[0])
        xa, ta = X[:, i - 1], T_f * tau[i - 1]
        # secant on the remaining time dt: e(x(ta + dt)) = e2 (or r = r_top), bracketed by
        # [0, T_f / n_grid]
        lo, hi = 0.0, T_f * (tau[i] - tau[i - 1])
        f_lo, f_hi = E[i - 1], E[i]
        xe, q = X[:, i], Q[i] - Q[i - 1]
        dt = hi
        for _ in range(60):
            dt = hi - f_hi * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
            end = F_end(x0=xa, p=[dt, ta])
            xe, q = np.asarray(end["xf"]).ravel(), float(end["qf"])
            f = float(miss(xe))
            if abs(f) <= 1e-13 * (abs(e2) if stop == "energy" else r_top) or hi - lo <= 1e-12:
                break
            if np.sign(f) == np.sign(f_hi):
                hi, f_hi, f_lo = dt, f, 0.5 * f_lo  # Illinois
            else:
                lo, f_lo, f_hi = dt, f, 0.5 * f_hi
        t_end, J = ta + dt, Q[i - 1] + q
    Xp = np.hstack([X[:, :i], xe[:, None]])  # the grid up to the stop, and the state there
    n = Xp.shape[1]
    tp = np.r_[tau[:i], t_end / T_f]  # their times (the control of a time schedule)
    qdot, h, load, qdyn = (np.asarray(v).ravel() for v in path.map(n)(
        Xp, np.tile([[T_f], [0.0]], (1, n)), tp[None, :]))
    return {
        "exit_V_error": float(xe[1]) - problem.exit.speed_km_s,
        "exit_gamma_error": float(xe[2]) - problem.exit.gamma_rad,
        "exit_radius_error_km": float(xe[0]) - problem.top_radius_km,
        "time_domain_status": status,
        "time_domain_flight_time_s": float(t_end),
        "time_domain_J": float(J),
        "time_domain_peak_qdot_w_cm2": _peak(qdot),
        "time_domain_min_altitude_km": -_peak(-h),
        "time_domain_peak_load_g": _peak(load),
        "time_domain_peak_dynamic_pressure_kpa": _peak(qdyn),
    }


def _peak(y: np.ndarray) -> float:
    """The largest value of samples ``y`` on a uniform grid, through the parabola of the largest
    sample and its neighbours (an interior maximum: third-order in the spacing, where the
    sample alone is second-order)."""
    k = int(np.argmax(y))
    if 0 < k < y.size - 1:
        a, b, c = y[k - 1], y[k], y[k + 1]
        curv = a - 2.0 * b + c
        if curv < 0.0:
            return float(b - 0.125 * (c - a) ** 2 / curv)
    return float(y[k])


def _flight_time_guess(m, e, Z) -> float:
    """The flight time of the energy-domain solution (quadrature of dt/de, eq. 31), with the
    OCP model ``m`` of the problem."""
    dt = m.evaluate(m.quad, e, Z)[1]
    return float(np.sum(0.5 * (dt[1:] + dt[:-1]) * np.diff(e)))


def assemble(
    problem,
    *,
    method: str,
    e: np.ndarray,
    Z: np.ndarray,
    J: np.ndarray,
    t: np.ndarray,
    converged: bool,
    status: Status,
    detail: str,
    nit: int,
    nfev: int,
    residuals: dict[str, float],
    started: float,
    verify: bool = True,
    tolerances: VerificationTolerances = DEFAULT_TOLERANCES,
    extra: dict | None = None,
) -> Solution:
    """Build the :class:`Solution` (trajectory arrays, verification, status) from a solved grid.

    ``e`` (n,), ``Z`` (4, n), ``J`` and ``t`` (n,) are the method's own samples.  With ``verify``,
    a converged solution is checked: the minimum principle first (:func:`control_check`: a
    failure is DEGENERATE_CONTROL where H's infimum lies at infinity on an open side of the
    bounds, else CONTROL_NOT_MINIMAL), then the time-domain re-integration and dH/de
    (VERIFICATION_FAILED).  Without ``verify`` (continuation steps, searches) only convergence
    counts.
    """
    elapsed = time.perf_counter() - started
    m = ocp_model(problem)
    em = energy_model(problem)
    e = np.asarray(e, dtype=float)
    Z = np.asarray(Z, dtype=float)
    finite = bool(np.all(np.isfinite(Z)))
    C_L = m.evaluate(m.control, e, Z).ravel() if finite else np.full(e.shape, np.nan)
    pq = (em.path_quantities(e, Z[0], Z[1], C_L) if finite else
          {k: np.full(e.shape, np.nan) for k in em.path_names})
    traj = {
        "e": e, "t": np.asarray(t, float), "V": Z[0], "gamma": Z[1], "C_L": C_L, "p_V": Z[2],
        "p_gamma": Z[3], "altitude_km": pq["altitude_km"], "qdot_w_cm2": pq["qdot_w_cm2"],
        "load_g": pq["load_g"], "dynamic_pressure_kpa": pq["dynamic_pressure_kpa"],
    }
    verification: dict = {}
    extra = dict(extra or {})
    ok = converged and finite
    if ok and verify:  # the minimum principle at every sample (replaces a bare |C_L| guard)
        mp = control_check(problem, e, Z, C_L, tolerances=tolerances)
        verification.update({k: v for k, v in mp.items() if k != "control_detail"})
        if not mp["control_passed"]:
            inside = mp["control_bound_violation"] <= tolerances.control_bound
            ok = False
            verification["passed"] = False
            status = (Status.DEGENERATE_CONTROL if inside and mp["control_gap_far"]
                      else Status.CONTROL_NOT_MINIMAL)
            detail = mp["control_detail"]
    if finite:
        try:
            ct = CostateTrajectory(problem, e, Z)
        except ValueError:  # the right-hand side is not finite somewhere on the samples
            ct = None
            finite = False
            if ok:
                ok, status = False, Status.INTEGRATION_FAILED
                detail = "the solution's samples leave the model's domain (non-finite rates)"
    if finite:
        extra["costate_of_e"] = ct
        extra["control_of_e"] = _Schedule(ct)
        if verify and ok:
            verification.update(time_domain_check(problem, ct))
            verification["dH_de_error"] = hamiltonian_check(ct)
            verification["tolerances"] = {
                "exit_V_km_s": tolerances.exit_V_km_s,
                "exit_gamma_rad": tolerances.exit_gamma_rad,
                "dH_de_relative": tolerances.dH_de_relative,
                "control_relative": tolerances.control_relative,
                "control_bound": tolerances.control_bound,
            }
            bad = []
            if not abs(verification["exit_V_error"]) <= tolerances.exit_V_km_s:
                bad.append(f"exit V error {verification['exit_V_error']:.3g} km/s")
            if not abs(verification["exit_gamma_error"]) <= tolerances.exit_gamma_rad:
                bad.append(f"exit gamma error {verification['exit_gamma_error']:.3g} rad")
            if not verification["dH_de_error"] <= tolerances.dH_de_relative:
                bad.append(f"dH/de check {verification['dH_de_error']:.3g}")
            verification["passed"] = not bad
            if bad:
                ok, status, detail = False, Status.VERIFICATION_FAILED, "; ".join(bad)
    success = bool(ok)
    if success:
        status = Status.SUCCESS
    cost = float(J[-1]) if np.all(np.isfinite(J)) else math.nan
    return Solution(
        success=success,
        status=status,
        message=message_for(status, detail),
        method=method,
        nit=int(nit),
        nfev=int(nfev),
        residuals={k: float(v) for k, v in residuals.items()},
        cost=cost,
        trajectory=traj,
        verification=verification,
        problem=problem,
        p0=Z[2:, 0].copy(),
        solve_time_s=elapsed,
        extra=extra,
    )
