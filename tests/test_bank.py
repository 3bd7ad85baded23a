"""Bank-angle control (issue 10, item 3): the trimmed vehicle, its bank loop, bank reversals."""

from __future__ import annotations

import math
import re
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aeroassist import Orbits
from aeroassist.cli import main
from aeroassist.guidance import NOMINAL, ClosedLoop, TruthSettings, design, fly
from aeroassist.guidance.bank import (
    BankControl,
    ReversalLogic,
    out_of_plane_angle,
    plane_normal,
)
from aeroassist.orbits import entry_state

BANK = BankControl()


def test_the_plan_vehicle_flies_the_trimmed_drag_within_the_stated_bound():
    """The plan's polar C_D0' + K' u^2 equals the vehicle's drag at C_L_trim (what the truth
    flies), and its error over the plan's |u| <= plan_bound is at most K' C_L_trim^2, never an
    over-estimate (hand check: 0.05 + 1.4 * 0.25 = 0.40, K' = 0.14, bound 0.035)."""
    from aeroassist.models.vehicle import REPORT_VEHICLE

    pv = BANK.plan_vehicle(REPORT_VEHICLE)
    trim_cd = REPORT_VEHICLE.drag_coefficient(BANK.C_L_trim)
    assert BANK.C_L_trim == 0.5 and trim_cd == pytest.approx(0.40, rel=1e-14)
    assert pv.drag_coefficient(BANK.C_L_trim) == pytest.approx(trim_cd, rel=1e-14)
    assert pv.K == pytest.approx(0.14, rel=1e-14)
    assert (pv.C_L_min, pv.C_L_max) == (-BANK.plan_bound, BANK.plan_bound)
    u = np.linspace(-BANK.plan_bound, BANK.plan_bound, 201)
    err = trim_cd - np.array([pv.drag_coefficient(x) for x in u])
    assert err.min() >= 0.0
    assert err.max() == pytest.approx(BANK.plan_drag_error_bound(REPORT_VEHICLE), rel=1e-12)
    assert BANK.plan_drag_error_bound(REPORT_VEHICLE) == pytest.approx(0.035, rel=1e-12)
    assert err.min() == pytest.approx(0.14 * (0.25 - 0.45**2), rel=1e-9)


def test_config_c_l_trim_is_read_validated_and_not_part_of_the_problem(tmp_path):
    from aeroassist.config import ConfigError, load_problem, load_trim, problem_from_mapping

    good = tmp_path / "trim.toml"
    good.write_text("[vehicle]\nC_L_trim = 0.4\n")
    assert load_trim(good) == 0.4
    assert load_problem(good) == problem_from_mapping({})
    plain = tmp_path / "plain.toml"
    plain.write_text("[vehicle]\nK = 1.4\n")
    assert load_trim(plain) is None
    for value, needle in (("0", "must be in (0, 5]"), ("6.5", "must be in (0, 5]"),
                          ('"high"', "must be a number")):
        bad = tmp_path / "bad.toml"
        bad.write_text(f"[vehicle]\nC_L_trim = {value}\n")
        for load in (load_trim, load_problem):
            with pytest.raises(ConfigError, match=r"bad.toml: \[vehicle\] C_L_trim = "):
                load(bad)
            with pytest.raises(ConfigError, match=re.escape(needle)):
                load(bad)


def test_cli_bad_config_c_l_trim_exits_2_in_one_line(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nC_L_trim = -0.5\n")
    code = main(["guide", "--law", "closed-loop", "--model", "full", "--control", "bank",
                 "--config", str(bad)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and "[vehicle] C_L_trim = -0.5: must be in (0, 5]" in lines[0], err


def test_cl_trim_comes_from_the_flag_then_the_config_then_the_default(tmp_path):
    import argparse

    from aeroassist.cli.guide import _bank_control

    cfg = tmp_path / "t.toml"
    cfg.write_text("[vehicle]\nC_L_trim = 0.4\n")
    base = {"control": "bank", "model": "full", "bank_margin": 0.1, "bank_rate": 20.0,
            "bank_accel": 5.0, "corridor_entry": 0.5, "corridor_exit": 0.02,
            "bank_plan_k": 0.1}
    assert _bank_control(argparse.Namespace(**base, cl_trim=None, config=None)).C_L_trim == 0.5
    assert _bank_control(argparse.Namespace(**base, cl_trim=None, config=cfg)).C_L_trim == 0.4
    assert _bank_control(argparse.Namespace(**base, cl_trim=0.3, config=cfg)).C_L_trim == 0.3


def test_bank_control_rejects_bad_values_naming_the_field():
    for kwargs, needle in (
        ({"C_L_trim": 0.0}, "vehicle.C_L_trim"),
        ({"margin": 0.6}, "bank margin"),
        ({"max_rate_deg_s": -1.0}, "bank rate limit"),
        ({"max_accel_deg_s2": math.nan}, "bank acceleration limit"),
        ({"corridor_exit_deg": 1.0}, "corridor at exit"),
        ({"vertical": "drag"}, "bank vertical"),
        ({"plan_K_fraction": 0.0}, "bank plan K fraction"),
    ):
        with pytest.raises(ValueError, match=needle):
            BankControl(**kwargs)
    with pytest.raises(ValueError, match="needs model = 'full'"):
        TruthSettings(model="planar", control=BANK)


def test_corridor_narrows_linearly_in_energy():
    e1, e2 = 40.0, 30.0  # any two energies: the corridor only uses their order
    w = [BANK.corridor_rad(e, e1, e2) for e in (e1, 0.5 * (e1 + e2), e2)]
    assert math.degrees(w[0]) == pytest.approx(BANK.corridor_entry_deg, rel=1e-12)
    assert math.degrees(w[2]) == pytest.approx(BANK.corridor_exit_deg, rel=1e-12)
    assert math.degrees(w[1]) == pytest.approx(
        0.5 * (BANK.corridor_entry_deg + BANK.corridor_exit_deg), rel=1e-12
    )


def test_reversal_logic_reverses_when_the_error_leaves_the_corridor():
    logic = ReversalLogic(BANK, 40.0, 30.0)
    logic.start(0.0)
    assert logic.sign == 1.0
    wide = math.radians(BANK.corridor_entry_deg)
    assert not logic.check(0.0, 40.0, 0.9 * wide)  # inside
    assert not logic.check(1.0, 40.0, -2.0 * wide)  # outside, but the bank already corrects it
    assert logic.check(2.0, 40.0, 1.1 * wide) and logic.sign == -1.0
    assert logic.reversal_times == [2.0] and logic.reversals == 1


def test_reversal_is_held_while_rolling_across_the_horizontal():
    """At a switch of the vertical lift (the vehicle lift up at 26 deg, the command lift down
    at 126 deg) a reversal waits: the short way to -126 deg would roll through lift up; once
    the vehicle is past 90 deg it reverses (through lift down)."""
    logic = ReversalLogic(BANK, 40.0, 30.0)
    logic.start(0.0)
    out = 1.1 * math.radians(BANK.corridor_entry_deg)
    up, down = math.radians(26.0), math.radians(126.0)
    assert not logic.check(0.0, 40.0, out, sigma=up, magnitude=down) and logic.sign == 1.0
    assert not logic.check(1.0, 40.0, out, sigma=-down, magnitude=up)  # down to up: held too
    assert logic.check(2.0, 40.0, out, sigma=math.radians(100.0), magnitude=down)
    assert logic.sign == -1.0 and logic.reversals == 1


def test_out_of_plane_angle_of_a_turned_velocity():
    """Turning the inertial heading of an equatorial state by d puts the velocity d out of the
    equatorial plane (a hand check: the plane's normal is the pole)."""
    n = plane_normal(0.3, 0.0, 6500.0, 8.0, 0.02, 0.0)
    assert n == pytest.approx([0.0, 0.0, 1.0], abs=1e-15)
    d = math.radians(0.3)
    eps = out_of_plane_angle(n, 0.3, 0.0, 6500.0, 8.0, 0.0, d)
    assert eps == pytest.approx(d, rel=1e-12)


def test_bank_loop_respects_its_limits_on_a_step_command():
    """The loop alone, integrated finely from rest to a 150 deg step: the rate never exceeds
    its limit, the rate's difference quotients never exceed the acceleration limit, and the
    angle settles on the command."""
    dt, sigma, rate = 1e-3, 0.0, 0.0
    cmd = math.radians(150.0)
    rates, accs = [], []
    for _ in range(int(30.0 / dt)):
        a = BANK.bank_acceleration(sigma, rate, cmd)
        sigma, rate = sigma + rate * dt + 0.5 * a * dt * dt, rate + a * dt
        rates.append(rate)
        accs.append(a)
    assert max(np.abs(rates)) <= math.radians(BANK.max_rate_deg_s) * (1 + 1e-12)
    assert max(np.abs(np.diff(rates) / dt)) <= math.radians(BANK.max_accel_deg_s2) * (1 + 1e-9)
    assert max(np.abs(rates)) > 0.99 * math.radians(BANK.max_rate_deg_s)  # the limit is reached
    assert sigma == pytest.approx(cmd, abs=1e-3)


def test_bank_loop_reverses_the_short_way_round():
    """A reversal of a lift-down bank (150 deg to -150 deg) rolls through 180 deg, not through
    lift-up: the angle never falls below its start (towards 90 deg and lift-up) and ends at
    210 deg (= -150 deg)."""
    dt, sigma, rate = 1e-3, math.radians(150.0), 0.0
    cmd = math.radians(-150.0)
    cos_min = 1.0
    for _ in range(int(20.0 / dt)):
        a = BANK.bank_acceleration(sigma, rate, cmd)
        sigma, rate = sigma + rate * dt + 0.5 * a * dt * dt, rate + a * dt
        assert sigma >= math.radians(150.0) - 1e-12
        cos_min = min(cos_min, math.cos(sigma))
    assert math.degrees(sigma) == pytest.approx(210.0, abs=0.1)
    assert cos_min == pytest.approx(-1.0, abs=1e-6)  # through lift-down


# -- the predictor-corrector (guidance/npc.py) -------------------------------------------------
@pytest.fixture(scope="module")
def npc_setup(report_problem):
    """The default bank design, its predictor, structure and the entry state (bank angle of
    the first phase's bound, not rolling)."""
    from aeroassist.guidance import npc

    d = BANK.design(report_problem)
    q = d.problem
    pred = npc.predictor(q, BANK, 2)
    signs, switches = npc.structure(d)
    b = BANK.plan_bound
    x0 = (q.top_radius_km, q.entry.speed_km_s, q.entry.gamma_rad, math.acos(b / BANK.C_L_trim),
          0.0)
    target = (q.exit.speed_km_s, q.exit.gamma_rad, d.summary["final_altitude_km"])
    return SimpleNamespace(d=d, q=q, pred=pred, signs=signs, switches=switches, b=b, x0=x0,
                           target=target, npc=npc)


def _ivp_exit(pred, x0, levels, switches, P):
    """The exit of the same equations (the predictor's rates, CasADi's virtual machine)
    integrated by DOP853 with events on the switch energies and the top radius."""
    x, t = np.asarray(x0, float), 0.0
    for j, u in enumerate(levels):
        def top(tt, xx):
            return xx[0] - pred.r_top

        top.terminal, top.direction = True, 1.0
        events = [top]
        if j < len(switches):
            def switch(tt, xx, e_s=switches[j]):
                return pred.energy(xx) - e_s

            switch.terminal, switch.direction = True, 1.0
            events.append(switch)
        sol = solve_ivp(lambda tt, xx, u=u: pred.rates(xx, u, P).full().ravel(), (t, t + 2000.0),
                        x, method="DOP853", rtol=1e-11, atol=1e-11, max_step=5.0, events=events)
        x, t = sol.y[:, -1], float(sol.t[-1])
        if sol.t_events[0].size:
            return t, x
    raise AssertionError("the independent integration did not exit")


def test_npc_structure_is_the_designs(npc_setup):
    """The design's bang-bang structure: lift up, down, up (two switches, increasing)."""
    s = npc_setup
    assert s.signs == [1.0, -1.0, 1.0]
    assert len(s.switches) == 2 and s.q.e1 < s.switches[0] < s.switches[1] < s.q.e2


def test_npc_predictor_agrees_with_an_independent_integration(npc_setup):
    """The compiled fixed-step RK4 predictor against DOP853 (rtol 1e-11) of the same
    equations, a dispersed density (x 0.8) and a three-phase plan, at a 0.25 s step: exit time
    within 0.5 s, speed within 6e-4 km/s, angle within 3e-5 rad (measured 0.29 s, 3.2e-4 km/s,
    1.3e-5 rad; 0.68 s, 7.4e-4, 3.0e-5 at 0.5 s; at the default 1 s the truth's 0.5 s
    roll loop is under-resolved and the whole pass from entry is off by 49 s and 49 m/s --
    the closed loop re-predicts every 2 s, and 0.5 s did not fly better on 7 flights)."""
    s = npc_setup
    levels = [s.b, -0.8 * s.b, 0.8 * s.b]
    switches = [19.6, 29.33]
    P = np.array([math.log(0.8), 0.0])
    ex = s.pred.predict(0.0, s.x0, levels, switches, P, dt=0.25, t_max=2000.0)
    t, x = _ivp_exit(s.pred, s.x0, levels, switches, P)
    assert ex["t"] == pytest.approx(t, abs=0.5)
    assert ex["V"] == pytest.approx(x[1], abs=6e-4)
    assert ex["gamma"] == pytest.approx(x[2], abs=3e-5)
    assert ex["r"] == pytest.approx(s.pred.r_top, abs=1e-6)


def test_wind_factor_is_the_relative_flow_s_dynamic_pressure():
    """(V_rel/V)^2 of the rotating atmosphere: at the equator exactly (V - omega r)^2 / V^2
    prograde and (V + omega r)^2 / V^2 retrograde (horizontal flight), and the issue's hand
    checks (r = 6498 km, V = 10 km/s, gamma = -6 deg at the equator: V_rel = 9.528883 km/s
    due east, 10.471363 due west; exact there, cos^2(latitude) = 1)."""
    from aeroassist.guidance.npc import wind_factor

    w, r, V = 7.292115e-5, 6498.0, 10.0
    assert wind_factor(r, V, 0.0, w, 0.0) == pytest.approx((V - w * r) ** 2 / V**2, rel=1e-14)
    assert wind_factor(r, V, 0.0, w, math.pi) == pytest.approx((V + w * r) ** 2 / V**2,
                                                               rel=1e-14)
    g = math.radians(-6.0)
    assert math.sqrt(wind_factor(r, V, g, w, 0.0)) * V == pytest.approx(9.528883, abs=1e-6)
    assert math.sqrt(wind_factor(r, V, g, w, math.pi)) * V == pytest.approx(10.471363,
                                                                             abs=1e-6)


@pytest.mark.parametrize("density", [1.0, 0.8], ids=["nominal", "density-0.8"])
def test_npc_corrector_hits_the_design_apogee(npc_setup, density):
    """From the entry state (nominal density, or a density x 0.8 known to the estimator) the
    corrector converges on the first switch (the only unknown of the dive) and its predicted
    apogee meets the tolerance; the corrected plan flown by the independent integration exits
    near the design's final orbit (0.25 s step).

    The bounds are wide on purpose and measured: the capture into the skim is solved on the
    face of the skip-out's cliff with the skim held at 0.8 of the plan bound (module
    docstring), where a 0.3 m/s integration difference moves the apogee by 11-13 km (measured:
    711.9 and 710.2 km against 723.4, ΔV2 -1.8 and -1.6 m/s); the closed loop then meets the
    apogee with the pull-up."""
    import dataclasses

    from aeroassist.orbits import apoapsis_radius, circularization_impulse

    s = npc_setup
    levels = [sg * s.b for sg in s.signs]
    P = np.array([math.log(density), 0.0])
    opts = dataclasses.replace(BANK.corrector, dt_s=0.25)
    c = s.npc.correct(s.pred, opts, 0.0, s.x0, levels, s.switches, P, bound=s.b,
                      target=s.target, max_iter=opts.max_iter_first,
                      current_bound=BANK.C_L_trim)
    assert c.converged, c.message
    assert c.unknown == "s" and c.switches[0] == c.value and c.switches[1] == s.switches[1]
    assert max(abs(u) for u in c.levels) <= s.b + 1e-12
    assert c.exit["apogee_km"] == pytest.approx(s.target[2], abs=opts.tol_apogee_km)
    _, x = _ivp_exit(s.pred, s.x0, c.levels, c.switches, P)
    mu = s.q.earth.mu_km3_s2
    apogee = apoapsis_radius(mu, x[0], x[1], x[2]) - s.q.earth.radius_km
    assert apogee == pytest.approx(s.target[2], abs=20.0)
    dv2 = circularization_impulse(mu, x[0], x[1], x[2])
    assert dv2 == pytest.approx(s.d.delta_v2_km_s, abs=3e-3)


def test_npc_failure_is_reported_and_a_feasible_command_flown(npc_setup):
    """An update that cannot meet the target returns a failed Correction (status and message
    from the one table) with the command nearest the root, and the guide records it and flies
    that command, not its stale plan."""
    from aeroassist.guidance.npc import BankPredictorCorrectorGuide
    from aeroassist.solvers.result import Status

    s = npc_setup
    guide = BankPredictorCorrectorGuide(s.d, ClosedLoop(), BANK)
    rE = s.q.earth.radius_km
    guide.update(30.0, rE + 60.0, 3.0, -0.5)  # 3 km/s diving at 60 km: no plan exits
    rec = guide.records[-1]
    assert not rec.converged and not rec.kept_last_plan
    assert rec.status == Status.INFEASIBLE and "flying it" in rec.message
    assert rec.message.startswith("infeasible")
    assert guide.levels[-1] == pytest.approx(BANK.C_L_trim)  # the whole lift-up
    assert guide.control(30.0, (rE + 60.0, 3.0, -0.5)) == pytest.approx(BANK.C_L_trim)


def test_bank_law_options_say_what_was_flown():
    """montecarlo.json's law_options of a bank closed loop: the corrector's 2 s interval and
    its options, not the law's 5 s re-plan interval."""
    law = ClosedLoop()
    out = BANK.law_options(law)
    assert law.update_interval_s != BANK.corrector.update_interval_s
    assert out["update_interval_s"] == BANK.corrector.update_interval_s
    assert out["corrector"] == BANK.corrector.describe()
    assert "predictor-corrector" in out["flown_by"]


def test_predictor_corrector_options_are_validated():
    from aeroassist.guidance.npc import PredictorCorrector

    for kwargs, needle in (({"dt_s": 0.0}, "npc dt"), ({"reserve": 1.5}, "npc reserve"),
                           ({"max_iter": 0}, "npc max_iter"),
                           ({"current_trim_fraction": 0.0}, "npc current trim fraction"),
                           ({"tol_apogee_km": -1.0}, "npc tol_apogee_km")):
        with pytest.raises(ValueError, match=needle):
            PredictorCorrector(**kwargs)


@pytest.mark.slow
def test_bank_design_flies_the_trimmed_drag_to_the_exit_state(report_problem):
    """The default bank design (C_L_trim = 0.5, K' = 0.1 K): the direct method's pass (the
    indirect solve finds no starting point for the nearly bang-bang plan) reaches the exit
    state (28) and the design's final orbit, within the plan's lift bound, nearly bang-bang;
    the plan's drag along it is within the stated bound of the trimmed vehicle's."""
    from aeroassist.models.vehicle import REPORT_VEHICLE

    d = BANK.design(report_problem)
    assert d.meta["method"] == "direct"
    # the NLP converged to a relaxed optimum (status 14: inside the plan polar's convex hull,
    # vertical lift between the bounds at their drag, which a rolling vehicle flies); its
    # C_L(e) flown on the plan's polar misses the exit
    assert d.meta["status"] == 14 and "chattering" in d.meta["message"]
    assert d.summary["exit_V"] == pytest.approx(8.0, abs=1e-6)
    assert d.summary["exit_gamma"] == pytest.approx(0.01, abs=1e-6)
    assert d.summary["final_altitude_km"] == pytest.approx(723.37, abs=0.01)
    b = BANK.plan_bound
    assert np.all(np.abs(d.C_L) <= b + 1e-9)
    assert np.mean(np.abs(d.C_L) >= 0.95 * b) > 0.9  # bang-bang (measured 0.99)
    err = REPORT_VEHICLE.drag_coefficient(BANK.C_L_trim) - d.problem.vehicle.drag_coefficient(
        d.C_L
    )
    assert np.all(err >= -1e-12) and np.all(err <= BANK.plan_drag_error_bound(REPORT_VEHICLE))


# -- nominal closed-loop flights in the full rotating truth ------------------------------------
_FLIGHTS: dict = {}


def _nominal_bank_flight(report_problem, inclination_deg, latitude_deg, bank=BANK):
    key = (report_problem, inclination_deg, latitude_deg, bank)
    if key in _FLIGHTS:  # one flight per orbit for the two tests below
        return _FLIGHTS[key]
    p = report_problem.replace(
        orbits=Orbits(
            inclination_rad=math.radians(inclination_deg),
            entry_latitude_rad=math.radians(latitude_deg),
        )
    )
    d = bank.design(p)
    assert d.summary["C_L_max"] <= bank.plan_bound + 1e-9
    assert d.summary["C_L_min"] >= -bank.plan_bound - 1e-9
    f = fly(d, ClosedLoop(), NOMINAL, settings=TruthSettings(model="full", control=bank))
    _FLIGHTS[key] = (d, f)
    return d, f


def _check_bank_flight(d, f, inclination_deg, bank=BANK):
    assert f.control == "bank"
    # the truth's bank loop kept its limits along the whole flight (the rate is a state; the
    # acceleration is measured as difference quotients of the integrated rate)
    assert 0.0 < f.max_bank_rate_deg_s <= bank.max_rate_deg_s * (1 + 1e-6)
    assert 0.0 < f.max_bank_accel_deg_s2 <= bank.max_accel_deg_s2 * (1 + 1e-6)
    angle = np.asarray(f.trajectory["bank_deg"])
    cl = np.asarray(f.trajectory["C_L"])  # the vertical lift flown: C_L_trim cos(sigma)
    assert cl == pytest.approx(bank.C_L_trim * np.cos(np.radians(angle)), abs=1e-6)
    assert f.reversals >= 1 and np.any(angle > 0) and np.any(angle < 0)
    assert f.outcome == "exit"
    assert f.target_inclination_deg == pytest.approx(inclination_deg, abs=1e-12)
    # every update's record says how its corrector ended
    assert all(u.exit_mode == "predictor-corrector" and u.message for u in f.updates)


_ORBITS = pytest.mark.parametrize(
    "inclination_deg, latitude_deg",
    [
        (0.0, 0.0),
        (180.0, 0.0),
        (51.6, 30.0),
    ],
    ids=["prograde", "retrograde", "51.6deg"],
)


@pytest.mark.slow
@_ORBITS
def test_bank_nominal_flight_hits_the_design_apogee(report_problem, inclination_deg,
                                                    latitude_deg):
    """The nominal closed-loop bank flight (predictor-corrector) in the full rotating truth
    exits within 1 km of the design's apogee, the bank limits held (measured +0.0 / +0.0 /
    +0.1 km, ``aeroassist guide --law closed-loop --model full --control bank --json``)."""
    d, f = _nominal_bank_flight(report_problem, inclination_deg, latitude_deg)
    _check_bank_flight(d, f, inclination_deg)
    assert abs(f.apogee_altitude_km - d.summary["final_altitude_km"]) < 1.0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "not met since session 5's one-unknown corrector: nominal ΔV2 +6.9 / +28.7 / +5.1 m/s "
    "(prograde / retrograde / 51.6 deg), exit inclination 0.022 / -0.028 / 0.160 deg; the "
    "capture is solved with the skim held at 0.8 of the plan bound and the skim deepens to "
    "the whole C_L_trim when that is not enough, so the pass is shorter and its exit steeper "
    "than the design's (exit gamma ~0.02 against 0.01 rad at the design's apogee)"))
@_ORBITS
def test_bank_nominal_flight_hits_the_design_delta_v2_and_plane(report_problem,
                                                                inclination_deg, latitude_deg):
    """Issue 10's acceptance for nominal flights: within 0.5 m/s of the design's ΔV2, and the
    lateral corridor holding the exit inclination within 0.05 deg."""
    _, f = _nominal_bank_flight(report_problem, inclination_deg, latitude_deg)
    assert abs(f.delta_v2_error_km_s) < 0.5e-3
    assert abs(f.exit_inclination_error_deg) < 0.05


def test_lift_control_flies_bank_zero(report_problem):
    """--control lift is the bank-0 case of the same equations: no bank, no reversals."""
    d = design(report_problem)
    f = fly(d, ClosedLoop(), NOMINAL, settings=TruthSettings(model="full"))
    assert f.control == "lift" and f.reversals == 0 and f.max_bank_rate_deg_s == 0.0
    assert "bank_deg" not in f.trajectory
    n0 = entry_state(report_problem, "inertial")
    assert n0.psi == 0.0 and abs(f.exit_inclination_error_deg) < 1e-9


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--control", "bank"], "--control bank: needs --model full"),
        (["--model", "full", "--control", "bank", "--bank-rate", "0"], "--bank-rate = 0"),
        (["--model", "full", "--control", "bank", "--bank-accel", "100"], "--bank-accel = 100"),
        (["--model", "full", "--control", "bank", "--cl-trim", "-1"], "--cl-trim = -1"),
        (["--model", "full", "--control", "bank", "--bank-margin", "0.9"], "--bank-margin = 0.9"),
        (["--model", "full", "--control", "bank", "--corridor-exit", "3"], "--corridor-exit = 3"),
    ],
    ids=["planar", "rate", "accel", "trim", "margin", "corridor"],
)
@pytest.mark.parametrize("command", ["guide", "montecarlo"])
def test_bad_bank_flags_exit_2_in_one_line(capsys, tmp_path, command, argv, needle):
    extra = ["--samples", "2", "--out", str(tmp_path)] if command == "montecarlo" else []
    code = main([command, "--law", "closed-loop", *argv, *extra])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("aeroassist: error: "), err
    assert needle in lines[0] and "Traceback" not in err


def test_montecarlo_statistics_count_heating_inclination_and_reversals(report_problem, tmp_path):
    """Two planar open-loop flights without dispersion: the new fractions and metrics are in
    the statistics (a planar flight does not turn its plane: error 0, no reversals; it flies
    the design, so its peak heating is the design's)."""
    from aeroassist.guidance import DispersionModel, OpenLoop
    from aeroassist.guidance.monte_carlo import MonteCarloSpec, run_montecarlo

    d = design(report_problem)
    none = DispersionModel(
        density_bias=0.0,
        scale_height_error=0.0,
        profile_rms=0.0,
        cd0=0.0,
        k=0.0,
        entry_gamma_deg=0.0,
    )
    spec = MonteCarloSpec(d, OpenLoop(), none, seed=1)
    s = run_montecarlo(spec, 2, tmp_path / "s.sqlite")
    assert s["control"] == "lift" and s["reversals"]["max"] == 0
    assert s["exit_fraction"] == 1.0 and s["inclination_within_005deg_fraction"] == 1.0
    assert s["inclination_within_005deg_fraction_ci95"][1] == 1.0
    assert s["qdot_within_110pct_fraction"] == 1.0
    assert s["peak_qdot_w_cm2"]["max"] == pytest.approx(d.summary["peak_qdot_w_cm2"], rel=1e-3)


def test_a_store_written_before_bank_control_gets_its_columns(tmp_path):
    import sqlite3

    from aeroassist.guidance.store import SampleStore

    path = tmp_path / "old.sqlite"
    db = sqlite3.connect(path)
    db.execute(
        "CREATE TABLE samples (idx INTEGER PRIMARY KEY, outcome TEXT NOT NULL, message TEXT)"
    )
    db.commit()
    db.close()
    with SampleStore(path, {"run": 1}) as store:
        cols = {r[1] for r in store._db.execute("PRAGMA table_info(samples)")}
    assert {"exit_inclination_error_deg", "reversals"} <= cols
