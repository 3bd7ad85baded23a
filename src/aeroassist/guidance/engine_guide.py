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

With ``ClosedLoop(heating_limit=...)`` the C_L flown between re-plans goes through the
:class:`HeatRateLimiter` (a path constraint flown as feedback; the plan's cost weights do not
move its peak).  Its cost is per control evaluation, not per update (~10 microseconds, no
solve).  On 80 dispersed prograde flights (seed 7, navigation errors; the cap 1.1 x 0.92 =
1.012 x the design's peak) it changed the peak of 52 (max 1.102 -> 1.088 x; the one over 1.1 x,
1.102 -> 1.034 x) and the dV2 error by 0.03 +- 0.15 m/s (max 0.87; rms 3.17 -> 3.16 m/s).
(Those figures are of the limiter on the estimator's fit, ``heating_estimate="fit"``.)  The
default limiter reads the density from the latest measured drag instead
(``heating_estimate="measured"``): the truth hands it the measurements every
``heating_measure_interval_s`` (1 s; its segments, not only the 5 s updates), and
:meth:`EngineClosedLoopGuide._local_density` carries the latest to the current altitude.  The
fit is a two-term polynomial over the whole pass refreshed at the updates; a density profile
that steepens within one update (seed 7, sample 227: 0.58 -> 0.85 x between 100 and 95 km)
outruns it.  Measured, seed 7 with navigation errors, prograde, peak / design's as the vehicle
sees it, fit -> measured: sample 227 1.136 -> 1.017, 822 1.107 -> 1.041, 1 1.088 -> 1.034,
890 1.081 -> 1.016 (0.5 s instead of 1 s: 1.017 and 1.041 again, so 1 s).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from .._cache import BoundedCache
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

_DESIGNS = BoundedCache()
_LIMITERS = BoundedCache()

#: The heat-rate limiter's time constants (s): of the heating rate's approach to the cap
#: (:class:`HeatRateLimiter`) and of the flight-path angle's to the limiter's floor.
LIMITER_TAU_Q_S = 2.0
LIMITER_TAU_GAMMA_S = 2.0
#: The window of the limiter's local density fit (:meth:`EngineClosedLoopGuide._local_density`):
#: the measurements of the last LIMITER_WINDOW_S seconds, at most LIMITER_WINDOW_POINTS.
LIMITER_WINDOW_S = 2.0
LIMITER_WINDOW_POINTS = 64


def engine_design(design):
    """The design pass as an engine Solution (cached per design in this process): the engine
    started from the design's own samples (no automatic guess), unverified."""
    return _DESIGNS.get(design.fingerprint, lambda: _solve_design(design))


def _solve_design(design):
    """:func:`engine_design`'s solve (not cached)."""
    sol = solve_engine(design.plan_problem, design, opts=DESIGN_OPTS, verify=False, throw=False)
    if not sol.success:
        # the 10-interval first mesh is too coarse for some designs (measured: the bank
        # channel's plan with C_L in [-0.9, 0.9] fails on it and converges from 40)
        sol = solve_engine(design.plan_problem, design, opts=FALLBACK_OPTS, verify=False,
                           throw=False)
    if not sol.success:
        raise RuntimeError(f"closed loop (engine): the design pass did not converge on the "
                           f"engine ({sol.message})")
    return sol


def with_density_factor(problem, k: float):
    """``problem`` with its density multiplied by ``k``, as one pure density factor on the base
    model (the engine's run-time input, :func:`~aeroassist.solvers.engine.split_density`): the
    rotating design's model already carries one (:func:`~.design.rotating_model`)."""
    atm = problem.atmosphere
    if isinstance(atm, PerturbedAtmosphere) and atm.scale_height_error == 0.0 \
            and atm.profile_rms == 0.0:
        return problem.replace(atmosphere=PerturbedAtmosphere(
            atm.base, density_bias=atm.density_bias * k))
    return problem.replace(atmosphere=PerturbedAtmosphere(atm, density_bias=k))


class HeatRateLimiter:
    """Hold the heating rate under a cap by raising C_L above the plan's (the closed loop's
    ``heating_limit``).

    The energy model's optimum minimises ``c1 int qdot^2 dt`` (eq. 30); its weights do not move
    its peak (measured, report case, c2bar 1 -> 0.2: peak 83.776 -> 83.774 W/cm^2), so the
    limit is a path constraint, flown the way entry guidance flies a heat-rate limit: from the
    estimated heating rate ``qhat`` and (29), ``d ln qdot / dt = -V sin(gamma) / (2 H) + 3
    Vdot / V``; asking ``qhat`` to approach the cap ``qc`` no faster than ``ln(qc / qhat) /
    tau_q`` (the deceleration's term left out: conservative) bounds the flight-path angle from
    below, ``sin(gamma_min) = -2 H ln(qc / qhat) / (V tau_q)``, and the lift that brings
    gamma to it in ``tau_gamma`` (eq. 5, planar) is
    ``L/m = V (gamma_min - gamma) / tau_gamma + (g - V^2 / r) cos(gamma)``.  The command is
    ``max(C_L plan, L/m / (qbar S_bar))``, continuous: far below the cap gamma_min is far below
    gamma and the plan's C_L is flown.  The estimate is the planning model's: the density at the
    drag-fitted factor ``k(h)`` and, over the rotating Earth, the truth's rate is ``(V_rel/V)^2``
    times the model's (the model's dynamic pressure is the relative flow's, :func:`~.design.
    rotating_model`), the factor taken along the design's ground track.
    """

    def __init__(self, design, cap_w_cm2: float) -> None:
        from .truth import design_heating

        problem = design.plan_problem
        self.cap = float(cap_w_cm2)
        # the limiter flies C_L up to the vehicle's bound, never past it (unbounded: inf)
        hi = problem.vehicle.C_L_max
        self.cl_max = math.inf if hi is None else float(hi)
        self.mu = problem.earth.mu_km3_s2
        self.S_bar = problem.vehicle.S_bar_km2_kg
        self.rE = problem.earth.radius_km
        self._heating = problem.heating
        self._dh = (problem.top_radius_km - self.rE) / 8000.0  # 16 m
        self._lrho = np.log(np.asarray(problem.atmosphere.density(
            self._dh * np.arange(8001)), float)).tolist()
        h = design_heating(design)
        # f(e) on a uniform energy grid and log rho(h) on a uniform altitude grid, interpolated
        # by hand: the limiter runs in every control evaluation of the integrator
        self._e0, self._de = float(design.e[0]), float(design.e[-1] - design.e[0]) / 1000.0
        grid = self._e0 + self._de * np.arange(1001)
        self._f = (np.ones(1001) if design.model is None  # the design's own world
                   else np.interp(grid, design.e, (h.V_relative / h.V) ** 2)).tolist()
        # the local density scale height at the design's heating peak (the limiter's H)
        i = int(np.argmax(h.qdot_relative))
        hp = float(problem.earth.mu_km3_s2 / (design.e[i] + 0.5 * design.V[i] ** 2)
                   - problem.earth.radius_km)
        atm = problem.atmosphere
        self.H = float(-atm.density(hp) / atm.density_gradient(hp))
        self.reference_w_cm2 = h.peak_relative_w_cm2

    def heat_rate(self, r: float, V: float, k: float) -> tuple[float, float]:
        """(estimated heating rate of the truth, W/cm^2; the model's density, kg/km^3) at the
        inertial (r, V) and density factor k."""
        rho = math.exp(_lerp(self._lrho, (r - self.rE) / self._dh))
        f = _lerp(self._f, (self.mu / r - 0.5 * V * V - self._e0) / self._de)
        return float(self._heating.rate(k * rho, V)) * f, rho

    def command(self, r: float, V: float, gamma: float, k: float, cl_plan: float) -> float:
        """C_L: the plan's, or the limiter's when it is larger, never above the vehicle's
        ``C_L_max`` (the plan's own C_L is within the bounds)."""
        qhat, rho = self.heat_rate(r, V, k)
        x = -2.0 * self.H * math.log(self.cap / qhat) / (V * LIMITER_TAU_Q_S)
        if x <= -1.0:
            return cl_plan
        g_min = math.asin(min(x, 1.0))
        lm = V * (g_min - gamma) / LIMITER_TAU_GAMMA_S \
            + (self.mu / (r * r) - V * V / r) * math.cos(gamma)
        cl = lm / (0.5 * k * rho * V * V * self.S_bar)
        # within the bounds: the plan's C_L already is (it is solved with them)
        return max(cl_plan, min(cl, self.cl_max))


def _lerp(values: list, x: float) -> float:
    """values at the fractional index x (linear; the end values outside)."""
    n = len(values) - 1
    if x <= 0.0:
        return values[0]
    if x >= n:
        return values[n]
    i = int(x)
    w = x - i
    return values[i] + w * (values[i + 1] - values[i])


def heat_rate_limiter(design, limit: float, margin: float) -> HeatRateLimiter:
    """The cached :class:`HeatRateLimiter` of a design, cap ``limit (1 - margin)`` times its
    peak as the vehicle sees it."""
    def build() -> HeatRateLimiter:
        from .truth import design_heating

        ref = design_heating(design).peak_relative_w_cm2
        return HeatRateLimiter(design, limit * (1.0 - margin) * ref)

    return _LIMITERS.get((design.fingerprint, limit, margin), build)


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
        self._Pl = [0.0] * law.density_terms
        self._limiter = None if law.heating_limit is None else heat_rate_limiter(
            ctx.design, law.heating_limit, law.heating_margin)
        self.limited = 0  # control evaluations where the limiter's C_L was flown
        # the limiter's own density: the latest measured drag (law.heating_estimate), handed
        # over by the truth every measure_interval_s; None until the first measurement
        self.measure_interval_s = None
        self._local = None
        if self._limiter is not None and law.heating_estimate == "measured":
            self.measure_interval_s = law.heating_measure_interval_s
        self._set_plan(engine_design(ctx.design))

    def _set_plan(self, sol) -> None:
        self.plan = sol
        tr = sol.trajectory
        self._e, self._cl, self._t = tr["e"], tr["C_L"], tr["t"]

    def measure(self, t, r, V, C_L, drag_accel):
        """Drag measurements for the density estimator (and the heat-rate limiter's local
        density, :meth:`_local_density`)."""
        self._est.add(t, r, V, C_L, drag_accel)
        if self.measure_interval_s is not None:
            self._local_density()

    def _local_density(self) -> None:
        """The limiter's log density factor at the latest measurement and its altitude slope:
        a straight line ``log k = a + s (h - h_last)`` fitted to the measurements of the last
        :data:`LIMITER_WINDOW_S` seconds (the accelerometer noise, 10 micro-g against >= 0.05 g,
        is averaged over them; the slope is the local d ln rho/dh the fit over the whole pass
        cannot follow), the fit's slope while they span less than 0.1 km."""
        t, h, y = self._est.latest(LIMITER_WINDOW_POINTS)
        if t.size == 0:
            return
        keep = t >= t[-1] - LIMITER_WINDOW_S
        t, h, y = t[keep], h[keep], y[keep]
        dh = h - h[-1]
        P = self._Pl
        slope = sum(j * p * ((h[-1] - self._est.h_ref) / self._est.h_scale) ** (j - 1)
                    for j, p in enumerate(P) if j) / self._est.h_scale
        if t.size >= 3 and float(np.ptp(h)) > 0.1:
            A = np.vstack([np.ones_like(dh), dh]).T
            a, slope = (float(v) for v in np.linalg.lstsq(A, y, rcond=None)[0])
        else:
            a = float(np.mean(y - slope * dh))
        self._local = (a, slope, float(h[-1]))

    def _replan(self, t, r, V, gamma) -> None:
        e = self.energy(r, V)
        problem = self.ctx.problem
        if e >= problem.e2 or self._t[-1] - np.interp(e, self._e, self._t) \
                < self.law.min_time_to_go_s:
            return
        P = self._est.params(t)
        self._Pl = [float(p) for p in P]
        h = r - self.ctx.rE
        k = float(self._est.factor(P, h))
        started = time.perf_counter()
        q = with_density_factor(problem, k)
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
            cl = float(np.interp(e, self._e, self._cl))
            if self._limiter is None:
                return cl
            loc = self._local
            if loc is None:
                # the estimator's factor k(h) (DensityEstimator.factor, inline)
                xi = (x[0] - self.ctx.rE - self._est.h_ref) / self._est.h_scale
                k = math.exp(sum(p * xi ** j for j, p in enumerate(self._Pl)))
            else:  # the latest measured factor, carried to the current altitude
                k = math.exp(loc[0] + loc[1] * (x[0] - self.ctx.rE - loc[2]))
            c = self._limiter.command(x[0], x[1], x[2], k, cl)
            self.limited += c > cl
            return c
        g = self.plan.extra["engine"]
        Pp, D = g["P"], g["D"]
        z = self.plan.extra["costate_of_e"](e)
        z[0], z[1] = x[1], x[2]
        s = np.array([min(max((e - Pp[2]) / Pp[3], 0.0), 1.0)])
        return float(self._fn.lite(s, (z / D)[:, None], Pp)[2][0])
