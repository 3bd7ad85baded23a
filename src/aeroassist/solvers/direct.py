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
the J of the previous NLP.  The mesh is clustered at both ends, where the density is small and
``V, gamma`` change fast per unit of ``e`` (the vehicle climbs ~8 km in the last 0.1 of ``e``),
and refined where the collocation defect between the Radau points is large, where C_L changes
fast, and next to the junctions of bound and limit arcs, until J changes by less than ``tol``.
The NLP derivatives are exact: each interval is one CasADi SX function, mapped over the mesh,
whose gradient, Jacobian and Hessian blocks are assembled into the sparse NLP derivatives (an NLP
is built in ~0.1 s at any mesh size).  Path limits (heating rate, load factor, dynamic pressure)
are imposed at every Radau point; the minimum altitude, and an altitude window that keeps
``exp(-h/beta)`` finite during the iterations, bound V at every node through eq. (19).

Two control parametrisations
----------------------------
The energy-domain rates and running cost depend on the control only through ``w1 = 1/C_D`` and
``w2 = C_L/C_D`` (each term of (20)-(21) and (32) is independent of C_L or proportional to one of
them), and the Hamiltonian (36) is linear in ``(w1, w2)``.  As C_L runs over the reals, ``(w1,
w2)`` runs over the ellipse ``C_D0 w1^2 + K w2^2 = w1`` (its origin is ``|C_L| -> inf``).  In C_L,
H therefore has at *every* collocation point a local minimiser that is not the global one (a
bound of the admissible interval, or ``|C_L| -> inf``), and IPOPT from a generic start parks
points there: a combinatorial family of spurious local minima of the NLP (J = 21..38 for c2bar =
1 with ``|C_L| <= 1`` on different meshes, against 14.081 for the optimum), and, without bounds,
divergence to ``|C_L| ~ 1e3..1e13``.  The solve therefore has two phases:

1. **hodograph form** (robust): the controls are ``(w1, w2)`` (scaled), constrained to the
   *filled* ellipse cut by the chord through the points of the C_L bounds -- the convex hull of
   the admissible hodograph.  H is linear in them, so its minimiser over this convex set is
   unique at each point and lies on the admissible arc: the spurious minima are gone.  The
   decomposition ``f = f0 + f1 w1 + f2 w2`` is *derived* from the model (evaluated at C_L = 0,
   +-1) and checked to be exact, not typed.  A point strictly inside the set would be a relaxed
   (chattering) control; ``extra["relaxation_gap"]`` reports how far phase 1 is from the polar.
2. **lift form** (polish): the same NLP in C_L on the final mesh, warm-started from phase 1
   inside a +-0.05 trust region per point, so the result solves the classical problem exactly.

The unbounded problem: an adaptive trust box
--------------------------------------------
``c1bar V^3 / C_D`` decreases as ``|C_L| -> inf``: infinite drag dissipates the energy at once at
the entry altitude, and the infimum of J (~2.2 for c2bar = 1) is approached by ever larger
``|C_L|``, not attained.  The report's trajectory is a *strict local* minimum (reduced Hessian
positive definite on a 100-interval Hermite-Simpson mesh, smallest eigenvalue ~1.7e-4 -- weak).
For a problem without C_L bounds the direct method therefore imposes a trust box ``|C_L| <=
b`` (``b = cl_trust``, 3 by default, above the report's largest C_L of 2.02).  If the box is
inactive at the solution, the solution is a local minimum of the unbounded problem.  If it is
active, the Hamiltonian decides, at every point where it is, from the multiplier co-states:
with ``H = (h1 + h2 C_L)/C_D + h3`` (36) (:mod:`aeroassist.ocp.hamiltonian`, by AD), the
stationary point of the control law (46), :func:`~aeroassist.ocp.control_law.
unbounded_minimizer`, is a minimum exactly where ``H - h3 < 0`` there (at a stationary point
``H_CC = -2 K (H - h3) / C_D``).  Where that minimiser is finite and lies beyond the box, the box
was what held the point, not the problem: the box grows to ``1.5 |C*|`` (at least doubling, at
most ``cl_trust_max``) and the NLP is solved again from the last solution (states and
co-states) -- a pass that needs ``|C_L| > 3`` (a shallow entry) converges this way.  The solve ends
``Status.DEGENERATE_CONTROL`` only where the Hamiltonian has no finite minimiser (``h2 = 0`` with
``h1 >= 0``, or a minimiser beyond ``cl_trust_max``: ``|C*| ~ 2 h1/|h2|`` grows without bound as
``h2 -> 0``), or where the box has grown to ``cl_trust_max`` and is still active; the message
names the points, ``h1, h2`` and ``C*``, and ``extra["trust_box"]`` records each round.

Co-state estimates
------------------
With CasADi's Lagrangian ``f + lam^T g`` and the scaled defects ``sum_j C_jr x_j - h f_r``, the
defect multipliers estimate the co-states of (35): ``p(e_r) = -lam_r J_ref / (B_r x_scale)``
(``B_r`` the Radau weights), and the multiplier ``nu`` of the entry condition gives ``p(e1) = -nu
J_ref / x_scale`` -- the sensitivity of the optimal cost to the entry state, which is what
``p(e1)`` is.  On constrained arcs they are the co-states of the directly adjoined constraints.

Infeasibility
-------------
When the NLP fails from the generic start, a reachability problem (the exit state nearest to the
required one, with the dynamics, bounds and minimum altitude) decides: a miss means no admissible
pass exists (``Status.INFEASIBLE``, the nearest reachable state in the message); otherwise its
pass starts the NLP again.  A heating-rate limit that makes the NLP infeasible is compared with
the lowest peak heating rate (the min-max problem): below it, ``Status.INFEASIBLE`` with that
value; above it, the min-max pass (feasible) starts the NLP again.

References
----------
Report sections 2-5 (eqs. 19-21, 29, 32, 35, 36).  D. Garg et al., "Direct trajectory
optimization and costate estimation of finite-horizon and infinite-horizon optimal control problems
using a Radau pseudospectral method", Comput. Optim. Appl. 49 (2011) 335-358.  J. T. Betts,
*Practical Methods for Optimal Control Using Nonlinear Programming*, 2nd ed., SIAM 2010, ch. 4
(mesh refinement).  B. Acikmese and L. Blackmore, "Lossless convexification of a class of optimal
control problems with non-convex control constraints", Automatica 47 (2011) 341-347 (the
convex-hull idea of phase 1).
"""

from __future__ import annotations

import argparse
import bisect
import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .._argtypes import count, nonnegative_float, positive_float
from ..dynamics.energy_domain import energy_model
from .mesh import (
    ACTIVE_CL,
    active_runs,
    bound_activity,
    clustered_mesh,
    refinement_pieces,
    split_mesh,
    transition_intervals,
)
from .nlp import BlockNLP, ipopt_status, run_ipopt
from .radau import Radau
from .result import Solution, SolveError, Status, message_for
from .verification import VerificationTolerances, fly_schedule

__all__ = [
    "CollocationSchedule",
    "Direct",
    "VerificationTolerances",
    "add_direct_arguments",
    "direct_from_args",
    "min_peak_qdot",
    "solve_direct",
    "verify_schedule",
]


# =============================================================================================
# Options
# =============================================================================================
#: The direct method's verification limits: the indirect method's (1e-6 km/s, 1e-6 rad at the
#: exit of the time-domain re-integration).  Its C_L(e), the Radau polynomials flown as they
#: are, meets them on the converged mesh (measured on the cases of tests/test_direct.py:
#: 2e-9..7e-7, benchmarks/README.md); a miss between 1e-6 and 1e-4 refines the mesh once more
#: with a 100x smaller defect tolerance before the solve is called failed.
DIRECT_TOLERANCES = VerificationTolerances()
#: exit misses (km/s, rad) up to this are re-tried on a finer mesh (above: a wrong pass, not a
#: coarse one)
_RETRY_EXIT_MISS = 1e-4


@dataclass(frozen=True, slots=True)
class Direct:
    """The direct method: ``Direct(mesh=30, degree=5, tol=1e-8).solve(problem)``.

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
        The initial trust box ``|C_L| <= cl_trust`` of problems without C_L bounds (see the
        module notes): grown automatically where the Hamiltonian's minimiser lies beyond it.
    cl_trust_max : float
        The largest trust box; a box still active there ends ``Status.DEGENERATE_CONTROL``.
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

    mesh: int | tuple[float, ...] = 30
    degree: int = 5
    tol: float = 1e-8
    defect_tol: float = 1e-7
    control_change: float = 0.05
    refine: bool = True
    max_intervals: int = 1000
    max_refinements: int = 12
    cl_trust: float = 3.0
    cl_trust_max: float = 100.0
    altitude_window_km: tuple[float, float] = (20.0, 40.0)
    ipopt_tol: float = 1e-10
    max_iter: int = 3000
    polish: bool = True
    verify: bool = True
    tolerances: VerificationTolerances = DIRECT_TOLERANCES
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
        for name in ("tol", "defect_tol", "control_change", "ipopt_tol", "cl_trust",
                     "cl_trust_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"direct.{name} = {v!r}: must be a finite number > 0")
        if self.cl_trust_max < self.cl_trust:
            raise ValueError(f"direct.cl_trust_max = {self.cl_trust_max!r}: must be >= cl_trust "
                             f"= {self.cl_trust!r}")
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
    mesh: int | Sequence[float] = 30,
    degree: int = 5,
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
# The energy-domain transcription on one mesh
# =============================================================================================
_HODOGRAPH, _LIFT = "hodograph", "lift"
#: half-width of the per-point C_L trust region of the lift-form polish
_POLISH_STEP = 0.05
#: scaled miss of the exit state above which the reachability problem declares infeasibility.
#: The reachability NLP is solved on a coarse mesh (30 intervals), whose discretisation error in
#: the exit state is ~1e-5 (measured: at beta = 5 km, C_D0 = 0.03 it reaches 8.00001 km/s at
#: 0.01 rad), so a smaller miss decides nothing: the NLP is then restarted from that pass.
_REACH_TOL = 1e-3
#: weight of J / J_ref in the min-max objective (s + w J / J_ref), and its continuation to the
#: lowest peak (see _DirectSolve._lowest_peak)
_MINMAX_J_WEIGHT = 1e-2
_MINMAX_CONTINUATION = (1e-3, 1e-4, 1e-5)
#: the lowest-peak continuation stops when a step moves the peak by less than _MINMAX_SETTLED
#: (relative), and returns the pass of the largest weight within _MINMAX_SELECT of the last
_MINMAX_SETTLED, _MINMAX_SELECT = 5e-8, 1e-7


def _lift_decomposition(F: ca.Function, e, x, C_D0: float, K: float):
    """``F(e, x, C) = F0 + F1 / C_D(C) + F2 C / C_D(C)`` derived from three evaluations of F."""
    f0, fp, fm = F(e, x, 0.0), F(e, x, 1.0), F(e, x, -1.0)
    a0, a1 = 1.0 / C_D0, 1.0 / (C_D0 + K)
    F2 = (fp - fm) / (2.0 * a1)
    F1 = (f0 - 0.5 * (fp + fm)) / (a0 - a1)
    return f0 - F1 * a0, F1, F2


def _hodograph_point(C: float, C_D0: float, K: float) -> np.ndarray:
    """Scaled hodograph ``(u1, u2) = (C_D0/C_D, (C/C_D) / (L/D)max)`` of a lift coefficient."""
    if math.isinf(C):
        return np.zeros(2)
    ld = 0.5 / math.sqrt(C_D0 * K)
    cd = C_D0 + K * C * C
    return np.array([C_D0 / cd, C / (cd * ld)])


@dataclass(frozen=True)
class _Limits:
    """The path limits imposed on the NLP (None = not imposed)."""

    qdot: float | None = None
    load: float | None = None
    dynamic_pressure: float | None = None
    min_altitude: float | None = None


class _Transcription:
    """The energy-domain NLP of one problem on one mesh, in the hodograph or the lift form.

    Variables (scaled): ``X`` (2, M+1) = (V/V_ref, gamma/gamma_ref) at e1 and the M = N d Radau
    points; ``U`` (nu, M) the controls at the Radau points (hodograph: (u1, u2); lift: C_L); and,
    for the min-max problem, ``s`` (peak heating / Q_ref).
    """

    def __init__(self, problem, mesh: np.ndarray, degree: int, form: str,
                 cl_bounds: tuple[float, float], limits: _Limits, minmax: bool,
                 window: tuple[float, float], q_ref: float = 100.0,
                 soft_exit: bool = False) -> None:
        self.problem, self.form, self.minmax = problem, form, minmax
        self.soft_exit = soft_exit
        self.cl_bounds, self.limits, self.q_ref = cl_bounds, limits, float(q_ref)
        model = energy_model(problem)
        self.model = model
        veh = problem.vehicle
        C_D0, K = veh.C_D0, veh.K
        self.C_D0, self.K = C_D0, K
        self.ld_max = 0.5 / math.sqrt(C_D0 * K)
        R = self.rad = Radau(degree)
        d = degree
        mesh = np.asarray(mesh, dtype=float)
        self.mesh = mesh
        N = self.N = mesh.size - 1
        M = self.M = N * d
        self.d = d
        h = np.diff(mesh)
        self.h = h
        self.tau = np.r_[0.0, (mesh[:-1, None] + h[:, None] * R.tau[None, 1:]).ravel()]
        e1, e2 = problem.e1, problem.e2
        self.e1, self.de = e1, e2 - e1
        self.e = e1 + self.de * self.tau
        gref = max(abs(problem.entry.gamma_rad), abs(problem.exit.gamma_rad), math.radians(1.0))
        self.xs = np.array([problem.entry.speed_km_s, gref])
        self.nu = 2 if form == _HODOGRAPH else 1

        # -- the model's functions in this form --------------------------------------------
        e, x, u = ca.SX.sym("e"), ca.SX.sym("x", 2), ca.SX.sym("u", self.nu)
        if form == _HODOGRAPH:
            w1, w2 = u[0] / C_D0, u[1] * self.ld_max
            f0, f1, f2 = _lift_decomposition(model.f, e, x, C_D0, K)
            l0, l1, l2 = _lift_decomposition(model.L, e, x, C_D0, K)
            rates, cost = f0 + f1 * w1 + f2 * w2, l0 + l1 * w1 + l2 * w2
            # |C_L| on the drag polar with the same drag, C_D = 1/w1 (the convex-hull form of
            # a constraint that grows with |C_L|; exact on the polar)
            # (+1e-10 keeps the derivative finite at C_L = 0, where the constraint is flat)
            c_mag = ca.sqrt(ca.fmax(1.0 / ca.fmax(w1, 1e-12) - C_D0, 0.0) / K + 1e-10)
            pth_p, pth_m = model.path(e, x, c_mag), model.path(e, x, -c_mag)
            load = ca.fmax(pth_p[2], pth_m[2])
            qdot, qdyn = pth_p[1], pth_p[3]
            self._check_decomposition(rates, cost, e, x, u)
        else:
            rates, cost = model.f(e, x, u[0]), model.L(e, x, u[0])
            pth = model.path(e, x, u[0])
            qdot, load, qdyn = pth[1], pth[2], pth[3]
        self.fun = ca.Function("form", [e, x, u], [rates, cost])
        self.path = ca.Function("form_path", [e, x, u], [qdot, load, qdyn])

        # -- one interval -------------------------------------------------------------------
        nzx, nzu = 2 * (d + 1), self.nu * d
        nz = nzx + nzu + (1 if minmax else 0)
        z = ca.SX.sym("z", nz)
        a = ca.SX.sym("a", 3)  # interval start (tau), length, 1 on the last interval
        p = ca.SX.sym("p", 2)  # J_ref, and the weight of J in the min-max objective
        xb = ca.reshape(z[:nzx], 2, d + 1)
        ub = ca.reshape(z[nzx:nzx + nzu], self.nu, d)
        ee = e1 + self.de * (a[0] + a[1] * ca.DM(R.tau[1:]).T)
        xsc = ca.repmat(ca.DM(self.xs), 1, d)
        Xp = xb[:, 1:] * xsc
        F, Lr = self.fun.map(d)(ee, Xp, ub)
        rows, lbc, ubc = [], [], []

        def add(expr, lo, hi):
            rows.append(expr)
            lbc.extend([lo] * expr.numel())
            ubc.extend([hi] * expr.numel())

        add(ca.vec(ca.mtimes(xb, ca.DM(R.C)) - a[1] * self.de * F / xsc), 0.0, 0.0)  # defects
        self.n_defect = 2 * d
        self.chord = None
        if form == _HODOGRAPH:
            add(((2.0 * ub[0, :] - 1.0) ** 2 + ub[1, :] ** 2 - 1.0).T, -np.inf, 0.0)
            lo, hi = cl_bounds
            Pa, Pb = _hodograph_point(lo, C_D0, K), _hodograph_point(hi, C_D0, K)
            tvec = Pb - Pa
            nvec = np.array([-tvec[1], tvec[0]])
            mid = 0.5 * (lo + hi) if math.isfinite(lo + hi) else (lo + 1 if math.isinf(hi)
                                                                   else hi - 1)
            if nvec @ (_hodograph_point(mid, C_D0, K) - Pa) < 0:
                nvec = -nvec
            nvec /= np.linalg.norm(nvec)
            self.chord = (nvec, float(nvec @ Pa))
            add((ca.mtimes(ca.DM(nvec).T, ub) - float(nvec @ Pa)).T, 0.0, np.inf)
        Q, Ln, Qd = self.path.map(d)(ee, Xp, ub)
        self.rows_of = {}
        n0 = len(lbc)
        if minmax:
            add((Q / self.q_ref - z[nz - 1]).T, -np.inf, 0.0)
            self.rows_of["qdot"] = (n0, n0 + d)
        elif limits.qdot is not None:
            add((Q / limits.qdot - 1.0).T, -np.inf, 0.0)
            self.rows_of["qdot"] = (n0, n0 + d)
        if limits.load is not None:
            n1 = len(lbc)
            add((Ln / limits.load - 1.0).T, -np.inf, 0.0)
            self.rows_of["load"] = (n1, n1 + d)
        if limits.dynamic_pressure is not None:
            n1 = len(lbc)
            add((Qd / limits.dynamic_pressure - 1.0).T, -np.inf, 0.0)
            self.rows_of["dynamic_pressure"] = (n1, n1 + d)
        quad = a[1] * self.de * ca.mtimes(Lr, ca.DM(R.B)) / p[0]
        # min-max: among the passes of lowest peak heating, the one of least J (the weight is small
        # enough that the peak is not traded for J: the peak sits at a corner of s + w J*(s))
        obj = z[nz - 1] / N + p[1] * quad if minmax else quad
        x2s = np.array([problem.exit.speed_km_s, problem.exit.gamma_rad]) / self.xs
        if soft_exit:  # reachability: the squared miss of the exit state (scaled)
            obj = a[2] * ca.sumsqr(xb[:, d] - ca.DM(x2s))
        phi = ca.Function("interval", [z, a, p], [ca.vertcat(*rows), obj])
        self.quad_fn = ca.Function("quad", [z, a, p], [quad]).map(N)
        self.nc = len(lbc)

        # -- global layout -------------------------------------------------------------------
        self.nx = 2 * (M + 1)
        self.nw = self.nx + self.nu * M + (1 if minmax else 0)
        idx = np.zeros((N, nz), dtype=int)
        for k in range(N):
            xi = [2 * (k * d + r) + c for r in range(d + 1) for c in range(2)]
            ui = [self.nx + self.nu * (k * d + r) + c for r in range(d) for c in range(self.nu)]
            idx[k] = xi + ui + ([self.nw - 1] if minmax else [])
        self.idx = idx
        self.data = np.vstack([mesh[:-1], h, np.r_[np.zeros(N - 1), 1.0]])
        Abc = ca.DM(ca.Sparsity.triplet(4, self.nw, [0, 1, 2, 3], [0, 1, 2 * M, 2 * M + 1]), 1.0)
        self.blocks = BlockNLP(phi, idx, self.data, self.nw, Abc)
        x1 = np.array([problem.entry.speed_km_s, problem.entry.gamma_rad]) / self.xs
        x2 = np.array([problem.exit.speed_km_s, problem.exit.gamma_rad]) / self.xs
        x2_lo, x2_hi = (np.full(2, -np.inf), np.full(2, np.inf)) if soft_exit else (x2, x2)
        self.lbg = np.r_[np.tile(lbc, N), x1, x2_lo]
        self.ubg = np.r_[np.tile(ubc, N), x1, x2_hi]
        self.ng = self.lbg.size

        # -- variable bounds: the altitude window (and the minimum altitude) bound V ---------
        mu, rE = problem.earth.mu_km3_s2, problem.earth.radius_km
        top = problem.atmosphere.top_altitude_km
        h_lo = window[0] if limits.min_altitude is None else max(window[0], limits.min_altitude)
        V_lo = np.sqrt(np.maximum(2.0 * mu / (rE + top + window[1]) - 2.0 * self.e, 1e-6))
        V_hi = np.sqrt(2.0 * mu / (rE + h_lo) - 2.0 * self.e)
        self.V_hi_altitude = V_hi
        glim = 1.2 / self.xs[1]
        lbX = np.vstack([V_lo / self.xs[0], np.full(M + 1, -glim)])
        ubX = np.vstack([V_hi / self.xs[0], np.full(M + 1, glim)])
        if form == _HODOGRAPH:
            lbU, ubU = np.tile([0.0, -1.0], M), np.tile([1.0, 1.0], M)
        else:
            lbU, ubU = np.full(M, cl_bounds[0]), np.full(M, cl_bounds[1])
        self.lbw = np.r_[lbX.ravel(order="F"), lbU, [0.0] if minmax else []]
        self.ubw = np.r_[ubX.ravel(order="F"), ubU, [np.inf] if minmax else []]

    # -- helpers ---------------------------------------------------------------------------
    def _check_decomposition(self, rates, cost, e, x, u) -> None:
        """The hodograph form must reproduce the model exactly on the drag polar."""
        fn = ca.Function("chk", [e, x, u], [rates, cost])
        pr = self.problem
        x0 = [pr.entry.speed_km_s * 0.9, 0.01]
        e0 = 0.5 * (pr.e1 + pr.e2)
        for C in (-2.3, -0.4, 0.7, 3.1):
            uu = _hodograph_point(C, self.C_D0, self.K)
            ref = np.r_[np.asarray(self.model.f(e0, x0, C)).ravel(),
                        float(self.model.L(e0, x0, C))]
            got = np.r_[np.asarray(fn(e0, x0, uu)[0]).ravel(), float(fn(e0, x0, uu)[1])]
            if not np.allclose(got, ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(ref))):
                raise NotImplementedError(
                    "the energy model is not affine in (1/C_D, C_L/C_D); the hodograph form of "
                    "the direct method does not apply to it")

    def controls_from_lift(self, C_L: np.ndarray) -> np.ndarray:
        """The form's control array (nu, M) for lift coefficients (M,)."""
        C_L = np.asarray(C_L, dtype=float)
        if self.form == _LIFT:
            return C_L[None, :]
        cd = self.C_D0 + self.K * C_L * C_L
        return np.vstack([self.C_D0 / cd, C_L / (cd * self.ld_max)])

    def lift_from_controls(self, U: np.ndarray) -> np.ndarray:
        if self.form == _LIFT:
            return U[0].copy()
        return U[1] * self.ld_max * self.C_D0 / np.maximum(U[0], 1e-300)

    def pack(self, V, gamma, C_L, s: float | None = None) -> np.ndarray:
        X = np.vstack([np.asarray(V) / self.xs[0], np.asarray(gamma) / self.xs[1]])
        w = np.r_[X.ravel(order="F"), self.controls_from_lift(C_L).ravel(order="F")]
        if self.minmax:
            w = np.r_[w, 1.0 if s is None else s]
        return np.clip(w, self.lbw, self.ubw)

    def unpack(self, w: np.ndarray):
        """(V, gamma) at the M+1 nodes, the form's controls (nu, M), s (min-max) or None."""
        w = np.asarray(w, dtype=float).ravel()
        X = w[: self.nx].reshape(self.M + 1, 2).T * self.xs[:, None]
        U = w[self.nx: self.nx + self.nu * self.M].reshape(self.M, self.nu).T
        return X[0], X[1], U, (float(w[-1]) if self.minmax else None)

    def cost(self, w: np.ndarray, J_ref: float) -> float:
        Z = np.asarray(w, dtype=float)[self.idx].T
        return float(np.sum(np.asarray(self.quad_fn(Z, self.data, [J_ref, 0.0])))) * J_ref

    def costates(self, lam_g: np.ndarray, J_ref: float) -> np.ndarray:
        """p = (p_V, p_gamma) (2, M+1) from the defect and initial-condition multipliers."""
        lam = np.asarray(lam_g, dtype=float).ravel()
        L = lam[: self.N * self.nc].reshape(self.N, self.nc)[:, : self.n_defect]
        L = L.reshape(self.N, self.d, 2).reshape(self.M, 2).T
        weights = np.tile(self.rad.B, self.N)
        p = -L * J_ref / (weights[None, :] * self.xs[:, None])
        nu0 = lam[self.N * self.nc: self.N * self.nc + 2]
        p0 = -nu0 * J_ref / self.xs
        return np.hstack([p0[:, None], p])

    def multipliers_from_costates(self, p: np.ndarray, J_ref: float) -> np.ndarray:
        """Defect and boundary multipliers (lam_g) consistent with co-states p (2, M+1)."""
        lam = np.zeros(self.ng)
        weights = np.tile(self.rad.B, self.N)
        Ld = -p[:, 1:] * weights[None, :] * self.xs[:, None] / J_ref  # (2, M)
        blk = lam[: self.N * self.nc].reshape(self.N, self.nc)
        blk[:, : self.n_defect] = Ld.T.reshape(self.N, self.d * 2)
        lam[self.N * self.nc: self.N * self.nc + 2] = -p[:, 0] * self.xs / J_ref
        return lam

    def multipliers_from(self, old: _Transcription, lam_g: np.ndarray, p: np.ndarray,
                         J_ref: float) -> np.ndarray:
        """Multipliers (lam_g) on this mesh from those of ``old`` (same form, limits and
        objective; another mesh): the defects' from the co-states ``p`` (2, M+1) at this mesh's
        points, and every other per-point row (hodograph ellipse and chord, path limits) by
        interpolating its density ``lam / (h B)`` in ``tau`` (each such row enters the KKT
        conditions beside the cost quadrature's weight ``h B`` of its point).  Used where the
        NLP has path-limit or min-max rows: restarted from 0 their multipliers cost the refined
        min-max NLP with C_L in [-1, 1] ~2x more iterations (the study's min-peak case, 39 s
        -> 18 s wall); the NLPs without them refine as before (their co-states feed the
        automatic guess of the indirect method)."""
        lam = self.multipliers_from_costates(p, J_ref)
        n_rest = self.nc - self.n_defect
        if n_rest <= 0 or old.nc != self.nc:
            return lam
        w_old = (old.h[:, None] * old.rad.B[None, :]).ravel()  # (M_old,) h B per point
        w_new = (self.h[:, None] * self.rad.B[None, :]).ravel()
        blk_old = np.asarray(lam_g, dtype=float)[: old.N * old.nc].reshape(old.N, old.nc)
        blk = lam[: self.N * self.nc].reshape(self.N, self.nc)
        rest_old = blk_old[:, self.n_defect:].reshape(old.N, n_rest // old.d, old.d)
        dens = np.transpose(rest_old, (1, 0, 2)).reshape(n_rest // old.d, old.M) / w_old
        new = np.vstack([np.interp(self.tau[1:], old.tau[1:], row) for row in dens]) * w_new
        blk[:, self.n_defect:] = np.transpose(new.reshape(-1, self.N, self.d),
                                              (1, 0, 2)).reshape(self.N, n_rest)
        return lam

    def interval_polynomials(self, V, gamma, U):
        """Per-interval state nodes (N, 2, d+1) and controls (N, nu, d)."""
        X = np.vstack([V, gamma])
        k = np.arange(self.N)[:, None] * self.d + np.arange(self.d + 1)[None, :]
        Xk = np.transpose(X[:, k], (1, 0, 2))
        Uk = np.transpose(U.reshape(self.nu, self.N, self.d), (1, 0, 2))
        return Xk, Uk

    def evaluate_at(self, V, gamma, U, tau_new: np.ndarray):
        """State and control interpolants at ``tau_new`` (any points in [0, 1])."""
        Xk, Uk = self.interval_polynomials(V, gamma, U)
        k = np.clip(np.searchsorted(self.mesh, tau_new, side="right") - 1, 0, self.N - 1)
        s = (tau_new - self.mesh[k]) / self.h[k]
        bx, _ = self.rad.state_basis(s)
        bu = self.rad.control_basis(s)
        X = np.einsum("nij,nj->in", Xk[k], bx)
        Uo = np.einsum("nij,nj->in", Uk[k], bu)
        return X, Uo

    def defect_estimate(self, V, gamma, U) -> np.ndarray:
        """Estimated local error per interval (scaled states): ``h max |x_poly' - f|`` between
        the Radau points."""
        d = self.d
        pts = np.r_[0.0, self.rad.tau[1:]]
        s = 0.5 * (pts[:-1] + pts[1:])  # midpoints between consecutive nodes (d points)
        Xk, Uk = self.interval_polynomials(V, gamma, U)
        bx, dbx = self.rad.state_basis(s)
        bu = self.rad.control_basis(s)
        X = np.einsum("nij,sj->nis", Xk, bx)  # (N, 2, d)
        dX = np.einsum("nij,sj->nis", Xk, dbx) / self.h[:, None, None]  # per unit tau
        Uc = np.einsum("nij,sj->nis", Uk, bu)
        ee = self.e1 + self.de * (self.mesh[:-1, None] + self.h[:, None] * s[None, :])
        Xf = np.transpose(X, (1, 0, 2)).reshape(2, -1)
        Uf = np.transpose(Uc, (1, 0, 2)).reshape(self.nu, -1)
        F = np.asarray(self.fun(ee.reshape(1, -1), Xf, Uf)[0]).reshape(2, self.N, d)
        res = (np.transpose(dX, (1, 0, 2)) - self.de * F) / self.xs[:, None, None]
        res = np.abs(res).max(axis=(0, 2)) * self.h
        return np.where(np.isfinite(res), res, np.inf)


# =============================================================================================
# Initial guesses
# =============================================================================================
def _generic_guess(problem, tau: np.ndarray, dip_km: float = 30.0):
    """A guess from the boundary states only: an altitude dip ``dip_km`` deep, V from the energy
    (eq. 19), gamma linear between the boundary values, C_L = 0."""
    mu, rE = problem.earth.mu_km3_s2, problem.earth.radius_km
    top = problem.atmosphere.top_altitude_km
    e = problem.e1 + (problem.e2 - problem.e1) * tau
    h = top - dip_km * np.sin(np.pi * tau)
    V = np.sqrt(2.0 * mu / (rE + h) - 2.0 * e)
    gamma = problem.entry.gamma_rad + (problem.exit.gamma_rad - problem.entry.gamma_rad) * tau
    return V, gamma, np.zeros_like(tau), None


def _guess_from(guess, problem, tau: np.ndarray):
    """V, gamma, C_L (and co-states or None) of a user guess at ``tau`` in [0, 1]."""
    if isinstance(guess, Solution):
        tr = guess.trajectory
    elif isinstance(guess, Mapping):
        tr = guess
    else:
        raise TypeError("initial_guess: must be a Solution or a mapping with e, V, gamma, C_L")
    try:
        e = np.asarray(tr["e"], dtype=float)
        arrays = [np.asarray(tr[k], dtype=float) for k in ("V", "gamma", "C_L")]
    except KeyError as exc:
        raise ValueError(f"initial_guess: missing array {exc.args[0]!r}") from None
    if e.ndim != 1 or e.size < 2 or not np.all(np.diff(e) > 0):
        raise ValueError("initial_guess: e must be increasing, with at least 2 samples")
    if any(a.shape != e.shape or not np.all(np.isfinite(a)) for a in arrays):
        raise ValueError("initial_guess: V, gamma, C_L must be finite and shaped like e")
    s = (e - e[0]) / (e[-1] - e[0])  # maps a guess of a neighbouring problem onto [e1, e2]
    V, gamma, C_L = (np.interp(tau, s, a) for a in arrays)
    p = None
    if all(k in tr for k in ("p_V", "p_gamma")):
        P = np.vstack([np.asarray(tr["p_V"], float), np.asarray(tr["p_gamma"], float)])
        if P.shape == (2, e.size) and np.all(np.isfinite(P)):
            p = np.vstack([np.interp(tau, s, P[0]), np.interp(tau, s, P[1])])
    return V, gamma, C_L, p


# =============================================================================================
# The solve
# =============================================================================================
@dataclass
class _NLPResult:
    tr: _Transcription
    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    J: float
    J_ref: float
    ipopt_status: str
    nit: int
    nfev: int
    wall: float
    forced_status: Status | None = None
    infeasible_detail: str = ""

    @property
    def status(self) -> Status:
        if self.forced_status is not None:
            return self.forced_status
        return ipopt_status(self.ipopt_status)

    @property
    def converged(self) -> bool:
        return self.status == Status.SUCCESS and bool(np.all(np.isfinite(self.w)))

    def arrays(self):
        V, gamma, U, s = self.tr.unpack(self.w)
        return V, gamma, self.tr.lift_from_controls(U), U, s

    def costates(self) -> np.ndarray:
        return self.tr.costates(self.lam_g, self.J_ref)


class _DirectSolve:
    """One run of the direct method (phase 1 with refinement, phase 2 polish, verification)."""

    def __init__(self, opts: Direct, problem, minmax: bool) -> None:
        self.o, self.problem, self.minmax = opts, problem, bool(minmax)
        lim = problem.limits
        self.limits = _Limits(
            qdot=None if minmax else lim.qdot_max_w_cm2,
            load=lim.load_max_g,
            dynamic_pressure=lim.dynamic_pressure_max_kpa,
            min_altitude=lim.min_altitude_km,
        )
        b = problem.cl_bounds
        lo, hi = (-math.inf, math.inf) if b is None else b
        self.trust = (math.isinf(lo), math.isinf(hi))
        self._finite_bounds = (lo, hi)
        self._set_box(opts.cl_trust)
        #: one entry per round of the adaptive trust box (see the module notes)
        self.trust_rounds: list[dict] = []
        self.trust_verdict: dict | None = None
        self.nit = 0
        self.nfev = 0
        self.min_peak: float | None = None
        self.weight = _MINMAX_J_WEIGHT
        self.history: list[dict] = []

    def _set_box(self, box: float) -> None:
        """The trust box ``|C_L| <= box`` on the unbounded side(s); with one finite bound c the
        box on the other side is at least ``cl_trust`` beyond c."""
        lo, hi = self._finite_bounds
        self.box = float(box)
        c = lo if math.isfinite(lo) else (hi if math.isfinite(hi) else 0.0)
        reach = max(self.box, abs(c) + self.o.cl_trust)
        self.cl_bounds = (-reach if math.isinf(lo) else lo, reach if math.isinf(hi) else hi)

    # -- NLP ---------------------------------------------------------------------------------
    def _transcription(self, mesh, form, q_ref=100.0, free=False, minmax=None,
                       soft_exit=False) -> _Transcription:
        """The NLP on ``mesh``; ``free``: without the path limits (heating, load, dynamic
        pressure, minimum altitude) and with the cost (32) as the objective; ``minmax``: the
        min-max objective (default: the run's)."""
        limits = _Limits() if free else self.limits
        mm = self.minmax if minmax is None else minmax
        return _Transcription(self.problem, mesh, self.o.degree, form, self.cl_bounds,
                              limits, mm and not free and not soft_exit,
                              self.o.altitude_window_km, q_ref, soft_exit)

    def _ipopt(self, mode: str) -> dict:
        # bound_relax_factor: IPOPT relaxes bounds by 1e-8 (relative) by default, which lets the
        # minimum altitude (a bound on V) be undercut by ~0.1 m
        o = {"tol": self.o.ipopt_tol, "max_iter": self.o.max_iter,
             "acceptable_tol": 1e-7, "acceptable_iter": 10, "mu_strategy": "adaptive",
             "bound_relax_factor": 1e-10}
        # "warm": a refined mesh, from the interpolated solution and co-states; "continue": the
        # same NLP with a changed parameter, from its solution
        if mode in ("warm", "continue"):
            o.update(mu_init=1e-6, warm_start_init_point="yes", warm_start_bound_push=1e-8,
                     warm_start_mult_bound_push=1e-8, warm_start_slack_bound_push=1e-8)
        # "limited": a feasible constrained start converges in < 200 iterations
        elif mode in ("start", "limited"):
            o.update(max_iter=min(500, self.o.max_iter))
        elif mode == "polish":
            o.update(mu_strategy="monotone", mu_init=1e-9, warm_start_init_point="yes",
                     max_iter=min(200, self.o.max_iter),
                     warm_start_bound_push=1e-10, warm_start_bound_frac=1e-10,
                     warm_start_slack_bound_push=1e-10, warm_start_slack_bound_frac=1e-10,
                     warm_start_mult_bound_push=1e-10, bound_push=1e-10, bound_frac=1e-10)
        o.update(dict(self.o.ipopt_options))
        return o

    def _solve(self, tr: _Transcription, w0, J_ref, mode, lam_g0=None, lam_x0=None,
               weight: float | None = None) -> _NLPResult:
        weight = self.weight if weight is None else weight
        solver = tr.blocks.solver(self._ipopt(mode))
        kw = dict(x0=w0, p=[J_ref, weight], lbx=tr.lbw, ubx=tr.ubw, lbg=tr.lbg, ubg=tr.ubg)
        if lam_g0 is not None:
            kw["lam_g0"] = lam_g0
        if lam_x0 is not None:
            kw["lam_x0"] = lam_x0
        out = run_ipopt(solver, **kw)
        w, nit, nfev, wall = out["w"], out["nit"], out["nfev"], out["wall_s"]
        self.nit += nit
        self.nfev += nfev
        J = tr.cost(w, J_ref) if np.all(np.isfinite(w)) else math.nan
        res = _NLPResult(tr, w, out["lam_g"], out["lam_x"], J, J_ref, out["return_status"], nit,
                         nfev, wall)
        lo, hi = tr.cl_bounds
        # which NLP this is (not its mesh): the refinement's J change compares only like with like
        nlp_kind = (f"{tr.form}, {'min-max' if tr.minmax else 'J'}, weight {weight:g}, "
                    f"C_L in [{lo:g}, {hi:g}]")
        self.history.append({"intervals": tr.N, "form": tr.form, "ipopt": res.ipopt_status,
                             "iterations": nit, "J": J, "wall_s": wall, "mode": mode,
                             "nlp": nlp_kind})
        return res

    # -- phases --------------------------------------------------------------------------------
    def _first(self, guess) -> _NLPResult:
        """Phase 1 on the initial mesh.

        1. The problem without the path limits (and with J as the objective), from the user's
           guess, else from a generic guess.
        2. With limits (or the min-max objective), the constrained NLP from that solution: from a
           generic guess IPOPT needs ~10x more iterations when the limits are imposed at once.
        3. If a heating-rate limit makes the NLP infeasible, the min-max problem (the lowest peak
           heating rate) decides: below its value no pass exists (``Status.INFEASIBLE``, with the
           value in the message); above it, its solution is a feasible start for a second try.
        """
        o = self.o
        warm = self._warm(guess)
        if warm is not None:
            return warm
        mesh = (clustered_mesh(o.mesh) if isinstance(o.mesh, (int, np.integer))
                else np.asarray(o.mesh, dtype=float))
        staged = self.minmax or any(v is not None for v in dataclasses.astuple(self.limits))
        starts = ([("user", guess)] if guess is not None else []) + [("generic", 30.0)]
        free = self._transcription(mesh, _HODOGRAPH, free=True)
        pre = None
        for kind, item in starts:
            V, gamma, C_L, p = (_guess_from(item, self.problem, free.tau) if kind == "user"
                                else _generic_guess(self.problem, free.tau, item))
            C_L = np.clip(C_L, *self.cl_bounds)
            w0 = free.pack(V, gamma, C_L[1:])
            J_ref = _reference_cost(free, w0)
            lam0 = free.multipliers_from_costates(p, J_ref) if p is not None else None
            res = None
            if lam0 is not None:  # a guess with co-states (an indirect solution): stay near it
                res = self._solve(free, w0, J_ref, "warm", lam_g0=lam0)
            if res is None or not res.converged:
                # a start that converges needs < 200 iterations; failing fast leaves the decision
                # to the reachability problem, which is quick and conclusive
                res = self._solve(free, w0, J_ref, "start", lam_g0=lam0)
            if res.converged:
                pre = res
                break
            pre = pre or res
        if not pre.converged:
            pre = self._reachability(mesh, free, pre, limited=False)
        if not staged or not pre.converged:
            return pre
        res = self._constrained(mesh, pre, self.minmax)
        if not res.converged and self.limits.qdot is None and not self.minmax:
            reach = self._reachability(mesh, free, res, limited=True, start=pre)
            if reach.forced_status == Status.INFEASIBLE or not reach.converged:
                return reach
            return self._constrained(mesh, reach, False)
        if res.converged or self.minmax or self.limits.qdot is None:
            return res
        peak = self._constrained(mesh, pre, True)
        if peak.converged:
            peak = self._lowest_peak(peak)
        # the coarse lowest peak settles a limit well below it; near it, refine first
        coarse = peak.arrays()[4] * peak.tr.q_ref if peak.converged else math.nan
        if peak.converged and self.o.refine and not self.limits.qdot < 0.99 * coarse:
            peak, _, _ = self._refined(peak)
            if peak.converged:
                peak = self._lowest_peak(peak)
        if not peak.converged:
            return res
        Vp, gp, Cp, _, _ = peak.arrays()
        s_star = float(np.max(peak.tr.model.path_quantities(peak.tr.e[1:], Vp[1:], gp[1:], Cp)
                              ["qdot_w_cm2"]))
        self.min_peak = s_star
        if s_star > self.limits.qdot * (1.0 + 1e-6):
            res.infeasible_detail = (
                f"the lowest peak heating rate of any admissible pass is {s_star:.6g} W/cm^2 "
                f"(the min-max problem, on {peak.tr.N} intervals), above the limit "
                f"{self.limits.qdot:g} W/cm^2")
            res.forced_status = Status.INFEASIBLE
            return res
        return self._constrained(peak.tr.mesh, peak, False)

    def _warm(self, guess) -> _NLPResult | None:
        """A direct Solution of the same degree as the guess (re-planning, a changed limit): the
        NLP on its final mesh from its solution and multiplier co-states, with a small barrier
        parameter.  None if that does not converge (the cold path then runs)."""
        if not (isinstance(guess, Solution) and guess.method == "direct"):
            return None
        info = guess.extra.get("mesh") or {}
        if info.get("degree") != self.o.degree or "tau" not in info:
            return None
        mesh = np.asarray(info["tau"], dtype=float)
        tr0 = self._transcription(mesh, _HODOGRAPH)
        V, gamma, C_L, p = _guess_from(guess, self.problem, tr0.tau)
        C_L = np.clip(C_L, *self.cl_bounds)
        q_ref = 100.0
        if self.minmax:
            q_ref = max(float(np.max(tr0.model.path_quantities(tr0.e, V, gamma, C_L)
                                     ["qdot_w_cm2"])), 1e-6)
        tr = self._transcription(mesh, _HODOGRAPH, q_ref) if self.minmax else tr0
        w0 = tr.pack(V, gamma, C_L[1:], s=1.0)
        J_ref = (float(min(max(abs(guess.cost), 1e-6), 1e6)) if math.isfinite(guess.cost)
                 else _reference_cost(tr, w0))
        lam0 = tr.multipliers_from_costates(p, J_ref) if p is not None else None
        res = self._solve(tr, w0, J_ref, "continue", lam_g0=lam0)
        return res if res.converged else None

    def _reachability(self, mesh, free: _Transcription, failed: _NLPResult, *, limited: bool,
                      start: _NLPResult | None = None) -> _NLPResult:
        """The exit state nearest to the required one that an admissible pass can reach.

        Solved when an NLP fails: if the nearest exit state misses, no pass exists
        (``Status.INFEASIBLE``, with the reachable state in the message); otherwise that pass is
        a feasible start for the NLP.  ``limited``: with the path limits (else the C_L bounds
        only); ``start``: a pass to start from (else the generic guess).
        """
        reach = (self._transcription(mesh, _HODOGRAPH, soft_exit=True) if limited
                 else self._transcription(mesh, _HODOGRAPH, free=True, soft_exit=True))
        if start is not None:
            V, gamma, C_L, _, _ = start.arrays()
            w0 = reach.pack(V, gamma, C_L)
        else:
            V, gamma, C_L, _ = _generic_guess(self.problem, reach.tau, 30.0)
            w0 = reach.pack(V, gamma, C_L[1:])
        res = self._solve(reach, w0, 1.0, "limited")
        if not res.converged:
            return failed
        Vr, gr, Cr, _, _ = res.arrays()
        pr = self.problem
        miss = math.hypot((Vr[-1] - pr.exit.speed_km_s) / reach.xs[0],
                          (gr[-1] - pr.exit.gamma_rad) / reach.xs[1])
        if miss > _REACH_TOL:
            mu = pr.earth.mu_km3_s2
            h2 = 2.0 * mu / (Vr[-1] ** 2 + 2.0 * pr.e2) - pr.earth.radius_km
            res.forced_status = Status.INFEASIBLE
            res.infeasible_detail = (
                f"no admissible pass reaches the exit state ({pr.exit.speed_km_s:g} km/s, "
                f"{pr.exit.gamma_rad:g} rad): when the energy has fallen to the exit value the "
                f"nearest pass is at altitude {h2:.4g} km (top {pr.atmosphere.top_altitude_km:g}"
                f" km), {Vr[-1]:.6g} km/s, {gr[-1]:.4g} rad (reachability problem on "
                f"{reach.N} intervals)")
            if limited:
                lim = self.limits
                names = [f"{n} {v:g} {u}" for n, v, u in (
                    ("heating rate <=", lim.qdot, "W/cm^2"), ("load factor <=", lim.load, "g"),
                    ("dynamic pressure <=", lim.dynamic_pressure, "kPa"),
                    ("altitude >=", lim.min_altitude, "km")) if v is not None]
                res.infeasible_detail += "; with the path limits " + ", ".join(names)
            if any(self.trust):
                res.infeasible_detail += (
                    f"; the problem has no C_L bounds and the direct method searched "
                    f"{self.cl_bounds[0]:g} <= C_L <= {self.cl_bounds[1]:g} (cl_trust)")
            return res
        if limited:
            return res
        w0 = free.pack(Vr, gr, Cr)
        J_ref = _reference_cost(free, w0)
        return self._solve(free, w0, J_ref, "cold")

    def _constrained(self, mesh, start: _NLPResult, minmax: bool) -> _NLPResult:
        """The NLP with the limits (and the min-max objective if ``minmax``) from ``start``, on
        ``mesh`` (``start``'s)."""
        V, gamma, C_L, _, s = start.arrays()
        q_ref = 100.0
        if minmax:
            q_ref = max(float(np.max(start.tr.model.path_quantities(
                start.tr.e[1:], V[1:], gamma[1:], C_L)["qdot_w_cm2"])), 1e-6)
        tr = self._transcription(mesh, _HODOGRAPH, q_ref, minmax=minmax)
        w0 = tr.pack(V, gamma, C_L, s=1.0 if s is None else s)
        return self._solve(tr, w0, _next_reference(start), "limited")

    def _refined(self, prev: _NLPResult) -> tuple[_NLPResult, bool, str]:
        """Refine until J settles; returns (last result, converged mesh, note)."""
        o = self.o
        res = prev
        for _ in range(o.max_refinements):
            tr = res.tr
            V, gamma, C_L, U, s = res.arrays()
            err = tr.defect_estimate(V, gamma, U)
            dC = np.abs(np.diff(np.c_[_extrapolate_first(tr, C_L), C_L.reshape(tr.N, tr.d)],
                                axis=1)).max(axis=1)
            flag_err = err > o.defect_tol
            # a jump of C_L between its bounds stays inside some interval however often it is
            # halved: like a corner, only down to _JUNCTION_LENGTH
            flag_du = (dC > o.control_change) & (tr.h > _JUNCTION_LENGTH)
            flag_junction = _junctions(res) & (tr.h > _JUNCTION_LENGTH)
            if not (flag_err.any() or flag_du.any() or flag_junction.any()):
                return res, True, "no interval to refine"
            pieces = refinement_pieces(err, o.defect_tol, tr.d, halve=flag_du)
            # a corner: quarter the interval (down to _JUNCTION_LENGTH) in one pass
            pieces = np.where(flag_junction, np.maximum(
                pieces, np.clip(np.ceil(tr.h / _JUNCTION_LENGTH), 2, 4)), pieces).astype(int)
            if int(pieces.sum()) > o.max_intervals:
                return res, False, f"mesh limit {o.max_intervals} intervals"
            mesh = split_mesh(tr.mesh, pieces)
            new = self._transcription(mesh, tr.form, tr.q_ref, minmax=tr.minmax)
            X, Uo = tr.evaluate_at(V, gamma, U, new.tau[1:])
            p = _interp_costates(tr, res.costates(), new.tau)
            w0 = np.r_[np.vstack([np.r_[V[0], X[0]], np.r_[gamma[0], X[1]]]).__truediv__(
                new.xs[:, None]).ravel(order="F"), Uo.ravel(order="F"),
                [s] if tr.minmax else []]
            w0 = np.clip(w0, new.lbw, new.ubw)
            J_ref = _next_reference(res)
            lam0 = (new.multipliers_from(tr, res.lam_g, p, J_ref) if new.rows_of
                    else new.multipliers_from_costates(p, J_ref))
            nxt = self._solve(new, w0, J_ref, "warm", lam_g0=lam0)
            if not nxt.converged:
                # the problem was solved on the coarser mesh: whatever IPOPT says, this is a
                # failure of the method, not evidence of infeasibility
                res.forced_status = Status.NLP_FAILED
                res.infeasible_detail = ""
                return res, False, (f"IPOPT stopped with {nxt.ipopt_status} on the refined mesh "
                                    f"of {new.N} intervals; the pass shown is the one of the "
                                    f"previous mesh ({tr.N} intervals)")
            change = abs(nxt.J - res.J) / max(abs(nxt.J), 1e-300)
            if tr.minmax:
                change = abs(nxt.arrays()[4] - s) / max(abs(s), 1e-300)
            res = nxt
            V, gamma, _, U, _ = res.arrays()
            settled = (change < o.tol
                       and not (res.tr.defect_estimate(V, gamma, U) > 10 * o.defect_tol).any()
                       and not (_junctions(res) & (res.tr.h > _JUNCTION_LENGTH)).any())
            if settled:
                return res, True, f"relative change of the objective {change:.2g}"
        return res, False, f"{o.max_refinements} refinements without meeting tol"

    def _polish(self, res: _NLPResult) -> _NLPResult | None:
        """The lift form on the final mesh, from the hodograph solution.

        Each C_L is confined to +-``_POLISH_STEP`` around its hodograph value (a trust region that
        keeps IPOPT from parking a point at a spurious minimiser of H); the polished solution is
        accepted only if no trust bound is active and J moved by less than 1e-6 (relative).
        """
        tr = res.tr
        V, gamma, C_L, _, s = res.arrays()
        lift = self._transcription(tr.mesh, _LIFT, tr.q_ref, minmax=tr.minmax)
        C0 = np.clip(C_L, *self.cl_bounds)
        lo = np.maximum(C0 - _POLISH_STEP, self.cl_bounds[0])
        hi = np.minimum(C0 + _POLISH_STEP, self.cl_bounds[1])
        sl = slice(lift.nx, lift.nx + lift.M)
        lift.lbw[sl], lift.ubw[sl] = lo, hi
        w0 = lift.pack(V, gamma, C0, s=s)
        lam0 = np.zeros(lift.ng)
        # carry the defect, path and boundary multipliers over (same row order within a block)
        old = res.lam_g[: tr.N * tr.nc].reshape(tr.N, tr.nc)
        blk = lam0[: lift.N * lift.nc].reshape(lift.N, lift.nc)
        blk[:, : tr.n_defect] = old[:, : tr.n_defect]
        for key, (a, b) in lift.rows_of.items():
            a0, b0 = tr.rows_of[key]
            blk[:, a:b] = old[:, a0:b0]
        lam0[lift.N * lift.nc:] = res.lam_g[tr.N * tr.nc:]
        pol = self._solve(lift, w0, res.J_ref, "polish", lam_g0=lam0)
        if not pol.converged:
            return None
        C_p = pol.arrays()[2]
        inner_lo = (lo > self.cl_bounds[0]) & (C_p <= lo + 1e-9)
        inner_hi = (hi < self.cl_bounds[1]) & (C_p >= hi - 1e-9)
        if inner_lo.any() or inner_hi.any():
            return None
        if tr.minmax:
            if abs(pol.arrays()[4] - s) > 1e-6 * abs(s):
                return None
        elif abs(pol.J - res.J) > 1e-6 * abs(res.J):
            return None
        return pol

    def _lowest_peak(self, res: _NLPResult) -> _NLPResult:
        """Continue the min-max solution in the weight of J towards 0 on its mesh.

        With the weight w the solution sits where the trade-off curve J*(peak) has the slope
        ``-J_ref / (w Q_ref)``.  Where J*(peak) is steep near the lowest peak (c2bar = 1 without
        C_L bounds: J rises by ~30 per W/cm^2) w = 1e-2 over-estimates the lowest peak by ~1e-4
        (relative); the peak settles to 1e-8 by w = 1e-5.  Where the lowest peak is a corner of
        J*(peak) (with C_L in [-1, 1] the J-optimal pass already has it) every w gives it.  The
        continuation stops once a step moves the peak by less than 5e-8 (relative): the peak
        has settled.  The pass returned is the one of largest w whose peak is within 1e-7 of the
        settled value: smaller weights leave the rest of the pass loosely determined.  (J of
        that pass is ill-conditioned: with the slope above, 1e-9 in the peak is ~1e-5 in J;
        for c2bar = 1 without C_L bounds passes whose peaks agree to 2e-8, on other meshes or
        from other starts, differ in J by up to 2e-5, relative; benchmarks/README.md.)
        """
        path = [(self.weight, res)]
        for w in _MINMAX_CONTINUATION:
            nxt = self._solve(res.tr, res.w, res.J_ref, "continue", lam_g0=res.lam_g,
                              lam_x0=res.lam_x, weight=w)
            if not nxt.converged:
                break
            path.append((w, nxt))
            s_old, s_new = res.arrays()[4], nxt.arrays()[4]
            res = nxt
            # settled: a tenfold smaller weight moved the peak by less than half the selection
            # tolerance below (with C_L in [-1, 1] the first step already does, and the two
            # further weights cost ~3x the rest of the solve)
            if abs(s_new - s_old) <= _MINMAX_SETTLED * abs(s_new):
                break
        s_final = path[-1][1].arrays()[4]
        for w, r in path:
            if abs(r.arrays()[4] - s_final) <= _MINMAX_SELECT * abs(s_final):
                self.weight = w
                return r
        return res  # pragma: no cover - the last entry always qualifies

    # -- the adaptive trust box (problems without C_L bounds; see the module notes) -----------
    def _trust_check(self, res: _NLPResult) -> dict | None:
        """Where the trust box is active at ``res``, the Hamiltonian's minimiser over all C_L.

        Returns None if the box is inactive, else a dict: ``box`` (the half-width solved
        with), ``action`` ("grow" with ``new_box``, or "degenerate" with ``reason``), the active
        ``e`` ranges, and at the active points the largest ``|C*|`` (inf where there is none)
        with its ``h1, h2`` and ``H_CC`` (the second derivative of H in C_L at C*, from ``H_CC
        = -2 K (H - h3)/C_D``).
        """
        from ..ocp.control_law import hamiltonian_control_part, unbounded_minimizer
        from ..ocp.hamiltonian import ocp_model

        tr = res.tr
        V, gamma, C_L, _, _ = res.arrays()
        hit = np.zeros(tr.M, dtype=bool)
        for side in (0, 1):
            if self.trust[side]:
                b = self.cl_bounds[side]
                hit |= np.abs(C_L - b) <= ACTIVE_CL * abs(b)
        if not hit.any():
            return None
        p = res.costates()[:, 1:]
        model = ocp_model(self.problem)
        Z = np.vstack([V[1:], gamma[1:], p])[:, hit]
        h1, h2, _ = model.evaluate(model.h123, tr.e[1:][hit], Z)
        veh = self.problem.vehicle
        C_star = np.asarray(unbounded_minimizer(h1, h2, veh.C_D0, veh.K), dtype=float)
        f_star = hamiltonian_control_part(C_star, h1, h2, veh.C_D0, veh.K)
        H_cc = -2.0 * veh.K * f_star / (veh.C_D0 + veh.K * C_star ** 2)
        side_ok = np.sign(C_star) == np.sign(C_L[hit])  # the minimiser is on the box's side
        mag = np.where(np.isfinite(C_star), np.abs(C_star), np.inf)
        k = int(np.argmax(mag))
        out = {"box": self.box, "J": float(res.J), "active_points": int(hit.sum()),
               "active_e_ranges": active_runs(hit, tr.e[1:]), "max_abs_C_star": float(mag[k]),
               "h1": float(h1[k]), "h2": float(h2[k]), "H_CC": float(H_cc[k]),
               "e_at_max": float(tr.e[1:][hit][k])}
        cap = self.o.cl_trust_max
        none = ~np.isfinite(C_star) | (mag > cap) | ~(H_cc > 0)
        if none.any():
            j = int(np.flatnonzero(none)[0])
            out.update(action="degenerate", reason=(
                f"at e = {tr.e[1:][hit][j]:.6g} (one of {int(none.sum())} such points) H has "
                f"no finite minimiser within |C_L| <= cl_trust_max = {cap:g} (h1 = "
                f"{h1[j]:.4g}, h2 = {h2[j]:.4g}, stationary point C* = {C_star[j]:.4g})"))
        elif self.box >= cap:
            out.update(action="degenerate", reason=(
                f"the box reached cl_trust_max = {cap:g} and is still active (H's minimiser "
                f"there is |C*| = {mag[k]:.4g})"))
        else:
            beyond = side_ok & (mag > self.box)
            target = 1.5 * float(mag[beyond].max()) if beyond.any() else 0.0
            out.update(action="grow", new_box=min(max(2.0 * self.box, target), cap))
        return out

    def _regrow(self, res: _NLPResult) -> _NLPResult:
        """The NLP with the grown box on ``res``'s mesh, from ``res`` (states and co-states)."""
        tr = self._transcription(res.tr.mesh, _HODOGRAPH, res.tr.q_ref, minmax=res.tr.minmax)
        V, gamma, C_L, _, s = res.arrays()
        w0 = tr.pack(V, gamma, C_L, s=s)
        J_ref = _next_reference(res)
        lam0 = tr.multipliers_from_costates(res.costates(), J_ref)
        return self._solve(tr, w0, J_ref, "warm", lam_g0=lam0)

    def _phases(self, guess, restart: _NLPResult | None = None):
        """Phase 1 (from ``guess``, or re-solved from ``restart``), refinement, the lowest peak,
        the polish: ``(result, hodograph result, mesh converged, note)``."""
        res = None
        if restart is not None:
            res = self._regrow(restart)
        if res is None or not res.converged:
            res = self._first(guess)
        # grow the box on the initial mesh first: refining a pass held by the box is wasted
        while res.converged and any(self.trust):
            check = self._trust_check(res)
            if check is None:
                break
            self.trust_rounds.append(check | {"intervals": res.tr.N})
            if check["action"] != "grow":  # decided on the initial mesh: refining changes nothing
                self.trust_verdict = check
                return res, res, False, f"not refined (trust-box verdict on {res.tr.N} intervals)"
            self._set_box(check["new_box"])
            nxt = self._regrow(res)
            # the warm start failed: the cold start with the grown box (never keep a pass
            # solved under the smaller box)
            res = nxt if nxt.converged else self._first(guess)
        mesh_ok, note = False, "not refined"
        if res.converged:
            if self.o.refine:
                res, mesh_ok, note = self._refined(res)
            else:
                mesh_ok, note = True, "refinement off"
        if res.converged and self.minmax:
            res = self._lowest_peak(res)
        hodograph = res
        if res.converged and self.o.polish:
            pol = self._polish(res)
            if pol is not None:
                res = pol
            else:
                note += "; the lift-form polish was rejected, the hodograph result is kept"
        return res, hodograph, mesh_ok, note

    # -- driver --------------------------------------------------------------------------------
    def run(self, guess) -> Solution:
        started = time.perf_counter()
        res, hodograph, mesh_ok, note = self._phases(guess)
        while res.converged and any(self.trust) and self.trust_verdict is None:
            check = self._trust_check(res)
            if check is None:
                break
            self.trust_rounds.append(check | {"intervals": res.tr.N})
            if check["action"] != "grow":
                self.trust_verdict = check
                break
            self._set_box(check["new_box"])
            res, hodograph, mesh_ok, note = self._phases(guess, restart=res)
        sol = _assemble(self, res, hodograph, mesh_ok, note, started)
        miss = max(abs(sol.verification.get("exit_V_error", math.inf)),
                   abs(sol.verification.get("exit_gamma_error", math.inf)))
        path_ok = (sol.verification.get("max_path_violation", 0.0)
                   <= self.o.tolerances.path_relative)
        if (sol.status == Status.VERIFICATION_FAILED and self.o.refine and mesh_ok
                and miss <= _RETRY_EXIT_MISS and path_ok):
            sol = self._finer(hodograph, miss, started) or sol
        return _open_side_check(self, sol)

    def _finer(self, hodograph: _NLPResult, miss: float, started: float) -> Solution | None:
        """The converged mesh flown misses the exit by ``miss`` (above the tolerance): refine
        from the hodograph result with a 100x smaller defect tolerance, polish, verify again.
        None if that does not converge."""
        o = self.o
        self.o = dataclasses.replace(o, defect_tol=0.01 * o.defect_tol, tol=min(o.tol, 1e-10))
        try:
            res, mesh_ok, note = self._refined(hodograph)
            if not res.converged:
                return None
            hod = res
            if o.polish:
                res = self._polish(res) or res
        finally:
            self.o = o
        note += (f"; refined again with defect_tol {0.01 * o.defect_tol:.0e} after an exit miss "
                 f"of {miss:.2g} on the first converged mesh")
        return _assemble(self, res, hod, mesh_ok, note, started)


#: junction intervals (where a bound or limit becomes active) are split down to this length (tau)
_JUNCTION_LENGTH = 1e-3

#: A hodograph point farther than this inside the polar's convex hull (1 - (2 w1 - 1)^2 - w2^2,
#: 0 on the polar) makes a relaxed optimum when the lift form cannot reproduce it.  Measured:
#: <= 1.5e-5 on the report's cases (free, C_L in [-1, 1], [-0.9, 0.9]); 0.19 and 0.68 where
#: the box [-0.7, 0.7], [-0.36, 0.36] makes the optimum chatter (benchmarks/README.md).
_RELAXED_GAP = 1e-3


def _relaxation(hodograph: _NLPResult) -> dict:
    """The largest gap of phase 1's hodograph inside the polar's convex hull, and the number and
    e span of the Radau points where it exceeds ``_RELAXED_GAP``."""
    tr = hodograph.tr
    if tr.form != _HODOGRAPH:
        return {"gap": 0.0, "points": 0, "e_span": None}
    Uh = hodograph.arrays()[3]
    gap = 1.0 - (2.0 * Uh[0] - 1.0) ** 2 - Uh[1] ** 2
    e = tr.e[1:]
    on = gap > _RELAXED_GAP
    span = (float(e[on].min()), float(e[on].max())) if on.any() else None
    return {"gap": float(np.max(gap)) if gap.size else 0.0, "points": int(on.sum()),
            "e_span": span}



#: Relative H gap (verification.control_check) above which a one-sided direct solution whose
#: multiplier co-states see a lower H far out on the open side is called degenerate: the
#: multiplier co-states carry ~1e-7 relative error (bench_direct), so the indirect method's 1e-9
#: would flag rounding; a genuinely degenerate pass shows gaps of 1e-4 (--cl-max 1.2: 4e-4).
_OPEN_SIDE_GAP = 1e-6


def _open_side_check(run, sol: Solution) -> Solution:
    """The minimum principle on the open side of a one-sided C_L bound, at the direct solution.

    With one infinite bound the NLP flies inside its trust box, where the finite bound can be
    H's minimiser while H is lower still far out on the open side (no admissible minimiser: the
    infimum is approached as C_L runs to infinity).  The box hides that; the multiplier
    co-states show it.  Checked for converged cost-minimising solves without path limits (a path
    limit's multipliers enter H), exactly as :func:`~.verification.control_check` checks the
    indirect method; a degenerate pass is a failed Solution with DEGENERATE_CONTROL.
    """
    from .verification import control_check

    pr = run.problem
    bounds = pr.cl_bounds
    one_sided = bounds is not None and (math.isinf(bounds[0]) != math.isinf(bounds[1]))
    if not (sol.success and one_sided) or run.minmax or pr.limits.any:
        return sol
    tr = sol.trajectory
    Z = np.vstack([tr[k] for k in ("V", "gamma", "p_V", "p_gamma")])
    mp = control_check(pr, tr["e"], Z, tr["C_L"])
    ver = {**sol.verification, "control_gap": mp["control_gap"],
           "control_gap_e": mp["control_gap_e"], "control_gap_far": mp["control_gap_far"]}
    if not (mp["control_gap_far"] and mp["control_gap"] > _OPEN_SIDE_GAP):
        return dataclasses.replace(sol, verification=ver)
    detail = (f"at e = {mp['control_gap_e']:.4g} km^2/s^2 the multiplier co-states give a lower "
              f"H far out on the open side of the one-sided bound (relative gap "
              f"{mp['control_gap']:.2g}); the |C_L| trust box hid it")
    return dataclasses.replace(sol, success=False, status=Status.DEGENERATE_CONTROL,
                               message=message_for(Status.DEGENERATE_CONTROL, detail),
                               verification=ver)

def _junctions(res: _NLPResult) -> np.ndarray:
    """Intervals (N,) next to a change of the active set (a C_L bound or a path limit becoming
    active or inactive between consecutive Radau points, within an interval or across a mesh
    point): the control has a corner there, which the NLP otherwise moves to the nearest mesh
    point."""
    tr = res.tr
    V, gamma, C_L, U, _ = res.arrays()
    lo, hi = tr.cl_bounds
    act = bound_activity(C_L, lo, hi)
    X = np.vstack([V, gamma])[:, 1:]
    Q, Ln, Qd = (np.asarray(v).ravel() for v in tr.path(tr.e[None, 1:], X, U))
    for val, lim in ((Q, tr.limits.qdot), (Ln, tr.limits.load), (Qd, tr.limits.dynamic_pressure)):
        if lim is not None:
            act.append(val >= lim * (1.0 - _ACTIVE))
    if tr.minmax:
        act.append(Q >= float(np.max(Q)) * (1.0 - _ACTIVE))
    return transition_intervals(act, tr.N, tr.d)


def _next_reference(res: _NLPResult) -> float:
    """The cost scale of the next NLP: the J of a solved one (a guess's J can be 30x off)."""
    return float(min(max(abs(res.J), 1e-6), 1e6)) if math.isfinite(res.J) else res.J_ref


def _reference_cost(tr: _Transcription, w0: np.ndarray) -> float:
    J = tr.cost(w0, 1.0)
    return float(min(max(abs(J), 1e-6), 1e6)) if math.isfinite(J) else 1.0


def _extrapolate_first(tr: _Transcription, C_L: np.ndarray) -> np.ndarray:
    """C_L at the start of every interval, from its control interpolant."""
    b0 = tr.rad.control_basis(np.array([0.0]))[0]
    return C_L.reshape(tr.N, tr.d) @ b0


def _interp_costates(tr: _Transcription, p: np.ndarray, tau_new: np.ndarray) -> np.ndarray:
    return np.vstack([np.interp(tau_new, tr.tau, p[i]) for i in range(2)])


# =============================================================================================
# Post-processing: trajectory, constraints, verification, status
# =============================================================================================
#: relative closeness to a path limit, and closeness of C_L to a bound, that count as active.  An
#: interior point leaves a slack mu/z at a constraint; where the multiplier z is small (the ends of
#: an arc, which the constraint leaves tangentially) that is 1e-5..1e-4, so smaller tolerances
#: break one arc into many.
_ACTIVE = 1e-4


def _constraint_report(run: _DirectSolve, traj: dict, s_peak: float | None) -> list[dict]:
    """``extra["constraints"]``: one row per imposed limit (and C_L bound), with the ``e`` ranges
    (over the Radau points) where it is active.  ``max_value`` is the extreme of the limited
    quantity on the side of the limit: the largest for an upper limit, the smallest for a lower
    one (``sense`` says which)."""
    lim = run.problem.limits
    e = traj["e"]
    rows = []

    def row(name, limit, unit, values, sense, active, **more):
        active = np.asarray(active, dtype=bool).copy()
        active[0] = False  # the entry state is given, not constrained
        # an arc that the limit joins tangentially shows single points with a larger barrier
        # slack (one per interval): they do not split the arc
        gap = ~active[1:-1] & active[:-2] & active[2:]
        active[1:-1] |= gap
        extreme = float(np.max(values) if sense == "upper" else np.min(values))
        rows.append({"name": name, "limit": float(limit), "unit": unit, "sense": sense,
                     "active_e_ranges": active_runs(active, e), "max_value": extreme, **more})

    def upper(name, limit, unit, values, **more):
        row(name, limit, unit, values, "upper", values >= limit * (1.0 - _ACTIVE), **more)

    if s_peak is not None:
        upper("qdot_max", s_peak, "W/cm^2", traj["qdot_w_cm2"],
              note="the lowest peak heating rate of any admissible pass (min-max)")
    elif lim.qdot_max_w_cm2 is not None:
        upper("qdot_max", lim.qdot_max_w_cm2, "W/cm^2", traj["qdot_w_cm2"])
    if lim.load_max_g is not None:
        upper("load_max", lim.load_max_g, "g", traj["load_g"])
    if lim.dynamic_pressure_max_kpa is not None:
        upper("dynamic_pressure_max", lim.dynamic_pressure_max_kpa, "kPa",
              traj["dynamic_pressure_kpa"])
    if lim.min_altitude_km is not None:
        h = traj["altitude_km"]
        row("min_altitude", lim.min_altitude_km, "km", h, "lower",
            h <= lim.min_altitude_km + _ACTIVE * max(abs(lim.min_altitude_km), 1.0))
    b = run.problem.cl_bounds
    if b is not None:
        C = traj["C_L"]
        for name, bound, sense in (("C_L_min", b[0], "lower"), ("C_L_max", b[1], "upper")):
            if math.isfinite(bound):
                side = 1.0 if sense == "upper" else -1.0
                row(name, bound, "", C, sense,
                    side * (C - bound) >= -ACTIVE_CL * max(1.0, abs(bound)))
    return rows


def _time_quadrature(tr: _Transcription, dt_de: np.ndarray) -> np.ndarray:
    """t (M+1,) at e1 and the Radau points, by the Radau integration matrix on each interval."""
    vals = dt_de[1:].reshape(tr.N, tr.d)
    inc = (vals @ tr.rad.A.T) * (tr.h * tr.de)[:, None]  # (N, d): int from interval start
    starts = np.r_[0.0, np.cumsum(inc[:, -1])[:-1]]
    return np.r_[0.0, (starts[:, None] + inc).ravel()]


class CollocationSchedule:
    """C_L as the collocation represents it: on each mesh interval the polynomial of degree
    ``d - 1`` through the values at its Radau points, clipped to the C_L bounds.

    This is the control the NLP was solved for; flying it reproduces the collocation solution to
    the accuracy of the transcription (a cubic spline through the same values rings at the
    corners of bound arcs and misses the exit speed by ~1e-4 km/s).  Call it with an energy (or
    array of energies), like an :class:`~aeroassist.dynamics.time_domain.EnergySchedule`.

    Parameters
    ----------
    x_mesh : array (N+1,)
        Mesh points in the independent variable (e, km^2/s^2; or t, s).
    values : array (N, d)
        C_L at the Radau points of each interval.
    degree : int
        Radau points per interval (d).
    bounds : (float, float) or None
    """

    def __init__(self, x_mesh, values, degree: int, bounds=None) -> None:
        self.x = np.asarray(x_mesh, dtype=float)
        d = int(degree)
        self.values = np.asarray(values, dtype=float).reshape(self.x.size - 1, d)
        rad = Radau(d)
        # monomial coefficients (highest power first) of each interval's polynomial in s
        basis = np.array([np.pad(p, (d - p.size, 0)) for p in rad._ctrl_polys])  # (d, d)
        self.coeffs = self.values @ basis
        self._x_list = self.x.tolist()
        self._c_list = self.coeffs.tolist()
        self.bounds = bounds

    def _scalar(self, x: float) -> float:
        xs = self._x_list
        x = min(max(x, xs[0]), xs[-1])
        k = min(max(bisect.bisect_right(xs, x) - 1, 0), len(xs) - 2)
        s = (x - xs[k]) / (xs[k + 1] - xs[k])
        c = 0.0
        for a in self._c_list[k]:
            c = c * s + a
        if self.bounds is not None:
            c = min(max(c, self.bounds[0]), self.bounds[1])
        return c

    def expression(self, x):
        """C_L at a CasADi expression ``x`` (SX or MX): the same clamped, clipped polynomials as
        piecewise-constant coefficients (:func:`casadi.pw_const`), for compiled integrators."""
        xs = ca.SX.sym("x")
        xc = ca.fmin(ca.fmax(xs, float(self.x[0])), float(self.x[-1]))
        inner = ca.DM(self.x[1:-1])

        def piecewise(values):
            return ca.pw_const(xc, inner, ca.DM(np.asarray(values, dtype=float)))

        s = (xc - piecewise(self.x[:-1])) * piecewise(1.0 / np.diff(self.x))
        c = 0.0
        for j in range(self.coeffs.shape[1]):
            c = c * s + piecewise(self.coeffs[:, j])
        if self.bounds is not None:
            c = ca.fmin(ca.fmax(c, float(self.bounds[0])), float(self.bounds[1]))
        return ca.Function("collocation_schedule", [xs], [c])(x)

    def __call__(self, x):
        if np.ndim(x) == 0:
            return self._scalar(float(x))
        xa = np.clip(np.asarray(x, dtype=float), self.x[0], self.x[-1])
        k = np.clip(np.searchsorted(self.x, xa, side="right") - 1, 0, self.x.size - 2)
        s = (xa - self.x[k]) / (self.x[k + 1] - self.x[k])
        c = np.zeros_like(s)
        for j in range(self.coeffs.shape[1]):
            c = c * s + self.coeffs[k, j]
        if self.bounds is not None:
            c = np.clip(c, *self.bounds)
        return c


def verify_schedule(problem, sched, flight_time_s: float,
                    tolerances: VerificationTolerances = DIRECT_TOLERANCES) -> dict:
    """Fly ``sched`` = C_L(e) in the time domain (planar (7)-(9), from the entry state) and
    measure the exit misses and the path limits of ``problem`` along the flight.

    The flight is :func:`~aeroassist.solvers.verification.fly_schedule` (compiled CVODES, rtol
    = atol = 1e-12, the schedule's polynomials as CasADi expressions; scipy's DOP853 through a
    Python right-hand side took ~3 s per flight in the study), on a grid of at most 0.1 s up to
    1.3 times ``flight_time_s``.

    Returns a dict: the keys of ``fly_schedule`` (``exit_V_error`` (km/s), ``exit_gamma_error``
    (rad) and ``exit_radius_error_km`` at the energy e2, ``time_domain_J`` (30), the path
    extremes), ``path_violation`` (relative excess per limit over the grid), ``passed`` and
    ``failures``.
    """
    pr = problem
    tol = tolerances
    T = float(flight_time_s)
    from ._core import quiet_failures

    t_max = max(1.3 * T, T + 30.0)
    try:
        with quiet_failures():  # a failing flight's C-level dump is not shown; it is a miss
            fly = fly_schedule(pr, sched.expression, (float(sched.x[0]), float(sched.x[-1])),
                               t_max, rtol=1e-12, atol=1e-12, n_grid=max(2000, int(t_max / 0.1)))
    except RuntimeError as exc:
        nan = math.nan
        fly = {"exit_V_error": math.inf, "exit_gamma_error": math.inf,
               "exit_radius_error_km": math.inf, "time_domain_status": f"failed ({exc})",
               "time_domain_flight_time_s": nan, "time_domain_peak_qdot_w_cm2": nan,
               "time_domain_peak_load_g": nan, "time_domain_peak_dynamic_pressure_kpa": nan,
               "time_domain_min_altitude_km": nan}
    out: dict[str, Any] = {**fly, "control_interpolation": type(sched).__name__}
    qd_max, ld_max = fly["time_domain_peak_qdot_w_cm2"], fly["time_domain_peak_load_g"]
    qq_max, h_min = fly["time_domain_peak_dynamic_pressure_kpa"], fly["time_domain_min_altitude_km"]
    lim = pr.limits
    viol = {}
    if lim.qdot_max_w_cm2 is not None:
        viol["qdot_max"] = float(qd_max / lim.qdot_max_w_cm2 - 1.0)
    if lim.load_max_g is not None:
        viol["load_max"] = float(ld_max / lim.load_max_g - 1.0)
    if lim.dynamic_pressure_max_kpa is not None:
        viol["dynamic_pressure_max"] = float(qq_max / lim.dynamic_pressure_max_kpa - 1.0)
    if lim.min_altitude_km is not None:
        viol["min_altitude"] = float((lim.min_altitude_km - h_min)
                                     / max(lim.min_altitude_km, 1.0))
    out["path_violation"] = viol
    out["max_path_violation"] = max([0.0, *viol.values()])
    out["tolerances"] = {"exit_V_km_s": tol.exit_V_km_s, "exit_gamma_rad": tol.exit_gamma_rad,
                         "path_relative": tol.path_relative}
    bad = []
    if fly["time_domain_status"] != "energy":
        bad.append(f"the re-integration did not reach e2 within {t_max:.4g} s "
                   f"({fly['time_domain_status']})")
    if not abs(out["exit_V_error"]) <= tol.exit_V_km_s:
        bad.append(f"exit V error {out['exit_V_error']:.3g} km/s")
    if not abs(out["exit_gamma_error"]) <= tol.exit_gamma_rad:
        bad.append(f"exit gamma error {out['exit_gamma_error']:.3g} rad")
    if not out["max_path_violation"] <= tol.path_relative:
        worst = max(viol, key=viol.get)
        bad.append(f"{worst} exceeded by {100 * viol[worst]:.2g} % on the re-integration")
    out["passed"] = not bad
    out["failures"] = bad
    return out


def _infeasibility_detail(run: _DirectSolve, res: _NLPResult) -> str:
    tr = res.tr
    g = np.asarray(tr.blocks.fg(res.w, [res.J_ref, 0.0])[1]).ravel()
    viol = np.maximum(tr.lbg - g, 0.0) + np.maximum(g - tr.ubg, 0.0)
    blk = viol[: tr.N * tr.nc].reshape(tr.N, tr.nc)
    parts = {"dynamics/boundary states": max(float(blk[:, : tr.n_defect].max(initial=0.0)),
                                             float(viol[tr.N * tr.nc:].max(initial=0.0)))}
    names = {"qdot": "heating-rate limit", "load": "load-factor limit",
             "dynamic_pressure": "dynamic-pressure limit"}
    for key, (a, b) in tr.rows_of.items():
        parts[names.get(key, key)] = float(blk[:, a:b].max(initial=0.0))
    worst = max(parts, key=parts.get)
    lim = run.problem.limits
    txt = (f"IPOPT converged to a point of minimal infeasibility on {tr.N} intervals; the "
           f"largest violation is of the {worst} ({parts[worst]:.3g}, scaled)")
    if lim.qdot_max_w_cm2 is not None and not run.minmax:
        txt += f"; requested heating-rate limit {lim.qdot_max_w_cm2:g} W/cm^2"
    return txt


def _assemble(run: _DirectSolve, res: _NLPResult, hodograph: _NLPResult, mesh_ok: bool,
              note: str, started: float) -> Solution:
    pr = run.problem
    tr = res.tr
    model = tr.model
    V, gamma, C_L, U, s = res.arrays()
    C0 = float(_extrapolate_first(tr, C_L)[0])
    C_full = np.r_[np.clip(C0, *run.cl_bounds), C_L]
    finite = bool(np.all(np.isfinite(np.r_[V, gamma, C_full])))
    pq = (model.path_quantities(tr.e, V, gamma, C_full) if finite
          else {k: np.full(tr.e.shape, np.nan) for k in model.path_names})
    p = res.costates()
    t = _time_quadrature(tr, pq["dt_de"]) if finite else np.full(tr.e.shape, np.nan)
    traj = {"e": tr.e.copy(), "t": t, "V": V, "gamma": gamma, "C_L": C_full, "p_V": p[0],
            "p_gamma": p[1], "altitude_km": pq["altitude_km"], "qdot_w_cm2": pq["qdot_w_cm2"],
            "load_g": pq["load_g"], "dynamic_pressure_kpa": pq["dynamic_pressure_kpa"]}
    s_peak = s * tr.q_ref if (run.minmax and s is not None) else None
    if run.minmax and finite:
        s_peak = float(np.max(pq["qdot_w_cm2"][1:]))
    constraints = _constraint_report(run, traj, s_peak) if finite else []
    # relaxation gap of phase 1 (0 when every point is on the drag polar)
    relaxed = _relaxation(hodograph)
    slack = relaxed["gap"]
    g = (np.asarray(tr.blocks.fg(res.w, [res.J_ref, 0.0])[1]).ravel() if finite
         else np.full(tr.ng, np.nan))
    blk = g[: tr.N * tr.nc].reshape(tr.N, tr.nc)
    residuals = {
        "max_defect": float(np.max(np.abs(blk[:, : tr.n_defect]))) if finite else math.nan,
        "boundary": float(np.max(np.abs(g[tr.N * tr.nc:] - tr.lbg[tr.N * tr.nc:])))
        if finite else math.nan,
        "max_defect_estimate": float(np.max(tr.defect_estimate(V, gamma, U))) if finite
        else math.nan,
    }
    # the last mesh refinement's change of J: a refined NLP ("warm") against the same NLP on the
    # mesh before it (not against an NLP of another form, objective, weight or trust box)
    for prev, last in reversed(list(zip(run.history[:-1], run.history[1:]))):
        if last["mode"] == "warm" and last["nlp"] == prev["nlp"]:
            residuals["J_change"] = abs(last["J"] - prev["J"]) / max(abs(last["J"]), 1e-300)
            break
    # the adaptive trust box (problems without C_L bounds): its rounds and final verdict
    verdict = run.trust_verdict
    extra: dict[str, Any] = {
        "constraints": constraints,
        "mesh": {"intervals": tr.N, "degree": tr.d, "points": int(tr.M + 1),
                 "tau": tr.mesh.tolist(), "e": (tr.e1 + tr.de * tr.mesh).tolist(),
                 "converged": mesh_ok, "note": note},
        "history": run.history,
        "ipopt_status": res.ipopt_status,
        "form": tr.form,
        "relaxation_gap": slack,
        # "relaxed_e_span" (below): the e span of a relaxed (chattering) optimum
        # (RELAXED_CONTROL); None otherwise
        "cl_bounds_used": list(run.cl_bounds),
        "cl_trust_bound": run.box if any(run.trust) else None,
        "trust_box": ({"initial": run.o.cl_trust, "final": run.box, "max": run.o.cl_trust_max,
                       "rounds": run.trust_rounds} if any(run.trust) else None),
        "costate_estimate": "NLP multipliers (Radau defects; p(e1) from the entry condition)",
    }
    if run.minmax:
        extra["min_peak_qdot_w_cm2"] = s_peak
        extra["objective"] = "minimize peak heating rate"
    verification: dict[str, Any] = {}
    if finite:
        extra["control_of_e"] = CollocationSchedule(tr.e1 + tr.de * tr.mesh,
                                                    C_L.reshape(tr.N, tr.d), tr.d, pr.cl_bounds)
    if finite and res.converged and run.o.verify:
        verification = verify_schedule(pr, extra["control_of_e"], float(traj["t"][-1]),
                                       run.o.tolerances)
    # a relaxed optimum: the lift-form polish was tried and rejected, phase 1 lies inside the
    # polar's convex hull, and (when verified) the NLP's lift flown misses -- the evidence
    relaxed_verdict = (res.converged and res is hodograph and run.o.polish
                       and relaxed["gap"] > _RELAXED_GAP
                       and not verification.get("passed", False))
    extra["relaxed_e_span"] = relaxed["e_span"] if relaxed_verdict else None
    detail = ""
    if not res.converged:
        status = res.status
        if status == Status.INFEASIBLE:
            detail = res.infeasible_detail or _infeasibility_detail(run, res)
        elif res.forced_status == Status.NLP_FAILED:
            detail = note
        else:
            detail = f"IPOPT: {res.ipopt_status} on {tr.N} intervals"
            if any(v is not None for v in dataclasses.astuple(run.limits)):
                detail += ("; no pass meeting the path limits was found, which suggests (but "
                           "does not prove) that they cannot all be met")
    elif verdict is not None:
        status = Status.DEGENERATE_CONTROL
        rng = ", ".join(f"[{a:.4f}, {b:.4f}]" for a, b in verdict["active_e_ranges"][:4])
        boxes = " -> ".join(f"{r['box']:g}" for r in run.trust_rounds)
        detail = (f"without C_L bounds the direct method limits |C_L| to {run.box:g} (trust box "
                  f"{boxes}), and that limit is active on e in {rng}: {verdict['reason']}; the "
                  f"pass has no finite minimiser near this one; impose C_L bounds (or raise "
                  f"cl_trust_max)")
    elif relaxed_verdict:
        # the lift form could not reproduce the hodograph optimum, which lies inside the
        # polar's convex hull: a drag the polar reaches only by switching ever faster between
        # the C_L bounds (a chattering control, H(C_L_min) = H(C_L_max) on a singular arc)
        status = Status.RELAXED_CONTROL
        (a, b), n = relaxed["e_span"], relaxed["points"]
        detail = (f"on {n} of {tr.M} collocation points between e = {a:.4f} and {b:.4f} "
                  f"km^2/s^2 the drag the NLP flies lies inside the drag polar's convex hull "
                  f"(gap up to {relaxed['gap']:.2g}), which C_L reaches only by switching "
                  f"between {run.cl_bounds[0]:g} and {run.cl_bounds[1]:g}; the relaxed "
                  f"problem's J = {res.J:.8g} is approached, not attained, by faster and faster "
                  f"switching (a vehicle that rotates its lift vector, bank-angle control, "
                  f"can fly it)")
    elif not mesh_ok:
        status = Status.MESH_LIMIT
        detail = note
    else:
        status = Status.SUCCESS
    if finite and res.converged and run.o.verify:
        if status == Status.SUCCESS and not verification["passed"]:
            status = Status.VERIFICATION_FAILED
            detail = "; ".join(verification["failures"])
    success = status == Status.SUCCESS
    if success:
        detail = (f"{tr.N} intervals of degree {tr.d}, {note}")
    J = res.J if finite else math.nan
    return Solution(
        success=success, status=status, message=message_for(status, detail), method="direct",
        nit=run.nit, nfev=run.nfev, residuals=residuals, cost=float(J), trajectory=traj,
        verification=verification, problem=pr, p0=p[:, 0].copy(),
        solve_time_s=time.perf_counter() - started, extra=extra,
    )


# =============================================================================================
# Command-line options (the CLI owns argv; these only declare and read the direct method's)
# =============================================================================================
def add_direct_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the direct method's options on ``parser`` (``aeroassist solve``).

    ``--qdot-max``, ``--load-max``, ``--dynamic-pressure-max``, ``--min-altitude`` set the path
    limits (overriding the config's [limits]); ``--minimize-peak-qdot`` solves the min-max
    problem; ``--direct-mesh`` and ``--direct-degree`` set the initial mesh; ``--cl-trust`` and
    ``--cl-trust-max`` the adaptive trust box of a problem without C_L bounds.
    """
    g = parser.add_argument_group("direct method (--method direct)")
    g.add_argument("--qdot-max", metavar="X", type=positive_float, default=None,
                   help="heating-rate limit Qdot <= X, W/cm^2")
    g.add_argument("--load-max", metavar="X", type=positive_float, default=None,
                   help="load-factor limit sqrt(L^2 + D^2)/(m g0) <= X, g (g0 = 9.80665 m/s^2)")
    g.add_argument("--dynamic-pressure-max", metavar="X", type=positive_float, default=None,
                   help="dynamic-pressure limit, kPa")
    g.add_argument("--min-altitude", metavar="X", type=nonnegative_float, default=None,
                   help="lowest admissible altitude, km")
    g.add_argument("--minimize-peak-qdot", action="store_true",
                   help="find the lowest peak heating rate of any admissible pass (min-max)")
    g.add_argument("--direct-mesh", metavar="N", type=count, default=None,
                   help="initial mesh intervals of the direct method (default 30)")
    g.add_argument("--direct-degree", metavar="D", type=count, default=None,
                   help="Radau points per interval (default 5)")
    g.add_argument("--cl-trust", metavar="X", type=positive_float, default=None,
                   help="initial trust box |C_L| <= X of a problem without C_L bounds (default "
                        "3); it grows where the Hamiltonian's minimiser lies beyond it")
    g.add_argument("--cl-trust-max", metavar="X", type=positive_float, default=None,
                   help="largest trust box (default 100): still active there, the solve ends "
                        "'degenerate control'")


def direct_from_args(problem, args: argparse.Namespace):
    """``(problem, kwargs)`` for :func:`solve_direct` from the options of
    :func:`add_direct_arguments`: the problem with the command-line limits applied, and the
    keyword arguments (``minimize_peak_qdot``, ``mesh``, ``degree``, ``cl_trust``,
    ``cl_trust_max``).  Raises ValueError (naming the option) if ``--cl-trust-max`` is below
    ``--cl-trust``."""
    lim = problem.limits
    changes = {}
    for opt, field_name in (("qdot_max", "qdot_max_w_cm2"), ("load_max", "load_max_g"),
                            ("dynamic_pressure_max", "dynamic_pressure_max_kpa"),
                            ("min_altitude", "min_altitude_km")):
        v = getattr(args, opt, None)
        if v is not None:
            changes[field_name] = v
    if changes:
        problem = problem.replace(limits=dataclasses.replace(lim, **changes))
    kwargs: dict[str, Any] = {"minimize_peak_qdot": bool(getattr(args, "minimize_peak_qdot",
                                                                 False))}
    if getattr(args, "direct_mesh", None) is not None:
        kwargs["mesh"] = int(args.direct_mesh)
    if getattr(args, "direct_degree", None) is not None:
        kwargs["degree"] = int(args.direct_degree)
    for opt in ("cl_trust", "cl_trust_max"):
        if getattr(args, opt, None) is not None:
            kwargs[opt] = float(getattr(args, opt))
    if "cl_trust" in kwargs or "cl_trust_max" in kwargs:
        lo, hi = kwargs.get("cl_trust", 3.0), kwargs.get("cl_trust_max", 100.0)
        if hi < lo:
            raise ValueError(f"--cl-trust-max {hi:g}: must be >= --cl-trust {lo:g}")
    return problem, kwargs
