"""The compiled engine: Radau collocation of the necessary conditions, solved by one damped Newton.

The scaled TPBVP of :mod:`._core` (``zt = z / D`` against ``s = (e - e1)/(e2 - e1)``, z = (V,
gamma, p_V, p_gamma), the right-hand side of
:class:`~aeroassist.ocp.hamiltonian.OptimalControlModel`: co-states by AD, the control law written
once) is collocated on a mesh of N intervals with the ``d`` flipped Legendre-Gauss-Radau points
of each (Radau IIA, the tables of the direct method, order ``2d - 1`` at the mesh points): on
interval k of width h_k, with nodes ``z_k0`` (the interval start) and ``z_kj`` (j = 1..d),

    z_kj - z_k0 - h_k sum_l A_jl f(s_kl, z_kl) = 0,   j = 1..d,

and the boundary conditions (27), (28).  The cost J (32) and the time t (31) are quadrature
states; they do not feed back into z, so they are the same Radau quadrature of the converged
nodes (``J_kj = J_k0 + h_k sum_l A_jl L_kl``) rather than Newton unknowns.

**Compiled once.**  The point function ``(s, zt, P) -> (f, df/dzt, (L, dt/de), switching)``
(CasADi AD of the one model), mapped over a chunk of points, is generated as C, compiled with the
system compiler and cached on disk (:func:`~aeroassist.solvers.fast.compile_functions`, key = a
hash of the serialised function, so it changes whenever the model does).  Everything that changes
between warm solves is an input ``P``: c2bar, the density factor, e1, e2 - e1 and the scales D
(the entry and exit states only enter the boundary rows, assembled in numpy).  c2bar enters
exactly linearly: its term of the running cost is ``c2bar D/m / edot = c2bar / V`` (eq. 32), which
contributes to h3 only, so the control law and every rate are ``f1 + (c2bar - 1)(f2 - f1)`` of
the models with c2bar = 1 and 2.  The density factor is the symbolic factor of
:class:`~aeroassist.dynamics.energy_domain.EnergyModel`.  The control bounds are part of the
model (a different compiled function per bounds; the law's branches are built from floats).

**Newton.**  The Jacobian is block-banded (each interval couples its d + 1 nodes) with kl = ku =
4d + 1 in the point-major ordering.  It is factored by condensation (each interval's interior
nodes eliminated inside the interval, then a band with kl = ku = 5 in the mesh-point nodes:
:mod:`._band`), else by a banded LU of the whole matrix.  The step is damped by Deuflhard's
natural monotonicity test (or a residual decrease), with a chord step in the quadratic phase
(:func:`_newton`).  When Newton fails from a warm start (a Solution of a neighbouring problem),
the one homotopy follows the parameters P from the guess's to the problem's.

**Mesh.**  After convergence the defect ``|P'(s) - f(P(s))|`` of each interval's polynomial is
measured between its nodes; intervals above the tolerance are split and the problem is re-solved
warm.  With control bounds, the switching points of the law (where the unbounded minimiser
crosses a bound, or the better bound changes) are located on the polynomials and mesh points are
moved onto them, so the right-hand side is smooth inside every interval and the saturated arcs
converge at full order.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import subprocess
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.linalg import lapack

from ..dynamics.energy_domain import EnergyModel
from ..models.atmosphere import ExponentialAtmosphere, PerturbedAtmosphere
from ..ocp.control_law import hamiltonian_control_part, unbounded_minimizer
from ..ocp.hamiltonian import OptimalControlModel
from ..problem import CostWeights
from . import _band
from ._core import clustered_grid, default_scales
from .collocation import _guess_arrays
from .fast import VMFunction, compile_functions
from .radau import Radau
from .result import TRAJECTORY_KEYS, Solution, Status, message_for
from .verification import assemble, reflight  # noqa: F401 (reflight moved to verification)

#: Points per call of the compiled point function (the last chunk is padded), and of the small
#: variant (switching-point searches).
CHUNK = 128
SMALL = 16

#: Number of times the symbolic point function was built and handed to the compiler (in this
#: process).  Warm solves with new parameters must not increase it.
CODE_GENERATIONS = 0

_FUNCTIONS: dict = {}

#: Run-time inputs of the point function (see :class:`_PointFunction`).
N_PARAMS = 8

#: A switching point of the control law counts as on the mesh within this distance (in s): the
#: law is continuous there with a kink, so a miss of delta costs O(delta^2) locally.
PIN_TOL = 1e-8

#: The split factor of :func:`_refine` in the mesh passes of a warm :func:`solve_engine`
#: (1 for a cold one): 4^(1/(d+1)) at d = 5, pieces for a quarter of the tolerance.  Measured
#: on the warm rows of benchmarks/bench_speed.py: density x1.3 2 mesh passes instead of 3 (the
#: children of an interval 420x over the tolerance were 1.5x over); x0.7 still 3 (children of
#: intervals 270-9300x over: 2.2-4.5x over before, 1.1-1.3x now); the rows 1-10x over split
#: into 2 as before.
WARM_SAFETY = 4.0 ** (1.0 / 6.0)

#: Where :func:`_switches` looks for sign changes: ``"nodes"`` (the collocation nodes) or
#: ``"fine"`` (2d + 2 points per interval on the polynomials, the earlier scan: 2.6 times the
#: points plus the interpolation; the same switches on the report's bounded case).
SWITCH_SCAN = "nodes"

#: Newton's full step is followed by the simplified (chord) correction it has already computed
#: when that correction is below this fraction of the step (Deuflhard's contraction estimate
#: theta: the quadratic phase), see :func:`_newton`.  Measured on the warm rows of
#: benchmarks/bench_speed.py: 0.25 takes chord steps too early (density x1.3: 14 iterations
#: instead of 12), 0.03 saves one iteration on c2bar, entry gamma and the bounded row.
CHORD_THETA = 0.03

#: The chord step in the Newton of :func:`solve_engine` (a switch for the tests and benchmarks:
#: the converged answer is the same, only the iterations differ).
CHORD = True

#: Factor the Newton matrix by condensation (``_band.Kernel.condensed``) rather than the band
#: LU of the whole matrix (a switch for the tests and benchmarks; the same linear system).
CONDENSE = True

#: Newton iterations of the exact exit from a penalty plan (:func:`replan_engine`).
POLISH_ITER = 8


@dataclass(frozen=True, slots=True)
class Engine:
    """The compiled engine's strategy: ``Engine(degree=5, tol=1e-10, mesh_tol=1e-7)``.

    Parameters
    ----------
    degree : int
        Radau points per interval d (4..8).
    tol : float
        Newton tolerance on the max-norm of the scaled residual.
    mesh_tol : float
        Largest admissible interval defect estimate (scaled, see :func:`solve_engine`).
    intervals : int
        Intervals of the initial mesh of a cold start (clustered at both ends).
    max_intervals : int
        Mesh limit.
    max_iter : int
        Newton iterations per mesh.
    samples : int
        Output samples per interval besides the Radau nodes (the Solution's trajectory; the
        nodes alone, 0, are dense enough for the verification's Hermite interpolant).
    """

    degree: int = 5
    tol: float = 1e-10
    mesh_tol: float = 1e-7
    intervals: int = 40
    max_intervals: int = 400
    max_iter: int = 30
    samples: int = 0

    name = "engine"

    def __post_init__(self) -> None:
        if int(self.degree) != self.degree or not 4 <= self.degree <= 8:
            raise ValueError(f"degree = {self.degree!r}: must be an integer in [4, 8]")
        for f in ("tol", "mesh_tol"):
            v = getattr(self, f)
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{f} = {v!r}: must be a finite number > 0")
        if int(self.intervals) != self.intervals or self.intervals < 2:
            raise ValueError(f"intervals = {self.intervals!r}: must be an integer >= 2")
        if int(self.max_intervals) != self.max_intervals or self.max_intervals < self.intervals:
            raise ValueError(
                f"max_intervals = {self.max_intervals!r}: must be an integer >= "
                f"intervals ({self.intervals})"
            )
        if int(self.max_iter) != self.max_iter or self.max_iter < 1:
            raise ValueError(f"max_iter = {self.max_iter!r}: must be an integer >= 1")
        if int(self.samples) != self.samples or self.samples < 0:
            raise ValueError(f"samples = {self.samples!r}: must be an integer >= 0")


# =============================================================================================
# The compiled point function


@functools.lru_cache(maxsize=256)
def split_density(atmosphere):
    """``(base, factor)`` with ``atmosphere = factor * base`` for the models where the factor is
    a pure density multiplier (so it becomes a run-time input); ``(atmosphere, 1.0)`` otherwise."""
    atm, k = atmosphere, 1.0
    if (
        isinstance(atm, PerturbedAtmosphere)
        and atm.scale_height_error == 0.0
        and atm.profile_rms == 0.0
    ):
        atm, k = atm.base, float(atm.density_bias)
    if isinstance(atm, ExponentialAtmosphere):
        rho0 = ExponentialAtmosphere.rho0_kg_km3  # the dataclass default: the report's rho0
        k *= atm.rho0_kg_km3 / rho0
        atm = dataclasses.replace(atm, rho0_kg_km3=rho0)
    return atm, k


def _model_key(problem, degree: int):
    base, _ = split_density(problem.atmosphere)
    return (problem.earth, base, problem.vehicle, problem.heating, problem.cost.c1bar, degree)


def symbolic_point_functions(problem, prefix: str = "engine") -> tuple[ca.Function, ca.Function]:
    """The symbolic point functions ``(full, lite)`` of :class:`_PointFunction` at one point
    (``full``: f, df/dzt, q, C_L, switching; ``lite``: f, q, C_L, switching, path), before
    mapping and compilation, named ``prefix + "_full"`` and ``prefix + "_lite"``; the exported
    re-planner generates its C from ``full``."""
    base, _ = split_density(problem.atmosphere)
    c1 = problem.cost.c1bar
    k = ca.SX.sym("k")
    models = [
        OptimalControlModel(
            problem.replace(atmosphere=base, cost=CostWeights(c1, c2)), density_factor=k
        )
        for c2 in (1.0, 2.0)
    ]
    m = models[0]
    s = ca.SX.sym("s")
    zt = ca.SX.sym("zt", 4)
    P = ca.SX.sym("P", N_PARAMS)
    c2, e1, De, D = P[0], P[2], P[3], P[4:8]
    e = e1 + De * s
    z = D * zt
    subs = (ca.vertcat(m.e, m.z, k), ca.vertcat(e, z, P[1]))
    C_star = ca.substitute(m.C_star, *subs)
    outs = []
    for mm in models:
        # the rates at fixed C_L (eq. 35 with C_L = C*): C* is the same for every c2bar, so
        # one C* serves both models and their expressions share everything but the cost
        en: EnergyModel = mm.energy
        ex = ca.vertcat(en.rates, mm.costate_rates, en.cost, en.dt_de)
        ex = ca.substitute(ex, ca.vertcat(mm.e, mm.z, k), ca.vertcat(e, z, P[1]))
        outs.append(ca.substitute(ex, mm.C_L, C_star))
    comb = outs[0] + (c2 - 1.0) * (outs[1] - outs[0])  # exact: c2bar enters linearly
    f = De * comb[:4] / D
    q = De * comb[4:6]
    veh = problem.vehicle
    bounds = problem.cl_bounds
    if bounds is not None and all(math.isfinite(b) for b in bounds):
        a, b = float(bounds[0]), float(bounds[1])
        h1, h2 = (ca.substitute(h, *subs) for h in (m.h1, m.h2))
        Cu = unbounded_minimizer(h1, h2, veh.C_D0, veh.K)
        dH = hamiltonian_control_part(b, h1, h2, veh.C_D0, veh.K) - hamiltonian_control_part(
            a, h1, h2, veh.C_D0, veh.K
        )
        sw = ca.vertcat(Cu - a, Cu - b, dH)
    else:
        sw = ca.SX.zeros(3)
    en0 = m.energy
    path = ca.substitute(
        ca.substitute(
            ca.vertcat(en0.altitude, en0.qdot, en0.load_g, en0.dynamic_pressure_kpa),
            ca.vertcat(m.e, m.z[:2], k),
            ca.vertcat(e, z[:2], P[1]),
        ),
        m.C_L,
        C_star,
    )
    full = ca.Function(
        f"{prefix}_full",
        [s, zt, P],
        [ca.vertcat(f, ca.vec(ca.jacobian(f, zt)), q, C_star, sw)],
        {"cse": True},
    )
    lite = ca.Function(
        f"{prefix}_lite", [s, zt, P], [ca.vertcat(f, q, C_star, sw, path)], {"cse": True}
    )
    return full, lite


class _PointFunction:
    """The compiled ``(s, zt, P) -> (f, df/dzt, q, switching)`` over chunks of points.

    ``P = (c2bar, density_factor, e1, De, D_V, D_gamma, D_pV, D_pgamma)``.  Outputs per point:
    ``f`` (4), ``df/dzt`` (16, column-major), ``q = De (L, dt/de)`` (2), ``C_L`` (1) and the
    switching functions (3, bounded problems; zero otherwise): unbounded minimiser minus each
    bound, and ``H(b) - H(a)`` (its sign picks the better bound).
    """

    n_params = N_PARAMS

    def __init__(self, problem) -> None:
        global CODE_GENERATIONS

        full, lite = symbolic_point_functions(problem)
        bounds = problem.cl_bounds
        self.instructions = full.n_instructions()
        fns = [
            full.map("engine_full_map", "serial", CHUNK, [2], []),
            lite.map("engine_lite_map", "serial", CHUNK, [2], []),
            lite.map("engine_lite_small", "serial", SMALL, [2], []),
        ]
        CODE_GENERATIONS += 1
        try:
            compiled = compile_functions(fns, "engine")
            self.backend = "c"
        except (OSError, RuntimeError, subprocess.CalledProcessError) as exc:
            compiled = [VMFunction(fn) for fn in fns]  # no working compiler: CasADi's VM
            self.backend = f"casadi-vm ({type(exc).__name__}: {exc})"
        self._full, self._lite, self._small = (
            _Chunked(c, n) for c, n in zip(compiled, (CHUNK, CHUNK, SMALL))
        )
        self.bounded = bounds is not None and all(math.isfinite(b) for b in bounds)

    def raw(self, S, Zt, P) -> np.ndarray:
        """The full output (26, M), C order: rows f (4), df/dzt (16, column-major), q (2), C_L,
        switching (3)."""
        return self._full(S, Zt, P)

    def __call__(self, S, Zt, P):
        """Rates and Jacobians at points ``S`` (M,), ``Zt`` (4, M): returns f (4, M), Jf (4, 4,
        M) with ``Jf[:, :, i] = df/dzt`` at point i, q (2, M), C_L (M,), switching (3, M)."""
        out = self._full(S, Zt, P)
        M = S.size
        # ca.vec is column-major: entry 4 col + row, so an F-order reshape gives [row, col, point]
        return (out[:4], out[4:20].reshape(4, 4, M, order="F"), out[20:22], out[22], out[23:26])

    def lite(self, S, Zt, P):
        """Without Jacobians: f (4, M), q (2, M), C_L (M,), switching (3, M), path (4, M) =
        (altitude km, Qdot W/cm^2, load g, dynamic pressure kPa)."""
        out = (self._small if S.size <= SMALL else self._lite)(S, Zt, P)
        return out[:4], out[4:6], out[6], out[7:10], out[10:14]


class _Chunked:
    """A mapped point function called chunk by chunk on preallocated buffers (the last chunk is
    padded with the last point)."""

    def __init__(self, fn, n: int) -> None:
        self.n = n
        self.S = np.zeros((1, n), order="F")
        self.Z = np.zeros((4, n), order="F")
        self.P = np.zeros((_PointFunction.n_params, 1), order="F")
        rows = fn._fn.size1_out(0) if isinstance(fn, VMFunction) else fn._out[0][0]
        self.out = np.zeros((rows, n), order="F")
        self.rows = rows
        if hasattr(fn, "bound"):
            self.call = fn.bound([self.S, self.Z, self.P], [self.out])
        else:

            def call(fn=fn):
                self.out[:] = fn(self.S, self.Z, self.P)[0]

            self.call = call

    def __call__(self, S, Zt, P) -> np.ndarray:
        M = S.size
        n = self.n
        res = np.empty((self.rows, M))
        self.P[:, 0] = P
        for c0 in range(0, M, n):
            m = min(n, M - c0)
            self.S[0, :m] = S[c0 : c0 + m]
            self.Z[:, :m] = Zt[:, c0 : c0 + m]
            if m < n:
                self.S[0, m:] = S[c0 + m - 1]
                self.Z[:, m:] = Zt[:, c0 + m - 1 : c0 + m]
            self.call()
            res[:, c0 : c0 + m] = self.out[:, :m]
        return res


def point_function(problem) -> _PointFunction:
    """The (cached per model) compiled point function of ``problem``."""
    key = _model_key(problem, 0)
    fn = _FUNCTIONS.get(key)
    if fn is None:
        fn = _FUNCTIONS[key] = _PointFunction(problem)
    return fn


def parameters(problem, D) -> np.ndarray:
    """The run-time inputs ``P`` of the point function for ``problem`` and scales ``D``."""
    _, k = split_density(problem.atmosphere)
    return np.array([problem.cost.c2bar, k, problem.e1, problem.e2 - problem.e1, *D], float)


# =============================================================================================
# Collocation on a mesh


class _Mesh:
    """Radau nodes of a mesh ``b`` (N+1,) on [0, 1]: points ``k d + j`` are ``b_k + h_k tau_j``."""

    def __init__(self, b: np.ndarray, radau: Radau) -> None:
        self.b = np.asarray(b, dtype=float)
        self.R = radau
        self.d = d = radau.d
        self.N = N = self.b.size - 1
        self.h = np.diff(self.b)
        self.s = np.concatenate(
            [[self.b[0]], (self.b[:-1, None] + self.h[:, None] * radau.tau[None, 1:]).ravel()]
        )
        self.n_pts = N * d + 1
        self.n = 4 * self.n_pts
        # banded storage: kl = ku = 4d + 1 (see the module docstring); ab[kl + ku + i - j, j]
        self.kl = self.ku = 4 * d + 1
        self.ld = 2 * self.kl + self.ku + 1
        self.A = np.ascontiguousarray(radau.A, dtype=float)  # for the compiled band (C order)
        coef = np.array([p[::-1] for p in radau._state_polys])  # [j, power], lowest first
        self._coef = coef
        self._dcoef = coef[:, 1:] * np.arange(1, d + 1)[None, :]
        self._powers = np.arange(d + 1)

    @functools.cached_property
    def _band_index(self):
        """Scatter indices of :meth:`band` (built on first use: the compiled kernel of
        :mod:`._band` assembles the band without them)."""
        N, d, ld, n = self.N, self.d, self.ld, self.n
        k, j, c, l, cp = np.meshgrid(
            np.arange(N),
            np.arange(1, d + 1),
            np.arange(4),
            np.arange(d + 1),
            np.arange(4),
            indexing="ij",
        )
        rows = 2 + 4 * (k * d + j - 1) + c
        cols = 4 * (k * d + l) + cp
        extra_r = np.array([0, 1, n - 2, n - 1])
        extra_c = np.array([0, 1, n - 4, n - 3])
        block = (self.kl + self.ku + rows - cols + ld * cols).ravel()
        bc = self.kl + self.ku + extra_r - extra_c + ld * extra_c
        eye = np.eye(d)[None, :, None, :, None] * np.eye(4)[None, None, :, None, :]
        return block, bc, eye  # eye (1, d, 4, d, 4): the identity part of d r_kj / d z_kl

    def nodes_of(self, k: int) -> slice:
        return slice(k * self.d, k * self.d + self.d + 1)

    def evaluate(self, W: np.ndarray, s: np.ndarray, *, derivative: bool = False):
        """The collocation polynomials ``W`` (., n_pts) at ``s`` (m,): values (and d/ds)."""
        s = np.asarray(s, dtype=float)
        k = np.clip(np.searchsorted(self.b, s, side="right") - 1, 0, self.N - 1)
        tau = (s - self.b[k]) / self.h[k]
        # the Lagrange basis on (0, tau_1..tau_d) as polynomials in tau (monomial coefficients)
        T = tau[:, None] ** self._powers[None, :]
        val = T @ self._coef.T  # (m, d+1)
        der = (T[:, :-1] @ self._dcoef.T) if derivative else None
        idx = k[:, None] * self.d + np.arange(self.d + 1)[None, :]  # (m, d+1)
        Wk = W[:, idx]  # (., m, d+1)
        out = np.einsum("cmj,mj->cm", Wk, val)
        if derivative:
            return out, np.einsum("cmj,mj->cm", Wk, der) / self.h[k]
        return out

    def residual(self, W, F, t_start, t_end, exit_w=None) -> np.ndarray:
        """Boundary rows and collocation defects (point-major), see the module docstring.

        With ``exit_w`` (2,) the exit rows are the transversality conditions of a stiff
        penalty on the exit miss instead of the exit conditions (28):
        ``p(e2) - exit_w (z(e2) - target) = 0`` in scaled units (see :func:`replan_engine`)."""
        N, d = self.N, self.d
        Fi = F[:, 1:].reshape(4, N, d)
        Wi = W[:, 1:].reshape(4, N, d)
        W0 = W[:, :-1:d]
        r = Wi - W0[:, :, None] - self.h[None, :, None] * np.einsum("jl,cnl->cnj", self.R.A, Fi)
        end = W[:2, -1] - t_end if exit_w is None else W[2:, -1] - exit_w * (W[:2, -1] - t_end)
        return np.concatenate([W[:2, 0] - t_start, r.transpose(1, 2, 0).ravel(), end])

    def band(self, Jf, exit_w=None) -> np.ndarray:
        """The Jacobian of :meth:`residual` in LAPACK band storage, from df/dz (4, 4, n_pts)."""
        N, d = self.N, self.d
        block, bc, eye = self._band_index
        Ji = Jf[:, :, 1:].reshape(4, 4, N, d).transpose(2, 0, 3, 1)  # [k, c, l, c']
        vals = np.empty((N, d, 4, d + 1, 4))
        vals[:, :, :, 0, :] = -np.eye(4)[None, None]
        vals[:, :, :, 1:, :] = (
            eye - self.h[:, None, None, None, None] * self.R.A[None, :, None, :, None] * Ji[:, None]
        )
        ab = np.zeros((self.ld, self.n), order="F")
        flat = ab.ravel(order="F")  # a view (F-contiguous)
        flat[block] = vals.ravel()
        flat[bc] = 1.0
        if exit_w is not None:  # d/dz of p(e2) - exit_w (z(e2) - target): rows n-2, n-1
            n, o = self.n, self.kl + self.ku
            flat[o + self.ld * (n - 4) + 2], flat[o + self.ld * (n - 3) + 2] = -exit_w
            flat[o + self.ld * (n - 2)] = flat[o + self.ld * (n - 1)] = 1.0
        return ab

    def defects(self, W, fn, P) -> np.ndarray:
        """Defect estimate per interval: ``h_k max |P_k'(s) - f(s, P_k(s))|`` at the midpoints
        between the nodes (scaled units)."""
        tau = 0.5 * (self.R.tau[:-1] + self.R.tau[1:])
        s = (self.b[:-1, None] + self.h[:, None] * tau[None, :]).ravel()
        Zs, dZ = self.evaluate(W, s, derivative=True)
        f = fn.lite(s, Zs, P)[0]
        err = np.abs(dZ - f).reshape(4, self.N, tau.size).max(axis=(0, 2))
        return self.h * err


def _residual(mesh: _Mesh, W, out, t_start, t_end, exit_w=None) -> np.ndarray:
    """The collocation residual from the nodes and the point function's raw output."""
    kern = _band.kernel()
    if kern is not None:
        return kern.residual(mesh.N, mesh.d, mesh.h, mesh.A, W, out, t_start, t_end, exit_w)
    return mesh.residual(W, out[:4], t_start, t_end, exit_w)


def _factor(mesh: _Mesh, out, exit_w=None):
    """Factor the Newton matrix at the raw output ``out``: ``(info, solve)`` (info != 0: a zero
    pivot), by the compiled kernel of :mod:`._band` or LAPACK (the same algorithm)."""
    kern = _band.kernel()
    kl, ku = mesh.kl, mesh.ku
    if kern is not None and CONDENSE:
        info, solve = kern.condensed(mesh.N, mesh.d, mesh.h, mesh.A, out, exit_w)
        if info != -1:  # -1: a tiny pivot inside an interval; the band LU pivots across them
            return info, solve
    if kern is not None:
        ab = np.empty((mesh.ld, mesh.n), order="F")
        piv = np.empty(mesh.n, dtype=np.int32)
        kern.band(mesh.N, mesh.d, mesh.h, mesh.A, out, kl, ku, mesh.ld, ab, exit_w)
        info = kern.factor(ab, kl, ku, piv)
        return info, lambda b: kern.solve(ab, kl, ku, piv, b)
    Jf = out[4:20].reshape(4, 4, out.shape[1], order="F")
    lu, lpiv, info = lapack.dgbtrf(mesh.band(Jf, exit_w), kl, ku, overwrite_ab=1)
    return info, lambda b: lapack.dgbtrs(lu, kl, ku, b, lpiv)[0]


def _newton(
    mesh: _Mesh,
    fn,
    W,
    P,
    t_start,
    t_end,
    *,
    tol: float,
    max_iter: int,
    exit_w=None,
    chord=False,
    keep=False,
):
    """Damped Newton on the collocation equations; returns (W, status, detail, nit, rmax).

    The step length follows Deuflhard's natural monotonicity test (the simplified Newton
    correction at the trial point, with the same factorisation, must shrink; scale-invariant,
    which matters for the co-states' very different sizes), with a decrease of the residual
    accepted too.  The matrix is factored by the compiled kernel of :mod:`._band`: by
    condensation of each interval's interior nodes (:data:`CONDENSE`), else the band LU of the
    whole matrix (LAPACK's ``dgbtrf``/``dgbtrs`` without a compiler).

    With ``chord``, a full step whose simplified correction ``dxbar`` is below
    :data:`CHORD_THETA` times the step (the quadratic phase) is followed by that correction
    too (a chord step: no new factorisation, one more evaluation), kept when the residual
    falls.  ``nit`` counts factorisations.  Newton still solves the same equations to the
    same tolerance: the chord step only changes the iterates.  With ``keep`` the last
    factorisation of a converged solve is kept (:func:`_keep_factor`) for the density tangent
    of a warm start from this solution.
    """
    if exit_w is not None:
        exit_w = np.ascontiguousarray(exit_w, dtype=float)

    def evaluate(W):
        out = fn.raw(mesh.s, W, P)
        if not np.all(np.isfinite(out[:20])):
            return None
        return _residual(mesh, W, out, t_start, t_end, exit_w), out

    def factor(out):
        return _factor(mesh, out, exit_w)

    out = evaluate(W)
    if out is None:
        return W, Status.INTEGRATION_FAILED, "non-finite rates at the initial guess", 0, np.inf
    r, raw = out
    nit = 0
    alpha = 1.0
    solve = None
    while True:
        rmax = float(np.max(np.abs(r)))
        if rmax <= tol:
            if keep and solve is not None and exit_w is None:
                _LAST[:] = [(mesh, W, P, solve, r)]
            return W, Status.SUCCESS, "", nit, rmax
        if nit >= max_iter:
            return (
                W,
                Status.MAX_ITERATIONS,
                f"{max_iter} iterations, residual {rmax:.3g}",
                nit,
                rmax,
            )
        nit += 1
        info, solve = factor(raw)
        if info != 0:
            return W, Status.SINGULAR_JACOBIAN, f"at iteration {nit}", nit, rmax
        dw = solve(-r)
        if not np.all(np.isfinite(dw)):
            return W, Status.SINGULAR_JACOBIAN, f"at iteration {nit}", nit, rmax
        dW = dw.reshape(-1, 4).T
        ndx = float(np.linalg.norm(dw))
        rn = float(np.linalg.norm(r))
        alpha = min(1.0, 4.0 * alpha)
        while alpha >= 1.0 / 4096:
            Wt = W + alpha * dW
            o2 = evaluate(Wt)
            if o2 is not None:
                rt = o2[0]
                rtmax = float(np.max(np.abs(rt)))
                if rtmax <= tol:  # converged: accepted whatever the tests below say
                    W, (r, raw) = Wt, o2
                    break
                nrt = float(np.linalg.norm(rt))
                dwb = solve(-rt)
                ndxb = float(np.linalg.norm(dwb))
                if ndxb <= (1.0 - 0.25 * alpha) * ndx or nrt <= (1.0 - 1e-4 * alpha) * rn:
                    W, (r, raw) = Wt, o2
                    if chord and alpha == 1.0 and ndxb <= CHORD_THETA * ndx:
                        # the simplified correction dwb is at hand: take it too (a chord step
                        # with the same factorisation), kept if the residual falls
                        o3 = evaluate(Wt + dwb.reshape(-1, 4).T)
                        if o3 is not None and (
                            float(np.linalg.norm(o3[0])) < nrt
                            or float(np.max(np.abs(o3[0]))) <= tol
                        ):
                            W, (r, raw) = Wt + dwb.reshape(-1, 4).T, o3
                    break
                # the step the monotonicity model predicts, at most halving
                denom = float(np.linalg.norm(dwb - (1.0 - alpha) * dw))
                pred = ndx * alpha * alpha / (2.0 * denom) if denom > 0 else 0.5 * alpha
                alpha = min(0.5 * alpha, max(pred, 0.1 * alpha))
            else:
                alpha *= 0.5
        else:
            return (
                W,
                Status.LINE_SEARCH_FAILED,
                f"at iteration {nit}, residual {rmax:.3g}",
                nit,
                rmax,
            )


def _switches(mesh: _Mesh, fn, W, P) -> np.ndarray:
    """Energies (s) where the bounded control law changes branch, located on the polynomials.

    The branch changes where the unbounded minimiser crosses a bound (switching functions 0, 1)
    or, outside the bounds, where the better bound changes (function 2).  Sign changes are
    bracketed between the collocation nodes (d + 1 per interval, where the nodes themselves
    are the states: no interpolation) and refined by Illinois to ~1e-14.
    """
    if SWITCH_SCAN == "nodes":
        s = mesh.s
        sw = fn.lite(s, W, P)[3]
    else:
        tau = np.linspace(0.0, 1.0, 2 * mesh.d + 2)
        s = np.unique((mesh.b[:-1, None] + mesh.h[:, None] * tau[None, :]).ravel())
        sw = fn.lite(s, mesh.evaluate(W, s), P)[3]
    outside = (sw[0] < 0) | (sw[1] > 0)
    lo, hi = [], []
    for i in range(3):
        g = sw[i]
        ch = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]
        if i == 2:  # only a switch where the minimiser is outside the bounds at both ends
            ch = ch[outside[ch] & outside[ch + 1]]
        for j in ch:
            lo.append((i, s[j]))
            hi.append(s[j + 1])
    if not lo:
        return np.empty(0)
    which = np.array([i for i, _ in lo])
    a = np.array([x for _, x in lo])
    b = np.array(hi)
    cols = np.arange(a.size)

    def g(x):
        return fn.lite(x, mesh.evaluate(W, x), P)[3][which, cols]

    # Illinois (modified regula falsi) on each bracket: superlinear, and the bracket is kept
    ga, gb = g(a), g(b)
    for _ in range(40):
        denom = gb - ga
        c = np.where(denom != 0, b - gb * (b - a) / np.where(denom != 0, denom, 1.0), 0.5 * (a + b))
        c = np.clip(c, np.minimum(a, b), np.maximum(a, b))
        gc = g(c)
        flip = np.sign(gc) != np.sign(gb)
        a, ga = np.where(flip, b, a), np.where(flip, gb, 0.5 * ga)
        b, gb = c, gc
        if np.all((np.abs(b - a) <= 1e-14) | (gc == 0)):
            break
    a = b
    return np.sort(0.5 * (a + b))


def _pin(b: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, float]:
    """Move the nearest interior mesh point onto each switch ``sigma`` (or insert one when the
    nearest is far); returns the new mesh and the largest distance moved."""
    b = b.copy()
    moved = 0.0
    fixed = np.zeros(b.size, bool)
    fixed[[0, -1]] = True
    for x in sigma:
        i = int(np.argmin(np.abs(b - x)))
        dist = abs(b[i] - x)
        moved = max(moved, dist)
        if dist <= 1e-14:
            fixed[i] = True
            continue
        width = (b[min(i + 1, b.size - 1)] - b[max(i - 1, 0)]) / 2
        if fixed[i] or dist > 0.3 * width:
            j = int(np.searchsorted(b, x))
            b = np.insert(b, j, x)
            fixed = np.insert(fixed, j, True)
        else:
            b[i] = x
            fixed[i] = True
    return b, moved


def _refine(b: np.ndarray, err: np.ndarray, tol: float, d: int, safety: float = 1.0):
    """Split each interval whose defect estimate exceeds ``tol`` into enough equal parts (the
    estimate scales like h^(d+1)), ``safety`` times more (at least 2, at most 8)."""
    pieces = np.where(
        err > tol, np.clip(np.ceil(safety * (err / tol) ** (1.0 / (d + 1))), 2, 8), 1
    )
    m = pieces.astype(int)
    k = np.repeat(np.arange(b.size - 1), m)
    i = np.arange(1, m.sum() + 1) - np.repeat(np.cumsum(m) - m, m)  # 1..m in each interval
    # each interval's np.linspace(b_k, b_k+1, m + 1)[1:], exactly: i * step + b_k, the last b_k+1
    pts = i * ((b[k + 1] - b[k]) / m[k]) + b[k]
    last = i == m[k]
    pts[last] = b[k[last] + 1]
    return np.concatenate([b[:1], pts])


# =============================================================================================
# The solve


_MESHES: dict = {}


def _mesh(b: np.ndarray, radau: Radau) -> _Mesh:
    """The (cached: warm solves re-use their guess's mesh) :class:`_Mesh` of breakpoints ``b``."""
    key = (radau.d, b.tobytes())
    m = _MESHES.get(key)
    if m is None:
        if len(_MESHES) >= 64:
            _MESHES.pop(next(iter(_MESHES)))
        m = _MESHES[key] = _Mesh(b, radau)
    return m


def _targets(problem, D):
    start = np.array([problem.entry.speed_km_s, problem.entry.gamma_rad]) / D[:2]
    end = np.array([problem.exit.speed_km_s, problem.exit.gamma_rad]) / D[:2]
    return start, end


def _start(problem, guess, opts: Engine, radau: Radau):
    """Mesh, scaled nodes, scales and the guess's own (P, targets) for the homotopy (or None)."""
    warm = isinstance(guess, Solution) and "engine" in guess.extra
    if warm:
        g = guess.extra["engine"]
        if g["degree"] == opts.degree:
            D = g["D"]
            mesh = _mesh(g["mesh"], radau)
            same = np.isclose(guess.problem.e1, problem.e1, rtol=0, atol=1e-13) and np.isclose(
                guess.problem.e2, problem.e2, rtol=0, atol=1e-13
            )
            if same:
                W = g["W"].copy()
                kept = _FACTORS.pop(_factor_key(mesh, W), None) if _FACTORS else None
                if kept is not None:  # a guess in use stays among the kept factorisations
                    _keep_factor(mesh, W, *kept)
                k_old, k_new = g["P"][1], split_density(problem.atmosphere)[1]
                if k_new != k_old:
                    W = _density_tangent(mesh, point_function(problem), W, g["P"], k_new)
            else:
                _, Z = _guess_arrays(guess, problem, 2001)
                s = clustered_grid(2001)
                W = np.vstack([np.interp(mesh.s, s, row) for row in Z]) / D[:, None]
            # the homotopy starts where the guess solves: the same compiled model only
            same_model = _model_key(guess.problem, 0) == _model_key(problem, 0)
            back = (g["P"], *_targets(guess.problem, D)) if same and same_model else None
            return mesh, W, D, back
    mesh = _mesh(clustered_grid(opts.intervals + 1, strength=0.75), radau)
    ct = guess.extra.get("costate_of_e") if isinstance(guess, Solution) else None
    if (
        ct is not None
        and np.isclose(guess.problem.e1, problem.e1)
        and np.isclose(guess.problem.e2, problem.e2)
    ):
        Z = ct(problem.e1 + (problem.e2 - problem.e1) * mesh.s)
    else:
        _, Zg = _guess_arrays(guess, problem, 2001)
        s = clustered_grid(2001)
        Z = np.vstack([np.interp(mesh.s, s, row) for row in Zg])
    D = default_scales(problem, Z)
    return mesh, Z / D[:, None], D, None


#: The last factorisations of converged solves (:func:`_keep_factor`), newest last.
_FACTORS: dict = {}

#: The last factorisation of a converged ``_newton(keep=True)`` (solve_engine keeps it when
#: its nodes are the solution's).
_LAST: list = []

#: How many :data:`_FACTORS` are kept (each ~0.35 MB at N = 87, d = 5).
KEEP_FACTORS = 4


def _factor_key(mesh: _Mesh, W) -> tuple:
    return (mesh.d, mesh.b.tobytes(), np.ascontiguousarray(W).tobytes())


def _keep_factor(mesh: _Mesh, W, P, solve, r) -> None:
    """Keep ``solve`` (the Newton matrix's last factorisation, at the iterate one step before
    the converged nodes ``W``: the tangent of a warm start from W needs no new one) and the
    residual ``r`` at W for the parameters ``P``."""
    key = _factor_key(mesh, W)
    _FACTORS.pop(key, None)
    _FACTORS[key] = (np.array(P, float), solve, r)
    while len(_FACTORS) > KEEP_FACTORS:
        _FACTORS.pop(next(iter(_FACTORS)))


def _density_tangent(mesh: _Mesh, fn, W, P_old, k_new: float) -> np.ndarray:
    """The first-order predictor of the nodes for the density factor ``k_new``: ``W + (k_new -
    k) dW/dk`` with ``dW/dk = -J^-1 dr/dk`` at the previous solution ``W`` (parameters
    ``P_old``, factor k).  dr/dk is a forward difference of the compiled residual, whose
    evaluation at k also gives J (a starting point only: the solution is Newton's on the exact
    equations; two point-function evaluations and one factorisation, not counted in ``nit``,
    or one evaluation when the solve that gave W kept its last factorisation, see
    :data:`_FACTORS`); the nodes unchanged if the factorisation fails.  Measured on the
    report case from c2bar = 1 (Newton iterations on the first mesh, against the
    altitude-shift predictor :func:`_shift_density`): x0.7 14 (16), x1.1 5 (8), x1.3 9 (10);
    the same counts as the central difference of before.  Measured and not adopted: the
    tangent in log k (x0.7, x1.3: Newton fails), a second-order Taylor term from a second
    difference of the residual (one iteration fewer for the cost of about one), two to four
    continuation steps (more factorisations in all), a Newton step at k_new accepted
    unconditionally (x0.7: 67), and the mesh and nodes moved with the front of the
    climb-out near s = 0.89 (it moves by -0.022 in s at x0.7, +0.011 at x1.3; even with the
    shift taken from the solution: x0.7 11, x1.3 6 on the first mesh)."""
    k = float(P_old[1])
    dk = 1e-6 * k
    z2 = np.zeros(2)
    P0 = np.array(P_old, float)
    Pk = P0.copy()
    Pk[1] = k + dk
    kept = _FACTORS.get(_factor_key(mesh, W)) if KEEP_FACTORS else None
    if kept is not None and np.array_equal(kept[0], P0):
        _, solve, r0 = kept  # the factorisation of the solve that gave W
    else:
        out = fn.raw(mesh.s, W, P0)
        if not np.all(np.isfinite(out[:20])):
            return W
        r0 = _residual(mesh, W, out, z2, z2)
        info, solve = _factor(mesh, out)
        if info != 0:
            return W
    dr = _residual(mesh, W, fn.raw(mesh.s, W, Pk), z2, z2) - r0
    dr[:2] = dr[-2:] = 0.0  # the boundary rows do not depend on k (r0 may hold the targets)
    T = solve(-dr / dk).reshape(-1, 4).T
    Wn = W + (k_new - k) * T
    return Wn if np.all(np.isfinite(Wn)) else W


def _shift_density(problem, mesh, W, D, log_ratio: float, e=None) -> np.ndarray:
    """The warm nodes for a density factor changed by ``exp(log_ratio)``: the pass moved up by
    the local scale height times ``log_ratio`` (the same density at the same energy), with
    the co-states kept; tapered to zero at the boundary states, which stay fixed."""
    mu, rE = problem.earth.mu_km3_s2, problem.earth.radius_km
    if e is None:
        e = problem.e1 + (problem.e2 - problem.e1) * mesh.s
    Z = W * D[:, None]
    r = 2.0 * mu / (Z[0] ** 2 + 2.0 * e)  # eq. (19)
    # the scale height of the base model (a density factor does not change it): one cached
    # instance, whose compiled functions are built once, not per perturbed copy
    base = split_density(problem.atmosphere)[0]
    base = _BASES.setdefault(base, base)  # equal models: the first instance
    if isinstance(base, ExponentialAtmosphere):  # eq. (24): H = beta, no evaluation needed
        H = np.full(r.shape, base.scale_height_km)
    else:
        H = np.asarray(base.local_scale_height_km(r - rE), dtype=float)
    taper = (1.0 - np.exp(-mesh.s / TAPER)) * (1.0 - np.exp(-(1.0 - mesh.s) / TAPER))
    r_new = r + H * log_ratio * taper
    V2 = 2.0 * mu / r_new - 2.0 * e
    if not np.all(np.isfinite(V2)) or np.any(V2 <= 0):
        return W
    Wn = W.copy()
    Wn[0] = np.sqrt(V2) / D[0]
    return Wn


_BASES: dict = {}

#: Width (in s) of the taper of the density-shift predictor at the boundary states.
TAPER = 1e-9


def _chord_newton(mesh, fn, W, P, t_start, t_end, opts):
    """:func:`_newton` as a solve's first mesh and its mesh passes run it: the options'
    tolerance and iteration limit, the chord step, the last factorisation kept."""
    return _newton(mesh, fn, W, P, t_start, t_end, tol=opts.tol, max_iter=opts.max_iter,
                   chord=CHORD, keep=CHORD)


def _homotopy(mesh, fn, W, P0, P1, ends0, ends1, opts, budget=40, exit_w=None):
    """Follow the parameters from ``P0`` (where ``W`` solves) to ``P1``: adaptive steps."""
    lam, step, nit, steps = 0.0, 0.5, 0, 0
    status, detail, rmax = Status.CONTINUATION_FAILED, "", np.inf
    while lam < 1.0 and steps < budget:
        nxt = min(1.0, lam + step)
        Pl = P0 + nxt * (P1 - P0)
        ts = ends0[0] + nxt * (ends1[0] - ends0[0])
        te = ends0[1] + nxt * (ends1[1] - ends0[1])
        Wn, st, detail, it, rmax = _newton(
            mesh, fn, W, Pl, ts, te, tol=opts.tol, max_iter=opts.max_iter, exit_w=exit_w
        )
        nit += it
        steps += 1
        if st == Status.SUCCESS:
            lam, W, step = nxt, Wn, min(1.0, 2.0 * step)
        else:
            step *= 0.5
            if step < 1.0 / 256:
                break
    if lam >= 1.0:
        status, detail = Status.SUCCESS, ""
    else:
        detail = f"homotopy stopped at lambda = {lam:.3g} after {steps} steps"
    return W, status, detail, nit, rmax, steps


def solve_engine(
    problem,
    guess,
    *,
    opts: Engine | None = None,
    tol: float | None = None,
    verify: bool = True,
    throw: bool = True,
) -> Solution:
    """Solve the TPBVP with the compiled engine from a guess.

    Parameters
    ----------
    problem : TransferProblem
    guess : Solution or object with ``e`` (n,) and ``Z`` (4, n)
        A trajectory (states and co-states).  A Solution of the engine is a warm start: its mesh,
        nodes and scales are re-used, and the compiled function is the same whenever only c2bar,
        the density factor, the entry or exit state change.
    opts : Engine, optional
        The strategy (degree, tolerances, mesh limits); default ``Engine()``.
    tol : float, optional
        Overrides ``opts.tol`` (Newton residual).
    verify, throw : bool
        As in :func:`~aeroassist.solvers.api.solve`.

    Returns
    -------
    Solution
        ``method = "engine"``; ``residuals``: ``collocation_max`` (scaled Newton residual) and
        ``defect_max`` (the largest interval defect estimate); ``extra["engine"]`` holds the mesh,
        the scaled nodes, the scales and the parameters (the warm start of the next solve), and
        ``extra`` the mesh size, the switching points, the mesh passes and the homotopy steps.
    """
    started = time.perf_counter()
    opts = opts or Engine()
    if tol is not None:
        opts = dataclasses.replace(opts, tol=tol)
    radau = _radau(opts.degree)
    fn = point_function(problem)
    mesh, W, D, back = _start(problem, guess, opts, radau)
    # a warm start's first mesh is the guess's, sized for the guess: where the neighbour's
    # solution exceeds the defect tolerance by much (the climb-out front that moved with the
    # density), h^(d+1) underestimates the split needed and a third pass followed
    safety = WARM_SAFETY if isinstance(guess, Solution) and "engine" in guess.extra else 1.0
    P = parameters(problem, D)
    t_start, t_end = _targets(problem, D)
    nit_total, passes, hom_steps = 0, 0, 0
    W, status, detail, nit, rmax = _chord_newton(mesh, fn, W, P, t_start, t_end, opts)
    nit_total += nit
    retries = 0
    while (
        status in (Status.LINE_SEARCH_FAILED, Status.MAX_ITERATIONS)
        and back is None
        and retries < 4
        and mesh.N < opts.max_intervals
    ):
        # the mesh may be too coarse to hold a solution near the guess: refine where the
        # current iterate's defects are largest and retry from it
        retries += 1
        err = mesh.defects(W, fn, P)
        new_b = _refine(mesh.b, err, max(opts.mesh_tol, np.quantile(err, 0.5)), opts.degree)
        W, mesh, status, detail, nit, rmax = _resolve(
            mesh, new_b, W, fn, P, t_start, t_end, opts, radau
        )
        nit_total += nit
    if status != Status.SUCCESS and back is not None:
        Wg = guess.extra["engine"]["W"].copy()
        W, status, detail, nit, rmax, hom_steps = _homotopy(
            mesh, fn, Wg, back[0], P, back[1:], (t_start, t_end), opts
        )
        nit_total += nit
    sigma = np.empty(0)
    err = np.full(mesh.N, np.inf)
    while status == Status.SUCCESS:
        passes += 1
        err = mesh.defects(W, fn, P)
        new_b, moved = mesh.b, 0.0
        if np.max(err) > opts.mesh_tol:
            new_b = _refine(mesh.b, err, opts.mesh_tol, opts.degree, safety)
        if fn.bounded:
            sigma = _switches(mesh, fn, W, P)
            new_b, moved = _pin(new_b, sigma)
        if new_b.size == mesh.b.size and moved <= PIN_TOL:
            break
        if new_b.size - 1 > opts.max_intervals:
            status = Status.MESH_LIMIT
            detail = (
                f"{new_b.size - 1} intervals needed > max_intervals = {opts.max_intervals}"
                f" (largest defect {np.max(err):.3g} > {opts.mesh_tol:g})"
            )
            break
        if passes > 30:
            status, detail = Status.MESH_LIMIT, "30 mesh passes"
            break
        W, mesh, status, detail, nit, rmax = _resolve(
            mesh, new_b, W, fn, P, t_start, t_end, opts, radau
        )
        nit_total += nit
    converged = status == Status.SUCCESS
    if converged and _LAST and _LAST[0][0] is mesh and _LAST[0][1] is W and KEEP_FACTORS:
        _keep_factor(mesh, W, *_LAST[0][2:])
    _LAST.clear()
    sol = _assemble(
        problem,
        mesh,
        fn,
        W,
        D,
        P,
        opts,
        converged=converged,
        status=status,
        detail=detail,
        nit=nit_total,
        rmax=rmax,
        err=err,
        sigma=sigma,
        passes=passes,
        hom_steps=hom_steps,
        started=started,
        verify=verify,
    )
    return sol.raise_for_status() if throw else sol


_RADAU: dict[int, Radau] = {}


def _radau(degree: int) -> Radau:
    return _RADAU.get(degree) or _RADAU.setdefault(degree, Radau(degree))


def replan_engine(
    problem,
    previous: Solution,
    *,
    e0: float | None = None,
    x0=None,
    opts: Engine | None = None,
    homotopy_budget: int = 40,
    exit="exact",
    exit_weights=(1e7, 1e7),
    density_predictor: bool = False,
    refine_on_failure: int = 0,
    throw: bool = False,
) -> Solution:
    """Re-plan the pass from ``(e0, x0)`` on the mesh of a previous engine plan (no mesh change).

    The re-planner of the guidance and of the exported C (:mod:`aeroassist.solvers.export`,
    which runs this algorithm step for step, with the exact exit; its linear solver is the
    band LU of the whole Newton matrix where this function uses the condensed factorisation of
    :mod:`._band`: the same linear system, plans equal to the Newton tolerance): the previous
    plan's mesh on s in [0, 1] is mapped onto [e0, e2]; the nodes start from its polynomials
    at the new energies (the nodes themselves when e0 and e2 are unchanged); one damped Newton
    (no chord step: the exported C's iterates); when it fails, the homotopy from the previous
    plan's parameters and boundary states (where its nodes solve) to the new ones.  The scales
    D are the previous plan's.

    Parameters
    ----------
    problem : TransferProblem
        c2bar, the density factor (a density multiplier of the previous plan's model), the exit
        state and e2 are taken from it (its compiled model must be the previous plan's).
    previous : Solution
        An engine Solution (``extra["engine"]``): the design pass or the last plan.
    e0 : float, optional
        Energy at the start of the plan (default ``problem.e1``), km^2/s^2.
    x0 : (float, float), optional
        (V km/s, gamma rad) at ``e0`` (default the problem's entry state).
    opts : Engine, optional
        ``tol`` and ``max_iter`` are used (the degree is the previous plan's).
    homotopy_budget : int
        Newton solves of the homotopy at most (0: no homotopy).
    exit : {"exact", "penalty"} or tuple of them
        How the exit conditions (28) are imposed: exactly, or as the stiff penalty
        ``(W_V dV^2 + W_gamma dgamma^2)/2`` on the exit miss (transversality ``p(e2) = W
        miss``; late in the pass the exit state is controllable in one direction only, see
        :mod:`aeroassist.solvers.fast`); a tuple is tried in order, Newton in each mode first,
        then the homotopy in each.  When the first mode is the exact exit and only the penalty
        converged, at most :data:`POLISH_ITER` Newton iterations of the exact exit start from
        the penalty plan (measured on the nominal closed-loop flight: a re-plan whose exact
        Newton fails from the warm start converges from the penalty plan in 4).
        ``extra["exit_mode"]`` says which one converged.
    exit_weights : (float, float)
        ``(W_V, W_gamma)`` of the penalty, s^2/km^2 and 1/rad^2 (those of the fast re-planner).
    density_predictor : bool
        When the density factor changed, start from the previous plan moved up by the local
        scale height times the log of the ratio (the predictor of :func:`solve_engine`; not in
        the exported C, whose plans equal this function's without it).
    refine_on_failure : int
        When every attempt fails, halve every interval of the previous plan's mesh and try
        again, at most this many times (the plan returned is on the finer mesh; not in the
        exported C).
    throw : bool
        Raise SolveError on failure (default: return the failed Solution).

    Returns
    -------
    Solution
        Unverified, ``method = "engine"``, on the previous plan's mesh; ``extra["engine"]`` is
        the warm start of the next re-plan.
    """
    started = time.perf_counter()
    opts = opts or Engine()
    g = previous.extra["engine"]
    radau = _radau(int(g["degree"]))
    if _model_key(previous.problem, 0) != _model_key(problem, 0):
        raise ValueError("replan_engine: the problem's compiled model differs from the plan's")
    fn = point_function(problem)
    mesh = _mesh(g["mesh"], radau)
    D = np.asarray(g["D"], float)
    e0 = problem.e1 if e0 is None else float(e0)
    if x0 is None:
        x0 = (problem.entry.speed_km_s, problem.entry.gamma_rad)
    P = parameters(problem, D)
    P[2], P[3] = e0, problem.e2 - e0
    t_start = np.asarray(x0, float) / D[:2]
    t_end = np.array([problem.exit.speed_km_s, problem.exit.gamma_rad]) / D[:2]
    modes = (exit,) if isinstance(exit, str) else tuple(exit)
    if not modes or any(m not in ("exact", "penalty") for m in modes):
        raise ValueError(f"exit = {exit!r}: must be 'exact', 'penalty' or a tuple of them")
    w_pen = np.asarray(exit_weights, float) * D[:2] / D[2:]  # scaled: rows divided by D_p
    W_prev, P_prev = g["W"], g["P"]
    nit, hom_steps = 0, 0
    for attempt in range(1 + int(refine_on_failure)):
        if attempt:  # halve every interval: the previous plan's polynomials on the finer mesh
            fine = _mesh(np.sort(np.r_[mesh.b, 0.5 * (mesh.b[:-1] + mesh.b[1:])]), radau)
            W_prev, mesh = mesh.evaluate(W_prev, fine.s), fine
        if P_prev[2] == P[2] and P_prev[3] == P[3]:
            W0 = W_prev.copy()
        else:
            e = P[2] + P[3] * mesh.s
            W0 = mesh.evaluate(W_prev, np.clip((e - P_prev[2]) / P_prev[3], 0.0, 1.0))
        if density_predictor and P[1] != P_prev[1]:
            W0 = _shift_density(
                problem, mesh, W0, D, math.log(P[1] / P_prev[1]), e=P[2] + P[3] * mesh.s
            )
        for used in modes:
            W, status, detail, it, rmax = _newton(
                mesh,
                fn,
                W0.copy(),
                P,
                t_start,
                t_end,
                tol=opts.tol,
                max_iter=opts.max_iter,
                exit_w=None if used == "exact" else w_pen,
            )
            nit += it
            if status == Status.SUCCESS:
                break
        if status == Status.SUCCESS and used == "penalty" and modes[0] == "exact":
            # the exact exit failed from the warm start but the penalty plan (its exit miss is
            # p(e2) / W) is a start close to the exact plan: a few Newton steps from it
            We, st, _, it, rm = _newton(
                mesh, fn, W.copy(), P, t_start, t_end, tol=opts.tol, max_iter=POLISH_ITER
            )
            nit += it
            if st == Status.SUCCESS:
                W, rmax, used = We, rm, "exact"
        if status != Status.SUCCESS and homotopy_budget > 0:
            # from the previous plan's own boundary states (its nodes solve for these)
            ends0 = (W_prev[:2, 0].copy(), W_prev[:2, -1].copy())
            for used in modes:
                W, status, detail, it, rmax, steps = _homotopy(
                    mesh,
                    fn,
                    W_prev.copy(),
                    P_prev,
                    P,
                    ends0,
                    (t_start, t_end),
                    opts,
                    homotopy_budget,
                    exit_w=None if used == "exact" else w_pen,
                )
                nit += it
                hom_steps += steps
                if status == Status.SUCCESS:
                    break
        if status == Status.SUCCESS:
            break
    sol = _assemble(
        problem,
        mesh,
        fn,
        W,
        D,
        P,
        opts,
        converged=status == Status.SUCCESS,
        status=status,
        detail=detail,
        nit=nit,
        rmax=rmax,
        err=np.zeros(mesh.N),
        sigma=np.empty(0),
        passes=0,
        hom_steps=hom_steps,
        started=started,
        verify=False,
    )
    sol.residuals.pop("defect_max", None)  # not measured: the mesh is the previous plan's
    sol.extra["exit_mode"] = used
    return sol.raise_for_status() if throw else sol


def _resolve(mesh, new_b, W, fn, P, t_start, t_end, opts, radau):
    """Re-solve on a new mesh from the old polynomials (warm)."""
    new = _mesh(np.asarray(new_b, float), radau)
    W_new = mesh.evaluate(W, new.s)
    W_new, status, detail, nit, rmax = _chord_newton(new, fn, W_new, P, t_start, t_end, opts)
    return W_new, new, status, detail, nit, rmax


def _assemble(
    problem,
    mesh,
    fn,
    W,
    D,
    P,
    opts,
    *,
    converged,
    status,
    detail,
    nit,
    rmax,
    err,
    sigma,
    passes,
    hom_steps,
    started,
    verify,
):
    N, d = mesh.N, mesh.d
    finite = bool(np.all(np.isfinite(W)))
    if finite:
        at_nodes = fn.lite(mesh.s, W, P)
        q = at_nodes[1]
        qi = q[:, 1:].reshape(2, N, d)
        incr = mesh.h[None, :, None] * np.einsum("jl,cnl->cnj", mesh.R.A, qi)  # J, t at nodes
        Q0 = np.concatenate([np.zeros((2, 1)), np.cumsum(incr[:, :, -1], axis=1)], axis=1)
        Qn = np.concatenate([np.zeros((2, 1)), (Q0[:, :-1, None] + incr).reshape(2, -1)], axis=1)
        if opts.samples:
            tau = np.unique(np.r_[mesh.R.tau, np.linspace(0.0, 1.0, opts.samples + 2)])
            s = np.r_[(mesh.b[:-1, None] + mesh.h[:, None] * tau[None, :-1]).ravel(), 1.0]
            Zs = mesh.evaluate(W, s) * D[:, None]
            Qs = mesh.evaluate(Qn, s)
            J, t = Qs[0], Qs[1]
            J[-1], t[-1] = Qn[0, -1], Qn[1, -1]
        else:  # the nodes themselves
            s, Zs, J, t = mesh.s, W * D[:, None], Qn[0], Qn[1]
        finite = bool(np.all(np.isfinite(Zs)) and np.all(np.isfinite(Qn)))
    if not finite:
        s = mesh.s
        Zs = W * D[:, None]
        J = t = np.full(s.shape, np.nan)
        if converged:
            converged, status, detail = False, Status.INTEGRATION_FAILED, "non-finite output"
    e = P[2] + P[3] * s
    extra = {
        "engine": {
            "mesh": mesh.b.copy(),
            "W": W.copy(),
            "D": np.asarray(D, float).copy(),
            "P": P.copy(),
            "degree": d,
        },
        "intervals": N,
        "degree": d,
        "switches_e": P[2] + P[3] * sigma,
        "mesh_passes": passes,
        "homotopy_steps": hom_steps,
        "backend": fn.backend,
    }
    emax = float(np.max(err)) if np.size(err) and np.all(np.isfinite(err)) else math.inf
    residuals = {"collocation_max": rmax, "defect_max": emax}
    if verify or not finite:
        return assemble(
            problem,
            method="engine",
            e=e,
            Z=Zs,
            J=J,
            t=t,
            converged=converged,
            status=status,
            detail=detail,
            nit=nit,
            nfev=0,
            residuals=residuals,
            started=started,
            verify=verify,
            extra=extra,
        )
    # Unverified: the trajectory's control and path quantities from the compiled function
    # (assemble would rebuild the symbolic model of every new problem in CasADi's VM).
    _, _, C_L, _, path = at_nodes if not opts.samples else fn.lite(s, Zs / D[:, None], P)
    if converged and np.max(np.abs(C_L)) > 1e3:
        converged, status = False, Status.DEGENERATE_CONTROL
        detail = f"max |C_L| = {np.max(np.abs(C_L)):.3g}"
    if converged:
        status, detail = Status.SUCCESS, ""
    ct = EngineTrajectory(problem, mesh, W, D, P, fn)
    extra["costate_of_e"] = ct
    extra["control_of_e"] = _EngineSchedule(ct)
    traj = {
        "e": e,
        "t": t,
        "V": Zs[0],
        "gamma": Zs[1],
        "C_L": C_L,
        "p_V": Zs[2],
        "p_gamma": Zs[3],
        "altitude_km": path[0],
        "qdot_w_cm2": path[1],
        "load_g": path[2],
        "dynamic_pressure_kpa": path[3],
    }
    return Solution(
        success=converged,
        status=status,
        message=message_for(status, detail),
        method="engine",
        nit=int(nit),
        nfev=0,
        residuals=residuals,
        cost=float(J[-1]),
        trajectory=traj,
        verification={},
        problem=problem,
        p0=Zs[2:, 0].copy(),
        solve_time_s=time.perf_counter() - started,
        extra=extra,
    )


class EngineTrajectory:
    """z(e) = (V, gamma, p_V, p_gamma) from the collocation polynomials themselves (the interface
    of :class:`~aeroassist.solvers.verification.CostateTrajectory`: ``traj(e)`` is (4,) for a
    scalar e, (4, m) for an array; :meth:`control` is the law at z(e), compiled)."""

    def __init__(self, problem, mesh: _Mesh, W, D, P, fn) -> None:
        self.problem = problem
        self._mesh, self._W, self._D, self._P, self._fn = mesh, W, np.asarray(D, float), P, fn
        self.e = P[2] + P[3] * mesh.s
        self.Z = W * self._D[:, None]

    @functools.cached_property
    def model(self):
        from ..ocp.hamiltonian import ocp_model

        return ocp_model(self.problem)

    def _s(self, e):
        e = np.atleast_1d(np.asarray(e, dtype=float))
        return np.clip((e - self._P[2]) / self._P[3], 0.0, 1.0)

    def __call__(self, e):
        Z = self._mesh.evaluate(self._W, self._s(e)) * self._D[:, None]
        return Z if np.ndim(e) else Z[:, 0]

    def control(self, e):
        """C_L(e) from the control law at the interpolated state and co-state."""
        s = self._s(e)
        C = self._fn.lite(s, self._mesh.evaluate(self._W, s), self._P)[2]
        return C if np.ndim(e) else float(C[0])


class _EngineSchedule:
    """C_L(e) of an engine solution for the time-domain integrator (scalar calls)."""

    def __init__(self, traj: EngineTrajectory) -> None:
        self.traj = traj

    def __call__(self, e):
        return self.traj.control(float(e))


def failed_solution(problem, status: Status, detail: str) -> Solution:
    """A failed engine Solution without a trajectory (bad input found before any solve)."""
    nan2 = np.full(2, np.nan)
    return Solution(
        success=False,
        status=status,
        message=message_for(status, detail),
        method="engine",
        nit=0,
        nfev=0,
        residuals={},
        cost=math.nan,
        trajectory=dict.fromkeys(TRAJECTORY_KEYS, nan2),
        verification={},
        problem=problem,
    )
