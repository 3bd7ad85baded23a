"""Single shooting on the initial co-states (the report's method, section 5).

The unknowns are ``p(e1) = (p_V, p_gamma)``; the residual is the miss of the exit state (28) after
integrating the state/co-state system forward from e1.  The Jacobian is exact: the variational
equations dz/dz0 are integrated with the trajectory (CVODES, tolerance 1e-12), not finite
differences of an adaptive integration.  Newton steps are damped by a backtracking line search on
the residual norm; a step whose integration fails (skip-out, dive) counts as a failed trial.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ._core import clustered_grid, default_scales, quiet_failures, scaled_system
from .result import Solution, Status
from .verification import assemble


@dataclass(frozen=True, slots=True)
class Shooting:
    """Single shooting strategy: ``Shooting(tol=1e-9, max_iter=50)``."""

    tol: float = 1e-9
    max_iter: int = 50
    grid: int = 8001

    name = "shooting"


class _Integrate:
    """Scaled forward integration with sensitivities; counts evaluations."""

    def __init__(self, sys) -> None:
        self.sys = sys
        self.F = sys.interval_integrator
        self.nfev = 0

    def __call__(self, zt0):
        self.nfev += 1
        try:
            with quiet_failures():
                zb, q, S = self.F(zt0, [0.0, 1.0])
        except RuntimeError:
            return None
        zb = np.asarray(zb).ravel()
        if not np.all(np.isfinite(zb)):
            return None
        return zb, np.asarray(q).ravel(), np.asarray(S)


def newton_shooting(sys, p0t, *, tol: float, max_iter: int):
    """Damped Newton on the scaled initial co-states ``p0t``; returns a dict of diagnostics."""
    integ = _Integrate(sys)
    zt0 = np.concatenate([sys.target_start, p0t])
    out = integ(zt0)
    if out is None:
        return {"status": Status.INTEGRATION_FAILED, "detail": "at the initial guess", "nit": 0,
                "nfev": integ.nfev, "zt0": zt0, "res": np.inf}
    r = out[0][:2] - sys.target_end
    nit = 0
    status, detail = Status.MAX_ITERATIONS, f"{max_iter} iterations"
    while True:
        rn = float(np.max(np.abs(r)))
        if rn <= tol:
            status, detail = Status.SUCCESS, ""
            break
        if nit >= max_iter:
            break
        nit += 1
        Jm = out[2][:2, 2:]
        try:
            dp = np.linalg.solve(Jm, -r)
        except np.linalg.LinAlgError:
            status, detail = Status.SINGULAR_JACOBIAN, f"at iteration {nit}"
            break
        alpha, accepted = 1.0, False
        rn2 = float(np.linalg.norm(r))
        while alpha >= 1.0 / 1024:
            trial = zt0.copy()
            trial[2:] += alpha * dp
            o2 = integ(trial)
            if o2 is not None:
                r2 = o2[0][:2] - sys.target_end
                if np.linalg.norm(r2) <= (1.0 - 1e-4 * alpha) * rn2:
                    zt0, out, r, accepted = trial, o2, r2, True
                    break
            alpha *= 0.5
        if not accepted:
            status, detail = Status.LINE_SEARCH_FAILED, f"at iteration {nit}, residual {rn:.3g}"
            break
    return {"status": status, "detail": detail, "nit": nit, "nfev": integ.nfev, "zt0": zt0,
            "res": float(np.max(np.abs(r)))}


def dense_from_initial(sys, zt0, n: int):
    """Integrate the scaled system from ``zt0`` and sample on a clustered grid of n points."""
    return sys.dense(zt0, 0.0, 1.0, n)


def solve_shooting(
    problem,
    guess,
    *,
    tol: float = 1e-9,
    max_iter: int = 50,
    grid: int = 8001,
    verify: bool = True,
    throw: bool = True,
) -> Solution:
    """Solve the TPBVP by single shooting from a guess of the initial co-states.

    Parameters
    ----------
    problem : TransferProblem
    guess : Solution, an object with ``e``, ``Z``, or array (2,)
        Initial co-states ``(p_V, p_gamma)`` at e1, or a trajectory to take them from.
    tol : float
        Tolerance on the scaled exit-state miss (V / V_entry and gamma / 0.1 rad).
    max_iter : int
        Newton iteration limit.
    grid : int
        Number of output samples (clustered at both ends).
    verify, throw : bool
        Run the time-domain verification; raise :class:`SolveError` on failure.

    Returns
    -------
    Solution
    """
    started = time.perf_counter()
    p0, Zg = _initial_costates(guess)
    D = default_scales(problem, Zg if Zg is not None else np.array([[0], [0], [p0[0]], [p0[1]]]))
    sys = scaled_system(problem, tuple(D))
    res = newton_shooting(sys, np.asarray(p0) / D[2:], tol=tol, max_iter=max_iter)
    converged = res["status"] == Status.SUCCESS
    try:
        e, Z, J, t = dense_from_initial(sys, res["zt0"], grid)
    except RuntimeError:
        e = sys.e_of_s(clustered_grid(2))
        Z = np.full((4, 2), np.nan)
        J = t = np.full(2, np.nan)
        converged = False
    sol = assemble(
        problem, method="shooting", e=e, Z=Z, J=J, t=t, converged=converged,
        status=res["status"], detail=res["detail"], nit=res["nit"], nfev=res["nfev"],
        residuals={"exit_state_scaled": res["res"]}, started=started, verify=verify,
    )
    return sol.raise_for_status() if throw else sol


def _initial_costates(guess):
    """(p0, Z or None) from a Solution, a dense guess or a bare co-state vector."""
    if isinstance(guess, Solution):
        return np.asarray(guess.p0, float), np.vstack([guess.trajectory[k] for k in
                                                       ("V", "gamma", "p_V", "p_gamma")])
    if hasattr(guess, "Z"):
        Z = np.asarray(guess.Z, float)
        return Z[2:, 0].copy(), Z
    p0 = np.asarray(guess, dtype=float).ravel()
    if p0.shape != (2,) or not np.all(np.isfinite(p0)):
        raise ValueError("guess: need initial co-states (p_V, p_gamma) as 2 finite numbers")
    return p0, None
