"""Inertial and Earth-relative states over a spherical, uniformly rotating Earth, written once.

A state is ``(r, V, gamma, psi, phi, theta)``: radius (km), speed (km/s), flight-path angle
(rad, positive above the local horizontal), heading ``psi`` (rad, measured in the local horizontal
plane from east towards north -- the convention of the full equations (1)-(6), where
``dphi/dt = V cos(gamma) sin(psi) / r``), latitude ``phi`` and longitude ``theta`` (rad).

The *inertial* state has the velocity in a non-rotating frame whose axes coincide with the
Earth-fixed ones at ``t = 0``; the *Earth-relative* state has the velocity relative to the rotating
Earth (and its atmosphere) and the Earth-fixed longitude.  The two velocities differ by the
transport velocity ``omega x r``, which points east with magnitude ``omega r cos(phi)``:

    V_east,relative = V_east,inertial - omega r cos(phi),

the radial and northward components are the same.  The longitudes differ by ``omega t``.  With
``omega = 0`` both conversions are the identity.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

#: The frames a result's V and gamma can be in.
FRAMES = ("inertial", "relative")


class SphericalState(NamedTuple):
    """``(r, V, gamma, psi, phi, theta)`` in km, km/s and rad (floats or arrays)."""

    r: float
    V: float
    gamma: float
    psi: float
    phi: float
    theta: float


def _components(V, gamma, psi):
    """(up, east, north) velocity components."""
    cg = np.cos(gamma)
    return V * np.sin(gamma), V * cg * np.cos(psi), V * cg * np.sin(psi)


def _from_components(up, east, north):
    V = np.sqrt(up * up + east * east + north * north)
    gamma = np.arctan2(up, np.hypot(east, north))
    psi = np.arctan2(north, east)
    return V, gamma, psi


def _shift(state, omega: float, t: float, sign: float) -> SphericalState:
    if omega == 0.0:  # the frames coincide: the identity, exactly (no round trip of V, gamma)
        out = SphericalState(*(np.asarray(x, dtype=float) for x in state))
        if all(np.ndim(x) == 0 for x in out):
            return SphericalState(*(float(x) for x in out))
        return out
    r, V, gamma, psi, phi, theta = (np.asarray(x, dtype=float) for x in state)
    up, east, north = _components(V, gamma, psi)
    east = east + sign * omega * r * np.cos(phi)
    V2, g2, p2 = _from_components(up, east, north)
    out = SphericalState(r, V2, g2, p2, phi, theta + sign * omega * t)
    if all(np.ndim(x) == 0 for x in out):
        return SphericalState(*(float(x) for x in out))
    return out


def to_relative(state, omega: float, t: float = 0.0) -> SphericalState:
    """The Earth-relative state of an inertial ``state`` at time ``t`` (s).

    Parameters
    ----------
    state : sequence
        Inertial ``(r, V, gamma, psi, phi, theta)`` (floats or arrays of one shape).
    omega : float
        Earth rotation rate, rad/s (0: the identity).
    t : float
        Time since the frames coincided, s (only the longitude depends on it).

    Returns
    -------
    SphericalState
    """
    return _shift(state, float(omega), float(t), -1.0)


def to_inertial(state, omega: float, t: float = 0.0) -> SphericalState:
    """The inertial state of an Earth-relative ``state`` at time ``t`` (the inverse of
    :func:`to_relative`)."""
    return _shift(state, float(omega), float(t), 1.0)


def inertial_rvg(r, V, gamma, psi, phi, omega: float):
    """Inertial ``(r, V, gamma)`` of an Earth-relative state (the guidance's planar state).

    Scalar-only and allocation-free: it runs inside the truth integrator at every step.
    """
    cg = math.cos(gamma)
    up = V * math.sin(gamma)
    east = V * cg * math.cos(psi) + omega * r * math.cos(phi)
    north = V * cg * math.sin(psi)
    horizontal = math.hypot(east, north)
    return r, math.sqrt(up * up + horizontal * horizontal), math.atan2(up, horizontal)


def plane_heading(inclination: float, latitude: float, ascending: bool = True) -> float:
    """Heading (rad, from east towards north) of a circular orbit's ground track at ``latitude``.

    On an orbit of inclination ``i`` the angular momentum's polar component gives
    ``cos(i) = cos(phi) cos(psi)``; ascending passes head north (``psi > 0``), descending ones
    south.  ``|latitude|`` must not exceed ``min(i, pi - i)``.

    Raises
    ------
    ValueError
        If the orbit does not reach that latitude.
    """
    i, phi = float(inclination), float(latitude)
    if not 0.0 <= i <= math.pi:
        raise ValueError(f"inclination {i:g} rad: must be in [0, pi]")
    reach = min(i, math.pi - i)
    if abs(phi) > reach + 1e-12:
        raise ValueError(
            f"latitude {math.degrees(phi):g} deg: an orbit of inclination "
            f"{math.degrees(i):g} deg reaches only +-{math.degrees(reach):g} deg"
        )
    c = max(-1.0, min(1.0, math.cos(i) / math.cos(phi)))
    psi = math.acos(c)  # in [0, pi]: east (prograde) to west (retrograde)
    return psi if ascending else -psi


def inclination(phi, psi):
    """Inclination (rad, in [0, pi]) of the orbit through latitude ``phi`` with *inertial*
    heading ``psi``: ``cos(i) = cos(phi) cos(psi)``."""
    return np.arccos(np.clip(np.cos(phi) * np.cos(psi), -1.0, 1.0))


def great_circle(latitude, heading, angle):
    """Latitude, heading and longitude after ``angle`` (rad) along the great circle that starts
    at ``latitude`` with ``heading`` (rad, from east towards north) and longitude 0.

    A planar pass in a non-rotating orbit plane (the energy model's) follows that great circle;
    ``angle`` is its downrange angle (``d angle/dt = V cos(gamma) / r``).  The position is
    ``u(s) = u0 cos s + d0 sin s`` and the direction of motion ``d(s) = -u0 sin s + d0 cos s``
    (unit vectors, ``d0`` the entry heading in the local horizontal); the heading is read off
    ``d(s)`` in the local east/north of ``u(s)``.  Arrays broadcast.

    Returns
    -------
    tuple of ndarray or float
        ``(latitude, heading, longitude)``, rad.
    """
    p0, h0, s = (np.asarray(x, dtype=float) for x in (latitude, heading, angle))
    cp0, sp0 = np.cos(p0), np.sin(p0)
    u0 = (cp0, np.zeros_like(cp0), sp0)
    d0 = (-sp0 * np.sin(h0), np.cos(h0), cp0 * np.sin(h0))  # cos(h) east + sin(h) north
    cs, ss = np.cos(s), np.sin(s)
    u = [a * cs + b * ss for a, b in zip(u0, d0)]
    d = [-a * ss + b * cs for a, b in zip(u0, d0)]
    lon = np.arctan2(u[1], u[0])
    lat = np.arctan2(u[2], np.hypot(u[0], u[1]))
    cl, sl = np.cos(lon), np.sin(lon)
    east = -sl * d[0] + cl * d[1]
    north = -np.sin(lat) * (cl * d[0] + sl * d[1]) + np.cos(lat) * d[2]
    out = (lat, np.arctan2(north, east), lon)
    if all(np.ndim(x) == 0 for x in out):
        return tuple(float(x) for x in out)
    return out
