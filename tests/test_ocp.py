"""Necessary conditions: co-states by AD against finite differences and against the corrected
printed equations, the Hamiltonian's decomposition (36)-(39), and the control law (46)/(48).

The report's printed (37)-(41) appear only here, typed from the report with the corrections of
ERRATA.md (h2 = p_gamma/V^2; the (2/V^3)(C_L/C_D) term of (40) stands alone; (V^4 - 4e^2) in (41)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from aeroassist import TransferProblem
from aeroassist.ocp import ocp_model, optimal_lift
from aeroassist.ocp.control_law import hamiltonian_control_part

P = TransferProblem.report_case(c2=1.0)
M = ocp_model(P)
MU = P.earth.mu_km3_s2
RE = P.earth.radius_km
RHO0 = P.atmosphere.rho0_kg_km3
BETA = P.atmosphere.scale_height_km
SB = P.vehicle.S_bar_km2_kg
CD0, K = P.vehicle.C_D0, P.vehicle.K
C1, C2 = P.cost.c1bar, P.cost.c2bar


def _random_point(rng):
    """A state inside the atmosphere (altitude 80-125 km), co-states and a control."""
    e = rng.uniform(P.e1, P.e2)
    h = rng.uniform(80.0, 125.0)
    V = math.sqrt(2.0 * MU / (RE + h) - 2.0 * e)
    gamma = rng.uniform(-0.12, 0.05)
    p = rng.normal(0.0, 300.0, 2)
    C_L = rng.uniform(-2.5, 2.5)
    return e, np.array([V, gamma]), p, C_L


def _rho(e, V):
    h = 2.0 * MU / (V * V + 2.0 * e) - RE  # eq. (26)
    return RHO0 * math.exp(-h / BETA)


def _printed_costates(e, V, g, pV, pg, C_L):
    """Eqs. (40)-(41) in the compact corrected form of ERRATA.md."""
    rho = _rho(e, V)
    CD = CD0 + K * C_L**2
    s, c = math.sin(g), math.cos(g)
    dpV = (-3.0 * C1 * V**2 / CD + C2 / V**2
           + pV * (-1.0 / V**2
                   + (V**2 + 2 * e) * (V**2 - 6 * e) * s / (2 * MU * rho * SB * V**4 * CD)
                   - 2 * s / (BETA * rho * SB * V**2 * CD))
           + pg * (2 * C_L / (V**3 * CD) - 8 * e**2 * c / (MU * rho * SB * V**5 * CD)
                   + 2 * (V**2 - 2 * e) * c / ((V**2 + 2 * e) * BETA * rho * SB * V**3 * CD)))
    dpg = ((V**2 + 2 * e) ** 2 * c / (2 * MU * rho * SB * V**3 * CD) * pV
           + (V**4 - 4 * e**2) * s / (2 * MU * rho * SB * V**4 * CD) * pg)
    return np.array([dpV, dpg])


def test_costates_by_ad_equal_central_differences_of_H():
    """p' = -dH/dx (35) by AD equals central finite differences of H to <= 1e-6 relative.

    V moves the altitude by dh/dV = -4 mu V/(V^2 + 2e)^2 ~ -900 km per km/s (eq. 26), so the
    V step is small (1e-7 V, ~1 m of altitude) to keep the truncation error below 1e-8.
    """
    rng = np.random.default_rng(20261213)
    worst = 0.0
    for _ in range(200):
        e, x, p, C_L = _random_point(rng)
        ad = np.asarray(M.costate_fixed(e, x, p, C_L)).ravel()
        fd = np.empty(2)
        for j, h in enumerate((1e-7 * x[0], 1e-6)):
            xp, xm = x.copy(), x.copy()
            xp[j] += h
            xm[j] -= h
            fd[j] = -(float(M.H_fixed(e, xp, p, C_L)) - float(M.H_fixed(e, xm, p, C_L))) / (2 * h)
        scale = np.maximum(np.abs(ad), 1e-12 + 1e-9 * np.max(np.abs(ad)))
        worst = max(worst, float(np.max(np.abs(ad - fd) / scale)))
    assert worst <= 1e-6, f"worst relative AD-FD difference {worst:.3g}"


def test_costates_by_ad_equal_the_corrected_printed_equations():
    """AD co-states equal (40)-(41) as corrected in ERRATA.md (and not as printed)."""
    rng = np.random.default_rng(7)
    for _ in range(100):
        e, x, p, C_L = _random_point(rng)
        ad = np.asarray(M.costate_fixed(e, x, p, C_L)).ravel()
        ref = _printed_costates(e, x[0], x[1], p[0], p[1], C_L)
        np.testing.assert_allclose(ad, ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(ref)))


def test_printed_41_with_plus_sign_is_wrong():
    """The printed (41) has (V^4 + 4e^2) sin(gamma): it differs from the model's co-state."""
    e, V, g, pV, pg, C_L = 20.0, 9.1, -0.05, 100.0, 200.0, 1.0
    z_rate = np.asarray(M.costate_fixed(e, [V, g], [pV, pg], C_L)).ravel()
    rho = _rho(e, V)
    CD = CD0 + K * C_L**2
    printed = ((V**2 + 2 * e) ** 2 * math.cos(g) / (2 * MU * rho * SB * V**3 * CD) * pV
               + (V**4 + 4 * e**2) * math.sin(g) / (2 * MU * rho * SB * V**4 * CD) * pg)
    assert abs(printed - z_rate[1]) > 1e-3 * abs(z_rate[1])


def test_hamiltonian_decomposition_matches_37_to_39():
    """h1 (37), h2 = p_gamma/V^2 (38 corrected), h3 = (c2bar - p_V)/V (39), and H = (36)."""
    rng = np.random.default_rng(11)
    for _ in range(50):
        e, x, p, C_L = _random_point(rng)
        V, g = x
        h1, h2, h3 = np.asarray(M.h123(e, np.concatenate([x, p]))).ravel()
        rho = _rho(e, V)
        ref_h1 = (C1 * V**3 - p[0] * math.sin(g) * (V**2 + 2 * e) ** 2 / (2 * MU * rho * SB * V**3)
                  + p[1] * math.cos(g) * (V**4 - 4 * e**2) / (2 * MU * rho * SB * V**4))
        assert h1 == pytest.approx(ref_h1, rel=1e-10, abs=1e-12 * abs(ref_h1) + 1e-12)
        assert h2 == pytest.approx(p[1] / V**2, rel=1e-10)
        assert h3 == pytest.approx((C2 - p[0]) / V, rel=1e-10)
        CD = CD0 + K * C_L**2
        H = float(M.H_fixed(e, x, p, C_L))
        assert H == pytest.approx(h1 / CD + h2 * C_L / CD + h3, rel=1e-9, abs=1e-9)


# -- the control law ----------------------------------------------------------------------------
# Coefficients from 1e-250 to 1e3 in magnitude, and exact zeros (below ~1e-300 the floating-point
# format itself loses digits; tiny h2 down to 1e-300 is tested separately).
finite_h = st.one_of(
    st.just(0.0),
    st.floats(1e-250, 1e3).flatmap(lambda m: st.sampled_from([m, -m])),
)


def _grid_min(h1, h2, lo, hi, n=200001):
    c = np.linspace(lo, hi, n)
    f = hamiltonian_control_part(c, h1, h2, CD0, K)
    i = int(np.argmin(f))
    return c[i], f[i]


@given(h1=finite_h, h2=finite_h, bounds=st.sampled_from([(-1.0, 1.0), (-0.5, 1.5), (-0.5, 2.0),
                                                          (-3.0, 0.2), (0.1, 2.5)]))
def test_bounded_law_is_the_brute_force_minimiser(h1, h2, bounds):
    """On [a, b] the law's C_L minimises H over a fine grid of the admissible set."""
    C = float(optimal_lift(h1, h2, CD0, K, bounds))
    assert bounds[0] <= C <= bounds[1]
    c_grid, f_grid = _grid_min(h1, h2, *bounds)
    f_law = float(hamiltonian_control_part(C, h1, h2, CD0, K))
    scale = abs(h1) + abs(h2) + 1e-300
    # no admissible grid point does better than the law (up to rounding) ...
    assert f_law <= f_grid + 1e-12 * scale
    # ... and where the grid's minimum is clearly unique, the law found that point
    f_at_bounds = hamiltonian_control_part(np.array(bounds), h1, h2, CD0, K)
    if np.min(np.abs(f_at_bounds - f_grid)) > 1e-6 * scale and abs(f_grid) > 1e-6 * scale:
        assert C == pytest.approx(c_grid, abs=1e-3)


@given(h1=finite_h, h2=finite_h.filter(lambda v: abs(v) > 1e-6))
def test_unbounded_law_is_the_global_minimiser(h1, h2):
    """Over the real line, eq. (46) is the global minimiser for either sign of h2 (ERRATA)."""
    C = float(optimal_lift(h1, h2, CD0, K))
    f_law = float(hamiltonian_control_part(C, h1, h2, CD0, K))
    # stationary: dH/dC_L = 0 (eq. 47), and h2 C <= 0 (eq. 45)
    assert K * h2 * C * C + 2 * K * h1 * C - h2 * CD0 == pytest.approx(
        0.0, abs=1e-9 * (abs(K * h2 * C * C) + abs(2 * K * h1 * C) + abs(h2 * CD0)))
    assert h2 * C <= 0.0
    # global: no point of a wide grid (and infinity, where f -> 0) does better
    span = max(10.0, 3.0 * abs(C))
    _, f_grid = _grid_min(h1, h2, -span, span)
    assert f_law <= min(f_grid, 0.0) + 1e-12 * (abs(h1) + abs(h2))


def test_errata_example_bounded_law_picks_the_far_bound():
    """ERRATA.md: h1 = 1, h2 = 0.1 on [-0.5, 2]: (46) gives -20, clipping gives -0.5 with
    H - h3 = 2.375, but C_L = 2 gives 0.212 -- the law must return 2."""
    assert float(optimal_lift(1.0, 0.1, CD0, K)) == pytest.approx(-20.0, rel=1e-2)
    C = float(optimal_lift(1.0, 0.1, CD0, K, (-0.5, 2.0)))
    assert C == 2.0
    assert hamiltonian_control_part(-0.5, 1.0, 0.1, CD0, K) == pytest.approx(2.375, rel=1e-3)
    assert hamiltonian_control_part(2.0, 1.0, 0.1, CD0, K) == pytest.approx(0.212, abs=1e-3)


def test_law_at_h2_zero_and_tiny_h2():
    """h2 = 0: C_L = 0 for h1 < 0; for h1 > 0 the bound of larger |C_L|; tiny h2 stays finite."""
    assert float(optimal_lift(-1.0, 0.0, CD0, K)) == 0.0
    assert float(optimal_lift(1.0, 0.0, CD0, K, (-0.5, 2.0))) == 2.0
    assert float(optimal_lift(1.0, 0.0, CD0, K, (-2.0, 0.5))) == -2.0
    for h2 in (1e-300, -1e-300, 1e-200, 5e-324):
        c = float(optimal_lift(-1.0, h2, CD0, K))
        assert math.isfinite(c) and abs(c) < 1e-100
        cb = float(optimal_lift(1.0, h2, CD0, K, (-1.0, 1.0)))
        assert cb in (-1.0, 1.0)
    # unbounded with h1 > 0 and h2 -> 0: no finite minimiser; huge but finite, the sign of h2's
    assert float(optimal_lift(1.0, 1e-12, CD0, K)) < -1e11
    assert float(optimal_lift(1.0, -1e-12, CD0, K)) > 1e11


def test_law_symbolic_and_numeric_agree():
    """The law is written once: its CasADi evaluation equals its numpy evaluation."""
    import casadi as ca

    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    for bounds in (None, (-1.0, 1.0), (-0.5, 1.5)):
        f = ca.Function("f", [a, b], [optimal_lift(a, b, CD0, K, bounds)])
        rng = np.random.default_rng(3)
        h = rng.normal(0, 5, (2, 500))
        num = optimal_lift(h[0], h[1], CD0, K, bounds)
        sym = np.asarray(f(h[0][None, :], h[1][None, :])).ravel()
        np.testing.assert_allclose(sym, num, rtol=1e-14, atol=0)


def test_bad_bounds_are_rejected():
    with pytest.raises(ValueError, match="C_L_min < C_L_max"):
        optimal_lift(1.0, 1.0, CD0, K, (1.0, -1.0))
