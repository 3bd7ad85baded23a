"""The Hamiltonian (34) and the co-state equations (35), derived by automatic differentiation.

``H = L(e, x, C_L) + p^T f(e, x, C_L)`` is built from the energy-domain model's single definition
(:class:`~aeroassist.dynamics.energy_domain.EnergyModel`); the co-state right-hand sides
``p' = -dH/dx`` are CasADi derivatives of it, with dρ/dV through the altitude (26) included.  The
report's printed (40)-(41) are not used (they carry printing errors, see ERRATA.md); they appear
only in the tests.

Because ``H C_D`` is a quadratic polynomial in C_L for this model (every term of L and f is either
independent of C_L or proportional to 1/C_D, or to C_L/C_D), the coefficients h1, h2, h3 of the
form (36) are obtained exactly by evaluating ``H C_D`` at C_L = 0, 1, -1 -- again from the model,
not typed.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ..dynamics.energy_domain import energy_model
from .control_law import optimal_lift


class OptimalControlModel:
    """Symbolic necessary conditions of one problem.

    Attributes (CasADi SX)
    ----------------------
    e, x = (V, gamma), p = (p_V, p_gamma), C_L, z = (V, gamma, p_V, p_gamma)
    H : Hamiltonian (34) with C_L free.
    h1, h2, h3 : coefficients of (36).
    C_star : the optimal control (global minimiser of H over the admissible set).
    costate_rates : ``-dH/dx`` at fixed C_L (eq. 35).
    z_rates : ``(f, -dH/dx)`` with C_L = C_star: the 4th-order system of the TPBVP.

    Compiled functions
    ------------------
    rhs(e, z) -> z';  jac(e, z) -> dz'/dz;  control(e, z) -> C*;  H_star(e, z) -> H(C*);
    dH_de(e, z) -> partial dH/de at fixed (x, p, C*);  quad(e, z) -> (L, dt/de);
    H_fixed(e, x, p, C_L) and costate_fixed(e, x, p, C_L) for tests.
    """

    def __init__(self, problem, density_factor=None) -> None:
        self.problem = problem
        if density_factor is None:
            m = energy_model(problem)
        else:  # a symbolic density factor: a parametrised model (expressions only, see below)
            from ..dynamics.energy_domain import EnergyModel

            m = EnergyModel(problem, density_factor)
        self.density_factor = density_factor
        self.energy = m
        e, x, C_L = m.e, m.x, m.C_L
        p = ca.SX.sym("p", 2)
        self.e, self.x, self.p, self.C_L = e, x, p, C_L
        self.z = ca.vertcat(x, p)
        H = m.cost + ca.dot(p, m.rates)  # eq. (34)
        self.H = H
        veh = problem.vehicle
        C_D = veh.drag_coefficient(C_L)
        G = H * C_D  # = h1 + h2 C_L + h3 C_D(C_L), exactly, for this model
        G0 = ca.substitute(G, C_L, 0.0)
        Gp = ca.substitute(G, C_L, 1.0)
        Gm = ca.substitute(G, C_L, -1.0)
        self.h2 = 0.5 * (Gp - Gm)
        self.h3 = (0.5 * (Gp + Gm) - G0) / veh.K
        self.h1 = G0 - self.h3 * veh.C_D0
        self.bounds = problem.cl_bounds
        self.C_star = optimal_lift(self.h1, self.h2, veh.C_D0, veh.K, self.bounds)
        self.costate_rates = -ca.gradient(H, x)  # eq. (35), C_L held fixed
        z_rates = ca.vertcat(m.rates, self.costate_rates)
        self.z_rates = ca.substitute(z_rates, C_L, self.C_star)
        if density_factor is not None:  # parametrised: the caller builds its own functions
            return
        H_star = ca.substitute(H, C_L, self.C_star)
        dH_de = ca.substitute(ca.jacobian(H, e), C_L, self.C_star)
        L_star = ca.substitute(m.cost, C_L, self.C_star)
        dt_star = ca.substitute(m.dt_de, C_L, self.C_star)
        z = self.z
        self.rhs = ca.Function("tpbvp_rhs", [e, z], [self.z_rates], ["e", "z"], ["dz_de"])
        self.jac = ca.Function("tpbvp_jac", [e, z], [ca.jacobian(self.z_rates, z)],
                               ["e", "z"], ["J"])
        self.control = ca.Function("control", [e, z], [self.C_star], ["e", "z"], ["C_L"])
        self.H_star = ca.Function("H_star", [e, z], [H_star], ["e", "z"], ["H"])
        self.dH_de = ca.Function("dH_de", [e, z], [dH_de], ["e", "z"], ["dH_de"])
        self.quad = ca.Function("quad", [e, z], [ca.vertcat(L_star, dt_star)], ["e", "z"],
                                ["L_dt"])
        self.h123 = ca.Function("h123", [e, z], [ca.vertcat(self.h1, self.h2, self.h3)])
        self.H_fixed = ca.Function("H_fixed", [e, x, p, C_L], [H])
        self.costate_fixed = ca.Function("costate_fixed", [e, x, p, C_L], [self.costate_rates])

    def evaluate(self, fn: ca.Function, e, Z) -> np.ndarray:
        """Evaluate a compiled (e, z) function along ``e`` (n,) and ``Z`` (4, n); returns (k, n)."""
        e = np.atleast_1d(np.asarray(e, dtype=float))
        return np.asarray(fn(e[None, :], np.asarray(Z, dtype=float).reshape(4, -1)))

    def costate_map(self, e: float, x) -> tuple[np.ndarray, np.ndarray]:
        """The affine map p -> (h1, h2) at (e, x): returns (A, b) with (h1, h2) = A p + b."""
        z0 = np.concatenate([np.asarray(x, float), [0.0, 0.0]])
        b = np.asarray(self.h123(e, z0)).ravel()[:2]
        A = np.empty((2, 2))
        for j in range(2):
            zj = z0.copy()
            zj[2 + j] = 1.0
            A[:, j] = np.asarray(self.h123(e, zj)).ravel()[:2] - b
        return A, b


@functools.lru_cache(maxsize=64)
def ocp_model(problem) -> OptimalControlModel:
    """The (cached) necessary conditions of ``problem``."""
    return OptimalControlModel(problem)
