"""Guidance laws: small frozen strategy objects, and the per-flight guides they create.

* :class:`OpenLoop` flies the nominal optimal ``C_L(e)``, scheduled on energy as the report
  intends (§2: "the control value is selected according to the total energy").
* :class:`StoredTrajectories` flies a table of optimal passes precomputed over the density bias
  (the report's alternative, §3), interpolated on line at the bias estimated from the measured
  drag.
* :class:`ClosedLoop` re-solves the remaining optimal problem every ``update_interval_s`` from the
  navigated state and energy, with the density model fitted to the drag measurements, warm-started
  from the previous plan (the compiled engine, :mod:`aeroassist.guidance.engine_guide`; the
  Hermite-Simpson :class:`~aeroassist.solvers.fast.Replanner` with ``replanner="fast"``); a failed
  re-solve keeps the last good plan and is recorded as failed.

**The rotating world.**  In the full truth (1)-(6) the guidance is given the *inertial*
``(r, V, gamma)`` (:mod:`aeroassist.frames`) and re-plans the report's energy model in the
inertial, non-rotating orbit plane -- where the Coriolis and transport terms of (4)-(6) vanish --
to the exit state (28) read as inertial.  What the rotation leaves in that model is the
aerodynamics of the Earth-relative flow: its dynamic pressure differs from the inertial one by
``(V_rel/V)^2`` (0.91 entering prograde at the equator, 1.10 retrograde), which the drag-fitted
density factor absorbs because the estimator divides the measured drag by the model's at the
*inertial* speed; the flow's direction (0.3 deg off the inertial velocity at entry) is corrected
by the re-plans as a disturbance.  Measured on nominal flights (re-plan every 5 s): exits within
0.11 km of the design's apogee and 0.013 m/s of its ΔV2 prograde, retrograde and at 51.6 deg
with the engine re-planner (no failed update; the fast one: 0.095 km, 0.009 m/s, 5 failed
updates of 200; ``tests/test_guidance.py``); the open loop (the nominal C_L(e) on the
inertial energy) skips out prograde and at 51.6 deg (127 and 102 m/s of ΔV2) and falls retrograde.
The design flown in the full truth is the rotating one (``design(..., rotating=True)``,
:func:`~aeroassist.guidance.design.rotating_model`): the energy model with the relative flow's
dynamic-pressure factor ``(V_rel/V)^2`` at the heating peak in its density (0.895 prograde,
1.111 retrograde, 0.935 at 51.6 deg) and the heating weight that goes with it, so that the
drag-fitted factor reads ~1 on a nominal flight and the design's predicted peak is what the
flight heats (nominal flight / design 0.990, 1.009, 0.994; with the inertial design the loop
re-planned at a factor 0.907 from the first update and flew 4.5 % above it, prograde).

A law is configuration only; :meth:`guide` makes a :class:`Guide` for one flight from a
:class:`GuidanceContext` (the per-process objects: the compiled re-planner, the nominal plan, the
table), which :func:`context` builds once per process and caches.

Between updates the closed loop flies the plan's ``C_L(e)`` -- the control law evaluated on the
plan's state and co-states, densely sampled -- on the measured energy (``between="schedule"``,
the default: it is the plan, flown the way the report flies a plan), or the control law on the
plan's co-states at the *measured* state (``between="costate"``).  The schedule is the choice:
on 50 dispersed flights (``benchmarks/bench_guidance.py between``) it exits every time with an
rms dV2 error of 0.9 m/s, while the co-state feedback fails to exit in 12 % and misses by up to
100 m/s -- the co-states are those of the planned trajectory, and off it the control law turns
their ill-determination late in the pass into wrong lift.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.interpolate import CubicSpline

from .._cache import BoundedCache
from ..dynamics.time_domain import EnergySchedule
from ..solvers.fast import Replanner
from ..solvers.verification import CostateTrajectory
from .design import DEFAULT_TABLE_BIASES, DEFAULT_TABLE_POINTS, GuidanceDesign
from .estimation import DensityEstimator

LAW_NAMES = ("open-loop", "stored", "closed-loop")


@dataclass(frozen=True, slots=True)
class UpdateRecord:
    """One guidance update.

    ``params`` are the density parameters used (``log k`` first), ``density_factor`` the factor
    they give at the current altitude; for the closed loop ``converged``, ``status``,
    ``message``, ``nit``, ``residual``, ``exit_mode`` and ``steps`` describe the re-solve
    (``kept_last_plan`` is True when it failed and the last good plan is flown on).
    ``time_s`` is the wall-clock time of the update.
    """

    t: float
    e: float
    altitude_km: float
    params: tuple[float, ...]
    density_factor: float
    converged: bool = True
    status: int = 0
    message: str = ""
    nit: int = 0
    residual: float = 0.0
    exit_mode: str = ""
    steps: int = 0
    kept_last_plan: bool = False
    time_s: float = 0.0

    def as_dict(self) -> dict:
        """JSON-ready fields of the update."""
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in ((f, getattr(self, f)) for f in self.__slots__)}


# -- strategies ----------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class OpenLoop:
    """Fly the nominal optimal C_L(e) (a cubic spline through the nominal solution)."""

    name: ClassVar[str] = "open-loop"
    update_interval_s: ClassVar[float | None] = None

    def guide(self, ctx: GuidanceContext) -> Guide:
        """The guide of one flight (the nominal C_L(e))."""
        return _OpenLoopGuide(ctx)

    def describe(self) -> dict:
        """The law and its options, as stored with a Monte Carlo run."""
        return {"law": self.name}


@dataclass(frozen=True, slots=True)
class StoredTrajectories:
    """Fly the stored optimum of the estimated density bias (interpolated between table rows).

    Parameters
    ----------
    biases : tuple of float
        Density biases of the stored passes (must include 1).  Outside their range the end row
        is flown.
    points : int
        Energies per stored pass.
    update_interval_s : float
        How often the bias estimate (the mean measured log density ratio) is refreshed, s.

    Notes
    -----
    The stored C_L(e) rows are interpolated cubically in e and linearly in log(bias).
    (Interpolating the stored co-states instead and evaluating the control law at the measured
    state was tried: it skips out even at the nominal density -- the co-states are valid on
    their own trajectory only.)
    """

    biases: tuple[float, ...] = DEFAULT_TABLE_BIASES  # the design's default table
    points: int = DEFAULT_TABLE_POINTS
    update_interval_s: float = 5.0
    name: ClassVar[str] = "stored"

    def __post_init__(self) -> None:
        if not self.update_interval_s > 0:
            raise ValueError(f"update_interval_s = {self.update_interval_s!r}: must be > 0")

    def guide(self, ctx: GuidanceContext) -> Guide:
        """The guide of one flight (the stored table interpolated at the estimated bias)."""
        return _StoredGuide(ctx, self)

    def describe(self) -> dict:
        """The law and its options, as stored with a Monte Carlo run."""
        return {"law": self.name, "biases": list(self.biases), "points": self.points,
                "update_interval_s": self.update_interval_s}


@dataclass(frozen=True, slots=True)
class ClosedLoop:
    """Re-plan the remaining optimal pass every ``update_interval_s`` from the current state.

    Parameters
    ----------
    update_interval_s : float
        Time between re-plans, s.
    intervals : int
        Collocation intervals of the fast re-planner (the engine re-plans on the design plan's
        mesh, :data:`~aeroassist.guidance.engine_guide.DESIGN_OPTS`).
    density_terms : int
        Terms of the fitted density model (1 = a factor; 2 = factor and altitude gradient).
    density_prior : float
        Weight of the estimator's prior on the altitude terms (see :class:`DensityEstimator`);
        0.1 keeps the gradient fitted to the first seconds of the descent from swinging with the
        random profile (on 50 dispersed flights, seed 2024: 57 failed re-plans of 3231 and an
        rms dV2 error of 1.1 m/s, against 83 and 1.3 m/s with 1e-3, 40 and 1.4 m/s with 0.3).
    between : {"schedule", "costate"}
        What is flown between updates (module docstring).
    min_time_to_go_s : float
        No re-plan when the plan has less than this left to the exit, s.
    max_iter, homotopy_budget : int
        Newton iterations per attempt, and per homotopy (see ``Replanner.solve`` and
        :func:`~aeroassist.solvers.engine.replan_engine`); ``max_iter`` defaults to 30 for the
        engine and 10 for the fast re-planner (the values their failure rates were measured
        with, benchmarks/README.md).
    replanner : {"engine", "fast"}
        The re-planner: the compiled engine (:mod:`aeroassist.guidance.engine_guide`, the
        default: the Radau collocation of :mod:`aeroassist.solvers.engine`, exact), or the
        Hermite-Simpson :class:`~aeroassist.solvers.fast.Replanner` (a cross-check; its J is
        ~1e-4 off and more of its updates fail).
    heating_limit : float or None
        Hold the peak heating rate under ``heating_limit`` times the design's peak as the
        vehicle sees it (:func:`~aeroassist.guidance.truth.design_heating`), less
        ``heating_margin`` (a fraction of the limit): the heat-rate limiter of
        :mod:`aeroassist.guidance.engine_guide` raises C_L above the plan's when the estimated
        heating rate would cross the cap.  None (the default): the plan alone.  Engine only,
        with ``between="schedule"`` (the co-state feedback is flown unlimited).  The estimate
        assumes the design's world: a rotating design (``design(..., rotating=True)``) for the
        full truth, a non-rotating one for the planar truth.
    heating_margin : float
        The limiter's cap is ``heating_limit (1 - heating_margin)`` times the design's peak (the
        margin covers the estimate's error: the drag-fitted density and the navigation).
    heating_estimate : {"measured", "fit"}
        The limiter's density: ``"measured"`` (default) the latest measured drag, handed over by
        the truth every ``heating_measure_interval_s`` and carried to the current altitude by a
        line fitted to the last 2 s of measurements; ``"fit"`` the density estimator's fit,
        refreshed at the re-plans only (the limiter before session 5: on seed 7 sample 227 the
        true density rises from 0.58 to 0.85 x between 100 and 95 km within one update and the
        flight peaks at 1.136 x the design's; measured: 1.017 x, cap 1.012 x).
    heating_measure_interval_s : float
        How often the truth hands the drag measurements to the limiter, s (its segments; a
        vehicle's accelerometers are continuous).  1 s: 0.5 s gave the same peaks on the
        failing samples (benchmarks/README.md).
    """

    update_interval_s: float = 5.0
    intervals: int = 40
    density_terms: int = 2
    density_prior: float = 0.1
    between: str = "schedule"
    min_time_to_go_s: float = 5.0
    max_iter: int | None = None
    homotopy_budget: int = 40
    replanner: str = "engine"
    heating_limit: float | None = None
    heating_margin: float = 0.08
    heating_estimate: str = "measured"
    heating_measure_interval_s: float = 1.0
    name: ClassVar[str] = "closed-loop"

    def __post_init__(self) -> None:
        if not self.update_interval_s > 0:
            raise ValueError(f"update_interval_s = {self.update_interval_s!r}: must be > 0")
        if self.between not in ("schedule", "costate"):
            raise ValueError(f"between = {self.between!r}: must be 'schedule' or 'costate'")
        if int(self.density_terms) != self.density_terms or not 1 <= self.density_terms <= 4:
            raise ValueError(f"density_terms = {self.density_terms!r}: must be 1..4")
        if self.replanner not in ("fast", "engine"):
            raise ValueError(f"replanner = {self.replanner!r}: must be 'engine' or 'fast'")
        if self.max_iter is None:  # the re-planner's own default (frozen: set once here)
            object.__setattr__(self, "max_iter", 30 if self.replanner == "engine" else 10)
        if int(self.max_iter) != self.max_iter or self.max_iter < 1:
            raise ValueError(f"max_iter = {self.max_iter!r}: must be an integer >= 1")
        if self.heating_limit is not None:
            if not 0.5 <= self.heating_limit <= 10.0:
                raise ValueError(f"heating_limit = {self.heating_limit!r}: must be in [0.5, 10] "
                                 f"or None")
            if self.replanner != "engine":
                raise ValueError("heating_limit: only with replanner='engine'")
        if not 0.0 <= self.heating_margin < 0.5:
            raise ValueError(f"heating_margin = {self.heating_margin!r}: must be in [0, 0.5)")
        if self.heating_estimate not in ("measured", "fit"):
            raise ValueError(f"heating_estimate = {self.heating_estimate!r}: must be "
                             f"'measured' or 'fit'")
        if not 0.05 <= self.heating_measure_interval_s <= 60.0:
            raise ValueError(f"heating_measure_interval_s = {self.heating_measure_interval_s!r}:"
                             f" must be in [0.05, 60] s")

    def guide(self, ctx: GuidanceContext) -> Guide:
        """The guide of one flight (re-planning from the current state)."""
        if self.replanner == "engine":
            from .engine_guide import EngineClosedLoopGuide

            return EngineClosedLoopGuide(ctx, self)
        return _ClosedLoopGuide(ctx, self)

    def describe(self) -> dict:
        """The law and its options, as stored with a Monte Carlo run."""
        out = {"law": self.name, "update_interval_s": self.update_interval_s,
               "intervals": self.intervals, "density_terms": self.density_terms,
               "density_prior": self.density_prior,
               "between": self.between, "min_time_to_go_s": self.min_time_to_go_s,
               "max_iter": self.max_iter, "homotopy_budget": self.homotopy_budget,
               "replanner": self.replanner}
        if self.heating_limit is not None:  # (absent: the stores made before it still match)
            out.update(heating_limit=self.heating_limit, heating_margin=self.heating_margin,
                       heating_estimate=self.heating_estimate)
            if self.heating_estimate == "measured":
                out["heating_measure_interval_s"] = self.heating_measure_interval_s
        return out


def law_from_name(name: str, **options):
    """The law called ``name`` (one of :data:`LAW_NAMES`) with its options."""
    laws = {"open-loop": OpenLoop, "stored": StoredTrajectories, "closed-loop": ClosedLoop}
    if name not in laws:
        raise ValueError(f"law = {name!r}: must be one of {', '.join(LAW_NAMES)}")
    return laws[name](**options)


# -- per-process context -------------------------------------------------------------------------
class GuidanceContext:
    """The heavy, reusable objects of a law on one design (built once per process).

    Attributes
    ----------
    design : GuidanceDesign
    schedule : EnergySchedule
        The nominal C_L(e).
    replanner : Replanner or None
        The compiled re-planner (closed loop).
    nominal_plan : Plan or None
        The nominal pass on the re-planner's grid (the warm start of a flight's first plan).
    """

    def __init__(self, design: GuidanceDesign, law) -> None:
        self.design = design
        self.law = law
        self.problem = design.plan_problem  # the energy model planned with
        self.mu = self.problem.earth.mu_km3_s2
        self.rE = self.problem.earth.radius_km
        self.schedule = EnergySchedule(design.e, design.C_L, kind="cubic")
        self.replanner = None
        self.nominal_plan = None
        if isinstance(law, ClosedLoop) and law.replanner == "fast":
            R = Replanner(self.problem, intervals=law.intervals, n_params=law.density_terms)
            ct = CostateTrajectory(self.problem, design.e, design.Z)
            grid = R.grid_from_plan(self.problem.e1, e_plan=design.e, t_plan=design.t)
            x0 = (self.problem.entry.speed_km_s, self.problem.entry.gamma_rad)
            res = R.solve(self.problem.e1, x0, ct, grid=grid, exit="exact", max_iter=30)
            if not res.converged:
                raise RuntimeError(f"closed loop: the nominal plan did not converge on the "
                                   f"re-planner's grid ({res.message})")
            self.replanner, self.nominal_plan = R, res.plan
        self.table = self.table_splines = None
        if isinstance(law, StoredTrajectories):
            t = design.table
            if t is None or tuple(t.biases.tolist()) != tuple(sorted(law.biases)) \
                    or t.e.size != law.points:
                raise ValueError("stored law: the design has no table for these biases/points "
                                 "(make it with design(..., table_biases=law.biases))")
            self.table = t
            self.table_splines = [CubicSpline(t.e, t.C_L[j]) for j in range(t.biases.size)]


_CONTEXTS = BoundedCache()


def context(design: GuidanceDesign, law) -> GuidanceContext:
    """The cached :class:`GuidanceContext` of (design, law) in this process."""
    return _CONTEXTS.get((design.fingerprint, law), lambda: GuidanceContext(design, law))


# -- guides ---------------------------------------------------------------------------------------
class Guide:
    """The guidance of one flight.  The truth simulation calls :meth:`start` at entry,
    :meth:`control` inside the integrator, :meth:`measure` with the drag measurements of each
    segment and :meth:`update` every ``update_interval_s``."""

    update_interval_s: float | None = None

    def __init__(self, ctx: GuidanceContext) -> None:
        self.ctx = ctx
        self.records: list[UpdateRecord] = []
        self._mu = ctx.mu

    def energy(self, r: float, V: float) -> float:
        """The energy e = mu/r - V^2/2 (eqs. 16, 18), km^2/s^2."""
        return self._mu / r - 0.5 * V * V

    def start(self, t: float, r: float, V: float, gamma: float) -> None:
        """Called once at entry."""

    def measure(self, t, r, V, C_L, drag_accel) -> None:
        """Drag measurements (arrays): navigated r, V, the flown C_L and the measured D/m."""

    def update(self, t: float, r: float, V: float, gamma: float) -> None:
        """A guidance update at time ``t``."""

    def control(self, t: float, x) -> float:
        """C_L at time ``t`` and planar state ``x = (r, V, gamma)``."""
        raise NotImplementedError


class _OpenLoopGuide(Guide):
    def __init__(self, ctx: GuidanceContext) -> None:
        super().__init__(ctx)
        self._sched = ctx.schedule

    def control(self, t, x):
        return float(self._sched(self._mu / x[0] - 0.5 * x[1] * x[1]))


class _StoredGuide(Guide):
    def __init__(self, ctx: GuidanceContext, law: StoredTrajectories) -> None:
        super().__init__(ctx)
        self.law = law
        self.update_interval_s = law.update_interval_s
        self._splines = ctx.table_splines
        self._est = DensityEstimator(ctx.problem, terms=1)
        self._set_bias(1.0)

    def _set_bias(self, bias: float) -> None:
        self._bias = bias
        self._row, self._w = self.ctx.table.weights(bias)

    def measure(self, t, r, V, C_L, drag_accel):
        self._est.add(t, r, V, C_L, drag_accel)

    def update(self, t, r, V, gamma):
        started = time.perf_counter()
        P = self._est.params(t)
        self._set_bias(float(math.exp(P[0])))
        self.records.append(UpdateRecord(
            t=float(t), e=self.energy(r, V), altitude_km=float(r - self.ctx.rE),
            params=(float(P[0]),), density_factor=self._bias,
            time_s=time.perf_counter() - started))

    def control(self, t, x):
        e = self._mu / x[0] - 0.5 * x[1] * x[1]
        e = min(max(e, self.ctx.table.e[0]), self.ctx.table.e[-1])
        j, w = self._row, self._w
        return float((1.0 - w) * self._splines[j](e) + w * self._splines[j + 1](e))


class _ClosedLoopGuide(Guide):
    def __init__(self, ctx: GuidanceContext, law: ClosedLoop) -> None:
        super().__init__(ctx)
        self.law = law
        self.update_interval_s = law.update_interval_s
        self.R: Replanner = ctx.replanner
        self._est = DensityEstimator(ctx.problem, terms=law.density_terms, h_ref=self.R.h_ref,
                                     h_scale=self.R.h_scale, prior=law.density_prior)
        self.plan = ctx.nominal_plan
        self._modes = ("exact", "penalty")
        self._set_plan(self.plan)

    # the plan's C_L(e), sampled on the nodes and three points inside each interval
    def _set_plan(self, plan) -> None:
        self.plan = plan
        u = np.linspace(0.0, 1.0, 5)[:-1]
        e = np.append((plan.e[:-1, None] + np.diff(plan.e)[:, None] * u).ravel(), plan.e[-1])
        self._e = e
        self._cl = self.R.control(e, plan.costates(e), plan.params)

    def measure(self, t, r, V, C_L, drag_accel):
        self._est.add(t, r, V, C_L, drag_accel)

    def _replan(self, t, r, V, gamma) -> None:
        e = self.energy(r, V)
        R = self.R
        if e >= R.e2 or self.plan.flight_time_s - self.plan.time(e) < self.law.min_time_to_go_s:
            return
        P = self._est.params(t)
        res = R.solve(e, (V, gamma), self.plan, params=P, exit=self._modes,
                      max_iter=self.law.max_iter, homotopy_budget=self.law.homotopy_budget)
        h = r - self.ctx.rE
        self.records.append(UpdateRecord(
            t=float(t), e=float(e), altitude_km=float(h), params=tuple(float(x) for x in P),
            density_factor=float(self._est.factor(P, h)), converged=res.converged,
            status=int(res.status), message=res.message, nit=res.nit, residual=res.residual,
            exit_mode=res.exit, steps=res.steps, kept_last_plan=not res.converged,
            time_s=res.time_s))
        if res.converged:
            # try first, next time, the way of imposing the exit that worked
            self._modes = (res.exit, *(m for m in ("exact", "penalty") if m != res.exit))
            self._set_plan(res.plan)

    def start(self, t, r, V, gamma):
        self._replan(t, r, V, gamma)

    def update(self, t, r, V, gamma):
        self._replan(t, r, V, gamma)

    def control(self, t, x):
        e = self._mu / x[0] - 0.5 * x[1] * x[1]
        if self.law.between == "schedule":
            return float(np.interp(e, self._e, self._cl))
        z = self.plan.costates([e])
        z[0, 0], z[1, 0] = x[1], x[2]
        return float(self.R.control([e], z, self.plan.params)[0])

