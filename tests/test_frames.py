"""Inertial <-> Earth-relative conversions (frames.py)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aeroassist.frames import (
    great_circle,
    inclination,
    inertial_rvg,
    plane_heading,
    to_inertial,
    to_relative,
)

OMEGA = 7.292115e-5
DEG = math.pi / 180.0


def _angle_diff(a, b):
    return abs((a - b + math.pi) % (2.0 * math.pi) - math.pi)


@settings(max_examples=300, deadline=None)
@given(
    r=st.floats(6371.0, 50000.0),
    V=st.floats(2.0, 12.0),
    gamma=st.floats(-1.4, 1.4),
    psi=st.floats(-math.pi, math.pi),
    phi=st.floats(-1.5, 1.5),
    theta=st.floats(-math.pi, math.pi),
    t=st.floats(0.0, 5000.0),
    omega=st.sampled_from([OMEGA, -OMEGA, 0.0, 1e-3]),
)
def test_round_trip_inertial_relative_inertial(r, V, gamma, psi, phi, theta, t, omega):
    x = (r, V, gamma, psi, phi, theta)
    back = to_inertial(to_relative(x, omega, t), omega, t)
    assert abs(back.r - r) <= 1e-12 * r
    assert abs(back.V - V) <= 1e-12 * V
    assert abs(back.gamma - gamma) <= 1e-12 * max(1.0, abs(gamma))
    # the heading is undefined for a vertical velocity; at |gamma| <= 1.4 it is well posed
    assert _angle_diff(back.psi, psi) <= 1e-12 * math.pi
    assert back.phi == phi
    assert abs(back.theta - theta) <= 1e-12 * max(1.0, abs(theta))
    # the guidance's scalar shortcut agrees with the general conversion
    rel = to_relative(x, omega, t)
    _r, VV, gg = inertial_rvg(rel.r, rel.V, rel.gamma, rel.psi, rel.phi, omega)
    assert abs(VV - V) <= 1e-12 * V and abs(gg - gamma) <= 1e-12 * max(1.0, abs(gamma))


@pytest.mark.parametrize(
    "psi, V_rel, gamma_rel_deg",
    [(0.0, 9.528883, -6.29782), (math.pi, 10.471363, -5.72899)],
    ids=["east", "west"],
)
def test_hand_check_equator(psi, V_rel, gamma_rel_deg):
    # issue 10's hand check: 10 km/s at -6 deg at r = 6498 km over the equator; the Earth's
    # surface there moves east at omega r = 0.473842 km/s
    rel = to_relative((6498.0, 10.0, -6.0 * DEG, psi, 0.0, 0.0), OMEGA)
    assert rel.V == pytest.approx(V_rel, abs=5e-7)
    assert rel.gamma / DEG == pytest.approx(gamma_rel_deg, abs=5e-6)
    assert _angle_diff(rel.psi, psi) < 1e-15


def test_zero_rotation_is_identity():
    x = (6498.0, 10.0, -0.1, 0.3, 0.5, 1.0)
    assert tuple(to_relative(x, 0.0, 100.0)) == pytest.approx(x, rel=1e-15, abs=1e-15)
    # exactly: the report's world (rotation 0) sees the same numbers, not a round trip of them
    assert tuple(to_relative(x, 0.0, 100.0)) == x and tuple(to_inertial(x, 0.0, 5.0)) == x


def test_arrays():
    x = (
        np.full(3, 6498.0),
        np.array([9.0, 10.0, 11.0]),
        np.full(3, -0.1),
        np.zeros(3),
        np.zeros(3),
        np.zeros(3),
    )
    rel = to_relative(x, OMEGA)
    assert rel.V.shape == (3,)
    assert np.allclose(to_inertial(rel, OMEGA).V, x[1], rtol=1e-14)


@pytest.mark.parametrize(
    "i_deg, phi_deg, asc",
    [
        (0, 0, True),
        (180, 0, True),
        (51.6, 20, True),
        (51.6, -30, False),
        (97.0, 60, True),
        (51.6, 51.6, True),
    ],
)
def test_plane_heading_gives_back_the_inclination(i_deg, phi_deg, asc):
    psi = plane_heading(i_deg * DEG, phi_deg * DEG, asc)
    assert float(inclination(phi_deg * DEG, psi)) / DEG == pytest.approx(i_deg, abs=1e-9)
    if i_deg not in (0, 180) and abs(phi_deg) < i_deg:
        assert (psi > 0) == asc


def test_plane_heading_rejects_unreachable_latitude():
    with pytest.raises(ValueError, match="reaches only"):
        plane_heading(30.0 * DEG, 40.0 * DEG)


@pytest.mark.parametrize("phi0_deg, psi0_deg", [(0.0, 0.0), (0.0, 180.0), (30.0, 43.5),
                                                (-20.0, -120.0), (60.0, 95.0)])
def test_great_circle_against_spherical_trigonometry(phi0_deg, psi0_deg):
    """Napier's rules on the great circle from (phi0, heading psi0 from east): the latitude
    after an arc s is asin(sin phi0 cos s + cos phi0 sin s sin psi0), the inclination
    cos(i) = cos(phi) cos(psi) stays the same, and the longitude comes from the cosine rule."""
    phi0, psi0 = phi0_deg * DEG, psi0_deg * DEG
    s = np.linspace(0.0, 2.5, 11)
    lat, psi, lon = great_circle(phi0, psi0, s)
    sin_lat = math.sin(phi0) * np.cos(s) + math.cos(phi0) * np.sin(s) * math.sin(psi0)
    assert np.allclose(np.sin(lat), sin_lat, rtol=0.0, atol=1e-14)
    assert np.allclose(np.cos(lat) * np.cos(psi), math.cos(phi0) * math.cos(psi0), atol=1e-14)
    # cos s = sin phi0 sin phi + cos phi0 cos phi cos(dlon): the arc between the two points
    cos_arc = math.sin(phi0) * np.sin(lat) + math.cos(phi0) * np.cos(lat) * np.cos(lon)
    assert np.allclose(cos_arc, np.cos(s), atol=1e-14)
    assert great_circle(phi0, psi0, 0.0) == pytest.approx((phi0, psi0, 0.0), abs=1e-15)


def test_great_circle_on_the_equator():
    # eastward: the longitude grows with the arc; westward it falls; the latitude stays 0
    lat, psi, lon = great_circle(0.0, 0.0, 0.4)
    assert (lat, psi, lon) == pytest.approx((0.0, 0.0, 0.4), abs=1e-15)
    lat, psi, lon = great_circle(0.0, math.pi, 0.4)
    assert lat == pytest.approx(0.0, abs=1e-15) and lon == pytest.approx(-0.4, abs=1e-15)
    assert _angle_diff(psi, math.pi) < 1e-15
