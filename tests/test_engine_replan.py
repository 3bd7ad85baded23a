"""The engine as a re-planner: ``engine.replan_engine``'s penalty exit, and the closed loop with
``ClosedLoop(replanner="engine")`` (guidance/engine_guide.py)."""

from __future__ import annotations

import numpy as np
import pytest

from aeroassist import TransferProblem
from aeroassist.guidance import ClosedLoop, Dispersion, DispersionModel, design, fly
from aeroassist.solvers import Engine, solve
from aeroassist.solvers.engine import replan_engine


@pytest.fixture(scope="module")
def problem():
    return TransferProblem.report_case(1.0)


@pytest.fixture(scope="module")
def plan(problem):
    return solve(problem, method=Engine(), verify=False)


def test_penalty_exit_is_transversality_and_tends_to_the_exact_plan(problem, plan):
    tr = plan.trajectory
    i = 250  # mid-pass, from the design's own state plus 2 m/s
    e0, x0 = tr["e"][i], (tr["V"][i] + 0.002, tr["gamma"][i])
    exact = replan_engine(problem, plan, e0=e0, x0=x0)
    assert exact.success and exact.extra["exit_mode"] == "exact"
    W = (1e7, 1e7)
    pen = replan_engine(problem, plan, e0=e0, x0=x0, exit="penalty", exit_weights=W)
    assert pen.success and pen.extra["exit_mode"] == "penalty"
    assert pen.nit <= 8  # the penalty rows' Jacobian entries are right: Newton converges fast
    t = pen.trajectory
    miss = np.array([t["V"][-1] - problem.exit.speed_km_s, t["gamma"][-1] - problem.exit.gamma_rad])
    p_end = np.array([t["p_V"][-1], t["p_gamma"][-1]])
    assert np.allclose(p_end, np.asarray(W) * miss, rtol=1e-8, atol=1e-9)
    # stiffer weights: the penalty plan tends to the exact one, J's difference ~ 1/W (the miss
    # is p(e2) / W; measured: -1.84e-2 at 1e7, -1.90e-3 at 1e8)
    stiff = replan_engine(problem, plan, e0=e0, x0=x0, exit="penalty", exit_weights=(1e8, 1e8))
    assert stiff.success
    ratio = (stiff.cost - exact.cost) / (pen.cost - exact.cost)
    assert 0.08 < ratio < 0.12
    with pytest.raises(ValueError, match="exit"):
        replan_engine(problem, plan, exit="soft")


def test_closed_loop_with_the_engine_flies_the_nominal_and_a_dispersed_pass(problem):
    des = design(problem)
    law = ClosedLoop(replanner="engine", max_iter=30)
    f = fly(des, law)
    assert f.outcome == "exit" and f.failed_updates == 0 and f.update_count >= 60
    assert abs(f.exit_V_error) <= 1e-8 and abs(f.exit_gamma_error) <= 1e-8
    f = fly(des, law, Dispersion(density_bias=1.3))
    assert f.outcome == "exit" and f.failed_updates == 0
    assert f.updates[-1].density_factor == pytest.approx(1.3, rel=1e-9)
    assert abs(f.exit_V_error) < 1e-5 and abs(f.exit_gamma_error) < 1e-5
    # a dispersed flight of the acceptance dispersions (seed 99, sample 3: density -28 %)
    f = fly(des, law, DispersionModel().sample_index(99, 3))
    assert f.outcome == "exit" and f.failed_updates == 0
    assert abs(f.delta_v2_error_km_s) < 0.02
    # the engine is the default re-planner, with its own Newton budget; fast keeps its 10
    assert ClosedLoop() == law and ClosedLoop().describe()["replanner"] == "engine"
    fast = ClosedLoop(replanner="fast")
    assert fast.max_iter == 10 and fast.describe()["replanner"] == "fast"
    assert ClosedLoop(replanner="fast", max_iter=30).max_iter == 30
    with pytest.raises(ValueError, match="replanner"):
        ClosedLoop(replanner="other")
    with pytest.raises(ValueError, match="max_iter"):
        ClosedLoop(max_iter=0)
