"""The direct method (issue 4): agreement with the indirect method, the time-domain transcription,
path limits, the lowest peak heating rate, infeasibility, and the pieces underneath.

Independent references: the indirect collocation solver (necessary conditions, report section 4)
started from the direct solution -- it converges only to an extremal of the TPBVP, so agreement
checks J, C_L(e) and the multiplier co-states; the indirect solver from its own automatic guess
(the direct method's generic start must find the same pass); and the report's section 5
description of its trajectories ("The coefficient of lift starts near a value of two ... settles
near a negative value of -0.5 ... the flight path angle ... reaches nearly +1.4 deg ... the heating
rate ... remains under 100 W/cm^2").
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

import casadi as ca
import numpy as np
import pytest

from aeroassist import PathLimits, TransferProblem
from aeroassist.problem import BoundaryState
from aeroassist.solvers import SolveError, Status, solve
from aeroassist.solvers import direct as D
from aeroassist.solvers.direct import (
    CollocationSchedule,
    Direct,
    add_direct_arguments,
    direct_from_args,
    solve_direct,
)
from aeroassist.solvers.direct_time import solve_direct_time
from aeroassist.solvers.mesh import clustered_mesh
from aeroassist.solvers.radau import Radau

C2S = (2.0, 1.0, 0.6, 0.0)
BOUNDS = (None, (-1.0, 1.0))

_direct: dict = {}
_indirect: dict = {}


def problem_of(c2=1.0, bounds=None, **limits):
    return TransferProblem.report_case(c2, cl_bounds=bounds, limits=PathLimits(**limits))


def direct(c2=1.0, bounds=None, **limits):
    """solve_direct(problem) with no other argument (generic start), cached for the session."""
    key = (c2, bounds, tuple(sorted(limits.items())))
    if key not in _direct:
        _direct[key] = solve_direct(problem_of(c2, bounds, **limits), throw=False)
    return _direct[key]


def indirect_from_direct(c2=1.0, bounds=None):
    """The indirect collocation solver (necessary conditions) started from the direct solution."""
    key = (c2, bounds)
    if key not in _indirect:
        _indirect[key] = solve(problem_of(c2, bounds), method="collocation",
                               guess=direct(c2, bounds), throw=False)
    return _indirect[key]


# -- the building blocks ------------------------------------------------------------------------
@pytest.mark.parametrize("d", [1, 2, 3, 5, 7])
def test_radau_tables_are_exact_for_polynomials(d):
    rad = Radau(d)
    assert rad.tau[0] == 0.0 and rad.tau[-1] == pytest.approx(1.0)
    # Radau quadrature is exact to degree 2d - 2
    for k in range(2 * d - 1):
        assert rad.B @ rad.tau[1:] ** k == pytest.approx(1.0 / (k + 1), rel=1e-12)
    # the state basis differentiates polynomials of degree d exactly at the Radau points
    p = np.random.default_rng(d).normal(size=d + 1)
    vals = np.polyval(p, rad.tau)
    assert vals @ rad.C == pytest.approx(np.polyval(np.polyder(p), rad.tau[1:]), abs=1e-10)
    # the integration matrix integrates the control interpolant (degree d - 1) exactly
    q = np.random.default_rng(10 + d).normal(size=d)
    Q = np.polyint(q)
    assert rad.A @ np.polyval(q, rad.tau[1:]) == pytest.approx(
        np.polyval(Q, rad.tau[1:]) - np.polyval(Q, 0.0), abs=1e-10)


@pytest.mark.parametrize("form", [D._HODOGRAPH, D._LIFT])
def test_assembled_nlp_derivatives_match_casadi_automatic_differentiation(form):
    """Gradient, Jacobian and Lagrangian Hessian assembled from the mapped interval blocks equal
    CasADi's own derivatives of the same NLP functions (with a heating and a load limit)."""
    pr = problem_of(1.0, None, qdot_max_w_cm2=80.0, load_max_g=6.0)
    tr = D._Transcription(pr, clustered_mesh(4), 3, form, (-3.0, 3.0),
                          D._Limits(qdot=80.0, load=6.0), False, (20.0, 40.0))
    blk = tr.blocks
    rng = np.random.default_rng(1)
    V, g, C, _ = D._generic_guess(pr, tr.tau, 25.0)
    w = tr.pack(V, g, np.clip(C[1:] + 0.3 * rng.normal(size=tr.M), -2.0, 2.0)) \
        + 1e-3 * rng.normal(size=tr.nw)
    p = [11.0, 0.0]
    lam = rng.normal(size=tr.ng)
    W, P = ca.MX.sym("w", tr.nw), ca.MX.sym("p", 2)
    f, gg = blk.fg(W, P)
    ref_grad = ca.Function("g", [W, P], [ca.gradient(f, W)])(w, p)
    ref_jac = ca.Function("j", [W, P], [ca.jacobian(gg, W)])(w, p)
    ref_hess = ca.Function("h", [W, P], [ca.hessian(f + ca.dot(ca.DM(lam), gg), W)[0]])(w, p)
    grad = blk._grad(w, p)[1]
    jac = blk._jac(w, p)[1]
    hess = blk._hess(w, p, 1.0, lam)
    assert np.allclose(np.asarray(grad), np.asarray(ref_grad), rtol=1e-9, atol=1e-12)
    assert np.allclose(np.asarray(ca.densify(jac)), np.asarray(ca.densify(ref_jac)),
                       rtol=1e-9, atol=1e-10)
    H = np.asarray(ca.densify(hess))
    H = H + np.triu(H, 1).T  # the assembled Hessian is the upper triangle
    assert np.allclose(H, np.asarray(ca.densify(ref_hess)), rtol=1e-8, atol=1e-9)


def test_hodograph_form_reproduces_the_model_on_the_drag_polar():
    """The rates and cost in (1/C_D, C_L/C_D) derived from the model equal the model's own for
    any C_L (the hodograph form is a reparametrisation, not a second copy of the equations)."""
    pr = problem_of(0.6)
    tr = D._Transcription(pr, clustered_mesh(2), 2, D._HODOGRAPH, (-3.0, 3.0), D._Limits(),
                          False, (20.0, 40.0))
    m = tr.model
    rng = np.random.default_rng(3)
    for C in rng.uniform(-4.0, 4.0, 12):
        e = rng.uniform(pr.e1, pr.e2)
        x = [rng.uniform(7.8, 10.0), rng.uniform(-0.1, 0.05)]
        u = D._hodograph_point(C, pr.vehicle.C_D0, pr.vehicle.K)
        rates, cost = (np.asarray(v).ravel() for v in tr.fun(e, x, u))
        assert rates == pytest.approx(np.asarray(m.f(e, x, C)).ravel(), rel=1e-10)
        assert cost[0] == pytest.approx(float(m.L(e, x, C)), rel=1e-10)


def test_collocation_schedule_interpolates_the_radau_values():
    rng = np.random.default_rng(4)
    x = np.r_[0.0, np.sort(rng.uniform(0, 10, 5)), 10.0]
    vals = rng.normal(size=(x.size - 1, 4))
    sched = CollocationSchedule(x, vals, 4, bounds=(-1.5, 1.5))
    tau = Radau(4).tau[1:-1]  # the interior Radau points (the last belongs to the mesh)
    for k in range(x.size - 1):
        pts = x[k] + (x[k + 1] - x[k]) * tau
        assert sched(pts) == pytest.approx(np.clip(vals[k, :-1], -1.5, 1.5), abs=1e-12)
        assert sched(float(pts[0])) == pytest.approx(np.clip(vals[k, 0], -1.5, 1.5), abs=1e-12)


def test_collocation_schedule_expression_is_the_same_polynomials():
    """The CasADi form the compiled flights integrate equals the Python schedule (inside the
    intervals, clamped outside [x0, xN], clipped to the bounds)."""
    import casadi as ca

    rng = np.random.default_rng(5)
    x = np.r_[0.0, np.sort(rng.uniform(0, 10, 6)), 10.0]
    sched = CollocationSchedule(x, rng.normal(size=(x.size - 1, 5)), 5, bounds=(-1.0, 1.2))
    s = ca.SX.sym("s")
    fn = ca.Function("f", [s], [sched.expression(s)])
    pts = np.r_[rng.uniform(-1.0, 11.0, 300), x[1:-1] + 1e-9]
    got = np.array([float(fn(p)) for p in pts])
    assert np.max(np.abs(got - sched(pts))) <= 1e-12


def test_direct_verification_flight_agrees_with_the_energy_domain_integration():
    """verify_schedule's compiled time-domain flight (CVODES on the collocation's polynomials)
    against an independent integration of the same C_L(e): the energy-domain equations (20)-(21)
    by DOP853 restarted at every mesh point, where the schedule jumps (measured: the two agree
    to 3.6e-8 km/s; scipy's DOP853 in the time domain, the flight used before, is 9e-7 km/s off
    on the bounded pass: its error control steps over the jumps).  And J (30) of the flight
    against the direct method's own J."""
    from scipy.integrate import solve_ivp

    from aeroassist.dynamics.energy_domain import energy_model

    for bounds in BOUNDS:
        sol = direct(1.0, bounds)
        p, sc = sol.problem, sol.extra["control_of_e"]
        m = energy_model(p)
        y = np.array([p.entry.speed_km_s, p.entry.gamma_rad])
        for a, c in zip(sc.x[:-1], sc.x[1:]):
            mid = 0.5 * (a + c)

            def rhs(e, x, a=a, c=c, mid=mid, sc=sc, m=m):  # interval k's polynomial only
                C = sc(mid + (min(max(e, a), c) - mid) * (1.0 - 1e-12))
                return np.asarray(m.f(e, x, C)).ravel()

            y = solve_ivp(rhs, (a, c), y, method="DOP853", rtol=1e-13, atol=1e-14).y[:, -1]
        v = sol.verification
        assert v["time_domain_status"] == "energy" and v["passed"]
        assert abs(v["exit_V_error"] - (y[0] - p.exit.speed_km_s)) <= 1e-7
        assert abs(v["exit_gamma_error"] - (y[1] - p.exit.gamma_rad)) <= 1e-7
        assert v["time_domain_J"] == pytest.approx(sol.cost, rel=1e-7)


# -- the report's cases: direct against indirect ------------------------------------------------
@pytest.mark.parametrize("bounds", BOUNDS, ids=["unbounded", "CL-1..1"])
@pytest.mark.parametrize("c2", C2S)
def test_direct_agrees_with_the_indirect_solution(c2, bounds):
    sd = direct(c2, bounds)
    assert sd.success, sd.message
    si = indirect_from_direct(c2, bounds)
    assert si.success, si.message
    assert abs(sd.cost - si.cost) <= 1e-6 * abs(si.cost)
    control = si.extra["control_of_e"]
    C_ind = np.array([control(e) for e in sd.trajectory["e"]])
    assert np.max(np.abs(C_ind - sd.trajectory["C_L"])) <= 1e-3
    # the multiplier estimates of the co-states at entry
    assert np.all(np.abs(sd.p0 - si.p0) <= 1e-3 * np.abs(si.p0))
    assert sd.nit < 800  # work counter (IPOPT iterations over all meshes)
    assert sd.extra["mesh"]["converged"]


@pytest.mark.parametrize("c2", C2S)
def test_unbounded_direct_solution_shows_the_section5_features(c2):
    """From the generic start (no indirect solution) the direct method finds the report's pass,
    a strict local minimum, and the trust bound |C_L| <= 3 is inactive."""
    tr = direct(c2).trajectory
    gamma_deg = np.degrees(tr["gamma"])
    assert 1.8 <= tr["C_L"][0] <= 2.2
    assert -0.9 <= tr["C_L"][-1] <= -0.4
    assert 1.2 <= gamma_deg.max() <= 1.6
    assert np.max(tr["qdot_w_cm2"]) < 100.0
    assert np.max(np.abs(tr["C_L"])) < 3.0 - 1e-3


@pytest.mark.slow
def test_direct_and_the_indirect_solver_from_its_own_guess_find_the_same_pass():
    pr = problem_of(1.0)
    si = solve(pr, method="collocation")
    sd = direct(1.0)
    assert si.success and sd.success
    assert abs(sd.cost - si.cost) <= 1e-6 * abs(si.cost)
    assert np.all(np.abs(sd.p0 - si.p0) <= 1e-3 * np.abs(si.p0))


def test_multiplier_costates_along_the_whole_pass():
    sd, si = direct(1.0), indirect_from_direct(1.0)
    Z = si.extra["costate_of_e"](sd.trajectory["e"])
    P = np.vstack([sd.trajectory["p_V"], sd.trajectory["p_gamma"]])
    scale = np.max(np.abs(Z[2:]), axis=1, keepdims=True)
    assert np.max(np.abs(P - Z[2:]) / scale) <= 1e-3


def test_a_trust_box_below_the_optimum_grows_to_it():
    """Without C_L bounds the report's pass needs C_L up to 2.02; started with |C_L| <= 1.5 the box
    is active, the Hamiltonian's minimiser at the active points (from the multiplier co-states)
    lies beyond it, so the box grows and the solve ends at the pass of the default box."""
    sol = solve_direct(problem_of(1.0), cl_trust=1.5)
    assert sol.success, sol.message
    box = sol.extra["trust_box"]
    first = box["rounds"][0]
    assert first["box"] == 1.5 and first["action"] == "grow"
    assert 2.0 < first["max_abs_C_star"] < 2.2 and first["H_CC"] > 0  # a true minimum of H
    assert box["final"] > 2.2  # 1.5 |C*|, at least doubled
    assert abs(sol.cost - direct(1.0).cost) <= 1e-7 * direct(1.0).cost
    assert np.max(np.abs(sol.trajectory["C_L"])) < box["final"] * (1 - 1e-3)


def shallow_fast_entry():
    """Entry at 10.5 km/s and -5 deg, C_L unbounded: the pass pulls up with C_L = 3.39 at its
    highest (measured with cl_trust = 30, where no box is active: J = 6.7501447651)."""
    return TransferProblem.report_case(1.0, entry=BoundaryState(10.5, math.radians(-5.0)))


@pytest.mark.slow
def test_a_pass_that_needs_CL_above_3_grows_the_trust_box_and_agrees_with_the_indirect():
    """The default box |C_L| <= 3 is active at entry; there the Hamiltonian (with the multiplier
    co-states) has its minimiser C* ~ 3.36 > 3 with H_CC > 0, so the box grows and the NLP is
    solved again.  The indirect collocation solver (necessary conditions, no box) started from
    the direct pass converges to the same extremal."""
    pr = shallow_fast_entry()
    sd = solve_direct(pr, throw=False)
    assert sd.success, sd.message
    rounds = sd.extra["trust_box"]["rounds"]
    assert rounds[0]["box"] == 3.0 and rounds[0]["action"] == "grow"
    assert 3.0 < rounds[0]["max_abs_C_star"] < 3.6 and rounds[0]["H_CC"] > 0
    assert 3.3 < np.max(sd.trajectory["C_L"]) < sd.extra["trust_box"]["final"] * (1 - 1e-3)
    si = solve(pr, method="collocation", guess=sd, throw=False)
    assert si.success, si.message
    assert abs(sd.cost - si.cost) <= 1e-7 * abs(si.cost)
    assert np.max(si.trajectory["C_L"]) > 3.3  # the indirect pass needs it too
    assert np.all(np.abs(sd.p0 - si.p0) <= 1e-3 * np.abs(si.p0))


def low_induced_drag():
    """The report's case with K = 0.001 (L/D max = 0.5/sqrt(C_D0 K) = 70.7) and no C_L bounds:
    J = int (c1bar V^3/C_D + ...) de falls as |C_L| grows.  Measured (by hand, python API): with
    cl_trust_max = 1e4 the box grows from 3 to 4.8e3 and the NLP then runs into the mesh limit
    (1000 intervals) at J = 2.008 with |C_L| up to 2.7e3, against J = 230.3 at |C_L| <= 3: the
    infimum is approached as |C_L| -> inf, no pass attains it."""
    veh = dataclasses.replace(TransferProblem().vehicle, K=0.001)
    return TransferProblem.report_case(1.0, vehicle=veh)


def test_a_hamiltonian_without_a_finite_minimiser_is_a_degenerate_control():
    """Where the box |C_L| <= 3 is active, H's stationary minimum (from the multiplier co-states)
    lies at |C*| ~ 3e3 with H_CC ~ 1e-11 (h2 -> 0 with h1 > 0: C* ~ -2 h1/h2), far beyond
    cl_trust_max = 100: H is flat out to there, and the solve says so instead of growing the box
    after a minimiser that is not there (decided on the initial mesh, without refining)."""
    sol = solve_direct(low_induced_drag(), throw=False)
    assert sol.status == Status.DEGENERATE_CONTROL and not sol.success
    rounds = sol.extra["trust_box"]["rounds"]
    assert len(rounds) == 1 and rounds[0]["action"] == "degenerate"
    assert rounds[0]["max_abs_C_star"] > 100.0 and rounds[0]["h1"] > 0
    assert abs(rounds[0]["H_CC"]) < 1e-6
    assert "no finite minimiser within |C_L| <= cl_trust_max = 100" in sol.message
    assert sol.extra["trust_box"]["final"] == 3.0


def test_a_solution_as_initial_guess_saves_most_of_the_iterations():
    cold = direct(1.0)
    warm = solve_direct(problem_of(1.0), initial_guess=cold)
    assert warm.success
    assert warm.cost == pytest.approx(cold.cost, rel=1e-7)
    assert warm.nit < 0.5 * cold.nit


# -- the time domain ---------------------------------------------------------------------------
@pytest.mark.parametrize("bounds", BOUNDS, ids=["unbounded", "CL-1..1"])
def test_time_domain_transcription_gives_the_same_J(bounds):
    sd = direct(1.0, bounds)
    st = solve_direct_time(problem_of(1.0, bounds), sd)
    si = indirect_from_direct(1.0, bounds)
    assert st.success, st.message
    assert abs(st.cost - sd.cost) <= 1e-5 * abs(sd.cost)
    assert abs(st.cost - si.cost) <= 1e-5 * abs(si.cost)
    # time-domain multipliers mapped to p_V = lam_V - lam_r r^2 V / mu, p_gamma = lam_gamma
    assert np.all(np.abs(st.p0 - si.p0) <= 1e-3 * np.abs(si.p0))
    assert st.extra["T"] == pytest.approx(sd.flight_time_s, rel=1e-5)


# -- path limits --------------------------------------------------------------------------------
def _check_limit(sol, name, limit, free):
    assert sol.success, sol.message
    c = {row["name"]: row for row in sol.extra["constraints"]}[name]
    assert c["limit"] == limit
    assert c["active_e_ranges"], "the limit must bind somewhere"
    for a, b in c["active_e_ranges"]:
        assert sol.trajectory["e"][0] < a <= b <= sol.trajectory["e"][-1]
    assert sol.verification["path_violation"][name] <= 5e-3  # on the re-integration
    assert sol.verification["passed"]
    assert sol.cost > free.cost  # a binding limit costs something
    return c


def heating_limited():
    """The pass with the heating rate limited to 90 % of the unconstrained peak (c2bar = 1)."""
    limit = 0.9 * float(np.max(direct(1.0).trajectory["qdot_w_cm2"]))
    return direct(1.0, qdot_max_w_cm2=limit), limit


def test_heating_limit_at_90_percent_of_the_unconstrained_peak():
    free = direct(1.0)
    sol, limit = heating_limited()
    c = _check_limit(sol, "qdot_max", limit, free)
    assert np.max(sol.trajectory["qdot_w_cm2"]) <= limit * (1 + 1e-6)  # on the mesh
    assert c["max_value"] == pytest.approx(limit, rel=1e-6)
    assert sol.verification["time_domain_peak_qdot_w_cm2"] <= limit * 1.005


def test_load_factor_limit_that_binds():
    free = direct(1.0)
    limit = round(0.8 * float(np.max(free.trajectory["load_g"])), 3)
    sol = direct(1.0, load_max_g=limit)
    _check_limit(sol, "load_max", limit, free)
    assert np.max(sol.trajectory["load_g"]) <= limit * (1 + 1e-6)
    assert sol.verification["time_domain_peak_load_g"] <= limit * 1.005


@pytest.mark.slow
def test_load_factor_limit_with_bounded_control():
    free = direct(1.0, (-1.0, 1.0))
    sol = direct(1.0, (-1.0, 1.0), load_max_g=5.0)
    _check_limit(sol, "load_max", 5.0, free)
    names = {row["name"] for row in sol.extra["constraints"] if row["active_e_ranges"]}
    assert {"load_max", "C_L_max"} <= names


def test_dynamic_pressure_and_minimum_altitude_limits():
    free = direct(1.0)
    q_lim = round(0.98 * float(np.max(free.trajectory["dynamic_pressure_kpa"])), 3)
    sol = direct(1.0, dynamic_pressure_max_kpa=q_lim)
    _check_limit(sol, "dynamic_pressure_max", q_lim, free)
    h_lim = round(float(np.min(free.trajectory["altitude_km"])) + 0.1, 3)
    sol = direct(1.0, min_altitude_km=h_lim)
    _check_limit(sol, "min_altitude", h_lim, free)
    assert np.min(sol.trajectory["altitude_km"]) >= h_lim * (1 - 1e-7)


# -- the lowest peak heating rate ------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("bounds", BOUNDS, ids=["unbounded", "CL-1..1"])
def test_lowest_peak_heating_rate_separates_feasible_from_infeasible_limits(bounds):
    pr = problem_of(1.0, bounds)
    low = solve_direct(pr, minimize_peak_qdot=True)
    s_star = low.extra["min_peak_qdot_w_cm2"]
    assert low.success
    assert np.max(low.trajectory["qdot_w_cm2"]) == pytest.approx(s_star, rel=1e-9)
    # no lower than the J-optimal pass's peak allows (both re-integrated in time; with C_L in
    # [-1, 1] the two coincide: C_L = 1 through the plunge, to the discretisation, ~1e-5)
    assert s_star <= direct(1.0, bounds).verification["time_domain_peak_qdot_w_cm2"] * (1 + 1e-5)
    assert low.verification["time_domain_peak_qdot_w_cm2"] <= s_star * 1.005
    below = solve_direct(problem_of(1.0, bounds, qdot_max_w_cm2=s_star * (1 - 1e-3)),
                         throw=False)
    assert below.status == Status.INFEASIBLE and not below.success
    assert "lowest peak heating rate" in below.message
    above = solve_direct(problem_of(1.0, bounds, qdot_max_w_cm2=s_star * (1 + 1e-3)))
    assert above.success


# -- infeasible requests -----------------------------------------------------------------------
def test_a_heating_limit_far_too_low_is_infeasible_with_a_clear_message():
    with pytest.raises(SolveError) as err:  # raises by default, with the failed Solution
        solve_direct(problem_of(1.0, qdot_max_w_cm2=30.0))
    sol = err.value.solution
    assert sol.status == Status.INFEASIBLE and not sol.success
    assert "lowest peak heating rate" in sol.message and "30 W/cm^2" in sol.message
    assert json.loads(sol.to_json())["success"] is False


def test_an_exit_speed_the_vehicle_cannot_reach_is_infeasible():
    pr = TransferProblem.report_case(1.0, cl_bounds=(-1.0, 1.0), exit=BoundaryState(9.9, 0.01))
    sol = solve_direct(pr, throw=False)
    assert sol.status == Status.INFEASIBLE and not sol.success
    assert "no admissible pass reaches the exit state (9.9 km/s" in sol.message


# -- the result -------------------------------------------------------------------------------
def test_solution_carries_every_trajectory_array_and_serialises():
    sol, _ = heating_limited()
    tr = sol.trajectory
    n = tr["e"].size
    for k in ("e", "t", "V", "gamma", "C_L", "p_V", "p_gamma", "altitude_km", "qdot_w_cm2",
              "load_g", "dynamic_pressure_kpa"):
        assert tr[k].shape == (n,) and np.all(np.isfinite(tr[k])), k
    assert np.all(np.diff(tr["e"]) > 0) and np.all(np.diff(tr["t"]) > 0)
    assert tr["altitude_km"][0] == pytest.approx(127.0, abs=1e-9)
    assert tr["altitude_km"][-1] == pytest.approx(127.0, abs=1e-6)
    data = json.loads(sol.to_json())
    c = data["constraints"][0]
    assert c["name"] == "qdot_max" and c["unit"] == "W/cm^2"
    assert isinstance(c["active_e_ranges"][0][0], float)
    assert data["verification"]["passed"] is True
    assert sol.extra["mesh"]["intervals"] == len(sol.extra["mesh"]["tau"]) - 1
    # the flight time is the quadrature of dt/de = 1/(V D/m); the re-integration agrees
    assert sol.verification["time_domain_flight_time_s"] == pytest.approx(tr["t"][-1], rel=1e-4)


def test_command_line_options_set_the_limits():
    parser = argparse.ArgumentParser()
    add_direct_arguments(parser)
    args = parser.parse_args(["--qdot-max", "75", "--load-max", "5.5", "--minimize-peak-qdot",
                              "--direct-mesh", "40"])
    pr, kwargs = direct_from_args(problem_of(1.0), args)
    assert pr.limits.qdot_max_w_cm2 == 75.0 and pr.limits.load_max_g == 5.5
    assert kwargs == {"minimize_peak_qdot": True, "mesh": 40}
    with pytest.raises(SystemExit):
        parser.parse_args(["--qdot-max", "-3"])
    args = parser.parse_args(["--cl-trust", "6", "--cl-trust-max", "50"])
    assert direct_from_args(problem_of(1.0), args)[1] == {"minimize_peak_qdot": False,
                                                          "cl_trust": 6.0, "cl_trust_max": 50.0}
    with pytest.raises(ValueError, match="--cl-trust-max 4: must be >= --cl-trust 6"):
        direct_from_args(problem_of(1.0), parser.parse_args(["--cl-trust", "6",
                                                             "--cl-trust-max", "4"]))
    with pytest.raises(SystemExit):
        parser.parse_args(["--cl-trust", "0"])


def test_invalid_options_and_guesses_are_rejected():
    with pytest.raises(ValueError, match="at least 2 intervals"):
        Direct(mesh=1)
    with pytest.raises(ValueError, match="degree"):
        Direct(degree=0)
    with pytest.raises(ValueError, match="from 0 to 1"):
        Direct(mesh=(0.0, 0.7, 0.5, 1.0))
    with pytest.raises(ValueError, match="tol"):
        Direct(tol=-1.0)
    with pytest.raises(ValueError, match="missing array"):
        solve_direct(problem_of(1.0), initial_guess={"e": [1.0, 2.0], "V": [9.0, 8.0]})
    with pytest.raises(ValueError, match="increasing"):
        solve_direct(problem_of(1.0), initial_guess={"e": [2.0, 1.0], "V": [9.0, 8.0],
                                                     "gamma": [0.0, 0.0], "C_L": [1.0, 1.0]})
    with pytest.raises(ValueError, match="cl_trust_max"):
        Direct(cl_trust=5.0, cl_trust_max=4.0)
    with pytest.raises(ValueError, match=r"direct\.cl_trust = inf: must be a finite number > 0"):
        Direct(cl_trust=math.inf)


def test_solve_with_path_limits_and_the_default_method_uses_the_direct_method(tmp_path, capsys):
    """``aeroassist solve --config X.toml`` with [limits] and no --method: the direct method,
    said on the terminal and in solution.json; an indirect method asked for by name refuses."""
    from aeroassist.cli import main
    from conftest import REPO

    text = (REPO / "examples" / "report.toml").read_text()
    cfg = tmp_path / "limits.toml"
    cfg.write_text(text.replace("[limits]\n", "[limits]\nload_max_g = 50.0\n", 1))
    code = main(["solve", "--config", str(cfg), "--out", str(tmp_path / "run")])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert err.splitlines() == [
        "aeroassist: method auto: the problem has path limits; solving with the direct method"]
    data = json.loads((tmp_path / "run" / "solution.json").read_text())
    assert data["method"] == "direct" and data["method_requested"] == "auto"
    assert data["success"] is True
    assert "direct (auto)" in out
    code = main(["solve", "--config", str(cfg), "--method", "collocation",
                 "--out", str(tmp_path / "run2")])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert "--method collocation (indirect) cannot honour them" in err


def test_the_python_api_routes_path_limits_to_the_direct_method():
    """``solve(problem)`` with path limits: the direct method, with the reason in ``extra``; an
    indirect method named explicitly is refused (it would silently ignore the limits)."""
    limited = problem_of(1.0).replace(limits=PathLimits(load_max_g=50.0))
    with pytest.raises(ValueError, match="path limits \\(load_max_g\\)"):
        solve(limited, method="collocation")
    sol = solve(limited, throw=False)
    assert sol.method == "direct" and sol.success, sol.message
    assert sol.extra["method_requested"] == "auto"
    assert "load_max_g" in sol.extra["method_reason"]
