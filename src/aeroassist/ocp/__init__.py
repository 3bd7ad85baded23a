"""The optimal control problem: Hamiltonian (34), co-states by AD (35), control law (46)/(48)."""

from .control_law import optimal_lift
from .hamiltonian import OptimalControlModel, ocp_model

__all__ = ["OptimalControlModel", "ocp_model", "optimal_lift"]
