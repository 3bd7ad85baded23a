"""Fast re-planning: compiled single shooting on a fixed RK4 grid (for closed-loop guidance).

On board, the optimal pass is re-solved every few seconds from the current state and energy with
the density model corrected from measurements (report §1, §3).  This is the same single-shooting
method as :mod:`.shooting` -- Newton on the co-states at the current energy, exact Jacobian --
with two changes that make one update take milliseconds:

* the integrator is a classical 4th-order Runge-Kutta scheme on a fixed energy grid (by default
  uniform in the time of the previous plan, where a pass has its boundary layers), differentiated
  exactly (the discrete sensitivities, by CasADi's AD), so Newton converges quadratically to the
  discrete solution;
* the whole map ``(x0, p0, grid, density factor) -> (z(e_i), d z(e2)/d p0)`` is generated as C
  code and compiled once per problem (cached on disk), and the density factor -- the ratio of
  the measured to the modelled density -- is a run-time input, so a changed estimate needs no
  rebuild.

The model is the one definition (:class:`~aeroassist.ocp.hamiltonian.OptimalControlModel` with a
symbolic density factor), so the re-plan solves the same necessary conditions as every other
solver.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..ocp.hamiltonian import OptimalControlModel
from ._core import clustered_grid, quiet_failures
from .result import Status, message_for

#: Where compiled re-planners are cached (override with the AEROASSIST_CACHE environment variable).
CACHE_DIR = Path(os.environ.get("AEROASSIST_CACHE",
                                Path(tempfile.gettempdir()) / "aeroassist-cache"))


@dataclass(frozen=True)
class ReplanResult:
    """One re-plan.  ``e`` (n,) and ``Z`` (4, n) sample the plan on its grid."""

    converged: bool
    status: Status
    message: str
    p0: np.ndarray
    nit: int
    residual: float
    e: np.ndarray
    Z: np.ndarray


class Replanner:
    """Compiled fixed-grid multiple shooting from an arbitrary current state (see module doc).

    The energy interval from the current energy to e2 is split into ``segments`` shooting
    intervals of ``steps / segments`` RK4 steps each; the unknowns are the co-states at the
    current energy and the state/co-state at the interior nodes, the equations continuity and the
    exit conditions.  ``segments = 1`` is single shooting, whose region of convergence is tiny
    here (a 1 % change of density from mid-pass already diverges), hence the default of 8.

    Parameters
    ----------
    problem : TransferProblem
        The nominal problem (model, vehicle, weights, exit state); the current state and energy
        and the density factor are given per call.
    steps : int
        RK4 steps from the current energy to e2 (a multiple of ``segments``).
    segments : int
        Shooting intervals.
    compiled : bool
        Generate C code and compile it with the system C compiler (cached in ``CACHE_DIR``); if
        no compiler works, fall back to CasADi's virtual machine (slower) and say so in
        :attr:`backend`.
    """

    def __init__(self, problem, *, steps: int = 160, segments: int = 8,
                 compiled: bool = True) -> None:
        if int(segments) != segments or segments < 1:
            raise ValueError(f"segments = {segments!r}: must be an integer >= 1")
        if int(steps) != steps or steps < 8 or steps % segments:
            raise ValueError(f"steps = {steps!r}: must be an integer >= 8 and a multiple of "
                             f"segments = {segments}")
        self.problem = problem
        self.steps = int(steps)
        self.segments = int(segments)
        self.target = np.array([problem.exit.speed_km_s, problem.exit.gamma_rad])
        self.e2 = problem.e2
        self._G = self._build()
        self.backend = "virtual machine"
        if compiled:
            try:
                self._G = self._compile(self._G)
                self.backend = "compiled C"
            except (OSError, RuntimeError, subprocess.CalledProcessError) as exc:
                self.backend = f"virtual machine (compilation failed: {exc})"

    # -- construction --------------------------------------------------------------------------
    def _build(self) -> ca.Function:
        k = ca.SX.sym("k")
        m = OptimalControlModel(self.problem, density_factor=k)
        self.model = m
        f = ca.Function("f", [m.e, m.z, k], [m.z_rates])
        self._u = ca.Function("u", [m.e, m.z, k], [m.C_star])
        z = ca.SX.sym("z", 4)
        ea, eb, kk = ca.SX.sym("ea"), ca.SX.sym("eb"), ca.SX.sym("kk")
        h = eb - ea
        k1 = f(ea, z, kk)
        k2 = f(ea + 0.5 * h, z + 0.5 * h * k1, kk)
        k3 = f(ea + 0.5 * h, z + 0.5 * h * k2, kk)
        k4 = f(eb, z + h * k3, kk)
        step = ca.Function("rk4", [z, ca.vertcat(ea, eb, kk)],
                           [z + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)])
        N, M = self.steps, self.segments
        n = N // M
        acc = step.mapaccum("rk4_acc", n)
        nodes = [ca.MX.sym(f"z{j}", 4) for j in range(M)]
        E = ca.MX.sym("E", 1, N + 1)
        K = ca.MX.sym("K")
        pieces, ends = [], []
        for j, zj in enumerate(nodes):
            Ej = E[:, j * n: (j + 1) * n + 1]
            X = acc(zj, ca.vertcat(Ej[:, :-1], Ej[:, 1:], ca.repmat(K, 1, n)))
            pieces.append(X)
            ends.append(X[:, -1])
        W = ca.vertcat(*nodes)
        ends_v = ca.vertcat(*ends)
        return ca.Function(
            "replan_shoot", [W, E, K],
            [ca.horzcat(nodes[0], *pieces), ends_v, ca.jacobian(ends_v, W)],
            ["W", "E", "K"], ["Z", "ends", "dends_dW"],
        )

    def _compile(self, G: ca.Function) -> ca.Function:
        key = hashlib.sha256(G.serialize().encode()).hexdigest()[:16]
        CACHE_DIR.mkdir(parents=True, exist_ok=True)
        lib = CACHE_DIR / f"replan_{key}.so"
        if not lib.exists():
            with tempfile.TemporaryDirectory() as tmp:
                src = Path(tmp) / f"replan_{key}.c"
                cg = ca.CodeGenerator(src.name, {"with_header": False})
                cg.add(G)
                cg.generate(tmp + os.sep)
                out = Path(tmp) / f"replan_{key}.so"
                cc = os.environ.get("CC", "gcc")
                subprocess.run([cc, "-O2", "-fPIC", "-shared", str(src), "-o", str(out), "-lm"],
                               check=True, capture_output=True)
                os.replace(out, lib)  # atomic: concurrent workers never load a partial file
        return ca.external(G.name(), str(lib))

    # -- grids -----------------------------------------------------------------------------------
    def default_grid(self, e0: float) -> np.ndarray:
        """Energies from ``e0`` to e2, clustered at both ends (no previous plan to follow)."""
        return e0 + (self.e2 - e0) * clustered_grid(self.steps + 1)

    def grid_from_plan(self, e0: float, e_plan, t_plan) -> np.ndarray:
        """Energies from ``e0`` to e2 uniform in the time of a previous plan (``e_plan``,
        ``t_plan`` increasing); the boundary layer of the exit gets its share of steps."""
        e_plan = np.asarray(e_plan, float)
        t_plan = np.asarray(t_plan, float)
        t0 = float(np.interp(e0, e_plan, t_plan))
        t = np.linspace(t0, t_plan[-1], self.steps + 1)
        grid = np.interp(t, t_plan, e_plan)
        grid[0], grid[-1] = e0, self.e2
        return np.maximum.accumulate(grid)

    def node_index(self) -> np.ndarray:
        """Grid indices of the shooting nodes (segment starts)."""
        return np.arange(self.segments) * (self.steps // self.segments)

    # -- evaluation ------------------------------------------------------------------------------
    def shoot(self, e_grid, W, density_factor: float = 1.0):
        """Integrate every segment from its node: ``Z`` (4, steps+1) (the first node, then each
        segment's steps; a segment's last point is its end, not the next node), the segment ends
        (4M,) and their Jacobian w.r.t. the nodes (4M, 4M)."""
        with quiet_failures():
            Z, ends, S = self._G(np.asarray(W, float), np.asarray(e_grid, float).reshape(1, -1),
                                 float(density_factor))
        return np.asarray(Z), np.asarray(ends).ravel(), np.asarray(S)

    def solve(
        self,
        e0: float,
        x0,
        guess,
        *,
        grid=None,
        density_factor: float = 1.0,
        tol: float = 1e-9,
        max_iter: int = 12,
    ) -> ReplanResult:
        """Newton on the co-states at ``e0`` (and the interior nodes) to reach the exit at e2.

        Parameters
        ----------
        e0 : float
            Current energy, km^2/s^2 (< e2).
        x0 : (V, gamma)
            Current speed (km/s) and flight-path angle (rad).
        guess : array (4, steps+1) or (2,)
            The previous plan's z = (V, gamma, p_V, p_gamma) on ``grid`` (its values at the nodes
            are the starting point), or just the co-states at ``e0``.
        grid : array (steps+1,), optional
            The energy grid from e0 to e2 (default :meth:`default_grid`).
        density_factor : float
            Ratio of the true to the modelled density (from the drag measurement).
        tol : float
            Tolerance on the scaled residual (continuity and the exit miss, scaled by
            (V_exit, 0.1 rad) and the co-state magnitudes).
        """
        if not e0 < self.e2:
            raise ValueError(f"e0 = {e0:g}: must be below e2 = {self.e2:g}")
        grid = self.default_grid(e0) if grid is None else np.asarray(grid, float)
        if grid.size != self.steps + 1:
            raise ValueError(f"grid: need {self.steps + 1} energies, got {grid.size}")
        M = self.segments
        idx = self.node_index()
        guess = np.asarray(guess, float)
        if guess.shape == (2,):  # co-states only: nodes from a first single pass
            W = np.empty((4, M))
            W[:2, 0], W[2:, 0] = x0, guess
            Z, _, _ = self.shoot_single(grid, W[:, 0], density_factor)
            W = Z[:, idx]
        else:
            W = guess[:, idx].copy()
        W[:2, 0] = x0
        scale = np.array([self.target[0], 0.1, 1.0, 1.0])
        pscale = np.maximum(np.max(np.abs(W[2:]), axis=1), 1e-6)
        scale[2:] = pscale
        sc = np.tile(scale, M)
        free = np.ones(4 * M, bool)
        free[:2] = False  # the current state is known

        def residual(ends, Wv):
            cont = ends[: 4 * (M - 1)] - Wv[4:]
            term = ends[4 * (M - 1): 4 * (M - 1) + 2] - self.target
            return np.concatenate([cont / sc[4:], term / scale[:2]])

        def jac(S):
            A = S.copy()
            A[: 4 * (M - 1), 4:] -= np.eye(4 * (M - 1))
            rows = np.concatenate([sc[4:], scale[:2]])
            A = A[: 4 * (M - 1) + 2][:, free] * (sc[free] / rows[:, None])
            return A

        w = W.T.ravel()
        status, detail, nit = Status.MAX_ITERATIONS, f"{max_iter} iterations", 0
        Z, ends, S = self.shoot(grid, w, density_factor)
        r = residual(ends, w)
        while True:
            if not np.all(np.isfinite(r)):
                status, detail = Status.INTEGRATION_FAILED, f"at iteration {nit}"
                break
            rn = float(np.max(np.abs(r)))
            if rn <= tol:
                status, detail = Status.SUCCESS, ""
                break
            if nit >= max_iter:
                break
            nit += 1
            try:
                dw = np.linalg.solve(jac(S), -r) * sc[free]
            except np.linalg.LinAlgError:
                status, detail = Status.SINGULAR_JACOBIAN, f"at iteration {nit}"
                break
            alpha, accepted = 1.0, False
            while alpha >= 1.0 / 64:
                wt = w.copy()
                wt[free] += alpha * dw
                Zt, et, St = self.shoot(grid, wt, density_factor)
                rt = residual(et, wt)
                if np.all(np.isfinite(rt)) and np.linalg.norm(rt) < np.linalg.norm(r):
                    w, Z, S, r, accepted = wt, Zt, St, rt, True
                    break
                alpha *= 0.5
            if not accepted:
                status, detail = Status.LINE_SEARCH_FAILED, f"at iteration {nit}"
                break
        res = float(np.max(np.abs(r))) if np.all(np.isfinite(r)) else float("inf")
        return ReplanResult(status == Status.SUCCESS, status, message_for(status, detail),
                            w[2:4].copy(), nit, res, grid, Z)

    def shoot_single(self, e_grid, z0, density_factor: float = 1.0):
        """Integrate from ``z0`` through all segments in sequence (no node jumps)."""
        M = self.segments
        n = self.steps // M
        W = np.zeros((4, M))
        W[:, 0] = z0
        for j in range(M):
            Z, _, _ = self.shoot(e_grid, W.T.ravel(), density_factor)
            if j + 1 < M:
                W[:, j + 1] = Z[:, (j + 1) * n]
        return Z, None, None

    def control(self, e, Z, density_factor: float = 1.0) -> np.ndarray:
        """C_L from the control law along a plan (arrays ``e`` (n,), ``Z`` (4, n))."""
        e = np.atleast_1d(np.asarray(e, float))
        return np.asarray(self._u(e[None, :], np.asarray(Z).reshape(4, -1),
                                  float(density_factor))).ravel()
