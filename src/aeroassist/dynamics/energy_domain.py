"""The reduced-order model in the energy variable (report section 2, eqs. 18-26).

With ``e = -E/m = mu/r - V^2/2`` (eqs. 16, 18) increasing monotonically along a pass
(``de/dt = V D/m > 0``), the planar equations (7)-(9) become, by the chain rule,

    V' = dV/de = Vdot / edot,   gamma' = dgamma/de = gammadot / edot,

with the radius eliminated through eq. (19), ``r = 2 mu / (V^2 + 2 e)``, which is eq. (26) for the
altitude.  Written out this is the report's (20)-(21); here it is *derived* from
:func:`~aeroassist.dynamics.time_domain.planar_rates`, so the model exists once.  The printed
(20)-(21) are used only in the tests.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from .time_domain import aerodynamics, planar_rates


class EnergyModel:
    """Symbolic energy-domain model of one problem.

    Attributes (CasADi SX)
    ----------------------
    e, V, gamma, C_L : the independent variable, the state and the control.
    x : ``vertcat(V, gamma)``.
    rates : ``vertcat(V', gamma')`` (eqs. 20-21).
    cost : the running cost of (32), ``(c1 Qdot^2 + c2 D/m) / edot``, which is
        ``c1bar V^3 / C_D + c2bar / V`` for a heating law of the form ``A rho^0.5 V^3``.
    altitude, radius, rho, qdot, load_g, dynamic_pressure_kpa, dt_de : path quantities.

    ``density_factor`` multiplies the atmosphere's density; when it is a CasADi symbol (a run-time
    parameter for guidance) only the expressions are built, not the compiled functions.

    Compiled functions
    ------------------
    f(e, x, C_L) -> x';  L(e, x, C_L) -> running cost;  path(e, x, C_L) -> named path quantities.
    """

    def __init__(self, problem, density_factor=1.0) -> None:
        self.problem = problem
        self.density_factor = density_factor
        mu = problem.earth.mu_km3_s2
        e, V, gamma, C_L = (ca.SX.sym(n) for n in ("e", "V", "gamma", "C_L"))
        self.e, self.V, self.gamma, self.C_L = e, V, gamma, C_L
        self.x = ca.vertcat(V, gamma)
        r = 2.0 * mu / (V * V + 2.0 * e)  # eq. (19)
        _, Vdot, gdot = planar_rates(problem, r, V, gamma, C_L, density_factor)
        a = aerodynamics(problem, r, V, C_L, density_factor)
        edot = V * a["D_m"]  # eq. (18)
        self.radius = r
        self.altitude = a["altitude"]  # eq. (26)
        self.rho = a["rho"]
        self.qdot = a["qdot"]
        self.load_g = a["load_g"]
        self.dynamic_pressure_kpa = a["dynamic_pressure_kpa"]
        self.edot = edot
        self.dt_de = 1.0 / edot  # eq. (31)
        self.rates = ca.vertcat(Vdot / edot, gdot / edot)  # eqs. (20), (21)
        c1 = problem.c1_time_domain
        c2 = problem.cost.c2bar
        self.cost = (c1 * a["qdot"] ** 2 + c2 * a["D_m"]) / edot  # eq. (30) -> (32)
        args = [e, self.x, C_L]
        if not isinstance(density_factor, (int, float)):  # a symbolic parameter: no Functions
            return
        self.f = ca.Function("energy_rates", args, [self.rates], ["e", "x", "C_L"], ["dx_de"])
        self.L = ca.Function("running_cost", args, [self.cost], ["e", "x", "C_L"], ["L"])
        self.path_names = ("altitude_km", "qdot_w_cm2", "load_g", "dynamic_pressure_kpa", "dt_de",
                           "rho_kg_km3")
        self.path = ca.Function(
            "path", args,
            [self.altitude, self.qdot, self.load_g, self.dynamic_pressure_kpa, self.dt_de,
             self.rho],
            ["e", "x", "C_L"], list(self.path_names),
        )

    def path_quantities(self, e, V, gamma, C_L) -> dict[str, np.ndarray]:
        """Path quantities along arrays ``e, V, gamma, C_L`` (shape (n,)) as a dict of arrays."""
        e = np.atleast_1d(np.asarray(e, dtype=float))
        X = np.vstack([np.broadcast_to(V, e.shape), np.broadcast_to(gamma, e.shape)])
        out = self.path(e[None, :], X, np.broadcast_to(C_L, e.shape)[None, :])
        return {k: np.asarray(v).ravel() for k, v in zip(self.path_names, out)}


@functools.lru_cache(maxsize=64)
def energy_model(problem) -> EnergyModel:
    """The (cached) symbolic energy-domain model of ``problem``."""
    return EnergyModel(problem)


@dataclass(frozen=True)
class EnergyTrajectory:
    """A pass integrated in energy.  Arrays have shape (n,), sampled at ``e``.

    ``t`` is the time (s) recovered by quadrature of eq. (31), ``J`` the cost (32) accumulated
    from ``e[0]``.
    """

    e: np.ndarray
    V: np.ndarray
    gamma: np.ndarray
    C_L: np.ndarray
    t: np.ndarray
    J: np.ndarray
    altitude_km: np.ndarray
    qdot_w_cm2: np.ndarray
    load_g: np.ndarray


def integrate_energy(
    problem,
    cl_of_e: Callable[[float], float] | float,
    *,
    e_span: tuple[float, float] | None = None,
    y0: tuple[float, float] | None = None,
    e_eval: np.ndarray | None = None,
    rtol: float = 1e-11,
    atol: float = 1e-13,
) -> EnergyTrajectory:
    """Integrate (20)-(21) in ``e`` with the control given as a function of ``e``.

    Parameters
    ----------
    problem : TransferProblem
    cl_of_e : callable or float
        ``C_L(e)``; a float is a constant lift coefficient.
    e_span : (float, float)
        Energy interval, default ``(e1, e2)``.
    y0 : (float, float)
        ``(V, gamma)`` at ``e_span[0]``, default the entry state.
    e_eval : array, optional
        Energies at which to sample (default: the integrator's steps).

    Returns
    -------
    EnergyTrajectory
    """
    m = energy_model(problem)
    sched = (lambda e, c=float(cl_of_e): c) if np.isscalar(cl_of_e) else cl_of_e
    e0, e1 = e_span if e_span is not None else (problem.e1, problem.e2)
    y = (np.array([problem.entry.speed_km_s, problem.entry.gamma_rad, 0.0, 0.0])
         if y0 is None else np.array([y0[0], y0[1], 0.0, 0.0]))
    aug = ca.Function("aug", [m.e, m.x, m.C_L], [ca.vertcat(m.rates, m.dt_de, m.cost)])

    def rhs(e, z):
        return np.asarray(aug(e, z[:2], float(sched(e)))).ravel()

    r_E = problem.earth.radius_km

    def low(e, z):  # stop before a pass into the ground makes the model meaningless
        return float(m.path(e, z[:2], float(sched(e)))[0]) - 0.0

    low.terminal = True
    sol = solve_ivp(rhs, (e0, e1), y, method="DOP853", rtol=rtol, atol=atol, t_eval=e_eval,
                    events=(low,))
    if sol.status < 0:
        raise RuntimeError(f"energy-domain integration failed: {sol.message}")
    if sol.status == 1:
        raise RuntimeError(f"energy-domain integration reached the surface (radius {r_E:g} km)")
    e = sol.t
    C_L = np.array([float(sched(x)) for x in e])
    pq = m.path_quantities(e, sol.y[0], sol.y[1], C_L)
    return EnergyTrajectory(e, sol.y[0], sol.y[1], C_L, sol.y[2], sol.y[3], pq["altitude_km"],
                            pq["qdot_w_cm2"], pq["load_g"])
