"""One-sided C_L bounds (only C_L_max, only C_L_min): the control law against brute force, and
solves through the default method checked against the direct method and the minimum principle.

With one finite bound c, H's control part ``f(C_L) = (h1 + h2 C_L) / C_D`` (36) tends to 0 as
C_L -> +-inf on the open side, so H need not attain its infimum there: the law must still return
an admissible C_L, and a solve whose extremal meets such a state must say so (DEGENERATE_CONTROL).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from aeroassist import TransferProblem
from aeroassist.ocp.control_law import hamiltonian_control_part, has_minimiser, optimal_lift
from aeroassist.solvers import Status, solve
from aeroassist.solvers.direct import solve_direct

P = TransferProblem.report_case(c2=1.0)
CD0, K = P.vehicle.C_D0, P.vehicle.K

finite_h = st.one_of(
    st.just(0.0),
    st.floats(1e-250, 1e3).flatmap(lambda m: st.sampled_from([m, -m])),
)
ONE_SIDED = [
    (-math.inf, 1.2),
    (-math.inf, 0.5),
    (-math.inf, -0.3),
    (-math.inf, 2.5),
    (-0.5, math.inf),
    (-1.0, math.inf),
    (0.4, math.inf),
    (-3.0, math.inf),
]


def _brute_force(h1, h2, bounds, C_law):
    """min of f over a dense grid of [c - W, c] or [c, c + W] (W covering the law's answer) and
    over far values out to 1e12 on the open side; returns (min f, its C_L)."""
    a, b = bounds
    c = b if math.isinf(a) else a
    side = -1.0 if math.isinf(a) else 1.0
    W = min(max(10.0, 3.0 * abs(C_law - c)), 1e140)  # (C_L^2 stays finite)
    d = np.concatenate([np.linspace(0.0, W, 200001), W * (1.0 + np.logspace(-3, 12, 400))])
    C = c + side * d
    f = hamiltonian_control_part(C, h1, h2, CD0, K)
    i = int(np.argmin(f))
    return float(f[i]), float(C[i])


@given(h1=finite_h, h2=finite_h, bounds=st.sampled_from(ONE_SIDED))
def test_one_sided_law_is_admissible_and_the_brute_force_minimiser(h1, h2, bounds):
    """Only C_L_max or only C_L_min: the law's C_L is admissible; where H has a minimiser it
    is the minimiser (no grid point or far value does better); where it has none, the law
    returns the finite bound and a far value on the open side does strictly better."""
    C = float(optimal_lift(h1, h2, CD0, K, bounds))
    a, b = bounds
    assert a <= C <= b
    f_law = float(hamiltonian_control_part(C, h1, h2, CD0, K))
    f_min, C_min = _brute_force(h1, h2, bounds, C)
    scale = abs(h1) + abs(h2) + 1e-300
    if bool(has_minimiser(h1, h2, CD0, K, bounds)):
        assert f_law <= f_min + 1e-12 * scale
    else:
        c = b if math.isinf(a) else a
        assert C == c
        # no minimiser: f(c) > 0, the limit at infinity, and far points approach it
        assert f_law > 0.0 and f_min < f_law
        assert abs(C_min - c) > 1.0


def test_issue_example_one_sided_bound_stays_admissible():
    """Issue 12: the report's polar, C_L_max = 0.5 and no C_L_min, h1 = 1, h2 = -1.  The
    unbounded root is 1 + sqrt(1 + C_D0/K) = 2.018 (on the wrong side of the bound, which the
    old law returned); f(0.5) = 0.5/C_D(0.5) > 0 = the limit as C_L -> -inf, so H has no
    admissible minimiser: the law returns the bound and says there is none."""
    unbounded = float(optimal_lift(1.0, -1.0, CD0, K))
    assert unbounded == pytest.approx(1.0 + math.sqrt(1.0 + CD0 / K), rel=1e-12)
    assert unbounded == pytest.approx(2.018, abs=1e-3)
    assert float(optimal_lift(1.0, -1.0, CD0, K, (-math.inf, 0.5))) == 0.5
    assert not bool(has_minimiser(1.0, -1.0, CD0, K, (-math.inf, 0.5)))
    # with C_L_max = 1.2, f(1.2) = (1 - 1.2)/C_D < 0: the bound is the minimiser
    assert float(optimal_lift(1.0, -1.0, CD0, K, (-math.inf, 1.2))) == 1.2
    assert bool(has_minimiser(1.0, -1.0, CD0, K, (-math.inf, 1.2)))


def test_one_sided_law_symbolic_and_numeric_agree():
    """The solvers use the CasADi form of the law: it equals the numpy form on one-sided bounds."""
    import casadi as ca

    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    h = np.random.default_rng(5).normal(0, 5, (2, 500))
    for bounds in ONE_SIDED:
        f = ca.Function("f", [a, b], [optimal_lift(a, b, CD0, K, bounds)])
        num = optimal_lift(h[0], h[1], CD0, K, bounds)
        sym = np.asarray(f(h[0][None, :], h[1][None, :])).ravel()
        np.testing.assert_allclose(sym, num, rtol=1e-14, atol=0)
        assert np.all((num >= bounds[0]) & (num <= bounds[1]))


# -- solves with only C_L_max --------------------------------------------------------------------
@pytest.mark.slow
def test_only_cl_max_solves_and_agrees_with_the_direct_method():
    """C_L <= 1.8 alone (the unbounded pass flies up to 2.02): the default method succeeds, the
    bound holds, the minimum-principle check passes, and J agrees with the direct method (an
    independent transcription) to 1e-6."""
    problem = P.with_cl_bounds(None, 1.8)
    sol = solve(problem, throw=False)
    assert sol.success, sol.message
    assert float(np.max(sol.trajectory["C_L"])) <= 1.8 + 1e-9
    assert np.any(np.isclose(sol.trajectory["C_L"], 1.8))  # the bound is active
    assert sol.verification["control_passed"] and sol.verification["control_gap"] <= 1e-9
    direct = solve_direct(problem, throw=False)
    assert direct.success, direct.message
    assert sol.cost == pytest.approx(direct.cost, abs=1e-6)


@pytest.mark.slow
def test_cl_max_1p2_is_reported_degenerate_not_a_success(tmp_path, capfd):
    """``aeroassist solve --cl-max 1.2``: the extremal the default method finds is the direct
    method's (J to 1e-6, C_L <= 1.2), but on part of it H(1.2) exceeds H's infimum over
    C_L <= 1.2, approached as C_L -> -inf (f -> 0+ there, f(1.2) > 0): no admissible minimiser,
    so the solve ends DEGENERATE_CONTROL (exit 1, one line on stderr and no library output),
    never SUCCESS.  (The
    direct method's trust box |C_L| <= 3 hides this: within [-3, 1.2] the bound is the
    minimiser; issue 12 asked for SUCCESS here -- see the branch report.)"""
    from aeroassist.cli import main

    code = main(["solve", "--cl-max", "1.2", "--out", str(tmp_path)])
    out, err = capfd.readouterr()  # file-descriptor level: a library's C-level print shows
    assert code == 1
    assert "Function" not in out + err and "Input 0" not in out + err
    assert err.count("\n") == 1 and err.startswith("aeroassist: solve failed: degenerate control")
    assert "C_L -> -inf" in err and "C_L_min" in err
    # the table: the status, and no pass figures from the last (failed) iterate
    assert "FAILED" in out and "C_L <= 1.2" in out and "J, cost (32)" not in out
    d = json.loads((tmp_path / "solution.json").read_text())
    assert d["success"] is False and d["status"] == int(Status.DEGENERATE_CONTROL)
    v = d["verification"]
    assert v["control_passed"] is False and v["control_gap_far"] is True
    assert v["control_gap"] > 1e-6 and v["control_bound_violation"] <= 1e-9
    problem = P.with_cl_bounds(None, 1.2)
    sol = solve(problem, throw=False)  # the same failed solve, with its trajectory
    assert sol.status == Status.DEGENERATE_CONTROL
    assert float(np.max(sol.trajectory["C_L"])) <= 1.2 + 1e-9
    assert sol.cost == pytest.approx(d["cost"], rel=1e-12)
    direct = solve_direct(problem, throw=False)
    assert sol.cost == pytest.approx(direct.cost, abs=1e-6)
    # the direct method's multiplier co-states see the same open side (its trust box hid it)
    assert direct.status == Status.DEGENERATE_CONTROL and direct.verification["control_gap_far"]


@pytest.mark.slow
def test_tight_box_is_a_relaxed_control_verdict():
    """C_L in [-0.7, 0.7]: the direct method's hodograph optimum lies inside the polar's convex
    hull (drag at C_L ~ 0 that only switching between the bounds reaches), the lift form cannot
    reproduce it, and the default method ends RELAXED_CONTROL with that evidence -- not a
    success, and not minutes of searching for an extremal that does not exist.  Independent
    evidence: the NLP's own lift flown in the time domain (the polar's drag) misses the exit
    by far more than the direct tolerance."""
    p = TransferProblem.report_case(1.0, cl_bounds=(-0.7, 0.7))
    sol = solve(p, throw=False)
    assert sol.status == Status.RELAXED_CONTROL and not sol.success
    assert sol.method == "direct"
    assert "chattering" in sol.message and "0.7" in sol.message
    assert sol.extra["relaxation_gap"] > 0.1
    lo, hi = sol.extra["relaxed_e_span"]
    assert min(p.e1, p.e2) < lo < hi < max(p.e1, p.e2)
    assert abs(sol.verification["exit_V_error"]) > 100 * 2e-5
    # the box [-0.9, 0.9] is an ordinary optimum: on the polar, verified
    ok = solve_direct(TransferProblem.report_case(1.0, cl_bounds=(-0.9, 0.9)), throw=False)
    assert ok.success and ok.extra["relaxation_gap"] < 1e-4
    assert ok.extra["relaxed_e_span"] is None
