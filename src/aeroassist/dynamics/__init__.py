"""Equations of motion, each written once as a CasADi expression.

* :mod:`.time_domain`: the full equations (1)-(6) and the planar ones (7)-(9), and their
  integration from an entry state with atmosphere-exit and surface-impact events;
* :mod:`.energy_domain`: the reduced model (20)-(21) in the energy variable ``e = -E/m``, derived
  from the planar equations by the chain rule (so there is no second copy), with altitude (26).
"""

from .energy_domain import EnergyModel, EnergyTrajectory, energy_model, integrate_energy
from .time_domain import (
    ConstantLift,
    EnergySchedule,
    TimeTrajectory,
    aerodynamics,
    full_rates,
    planar_rates,
    simulate,
)

__all__ = [
    "ConstantLift",
    "EnergyModel",
    "EnergySchedule",
    "EnergyTrajectory",
    "TimeTrajectory",
    "aerodynamics",
    "energy_model",
    "full_rates",
    "integrate_energy",
    "planar_rates",
    "simulate",
]
