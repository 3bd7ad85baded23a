"""Physical models: atmosphere, vehicle aerodynamics and heating."""

from .atmosphere import (
    REPORT_ATMOSPHERE,
    Atmosphere,
    ExponentialAtmosphere,
    NRLMSISAtmosphere,
    PerturbedAtmosphere,
    TabulatedAtmosphere,
    US1976Atmosphere,
)
from .heating import REPORT_HEATING, HeatingModel, ReportHeating, SuttonGraves
from .vehicle import REPORT_VEHICLE, Vehicle

__all__ = [
    "REPORT_ATMOSPHERE",
    "REPORT_HEATING",
    "REPORT_VEHICLE",
    "Atmosphere",
    "ExponentialAtmosphere",
    "HeatingModel",
    "NRLMSISAtmosphere",
    "PerturbedAtmosphere",
    "ReportHeating",
    "SuttonGraves",
    "TabulatedAtmosphere",
    "US1976Atmosphere",
    "Vehicle",
]
