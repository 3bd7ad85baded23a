"""Earth and unit constants, in one place.

The core works in km, s and kg (as the report does); conversions live at the edges and carry the
unit in their names.

With ``EARTH_RADIUS_KM = 6371`` every number of the report's section 5 is consistent:

* the 127 km top of the atmosphere is the radius 6498 km quoted by the report;
* the 22,366 km circular orbit with a perigee radius of 6406.5 km gives the entry state
  V = 10.00 km/s, gamma = -6.00 deg at 6498 km;
* 715.6 km is the apogee altitude after a horizontal exit (gamma = 0) at 8 km/s; with the exit angle
  the report imposes (0.01 rad) the apogee altitude is 723.4 km, so its "715.6 km orbit" is the
  gamma = 0 ideal.

These facts are checked by ``tests/test_orbits.py``.
"""

from __future__ import annotations

import math

#: Gravitational parameter of the Earth, km^3/s^2 (report, section 5).
MU_EARTH_KM3_S2 = 398600.0
#: Mean Earth radius, km.  6371 km makes every number of the report consistent (see module doc).
EARTH_RADIUS_KM = 6371.0
#: Earth rotation rate, rad/s (used only by the full equations (1)-(6)).
EARTH_ROTATION_RAD_S = 7.2921159e-5
#: Standard gravity, km/s^2 (the unit of the load factor).
G0_KM_S2 = 9.80665e-3
#: The report's heating constant A of eq. (29): Qdot[W/cm^2] = A rho[kg/km^3]^0.5 V[km/s]^3.
REPORT_HEATING_A = 3.08e-4
#: Sutton-Graves constant for Earth, SI units kg^0.5/m: q[W/m^2] = k sqrt(rho/R_n) V^3.
SUTTON_GRAVES_K_SI = 1.7415e-4

DEG = math.pi / 180.0

# Unit conversions (named; the core never converts implicitly).
KG_M2_TO_KG_KM2 = 1.0e6
KG_M3_TO_KG_KM3 = 1.0e9
KG_KM3_TO_KG_M3 = 1.0e-9
#: dynamic pressure in kg/(km s^2) to kPa:  1 kg/(km s^2) = 1e-3 Pa = 1e-6 kPa
KG_KM_S2_TO_KPA = 1.0e-6
