"""One result type for every solver, with scipy's vocabulary, and one table of messages."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np


class Status(IntEnum):
    """Solver status codes; :data:`MESSAGES` holds the one table of messages."""

    SUCCESS = 0
    MAX_ITERATIONS = 1
    SINGULAR_JACOBIAN = 2
    INTEGRATION_FAILED = 3
    LINE_SEARCH_FAILED = 4
    INFEASIBLE = 5
    VERIFICATION_FAILED = 6
    NLP_FAILED = 7
    MESH_LIMIT = 8
    CONTINUATION_FAILED = 9
    NO_INITIAL_GUESS = 10
    DEGENERATE_CONTROL = 11
    CONTROL_NOT_MINIMAL = 12
    FAMILY_ENDS = 13
    RELAXED_CONTROL = 14


MESSAGES: dict[Status, str] = {
    Status.SUCCESS: "converged: boundary conditions met and the time-domain verification passed",
    Status.MAX_ITERATIONS: "iteration limit reached before the residual met the tolerance",
    Status.SINGULAR_JACOBIAN: "singular Jacobian: the Newton step is undefined",
    Status.INTEGRATION_FAILED: "integration failed: the trajectory left the model's domain "
                               "(skip-out above the atmosphere or a dive to the surface)",
    Status.LINE_SEARCH_FAILED: "line search failed: no step reduced the residual",
    Status.INFEASIBLE: "infeasible: no admissible pass meets the boundary conditions and limits",
    Status.VERIFICATION_FAILED: "converged, but the time-domain re-integration misses the exit "
                                "state by more than the verification tolerance",
    Status.NLP_FAILED: "the NLP solver stopped without a solution",
    Status.MESH_LIMIT: "the mesh reached its node limit before the tolerance was met",
    Status.CONTINUATION_FAILED: "continuation failed: the step size fell below its minimum",
    Status.NO_INITIAL_GUESS: "no initial guess: the automatic search found no starting point",
    Status.DEGENERATE_CONTROL: "degenerate control: the Hamiltonian has no minimiser over the "
                               "admissible C_L (its infimum is approached as |C_L| grows without "
                               "bound)",
    Status.CONTROL_NOT_MINIMAL: "minimum principle violated: the solution's C_L does not minimise "
                                "the Hamiltonian over the admissible C_L (or is not admissible)",
    Status.FAMILY_ENDS: "the family of passes continued from a solved one turns back (a fold) or "
                        "ends before the target",
    Status.RELAXED_CONTROL: "relaxed control: the optimum switches ever faster between the C_L "
                            "bounds (a chattering control); no lift schedule C_L(e) attains it",
}


def message_for(status: Status, detail: str = "") -> str:
    """The table's message for ``status``, with an optional detail appended."""
    base = MESSAGES[Status(status)]
    return f"{base} ({detail})" if detail else base


class SolveError(RuntimeError):
    """A solve that did not succeed; ``.solution`` holds the failed result and its diagnostics."""

    def __init__(self, solution: Solution) -> None:
        self.solution = solution
        self.status = solution.status
        self.residuals = dict(solution.residuals)
        super().__init__(
            f"{solution.method}: {solution.message}; residuals {solution.residuals_text()}, "
            f"{solution.nit} iterations"
        )


#: The name the issues use for it.
SolverError = SolveError

#: Trajectory arrays every Solution carries (equal length, sampled at ``e``).
TRAJECTORY_KEYS = ("e", "t", "V", "gamma", "C_L", "p_V", "p_gamma", "altitude_km", "qdot_w_cm2",
                   "load_g", "dynamic_pressure_kpa")
#: Further trajectory keys of a plane-change Solution (:mod:`aeroassist.planechange`), written to
#: solution.json when present.
PLANE_CHANGE_KEYS = ("sigma", "psi", "phi", "p_psi", "p_phi")


@dataclass(frozen=True)
class Solution:
    """The result of a solve.

    Attributes
    ----------
    success : bool
        True only for a converged *and verified* solution.
    status : Status
    message : str
        From :data:`MESSAGES` (with detail).
    method : str
        ``"shooting"``, ``"multiple-shooting"``, ``"collocation"``, ``"direct"``, ...
    nit, nfev : int
        Iterations and function (integration) evaluations.
    residuals : dict of float
        Residual norms (boundary conditions, defects, ...).
    cost : float
        J of eq. (32).
    trajectory : dict of arrays (n,)
        ``e, t, V, gamma, C_L, p_V, p_gamma, altitude_km, qdot_w_cm2, load_g,
        dynamic_pressure_kpa`` (km, km/s, s, rad, W/cm^2, g, kPa).
    verification : dict
        Time-domain re-integration results: ``exit_V_error`` (km/s), ``exit_gamma_error`` (rad),
        ``exit_radius_error_km``, ``dH_de_error`` and more.
    problem : TransferProblem
    p0 : array (2,)
        Co-states at entry (for warm starts).
    solve_time_s : float
    extra : dict
        Method-specific data (mesh, multipliers, constraints, the dense solution, ...).
    """

    success: bool
    status: Status
    message: str
    method: str
    nit: int
    nfev: int
    residuals: dict[str, float]
    cost: float
    trajectory: dict[str, np.ndarray]
    verification: dict[str, Any]
    problem: Any
    p0: np.ndarray | None = None
    solve_time_s: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def __getattr__(self, name: str):
        traj = object.__getattribute__(self, "trajectory")
        if name in traj:
            return traj[name]
        raise AttributeError(name)

    # -- derived -------------------------------------------------------------------------------
    @property
    def flight_time_s(self) -> float:
        """Flight time of the pass, s."""
        t = self.trajectory["t"]
        return float(t[-1] - t[0])

    @property
    def exit_state(self) -> tuple[float, float]:
        """Exit speed (km/s) and flight-path angle (rad) of the trajectory."""
        return float(self.trajectory["V"][-1]), float(self.trajectory["gamma"][-1])

    def residuals_text(self) -> str:
        """The residual norms as one line (``name=value, ...``)."""
        return ", ".join(f"{k}={v:.3g}" for k, v in self.residuals.items()) or "none"

    def raise_for_status(self) -> Solution:
        """Return self if successful, else raise :class:`SolveError`."""
        if not self.success:
            raise SolveError(self)
        return self

    def summary(self) -> dict[str, Any]:
        """The scalar figures of the pass (the CLI's summary table)."""
        from ..orbits import exit_delta_v2

        tr = self.trajectory
        V_e, g_e = self.exit_state
        try:
            dv2 = exit_delta_v2(self.problem, V_e, g_e)
        except ValueError:
            dv2 = math.nan
        return {
            "success": self.success,
            "method": self.method,
            "cost": self.cost,
            "flight_time_s": self.flight_time_s,
            "min_altitude_km": float(np.min(tr["altitude_km"])),
            "peak_qdot_w_cm2": float(np.max(tr["qdot_w_cm2"])),
            "peak_load_g": float(np.max(tr["load_g"])),
            "max_gamma_deg": math.degrees(float(np.max(tr["gamma"]))),
            "C_L_entry": float(tr["C_L"][0]),
            "C_L_exit": float(tr["C_L"][-1]),
            "C_L_min": float(np.min(tr["C_L"])),
            "C_L_max": float(np.max(tr["C_L"])),
            "exit_V": V_e,
            "exit_gamma": g_e,
            "delta_v2_km_s": dv2,
            "iterations": self.nit,
            "function_evaluations": self.nfev,
            "solve_time_s": self.solve_time_s,
        }

    def control_schedule(self):
        """C_L(e) as an :class:`~aeroassist.dynamics.time_domain.EnergySchedule`."""
        from ..dynamics.time_domain import EnergySchedule

        dense = self.extra.get("control_of_e")
        if dense is not None:
            return dense
        return EnergySchedule(self.trajectory["e"], self.trajectory["C_L"], kind="linear")

    def to_json_dict(self) -> dict[str, Any]:
        """The ``solution.json`` content (report units: km, km/s, s, rad, W/cm^2)."""
        s = self.summary()
        bounds = self.problem.cl_bounds
        out: dict[str, Any] = {
            "success": self.success,
            "status": int(self.status),
            "message": self.message,
            "method": self.method,
            "cost": self.cost,
            "c1bar": self.problem.cost.c1bar,
            "c2bar": self.problem.cost.c2bar,
            "cl_bounds": None if bounds is None else [_num(bounds[0]), _num(bounds[1])],
        }
        for k in TRAJECTORY_KEYS:
            out[k] = [_num(v) for v in np.asarray(self.trajectory[k], dtype=float)]
        # a plane change's lateral variables (bank angle, heading, cross-range angle and their
        # co-states, rad; aeroassist.planechange), when the solve has them
        for k in PLANE_CHANGE_KEYS:
            if k in self.trajectory:
                out[k] = [_num(v) for v in np.asarray(self.trajectory[k], dtype=float)]
        for k in ("flight_time_s", "min_altitude_km", "peak_qdot_w_cm2", "max_gamma_deg",
                  "exit_V", "exit_gamma", "delta_v2_km_s", "solve_time_s"):
            out[k] = _num(s[k])
        out["iterations"] = int(self.nit)
        out["function_evaluations"] = int(self.nfev)
        out["residuals"] = {k: _num(v) for k, v in self.residuals.items()}
        out["verification"] = {
            k: (bool(v) if isinstance(v, (bool, np.bool_))
                else _num(v) if isinstance(v, (int, float, np.floating)) else v)
            for k, v in self.verification.items()
        }
        if "constraints" in self.extra:
            out["constraints"] = self.extra["constraints"]
        return out

    def to_json(self, **kw) -> str:
        """The JSON text of :meth:`to_json_dict` (keywords go to ``json.dumps``)."""
        return json.dumps(self.to_json_dict(), **kw)


def _num(x):
    """JSON-safe float (NaN/inf become None)."""
    x = float(x)
    return x if math.isfinite(x) else None
