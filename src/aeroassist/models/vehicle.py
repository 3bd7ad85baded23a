"""Vehicle aerodynamics: the parabolic drag polar (11) and the mass-to-area ratio (13)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import finite, in_range, positive
from ..constants import KG_M2_TO_KG_KM2


@dataclass(frozen=True, slots=True)
class Vehicle:
    """A lifting vehicle with the drag polar ``C_D = C_D0 + K C_L^2`` (report eq. 11).

    Parameters
    ----------
    C_D0 : float
        Zero-lift drag coefficient, > 0.
    K : float
        Induced-drag factor, > 0.
    mass_to_area_kg_m2 : float
        m/S in kg/m^2 (the report uses 300 kg/m^2), > 0.
    C_L_min, C_L_max : float or None
        Optional bounds on the lift coefficient (the control); ``None`` leaves that side unbounded.
        When both are given, ``C_L_min < C_L_max``.
    """

    C_D0: float
    K: float
    mass_to_area_kg_m2: float
    C_L_min: float | None = None
    C_L_max: float | None = None

    def __post_init__(self) -> None:
        in_range("vehicle.C_D0", self.C_D0, 0.0, 10.0, lo_open=True)
        in_range("vehicle.K", self.K, 0.0, 100.0, lo_open=True)
        in_range("vehicle.mass_to_area_kg_m2", self.mass_to_area_kg_m2, 0.0, 1.0e6, lo_open=True,
                 unit="kg/m^2")
        lo = None if self.C_L_min is None else finite("vehicle.C_L_min", self.C_L_min)
        hi = None if self.C_L_max is None else finite("vehicle.C_L_max", self.C_L_max)
        if lo is not None and hi is not None and not lo < hi:
            raise ValueError(
                f"vehicle.C_L_min = {lo:g} must be < vehicle.C_L_max = {hi:g}"
            )

    @classmethod
    def from_lift_to_drag(
        cls,
        lift_to_drag_max: float,
        *,
        C_D0: float,
        mass_to_area_kg_m2: float,
        C_L_min: float | None = None,
        C_L_max: float | None = None,
    ) -> Vehicle:
        """Build the vehicle whose polar has maximum lift-to-drag ``lift_to_drag_max``.

        ``(L/D)max = 1 / (2 sqrt(C_D0 K))``, so ``K = 1 / (4 C_D0 (L/D)max^2)``.
        """
        ld = positive("vehicle.lift_to_drag_max", lift_to_drag_max)
        cd0 = positive("vehicle.C_D0", C_D0)
        return cls(cd0, 1.0 / (4.0 * cd0 * ld * ld), mass_to_area_kg_m2, C_L_min, C_L_max)

    # -- derived quantities -------------------------------------------------------------------
    @property
    def S_bar_km2_kg(self) -> float:
        """S/m in km^2/kg (report eq. 13), the unit the core uses."""
        return 1.0 / (self.mass_to_area_kg_m2 * KG_M2_TO_KG_KM2)

    @property
    def lift_to_drag_max(self) -> float:
        """Maximum lift-to-drag ratio 1/(2 sqrt(C_D0 K)); 1.89 for the report's vehicle."""
        return 1.0 / (2.0 * math.sqrt(self.C_D0 * self.K))

    @property
    def C_L_at_max_lift_to_drag(self) -> float:
        """The lift coefficient sqrt(C_D0/K) at which (L/D)max occurs."""
        return math.sqrt(self.C_D0 / self.K)

    @property
    def cl_bounds(self) -> tuple[float, float] | None:
        """``(C_L_min, C_L_max)`` with missing sides as -inf/inf, or None when unbounded."""
        if self.C_L_min is None and self.C_L_max is None:
            return None
        lo = -math.inf if self.C_L_min is None else float(self.C_L_min)
        hi = math.inf if self.C_L_max is None else float(self.C_L_max)
        return (lo, hi)

    def drag_coefficient(self, C_L):
        """C_D(C_L) of eq. (11); works on floats, numpy arrays and CasADi expressions."""
        return self.C_D0 + self.K * C_L * C_L


#: The report's vehicle (section 5): C_D0 = 0.05, K = 1.4, m/S = 300 kg/m^2, C_L unbounded.
REPORT_VEHICLE = Vehicle(C_D0=0.05, K=1.4, mass_to_area_kg_m2=300.0)
