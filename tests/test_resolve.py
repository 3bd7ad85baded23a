"""Warm re-solves of the whole pass (issue 3): the re-planner's J and its discretisation error.

The timings are a benchmark (benchmarks/bench_resolve.py); here only correctness.  Measured
(benchmarks/README.md): the J of the Hermite-Simpson plan on the report's case (c2bar = 1,
unbounded) is off the exact optimum by -9.7e-5 with 80 intervals and -6.0e-6 with 160 (4th
order); the density x 1.1 neighbour re-solved warm with 80 intervals is off by -5.5e-5.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aeroassist.models.atmosphere import ExponentialAtmosphere
from aeroassist.solvers import solve
from aeroassist.solvers.fast import Replanner


@pytest.fixture(scope="module")
def nominal(report_problem):
    return solve(report_problem)


def base_plan(R, p, sol):
    grid = R.grid_from_plan(p.e1, e_plan=sol.e, t_plan=sol.t)
    res = R.solve(p.e1, (p.entry.speed_km_s, p.entry.gamma_rad), sol.extra["costate_of_e"],
                  grid=grid, exit="exact", max_iter=30)
    assert res.converged, res.message
    return res.plan


def test_plan_cost_converges_to_the_indirect_optimum_at_fourth_order(report_problem, nominal):
    errors = []
    for N in (80, 160):
        R = Replanner(report_problem, intervals=N)
        plan = base_plan(R, report_problem, nominal)
        errors.append(R.cost(plan) / nominal.cost - 1.0)
    assert abs(errors[0]) < 2e-4  # measured -9.7e-5
    assert abs(errors[1]) < abs(errors[0]) / 8.0  # 4th order: 16


def test_warm_full_pass_resolve_of_a_denser_atmosphere_matches_solve(report_problem, nominal):
    """Density x 1.1 from the entry state, warm from the nominal plan, the density as the
    re-planner's run-time factor: J within twice the measured discretisation error of the
    exact optimum (``solve`` of the problem with rho0 x 1.1), C_L within its error too."""
    p = report_problem
    atm = p.atmosphere
    q = p.replace(atmosphere=ExponentialAtmosphere(atm.rho0_kg_km3 * 1.1, atm.scale_height_km,
                                                   atm.top_altitude_km))
    ref = solve(q, guess=nominal)
    R = Replanner(p, intervals=80)
    plan = base_plan(R, p, nominal)
    res = R.solve(p.e1, (p.entry.speed_km_s, p.entry.gamma_rad), plan, params=(math.log(1.1),))
    assert res.converged, res.message
    V, g = res.plan.exit_state
    assert abs(V - q.exit.speed_km_s) < 1e-6 and abs(g - q.exit.gamma_rad) < 1e-6
    J = R.cost(res.plan)
    assert abs(J / ref.cost - 1.0) < 2e-4  # measured -5.5e-5
    assert J < nominal.cost  # a denser atmosphere brakes for less (J falls by 0.16 %)
    e = np.linspace(q.e1, q.e2, 401)
    C_plan = R.control(e, res.plan.costates(e), res.plan.params)
    C_ref = ref.extra["costate_of_e"].control(e)
    assert np.max(np.abs(C_plan - C_ref)) < 1e-2  # measured 2.2e-3
