"""``solve(problem)``: the one entry point of the indirect method."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .collocation import solve_collocation
from .continuation import continue_to
from .dispatch import (
    METHODS,
    Auto,
    check_limits,
    normalise,
    run,
    solve_limited,
    strategy,
)
from .engine import solve_engine
from .multiple_shooting import solve_multiple_shooting
from .result import TRAJECTORY_KEYS, Solution, SolveError, Status, message_for

__all__ = ["METHODS", "Auto", "automatic_guess", "solve"]


def solve(
    problem,
    *,
    method="auto",
    guess=None,
    tol: float | None = None,
    nodes: int = 16,
    verify: bool = True,
    throw: bool = True,
    **options,
) -> Solution:
    """Solve the optimal pass of ``problem`` from the necessary conditions (report section 4).

    Parameters
    ----------
    problem : TransferProblem
    method : str or strategy
        A name, or a frozen strategy object whose fields are that method's options --
        ``Auto()``, ``Engine(degree=5)``, ``MultipleShooting(nodes=16)``,
        ``Collocation(tol=1e-7)``, ``Shooting()``, or ``Direct(...)`` (the direct method, with
        ``guess`` as its initial guess).  The indirect methods by name: ``"auto"`` (default)
        is the compiled engine, with multiple shooting and then collocation when it does not
        converge from the guess; ``"engine"`` is the
        compiled Radau collocation (:mod:`.engine`; a warm start from its own Solution re-uses
        the compiled code and the mesh).
    guess : Solution or trajectory or co-states, optional
        A starting point.  Without one (``"auto"`` and ``"engine"``), the engine first tries a
        cheap start (:func:`_quick_solve`: one coarse scan of the co-states, or a coarse direct
        solve with control bounds); when that gives no verified pass, :func:`automatic_guess`
        finds one: a structured search on the initial co-states, and, failing that,
        continuation from a related problem that the search can solve (the same problem
        without control bounds, then the report's case).
    tol : float, optional
        The method's tolerance (defaults: 1e-7 collocation residual, 1e-9 scaled shooting miss,
        1e-10 multiple-shooting residual).
    nodes : int
        Multiple-shooting intervals.
    verify : bool
        Re-integrate in the time domain and check dH/de (a Solution is successful only if these
        pass).
    throw : bool
        Raise :class:`~aeroassist.solvers.result.SolveError` when the solve fails (default), or
        return the failed Solution with its diagnostics.

    Returns
    -------
    Solution

    Notes
    -----
    A problem with an orbit-plane change (``problem.plane.delta_i_rad > 0``) goes to
    :func:`aeroassist.planechange.solve_plane_change` (method "auto" only).
    """
    if getattr(problem, "plane", None) is not None and problem.plane.delta_i_rad > 0.0:
        name = method if isinstance(method, str) else strategy(method)[0]
        if name != "auto":
            raise ValueError(f"method = {method!r}: a plane change (plane.delta_i_rad > 0) is "
                             f"solved by method 'auto' (aeroassist.planechange)")
        from ..planechange import solve_plane_change

        return solve_plane_change(problem, verify=verify, throw=throw)
    if not isinstance(method, str) and strategy(method)[0] == "direct":
        return method.solve(problem, initial_guess=guess, throw=throw)
    method, nodes, tol, options = normalise(method, nodes=nodes, tol=tol, options=options)
    check_limits(problem, method)
    if problem.limits.any:
        return solve_limited(problem, guess=guess, throw=throw)
    started = time.perf_counter()
    auto = guess is None
    if auto and method in ("auto", "engine") and set(options) <= {"opts"}:
        # the cheap cold path: the compiled engine from a coarse one-line scan of the co-states
        # (initial_guess.quick) or a coarse direct solve; the full path below when it does not
        # give a verified pass
        sol = _quick_solve(problem, verify=verify, tol=tol, **options)
        if sol is not None:
            sol = dataclasses.replace(sol, solve_time_s=time.perf_counter() - started,
                                      extra={**sol.extra, "automatic_guess": "quick"})
            return sol.raise_for_status() if throw else sol
    if auto:
        try:
            guess = automatic_guess(problem, method=method, nodes=nodes, verify=verify,
                                    **options)
        except SolveError as exc:
            if throw:
                raise
            return dataclasses.replace(exc.solution, solve_time_s=time.perf_counter() - started)
        if isinstance(guess, Solution) and guess.method != "direct":
            # continuation produced the target's solution already (with nodes, verify and the
            # options; a tolerance of the caller's is met by the final solve below)
            if (tol is None and (guess.method == method or method == "auto")) or not guess.success:
                guess = dataclasses.replace(guess, solve_time_s=time.perf_counter() - started)
                return guess.raise_for_status() if throw else guess
    sol = run(problem, guess, method, tol=tol, nodes=nodes, verify=verify, options=options)
    if auto:  # the reported solve time includes finding the initial guess
        sol = dataclasses.replace(sol, solve_time_s=time.perf_counter() - started,
                                  extra={**sol.extra, "automatic_guess": True})
    return sol.raise_for_status() if throw else sol


#: Solutions of problems without control bounds found by the automatic guess, reused as the
#: starting point of continuation when the same problem is solved with bounds.
_BASE_SOLUTIONS: dict = {}
_BASE_LIMIT = 32


def _base_solution(base):
    """A solution of ``base`` (no control bounds) from the search, cached for later continuation."""
    from .initial_guess import search

    if base in _BASE_SOLUTIONS:
        return _BASE_SOLUTIONS[base]
    found = search(base)
    sol = None
    for g in found:
        sol = _polish(base, g)
        if sol.status == Status.SUCCESS:
            break
    if sol is not None and sol.status == Status.SUCCESS:
        if len(_BASE_SOLUTIONS) >= _BASE_LIMIT:
            _BASE_SOLUTIONS.pop(next(iter(_BASE_SOLUTIONS)))
        _BASE_SOLUTIONS[base] = sol
        return sol
    return None


#: How far (in C_L at entry) the quick path's solution may lie from the scan's C0: within the
#: first pair of the full search's C0 grid (0.25 apart), the pair the search examines first.
_QUICK_C0_RANGE = 0.25


#: The quick path's direct guess for problems with control bounds: one coarse NLP, no mesh
#: refinement, no lift-form polish, unverified (0.26 s CPU against 2.9 s for the default
#: ``solve_direct`` on C_L in [-1, 1]); the engine takes it from there.
_QUICK_DIRECT = dict(mesh=20, refine=False, polish=False, verify=False, ipopt_tol=1e-6)


def _quick_solve(problem, *, verify: bool, tol, **options):
    """The cheap cold path of :func:`solve`: the compiled engine from a cheap guess, or None.

    Without control bounds, the guesses are :func:`~.initial_guess.quick`'s candidates, and a
    Solution counts when its C_L at entry is within ``_QUICK_C0_RANGE`` of the scan's C0 (the
    extremal the full search would meet first); only where :func:`automatic_guess` would start
    with that search itself (not a relative of the report's exponential family, whose cold
    path follows the family first and can end it with FAMILY_ENDS).  With bounds, the guess is
    a coarse direct solve (``_QUICK_DIRECT``), as :func:`automatic_guess` starts with the
    direct method there.  The first successful (with ``verify``, verified) Solution is
    returned; None sends the caller down the full path.
    """
    from ..models.atmosphere import ExponentialAtmosphere
    from ..problem import TransferProblem
    from .direct import Direct
    from .initial_guess import quick

    kw = dict(verify=verify, throw=False, **options)
    if tol is not None:
        kw["tol"] = tol
    if problem.cl_bounds is not None:
        direct = Direct(**_QUICK_DIRECT).solve(problem, throw=False)
        if not direct.success:
            return None
        sol = solve_engine(problem, direct, **kw)
        return sol if sol.success else None
    report = TransferProblem.report_case(problem.cost.c2bar, c1=problem.cost.c1bar)
    if report != problem and isinstance(problem.atmosphere, ExponentialAtmosphere):
        return None
    C0 = 2.0
    for g in quick(problem, C0_center=C0):
        sol = solve_engine(problem, g, **kw)
        if sol.success and abs(sol.trajectory["C_L"][0] - C0) <= _QUICK_C0_RANGE:
            return sol
    return None


def _polish(problem, guess):
    """Multiple shooting from a guess, collocation if that fails (no verification)."""
    sol = solve_multiple_shooting(problem, guess, verify=False, throw=False)
    if sol.status != Status.SUCCESS:
        sol = solve_collocation(problem, guess, verify=False, throw=False)
    return sol


def automatic_guess(problem, *, method: str = "auto", **final_options):
    """A starting point for ``problem`` that needs nothing from the user.

    Without control bounds: the structured co-state search (:mod:`.initial_guess`); for the
    report's exponential atmosphere with other parameters, first a cheap arclength continuation
    from the report's case (a fold or end of that family met on the way ends the solve with
    FAMILY_ENDS, see :func:`~.continuation.continue_to`).  With bounds: the direct method's
    solution (states and co-states from the NLP multipliers; the bounded NLP is well posed),
    then continuation from the same problem without bounds (whose solution is found by the
    search and cached) with a budget of one failed step, then the search on the bounded problem
    itself, then the continuation without budget.  Last resort: continuation from the report's
    case with the same weights.  Returns a trajectory guess, or the continued Solution of
    ``problem`` itself (solved with ``final_options``, e.g. ``nodes``, ``verify``, as
    :func:`solve` takes them); raises :class:`SolveError` with FAMILY_ENDS if a continuation met
    a fold or an end of its family, and NO_INITIAL_GUESS if nothing works.
    """
    from ..models.atmosphere import ExponentialAtmosphere
    from ..problem import TransferProblem
    from .initial_guess import search

    final = "multiple-shooting" if method == "auto" else method
    family_end = None  # a continuation that met a fold or an end of its family: the verdict

    def ended(sol) -> bool:
        nonlocal family_end
        if sol.status == Status.FAMILY_ENDS and family_end is None:
            family_end = sol
        return sol.status == Status.SUCCESS

    report = TransferProblem.report_case(problem.cost.c2bar, c1=problem.cost.c1bar)
    related = report.with_cl_bounds(None, None) != problem.with_cl_bounds(None, None)
    if problem.cl_bounds is None:
        if related and isinstance(problem.atmosphere, ExponentialAtmosphere):
            # the report's model with other parameters: follow the report's family first (a
            # cheap arclength continuation, four failed steps in a row allowed: towards the fold
            # at beta = 6.91 km two in a row occur three times); a fold or an end of that
            # family met on the way is the verdict (the search would spend a minute finding
            # nothing there)
            base = _base_solution(report)
            if base is not None:
                sol = continue_to(base, problem, method=final, max_failures=4, throw=False,
                                  **final_options)
                if ended(sol):
                    return sol
                if family_end is not None:
                    raise SolveError(family_end)
        found = search(problem)
        if found:
            return found[0]
    else:
        # The direct method (well posed with bounds) gives states and multiplier co-states from
        # a generic start in a few seconds; then a cheap continuation from the cached unbounded
        # solution, the search on the bounded problem, continuation without a failure budget.
        from .direct import solve_direct

        direct = solve_direct(problem, throw=False)
        if direct.status == Status.RELAXED_CONTROL:
            # a relaxed (chattering) optimum: no C_L(e) attains it, so no extremal of the
            # minimum principle exists for the indirect methods to converge to -- the verdict
            raise SolveError(direct)
        # A converged pass is a good start even when the minimum-principle check on its open
        # side failed (DEGENERATE_CONTROL): the indirect method converges to that extremal and
        # its own check gives the verdict.
        if direct.success or direct.status == Status.DEGENERATE_CONTROL:
            return direct
        base = _base_solution(problem.with_cl_bounds(None, None))
        if base is not None:
            sol = continue_to(base, problem, method=final, max_failures=1, throw=False,
                              **final_options)
            if ended(sol):
                return sol
        found = search(problem)
        if found:
            return found[0]
        if base is not None and family_end is None:
            sol = continue_to(base, problem, method=final, throw=False, **final_options)
            if ended(sol):
                return sol
    detail = ""
    if related and family_end is None:
        base = _base_solution(report)
        if base is not None:
            # A budget of failed steps: from the report's case to a real atmosphere (NRLMSIS,
            # US 1976 with the report's states) the family of passes ends near lambda = 0.09,
            # and each failed step costs 3-37 s CPU (its collocation fallback): without it the
            # solve ran for minutes before saying anything.
            # Natural-parameter steps: the report's own family was followed by the arclength
            # above (exponential models); across atmosphere models the arclength path would
            # spend its 200 steps where the budget of failed steps is the point.
            sol = continue_to(base, problem, method=final, max_failures=_LAST_RESORT_FAILURES,
                              arclength=False, throw=False, **final_options)
            if ended(sol):
                return sol
            info = sol.extra.get("continuation", {})
            path = info.get("path", [0.0])
            detail = (f"; continuation from the report's case stopped at lambda = "
                      f"{path[-1]:.3g} of 1 after {info.get('steps', 0)} steps")
    # the verdict of a continuation that met a fold or an end of its family, if one did
    raise SolveError(family_end if family_end is not None
                     else _no_guess(problem, method, detail))


#: Failed steps allowed to the last-resort continuation from the report's case.
_LAST_RESORT_FAILURES = 4


def _no_guess(problem, method, detail=""):
    nan2 = np.full(2, np.nan)
    return Solution(
        success=False, status=Status.NO_INITIAL_GUESS,
        message=message_for(Status.NO_INITIAL_GUESS,
                            "the co-state search and continuation from related problems failed"
                            + detail),
        method=method, nit=0, nfev=0, residuals={}, cost=float("nan"),
        trajectory=dict.fromkeys(TRAJECTORY_KEYS, nan2),
        verification={}, problem=problem,
    )
