"""Guidance (issue 6): the re-planner engine, the truth simulation, the laws, Monte Carlo on Dask
with its resumable store, and the ``guide``/``montecarlo`` commands.

The 1,000-flight statistics are a benchmark (benchmarks/bench_guidance.py); here 50 closed-loop
flights (planar truth, a re-plan every 10 s) carry the acceptance statistics.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest

from aeroassist.cli import main
from aeroassist.dynamics.time_domain import time_functions
from aeroassist.guidance import (
    NOMINAL,
    ClosedLoop,
    DensityEstimator,
    Dispersion,
    DispersionModel,
    OpenLoop,
    StoredTrajectories,
    context,
    design,
    fly,
    sample_rng,
    truth_problem,
)
from aeroassist.guidance.monte_carlo import MonteCarloSpec, heating_reference, run_montecarlo
from aeroassist.guidance.store import SampleStore, StoreError
from aeroassist.guidance.truth import TruthSettings, design_heating, truth_equations
from aeroassist.models.atmosphere import PerturbedAtmosphere
from aeroassist.orbits import exit_delta_v2
from aeroassist.solvers.fast import Replanner
from conftest import REPO

#: The closed loop of the tests: a re-plan every 10 s (the benchmark's is 5 s).
LEAN = ClosedLoop(update_interval_s=10.0)
#: A small stored table (the benchmark flies the default 7 rows); 2 off-nominal solves to make.
TABLE = (0.85, 1.0, 1.15)
STORED = StoredTrajectories(biases=TABLE)


@pytest.fixture(scope="module")
def des(report_problem):
    """The report's unbounded case (c2bar = 1) with the tests' stored table."""
    return design(report_problem, table_biases=TABLE)


@pytest.fixture(scope="module")
def replanner(des):
    """The closed loop's compiled re-planner and the nominal plan on its grid."""
    ctx = context(des, ClosedLoop(replanner="fast"))
    return ctx.replanner, ctx.nominal_plan


def state_on_plan(plan, e):
    return plan.costates([e])[:2, 0]


# -- the re-planner ------------------------------------------------------------------------------
def test_replanner_jacobian_matches_finite_differences(replanner):
    R, plan = replanner
    grid = R.grid_from_plan(20.0, plan)
    Z = plan.costates(grid) * 1.001
    E, P = grid[None, :], np.array([0.1, 0.05])
    d, A, B = R._jac(Z, E, P)
    for i, c in ((0, 0), (7, 2), (21, 3), (R.N, 1)):
        h = 1e-7 * max(1.0, abs(Z[c, i]))
        Zp = Z.copy()
        Zp[c, i] += h
        fd = (R._res(Zp, E, P)[0] - d) / h
        exact = np.zeros_like(d)
        if i < R.N:
            exact[:, i] = A[:, 4 * i + c]
        if i > 0:
            exact[:, i - 1] = B[:, 4 * (i - 1) + c]
        assert np.max(np.abs(fd - exact)) <= 1e-4 * np.max(np.abs(exact))


def test_replanner_compiled_and_virtual_machine_agree(report_problem, replanner):
    R, plan = replanner
    vm = Replanner(report_problem, intervals=R.N, n_params=R.n_params, compiled=False)
    assert R.backend == "compiled C" and vm.backend == "virtual machine"
    grid = R.grid_from_plan(24.0, plan)
    Z, E, P = plan.costates(grid), grid[None, :], np.array([-0.2, 0.1])
    for a, b in zip(R._jac(Z, E, P), vm._jac(Z, E, P)):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)))


def test_replanner_reproduces_the_nominal_optimum_at_fourth_order(report_problem, des):
    """From the entry state at the model's density the re-plan is the nominal optimum; its
    co-states at entry converge to the indirect solution's like a 4th-order scheme."""
    p_nom = np.array([des.p_V[0], des.p_gamma[0]])
    x0 = (report_problem.entry.speed_km_s, report_problem.entry.gamma_rad)
    errors = []
    for N in (40, 80):
        R = Replanner(report_problem, intervals=N, n_params=2)
        grid = R.grid_from_plan(report_problem.e1, e_plan=des.e, t_plan=des.t)
        guess = context(des, ClosedLoop(replanner="fast")).nominal_plan
        res = R.solve(report_problem.e1, x0, guess, grid=grid, exit="exact", max_iter=30)
        assert res.converged, res.message
        V, g = res.plan.exit_state
        assert V == report_problem.exit.speed_km_s and g == report_problem.exit.gamma_rad
        errors.append(np.max(np.abs(res.plan.Z[2:, 0] / p_nom - 1.0)))
    assert errors[0] < 1e-2
    assert errors[1] < errors[0] / 8.0  # 4th order would be 16


def test_late_replan_needs_the_penalty_form_of_the_exit_conditions(replanner):
    """From t ~ 230 s the exit is controllable in one direction only: 2 % less density and the
    exact exit conditions have no (Newton-reachable) solution, the penalty form has one that
    misses the exit state by less than 1e-4."""
    R, plan = replanner
    e0 = 29.0
    x0 = state_on_plan(plan, e0)
    P = (math.log(0.98), 0.0)
    exact = R.solve(e0, x0, plan, params=P, exit="exact", homotopy_budget=0)
    both = R.solve(e0, x0, plan, params=P)
    assert not exact.converged
    assert both.converged and both.exit == "penalty"
    V, g = both.plan.exit_state
    assert abs(V - R.target[0]) < 1e-4 and abs(g - R.target[1]) < 1e-4


def test_homotopy_from_the_previous_plan_recovers_a_failed_warm_start(replanner):
    R, plan = replanner
    e0 = 24.0
    z = state_on_plan(plan, e0)
    x0 = (z[0] + 0.005, z[1] + 0.001)
    P = (math.log(0.8), 0.0)
    direct = R.solve(e0, x0, plan, params=P, homotopy_budget=0)
    res = R.solve(e0, x0, plan, params=P)
    assert not direct.converged
    assert res.converged and res.steps > 1
    assert np.allclose(res.plan.Z[:2, 0], x0, rtol=0, atol=1e-12)
    assert res.nit <= 10 + 10 + 40  # direct attempts plus the homotopy budget


# -- dispersions, truth and estimation -------------------------------------------------------------
def test_dispersions_are_drawn_per_sample_and_within_their_ranges():
    m = DispersionModel()
    a, b = m.sample_index(5, 3), m.sample_index(5, 3)
    assert a == b
    assert m.sample_index(5, 4) != a and m.sample_index(6, 3) != a
    draws = [m.sample(sample_rng(1, i)) for i in range(200)]
    assert all(0.7 <= d.density_bias <= 1.3 and abs(d.scale_height_error) <= 0.1
               and 0.9 <= d.cd0_scale <= 1.1 and 0.9 <= d.k_scale <= 1.1
               and abs(d.entry_gamma_error_rad) <= math.radians(0.1) and d.profile_rms == 0.1
               for d in draws)
    assert np.std([d.density_bias for d in draws]) > 0.1  # uniform over +-30 %: sigma 0.17


def test_truth_problem_and_its_compiled_equations(report_problem):
    d = Dispersion(density_bias=1.2, scale_height_error=-0.05, profile_rms=0.1, profile_seed=9,
                   cd0_scale=1.1, k_scale=0.95, entry_gamma_error_rad=1e-3)
    truth = truth_problem(report_problem, d)
    atm = truth.atmosphere
    assert isinstance(atm, PerturbedAtmosphere) and atm.density_bias == 1.2
    assert truth.vehicle.C_D0 == pytest.approx(0.055) and truth.vehicle.K == pytest.approx(1.33)
    assert truth.entry.gamma_rad == report_problem.entry.gamma_rad + 1e-3
    eqs = truth_equations(report_problem)
    p = eqs.parameters(truth)
    ref = time_functions(truth)
    for x in ([6480.0, 9.0, -0.01], [6472.0, 8.2, 0.02]):
        x = np.array(x)
        a = np.asarray(ref.planar(x, 0.4)).ravel()
        b = eqs.planar(x, 0.4, p)[0].ravel()
        assert np.allclose(a, b, rtol=1e-13, atol=0)
        x6 = np.array([0.1, 0.0, *x, 0.0])
        for bank in (0.0, 0.7):  # the truth's control is (C_L, bank angle)
            a = np.asarray(ref.full(x6, 0.4, bank, report_problem.earth.rotation_rad_s)).ravel()
            b = eqs.full(x6, np.array([0.4, bank]), p)[0].ravel()
            assert np.allclose(a, b, rtol=1e-13, atol=1e-20)


def test_estimator_recovers_a_bias_and_a_scale_height_error(report_problem):
    """With a bias b and a scale-height error s of the exponential atmosphere, log k(h) is
    exactly linear in h: log b - (h - 100)(1/(1 + s) - 1)/beta."""
    b, s = 1.25, -0.08
    truth = truth_problem(report_problem, Dispersion(density_bias=b, scale_height_error=s))
    est = DensityEstimator(report_problem, terms=2, prior=0.0)
    h = np.linspace(96.0, 127.0, 40)
    r = report_problem.earth.radius_km + h
    V, C_L = np.full(h.shape, 8.5), np.full(h.shape, 0.3)
    drag = truth_equations(report_problem).path(r[None, :], V[None, :], C_L[None, :],
                                                truth_equations(report_problem)
                                                .parameters(truth))[3]
    est.add(np.arange(h.size), r, V, C_L, np.asarray(drag).ravel())
    P = est.params(h.size)
    beta = report_problem.atmosphere.scale_height_km
    for hh in (97.0, 112.0, 126.0):
        expected = b * math.exp(-(hh - 100.0) * (1.0 / (1.0 + s) - 1.0) / beta)
        assert est.factor(P, hh) == pytest.approx(expected, rel=1e-9)


# -- flights -------------------------------------------------------------------------------------
@pytest.mark.parametrize("law", [OpenLoop(), STORED, ClosedLoop()],
                         ids=lambda law: law.name)
def test_with_the_model_density_every_law_flies_the_nominal_exit(des, law):
    f = fly(des, law, NOMINAL)
    assert f.outcome == "exit"
    assert abs(f.exit_V_error) <= 1e-4 and abs(f.exit_gamma_error) <= 1e-4
    assert abs(f.delta_v2_error_km_s) <= 1e-4
    assert f.failed_updates == 0
    if law.name == "closed-loop":
        assert f.update_count >= 60  # 333 s at one re-plan every 5 s


def test_closed_loop_learns_a_density_bias_and_hits_the_exit(des):
    f = fly(des, ClosedLoop(), Dispersion(density_bias=1.3))
    assert f.outcome == "exit" and f.failed_updates == 0
    assert f.updates[-1].density_factor == pytest.approx(1.3, rel=1e-9)
    assert abs(f.exit_V_error) < 1e-5 and abs(f.exit_gamma_error) < 1e-5


def test_open_loop_and_stored_table_cannot_absorb_what_the_closed_loop_does(des):
    """A 15 % denser atmosphere with a 5 % smaller scale height: the energy-scheduled nominal
    control dives to the floor, the stored table exits far off, the closed loop on target."""
    d = Dispersion(density_bias=1.15, scale_height_error=-0.05)
    ol, st, cl = (fly(des, law, d) for law in (OpenLoop(), STORED, LEAN))
    assert ol.outcome == "impact"
    assert cl.outcome == "exit" and abs(cl.delta_v2_error_km_s) < 0.002
    assert st.outcome != "exit" or abs(st.delta_v2_error_km_s) > 10 * abs(cl.delta_v2_error_km_s)


def test_full_equations_with_rotation_are_flown_and_corrected(des):
    """The full model (1)-(6) over the rotating Earth (eastward, equatorial) departs from the
    non-rotating design -- the Earth-relative flow is 0.47 km/s slower, the dynamic pressure
    ~10 % lower: the open loop, flying the nominal C_L(e) on the inertial energy, misses the exit
    by tens of m/s of dV2 -- and the closed loop, re-planning in the inertial frame with the
    density factor fitted to the drag the accelerometers measure, flies to the inertial exit."""
    settings = TruthSettings(model="full")
    ol = fly(des, OpenLoop(), NOMINAL, settings=settings)
    cl = fly(des, LEAN, NOMINAL, settings=settings)
    assert ol.outcome != "exit" or abs(ol.delta_v2_error_km_s) > 0.01
    assert cl.outcome == "exit" and cl.frame == "inertial"
    assert abs(cl.delta_v2_error_km_s) < 0.01 * abs(ol.delta_v2_error_km_s)


@pytest.mark.parametrize("inclination_deg, latitude_deg", [(0.0, 0.0), (180.0, 0.0), (51.6, 30.0)],
                         ids=["prograde", "retrograde", "51.6deg"])
def test_closed_loop_hits_the_inertial_exit_in_any_orbit_plane(report_problem, inclination_deg,
                                                               latitude_deg):
    """Issue 10: nominal flights in the full rotating truth exit within 1 km of the design's
    apogee and 0.5 m/s of its dV2 (the exit state (28) read as inertial: 723.37 km, 0.168556
    km/s, whatever the plane)."""
    from aeroassist import Orbits

    p = report_problem.replace(orbits=Orbits(inclination_rad=math.radians(inclination_deg),
                                             entry_latitude_rad=math.radians(latitude_deg)))
    d = design(p, rotating=True)  # the design the CLI flies in the full truth
    assert d.summary["final_altitude_km"] == pytest.approx(723.37, abs=0.01)
    assert d.delta_v2_km_s == pytest.approx(0.168556, abs=1e-6)
    f = fly(d, ClosedLoop(), NOMINAL, settings=TruthSettings(model="full"))
    assert f.outcome == "exit"
    assert abs(f.apogee_altitude_km - d.summary["final_altitude_km"]) < 1.0
    assert abs(f.delta_v2_error_km_s) < 0.5e-3
    ei, er = f.exit_inertial, f.exit_relative
    assert ei["frame"] == "inertial" and er["frame"] == "relative"
    assert ei["apogee_altitude_km"] == f.apogee_altitude_km
    # the relative and inertial exits are one state in two frames
    from aeroassist.frames import to_inertial

    back = to_inertial((er["radius_km"], er["speed_km_s"], er["gamma_rad"], er["heading_rad"],
                        er["latitude_rad"], er["longitude_rad"]), p.earth.rotation_rad_s)
    assert back.V == pytest.approx(ei["speed_km_s"], rel=1e-12)
    assert abs(er["speed_km_s"] - ei["speed_km_s"]) > 0.1  # 0.47 km/s at the equator
    # the drag of the Earth-relative flow has an out-of-plane part: the plane turns a little
    # (no lateral control with C_L flown directly; measured -0.28 deg entering at 30 deg N, 0 at
    # the equator)
    assert abs(f.exit_inclination_deg - inclination_deg) < (1e-9 if latitude_deg == 0.0
                                                            and inclination_deg in (0.0, 180.0)
                                                            else 1.0)
    # the rotating design's heating as the vehicle sees it, cross-checked by the nominal
    # flight: measured 0.990, 1.009, 0.994 x (the inertial design's: 1.045, 0.961, 1.027 x --
    # the loop re-planned at the drag-fitted factor (V_rel/V)^2 from its first update and flew
    # deeper where the relative flow is slower, shallower where it is faster)
    h = design_heating(d)
    assert abs(f.peak_qdot_w_cm2 / h.peak_relative_w_cm2 - 1.0) < 0.015
    # the nominal flight's drag-fitted density factor reads ~1: the design's model already
    # carries the relative flow's dynamic pressure (the inertial design's read 0.907 prograde)
    assert all(abs(u.density_factor - 1.0) < 0.03 for u in f.updates[1:8])


def test_rotating_design_predicts_its_heating_two_ways(report_problem):
    """Issue 10, the heating reference: the rotating design (the energy model with the relative
    flow's dynamic-pressure factor f = (V_rel/V)^2 in its density) predicts its peak as the
    vehicle sees it two independent ways -- its pass put on the orbit plane's great circle,
    converted to the Earth-relative frame (frames.py) and put into (29) with the truth's
    atmosphere (``design_heating``), and the model's own peak (density f rho, inertial V) times
    f at that point (drag matched: rho_true V_rel^2 = f rho V^2, so qdot_true = qdot_model f).
    At rotation 0 the rotating design is the design, bit for bit."""
    from aeroassist.guidance.design import rotating_model

    d = design(report_problem, rotating=True)  # equatorial prograde
    f = d.meta["rotation_factor"]
    assert f == pytest.approx(0.8954, abs=1e-4)  # regression value (bench_guidance.py heating)
    assert d.meta["rotation_factor_own_pass"] == pytest.approx(f, rel=1e-3)  # the fixed point
    m = rotating_model(report_problem, f)
    assert d.model.atmosphere.density_bias == m.atmosphere.density_bias == f
    assert d.model.cost == m.cost and m.cost.c2bar == pytest.approx(1.0 / f ** 2, rel=1e-15)
    assert d.problem == report_problem  # the truth's problem is not changed
    h = design_heating(d)
    i = int(np.argmax(h.qdot_relative))
    model_peak = float(np.max(h.qdot_inertial)) * math.sqrt(f)  # the model's density is f rho
    assert model_peak == pytest.approx(d.summary["peak_qdot_w_cm2"], rel=1e-5)
    two = d.summary["peak_qdot_w_cm2"] * (h.V_relative[i] / h.V[i]) ** 2
    assert two == pytest.approx(h.peak_relative_w_cm2, rel=5e-4)  # measured 1.5e-4
    # the report's world: no rotation, the same design
    still = report_problem.replace(earth=dataclasses.replace(report_problem.earth,
                                                             rotation_rad_s=0.0))
    assert design(still, rotating=True).fingerprint == design(still).fingerprint


def test_heat_rate_limiter_holds_a_dispersed_flight_under_the_limit(report_problem):
    """Issue 10: a dispersed flight (seed 7, sample 16, navigation errors, equatorial
    prograde) whose unlimited closed loop peaks over 1.1 x the design's peak as the vehicle sees
    it (measured 1.102 x) flies under it with ``heating_limit=1.1`` (measured 0.981 x with the
    measured-drag limiter, 1.036 x with the old fit-fed one; cap 1.1 x 0.92), to the same
    exit.  The peaks are measured two ways: the flight's own figure and (29) recomputed here
    from the trajectory with the truth's atmosphere and the Earth-relative speed."""
    from aeroassist.guidance.navigation import NavigationModel

    d = design(report_problem, rotating=True)
    ref = design_heating(d).peak_relative_w_cm2
    disp = DispersionModel(nav=NavigationModel()).sample_index(7, 16)
    tp = truth_problem(report_problem, disp)
    settings = TruthSettings(model="full")
    peaks = {}
    for lim in (None, 1.1):
        fl = fly(d, ClosedLoop(heating_limit=lim), disp, settings=settings)
        assert fl.outcome == "exit" and fl.failed_updates == 0
        assert abs(fl.delta_v2_error_km_s) < 5e-3
        tr = fl.trajectory
        q = tp.heating.rate(tp.atmosphere.density(np.asarray(tr["altitude_km"])),
                            np.asarray(tr["V_relative"]))
        assert float(np.max(q)) == pytest.approx(fl.peak_qdot_w_cm2, rel=2e-3)
        peaks[lim] = fl.peak_qdot_w_cm2 / ref
    assert peaks[None] > 1.1 > 1.05 > peaks[1.1]


def test_heat_rate_limiter_reads_the_measured_drag_between_updates(report_problem):
    """Issue 10, session 5: seed 7 sample 227 (navigation errors, prograde), one of the six
    that missed 1.1 x on every orbit: its true density rises from 0.58 to 0.85 x between 100
    and 95 km, within one 5 s update.  With the limiter's density from the estimator's fit
    (``heating_estimate="fit"``, refreshed at the updates) the flight peaks at 1.136 x the
    design's; with the latest measured drag, handed over every 1 s, 1.017 x (cap 1.012 x).
    Regression values of this test's flights (as ``aeroassist guide
    --law closed-loop --model full --seed 7 --sample 227 --nav errors --heating-limit 1.1
    --json``)."""
    from aeroassist.guidance.navigation import NavigationModel

    d = design(report_problem, rotating=True)
    ref = design_heating(d).peak_relative_w_cm2
    disp = DispersionModel(nav=NavigationModel()).sample_index(7, 227)
    peaks = {}
    for est in ("fit", "measured"):
        law = ClosedLoop(heating_limit=1.1, heating_estimate=est)
        fl = fly(d, law, disp, settings=TruthSettings(model="full"))
        assert fl.outcome == "exit" and fl.failed_updates == 0
        assert abs(fl.delta_v2_error_km_s) < 2e-3
        peaks[est] = fl.peak_qdot_w_cm2 / ref
    assert peaks["fit"] == pytest.approx(1.136, abs=2e-3)
    assert peaks["measured"] == pytest.approx(1.017, abs=2e-3)
    # the limiter off, or on the fit: the truth's segments are the updates' (bit for bit the
    # flights before session 5); measured: a segment every heating_measure_interval_s
    ctx = context(d, ClosedLoop())
    assert ClosedLoop().guide(ctx).measure_interval_s is None
    law = ClosedLoop(heating_limit=1.1, heating_estimate="fit")
    assert law.guide(context(d, law)).measure_interval_s is None
    law = ClosedLoop(heating_limit=1.1)
    assert law.guide(context(d, law)).measure_interval_s == 1.0


def test_heat_rate_limiter_stays_within_the_C_L_bounds(report_problem):
    """The limiter raises C_L above the plan's up to the vehicle's C_L_max, never past it:
    at 75 km, 8.5 km/s, gamma -3 deg and a 1.5 x density the unbounded limiter asks for more
    than 1.2 (measured 12.1); with C_L in [-1, 1.2] it flies 1.2.  Far below the cap (110 km,
    9.8 km/s: 45 W/cm^2 against 75.6) both fly the plan's C_L."""
    from aeroassist.guidance.engine_guide import HeatRateLimiter

    d = design(report_problem, rotating=True)
    bounded = dataclasses.replace(d, model=d.plan_problem.with_cl_bounds(-1.0, 1.2))
    cap = 1.012 * design_heating(d).peak_relative_w_cm2
    free, lim = HeatRateLimiter(d, cap), HeatRateLimiter(bounded, cap)
    assert free.cl_max == math.inf and lim.cl_max == 1.2
    rE = report_problem.earth.radius_km
    state = (rE + 75.0, 8.5, math.radians(-3.0), 1.5)
    assert free.heat_rate(*state[:2], state[3])[0] > cap
    assert free.command(*state, 0.3) > 1.2
    assert lim.command(*state, 0.3) == 1.2
    assert lim.command(*state, 1.1) == 1.2
    high = (rE + 110.0, 9.8, math.radians(-5.0), 1.0)
    assert free.heat_rate(*high[:2], 1.0)[0] < 0.7 * cap
    assert free.command(*high, 0.3) == lim.command(*high, 0.3) == 0.3


def test_heating_limit_cli_defaults_and_edges(capsys):
    """``--heating-limit``: on at 1.1 by default with --model full, lift control and the closed
    loop; ``off`` turns it off; the planar report world and the bank channel refuse a RATIO
    (one line, exit 2)."""
    import argparse

    from aeroassist.cli.guide import _guidance_law

    assert main(["guide", "--law", "closed-loop", "--heating-limit", "1.1"]) == 2
    assert main(["montecarlo", "--law", "closed-loop", "--samples", "2", "--model", "full",
                 "--control", "bank", "--heating-limit", "1.1"]) == 2
    err = capsys.readouterr().err
    assert err.count("aeroassist: error:") == 2 and "Traceback" not in err
    assert "--heating-limit: only with --model full" in err
    assert "--heating-limit: only with --control lift" in err
    ns = argparse.Namespace(law="closed-loop", model="full", control="lift",
                            heating_limit=None, update_interval=5.0)
    assert _guidance_law(ns).heating_limit == 1.1
    for change in ({"heating_limit": "off"}, {"model": "planar"}, {"control": "bank"}):
        assert _guidance_law(argparse.Namespace(**{**vars(ns), **change})).heating_limit is None
    assert _guidance_law(argparse.Namespace(**{**vars(ns), "heating_limit": 1.2})) \
        .heating_limit == 1.2


def test_low_density_flight_exits_with_the_rotating_design(report_problem):
    """Issue 10: seed 1 sample 166 (density bias 0.72) skipped out prograde with the inertial
    design: the estimator read the low density times (V_rel/V)^2 = 0.9 as 0.47-0.51 and every
    re-plan failed from the first on.  With the rotating design the factor reads the bias and
    the flight exits (measured: 0 failed re-plans of 83, dV2 error 3.4 m/s)."""
    from aeroassist.guidance.navigation import NavigationModel

    d = design(report_problem, rotating=True)
    disp = DispersionModel(nav=NavigationModel()).sample_index(1, 166)
    assert disp.density_bias < 0.75
    fl = fly(d, ClosedLoop(), disp, settings=TruthSettings(model="full"))
    assert fl.outcome == "exit"
    assert fl.failed_updates <= 2 and abs(fl.delta_v2_error_km_s) < 10e-3


def test_closed_loop_rejects_bad_heating_limits():
    with pytest.raises(ValueError, match="heating_limit"):
        ClosedLoop(heating_limit=0.1)
    with pytest.raises(ValueError, match="heating_limit"):
        ClosedLoop(heating_limit=1.1, replanner="fast")
    with pytest.raises(ValueError, match="heating_margin"):
        ClosedLoop(heating_margin=0.6)


def test_design_samples_the_optimum_densely(report_problem):
    """The engine's Solution has its collocation nodes only (416 here); the design keeps them
    and adds energies uniform in e from the Solution's interpolant.  From the nodes alone the
    closed loop failed on a dispersion it flies (measured: seed 1 sample 43 in the full rotating
    truth, 32 of 33 re-plans failed, skip-out; from the dense design 3 of 72, exit)."""
    from aeroassist.guidance.design import DENSE_POINTS
    from aeroassist.solvers import solve

    d = design(report_problem)
    sol = solve(report_problem)
    tr = sol.trajectory
    assert d.e.size >= DENSE_POINTS and np.all(np.diff(d.e) > 0) and np.all(np.diff(d.t) > 0)
    at = np.searchsorted(d.e, tr["e"])
    assert np.array_equal(d.e[at], tr["e"]) and np.array_equal(d.C_L[at], tr["C_L"])
    assert np.array_equal(d.t[at], tr["t"]) and np.array_equal(d.p_gamma[at], tr["p_gamma"])
    f = fly(d, ClosedLoop(), DispersionModel().sample_index(1, 43),
            settings=TruthSettings(model="full"))
    assert f.outcome == "exit" and f.failed_updates <= 5
    assert abs(f.delta_v2_error_km_s) < 0.005


@pytest.mark.parametrize("field", ["t_max_s", "max_step_s", "trajectory_step_s"])
def test_truth_settings_reject_non_positive_times(field):
    # (the check used to sit after a return statement, unreachable)
    with pytest.raises(ValueError, match="must be > 0"):
        TruthSettings(**{field: 0.0})


def test_design_heating_with_the_earth_relative_speed(report_problem):
    """Issue 10: the design (energy model, non-rotating plane, inertial speed in (29)) placed on
    its orbit plane's great circle and put into (29) with the Earth-relative speed."""
    from aeroassist import Orbits

    mu, w = report_problem.earth.mu_km3_s2, report_problem.earth.rotation_rad_s
    # rotation 0, the report's world: the two figures are one, exactly today's reference
    d0 = design(report_problem)
    h0 = design_heating(d0, omega=0.0)
    assert np.array_equal(h0.qdot_relative, h0.qdot_inertial)
    # the design's figure is its Solution's (the engine's collocation nodes); the design's
    # samples are denser (design._dense) and find the peak a little higher (4e-6 relative)
    assert float(np.max(h0.qdot_inertial)) == pytest.approx(d0.summary["peak_qdot_w_cm2"],
                                                            rel=1e-5)
    assert h0.peak_relative_w_cm2 == h0.peak_inertial_w_cm2 == d0.summary["peak_qdot_w_cm2"]
    still = dataclasses.replace(d0, problem=report_problem.replace(
        earth=dataclasses.replace(report_problem.earth, rotation_rad_s=0.0)))
    for dd, model in ((d0, "planar"), (still, "full")):
        ref = heating_reference(MonteCarloSpec(dd, OpenLoop(), DispersionModel(), seed=1,
                                               settings=TruthSettings(model=model)))
        assert ref["design_peak_qdot_relative_w_cm2"] == d0.summary["peak_qdot_w_cm2"]
        assert ref["design_peak_qdot_inertial_w_cm2"] == d0.summary["peak_qdot_w_cm2"]

    # a hand check at the peak of the 51.6 deg plane (entry 30 deg N, ascending)
    p = report_problem.replace(orbits=Orbits(inclination_rad=math.radians(51.6),
                                             entry_latitude_rad=math.radians(30.0)))
    d = design(p)
    h = design_heating(d)
    i = int(np.argmax(h.qdot_inertial))
    V, g = d.V[i], d.gamma[i]
    r = mu / (d.e[i] + 0.5 * V * V)
    s = h.downrange_rad[i]
    phi0, psi0 = p.orbits.entry_latitude_rad, p.orbits.entry_heading_rad
    assert s == pytest.approx(float(np.trapezoid(d.V[:i + 1] * np.cos(d.gamma[:i + 1]) * (
        d.e[:i + 1] + 0.5 * d.V[:i + 1] ** 2) / mu, d.t[:i + 1])), rel=1e-12)
    phi = math.asin(math.sin(phi0) * math.cos(s) + math.cos(phi0) * math.sin(s) * math.sin(psi0))
    psi = math.acos(math.cos(phi0) * math.cos(psi0) / math.cos(phi))  # cos i kept; heading north
    assert h.latitude_rad[i] == pytest.approx(phi, abs=1e-13)
    assert h.heading_rad[i] == pytest.approx(psi, abs=1e-12)
    east = V * math.cos(g) * math.cos(psi) - w * r * math.cos(phi)  # minus omega x r
    V_rel = math.sqrt(east ** 2 + (V * math.cos(g) * math.sin(psi)) ** 2 + (V * math.sin(g)) ** 2)
    assert h.V_relative[i] == pytest.approx(V_rel, rel=1e-12)
    assert h.qdot_relative[i] / h.qdot_inertial[i] == pytest.approx((V_rel / V) ** 3, rel=1e-12)
    assert h.speed_ratio_cubed_at_peak == pytest.approx((V_rel / V) ** 3, rel=1e-12)

    # equatorial retrograde: against the closed form (west at the equator: omega r adds to the
    # horizontal speed); regression value 1.1711 x (python benchmarks/bench_guidance.py heating),
    # (V_rel/V)^3 = 1.1709 at the design's peak
    pr = report_problem.replace(orbits=Orbits(inclination_rad=math.pi))
    dr = design(pr)
    hr = design_heating(dr)
    rr = mu / (dr.e + 0.5 * dr.V ** 2)
    Vr = np.hypot(dr.V * np.cos(dr.gamma) + w * rr, dr.V * np.sin(dr.gamma))
    assert hr.peak_relative_w_cm2 == pytest.approx(float(np.max(hr.qdot_inertial * (Vr / dr.V)
                                                                ** 3)), rel=1e-12)
    assert hr.ratio == pytest.approx(1.1711, abs=1e-4)
    assert hr.speed_ratio_cubed_at_peak == pytest.approx(1.1709, abs=1e-4)


def test_montecarlo_heating_criterion_uses_the_relative_reference(report_problem, tmp_path):
    """montecarlo.json names both design figures and the one the 1.1 x ratio uses; the page
    says it.  One undispersed closed-loop flight, equatorial retrograde, full rotating truth:
    its peak (94.3 W/cm^2 with re-plans every 5 s) is over 1.1 x the inertial figure (92.2) and
    within 1.1 x the relative one (107.9), so the two references give different answers."""
    from aeroassist import Orbits
    from aeroassist.report.html import montecarlo_html

    d = design(report_problem.replace(orbits=Orbits(inclination_rad=math.pi)))
    none = DispersionModel(density_bias=0.0, scale_height_error=0.0, profile_rms=0.0, cd0=0.0,
                           k=0.0, entry_gamma_deg=0.0)
    spec = MonteCarloSpec(d, LEAN, none, seed=1, settings=TruthSettings(model="full"))
    s = run_montecarlo(spec, 1, tmp_path / "s.sqlite")
    assert s["qdot_reference"] == "design_peak_qdot_relative_w_cm2"
    rel, ine = s["design_peak_qdot_relative_w_cm2"], s["design_peak_qdot_inertial_w_cm2"]
    assert rel == design_heating(d).peak_relative_w_cm2 and ine == d.summary["peak_qdot_w_cm2"]
    assert rel / ine == pytest.approx(1.1711, abs=1e-4)
    peak = s["peak_qdot_w_cm2"]["max"]
    assert s["exit_fraction"] == 1.0 and 1.1 * ine < peak <= 1.1 * rel
    assert s["qdot_within_110pct_fraction"] == 1.0
    html = montecarlo_html(s)
    assert "id='qdot-reference'" in html and f"{rel:.2f} W/cm²" in html


# -- Monte Carlo ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mc50(des, tmp_path_factory):
    """50 dispersed closed-loop flights (the acceptance dispersions), in this process."""
    spec = MonteCarloSpec(des, LEAN, DispersionModel(), seed=2024)
    path = tmp_path_factory.mktemp("mc50") / "samples.sqlite"
    stats = run_montecarlo(spec, 50, path)
    return spec, path, stats


@pytest.mark.slow
def test_closed_loop_monte_carlo_50_flights(mc50):
    _, _, s = mc50
    assert s["samples"] == 50
    assert s["exit_fraction"] == 1.0
    assert s["dv2_within_20ms_fraction"] >= 0.99
    assert s["peak_qdot_w_cm2"]["max"] < 100.0
    for key in ("exit_V_error", "exit_gamma_error", "delta_v2_km_s", "peak_qdot_w_cm2",
                "peak_load_g"):
        assert s[key]["n"] == 50
        assert all(s[key][m] is not None for m in ("mean", "std", "p99"))
    g = s["guidance_updates"]
    assert g["count"] >= 50 * 30 and g["failed_fraction"] < 0.05


@pytest.mark.slow
def test_local_dask_cluster_stores_the_same_bits(mc50, tmp_path):
    spec, path, _ = mc50
    n = 4
    run_montecarlo(spec, n, tmp_path / "samples.sqlite", workers=2)
    with SampleStore(path, spec.definition(), resume=True) as a, \
            SampleStore(tmp_path / "samples.sqlite", spec.definition(), resume=True) as b:
        assert b.raw_rows() == a.raw_rows()[:n]


def test_store_refuses_another_run_and_an_unasked_resume(des, tmp_path):
    spec = MonteCarloSpec(des, OpenLoop(), DispersionModel(), seed=3)
    path = tmp_path / "samples.sqlite"
    run_montecarlo(spec, 2, path)
    with pytest.raises(StoreError, match="--resume"):
        run_montecarlo(spec, 3, path)
    other = MonteCarloSpec(des, OpenLoop(), DispersionModel(), seed=4)
    with pytest.raises(StoreError, match="another definition"):
        run_montecarlo(other, 3, path, resume=True)
    s = run_montecarlo(spec, 3, path, resume=True)
    assert s["samples"] == 3


@pytest.mark.slow
def test_killed_montecarlo_resumes_with_every_sample_once(report_problem, tmp_path):
    """SIGKILL a CLI run after some samples are stored; --resume finishes it; every index is
    stored once and the samples equal a clean run's, bit for bit."""
    n = 24
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "aeroassist", "montecarlo", "--law", "open-loop",
           "--samples", str(n), "--seed", "11", "--out", str(out)]
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    log = tmp_path / "killed.log"
    with open(log, "w") as fh:  # at the lowest priority, so that a loaded machine cannot let
        # the run finish before this process polls it
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env,
                                preexec_fn=lambda: os.nice(19))
    db = out / "samples.sqlite"
    stored = 0
    deadline = time.monotonic() + 120.0
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            if db.exists():
                try:
                    with sqlite3.connect(db, timeout=1.0) as con:
                        stored = con.execute("SELECT COUNT(*) FROM samples").fetchone()[0]
                except sqlite3.OperationalError:
                    continue
                if stored >= 3:
                    break
        assert proc.poll() is None, f"the run ended before it was killed: {log.read_text()}"
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert 3 <= stored < n, log.read_text()
    done = subprocess.run([*cmd, "--resume", "--json"], capture_output=True, text=True, env=env,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    assert summary["samples"] == n
    with sqlite3.connect(db) as con:
        idx = [r[0] for r in con.execute("SELECT idx FROM samples ORDER BY idx")]
    assert idx == list(range(n))
    clean = tmp_path / "clean.sqlite"
    spec = MonteCarloSpec(design(report_problem), OpenLoop(), DispersionModel(), seed=11)
    run_montecarlo(spec, n, clean)
    with SampleStore(db, spec.definition(), resume=True) as a, \
            SampleStore(clean, spec.definition(), resume=True) as b:
        assert a.raw_rows() == b.raw_rows()
    for name in ("montecarlo.json", "index.html", "histograms.png", "exit_scatter.png",
                 "fan.png"):
        assert (out / name).stat().st_size > 0
    assert (out / "histograms.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (out / "index.html").read_text()
    assert "open-loop" in page and f"{n} flights" in page
    on_disk = json.loads((out / "montecarlo.json").read_text())
    for key in ("law", "samples", "seed", "exit_fraction", "skip_fraction", "impact_fraction",
                "dv2_within_20ms_fraction"):
        assert key in on_disk
    for key in ("exit_V_error", "exit_gamma_error", "delta_v2_km_s", "peak_qdot_w_cm2",
                "peak_load_g"):
        assert set(on_disk[key]) >= {"mean", "std", "p99"}


# -- the commands ----------------------------------------------------------------------------------
def test_guide_command_flies_the_closed_loop(capsys, des):
    code = main(["guide", "--law", "closed-loop", "--density-bias", "1.2", "--json"])
    out = capsys.readouterr().out
    assert code == 0
    data = json.loads(out)
    assert data["outcome"] == "exit" and data["failed_updates"] == 0
    assert abs(data["exit_V_error"]) < 1e-5 and abs(data["exit_gamma_error"]) < 1e-5
    assert data["dispersion"]["density_bias"] == 1.2


def test_guide_full_model_prints_both_frames(capsys, des):
    code = main(["guide", "--law", "closed-loop", "--model", "full", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["frame"] == "inertial"
    ei = data["exit_inertial"]
    for key in ("speed_km_s", "gamma_rad", "radius_km", "apogee_altitude_km", "delta_v2_km_s"):
        assert math.isfinite(ei[key])
    assert ei["delta_v2_km_s"] == data["delta_v2_km_s"]
    assert abs(ei["apogee_altitude_km"] - data["nominal_apogee_altitude_km"]) < 1.0
    assert abs(data["delta_v2_error_km_s"]) < 0.5e-3
    assert data["exit_relative"]["frame"] == "relative"
    # the design's peak as the vehicle sees it (prograde: the slower relative flow), labelled
    assert data["nominal_peak_qdot_frame"] == "earth-relative"
    assert data["nominal_peak_qdot_w_cm2"] < 0.92 * data["nominal_peak_qdot_inertial_w_cm2"]


def test_guide_replays_a_monte_carlo_sample(capsys, des):
    code = main(["guide", "--law", "open-loop", "--seed", "3", "--sample", "2", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0
    f = fly(des, OpenLoop(), DispersionModel().sample_index(3, 2))
    assert data["outcome"] == f.outcome
    assert data["peak_qdot_w_cm2"] == f.peak_qdot_w_cm2
    assert data["dispersion"] == json.loads(json.dumps(f.dispersion.as_dict()))


def test_guidance_commands_report_user_errors(capsys):
    assert main(["guide", "--law", "sideways"]) == 2
    assert main(["montecarlo", "--law", "open-loop", "--samples", "0"]) == 2
    assert main(["guide", "--law", "open-loop", "--heating-limit", "1.1"]) == 2
    assert main(["guide", "--law", "closed-loop", "--heating-limit", "0.1"]) == 2
    err = capsys.readouterr().err
    assert err.count("aeroassist: error:") == 4 and "Traceback" not in err
    assert "--heating-limit 0.1: must be in [0.5, 10]" in err


def test_nominal_delta_v2_is_the_orbit_one(des, report_problem):
    assert des.delta_v2_km_s == pytest.approx(exit_delta_v2(report_problem), abs=1e-9)


def test_wilson_interval_published_values():
    """95 % Wilson score intervals: 5 of 10 is [0.2366, 0.7634] (Newcombe 1998, Table I);
    k = n gives a lower bound n/(n + z^2), k = 0 an upper bound z^2/(n + z^2)."""
    from aeroassist.guidance.monte_carlo import add_wilson_intervals, wilson_interval

    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=5e-5), pytest.approx(0.7634, abs=5e-5))
    z2 = 1.959963984540054 ** 2
    assert wilson_interval(40, 40) == (pytest.approx(40 / (40 + z2), rel=1e-12), 1.0)
    assert wilson_interval(0, 10) == (0.0, pytest.approx(z2 / (10 + z2), rel=1e-12))
    out = {"exit_fraction": 0.975, "guidance_updates": {"count": 100, "failed": 2}}
    add_wilson_intervals(out, 40)
    assert out["exit_fraction_ci95"] == list(wilson_interval(39, 40))
    assert out["guidance_updates"]["failed_fraction_ci95"] == list(wilson_interval(2, 100))


# -- navigation errors (issue 10) ------------------------------------------------------------------
def test_navigation_model_draws_and_perfect_navigation_keeps_the_samples():
    from aeroassist.guidance import NavigationErrors, NavigationModel
    from aeroassist.guidance.navigation import MICRO_G_KM_S2, PERFECT

    base = DispersionModel().sample_index(5, 3)
    with_nav = DispersionModel(nav=NavigationModel()).sample_index(5, 3)
    # the navigation errors are drawn after everything else: the truth of a sample is unchanged
    assert dataclasses.replace(with_nav, nav=PERFECT) == base
    assert "nav" not in base.as_dict() and "nav" not in DispersionModel().as_dict()
    assert not with_nav.nav.is_perfect
    draws = [NavigationModel().sample(sample_rng(1, i)) for i in range(400)]
    assert np.std([d.speed_error_km_s for d in draws]) == pytest.approx(1e-3, rel=0.15)
    assert np.std([d.accel_bias_km_s2 for d in draws]) == pytest.approx(50 * MICRO_G_KM_S2,
                                                                        rel=0.15)
    e = NavigationErrors(accel_bias_km_s2=2e-6, accel_noise_km_s2=1e-6, noise_seed=4)
    m = e.measured_drag(np.zeros(20000), e.noise())
    assert np.mean(m) == pytest.approx(2e-6, abs=3e-8) and np.std(m) == pytest.approx(1e-6,
                                                                                    rel=0.03)
    with pytest.raises(ValueError, match=r"nav\.accel_noise_km_s2"):
        NavigationErrors(accel_noise_km_s2=-1.0)


def test_entry_knowledge_error_goes_through_to_the_exit(des):
    """A navigated entry speed 1 m/s too high stays in the inertially propagated state: the
    guidance flies the *navigated* speed to 8 km/s, so the true exit is ~1 m/s slow (what no
    guidance can remove without an outside measurement); accelerometer bias and noise of the
    default size cost a fraction of a m/s."""
    from aeroassist.guidance import NavigationErrors
    from aeroassist.guidance.navigation import MICRO_G_KM_S2

    f = fly(des, LEAN, Dispersion(nav=NavigationErrors(speed_error_km_s=1e-3)))
    assert f.outcome == "exit"
    assert f.exit_V_error == pytest.approx(-1e-3, abs=2e-4)
    g = fly(des, LEAN, Dispersion(nav=NavigationErrors(
        accel_bias_km_s2=50 * MICRO_G_KM_S2, accel_noise_km_s2=10 * MICRO_G_KM_S2, noise_seed=3)))
    assert g.outcome == "exit" and abs(g.delta_v2_error_km_s) < 1e-3


def test_guide_with_navigation_errors(capsys, des):
    # the speed knowledge error alone (no radius error, no bias): it goes through to the exit
    code = main(["guide", "--law", "closed-loop", "--nav", "errors", "--nav-speed-m-s", "2",
                 "--nav-radius-km", "0", "--accel-bias-ug", "0", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["outcome"] == "exit"
    nav = data["dispersion"]["nav"]
    assert nav["accel_noise_micro_g"] == pytest.approx(10.0)
    assert abs(nav["speed_error_km_s"]) > 1e-4
    assert data["exit_V_error"] == pytest.approx(-nav["speed_error_km_s"], abs=2e-4)
    assert main(["guide", "--law", "closed-loop", "--nav", "errors", "--nav-speed-m-s",
                 "-1"]) == 2
    err = capsys.readouterr().err
    assert err.count("aeroassist: error:") == 1 and "nav.speed_m_s" in err
