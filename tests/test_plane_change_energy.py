"""The energy-domain 3-D model of the report's pass with a plane change (issue 13, items 1-2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from aeroassist.ocp.control_law import optimal_lift
from aeroassist.ocp.hamiltonian import ocp_model
from aeroassist.planechange.energy import (
    bank_hamiltonian_part,
    optimal_lift_and_bank,
    plane_change_model,
)
from aeroassist.problem import PlaneChange, TransferProblem

C_D0, K = 0.05, 1.4


# -- the problem ------------------------------------------------------------------------------
def test_plane_change_defaults_are_coplanar():
    p = TransferProblem.report_case(1.0)
    assert p.plane.coplanar and p.plane.delta_i_rad == 0.0
    assert p.plane.sigma_bounds == (-0.5 * math.pi, 0.5 * math.pi)
    q = p.with_plane_change(math.radians(5.0))
    assert q.plane.delta_i_rad == pytest.approx(math.radians(5.0)) and not q.plane.coplanar
    assert q.entry == p.entry and q.vehicle == p.vehicle


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"delta_i_rad": -0.1}, "plane.delta_i_rad"),
        ({"delta_i_rad": 2.0}, "plane.delta_i_rad"),
        ({"sigma_min_rad": 0.1}, "plane.sigma_min_rad"),
        ({"sigma_max_rad": 2.0}, "plane.sigma_max_rad"),
        ({"sigma_min_rad": 0.0, "sigma_max_rad": 0.0}, "plane.sigma_min_rad"),
    ],
)
def test_plane_change_validation_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        PlaneChange(**kwargs)


# -- the model ----------------------------------------------------------------------------------
def _state(rng, p):
    e = p.e1 + rng.uniform(0.05, 0.95) * (p.e2 - p.e1)
    r = p.earth.radius_km + rng.uniform(60.0, 110.0)  # V from e and r, eq. (19)
    V = math.sqrt(2.0 * p.earth.mu_km3_s2 / r - 2.0 * e)
    x = np.array([V, rng.uniform(-0.08, 0.05), rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)])
    # co-states of the size and sign of the report's solution (p_V < 0: slowing costs)
    lam = np.array(
        [
            rng.uniform(-60.0, -10.0),
            rng.uniform(-300.0, 300.0),
            rng.uniform(-100.0, 100.0),
            rng.uniform(-100.0, 100.0),
        ]
    )
    return e, x, lam


def test_model_reduces_to_the_coplanar_tpbvp():
    """With psi = phi = p_psi = p_phi = 0 the 3-D TPBVP is the coplanar one (same rates and
    control), and the lateral rates vanish."""
    p = TransferProblem.report_case(1.0)
    m, o = plane_change_model(p), ocp_model(p)
    rng = np.random.default_rng(3)
    for _ in range(5):
        e, x, lam = _state(rng, p)
        z8 = np.r_[x[:2], 0.0, 0.0, lam[:2], 0.0, 0.0]
        z4 = z8[[0, 1, 4, 5]]
        a = np.asarray(m.rhs(e, z8)).ravel()
        b = np.asarray(o.rhs(e, z4)).ravel()
        # two expression graphs of the same rates: equal to rounding
        np.testing.assert_allclose(a[[0, 1, 4, 5]], b, rtol=1e-11, atol=1e-15)
        assert np.all(a[[2, 3, 6, 7]] == 0.0)
        u = np.asarray(m.control(e, z8)).ravel()
        assert u[0] == float(o.control(e, z4)) and u[1] == 0.0


def test_costates_by_ad_match_finite_differences():
    p = TransferProblem.report_case(1.0)
    m = plane_change_model(p)
    rng = np.random.default_rng(7)
    for _ in range(4):
        e, x, lam = _state(rng, p)
        u = np.array([rng.uniform(-1.0, 2.0), rng.uniform(-1.2, 1.2)])
        ad = np.asarray(m.costate_fixed(e, x, lam, u)).ravel()
        fd = np.empty(4)
        for i in range(4):
            h = 1e-6 * max(1.0, abs(x[i]))
            xp, xm = x.copy(), x.copy()
            xp[i] += h
            xm[i] -= h
            fd[i] = -(float(m.H_fixed(e, xp, lam, u)) - float(m.H_fixed(e, xm, lam, u))) / (2 * h)
        np.testing.assert_allclose(ad, fd, rtol=1e-6, atol=1e-8 * np.max(np.abs(ad)))


def test_hamiltonian_has_the_3d_form_36():
    """H(C_L, sigma) = (h1 + C_L (h2 cos sigma + h2s sin sigma)) / C_D + h3 at any control."""
    p = TransferProblem.report_case(1.0)
    m = plane_change_model(p)
    rng = np.random.default_rng(11)
    for _ in range(5):
        e, x, lam = _state(rng, p)
        h1, h2, h2s, h3 = np.asarray(m.h_coeffs(e, np.r_[x, lam])).ravel()
        for C, s in rng.uniform([-3.0, -1.5], [3.0, 1.5], size=(4, 2)):
            H = float(m.H_fixed(e, x, lam, [C, s]))
            form = bank_hamiltonian_part(C, s, h1, h2, h2s, C_D0, K) + h3
            assert H == pytest.approx(form, rel=1e-11, abs=1e-11 * abs(h3))


def test_terminal_gradient_by_ad():
    p = TransferProblem.report_case(1.0).with_plane_change(0.2)
    m = plane_change_model(p)
    x = np.array([8.0, 0.01, 0.15, -0.12])
    g = float(m.g(x))
    assert g == pytest.approx(math.cos(-0.12) * math.cos(0.15) - math.cos(0.2), abs=1e-15)
    dg = np.asarray(m.dg(x)).ravel()
    np.testing.assert_allclose(
        dg,
        [0.0, 0.0, -math.cos(-0.12) * math.sin(0.15), -math.sin(-0.12) * math.cos(0.15)],
        atol=1e-15,
    )


# -- the control law ----------------------------------------------------------------------------
_BOUNDS = [
    None,
    (-0.3, 0.3),
    (0.0, 2.0),
    (-1.0, 0.5),
    (-math.inf, 1.2),
    (0.2, math.inf),
    (-2.0, -0.1),
]
_SIGMA = [(-0.5 * math.pi, 0.5 * math.pi), (0.0, 0.5 * math.pi), (-0.4, 1.0), (-0.5 * math.pi, 0.0)]


@settings(max_examples=80, deadline=None)
@given(
    h1=st.floats(-5.0, 5.0),
    h2=st.floats(-5.0, 5.0),
    h2s=st.floats(-5.0, 5.0),
    ib=st.integers(0, len(_BOUNDS) - 1),
    isg=st.integers(0, len(_SIGMA) - 1),
)
def test_law_is_the_global_minimiser_on_a_fine_grid(h1, h2, h2s, ib, isg):
    """The law's H is not above the least H over a fine grid of the admissible (C_L, sigma),
    and the law's control is admissible."""
    bounds, sig = _BOUNDS[ib], _SIGMA[isg]
    C, s = optimal_lift_and_bank(h1, h2, h2s, C_D0, K, bounds, sig)
    lo, hi = (-math.inf, math.inf) if bounds is None else bounds
    assert lo - 1e-12 <= C <= hi + 1e-12
    assert sig[0] - 1e-12 <= s <= sig[1] + 1e-12
    glo, ghi = max(lo, -30.0), min(hi, 30.0)
    Cg = np.r_[np.linspace(glo, ghi, 801), [lo, hi] if bounds else []]
    Cg = Cg[np.isfinite(Cg)]
    Cm, Sm = np.meshgrid(Cg, np.linspace(*sig, 181), indexing="ij")
    Hg = bank_hamiltonian_part(Cm, Sm, h1, h2, h2s, C_D0, K)
    Hu = bank_hamiltonian_part(C, s, h1, h2, h2s, C_D0, K)
    # With an open side, H's control part tends to 0 as |C_L| grows: where it is >= 0 on the
    # whole grid H has no admissible minimiser (the law then returns an admissible control and
    # the solvers' minimum-principle check reports it); only the other cases have a minimiser.
    open_side = not (math.isfinite(lo) and math.isfinite(hi))
    assume(not (open_side and float(np.min(Hg)) >= 0.0))
    spread = max(float(np.ptp(Hg)), 1e-12)
    assert Hu <= float(np.min(Hg)) + 1e-12 * spread


@pytest.mark.parametrize("bounds", [None, (-0.3, 0.3), (-math.inf, math.inf)])
def test_law_without_lateral_coefficient_is_the_coplanar_law(bounds):
    """h2s = 0 (p_psi = 0), no or symmetric C_L bounds: sigma = 0 and the coplanar C_L, bit for
    bit (with symmetric bounds the sign of C_L does what banking the lift sideways could)."""
    rng = np.random.default_rng(5)
    h1, h2 = rng.normal(size=(2, 400)) * 3.0
    C, s = optimal_lift_and_bank(h1, h2, np.zeros(400), C_D0, K, bounds)
    np.testing.assert_array_equal(C, optimal_lift(h1, h2, C_D0, K, bounds))
    assert np.all(s == 0.0)


@pytest.mark.parametrize("bounds", [(0.0, 2.0), (-1.0, 0.5)])
def test_law_with_asymmetric_bounds_never_worse_than_coplanar(bounds):
    """With asymmetric C_L bounds banking can turn unwanted lift sideways: at h2s = 0 the 3-D
    law's H is never above the coplanar law's, and strictly below somewhere (so the 3-D model at
    delta_i = 0 is the coplanar problem only with no or symmetric bounds)."""
    rng = np.random.default_rng(5)
    h1, h2 = rng.normal(size=(2, 400)) * 3.0
    zero = np.zeros(400)
    C, s = optimal_lift_and_bank(h1, h2, zero, C_D0, K, bounds)
    C0 = optimal_lift(h1, h2, C_D0, K, bounds)
    H3 = bank_hamiltonian_part(C, s, h1, h2, zero, C_D0, K)
    H2 = bank_hamiltonian_part(C0, 0.0, h1, h2, zero, C_D0, K)
    assert np.all(H3 <= H2 + 1e-14 * np.abs(H2))
    assert np.any(H3 < H2 - 1e-3 * np.abs(H2))


# -- the solver ---------------------------------------------------------------------------------
def test_solver_input_errors_name_the_field():
    from aeroassist.planechange import solve_plane_change
    from aeroassist.problem import PathLimits
    from aeroassist.solvers import solve

    p = TransferProblem.report_case(1.0).with_plane_change(0.05)
    with pytest.raises(ValueError, match="method"):
        solve(p, method="engine")
    with pytest.raises(ValueError, match="limits"):
        solve_plane_change(p.replace(limits=PathLimits(qdot_max_w_cm2=300.0)))


@pytest.fixture(scope="module")
def report_coplanar():
    from aeroassist.solvers import solve

    p = TransferProblem.report_case(1.0)
    return p, solve(p)


def test_delta_i_zero_reproduces_todays_cost(report_coplanar):
    """delta_i = 0 through the 3-D model (8 states and co-states, the joint law) gives today's
    J of the report's case (c2 = 1) to 1e-9, and sigma = 0, psi = phi = 0 all along."""
    from aeroassist.planechange import solve_plane_change

    p, cp = report_coplanar
    s = solve_plane_change(p, 0.0, coplanar=cp)
    assert s.success, s.message
    assert abs(s.cost - cp.cost) <= 1e-9
    assert np.all(s.sigma == 0.0) and np.all(s.psi == 0.0) and np.all(s.phi == 0.0)
    assert abs(s.verification["exit_V_error"]) <= 1e-6
    # solution.json carries the lateral variables (a coplanar solve has none)
    js = s.to_json_dict()
    assert js["sigma"] == [0.0] * len(s.sigma) and len(js["p_phi"]) == len(s.sigma)
    assert "sigma" not in cp.to_json_dict()


@pytest.mark.slow
def test_delta_i_zero_reproduces_todays_cost_c2_06():
    """The second report case (c2 = 0.6): today's J to 1e-9 through the 3-D model."""
    from aeroassist.planechange import solve_plane_change
    from aeroassist.solvers import solve

    p = TransferProblem.report_case(0.6)
    cp = solve(p)
    s = solve_plane_change(p, 0.0, coplanar=cp)
    assert s.success, s.message
    assert abs(s.cost - cp.cost) <= 1e-9


@pytest.mark.slow
def test_five_degree_turn_by_continuation(report_coplanar):
    """delta_i = 5 deg from the coplanar solution: converged, the time-domain re-integration of
    (1)-(6) with the found controls meets V, gamma, altitude and delta_i at the exit to 1e-6,
    H at the controls is the least over the admissible grid, the turn costs J, and the
    time-domain direct method finds the same J."""
    from aeroassist.planechange import solve_plane_change

    p, cp = report_coplanar
    s = solve_plane_change(p, math.radians(5.0), coplanar=cp)
    assert s.success, s.message
    v = s.verification
    for k in ("exit_V_error", "exit_gamma_error", "exit_altitude_error_km", "exit_delta_i_error"):
        assert abs(v[k]) <= 1e-6, k
    assert v["control_gap_relative"] <= 1e-9
    assert abs(v["time_domain_cost_error"]) <= 1e-6 * s.cost
    assert s.cost > cp.cost and s.extra["nu"] > 0.0
    # solution.json writes the bank angle and heading of the turn as solved
    import json

    js = json.loads(s.to_json())
    assert np.array_equal(np.asarray(js["sigma"]), np.asarray(s.sigma, dtype=float))
    assert np.array_equal(np.asarray(js["psi"]), np.asarray(s.psi, dtype=float))
    # the time-domain direct transcription (no path limits) from this solution as its guess:
    # J agrees to 2.2e-11 relative on 40 intervals (benchmarks/README.md)
    from aeroassist.planechange.energy_direct import ReportPlaneChangeDirect

    d = ReportPlaneChangeDirect(refinements=0).solve(p.with_plane_change(math.radians(5.0)), s)
    assert d["success"]
    assert abs(d["J"] - s.cost) <= 1e-9 * s.cost
    assert d["t_f_s"] == pytest.approx(s.flight_time_s, rel=1e-8)
    # the exit plane: cos(delta_i) = cos(phi) cos(psi) on the energy-domain solution too
    assert math.cos(s.phi[-1]) * math.cos(s.psi[-1]) == pytest.approx(
        math.cos(math.radians(5.0)), abs=1e-10
    )


def test_law_with_vanishing_lift_coefficients_has_no_overflow_warning():
    """h2, h2s -> 0 with h1 > 0 (found by hypothesis in CI): the unbounded minimiser is huge and
    C_D overflows; the law and H's value must stay quiet and finite (the value's limit is 0)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for bounds in (None, (-math.inf, 2.0), (-2.0, math.inf)):
            C, s = optimal_lift_and_bank(1.0, 5.0e-221, 5.0e-221, C_D0, K, bounds)
            lo, hi = (-math.inf, math.inf) if bounds is None else bounds
            assert lo <= C <= hi
            assert math.isfinite(float(bank_hamiltonian_part(C, s, 1.0, 5.0e-221, 5.0e-221,
                                                             C_D0, K)))
