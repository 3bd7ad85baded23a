"""The closed loop re-planned by the compiled engine (the default of
:class:`~aeroassist.guidance.laws.ClosedLoop`, ``replanner="engine"``).

Every ``update_interval_s`` the remaining optimal pass is re-solved from the current energy and
state with the density fitted to the measured drag; a failed re-solve keeps the last good plan.
The re-planner is :func:`~aeroassist.solvers.engine.replan_engine`: the Radau collocation of the
necessary conditions on the previous plan's mesh mapped onto [e, e2], warm-started on the
previous plan, the homotopy from it when Newton fails, and once more on the mesh with every
interval halved when that fails too -- the engine of ``solve``, not a second solver.  The plans
are engine Solutions.  The design plan is solved on a coarser mesh than the engine's default
(:data:`DESIGN_OPTS`); the measured failure rates and times are in benchmarks/README.md
(``bench_export.py closed-loop``, ``max_iter=30``).  ``ClosedLoop(replanner="fast")`` flies the
Hermite-Simpson :class:`~aeroassist.solvers.fast.Replanner` instead (kept as a cross-check).

The engine's model takes the density as a factor of the design atmosphere: the re-plan uses the
estimator's factor at the current altitude (the fitted altitude gradient is not carried into the
plan); the exit conditions (28) are imposed exactly or, when that fails, as the fast
re-planner's stiff penalty (the mode that worked is tried first next time).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..models.atmosphere import PerturbedAtmosphere
from ..solvers.engine import Engine, point_function, replan_engine, solve_engine
from .estimation import DensityEstimator
from .laws import Guide, UpdateRecord

#: The engine's options for the design plan, whose mesh every re-plan of a flight keeps:
#: coarser than the default (report case: 40 intervals instead of 87; J within 1e-10 of the
#: default's, benchmarks/README.md), so a Newton iteration costs about half.
DESIGN_OPTS = Engine(mesh_tol=1e-5, intervals=10)
#: The design plan's options when :data:`DESIGN_OPTS` fails: the same tolerance from a
#: 40-interval first mesh.
FALLBACK_OPTS = Engine(mesh_tol=1e-5, intervals=40)

_DESIGNS: dict = {}


def engine_design(design):
    """The design pass as an engine Solution (cached per design in this process): the engine
    started from the design's own samples (no automatic guess), unverified."""
    sol = _DESIGNS.get(design.fingerprint)
    if sol is None:
        if len(_DESIGNS) > 8:
            _DESIGNS.clear()
        sol = solve_engine(design.problem, design, opts=DESIGN_OPTS, verify=False, throw=False)
        if not sol.success:
            # the 10-interval first mesh is too coarse for some designs (measured: the bank
            # channel's plan with C_L in [-0.9, 0.9] fails on it and converges from 40)
            sol = solve_engine(design.problem, design, opts=FALLBACK_OPTS, verify=False,
                               throw=False)
        if not sol.success:
            raise RuntimeError(f"closed loop (engine): the design pass did not converge on the "
                               f"engine ({sol.message})")
        _DESIGNS[design.fingerprint] = sol
    return sol


class EngineClosedLoopGuide(Guide):
    """The closed loop's guide with the engine as re-planner (see the module docstring)."""

    def __init__(self, ctx, law) -> None:
        super().__init__(ctx)
        self.law = law
        self.update_interval_s = law.update_interval_s
        self._est = DensityEstimator(ctx.problem, terms=law.density_terms, h_ref=110.0,
                                     h_scale=15.0, prior=law.density_prior)
        self._opts = dataclasses.replace(DESIGN_OPTS, max_iter=law.max_iter)
        self._fn = point_function(ctx.problem)
        self._modes = ("exact", "penalty")
        self._set_plan(engine_design(ctx.design))

    def _set_plan(self, sol) -> None:
        self.plan = sol
        tr = sol.trajectory
        self._e, self._cl, self._t = tr["e"], tr["C_L"], tr["t"]

    def measure(self, t, r, V, C_L, drag_accel):
        """Drag measurements for the density estimator."""
        self._est.add(t, r, V, C_L, drag_accel)

    def _replan(self, t, r, V, gamma) -> None:
        e = self.energy(r, V)
        problem = self.ctx.problem
        if e >= problem.e2 or self._t[-1] - np.interp(e, self._e, self._t) \
                < self.law.min_time_to_go_s:
            return
        P = self._est.params(t)
        h = r - self.ctx.rE
        k = float(self._est.factor(P, h))
        started = time.perf_counter()
        q = problem.replace(atmosphere=PerturbedAtmosphere(problem.atmosphere, density_bias=k))
        sol = replan_engine(q, self.plan, e0=e, x0=(V, gamma), opts=self._opts,
                            homotopy_budget=self.law.homotopy_budget, exit=self._modes,
                            density_predictor=True, refine_on_failure=1)
        mode = sol.extra["exit_mode"]
        self.records.append(UpdateRecord(
            t=float(t), e=float(e), altitude_km=float(h), params=tuple(float(x) for x in P),
            density_factor=k, converged=sol.success, status=int(sol.status),
            message=sol.message, nit=sol.nit,
            residual=float(sol.residuals.get("collocation_max", np.nan)), exit_mode=mode,
            steps=int(sol.extra.get("homotopy_steps", 0)), kept_last_plan=not sol.success,
            time_s=time.perf_counter() - started))
        if sol.success:
            # try first, next time, the way of imposing the exit that worked
            self._modes = (mode, *(m for m in ("exact", "penalty") if m != mode))
            self._set_plan(sol)

    def start(self, t, r, V, gamma):
        """The first re-plan, at entry."""
        self._replan(t, r, V, gamma)

    def update(self, t, r, V, gamma):
        """A re-plan from the current state."""
        self._replan(t, r, V, gamma)

    def control(self, t, x):
        """C_L: the plan's schedule at the current energy, or (``between="costate"``) the
        control law on the plan's co-states at the measured state."""
        e = self._mu / x[0] - 0.5 * x[1] * x[1]
        if self.law.between == "schedule":
            return float(np.interp(e, self._e, self._cl))
        g = self.plan.extra["engine"]
        Pp, D = g["P"], g["D"]
        z = self.plan.extra["costate_of_e"](e)
        z[0], z[1] = x[1], x[2]
        s = np.array([min(max((e - Pp[2]) / Pp[3], 0.0), 1.0)])
        return float(self._fn.lite(s, (z / D)[:, None], Pp)[2][0])
