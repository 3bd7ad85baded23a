"""Continuation (homotopy) from a solved problem to a nearby one, with adaptive steps.

``continue_to(solution, target)`` walks ``lambda`` from 0 to 1 through problems that interpolate
every numeric parameter between the solved problem and the target: the weights c1bar, c2bar; the
atmosphere (exponential parameters directly, and any two models through a log-density blend);
C_D0, K, m/S; the control bounds (from bounds wide enough to be inactive on the solved pass to the
target bounds); the heating constant; and the boundary states.  Each step is warm-started from the
previous solution; a failed step halves the step size, a good one grows it.  Steps are solved by
multiple shooting, with collocation as the fallback; the final problem is solved with the
requested method.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..models.atmosphere import Atmosphere, ExponentialAtmosphere
from ..problem import BoundaryState, CostWeights, TransferProblem
from .collocation import _guess_arrays, solve_collocation
from .multiple_shooting import solve_multiple_shooting
from .result import Solution, Status, message_for


@dataclass(frozen=True, eq=False)
class BlendedAtmosphere(Atmosphere):
    """``log rho = (1 - w) log rho_a + w log rho_b``: a smooth path between two atmospheres."""

    a: Atmosphere
    b: Atmosphere
    w: float

    @property
    def top_altitude_km(self) -> float:  # type: ignore[override]
        return (1.0 - self.w) * self.a.top_altitude_km + self.w * self.b.top_altitude_km

    @property
    def name(self) -> str:
        return f"blend({self.a.name}, {self.b.name}, {self.w:.3g})"

    def density_expr(self, h):
        return ca.exp((1.0 - self.w) * ca.log(self.a.density_expr(h))
                      + self.w * ca.log(self.b.density_expr(h)))


#: Altitude (km) about which exponential atmospheres are interpolated (the report's pass is at
#: 95-127 km).
_PASS_ALTITUDE_KM = 100.0


def _lerp(a: float, b: float, w: float) -> float:
    return a + w * (b - a)


def _atmosphere_at(a: Atmosphere, b: Atmosphere, w: float) -> Atmosphere:
    if w == 0.0:
        return a
    if w == 1.0:
        return b
    if isinstance(a, ExponentialAtmosphere) and isinstance(b, ExponentialAtmosphere):
        # interpolate log-density at the pass altitude and 1/beta: the density where the vehicle
        # flies then changes evenly along the path (interpolating rho0 and beta instead moves it
        # by a factor exp(h/beta) that is steepest exactly there)
        h = _PASS_ALTITUDE_KM
        la = math.log(a.rho0_kg_km3) - h / a.scale_height_km
        lb = math.log(b.rho0_kg_km3) - h / b.scale_height_km
        inv_beta = _lerp(1.0 / a.scale_height_km, 1.0 / b.scale_height_km, w)
        return ExponentialAtmosphere(
            math.exp(_lerp(la, lb, w) + h * inv_beta),
            1.0 / inv_beta,
            _lerp(a.top_altitude_km, b.top_altitude_km, w),
        )
    return BlendedAtmosphere(a, b, w)


def _bounds_path(solution: Solution, target: TransferProblem):
    """Start and end bounds (a0, b0), (a1, b1); the start bounds are inactive on ``solution``."""
    tb = target.cl_bounds
    sb = solution.problem.cl_bounds
    c_lo = float(np.min(solution.trajectory["C_L"]))
    c_hi = float(np.max(solution.trajectory["C_L"]))
    margin = 0.5 + 0.25 * (c_hi - c_lo)
    if tb is None:
        return None
    a1, b1 = tb
    a0 = sb[0] if sb is not None and math.isfinite(sb[0]) else min(c_lo - margin, a1)
    b0 = sb[1] if sb is not None and math.isfinite(sb[1]) else max(c_hi + margin, b1)
    if not math.isfinite(a1):
        a0 = a1
    if not math.isfinite(b1):
        b0 = b1
    return (a0, b0), (a1, b1)


def interpolate_problem(start: TransferProblem, target: TransferProblem, w: float, bounds=None):
    """The problem at homotopy parameter ``w`` in [0, 1] between ``start`` and ``target``."""
    if w >= 1.0:
        return target
    v0, v1 = start.vehicle, target.vehicle
    if bounds is None:
        lo = hi = None
    else:
        (a0, b0), (a1, b1) = bounds
        lo = a1 if math.isinf(a1) else _lerp(a0, a1, w)
        hi = b1 if math.isinf(b1) else _lerp(b0, b1, w)
        lo = None if math.isinf(lo) else lo
        hi = None if math.isinf(hi) else hi
    vehicle = dataclasses.replace(
        v1,
        C_D0=_lerp(v0.C_D0, v1.C_D0, w),
        K=_lerp(v0.K, v1.K, w),
        mass_to_area_kg_m2=_lerp(v0.mass_to_area_kg_m2, v1.mass_to_area_kg_m2, w),
        C_L_min=lo,
        C_L_max=hi,
    )
    heating = target.heating
    if type(start.heating) is type(target.heating) and hasattr(target.heating, "A"):
        fields = {f.name: _lerp(getattr(start.heating, f.name), getattr(target.heating, f.name), w)
                  for f in dataclasses.fields(target.heating)}
        heating = type(target.heating)(**fields)

    def state(a: BoundaryState, b: BoundaryState) -> BoundaryState:
        return BoundaryState(_lerp(a.speed_km_s, b.speed_km_s, w),
                             _lerp(a.gamma_rad, b.gamma_rad, w))

    return dataclasses.replace(
        target,
        atmosphere=_atmosphere_at(start.atmosphere, target.atmosphere, w),
        vehicle=vehicle,
        heating=heating,
        entry=state(start.entry, target.entry),
        exit=state(start.exit, target.exit),
        cost=CostWeights(_lerp(start.cost.c1bar, target.cost.c1bar, w),
                         _lerp(start.cost.c2bar, target.cost.c2bar, w)),
    )


@dataclass(frozen=True)
class _Guess:
    """A guess trajectory ``Z = (V, gamma, p_V, p_gamma)`` at energies ``e``."""

    e: np.ndarray
    Z: np.ndarray


#: Points of the secant predictor's trajectories (clustered like the solvers' grids).
_PREDICTOR_POINTS = 2001


def _secant_guess(previous: Solution, w_previous: float, current: Solution, w: float,
                  w_try: float, problem) -> _Guess:
    """Linear extrapolation in the homotopy parameter of the last two solutions, each mapped
    onto ``problem``'s energy interval as any guess is (:func:`collocation._guess_arrays`)."""
    s, Z0 = _guess_arrays(previous, problem, _PREDICTOR_POINTS)
    _, Z1 = _guess_arrays(current, problem, _PREDICTOR_POINTS)
    a = (w_try - w) / (w - w_previous)
    Z = Z1 + a * (Z1 - Z0)
    Z[0] = np.maximum(Z[0], 1e-3)
    return _Guess(problem.e1 + (problem.e2 - problem.e1) * s, Z)


def _step(problem, guess, tol, fallback: bool = True):
    """One continuation step: multiple shooting (fast, exact Jacobian), collocation if it fails
    (unless ``fallback`` is false: a predicted guess that fails is retried from the last
    solution)."""
    # a good step converges quadratically in a few iterations: fail fast otherwise
    trial = solve_multiple_shooting(problem, guess, nodes=16, tol=1e-8, max_iter=6, verify=False,
                                    throw=False)
    if trial.status != Status.SUCCESS and fallback:
        shooting_nit = trial.nit
        trial = solve_collocation(problem, guess, tol=tol, max_nodes=2000, verify=False,
                                  throw=False)
        trial = dataclasses.replace(trial, nit=trial.nit + shooting_nit)
    return trial


def continue_to(
    solution: Solution,
    target: TransferProblem,
    *,
    method: str = "multiple-shooting",
    initial_step: float = 0.25,
    min_step: float = 1.0 / 512,
    max_steps: int = 200,
    max_failures: int | None = None,
    predictor: bool = True,
    tol: float = 1e-6,
    throw: bool = True,
    **final_options,
) -> Solution:
    """Continue a solved pass to ``target`` (see module docstring); returns the target's Solution.

    ``extra["continuation"]`` records the path: the accepted homotopy parameters and step count.
    ``max_failures`` gives up after that many failed steps (a cheap first attempt).
    ``predictor`` (default) starts each step from the secant extrapolation of the last two
    solutions, and from the last solution if that fails; without it, from the last solution.
    """
    from .api import solve

    started = time.perf_counter()
    bounds = _bounds_path(solution, target)
    start = solution.problem
    w, step, current = 0.0, float(initial_step), solution
    previous, w_previous = None, None
    path, nsteps, failures, predicted, iterations = [0.0], 0, 0, 0, 0
    while w < 1.0:
        if nsteps >= max_steps:
            break
        nsteps += 1
        w_try = min(1.0, w + step)
        prob = interpolate_problem(start, target, w_try, bounds)
        trial = None
        if predictor and previous is not None:
            # secant predictor: extrapolate the last two solutions to w_try
            guess = _secant_guess(previous, w_previous, current, w, w_try, prob)
            trial = _step(prob, guess, tol, fallback=False)
            iterations += trial.nit
            if trial.status == Status.SUCCESS:
                predicted += 1
            else:
                trial = None
        if trial is None:
            trial = _step(prob, current, tol)
            iterations += trial.nit
        if trial.status == Status.SUCCESS:
            previous, w_previous = current, w
            w, current = w_try, trial
            path.append(w)
            step = min(2.0 * step, 1.0)
        else:
            failures += 1
            step *= 0.5
            if step < min_step or (max_failures is not None and failures > max_failures):
                break
    if w < 1.0:
        detail = f"reached lambda = {w:.4g} of 1 after {nsteps} steps"
        failed = dataclasses.replace(
            current, success=False, status=Status.CONTINUATION_FAILED,
            message=message_for(Status.CONTINUATION_FAILED, detail), method="continuation",
            solve_time_s=time.perf_counter() - started,
            extra={**current.extra, "continuation": {"path": path, "steps": nsteps,
                                                     "failed_steps": failures,
                                                     "iterations": iterations}},
        )
        if throw:
            failed.raise_for_status()
        return failed
    final = solve(target, method=method, guess=current, throw=False, **final_options)
    info = {"path": path, "steps": nsteps, "failed_steps": failures,
            "predicted_steps": predicted, "iterations": iterations + final.nit,
            "time_s": time.perf_counter() - started}
    final = dataclasses.replace(final, extra={**final.extra, "continuation": info})
    return final.raise_for_status() if throw else final
