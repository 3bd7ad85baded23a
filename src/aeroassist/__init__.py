"""aeroassist: optimal guidance of aeroassisted coplanar orbital transfer in the energy domain.

The report reproduced and extended is *Optimal Aeroassisted Coplanar Orbital Transfer Using an
Energy Model* (its equations are cited by number throughout; see ``docs/theory.md``).
"""

from .models import (
    REPORT_ATMOSPHERE,
    REPORT_HEATING,
    REPORT_VEHICLE,
    ExponentialAtmosphere,
    NRLMSISAtmosphere,
    PerturbedAtmosphere,
    ReportHeating,
    SuttonGraves,
    US1976Atmosphere,
    Vehicle,
)
from .problem import BoundaryState, CostWeights, Earth, Orbits, PathLimits, TransferProblem

__version__ = "0.1.0"

__all__ = [
    "REPORT_ATMOSPHERE",
    "REPORT_HEATING",
    "REPORT_VEHICLE",
    "BoundaryState",
    "CostWeights",
    "Earth",
    "ExponentialAtmosphere",
    "NRLMSISAtmosphere",
    "Orbits",
    "PathLimits",
    "PerturbedAtmosphere",
    "ReportHeating",
    "SuttonGraves",
    "TransferProblem",
    "US1976Atmosphere",
    "Vehicle",
    "__version__",
]
