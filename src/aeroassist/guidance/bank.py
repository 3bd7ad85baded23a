"""Bank-angle control: a trimmed lift coefficient, the bank angle modulated, bank reversals.

A vehicle at a trimmed angle of attack flies one lift coefficient ``C_L_trim`` (and its drag
``C_D0 + K C_L_trim^2``, eq. 11); it steers by rolling the lift vector through the bank angle
sigma about the Earth-relative velocity.  The vertical component ``C_L_trim cos(sigma)`` enters
the flight-path equation (5) and the horizontal ``C_L_trim sin(sigma)`` the heading equation (6)
(:func:`~aeroassist.dynamics.time_domain.full_rates`).

**Vertical channel.**  A trimmed vehicle's drag is ``C_D(C_L_trim)`` whatever the bank; only
its vertical lift ``u = C_L_trim cos(sigma)`` is the control.  The guidance plans (energy model,
:mod:`.laws`) with the *plan's vehicle* (:meth:`BankControl.plan_vehicle`)

    C_D'(u) = C_D0' + K' u^2,  K' = plan_K_fraction K,  C_D0' = C_D(C_L_trim) - K' C_L_trim^2,
    |u| <= (1 - margin) C_L_trim,

whose drag at ``u = C_L_trim`` is the vehicle's: the truth flies that polar at ``C_L_trim``, so
it flies exactly the trimmed drag, and the density estimator models the measured drag with it.
The plan's drag is the truth's minus ``K' (C_L_trim^2 - u^2)`` -- at most ``K' C_L_trim^2``
(:meth:`BankControl.plan_drag_error_bound`; 0.035 = 8.8 % of C_D = 0.40 at the defaults, 1.7 %
at the lift bound, where a bang-bang plan flies) -- a bias the re-plans absorb.  A small ``K'``
makes the Hamiltonian nearly linear in ``u`` (the constant-drag optimum is bang-bang: lift down,
then lift up, Lu et al. 2015, "Optimal aerocapture guidance"), which keeps the control law of the
indirect machinery usable (``K' -> 0`` is its limit).  The margin (10 % by default:
``|cos sigma| <= 0.9``, so ``|sin sigma| >= 0.44``) keeps lateral authority at every point of
the plan; the truth flies ``|sigma| = arccos(u_plan / C_L_trim)``.  The closed loop's
predictor-corrector keeps it for the later phases and lets the current phase use the whole
``C_L_trim`` (:mod:`.npc`: prograde, the relative flow's lower dynamic pressure needs it; the
skim deepens to it when its hold is not enough).

**Closed loop: the predictor-corrector.**  The design of the trimmed-drag plan is the direct
method's pass (:meth:`BankControl.design`; the indirect solve finds no starting point),
nearly bang-bang: lift up to e = 20.98, lift down (a 680 s skim, climbing from 98 to 123
km), lift up for the last 60 s.  A collocation re-planner cannot follow it (the engine's
Newton fails at its first iteration: with the control jumping between the bounds the states
depend on the co-states through the switch locations only, measured last session), so with
the closed loop (``--law closed-loop``) bank control flies the numerical predictor-corrector
of :mod:`.npc` (:meth:`BankControl.guide`): the design's structure, one of its switch
energies or levels solved every 2 s on the predicted exit (the first switch in the dive, the
pull-up in the skim, the last level in the pull-up).  That is the only bank closed loop (the
engine re-plan of the previous session is removed); the open loop and the stored table fly
their own C_L schedule as the vertical lift.  Measured results are in benchmarks/README.md.

**Trim point.**  The report's exit state (28) is reachable only at moderate trim: the drag of a
high trim bleeds the energy before the vehicle can climb out.  Measured with the direct method
(report case, c2bar = 1, K' = 0.01 K and 0.1 K, ``benchmarks/README.md``): C_L_trim = 0.3-0.6
reach the exit (NLP converged); 0.7 and above do not (0.8, 1.0, 1.5: the exit energy is reached
at 102.6, 95.8, 95.7 km altitude, below the top of the atmosphere at 127 km), nor 0.19, the best L/D
(1.89; its lift bound 0.17 is too small).  The default ``C_L_trim = 0.5`` (C_D = 0.40,
L/D = 1.25) is the middle of the feasible range.

**Lateral channel: bank reversals** (the Apollo / HYPAS logic).  The lateral error is the
out-of-plane angle of the inertial velocity, ``epsilon = asin(v_hat . n)``, ``n`` the unit normal
of the target orbit plane (the entry state's; for the equator and for 51.6 deg alike); it grows
as ``d epsilon/dt ~ (L/m) sin(sigma) / V``.  The sign of sigma is reversed when ``sign(sigma)
epsilon`` leaves the corridor

    Delta(e) = Delta_exit + (Delta_entry - Delta_exit) (e2 - e) / (e2 - e1),  clipped to
    [Delta_exit, Delta_entry],

which narrows linearly in the energy e (eqs. 16, 18) from ``corridor_entry_deg`` at the entry
energy e1 to ``corridor_exit_deg`` at the exit energy e2 (Apollo's corridor narrows linearly with
the relative speed, the same thing at the energy's first order).  The logic runs every
``lateral_interval_s``.

**Bank dynamics.**  The truth integrates sigma and its rate: a rate command on the braking
curve ``min(rate_max, sqrt(2 accel_max |err|), |err|/tau)`` towards the commanded angle, and the
acceleration ``(rate_cmd - sigma_dot)/tau`` clipped to ``+-accel_max``, so ``|sigma_dot| <=
rate_max`` and ``|sigma_ddot| <= accel_max`` hold along the whole flight (the rate is continuous
and only ever driven towards a command inside the limit).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .._validate import in_range
from ..config import C_L_TRIM_RANGE, DEFAULT_C_L_TRIM, DEFAULT_PLAN_K_FRACTION
from .npc import PredictorCorrector

#: Names of the controls (``--control``).
CONTROLS = ("lift", "bank")
#: How the vertical channel follows the plan (:attr:`BankControl.vertical`).
VERTICAL_MODES = ("lift", "lift-to-drag")


@dataclass(frozen=True, slots=True)
class BankControl:
    """Bank-angle modulation at a trimmed lift coefficient (module docstring).

    Parameters
    ----------
    C_L_trim : float
        The trimmed lift coefficient, in (0, 5].
    margin : float
        The plan's lift bound is ``(1 - margin) C_L_trim``, margin in [0, 0.5].
    max_rate_deg_s : float
        Bank-rate limit, deg/s, in (0, 90].
    max_accel_deg_s2 : float
        Bank-acceleration limit, deg/s^2, in (0, 90].
    corridor_entry_deg, corridor_exit_deg : float
        Half-width of the lateral corridor at the entry and at the exit energy, deg
        (0 < exit <= entry <= 10).
    tau_s : float
        Time constant of the bank-rate loop, s, in (0, 10].
    lateral_interval_s : float
        Period of the reversal logic, s, in (0, 10].
    vertical : str
        ``"lift"`` (default) or ``"lift-to-drag"`` (:meth:`bank_magnitude`).
    plan_K_fraction : float
        The plan's ``K'/K``, in (0, 1] (module docstring; 1 is the vehicle's own polar, the plan
        of the previous session whose drag falls with its lift).
    corrector : PredictorCorrector
        Options of the closed loop's predictor-corrector (:mod:`.npc`).
    """

    C_L_trim: float = DEFAULT_C_L_TRIM
    margin: float = 0.1
    max_rate_deg_s: float = 20.0
    max_accel_deg_s2: float = 5.0
    corridor_entry_deg: float = 0.5
    corridor_exit_deg: float = 0.02
    tau_s: float = 0.5
    lateral_interval_s: float = 1.0
    vertical: str = "lift"
    plan_K_fraction: float = DEFAULT_PLAN_K_FRACTION
    corrector: PredictorCorrector = dataclasses.field(default_factory=PredictorCorrector)
    name: ClassVar[str] = "bank"

    def __post_init__(self) -> None:
        in_range("vehicle.C_L_trim", self.C_L_trim, *C_L_TRIM_RANGE, lo_open=True)
        in_range("bank margin", self.margin, 0.0, 0.5)
        in_range("bank rate limit", self.max_rate_deg_s, 0.0, 90.0, lo_open=True, unit="deg/s")
        in_range(
            "bank acceleration limit",
            self.max_accel_deg_s2,
            0.0,
            90.0,
            lo_open=True,
            unit="deg/s^2",
        )
        in_range("corridor at entry", self.corridor_entry_deg, 0.0, 10.0, lo_open=True, unit="deg")
        in_range(
            "corridor at exit",
            self.corridor_exit_deg,
            0.0,
            self.corridor_entry_deg,
            lo_open=True,
            unit="deg",
        )
        in_range("bank tau", self.tau_s, 0.0, 10.0, lo_open=True, unit="s")
        in_range("lateral interval", self.lateral_interval_s, 0.0, 10.0, lo_open=True, unit="s")
        in_range("bank plan K fraction", self.plan_K_fraction, 0.0, 1.0, lo_open=True)
        if self.vertical not in VERTICAL_MODES:
            raise ValueError(
                f"bank vertical = {self.vertical!r}: must be one of {', '.join(VERTICAL_MODES)}"
            )

    @property
    def plan_bound(self) -> float:
        """The plan's bound on |C_L|: ``(1 - margin) C_L_trim``."""
        return (1.0 - self.margin) * self.C_L_trim

    def plan_vehicle(self, vehicle):
        """The plan's vehicle of the trimmed ``vehicle`` (module docstring, *vertical channel*):
        ``K' = plan_K_fraction K``, ``C_D0' = C_D(C_L_trim) - K' C_L_trim^2`` (so its drag at
        ``C_L_trim``, the one the truth flies, is the vehicle's) and ``|C_L| <= plan_bound``."""
        K = self.plan_K_fraction * vehicle.K
        b = self.plan_bound
        return dataclasses.replace(
            vehicle, C_D0=vehicle.drag_coefficient(self.C_L_trim) - K * self.C_L_trim**2, K=K,
            C_L_min=-b, C_L_max=b)

    def plan_drag_error_bound(self, vehicle) -> float:
        """The largest ``C_D(C_L_trim) - C_D'(u)`` over the plan's ``|u| <= plan_bound``:
        ``K' C_L_trim^2`` (at u = 0; ``K' (C_L_trim^2 - plan_bound^2)`` at the bound), the plan
        never over-estimates the drag."""
        return self.plan_K_fraction * vehicle.K * self.C_L_trim**2

    def plan_problem(self, problem):
        """``problem`` with the plan's vehicle (:meth:`plan_vehicle`): the design and the
        re-planner solve it, and the truth flies its polar at ``C_L_trim`` -- the trimmed
        vehicle's drag."""
        return problem.replace(vehicle=self.plan_vehicle(problem.vehicle))

    def design(self, problem, *, table_biases=None):
        """The guidance design of bank control: :func:`~aeroassist.guidance.design.design` of
        :meth:`plan_problem` (cached like every design), the direct method's pass when the
        indirect solve fails (``direct_fallback``: the plan is nearly bang-bang)."""
        from .design import design

        return design(self.plan_problem(problem), table_biases=table_biases,
                      direct_fallback=table_biases is None)

    def guide(self, design, law):
        """The guide of one flight: with the closed loop the predictor-corrector on the
        design's bang-bang structure (:class:`~aeroassist.guidance.npc.
        BankPredictorCorrectorGuide`, which sees the navigated *inertial* r, V, gamma and
        targets the design's inertial exit); any other law flies its own guide, whose C_L is
        the vertical lift."""
        if law.name == "closed-loop":
            from .npc import BankPredictorCorrectorGuide

            return BankPredictorCorrectorGuide(design, law, self)
        from .laws import context

        return law.guide(context(design, law))

    def law_options(self, law) -> dict:
        """The options of ``law`` as flown with this control (montecarlo.json's
        ``law_options``): with the closed loop, the predictor-corrector's update interval and
        options replace the law's re-plan interval, which bank control does not use (its
        density estimator's options are the law's)."""
        out = dict(law.describe())
        if law.name == "closed-loop":
            out["update_interval_s"] = self.corrector.update_interval_s
            out["flown_by"] = "bank predictor-corrector (guidance/npc.py)"
            out["corrector"] = self.corrector.describe()
        return out

    def corridor_rad(self, e: float, e1: float, e2: float) -> float:
        """Half-width of the lateral corridor at energy ``e``, rad (module docstring)."""
        s = min(1.0, max(0.0, (e2 - e) / (e2 - e1)))
        return math.radians(
            self.corridor_exit_deg + (self.corridor_entry_deg - self.corridor_exit_deg) * s
        )

    def bank_magnitude(self, C_L_plan: float, vehicle) -> float:
        """|sigma| (rad) for the guidance's ``C_L_plan`` (``vehicle``: the model's polar):
        ``C_L_trim cos(sigma) = C_L_plan`` (``vertical="lift"``) or the plan's lift-to-drag
        ratio ``C_L_trim cos(sigma) / C_D(C_L_trim) = C_L_plan / C_D(C_L_plan)``
        (``"lift-to-drag"``); lift-up or lift-down beyond reach."""
        if self.vertical == "lift":
            c = C_L_plan / self.C_L_trim
        else:
            c = (C_L_plan / vehicle.drag_coefficient(C_L_plan)) * (
                vehicle.drag_coefficient(self.C_L_trim) / self.C_L_trim
            )
        return math.acos(max(-1.0, min(1.0, c)))

    def bank_acceleration(self, sigma: float, sigma_dot: float, sigma_cmd: float) -> float:
        """sigma_ddot (rad/s^2) of the rate-and-acceleration-limited bank loop towards
        ``sigma_cmd`` the short way round (sigma is not wrapped: the truth's state is
        continuous; its cos and sin are what the equations see)."""
        rate = math.radians(self.max_rate_deg_s)
        acc = math.radians(self.max_accel_deg_s2)
        # the short way round (a reversal of a lift-down bank rolls through 180 deg, not
        # through lift-up): the error wrapped into [-pi, pi)
        err = (sigma_cmd - sigma + math.pi) % (2.0 * math.pi) - math.pi
        a = abs(err)
        rate_cmd = math.copysign(min(rate, math.sqrt(2.0 * acc * a), a / self.tau_s), err)
        return max(-acc, min(acc, (rate_cmd - sigma_dot) / self.tau_s))

    def describe(self) -> dict:
        """The control and its options (stored with a Monte Carlo run)."""
        return {
            "control": self.name,
            "C_L_trim": self.C_L_trim,
            "margin": self.margin,
            "max_rate_deg_s": self.max_rate_deg_s,
            "max_accel_deg_s2": self.max_accel_deg_s2,
            "corridor_entry_deg": self.corridor_entry_deg,
            "corridor_exit_deg": self.corridor_exit_deg,
            "tau_s": self.tau_s,
            "lateral_interval_s": self.lateral_interval_s,
            "vertical": self.vertical,
            "plan_K_fraction": self.plan_K_fraction,
            "corrector": self.corrector.describe(),
        }


def inertial_vectors(theta, phi, r, V, gamma, psi) -> tuple[np.ndarray, np.ndarray]:
    """Position (km) and velocity (km/s) vectors of an *inertial* spherical state
    (longitude, latitude, radius, speed, flight-path angle, heading from east)."""
    ct, st, cp, sp = math.cos(theta), math.sin(theta), math.cos(phi), math.sin(phi)
    up = np.array([cp * ct, cp * st, sp])
    east = np.array([-st, ct, 0.0])
    north = np.array([-sp * ct, -sp * st, cp])
    cg = math.cos(gamma)
    v = V * (math.sin(gamma) * up + cg * math.cos(psi) * east + cg * math.sin(psi) * north)
    return r * up, v


def plane_normal(theta, phi, r, V, gamma, psi) -> np.ndarray:
    """Unit normal ``r x v / |r x v|`` of the orbit plane of an inertial spherical state."""
    rv, vv = inertial_vectors(theta, phi, r, V, gamma, psi)
    h = np.cross(rv, vv)
    return h / np.linalg.norm(h)


def out_of_plane_angle(normal: np.ndarray, theta, phi, r, V, gamma, psi) -> float:
    """``asin(v_hat . n)``: the angle of the inertial velocity out of the plane of ``normal``
    (rad; positive towards ``normal``)."""
    _, vv = inertial_vectors(theta, phi, r, V, gamma, psi)
    return math.asin(max(-1.0, min(1.0, float(vv @ normal) / float(np.linalg.norm(vv)))))


class ReversalLogic:
    """The sign of sigma of one flight and its reversals (the corridor of :class:`BankControl`).

    Parameters
    ----------
    control : BankControl
    e1, e2 : float
        Entry and exit energies of the plan (the corridor's ends), km^2/s^2.
    """

    def __init__(self, control: BankControl, e1: float, e2: float) -> None:
        self.control = control
        self.e1, self.e2 = float(e1), float(e2)
        self.sign = 1.0
        self.reversal_times: list[float] = []

    def start(self, epsilon: float) -> None:
        """The first sign: the one that turns the velocity towards the plane (+ on it)."""
        self.sign = -1.0 if epsilon > 0.0 else 1.0

    def check(self, t: float, e: float, epsilon: float, sigma: float | None = None,
              magnitude: float | None = None) -> bool:
        """Reverse the bank (and return True) when ``sign * epsilon`` leaves the corridor.

        With the vehicle's bank angle ``sigma`` and the command's ``magnitude`` (rad), a
        reversal is held while the vehicle rolls across the horizontal (``|sigma|`` and the
        magnitude on different sides of 90 deg: at a switch of the vertical lift): reversed
        there, the short way to the new command passes through the other vertical extreme
        (measured, dispersed prograde sample 0: a reversal at the dive's lift-up to lift-down
        switch rolled through lift-up at the bottom of the dive and the vehicle skipped out).
        """
        if sigma is not None and magnitude is not None:
            c = math.cos(sigma)
            if c * math.cos(magnitude) < 0.0:
                return False
        if self.sign * epsilon > self.control.corridor_rad(e, self.e1, self.e2):
            self.sign = -self.sign
            self.reversal_times.append(float(t))
            return True
        return False

    @property
    def reversals(self) -> int:
        """Number of bank reversals so far."""
        return len(self.reversal_times)
