"""The direct method: Radau collocation of the energy-domain problem, solved with IPOPT.

An independent route to the optimum of report section 3, and the method for what the indirect
solvers handle badly: path constraints on the state, bounded controls, and the min-max problem of
the lowest peak heating rate.

Transcription
-------------
The energy interval ``[e1, e2]`` is mapped to ``tau in [0, 1]`` and cut into intervals (the mesh);
on each, the state ``x = (V, gamma)`` is a polynomial of degree ``d`` through its value at the
interval start and at the ``d`` flipped Legendre-Gauss-Radau points (the last one is the interval
end), and the dynamics ``x' = f(e, x, C_L)`` of the :class:`~aeroassist.dynamics.energy_domain.
EnergyModel` -- the single symbolic definition, called here on the NLP variables -- are imposed at
the Radau points (order ``2d - 1`` at the mesh points).  The cost (32) is the Radau quadrature of
the model's running cost.  States are scaled by the entry speed and flight-path angle, the cost by
the cost of the initial guess; the mesh is clustered at both ends, where the density is small and
``V, gamma`` change fast per unit of ``e`` (the vehicle climbs ~8 km in the last 0.1 of ``e``), and
refined where the collocation defect between the Radau points is large or ``C_L`` changes fast,
until ``J`` changes by less than ``tol``.  The NLP derivatives are exact: each interval is one
CasADi SX function, mapped over the mesh, whose gradient, Jacobian and Hessian blocks are
assembled into the sparse NLP derivatives (so building an NLP costs ~0.1 s at any mesh size).

Two control parametrisations
----------------------------
The energy-domain rates and running cost depend on the control only through ``w1 = 1/C_D`` and
``w2 = C_L/C_D`` (every term of (20)-(21) and (32) is independent of ``C_L`` or proportional to one of
them), and the Hamiltonian (36) is linear in ``(w1, w2)``.  As ``C_L`` runs over the reals, ``(w1,
w2)`` runs over the ellipse ``C_D0 w1^2 + K w2^2 = w1`` (the origin is ``|C_L| -> inf``).  The NLP in
``C_L`` therefore has, at *every* collocation point, a local minimiser of H that is not the global
one (a bound of the admissible interval, or ``|C_L| -> inf``), and IPOPT from a generic start
parks some points there: a combinatorial family of spurious local minima (J = 21..38 for c2bar = 1
with ``|C_L| <= 1`` on different meshes, against 14.04 for the true optimum), and, without bounds,
divergence to ``|C_L| ~ 1e3..1e13``.  So the solve has two phases:

1. **hodograph form** (robust): the controls are ``(w1, w2)`` scaled, constrained to the *filled*
   ellipse cut by the chord between the points of the C_L bounds -- the convex hull of the
   admissible hodograph.  H is linear in them, so at each point its minimiser over this convex set
   is unique and lies on the admissible arc; the spurious minima disappear.  The decomposition
   ``f = f0 + f1 w1 + f2 w2`` is *derived* from the model (evaluated at ``C_L = 0, +-1``) and
   checked to be exact, not typed.
2. **lift form** (polish): the same NLP in ``C_L`` on the final mesh, warm-started from phase 1 with
   a small barrier parameter, so the result is an exact solution of the classical problem
   (``C_L`` on the drag polar), with its multipliers.

The unbounded problem has no minimiser for a direct method
----------------------------------------------------------
``c1bar V^3 / C_D`` decreases as ``|C_L| -> inf``: infinite drag dissipates the energy at once at
the entry altitude, and the infimum of J (~2.2 for c2bar = 1) is approached by ever larger
``|C_L|``, not attained.  The report's trajectory is a *strict local* minimum (reduced Hessian
positive definite, smallest eigenvalue ~2e-4 on a 100-interval mesh -- weak).  For a problem
without C_L bounds the direct method therefore imposes a trust bound ``|C_L| <= cl_trust`` (3 by
default, well above the report's max of 2.02).  If the trust bound is inactive at the solution,
the solution is a local minimum of the unbounded problem; if it is active, the solve ends with
``Status.DEGENERATE_CONTROL`` (the unbounded problem has no finite minimiser near it).

Co-state estimates
------------------
With CasADi's Lagrangian ``f + lam^T g`` and the defects ``sum_j C_jr x_j - h f_r`` (scaled), the
defect multipliers of the Radau points estimate the co-states of (35):
``p(e_r) = -lam_r J_ref / (B_r x_scale)`` (``B_r`` the Radau weights), and the multiplier ``nu`` of
the initial condition gives ``p(e1) = -nu J_ref / x_scale`` (the sensitivity of the optimal cost to
the entry state, which is what p(e1) is).  On constrained arcs the estimates are those of the
directly adjoined state constraints.

References
----------
Report sections 2-5 (eqs. 20-21, 29, 32, 35, 36).  D. Garg et al., "Direct trajectory
optimization and costate estimation of finite-horizon and infinite-horizon optimal control problems
using a Radau pseudospectral method", Comput. Optim. Appl. 49 (2011) 335-358.  J. T. Betts,
*Practical Methods for Optimal Control Using Nonlinear Programming*, 2nd ed., SIAM 2010, ch. 4
(mesh refinement).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..dynamics.energy_domain import energy_model
from ..dynamics.time_domain import EnergySchedule, simulate
from .result import Solution, SolveError, Status, message_for

__all__ = [
    "Direct",
    "VerificationTolerances",
    "add_direct_arguments",
    "direct_from_args",
    "min_peak_qdot",
    "solve_direct",
]


# =============================================================================================
# Options
# =============================================================================================
@dataclass(frozen=True, slots=True)
class VerificationTolerances:
    """Limits on the time-domain re-integration of the found C_L(e).

    ``exit_V_km_s`` and ``exit_gamma_rad`` bound the miss of the exit state; ``path_relative``
    bounds the relative violation of each path limit along the re-integration (0.5 %).
    """

    exit_V_km_s: float = 2e-4
    exit_gamma_rad: float = 2e-4
    path_relative: float = 5e-3


@dataclass(frozen=True, slots=True)
class Direct:
    """The direct method: ``Direct(mesh=60, degree=3, tol=1e-8).solve(problem)``.

    Parameters
    ----------
    mesh : int or sequence of float
        Initial mesh: a number of intervals (clustered at both ends), or the mesh points in
        ``tau = (e - e1)/(e2 - e1)``, from 0 to 1, increasing.
    degree : int
        Radau points per interval (1..8).
    tol : float
        Mesh refinement stops when the relative change of J between two meshes is below ``tol``
        and no interval's estimated defect exceeds ``defect_tol``.
    defect_tol : float
        Largest admissible estimated local error per interval (scaled states).
    control_change : float
        An interval in which C_L changes by more than this between Radau points is split.
    refine : bool
        Refine the mesh (otherwise solve on the initial mesh only).
    max_intervals : int
        Mesh size limit (``Status.MESH_LIMIT`` if reached before ``tol``).
    max_refinements : int
        Limit on the number of refinement passes.
    cl_trust : float
        ``|C_L| <= cl_trust`` imposed on problems without C_L bounds (see the module notes); must
        be inactive at the solution.
    altitude_window_km : (float, float)
        The NLP keeps every altitude in ``[lo, top + hi]`` km (inactive at any sensible solution),
        so the exponential never overflows during the iterations.
    ipopt_tol, max_iter : float, int
        IPOPT's tolerance and iteration limit per NLP.
    polish : bool
        Finish with the lift form (exact C_L on the drag polar) warm-started from the hodograph
        form.
    verify : bool
        Re-integrate in the time domain (a Solution is successful only if this passes).
    tolerances : VerificationTolerances
    ipopt_options : tuple of (name, value)
        Further IPOPT options.
    """

    mesh: int | tuple[float, ...] = 60
    degree: int = 3
    tol: float = 1e-8
    defect_tol: float = 1e-7
    control_change: float = 0.05
    refine: bool = True
    max_intervals: int = 1000
    max_refinements: int = 12
    cl_trust: float = 3.0
    altitude_window_km: tuple[float, float] = (20.0, 40.0)
    ipopt_tol: float = 1e-10
    max_iter: int = 3000
    polish: bool = True
    verify: bool = True
    tolerances: VerificationTolerances = field(default_factory=VerificationTolerances)
    ipopt_options: tuple[tuple[str, Any], ...] = ()

    name = "direct"

    def __post_init__(self) -> None:
        if isinstance(self.mesh, (int, np.integer)):
            if int(self.mesh) < 2:
                raise ValueError(f"direct.mesh = {self.mesh}: need at least 2 intervals")
        else:
            m = np.asarray(self.mesh, dtype=float)
            if (m.ndim != 1 or m.size < 3 or not np.all(np.diff(m) > 0)
                    or abs(m[0]) > 1e-12 or abs(m[-1] - 1.0) > 1e-12):
                raise ValueError("direct.mesh: mesh points must increase from 0 to 1 (>= 3 points)")
            object.__setattr__(self, "mesh", tuple(float(x) for x in m))
        if not 1 <= int(self.degree) <= 8:
            raise ValueError(f"direct.degree = {self.degree}: must be in 1..8")
        for name in ("tol", "defect_tol", "control_change", "ipopt_tol", "cl_trust"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"direct.{name} = {v!r}: must be a finite number > 0")
        if int(self.max_intervals) < 2 or int(self.max_iter) < 1 or int(self.max_refinements) < 0:
            raise ValueError("direct: max_intervals >= 2, max_iter >= 1, max_refinements >= 0")
        lo, hi = self.altitude_window_km
        if not (0.0 <= lo and hi > 0.0):
            raise ValueError("direct.altitude_window_km: need (lo >= 0, hi > 0)")

    def solve(self, problem, *, initial_guess=None, minimize_peak_qdot: bool = False,
              throw: bool = True) -> Solution:
        """Solve ``problem``; see :func:`solve_direct`."""
        sol = _DirectSolve(self, problem, minimize_peak_qdot).run(initial_guess)
        if throw and not sol.success:
            raise SolveError(sol)
        return sol


def solve_direct(
    problem,
    *,
    mesh: int | Sequence[float] = 60,
    degree: int = 3,
    tol: float = 1e-8,
    refine: bool = True,
    initial_guess=None,
    minimize_peak_qdot: bool = False,
    throw: bool = True,
    **options,
) -> Solution:
    """Solve the optimal pass of ``problem`` by direct collocation (energy domain, IPOPT).

    Parameters
    ----------
    problem : TransferProblem
        Its C_L bounds and path limits (``problem.limits``: heating rate, load factor, dynamic
        pressure, minimum altitude) are imposed at every collocation point.
    mesh, degree, tol, refine :
        See :class:`Direct`.
    initial_guess : Solution or mapping, optional
        A Solution of any method, or arrays ``{"e", "V", "gamma", "C_L"}`` (shape (n,), ``e``
        increasing; ``p_V, p_gamma`` optional).  Default: a generic guess built from the boundary
        states only (no indirect solution needed).
    minimize_peak_qdot : bool
        Solve the min-max problem instead: the lowest peak heating rate of any admissible pass
        (the other limits and the C_L bounds still apply).  The result's ``extra
        ["min_peak_qdot_w_cm2"]`` holds it; ``cost`` is still J (32) of that pass.
    throw : bool
        Raise :class:`~aeroassist.solvers.result.SolveError` unless the solve succeeded (converged,
        mesh converged and verified); with False the failed Solution is returned.
    **options :
        Further fields of :class:`Direct` (``cl_trust``, ``max_intervals``, ``tolerances``, ...).

    Returns
    -------
    Solution
        ``trajectory`` at ``e1`` and every Radau point (``e, t, V, gamma, C_L, p_V, p_gamma,
        altitude_km, qdot_w_cm2, load_g, dynamic_pressure_kpa``); ``p_V, p_gamma`` are the NLP
        multiplier estimates; ``nit`` the IPOPT iterations over all meshes; ``extra["constraints"]``
        the limits with their active ``e`` ranges; ``extra["mesh"]`` the final mesh;
        ``verification`` the time-domain re-integration.
    """
    mesh_opt = mesh if isinstance(mesh, (int, np.integer)) else tuple(mesh)
    strategy = Direct(mesh=mesh_opt, degree=degree, tol=tol, refine=refine, **options)
    return strategy.solve(problem, initial_guess=initial_guess,
                          minimize_peak_qdot=minimize_peak_qdot, throw=throw)


def min_peak_qdot(problem, **kwargs) -> Solution:
    """The lowest peak heating rate of any admissible pass (``solve_direct(...,
    minimize_peak_qdot=True)``); the value is ``extra["min_peak_qdot_w_cm2"]``."""
    return solve_direct(problem, minimize_peak_qdot=True, **kwargs)


# =============================================================================================
# Radau collocation tables
# =============================================================================================
class _Radau:
    """Flipped Legendre-Gauss-Radau collocation on [0, 1] with ``d`` points (the last is 1).

    ``tau`` (d+1,) = (0, tau_1..tau_d); ``C`` (d+1, d): ``C[j, r] = l_j'(tau_r)`` of the state
    basis; ``A`` (d, d): ``int_0^{tau_r}`` of the control-degree interpolant through tau_1..tau_d;
    ``B = A[-1]`` the quadrature weights.
    """

    def __init__(self, d: int) -> None:
        self.d = d
        self.tau = np.r_[0.0, np.asarray(ca.collocation_points(d, "radau"), dtype=float)]
        self._state_polys = [np.polyfit(self.tau, np.eye(d + 1)[j], d) for j in range(d + 1)]
        self._ctrl_polys = ([np.polyfit(self.tau[1:], np.eye(d)[j], d - 1) for j in range(d)]
                            if d > 1 else [np.array([1.0])])
        self.C = np.array([np.polyval(np.polyder(p), self.tau[1:]) for p in self._state_polys])
        A = np.zeros((d, d))
        for j, p in enumerate(self._ctrl_polys):
            P = np.polyint(p)
            A[:, j] = np.polyval(P, self.tau[1:]) - np.polyval(P, 0.0)
        self.A = A
        self.B = A[-1].copy()

    def state_basis(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Values and derivatives (len(s), d+1) of the state basis at ``s``."""
        s = np.asarray(s, dtype=float)
        val = np.stack([np.polyval(p, s) for p in self._state_polys], axis=-1)
        der = np.stack([np.polyval(np.polyder(p), s) for p in self._state_polys], axis=-1)
        return val, der

    def control_basis(self, s: np.ndarray) -> np.ndarray:
        """Values (len(s), d) of the control interpolant's basis at ``s``."""
        s = np.asarray(s, dtype=float)
        return np.stack([np.polyval(p, s) for p in self._ctrl_polys], axis=-1)


def clustered_mesh(n: int) -> np.ndarray:
    """``n`` intervals on [0, 1] clustered at both ends (cosine spacing blended with uniform)."""
    s = np.linspace(0.0, 1.0, int(n) + 1)
    return 0.25 * s + 0.75 * 0.5 * (1.0 - np.cos(np.pi * s))


# =============================================================================================
# A block-structured NLP with assembled exact derivatives
# =============================================================================================
class _BlockNLP:
    """``min sum_k q(z_k)  s.t.  lbg <= [c(z_1); ...; c(z_N); A w] <= ubg``, ``z_k = w[idx[k]]``.

    ``phi(z, a, p) -> (c, q)`` is an SX function of one interval's variables ``z`` (nz,), its data
    ``a`` (per-interval column of ``data``) and the global parameters ``p``.  The gradient, the
    Jacobian and the upper triangle of the Lagrangian Hessian are evaluated per block by mapped SX
    functions and assembled with constant sparse matrices, so the cost of building the NLP does not
    grow with the mesh.
    """

    def __init__(self, phi: ca.Function, idx: np.ndarray, data: np.ndarray, nw: int,
                 A: ca.DM | None = None) -> None:
        idx = np.asarray(idx, dtype=int)
        N, nz = idx.shape
        nc = phi.size1_out(0)
        npar = phi.size1_in(2)
        self.N, self.nz, self.nc, self.nw = N, nz, nc, nw
        z = ca.SX.sym("z", nz)
        a = ca.SX.sym("a", phi.size1_in(1))
        p = ca.SX.sym("p", npar)
        lam = ca.SX.sym("lam", nc)
        sig = ca.SX.sym("sig")
        c, q = phi(z, a, p)
        hess = ca.hessian(sig * q + ca.dot(lam, c), z)[0]
        iu, ju = np.triu_indices(nz)
        hu = ca.vertcat(*[hess[i, j] for i, j in zip(iu, ju)])
        m_cq = ca.Function("blk", [z, a, p], [c, q]).map(N)
        m_gq = ca.Function("blk_grad", [z, a, p], [q, ca.gradient(q, z)]).map(N)
        m_jc = ca.Function("blk_jac", [z, a, p], [c, ca.vec(ca.densify(ca.jacobian(c, z)))]).map(N)
        m_h = ca.Function("blk_hess", [z, a, p, sig, lam], [hu]).map(N)
        A = ca.DM(0, nw) if A is None else ca.DM(A)
        self.ng = N * nc + A.size1()
        W = ca.MX.sym("x", nw)
        P = ca.MX.sym("p", npar)
        LF = ca.MX.sym("lam_f")
        LG = ca.MX.sym("lam_g", self.ng)
        Z = ca.reshape(W[idx.ravel().tolist()], nz, N)
        D = ca.DM(np.asarray(data, dtype=float).reshape(-1, N))
        C, Q = m_cq(Z, D, P)
        f = ca.sum2(Q)
        g = ca.vertcat(ca.vec(C), ca.mtimes(A, W))
        # gradient: scatter-add of the block gradients
        Ag = ca.DM(ca.Sparsity.triplet(nw, N * nz, idx.ravel().tolist(),
                                       np.arange(N * nz).tolist()), 1.0)
        Q1, GQ = m_gq(Z, D, P)
        grad = ca.mtimes(Ag, ca.vec(GQ))
        # Jacobian: each block entry is one nonzero (constraint rows belong to one block)
        kk, ii, jj = np.meshgrid(np.arange(N), np.arange(nc), np.arange(nz), indexing="ij")
        src = (kk * nc * nz + jj * nc + ii).ravel()
        rows = np.r_[(kk * nc + ii).ravel(), np.asarray(A.sparsity().get_triplet()[0], int)
                     + N * nc]
        cols = np.r_[idx[kk.ravel(), jj.ravel()], np.asarray(A.sparsity().get_triplet()[1], int)]
        spJ, mapping = ca.Sparsity.triplet(self.ng, nw, rows.tolist(), cols.tolist(), True)
        order = np.empty(spJ.nnz(), dtype=int)
        order[np.asarray(mapping, dtype=int)] = np.arange(len(mapping))
        C1, JC = m_jc(Z, D, P)
        vals = ca.vertcat(ca.vec(JC)[src.tolist()], ca.DM(A.nonzeros()))
        jac = ca.MX(spJ, vals[order.tolist()])
        # Hessian (upper triangle): sum of the blocks' entries that land on the same nonzero
        nu = len(iu)
        kk2, uu = np.meshgrid(np.arange(N), np.arange(nu), indexing="ij")
        gi = idx[kk2.ravel(), iu[uu.ravel()]]
        gj = idx[kk2.ravel(), ju[uu.ravel()]]
        spH, mapping = ca.Sparsity.triplet(nw, nw, np.minimum(gi, gj).tolist(),
                                           np.maximum(gi, gj).tolist(), True)
        Ah = ca.DM(ca.Sparsity.triplet(spH.nnz(), N * nu, list(mapping),
                                       (kk2 * nu + uu).ravel().tolist()), 1.0)
        HB = m_h(Z, D, P, LF, ca.reshape(LG[: N * nc], nc, N))
        hessian = ca.MX(spH, ca.mtimes(Ah, ca.vec(HB)))
        self.W, self.P, self.f, self.g = W, P, f, g
        self.fg = ca.Function("nlp_fg", [W, P], [f, g])
        self._grad = ca.Function("nlp_grad_f", [W, P], [Q1 @ np.ones((N, 1)), grad],
                                 ["x", "p"], ["f", "grad_f_x"])
        self._jac = ca.Function("nlp_jac_g", [W, P], [ca.vertcat(ca.vec(C1), ca.mtimes(A, W)), jac],
                                ["x", "p"], ["g", "jac_g_x"])
        self._hess = ca.Function("nlp_hess_l", [W, P, LF, LG], [hessian],
                                 ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])

    def solver(self, ipopt: dict) -> ca.Function:
        nlp = {"x": self.W, "p": self.P, "f": self.f, "g": self.g}
        opts = {"grad_f": self._grad, "jac_g": self._jac, "hess_lag": self._hess,
                "print_time": False, "error_on_fail": False, "ipopt": ipopt}
        return ca.nlpsol("direct", "ipopt", nlp, opts)
