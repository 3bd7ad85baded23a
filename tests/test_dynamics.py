"""Equations of motion: energy domain vs time domain, full vs planar, and the printed equations.

The model is written once (``aeroassist.dynamics``); the report's printed equations appear only
here, typed from the report (000_3110384ce7d8b787.txt) with the corrections of ERRATA.md.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aeroassist import TransferProblem
from aeroassist.dynamics import (
    ConstantLift,
    EnergySchedule,
    aerodynamics,
    energy_model,
    full_rates,
    integrate_energy,
    planar_rates,
    simulate,
)

P = TransferProblem.report_case(c2=1.0)
MU = P.earth.mu_km3_s2
E1, E2 = P.e1, P.e2


def _linear(e):
    """C_L falling linearly from 1 at entry to -0.5 at e2 (the report's trend, Figs. 2-5)."""
    return 1.0 + (-0.5 - 1.0) * (e - E1) / (E2 - E1)


def _smooth_step(e):
    """A tanh step from C_L = 1 to C_L = -0.5 around the middle of the energy range."""
    return 0.25 - 0.75 * np.tanh((e - 0.5 * (E1 + E2)) / 1.5)


SCHEDULES = {"constant": ConstantLift(0.5), "linear": _linear, "smooth step": _smooth_step}


# -- energy domain vs time domain -------------------------------------------------------------
@pytest.mark.parametrize("name", list(SCHEDULES))
def test_energy_and_time_domain_agree(name):
    """(20)-(21) in e and (7)-(9) in t from the same entry state: same V, gamma at the same e.

    The time pass is sampled by its integrator; the energy domain is integrated to the energies of
    those samples.  V is compared point by point, relative to V; gamma (which crosses zero) relative
    to its largest magnitude along the pass; the time from (31) relative to the flight time.
    """
    sched = SCHEDULES[name]
    tr = simulate(P, sched)
    assert tr.status == "exit"
    assert np.all(np.diff(tr.e) > 0.0), "energy must increase strictly along the pass"
    assert tr.e[0] == pytest.approx(E1, rel=1e-14)
    en = integrate_energy(P, sched, e_span=(tr.e[0], tr.e[-1]), e_eval=tr.e)
    assert en.e.shape == tr.e.shape
    assert np.max(np.abs(en.V - tr.V) / tr.V) <= 1e-7
    assert np.max(np.abs(en.gamma - tr.gamma)) <= 1e-7 * np.max(np.abs(tr.gamma))
    assert np.max(np.abs(en.t - tr.t)) <= 1e-7 * tr.flight_time_s
    # the controls are the same function of energy
    np.testing.assert_allclose(en.C_L, tr.C_L, rtol=1e-12, atol=1e-12)


@settings(max_examples=15)
@given(C_L=st.floats(0.0, 2.0))
def test_energy_strictly_increases_along_every_time_pass(C_L):
    """de/dt = V D/m > 0 (eq. 18): e is a valid independent variable (section 2)."""
    tr = simulate(P, C_L)
    assert tr.status in ("exit", "impact")
    assert np.all(np.diff(tr.e) > 0.0)


def test_energy_rate_is_the_drag_power():
    """Eq. (17) (corrected in ERRATA.md): d(E/m)/dt = -V D/m, so de/dt = V D/m (eq. 18)."""
    r, V, g, C = (ca.SX.sym(n) for n in "rVgC")
    rdot, Vdot, _ = planar_rates(P, r, V, g, C)
    edot = -MU / r**2 * rdot - V * Vdot  # d/dt (mu/r - V^2/2)
    f = ca.Function("f", [r, V, g, C], [edot, V * aerodynamics(P, r, V, C)["D_m"]])
    rng = np.random.default_rng(0)
    for _ in range(50):
        x = (6371 + rng.uniform(40, 127), rng.uniform(6, 11), rng.uniform(-0.3, 0.3),
             rng.uniform(-1, 2))
        a, b = (float(v) for v in f(*x))
        assert a == pytest.approx(b, rel=1e-12)
        assert a > 0.0


# -- the energy model is the report's (20), (21), (26), (31), (32) ----------------------------
def _report_energy_rates(problem, e, V, gamma, C_L):
    """Eqs. (20), (21) as printed, with rho from (24) and (26)."""
    mu = problem.earth.mu_km3_s2
    atm, veh = problem.atmosphere, problem.vehicle
    h = 2.0 * mu / (V**2 + 2.0 * e) - problem.earth.radius_km  # (26)
    rho = atm.rho0_kg_km3 * np.exp(-h / atm.scale_height_km)  # (24)
    S = veh.S_bar_km2_kg
    C_D = veh.C_D0 + veh.K * C_L**2  # (11)
    dV = -1.0 / V - (V**2 + 2 * e) ** 2 * np.sin(gamma) / (2 * mu * rho * S * V**3 * C_D)  # (20)
    dg = (C_L / C_D) / V**2 + (V**4 - 4 * e**2) * np.cos(gamma) / (
        2 * mu * rho * S * V**4 * C_D)  # (21)
    dt_de = 1.0 / (V * 0.5 * C_D * rho * S * V**2)  # (31) with (14)
    c1, c2 = problem.cost.c1bar, problem.cost.c2bar
    cost = c1 * V**3 / C_D + c2 / V  # (32)
    return h, dV, dg, dt_de, cost


def _random_states(n, seed):
    rng = np.random.default_rng(seed)
    V = rng.uniform(7.5, 10.5, n)
    h = rng.uniform(50.0, 127.0, n)
    e = MU / (6371.0 + h) - 0.5 * V**2
    return e, V, rng.uniform(-0.2, 0.2, n), rng.uniform(-1.0, 2.5, n)


@pytest.mark.parametrize("problem", [P, TransferProblem.report_case(c2=0.6, c1=0.01)],
                         ids=["c2=1", "c2=0.6,c1=0.01"])
def test_derived_energy_rates_equal_the_printed_20_21(problem):
    m = energy_model(problem)
    e, V, g, C = _random_states(200, 1)
    h, dV, dg, dt_de, cost = _report_energy_rates(problem, e, V, g, C)
    rates = np.asarray(m.f(e[None, :], np.vstack([V, g]), C[None, :]))
    np.testing.assert_allclose(rates[0], dV, rtol=1e-11)
    np.testing.assert_allclose(rates[1], dg, rtol=1e-10, atol=1e-14)
    pq = m.path_quantities(e, V, g, C)
    np.testing.assert_allclose(pq["altitude_km"], h, rtol=1e-12)
    np.testing.assert_allclose(pq["dt_de"], dt_de, rtol=1e-12)
    # The running cost from (30) through (33), c1bar = 2 A^2 c1 / S_bar, is the printed (32).
    L = np.asarray(m.L(e[None, :], np.vstack([V, g]), C[None, :])).ravel()
    np.testing.assert_allclose(L, cost, rtol=1e-12)


# -- full (1)-(6) vs planar (7)-(9) ------------------------------------------------------------
@pytest.mark.parametrize("C_L", [0.5, 1.5, 0.0])
def test_full_equations_reduce_to_the_planar_ones(C_L):
    """(1)-(6) with omega = 0, zero bank, latitude and heading give the planar (7)-(9) pass."""
    a = simulate(P, C_L, dense=True)
    b = simulate(P, C_L, model="full", omega=0.0, bank=0.0, dense=True)
    assert a.status == b.status
    assert b.flight_time_s == pytest.approx(a.flight_time_s, rel=1e-9)
    ts = np.linspace(0.0, min(a.t[-1], b.t[-1]), 501)
    ya, yb = a.extra["sol"](ts), b.extra["sol"](ts)
    for i_planar, i_full in ((0, 2), (1, 3), (2, 4)):  # r, V, gamma
        err = np.max(np.abs(yb[i_full] - ya[i_planar]))
        assert err <= 1e-9 * np.max(np.abs(ya[i_planar]))
    assert np.max(np.abs(yb[1])) == 0.0 and np.max(np.abs(yb[5])) == 0.0  # phi, psi stay 0
    for attr in ("V", "gamma", "altitude_km"):
        end_a, end_b = getattr(a, attr)[-1], getattr(b, attr)[-1]
        assert abs(end_b - end_a) <= 1e-9 * max(abs(end_a), 1.0)


def _newton_residual():
    """J(s) s' - (v, a): the full equations against Newton's law in the rotating Earth frame.

    ``s = (theta, phi, r, V, gamma, psi)`` maps to the Earth-fixed position and velocity X(s);
    along a solution dX/dt = J(s) s' must equal (v, gravity + lift + drag - 2 w x v - w x (w x R)).
    Heading psi is measured from east towards north (eqs. 1-2); the lift with zero bank lies in
    the vertical plane, and positive bank tilts it to the left (north for an eastward flight).
    """
    s = ca.SX.sym("s", 6)
    C_L, bank, w = ca.SX.sym("C_L"), ca.SX.sym("bank"), ca.SX.sym("w")
    th, ph, r, V, g, psi = (s[i] for i in range(6))
    up = ca.vertcat(ca.cos(ph) * ca.cos(th), ca.cos(ph) * ca.sin(th), ca.sin(ph))
    east = ca.vertcat(-ca.sin(th), ca.cos(th), 0)
    north = ca.vertcat(-ca.sin(ph) * ca.cos(th), -ca.sin(ph) * ca.sin(th), ca.cos(ph))
    ahead = ca.cos(psi) * east + ca.sin(psi) * north
    left = -ca.sin(psi) * east + ca.cos(psi) * north
    v_hat = ca.sin(g) * up + ca.cos(g) * ahead
    lift_hat = ca.cos(g) * up - ca.sin(g) * ahead
    R, v = r * up, V * v_hat
    aero = aerodynamics(P, r, V, C_L)
    W = ca.vertcat(0, 0, w)
    acc = (-MU / r**2 * up - aero["D_m"] * v_hat
           + aero["L_m"] * (ca.cos(bank) * lift_hat + ca.sin(bank) * left)
           - 2 * ca.cross(W, v) - ca.cross(W, ca.cross(W, R)))
    J = ca.jacobian(ca.vertcat(R, v), s)
    rhs = ca.SX.sym("rhs", 6)
    return ca.Function("res", [s, C_L, bank, w, rhs],
                       [J @ rhs - ca.vertcat(v, acc), ca.norm_inf(ca.vertcat(v, acc))])


def _printed_5_6(s, C_L, bank, w, corrected):
    """gamma-dot (5) and psi-dot (6): as printed, or as corrected in ERRATA.md."""
    _, ph, r, V, g, psi = s
    a = aerodynamics(P, r, V, C_L)
    L = float(a["L_m"])
    gr = MU / r**2
    cg, sg, cp, sp, cs, ss = (np.cos(g), np.sin(g), np.cos(ph), np.sin(ph), np.cos(psi),
                              np.sin(psi))
    if corrected:
        dg = (L * np.cos(bank) / V + (V / r - gr / V) * cg + 2 * w * cp * cs
              + (w**2 * r / V) * cp * (cg * cp + sg * sp * ss))
        dpsi = (L * np.sin(bank) / (V * cg) - (V / r) * cg * cs * np.tan(ph)
                + 2 * w * (np.tan(g) * cp * ss - sp) - (w**2 * r / (V * cg)) * sp * cp * cs)
    else:  # as printed: V/r without cos(gamma), "... + sin(g) sin(phi) cos(psi)", cos(phi) tan(phi)
        dg = (L * np.cos(bank) / V + V / r - gr * cg / V + 2 * w * cp * cs
              + (w**2 * r / V) * cp * (cg * cp + sg * sp * cs))
        dpsi = (L * np.sin(bank) / (V * cg) - (V / r) * cg * cp * np.tan(ph)
                + 2 * w * (np.tan(g) * cp * ss - sp) - (w**2 * r / (V * cg)) * sp * cp * cs)
    return dg, dpsi


def _random_full_states(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        s = np.array([rng.uniform(-3, 3), rng.uniform(-1.2, 1.2), 6371 + rng.uniform(30, 127),
                      rng.uniform(3, 11), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3)])
        # a fast rotation makes every rotation term count
        yield s, rng.uniform(-1, 2), rng.uniform(-1, 1), 7.2921159e-5 * rng.uniform(1, 100)


def test_full_equations_are_newtons_law_in_the_rotating_frame():
    """The corrected (1)-(6) of ERRATA.md are exact: the residual is round-off."""
    res = _newton_residual()
    x6, C, b, w = ca.SX.sym("x", 6), ca.SX.sym("C"), ca.SX.sym("b"), ca.SX.sym("w")
    rates = ca.Function("rates", [x6, C, b, w], [ca.vertcat(*full_rates(P, x6, C, b, w))])
    for s, C_L, bank, w_ in _random_full_states(40, 2):
        r, scale = res(s, C_L, bank, w_, rates(s, C_L, bank, w_))
        assert np.max(np.abs(np.asarray(r))) <= 1e-13 * float(scale)


def test_full_rates_are_the_corrected_5_6_and_not_the_printed_ones():
    """ERRATA.md (5): (V/r - g/V) cos(gamma) and cos(g) cos(phi) + sin(g) sin(phi) sin(psi);
    (6): -(V/r) cos(gamma) cos(psi) tan(phi).  The printed forms violate Newton's law."""
    res = _newton_residual()
    x6, C, b, w = ca.SX.sym("x", 6), ca.SX.sym("C"), ca.SX.sym("b"), ca.SX.sym("w")
    rates = ca.Function("rates", [x6, C, b, w], [ca.vertcat(*full_rates(P, x6, C, b, w))])
    worst_printed = 0.0
    for s, C_L, bank, w_ in _random_full_states(40, 3):
        ours = np.asarray(rates(s, C_L, bank, w_)).ravel()
        dg, dpsi = _printed_5_6(s, C_L, bank, w_, corrected=True)
        assert ours[4] == pytest.approx(dg, rel=1e-12, abs=1e-15)
        assert ours[5] == pytest.approx(dpsi, rel=1e-12, abs=1e-15)
        printed = ours.copy()
        printed[4], printed[5] = _printed_5_6(s, C_L, bank, w_, corrected=False)
        r, scale = res(s, C_L, bank, w_, printed)
        worst_printed = max(worst_printed, np.max(np.abs(np.asarray(r))) / float(scale))
    assert worst_printed > 1e-6


# -- integration details ------------------------------------------------------------------------
def test_simulate_statuses_and_path_quantities():
    out = simulate(P, 0.5)
    assert out.status == "exit"
    assert out.altitude_km[-1] == pytest.approx(127.0, abs=1e-9)
    assert out.altitude_km.min() < 127.0
    assert np.all(out.qdot_w_cm2 > 0.0)
    # Qdot = A rho^0.5 V^3 (eq. 29) along the pass
    rho = P.atmosphere.density(out.altitude_km)
    np.testing.assert_allclose(out.qdot_w_cm2, 3.08e-4 * np.sqrt(rho) * out.V**3, rtol=1e-12)
    s = out.summary()
    assert s["status"] == "exit" and s["peak_qdot_w_cm2"] == pytest.approx(out.qdot_w_cm2.max())
    assert simulate(P, 0.0).status == "impact"  # no lift: the -6 deg entry dives to the surface
    assert simulate(P, 0.5, t_max=10.0).status == "timeout"


def test_simulate_rejects_bad_requests():
    with pytest.raises(ValueError, match="exactly one"):
        simulate(P)
    with pytest.raises(ValueError, match="exactly one"):
        simulate(P, 0.5, control=lambda t, x: 0.5)
    with pytest.raises(ValueError, match="model"):
        simulate(P, 0.5, model="spherical")


def test_energy_schedule():
    s = EnergySchedule([0.0, 1.0, 2.0], [1.0, 0.0, -1.0], kind="linear")
    assert s(0.5) == pytest.approx(0.5)
    assert s(-5.0) == 1.0 and s(5.0) == -1.0  # end values held outside
    c = EnergySchedule(np.linspace(0, 1, 11), np.linspace(0, 1, 11) ** 2)
    assert float(c(0.55)) == pytest.approx(0.55**2, rel=1e-12)  # the cubic spline is exact here
    with pytest.raises(ValueError, match="increasing"):
        EnergySchedule([0.0, 0.0, 1.0], [1.0, 2.0, 3.0])
