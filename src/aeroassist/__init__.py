"""aeroassist: optimal guidance of aeroassisted coplanar orbital transfer in the energy domain.

The report reproduced and extended is *Optimal Aeroassisted Coplanar Orbital Transfer Using an
Energy Model* (its equations are cited by number throughout; see ``docs/theory.md``).
"""

# The names below are imported on first use (PEP 562), so that ``import aeroassist.cli`` and
# ``aeroassist --help`` do not load CasADi and NumPy.
_LAZY = {
    **dict.fromkeys(("REPORT_ATMOSPHERE", "REPORT_HEATING", "REPORT_VEHICLE",
                     "ExponentialAtmosphere", "NRLMSISAtmosphere", "PerturbedAtmosphere",
                     "ReportHeating", "SuttonGraves", "US1976Atmosphere", "Vehicle"), "models"),
    **dict.fromkeys(("BoundaryState", "CostWeights", "Earth", "Orbits", "PathLimits",
                     "TransferProblem"), "problem"),
}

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

from ._lazy import lazy_exports  # noqa: E402 (after the tables it reads)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, __all__)
