"""The study's results, data only: a case's solutions, its time-domain cost (30) and the
cross-check of its J by every method."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..orbits import ImpulseBudget
from ..problem import TransferProblem
from ..solvers.result import Solution
from .cases import StudyCase

#: Relative difference of J between methods above which the cross-check is flagged.
CROSS_CHECK_RTOL = 1e-6
#: Relative difference between the time-domain cost (30) of a re-integration and the J of the
#: solution flown, above which the cross-check is flagged (the flown C_L(e) is interpolated
#: between the solution's samples; the exit-state verification tolerance is 1e-6 km/s, rad).
TIME_DOMAIN_RTOL = 1e-4

# =============================================================================================
# Results
# =============================================================================================
@dataclass(frozen=True)
class TimeDomainCost:
    """The time-domain re-integration of a solution's ``C_L(e)`` and the cost (30) along it.

    Attributes
    ----------
    J : float
        ``int (c1 Qdot^2 + c2 D/m) dt`` (30) with ``c1 = c1bar S_bar/(2 A^2)``, ``c2 = c2bar``
        (33); equals J (32) of the same pass.
    status : str
        How the integration ended (``"energy"``: it reached e2, as it should).
    flight_time_s, peak_qdot_w_cm2, min_altitude_km, peak_load_g : float
    exit_V_error, exit_gamma_error, exit_radius_error_km : float
        The state reached at e2 against the required exit state (km/s, rad, km).
    max_path_violation : float
        Largest relative violation of the problem's path limits (0 when none is exceeded or
        there are none); for a min-max case, of its own minimal peak.
    of : str
        Which solution was flown (``"indirect"`` or ``"direct"``).
    """

    J: float
    status: str
    flight_time_s: float
    peak_qdot_w_cm2: float
    min_altitude_km: float
    peak_load_g: float
    exit_V_error: float
    exit_gamma_error: float
    exit_radius_error_km: float
    max_path_violation: float
    of: str

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return dataclasses.asdict(self)


def time_domain_cost(solution: Solution, *, samples_per_s: float = 20.0,
                     of: str = "") -> TimeDomainCost:
    """Fly ``solution``'s ``C_L(e)`` in the time domain, eqs. (7)-(9), and evaluate the cost (30).

    The integration (DOP853, rtol 1e-11) starts at the entry state and stops when ``e`` reaches
    e2; its dense output is resampled at ``samples_per_s`` and the integrand of (30) is
    integrated by Simpson's rule.

    Parameters
    ----------
    solution : Solution
        A solution with a finite trajectory (its ``control_schedule()`` is flown).
    samples_per_s : float
        Resampling rate, 1/s.
    of : str
        A label of the solution (stored in the result).

    Returns
    -------
    TimeDomainCost

    References
    ----------
    Report eqs. (7)-(9), (29), (30), (33).
    """
    from scipy.integrate import simpson

    from ..dynamics.time_domain import simulate, time_functions

    problem = solution.problem
    sched = solution.control_schedule()
    T_guess = float(solution.flight_time_s) if np.isfinite(solution.flight_time_s) else 1000.0
    run = simulate(problem, sched, stop_energy=problem.e2, t_max=max(3000.0, 3.0 * T_guess),
                   rtol=1e-11, atol=1e-12, max_step=1.0, dense=True)
    sol = run.extra["sol"]
    T = float(run.t[-1])
    n = max(2001, math.ceil(T * samples_per_s) | 1)  # odd: Simpson on an even count
    t = np.linspace(0.0, T, n)
    r, V = sol(t)[:2]
    mu = problem.earth.mu_km3_s2
    e = mu / r - 0.5 * V * V  # eqs. (16), (18)
    C_L = _control_at(solution, sched, e)
    # the path quantities and forces from the dynamics' compiled functions (one definition)
    fns = time_functions(problem)
    args = (r[None, :], V[None, :], C_L[None, :])
    _, h, qdot, load, qdyn, _ = (np.asarray(v).ravel() for v in fns.path(*args))
    D_m = np.asarray(fns.forces(*args)[0]).ravel()
    J = float(simpson(problem.c1_time_domain * qdot**2 + problem.cost.c2bar * D_m, x=t))
    rf, Vf, gf = (float(x) for x in sol(T)[:3])
    viol = path_violation(solution, float(np.max(qdot)), float(np.max(load)),
                          float(np.max(qdyn)), float(np.min(h)))
    return TimeDomainCost(
        J=J, status=run.status, flight_time_s=T, peak_qdot_w_cm2=float(np.max(qdot)),
        min_altitude_km=float(np.min(h)), peak_load_g=float(np.max(load)),
        exit_V_error=Vf - problem.exit.speed_km_s, exit_gamma_error=gf - problem.exit.gamma_rad,
        exit_radius_error_km=rf - problem.top_radius_km, max_path_violation=viol, of=of,
    )


def peak_qdot(solution: Solution) -> float:
    """The peak heating rate of a solution's pass, W/cm^2, independent of its sampling.

    The largest sample of ``trajectory["qdot_w_cm2"]`` brackets the peak between its
    neighbours; the maximum of Qdot(e) along the solution's own interpolant
    (``extra["costate_of_e"]``: the cubic Hermite through the TPBVP slopes) in that bracket is
    found by a bounded scalar search to 1e-12 in e.  The sample maximum alone depends on how
    densely the method samples its output: on the report's case (c2bar = 1) the compiled
    engine's 416 Radau nodes give 83.7761037 against 83.7764157 for multiple shooting's 7,985
    samples (3.7e-6 apart); refined, the two give 83.77641591 and 83.77641589 (2.6e-10), and
    the time-domain re-flight's grid peak 83.7764098.  Without an interpolant (the direct
    method's Solution has none), the sample maximum.
    """
    return _refined_extreme(solution, "qdot_w_cm2", largest=True)


def min_altitude(solution: Solution) -> float:
    """The lowest altitude of a solution's pass, km, independent of its sampling (as
    :func:`peak_qdot`: the smallest sample brackets it, a bounded search on the interpolant
    finds it).  On c2bar = 2, C_L unbounded (solved from the automatic guess, the engine's
    416 nodes): the nodes give 96.7875551, refined 96.7874950; the engine with 16 samples per
    interval 96.7875006 and 96.7874951, multiple shooting's 7,985 samples 96.7874959 and
    96.7874951, the direct method's 301 samples 96.7875005 (benchmarks/README.md, session 5)."""
    return _refined_extreme(solution, "altitude_km", largest=False)


def _refined_extreme(solution: Solution, key: str, *, largest: bool) -> float:
    """The extreme of the path quantity ``key`` (a function of the state alone: the altitude,
    Qdot (eq. 29)) along the solution's interpolant, bracketed by its extreme sample."""
    from scipy.optimize import minimize_scalar

    from ..dynamics.energy_domain import energy_model

    tr = solution.trajectory
    e, q = np.asarray(tr["e"], float), np.asarray(tr[key], float)
    sign = -1.0 if largest else 1.0
    k = int(np.argmin(sign * q))
    ct = solution.extra.get("costate_of_e")
    if ct is None or e.size < 3:
        return float(q[k])
    em = energy_model(solution.problem)
    lo, hi = sorted((float(e[max(k - 1, 0)]), float(e[min(k + 1, e.size - 1)])))

    def objective(x: float) -> float:
        z = np.asarray(ct(np.atleast_1d(x)), float)
        # C_L does not enter the altitude or Qdot(rho, V)
        return sign * float(em.path_quantities(np.atleast_1d(x), z[0], z[1], 0.0)[key][0])

    r = minimize_scalar(objective, bounds=(lo, hi), method="bounded",
                        options={"xatol": 1e-12})
    best = sign * float(r.fun)
    return max(float(q[k]), best) if largest else min(float(q[k]), best)


def path_violation(solution: Solution, peak_qdot: float, peak_load: float, peak_qdyn: float,
                   min_altitude: float) -> float:
    """The largest relative excess of a flight's path extremes over the limits of
    ``solution``'s problem (0 if none is exceeded); the lowest peak heating rate of a min-max
    solution counts as its heating-rate limit."""
    lim = solution.problem.limits
    viol = [0.0]
    qmax = lim.qdot_max_w_cm2
    if solution.extra.get("min_peak_qdot_w_cm2") is not None and qmax is None:
        qmax = float(solution.extra["min_peak_qdot_w_cm2"])
    if qmax is not None:
        viol.append(peak_qdot / qmax - 1.0)
    if lim.load_max_g is not None:
        viol.append(peak_load / lim.load_max_g - 1.0)
    if lim.dynamic_pressure_max_kpa is not None:
        viol.append(peak_qdyn / lim.dynamic_pressure_max_kpa - 1.0)
    if lim.min_altitude_km is not None:
        viol.append((lim.min_altitude_km - min_altitude) / max(lim.min_altitude_km, 1.0))
    return max(viol)


def _control_at(solution: Solution, sched, e: np.ndarray) -> np.ndarray:
    """C_L(e) as flown (vectorised when the solution's schedule allows it)."""
    costate = solution.extra.get("costate_of_e")
    if costate is not None and hasattr(costate, "control"):
        return np.asarray(costate.control(np.clip(e, costate.e[0], costate.e[-1])), dtype=float)
    try:
        out = np.asarray(sched(e), dtype=float)
        if out.shape == e.shape:
            return out
    except (TypeError, ValueError):
        pass
    return np.array([float(sched(x)) for x in e])


@dataclass(frozen=True)
class Attempt:
    """One try at solving a case: the method family (``"indirect"``, ``"direct"``,
    ``"direct_time"``), the method, the starting point, and how it ended: ``time_s`` wall
    clock, ``cpu_s`` the CPU time of the process that ran it (the two differ under load)."""

    family: str
    method: str
    start: str
    success: bool
    message: str
    time_s: float
    cpu_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class CaseResult:
    """The outcome of one case.

    Attributes
    ----------
    case : StudyCase
    problem : TransferProblem
        The problem solved (with the derived heating-rate limit, if any).
    indirect, direct, direct_time : Solution or None
        The indirect solution, the direct (energy-domain) one and the direct time-domain one
        (None when not run, not applicable or not available; failed solutions are kept).
    time_domain : dict of TimeDomainCost
        Re-integrations of the successful solutions, by method (``"indirect"``, ``"direct"``).
    budget : ImpulseBudget or None
        The impulses with the exit state of :attr:`solution`.
    attempts : list of Attempt
        Every solve tried, in order.
    notes : list of str
        Why a method was not run, what was derived, what disagreed.
    timings : dict of float
        Wall-clock seconds per stage.
    """

    case: StudyCase
    problem: TransferProblem
    indirect: Solution | None
    direct: Solution | None
    direct_time: Solution | None
    time_domain: dict[str, TimeDomainCost]
    budget: ImpulseBudget | None
    attempts: tuple[Attempt, ...]
    notes: tuple[str, ...]
    timings: dict[str, float]

    @property
    def name(self) -> str:
        """The case's name."""
        return self.case.name

    @property
    def primary_method(self) -> str | None:
        """The method whose solution answers the case: the indirect one if it converged (and
        applies), else the direct one; None if no method succeeded."""
        if self.indirect is not None and self.indirect.success:
            return "indirect"
        if self.direct is not None and self.direct.success:
            return "direct"
        return None

    @property
    def solution(self) -> Solution | None:
        """The successful solution that answers the case (None when the case failed)."""
        m = self.primary_method
        return None if m is None else getattr(self, m)

    @property
    def success(self) -> bool:
        """Whether the case has an answering solution."""
        return self.solution is not None

    @property
    def message(self) -> str:
        """The case's outcome in one line (the failure messages when it failed)."""
        if self.success:
            return self.solution.message
        failed = [f"{a.method} ({a.start}): {a.message}" for a in self.attempts if not a.success]
        return "; ".join(failed) or "no method was run"

    @property
    def min_peak_qdot_w_cm2(self) -> float | None:
        """The lowest attainable peak heating rate of a min-max case, W/cm^2 (None otherwise)."""
        s = self.solution
        if s is None or self.case.objective != "min_peak_qdot":
            return None
        v = s.extra.get("min_peak_qdot_w_cm2")
        return None if v is None else float(v)

    def cross_check(self) -> dict[str, Any]:
        """J by each method side by side, and how far apart they are.

        ``methods_relative_difference`` is the spread of the methods' J (indirect, direct,
        direct time domain), which must be within :data:`CROSS_CHECK_RTOL`;
        ``time_domain_relative_difference`` compares the time-domain cost (30) of the
        re-integration with the J of the solution flown, within :data:`TIME_DOMAIN_RTOL` (the
        flown C_L(e) is interpolated between the solution's samples).
        """
        def J(sol):
            return float(sol.cost) if sol is not None and sol.success else None

        methods = {"indirect": J(self.indirect), "direct": J(self.direct),
                   "direct_time": J(self.direct_time)}
        td_of = self.primary_method
        td = self.time_domain[td_of].J if td_of in self.time_domain else None
        got = [v for v in methods.values() if v is not None]
        spread = ((max(got) - min(got)) / max(abs(max(got)), 1e-300)) if len(got) >= 2 else None
        td_diff = (abs(td - methods[td_of]) / max(abs(methods[td_of]), 1e-300)
                   if td is not None else None)
        verdicts = [v for v in (None if spread is None else spread <= CROSS_CHECK_RTOL,
                                None if td_diff is None else td_diff <= TIME_DOMAIN_RTOL)
                    if v is not None]
        diffs = [d for d in (spread, td_diff) if d is not None]
        return {
            "J_indirect": methods["indirect"],
            "J_direct": methods["direct"],
            "J_direct_time": methods["direct_time"],
            "J_time_domain": td,
            "time_domain_of": td_of if td is not None else None,
            "methods_relative_difference": spread,
            "time_domain_relative_difference": td_diff,
            "max_relative_difference": max(diffs) if diffs else None,
            "agree": bool(all(verdicts)) if verdicts else None,
            "values_compared": len(got) + (td is not None),
        }

    def numbers(self) -> dict[str, Any]:
        """The case's row of the study's table (None for what does not exist)."""
        s = self.solution
        out: dict[str, Any] = dict.fromkeys(NUMBER_FIELDS)
        if s is None:
            return out
        sm = s.summary()
        b = self.budget
        ver = s.verification or {}
        out.update({
            "J": float(s.cost),
            "flight_time_s": sm["flight_time_s"],
            "min_altitude_km": min_altitude(s),
            "peak_qdot_w_cm2": sm["peak_qdot_w_cm2"],
            "peak_load_g": sm["peak_load_g"],
            "max_gamma_deg": sm["max_gamma_deg"],
            "C_L_min": sm["C_L_min"],
            "C_L_max": sm["C_L_max"],
            "delta_v1_km_s": None if b is None else b.delta_v1_km_s,
            "delta_v2_km_s": None if b is None else b.delta_v2_km_s,
            "aeroassisted_total_km_s": None if b is None else b.aeroassisted_total_km_s,
            "hohmann_total_km_s": None if b is None else b.hohmann_total_km_s,
            "saving_km_s": None if b is None else b.saving_km_s,
            "iterations": int(s.nit),
            "solve_time_s": float(s.solve_time_s),
            "exit_V_error_km_s": _opt(ver.get("exit_V_error")),
            "exit_gamma_error_rad": _opt(ver.get("exit_gamma_error")),
            # the limit those two errors were checked against (the same 1e-6 km/s, rad for the
            # indirect and the direct method unless a solve was given looser ones)
            "exit_tolerance": _exit_tolerance(ver),
            "dH_de_error": _opt(ver.get("dH_de_error")),
            "max_path_violation": _opt(ver.get("max_path_violation")),
            "qdot_max_w_cm2": self.problem.limits.qdot_max_w_cm2,
            "min_peak_qdot_w_cm2": self.min_peak_qdot_w_cm2,
        })
        return out


#: The keys of :meth:`CaseResult.numbers`, in table order, with their units.
NUMBER_FIELDS: dict[str, str] = {
    "J": "",
    "flight_time_s": "s",
    "min_altitude_km": "km",
    "peak_qdot_w_cm2": "W/cm^2",
    "peak_load_g": "g",
    "max_gamma_deg": "deg",
    "C_L_min": "",
    "C_L_max": "",
    "delta_v1_km_s": "km/s",
    "delta_v2_km_s": "km/s",
    "aeroassisted_total_km_s": "km/s",
    "hohmann_total_km_s": "km/s",
    "saving_km_s": "km/s",
    "iterations": "",
    "solve_time_s": "s",
    "exit_V_error_km_s": "km/s",
    "exit_gamma_error_rad": "rad",
    "exit_tolerance": "km/s, rad",
    "dH_de_error": "relative",
    "max_path_violation": "relative",
    "qdot_max_w_cm2": "W/cm^2",
    "min_peak_qdot_w_cm2": "W/cm^2",
}


def _exit_tolerance(ver: dict) -> float | None:
    """The larger of the exit V (km/s) and gamma (rad) tolerances of a verification."""
    tol = ver.get("tolerances") or {}
    vals = [_opt(tol.get(k)) for k in ("exit_V_km_s", "exit_gamma_rad")]
    vals = [v for v in vals if v is not None]
    return max(vals) if vals else None


def _opt(x) -> float | None:
    if x is None or isinstance(x, (str, dict, list)):
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class StudyResult:
    """All cases of a study, in the order they ran, and the study's consistency checks.

    ``timings`` holds the study's wall and CPU seconds by phase (see :func:`run_study
    <aeroassist.study.run_study>`); the writers add theirs (figures, CSV, HTML).
    """

    cases: tuple[CaseResult, ...]
    total_time_s: float
    started: str
    direct_available: bool
    direct_time_available: bool
    timings: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __getitem__(self, name: str) -> CaseResult:
        for c in self.cases:
            if c.name == name:
                return c
        raise KeyError(name)

    @property
    def success(self) -> bool:
        """True when every case has a solution and every cross-check that ran agrees."""
        return all(c.success for c in self.cases) and all(
            c.cross_check()["agree"] is not False for c in self.cases)

    def groups(self) -> dict[str, list[CaseResult]]:
        """Cases by overlay group (the heating group also shows its unconstrained reference)."""
        out: dict[str, list[CaseResult]] = {}
        for c in self.cases:
            out.setdefault(c.case.group, []).append(c)
        if "heating" in out:
            extra = []
            for c in out["heating"]:
                for ref in c.case.references:
                    rc = self[ref]
                    if rc.case.group != "heating" and rc not in extra and rc not in out["heating"]:
                        extra.append(rc)
            out["heating"] = extra + out["heating"]
        return out

    def checks(self) -> list[dict[str, Any]]:
        """Consistency checks across cases that can fail.

        * the lowest attainable peak heating rate is no higher than the peak of any other solved
          case with the same control bounds and no tighter limits;
        * bounding the control cannot lower J: J(bounded) >= J(unbounded) for the same weights
          (when both converged to the same family of passes);
        * the heating-limited pass respects its limit in the time domain (within 0.5 %).
        """
        rows: list[dict[str, Any]] = []
        tol = 1e-6
        for mp in self.cases:
            v = mp.min_peak_qdot_w_cm2
            if v is None:
                continue
            for c in self.cases:
                if c is mp or c.solution is None or c.problem.cl_bounds != mp.problem.cl_bounds:
                    continue
                peak = float(np.max(c.solution.trajectory["qdot_w_cm2"]))
                rows.append({
                    "check": f"lowest peak Qdot ({mp.name}) <= peak Qdot of {c.name}",
                    "values": [v, peak], "passed": bool(v <= peak * (1 + tol)),
                })
        by_weight: dict[tuple, dict[str, CaseResult]] = {}
        for c in self.cases:
            if c.case.objective != "cost" or c.problem.limits.any or c.solution is None:
                continue
            key = (c.problem.cost.c1bar, c.problem.cost.c2bar)
            by_weight.setdefault(key, {})["bounded" if c.problem.cl_bounds else "free"] = c
        for pair in by_weight.values():
            if "bounded" in pair and "free" in pair:
                jb, jf = float(pair["bounded"].solution.cost), float(pair["free"].solution.cost)
                rows.append({
                    "check": f"J({pair['bounded'].name}) >= J({pair['free'].name})",
                    "values": [jb, jf], "passed": bool(jb >= jf * (1 - tol)),
                })
        for c in self.cases:
            q = c.problem.limits.qdot_max_w_cm2
            td = c.time_domain.get(c.primary_method or "")
            if q is not None and td is not None:
                rows.append({
                    "check": f"{c.name}: time-domain peak Qdot <= limit {q:.6g} W/cm^2 (+0.5 %)",
                    "values": [td.peak_qdot_w_cm2, q],
                    "passed": bool(td.peak_qdot_w_cm2 <= q * 1.005),
                })
        return rows
