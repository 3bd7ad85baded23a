"""The truth simulation: a guided pass through an atmosphere that is not the forecast.

The vehicle flies the time-domain equations -- the planar (7)-(9) or the full (1)-(6) over the
rotating Earth, from :func:`~aeroassist.dynamics.time_domain.time_functions` of the *true*
problem (:func:`~aeroassist.guidance.dispersions.truth_problem`: perturbed atmosphere and drag
polar, true entry state) -- with the C_L its guidance commands (or, with bank-angle control,
:mod:`.bank`, at the trimmed C_L and the bank angle that gives the commanded vertical lift).
The guidance sees only what a
vehicle measures: its navigated state (perfect navigation: the true r, V, gamma) and its drag
acceleration D/m, sampled at every integrator step (at least once a second).

**Frames.**  The full equations integrate the Earth-relative state (the aerodynamic forces,
heating and load follow the velocity relative to the rotating atmosphere).  The vehicle enters at
the de-orbit ellipse's *inertial* state at the top of the atmosphere, in the orbit plane of
``problem.orbits``, converted to Earth-relative (:func:`~aeroassist.orbits.entry_state`); the
guidance is given the *inertial* ``(r, V, gamma)`` (its energy model is posed in the
non-rotating orbit plane, so the report's exit state (28) is an inertial target), and the exit
orbit -- apogee, ΔV2, inclination -- is computed from the inertial exit velocity
(:func:`~aeroassist.orbits.exit_orbit`).  The planar equations (7)-(9) do not rotate: there the
two frames are one.

The pass is integrated (DOP853) in segments between guidance updates; it ends when the vehicle
leaves the atmosphere (the top radius, climbing), falls below ``floor_altitude_km`` (an
"impact": below it the vehicle is lost -- the open loop at +15 % density crosses 60 km at
3.6 km/s, -47 deg and 79 g), or at ``t_max_s``.  An exit faster than the target speed by more
than ``skip_margin_km_s`` is a skip-out (its apogee is hundreds of km above the target orbit).
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from ..dynamics.time_domain import aerodynamics, full_rates, planar_rates, time_functions
from ..frames import SphericalState, great_circle, inertial_rvg, to_inertial, to_relative
from ..models.atmosphere import PerturbedAtmosphere
from ..models.vehicle import Vehicle
from ..orbits import entry_state, exit_orbit
from ..solvers.fast import VMFunction, compile_functions
from .bank import BankControl, ReversalLogic, out_of_plane_angle, plane_normal
from .design import GuidanceDesign
from .dispersions import NOMINAL, Dispersion, truth_problem
from .laws import UpdateRecord, context
from .navigation import DRAG_THRESHOLD_KM_S2

#: Outcomes of a pass ("diverged": the truth integration failed -- the commanded C_L made the
#: equations too stiff to integrate; counted apart, never silently).
OUTCOMES = ("exit", "skip", "impact", "timeout", "diverged")


@dataclass(frozen=True, slots=True)
class TruthSettings:
    """Settings of the truth simulation.

    Parameters
    ----------
    model : {"planar", "full"}
        Equations (7)-(9), or (1)-(6) over the rotating Earth from the entry point of the orbit
        plane (with lift control the bank angle is 0: the lift in the vertical plane of the
        Earth-relative velocity; see ``control``).
    floor_altitude_km : float
        Below this altitude the pass is an impact, km.
    skip_margin_km_s : float
        An exit faster than the target exit speed by more than this is a skip-out, km/s.
    t_max_s : float
        Time limit, s.
    rtol, atol, max_step_s : float
        Integrator settings (the measurement rate is at least 1/max_step_s).
    trajectory_step_s : float
        Spacing of the samples kept for plots, s.
    control : BankControl or None
        None (default): the vehicle flies the commanded C_L (bank angle 0).  A
        :class:`~aeroassist.guidance.bank.BankControl`: it flies ``C_L_trim`` and the bank angle
        (rate- and acceleration-limited) that gives the commanded vertical lift, with bank
        reversals (the full model only).
    """

    model: str = "planar"
    floor_altitude_km: float = 50.0
    skip_margin_km_s: float = 0.1
    t_max_s: float = 2000.0
    rtol: float = 1e-10
    atol: float = 1e-10
    max_step_s: float = 1.0
    trajectory_step_s: float = 2.0
    control: BankControl | None = None

    def __post_init__(self) -> None:
        if self.model not in ("planar", "full"):
            raise ValueError(f"model = {self.model!r}: must be 'planar' or 'full'")
        if self.control is not None and self.model != "full":
            raise ValueError("control = bank: needs model = 'full' (the planar equations (7)-(9) "
                             "have no heading to bank into)")
        if not self.t_max_s > 0 or not self.max_step_s > 0 or not self.trajectory_step_s > 0:
            raise ValueError("t_max_s, max_step_s and trajectory_step_s must be > 0")

    @property
    def control_name(self) -> str:
        """``"lift"`` (C_L commanded) or ``"bank"``."""
        return "lift" if self.control is None else self.control.name


@dataclass(frozen=True)
class FlightResult:
    """One guided pass.

    ``outcome`` is one of :data:`OUTCOMES`.  Exit figures (NaN unless the vehicle left the
    atmosphere): ``exit_V_error`` (km/s) and ``exit_gamma_error`` (rad) against the target exit
    state, ``apogee_altitude_km`` of the exit orbit and ``delta_v2_km_s`` to circularise there
    (``delta_v2_error_km_s`` against the nominal pass's).  ``peak_qdot_w_cm2``, ``peak_load_g``
    and ``min_altitude_km`` are over the whole pass.  ``updates`` are the guidance's records;
    ``trajectory`` holds ``t, altitude_km, V, gamma, C_L`` sampled every
    ``trajectory_step_s``.  ``wall_time_s`` is the wall-clock time of the flight.

    ``frame`` is the frame of every V and gamma above ("inertial": the guidance's; the planar
    truth does not rotate).  ``exit_inertial`` is the exit orbit
    (:class:`~aeroassist.orbits.ExitOrbit` as a dict: radius, speed, angle, heading, latitude,
    apogee, ΔV2, inclination) and ``exit_relative`` the Earth-relative exit state (the full
    truth; the trajectory's ``V_relative, gamma_relative`` too), both empty unless the vehicle
    left the atmosphere.

    ``control`` is ``"lift"`` or ``"bank"``; ``reversals`` counts the bank reversals,
    ``target_inclination_deg`` is the orbit plane's (the exit inclination error is against it);
    ``max_bank_rate_deg_s`` and ``max_bank_accel_deg_s2`` are the largest |sigma_dot| and
    |sigma_ddot| flown (0 with lift control).
    """

    law: str
    dispersion: Dispersion
    outcome: str
    flight_time_s: float
    exit_altitude_km: float
    exit_V_km_s: float
    exit_gamma_rad: float
    exit_V_error: float
    exit_gamma_error: float
    apogee_altitude_km: float
    delta_v2_km_s: float
    delta_v2_error_km_s: float
    peak_qdot_w_cm2: float
    peak_load_g: float
    min_altitude_km: float
    max_abs_C_L: float
    updates: list[UpdateRecord] = field(default_factory=list)
    trajectory: dict = field(default_factory=dict)
    wall_time_s: float = 0.0
    frame: str = "inertial"
    exit_inertial: dict = field(default_factory=dict)
    exit_relative: dict = field(default_factory=dict)
    control: str = "lift"
    reversals: int = 0
    target_inclination_deg: float = math.nan
    max_bank_rate_deg_s: float = 0.0
    max_bank_accel_deg_s2: float = 0.0

    @property
    def exit_inclination_error_deg(self) -> float:
        """Exit inclination minus the orbit plane's, deg (NaN if no exit)."""
        return self.exit_inclination_deg - self.target_inclination_deg

    @property
    def exit_inclination_deg(self) -> float:
        """Inclination of the exit orbit from the inertial exit velocity, deg (NaN if none)."""
        return float(self.exit_inertial.get("inclination_deg", math.nan))

    @property
    def update_count(self) -> int:
        """Number of guidance updates."""
        return len(self.updates)

    @property
    def failed_updates(self) -> int:
        """Number of guidance updates that did not converge (the last good plan was kept)."""
        return sum(1 for u in self.updates if not u.converged)

    def summary(self) -> dict:
        """The scalar figures (JSON-ready; NaN stays NaN)."""
        it = [u.nit for u in self.updates]
        times = [u.time_s for u in self.updates]
        return {
            "law": self.law,
            "outcome": self.outcome,
            "flight_time_s": self.flight_time_s,
            "exit_altitude_km": self.exit_altitude_km,
            "exit_V_km_s": self.exit_V_km_s,
            "exit_gamma_rad": self.exit_gamma_rad,
            "exit_V_error": self.exit_V_error,
            "exit_gamma_error": self.exit_gamma_error,
            "apogee_altitude_km": self.apogee_altitude_km,
            "delta_v2_km_s": self.delta_v2_km_s,
            "delta_v2_error_km_s": self.delta_v2_error_km_s,
            "peak_qdot_w_cm2": self.peak_qdot_w_cm2,
            "peak_load_g": self.peak_load_g,
            "min_altitude_km": self.min_altitude_km,
            "max_abs_C_L": self.max_abs_C_L,
            "updates": len(self.updates),
            "failed_updates": self.failed_updates,
            "median_update_iterations": float(np.median(it)) if it else math.nan,
            "median_update_time_s": float(np.median(times)) if times else math.nan,
            "wall_time_s": self.wall_time_s,
            "frame": self.frame,
            "exit_inclination_deg": self.exit_inclination_deg,
            "exit_inclination_error_deg": self.exit_inclination_error_deg,
            "control": self.control,
            "reversals": self.reversals,
            "max_bank_rate_deg_s": self.max_bank_rate_deg_s,
            "max_bank_accel_deg_s2": self.max_bank_accel_deg_s2,
        }


class _ParametricPerturbation:
    """Duck-types :class:`PerturbedAtmosphere` so that its ``density_expr`` -- the one
    definition -- is built with the dispersion as CasADi symbols (bias, scale-height error,
    reference altitude and the profile's modes), so the truth's equations are compiled once and
    every flight only sets their parameters."""

    density_expr = PerturbedAtmosphere.density_expr
    profile_expr = PerturbedAtmosphere.profile_expr

    def __init__(self, base, bias, scale_height_error, reference_altitude_km, modes) -> None:
        self.base = base
        self.density_bias = bias
        self.scale_height_error = scale_height_error
        self.reference_altitude_km = reference_altitude_km
        self._modes = modes
        self.top_altitude_km = base.top_altitude_km


class _ParametricVehicle:
    """Duck-types :class:`Vehicle` with symbolic C_D0 and K (its ``drag_coefficient``, eq. 11)."""

    drag_coefficient = Vehicle.drag_coefficient

    def __init__(self, C_D0, K, S_bar_km2_kg) -> None:
        self.C_D0, self.K, self.S_bar_km2_kg = C_D0, K, S_bar_km2_kg


class TruthEquations:
    """The time-domain equations of a dispersed problem, compiled once per (problem, modes).

    ``planar_rates``, ``full_rates`` and ``aerodynamics`` of :mod:`~aeroassist.dynamics` are
    evaluated on a stand-in problem whose atmosphere and drag polar take the dispersion as
    run-time parameters ``p = (bias, scale-height error, reference altitude, C_D0, K, then
    (amplitude, wavelength, phase) of each profile mode)``; :meth:`parameters` reads them from
    the true problem.  The right-hand sides are compiled C (CasADi's own calls cost ~60 us each,
    most of a flight); without a compiler they run in CasADi's virtual machine.
    """

    def __init__(self, problem, n_modes: int) -> None:
        self.n_modes = int(n_modes)
        p = ca.SX.sym("p", 5 + 3 * self.n_modes)
        modes = tuple((p[5 + 3 * j], p[6 + 3 * j], p[7 + 3 * j]) for j in range(self.n_modes))
        atm = _ParametricPerturbation(problem.atmosphere, p[0], p[1], p[2], modes)
        veh = _ParametricVehicle(p[3], p[4], problem.vehicle.S_bar_km2_kg)
        stand_in = SimpleNamespace(earth=problem.earth, atmosphere=atm, vehicle=veh,
                                   heating=problem.heating)
        r, V, g, C_L = (ca.SX.sym(n) for n in ("r", "V", "gamma", "C_L"))
        x6 = ca.SX.sym("x", 6)
        u2 = ca.SX.sym("u", 2)  # (C_L, bank angle): bank 0 is the lift-control case
        planar = ca.Function("truth_planar", [ca.vertcat(r, V, g), C_L, p],
                             [ca.vertcat(*planar_rates(stand_in, r, V, g, C_L))])
        full = ca.Function("truth_full", [x6, u2, p],
                           [ca.vertcat(*full_rates(stand_in, x6, u2[0], u2[1]))])
        a = aerodynamics(stand_in, r, V, C_L)
        self.path = ca.Function("truth_path", [r, V, C_L, p],
                                [a["altitude"], a["qdot"], a["load_g"], a["D_m"]])
        try:
            self.planar, self.full = compile_functions((planar, full), "truth")
            self.backend = "compiled C"
        except (OSError, RuntimeError, AttributeError, subprocess.CalledProcessError):
            self.planar, self.full = VMFunction(planar), VMFunction(full)
            self.backend = "virtual machine"

    def parameters(self, truth) -> np.ndarray:
        """``p`` of a true problem (its atmosphere a :class:`PerturbedAtmosphere` of the design
        problem's, or that atmosphere itself)."""
        atm = truth.atmosphere
        p = np.zeros(5 + 3 * self.n_modes)
        p[5 + 1::3] = 1.0  # wavelengths of absent modes: any non-zero value
        if isinstance(atm, PerturbedAtmosphere):
            p[0], p[1], p[2] = atm.density_bias, atm.scale_height_error, atm.reference_altitude_km
            modes = atm._modes  # the drawn (amplitude, wavelength, phase) of the profile
            if len(modes) > self.n_modes:
                raise ValueError(f"{len(modes)} profile modes: the equations have "
                                 f"{self.n_modes}")
            for j, m in enumerate(modes):
                p[5 + 3 * j: 8 + 3 * j] = m
        else:
            p[0], p[2] = 1.0, 100.0
        p[3], p[4] = truth.vehicle.C_D0, truth.vehicle.K
        return p


_EQUATIONS: dict = {}


def truth_equations(problem, n_modes: int = 8) -> TruthEquations:
    """The cached :class:`TruthEquations` of ``problem`` in this process (the orbit plane is
    not in the equations: problems that differ only there share them)."""
    plane_free = problem.replace(orbits=dataclasses.replace(
        problem.orbits, inclination_rad=0.0, entry_latitude_rad=0.0, entry_ascending=True))
    key = (plane_free, int(n_modes))
    eq = _EQUATIONS.get(key)
    if eq is None:
        eq = _EQUATIONS[key] = TruthEquations(plane_free, n_modes)
    return eq


class _Rhs:
    """``f(t, x)`` of one flight for solve_ivp: the compiled right-hand side on fixed buffers.

    With a ``bank`` control (:class:`~aeroassist.guidance.bank.BankControl`, the full model)
    the state carries the bank angle and its rate after the six of (1)-(6); the vehicle flies
    ``C_L_trim`` at that bank angle, whose command is ``sign * arccos(C_L / C_L_trim)`` for the
    guidance's C_L, ``sign`` the reversal logic's (constant within a segment).
    """

    def __init__(self, fn, n: int, p: np.ndarray, control, omega: float = 0.0,
                 bank=None, logic=None, vehicle=None) -> None:
        self.x = np.zeros(n, order="F")
        self.u = np.zeros(2 if n == 6 else 1, order="F")
        self.p = np.asfortranarray(p, dtype=float)
        self.out = np.zeros(n, order="F")
        self.control = control
        self.full = n == 6
        self.omega = float(omega)
        self.bank, self.logic = bank, logic
        self.vehicle = vehicle
        if isinstance(fn, VMFunction):
            self._eval = None
            self._fn = fn
        else:
            self._eval = fn.bound([self.x, self.u, self.p], [self.out])

    def __call__(self, t, x):
        # the guidance flies on the inertial (r, V, gamma) of the Earth-relative state
        u = self.control(t, inertial_rvg(x[2], x[3], x[4], x[5], x[1], self.omega)
                         if self.full else x)
        bank = self.bank
        if bank is not None:
            sigma, sigma_dot = x[6], x[7]
            cmd = self.logic.sign * bank.bank_magnitude(u, self.vehicle)
            self.u[0], self.u[1] = bank.C_L_trim, sigma
            self.x[:] = x[:6]
            if self._eval is None:
                self.out[:] = np.asarray(self._fn(self.x, self.u, self.p)[0]).ravel()
            else:
                self._eval()
            return np.concatenate([self.out, (sigma_dot,
                                              bank.bank_acceleration(sigma, sigma_dot, cmd))])
        self.u[0] = u
        if self._eval is None:
            return np.asarray(self._fn(x, self.u, self.p)[0]).ravel()
        self.x[:] = x
        self._eval()
        return self.out.copy()


def fly(design: GuidanceDesign, law, dispersion: Dispersion = NOMINAL, *,
        settings: TruthSettings | None = None) -> FlightResult:
    """Fly one pass of ``design.problem`` with ``law`` through the ``dispersion``.

    Parameters
    ----------
    design : GuidanceDesign
        The nominal pass (and table) the guidance was designed with (:func:`design`).
    law : OpenLoop, StoredTrajectories or ClosedLoop
    dispersion : Dispersion
        The truth's departures from the design problem (default: none).
    settings : TruthSettings, optional
        Default :class:`TruthSettings()`.

    Returns
    -------
    FlightResult
    """
    started = time.perf_counter()
    settings = TruthSettings() if settings is None else settings
    problem = design.problem
    truth = truth_problem(problem, dispersion)
    eqs = truth_equations(problem)
    p_truth = eqs.parameters(truth)
    # bank control's closed loop is its predictor-corrector (guidance/npc.py, BankControl.guide)
    guide = (law.guide(context(design, law)) if settings.control is None
             else settings.control.guide(design, law))
    nav_err = dispersion.nav
    imperfect = not nav_err.is_perfect
    noise = nav_err.noise()
    if imperfect:
        def control(t, xx):
            return guide.control(t, nav_err.navigated(t, *xx))
    else:
        control = guide.control
    rE = problem.earth.radius_km
    r_top = problem.top_radius_km
    planar = settings.model == "planar"
    omega = 0.0 if planar else problem.earth.rotation_rad_s
    bank = settings.control
    logic = normal = None
    if planar:
        x = np.array([r_top, truth.entry.speed_km_s, truth.entry.gamma_rad])
        iv = (0, 1, 2)
        rhs = _Rhs(eqs.planar, 3, p_truth, control)
    else:
        rel = entry_state(truth, "relative")
        x = np.array([rel.theta, rel.phi, rel.r, rel.V, rel.gamma, rel.psi])
        iv = (2, 3, 4)
        if bank is not None:
            # the target plane: the nominal entry state's (the orbit plane of the problem)
            n0 = entry_state(problem, "inertial")
            normal = plane_normal(n0.theta, n0.phi, n0.r, n0.V, n0.gamma, n0.psi)
            logic = ReversalLogic(bank, problem.e1, problem.e2)
        rhs = _Rhs(eqs.full, 6, p_truth, control, omega, bank, logic, problem.vehicle)

    def epsilon(xx: np.ndarray, tt: float) -> float:
        """The out-of-plane angle of the true inertial velocity (the lateral logic's error;
        the navigation errors are in-plane only)."""
        xi = to_inertial(SphericalState(xx[2], xx[3], xx[4], xx[5], xx[1], xx[0]), omega, tt)
        return out_of_plane_angle(normal, xi.theta, xi.phi, xi.r, xi.V, xi.gamma, xi.psi)

    def flown(ys: np.ndarray, cl: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lift coefficient of the aerodynamics, the one the density estimator models the
        drag with, vertical lift coefficient flown) of the guidance's C_L ``cl``."""
        if bank is None:
            return cl, cl, cl
        trim = np.full(cl.shape, bank.C_L_trim)
        return trim, (cl if bank.vertical == "lift-to-drag" else trim), \
            bank.C_L_trim * np.cos(ys[6])

    def guidance_state(y: np.ndarray, ts) -> np.ndarray:
        """The inertial (r, V, gamma) the guidance sees of states y (n, m) at times ts: the
        truth's, plus the navigation errors."""
        if planar:
            rvg = y
        else:
            xi = to_inertial(SphericalState(y[2], y[3], y[4], y[5], y[1], y[0]), omega)
            rvg = np.vstack([xi.r, xi.V, xi.gamma])
        return np.vstack(nav_err.navigated(np.asarray(ts), *rvg)) if imperfect else rvg

    def ev_exit(t, xx):
        return xx[iv[0]] - r_top

    ev_exit.terminal, ev_exit.direction = True, 1.0
    r_floor = rE + settings.floor_altitude_km

    def ev_floor(t, xx):
        return xx[iv[0]] - r_floor

    ev_floor.terminal, ev_floor.direction = True, -1.0

    t = 0.0
    x_nav = guidance_state(x[:, None], 0.0)[:, 0]
    guide.start(t, *x_nav)
    dt_update = guide.update_interval_s
    cl0 = guide.control(0.0, x_nav)
    if bank is not None:  # the vehicle enters at the commanded bank angle, not rolling
        logic.start(epsilon(x, 0.0))
        x = np.append(x, (logic.sign * bank.bank_magnitude(cl0, problem.vehicle), 0.0))
    T, X, XB = [np.array([0.0])], [x_nav[:, None]], [x[6:, None]]
    CL = [flown(x[:, None], np.array([cl0]))[2]]
    XR = [x[list(iv), None]]  # Earth-relative (r, V, gamma): the aerodynamics' (= X planar)
    outcome = "timeout"
    # segments end at the guidance updates (and, banking, at every run of the lateral logic)
    segment = dt_update if bank is None else (
        bank.lateral_interval_s if dt_update is None else min(dt_update,
                                                              bank.lateral_interval_s))
    m = getattr(guide, "measure_interval_s", None)  # a guide that measures between updates
    if m is not None:  # (the heat-rate limiter's measured density: shorter segments)
        segment = m if segment is None else min(segment, m)
    next_update = math.inf if dt_update is None else dt_update
    while t < settings.t_max_s:
        t_end = settings.t_max_s if segment is None else min(t + segment, next_update,
                                                              settings.t_max_s)
        sol = solve_ivp(rhs, (t, t_end), x, method="DOP853", rtol=settings.rtol,
                        atol=settings.atol, max_step=settings.max_step_s,
                        events=(ev_exit, ev_floor))
        ts, ys = sol.t[1:], sol.y[:, 1:]
        nav = guidance_state(ys, ts)
        aero = ys[list(iv)]
        cl_aero, cl_est, cl = flown(ys, np.array([guide.control(ti, nav[:, j])
                                                  for j, ti in enumerate(ts)]))
        T.append(ts)
        X.append(nav)
        XR.append(aero)
        CL.append(cl)
        if bank is not None:
            XB.append(ys[6:])
        if ts.size:
            # the accelerometers measure the drag of the Earth-relative flow; the estimator
            # models it at the lift coefficient flown (banking: see BankControl.vertical)
            drag = np.asarray(eqs.path(aero[0][None, :], aero[1][None, :], cl_aero[None, :],
                                       p_truth)[3]).ravel()
            if imperfect:  # bias and noise; the thin air's micro-g drag is not used
                drag = nav_err.measured_drag(drag, noise)
                ok = drag > DRAG_THRESHOLD_KM_S2
                if ok.any():
                    guide.measure(ts[ok], nav[0][ok], nav[1][ok], cl_est[ok], drag[ok])
            else:
                guide.measure(ts, nav[0], nav[1], cl_est, drag)
        x = sol.y[:, -1]
        t = float(sol.t[-1])
        if sol.status < 0:
            outcome = "diverged"
            break
        if sol.status == 1:
            outcome = "exit" if sol.t_events[0].size else "impact"
            break
        if bank is not None:
            xn = guidance_state(x[:, None], t)[:, 0]
            logic.check(t, guide.energy(xn[0], xn[1]), epsilon(x, t), sigma=float(x[6]),
                        magnitude=bank.bank_magnitude(guide.control(t, xn), problem.vehicle))
        if t >= next_update - 1e-9 and t < settings.t_max_s:
            if bank is not None:  # the guidance knows its bank angle, rate and reversal sign
                guide.bank_state = (float(x[6]) * logic.sign, float(x[7]) * logic.sign)
            guide.update(t, *guidance_state(x[:, None], t)[:, 0])
            next_update = t + dt_update
    t_all = np.concatenate(T)
    nav = np.hstack(X)
    aero = np.hstack(XR)
    cl = np.concatenate(CL)
    cl_path = cl if bank is None else np.full(cl.shape, bank.C_L_trim)
    h, qdot, load, _ = (np.asarray(v).ravel() for v in
                        eqs.path(aero[0][None, :], aero[1][None, :], cl_path[None, :], p_truth))
    max_rate = max_acc = 0.0
    if bank is not None:
        sb = np.hstack(XB)
        max_rate = math.degrees(float(np.max(np.abs(sb[1]))))
        # the mean acceleration over each integrator step (difference quotients of the
        # integrated rate: a check of the loop's clip, not its value)
        dt = np.diff(t_all)
        ok = dt > 1e-9
        max_acc = math.degrees(float(np.max(np.abs(np.diff(sb[1])[ok] / dt[ok]))))
    # the exit figures are the truth's (the inertial state without navigation errors)
    r, V, g = (float(v) for v in (guidance_state(x[:, None], t)[:, 0] if not imperfect else
                                   _true_rvg(x, planar, omega)))
    nan = math.nan
    apogee = dv2 = dv2_err = dV = dg = nan
    exit_inertial, exit_relative = {}, {}
    if outcome == "exit":
        dV = V - problem.exit.speed_km_s
        dg = g - problem.exit.gamma_rad
        if planar:
            orbit = exit_orbit(problem, (r, V, g, 0.0, 0.0, 0.0), frame="inertial")
            exit_relative = {"radius_km": r, "speed_km_s": V, "gamma_rad": g}
        else:
            full = (x[0], x[1], x[2], x[3], x[4], x[5])
            orbit = exit_orbit(problem, (full[2], full[3], full[4], full[5], full[1], full[0]),
                               frame="relative", t=t)
            exit_relative = {"radius_km": full[2], "speed_km_s": full[3], "gamma_rad": full[4],
                             "heading_rad": full[5], "latitude_rad": full[1],
                             "longitude_rad": full[0]}
        exit_relative = {k: float(v) for k, v in exit_relative.items()}
        exit_relative["frame"] = "relative" if not planar else "inertial (planar, not rotating)"
        exit_inertial = orbit.as_dict()
        if math.isfinite(orbit.apogee_altitude_km):
            apogee, dv2 = orbit.apogee_altitude_km, orbit.delta_v2_km_s
            dv2_err = dv2 - design.delta_v2_km_s
        if not math.isfinite(apogee) or dV > settings.skip_margin_km_s:
            outcome = "skip"
    keep = _thin(t_all, settings.trajectory_step_s)
    traj = {"t": t_all[keep], "altitude_km": h[keep], "V": nav[1][keep], "gamma": nav[2][keep],
            "C_L": cl[keep]}
    if not planar:
        traj["V_relative"], traj["gamma_relative"] = aero[1][keep], aero[2][keep]
    if bank is not None:
        traj["bank_deg"], traj["bank_rate_deg_s"] = (  # the angle wrapped into [-180, 180)
            (np.degrees(sb[0][keep]) + 180.0) % 360.0 - 180.0, np.degrees(sb[1][keep]))
    return FlightResult(
        law=law.name, dispersion=dispersion, outcome=outcome, flight_time_s=t,
        exit_altitude_km=float(h[-1]), exit_V_km_s=V, exit_gamma_rad=g,
        exit_V_error=dV, exit_gamma_error=dg, apogee_altitude_km=apogee, delta_v2_km_s=dv2,
        delta_v2_error_km_s=dv2_err, peak_qdot_w_cm2=float(np.max(qdot)),
        peak_load_g=float(np.max(load)), min_altitude_km=float(np.min(h)),
        max_abs_C_L=float(np.max(np.abs(cl))), updates=list(guide.records), trajectory=traj,
        wall_time_s=time.perf_counter() - started, exit_inertial=exit_inertial,
        exit_relative=exit_relative, control=settings.control_name,
        reversals=0 if logic is None else logic.reversals,
        target_inclination_deg=math.degrees(problem.orbits.inclination_rad),
        max_bank_rate_deg_s=max_rate, max_bank_accel_deg_s2=max_acc,
    )


def _true_rvg(x: np.ndarray, planar: bool, omega: float) -> tuple[float, float, float]:
    """The true inertial (r, V, gamma) of a truth state."""
    if planar:
        return float(x[0]), float(x[1]), float(x[2])
    return inertial_rvg(x[2], x[3], x[4], x[5], x[1], omega)


def _thin(t: np.ndarray, step: float) -> np.ndarray:
    """Indices of samples at least ``step`` apart (always the first and the last)."""
    keep = [0]
    for i in range(1, t.size - 1):
        if t[i] - t[keep[-1]] >= step:
            keep.append(i)
    if t.size > 1:
        keep.append(t.size - 1)
    return np.asarray(keep)


@dataclass(frozen=True)
class DesignHeating:
    """The design's pass as the vehicle sees it over the rotating Earth: its heating rate (29)
    at the inertial speed (the energy model's) and at the Earth-relative speed (the truth's).

    Arrays (n,) along the design's samples: ``t`` (s), ``downrange_rad``, ``latitude_rad`` and
    ``heading_rad`` (inertial) on the orbit plane's great circle from the entry point,
    ``V`` (inertial) and ``V_relative`` (km/s), ``qdot_inertial`` and ``qdot_relative``
    (W/cm^2).  ``peak_inertial_w_cm2`` is the design's own figure (its Solution's peak, the
    reference before issue 10); ``peak_relative_w_cm2`` the largest ``qdot_relative``, equal
    to it when ``omega = 0``.
    """

    omega: float
    t: np.ndarray
    downrange_rad: np.ndarray
    latitude_rad: np.ndarray
    heading_rad: np.ndarray
    V: np.ndarray
    V_relative: np.ndarray
    qdot_inertial: np.ndarray
    qdot_relative: np.ndarray
    peak_inertial_w_cm2: float
    peak_relative_w_cm2: float

    @property
    def ratio(self) -> float:
        """``peak_relative_w_cm2 / peak_inertial_w_cm2``."""
        return self.peak_relative_w_cm2 / self.peak_inertial_w_cm2

    @property
    def speed_ratio_cubed_at_peak(self) -> float:
        """``(V_relative / V)^3`` at the inertial peak: the analytic factor (29) puts on it
        (``qdot ~ sqrt(rho) V^3``; the same radius, so the same density)."""
        i = int(np.argmax(self.qdot_inertial))
        return float((self.V_relative[i] / self.V[i]) ** 3)

    def as_dict(self) -> dict:
        """The scalar figures (JSON-ready)."""
        i = int(np.argmax(self.qdot_relative))
        return {"design_peak_qdot_inertial_w_cm2": self.peak_inertial_w_cm2,
                "design_peak_qdot_relative_w_cm2": self.peak_relative_w_cm2,
                "ratio": self.ratio, "speed_ratio_cubed_at_peak":
                    self.speed_ratio_cubed_at_peak, "omega_rad_s": self.omega,
                "relative_peak_time_s": float(self.t[i]),
                "relative_peak_latitude_deg": math.degrees(float(self.latitude_rad[i]))}


def design_heating(design: GuidanceDesign, *, omega: float | None = None) -> DesignHeating:
    """The design's heating rate (29) with the Earth-relative speed, point by point.

    The design is the energy model's pass in the non-rotating orbit plane: ``(r, V, gamma,
    C_L)`` against time, inertial.  Each sample is placed on the plane's great circle
    (:func:`~aeroassist.frames.great_circle`) from the entry point of ``problem.orbits``
    (latitude, inertial heading -- the full model's entry) at the downrange angle
    ``int V cos(gamma) / r dt`` (trapezoidal on the design's samples), converted to
    Earth-relative (:func:`~aeroassist.frames.to_relative`: the transport velocity
    ``omega r cos(latitude)`` east) and put into (29) with the truth's atmosphere
    (``design.problem``).  The design is not changed.  For a rotating design
    (``design(..., rotating=True)``: the energy model with the relative flow's dynamic pressure,
    :func:`~.design.rotating_model`) this is the design's own prediction of what the vehicle
    heats; its other way is the model's peak times ``(V_rel/V)^2`` (tests/test_guidance.py).

    Parameters
    ----------
    design : GuidanceDesign
    omega : float, optional
        Earth rotation rate, rad/s (default the problem's; 0: the report's world, where the
        relative figures are the inertial ones).

    Returns
    -------
    DesignHeating
    """
    problem = design.problem
    w = problem.earth.rotation_rad_s if omega is None else float(omega)
    mu = problem.earth.mu_km3_s2
    V, g, t, cl = design.V, design.gamma, design.t, design.C_L
    r = mu / (design.e + 0.5 * V * V)  # e = mu/r - V^2/2 (16, 18)
    rate = V * np.cos(g) / r
    s = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
    o = problem.orbits
    lat, psi, lon = great_circle(o.entry_latitude_rad, o.entry_heading_rad, s)
    rel = to_relative(SphericalState(r, V, g, psi, lat, lon), w)
    path = time_functions(problem).path
    q_in, q_rel = (np.asarray(path(r[None, :], v[None, :], cl[None, :])[2]).ravel()
                   for v in (V, np.asarray(rel.V)))
    peak_in = float(design.summary["peak_qdot_w_cm2"])
    # omega = 0: the frames coincide (to_relative is the identity) -- the design's own figure
    peak_rel = peak_in if w == 0.0 else float(np.max(q_rel))
    return DesignHeating(w, t, s, lat, psi, V, np.asarray(rel.V), q_in, q_rel, peak_in,
                         peak_rel)
