"""The command-line interface, ``aeroassist COMMAND [options]`` (the only layer that reads argv).

Every subcommand is a :class:`Command` (a name, its help, a function that adds its arguments and a
function that runs it) registered once in :data:`_COMMANDS` with :func:`register`; the shared
options (``--config FILE``, ``--json``) are added by :func:`add_config_option` and
:func:`add_json_option` and read by :func:`problem_from_args` and :func:`emit`.  To add a command,
write its two functions and call :func:`register` below the others.

A user error (a bad option, a bad configuration, an unphysical value) prints one line
``aeroassist: error: ...`` on stderr and exits with status 2, never a traceback; a numerical
failure prints one line and exits with status 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import textwrap
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np

from . import __version__
from .config import ConfigError, load_problem, problem_to_mapping
from .constants import DEG
from .problem import TransferProblem

PROG = "aeroassist"

#: Exit statuses.
EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


class UserError(Exception):
    """A mistake in what the user asked for: reported as one line, exit status 2."""


class _UsageError(Exception):
    """Raised by the parser instead of printing usage and exiting."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line and that never exits the interpreter."""

    def error(self, message: str):
        raise _UsageError(f"{message} (see '{self.prog} --help')")


@dataclass(frozen=True)
class Command:
    """One subcommand.

    Attributes
    ----------
    name : str
        The word on the command line.
    help : str
        One line for the list of commands.
    description : str
        The paragraph of ``aeroassist NAME --help``.
    add_arguments : callable
        ``add_arguments(parser)`` adds the command's options (use :func:`add_config_option` and
        :func:`add_json_option` for the shared ones).
    run : callable
        ``run(args, out) -> int`` does the work, writes to ``out`` and returns the exit status;
        raises :class:`UserError` (or ``ValueError``) for a user error.
    examples : tuple of str
        Example command lines, shown in the command's help and in ``aeroassist --help``.
    """

    name: str
    help: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, TextIO], int]
    examples: tuple[str, ...] = ()


#: The registry of subcommands, in the order ``--help`` lists them.
_COMMANDS: dict[str, Command] = {}


def register(command: Command) -> Command:
    """Add a subcommand to the CLI (its name must be new)."""
    if command.name in _COMMANDS:
        raise ValueError(f"command {command.name!r} is already registered")
    _COMMANDS[command.name] = command
    return command


# -- shared options ----------------------------------------------------------------------------
def add_config_option(parser: argparse.ArgumentParser) -> None:
    """``--config FILE``: the problem's TOML file (default: the report's case)."""
    parser.add_argument(
        "--config", metavar="FILE", default=None,
        help="TOML configuration of the problem (sections as in examples/report.toml; "
             "anything left out takes the report's value). Default: the report's case.",
    )


def problem_from_args(args: argparse.Namespace) -> TransferProblem:
    """The problem named by ``--config`` (the report's case with c2bar = 1 when absent)."""
    if getattr(args, "config", None) is None:
        return TransferProblem.report_case(c2=1.0)
    return load_problem(args.config)


def config_label(args: argparse.Namespace) -> str:
    """How the output names the configuration."""
    path = getattr(args, "config", None)
    return "built-in report case" if path is None else str(path)


def add_json_option(parser: argparse.ArgumentParser) -> None:
    """``--json``: machine-readable output on stdout."""
    parser.add_argument("--json", action="store_true",
                        help="print JSON instead of a table (NaN and infinity become null)")


def emit(args: argparse.Namespace, out: TextIO, data: dict[str, Any], table: Table) -> None:
    """Write ``data`` as JSON (with ``--json``) or ``table`` as text to ``out``."""
    if getattr(args, "json", False):
        out.write(json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")
    else:
        out.write(table.render())


def finite_float(text: str) -> float:
    """argparse type: a finite real number."""
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return x


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    x = finite_float(text)
    if not x > 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return x


class Table:
    """A text table of labelled values in sections, with the values aligned."""

    def __init__(self) -> None:
        self._rows: list[tuple[str, str, str] | str] = []

    def section(self, title: str) -> Table:
        self._rows.append(title)
        return self

    def row(self, label: str, value: str, unit: str = "") -> Table:
        self._rows.append((label, value, unit))
        return self

    def render(self) -> str:
        rows = [r for r in self._rows if isinstance(r, tuple)]
        wl = max((len(r[0]) for r in rows), default=0)
        wv = max((len(r[1]) for r in rows), default=0)
        lines = []
        for r in self._rows:
            if isinstance(r, str):
                if lines:
                    lines.append("")
                lines.append(r)
            else:
                lines.append(f"  {r[0]:<{wl}}  {r[1]:>{wv}}  {r[2]}".rstrip())
        return "\n".join(lines) + "\n"


def _f(x: float, digits: int = 4) -> str:
    return "nan" if not math.isfinite(x) else f"{x:.{digits}f}"


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_jsonable(v) for v in x.tolist()]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    return x


# -- aeroassist orbit --------------------------------------------------------------------------
def _orbit_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_option(parser)
    add_json_option(parser)


def _orbit(args: argparse.Namespace, out: TextIO) -> int:
    from .orbits import entry_state_from_orbit, final_orbit_altitude, impulse_budget

    problem = problem_from_args(args)
    b = impulse_budget(problem)
    mu, r_a = problem.earth.mu_km3_s2, problem.top_radius_km
    V_o, g_o = entry_state_from_orbit(mu, b.initial_radius_km, b.perigee_radius_km, r_a)
    flat = final_orbit_altitude(problem, gamma=0.0)
    en, ex = problem.entry, problem.exit
    data = {
        "config": config_label(args),
        "impulse_budget": {
            "delta_v1_km_s": b.delta_v1_km_s,
            "delta_v2_km_s": b.delta_v2_km_s,
            "aeroassisted_total_km_s": b.aeroassisted_total_km_s,
            "hohmann_total_km_s": b.hohmann_total_km_s,
            "saving_km_s": b.saving_km_s,
        },
        "orbits": {
            "initial_altitude_km": problem.orbits.initial_altitude_km,
            "initial_radius_km": b.initial_radius_km,
            "perigee_radius_km": b.perigee_radius_km,
            "final_apogee_radius_km": b.final_apogee_radius_km,
            "final_altitude_km": b.final_altitude_km,
            "final_altitude_horizontal_exit_km": flat,
        },
        "atmosphere": {"model": problem.atmosphere.name,
                       "top_altitude_km": problem.atmosphere.top_altitude_km,
                       "top_radius_km": r_a},
        "entry": {"speed_km_s": en.speed_km_s, "gamma_rad": en.gamma_rad,
                  "gamma_deg": en.gamma_deg, "e_km2_s2": problem.e1},
        "entry_from_orbits": {"speed_km_s": V_o, "gamma_rad": g_o, "gamma_deg": g_o / DEG},
        "exit": {"speed_km_s": ex.speed_km_s, "gamma_rad": ex.gamma_rad,
                 "gamma_deg": ex.gamma_deg, "e_km2_s2": problem.e2},
        "energy": {"e1_km2_s2": problem.e1, "e2_km2_s2": problem.e2,
                   "dissipated_km2_s2": problem.e2 - problem.e1},
    }
    try:
        data["problem"] = problem_to_mapping(problem)
    except ValueError:  # a model with no configuration form (only through the Python API)
        pass
    t = Table()
    t.section(f"Impulse budget ({config_label(args)})")
    t.row("dV1, de-orbit at the initial orbit", _f(b.delta_v1_km_s), "km/s")
    t.row("dV2, circularise at the exit apogee", _f(b.delta_v2_km_s), "km/s")
    t.row("aeroassisted total", _f(b.aeroassisted_total_km_s), "km/s")
    t.row("Hohmann total (no atmosphere)", _f(b.hohmann_total_km_s), "km/s")
    t.row("saving", _f(b.saving_km_s), "km/s")
    t.section("Orbits")
    t.row("initial circular orbit altitude", _f(problem.orbits.initial_altitude_km, 1), "km")
    t.row("de-orbit perigee radius", _f(b.perigee_radius_km, 1), "km")
    t.row("top of the atmosphere", _f(problem.atmosphere.top_altitude_km, 1),
          f"km (radius {r_a:.1f} km)")
    t.row("final orbit altitude (exit apogee)", _f(b.final_altitude_km, 1), "km")
    t.row("final orbit altitude, horizontal exit", _f(flat, 1), "km")
    t.section("Atmospheric pass")
    t.row("entry speed", _f(en.speed_km_s), "km/s")
    t.row("entry flight-path angle", _f(en.gamma_deg), "deg")
    t.row("entry state from the orbits: speed", _f(V_o), "km/s")
    t.row("entry state from the orbits: angle", _f(g_o / DEG), "deg")
    t.row("exit speed", _f(ex.speed_km_s), "km/s")
    t.row("exit flight-path angle", _f(ex.gamma_deg), f"deg ({ex.gamma_rad:.4f} rad)")
    t.row("e1 = mu/r_a - V1^2/2", _f(problem.e1), "km^2/s^2")
    t.row("e2 = mu/r_a - V2^2/2", _f(problem.e2), "km^2/s^2")
    t.row("e2 - e1, energy to dissipate", _f(problem.e2 - problem.e1), "km^2/s^2")
    emit(args, out, data, t)
    return EXIT_OK


register(Command(
    name="orbit",
    help="impulse budget, entry and exit states of the transfer",
    description=(
        "Print the impulses of the aeroassisted transfer -- dV1 from the initial circular orbit "
        "to the de-orbit ellipse, dV2 to circularise at the apogee of the exit orbit -- against "
        "the all-propulsive Hohmann transfer to the same final orbit, with the entry and exit "
        "states at the top of the atmosphere, their energies e1 and e2 (e = -E/m, report eq. "
        "18) and the final orbit altitude."
    ),
    add_arguments=_orbit_arguments,
    run=_orbit,
    examples=("aeroassist orbit", "aeroassist orbit --config examples/report.toml --json"),
))


# -- aeroassist simulate -----------------------------------------------------------------------
def _simulate_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_option(parser)
    parser.add_argument("--cl", metavar="VALUE", type=finite_float, required=True,
                        help="the constant lift coefficient C_L (within the vehicle's bounds "
                             "when the configuration sets C_L_min, C_L_max)")
    parser.add_argument("--model", choices=("planar", "full"), default="planar",
                        help="planar equations (7)-(9) (default), or the full (1)-(6) over the "
                             "rotating Earth from zero latitude, longitude and heading")
    parser.add_argument("--t-max", metavar="SECONDS", type=positive_float, default=3000.0,
                        help="time limit of the integration, s (default 3000)")
    add_json_option(parser)


def _refine_extremum(f: Callable[[float], float], t: np.ndarray, i: int) -> float:
    """The maximum of ``f`` near the sample ``t[i]`` (a sampled maximum), by a bounded search."""
    from scipy.optimize import minimize_scalar

    if i == 0 or i == len(t) - 1:
        return f(float(t[i]))
    res = minimize_scalar(lambda s: -f(s), bounds=(float(t[i - 1]), float(t[i + 1])),
                          method="bounded", options={"xatol": 1e-9})
    return max(-float(res.fun), f(float(t[i])))


def _simulate(args: argparse.Namespace, out: TextIO) -> int:
    from .dynamics import simulate
    from .orbits import apoapsis_radius, circularization_impulse

    problem = problem_from_args(args)
    bounds = problem.cl_bounds
    if bounds is not None and not bounds[0] <= args.cl <= bounds[1]:
        raise UserError(f"--cl {args.cl:g}: outside the vehicle's bounds [C_L_min, C_L_max] = "
                        f"[{bounds[0]:g}, {bounds[1]:g}] of {config_label(args)}")
    traj = simulate(problem, args.cl, model=args.model, t_max=args.t_max, dense=True)
    # The minimum altitude and the peak heating rate between the integrator's samples, from its
    # dense output (the samples are up to max_step apart).
    sol = traj.extra["sol"]
    ir, iv = (0, 1) if args.model == "planar" else (2, 3)
    rE = problem.earth.radius_km
    atm, heat = problem.atmosphere, problem.heating

    def neg_altitude(s: float) -> float:
        return -(float(sol(s)[ir]) - rE)

    def qdot(s: float) -> float:
        x = sol(s)
        h = float(x[ir]) - rE
        if h < 0.0:
            return 0.0
        return float(heat.rate(float(atm.density(h)), float(x[iv])))

    min_alt = -_refine_extremum(neg_altitude, traj.t, int(np.argmin(traj.altitude_km)))
    peak_q = _refine_extremum(qdot, traj.t, int(np.argmax(traj.qdot_w_cm2)))
    r, V, gamma = traj.exit_state
    final: dict[str, float | None] = {"final_apogee_altitude_km": None, "delta_v2_km_s": None}
    mu = problem.earth.mu_km3_s2
    if traj.status == "exit" and 0.5 * V * V - mu / r < 0.0:
        final["final_apogee_altitude_km"] = apoapsis_radius(mu, r, V, gamma) - rE
        final["delta_v2_km_s"] = circularization_impulse(mu, r, V, gamma)
    where = {"exit": "exit", "impact": "impact", "timeout": "final"}.get(traj.status, "final")
    data = {
        "config": config_label(args),
        "model": args.model,
        "C_L": args.cl,
        "status": traj.status,
        "flight_time_s": traj.flight_time_s,
        f"{where}_state": {"altitude_km": r - rE, "speed_km_s": V, "gamma_rad": gamma,
                           "gamma_deg": gamma / DEG, "e_km2_s2": mu / r - 0.5 * V * V},
        "min_altitude_km": min_alt,
        "peak_qdot_w_cm2": peak_q,
        "peak_load_g": float(np.max(traj.load_g)),
        **final,
    }
    meaning = {"exit": "left the atmosphere", "impact": "reached the surface",
               "timeout": f"still in the atmosphere after {args.t_max:g} s"}
    t = Table()
    t.section(f"Time-domain pass at C_L = {args.cl:g} ({args.model} model, "
              f"{config_label(args)})")
    t.row("status", traj.status, meaning.get(traj.status, ""))
    t.row("flight time", _f(traj.flight_time_s, 2), "s")
    t.row(f"{where} altitude", _f(r - rE, 3), "km")
    t.row(f"{where} speed", _f(V), "km/s")
    t.row(f"{where} flight-path angle", _f(gamma / DEG), f"deg ({gamma:.5f} rad)")
    t.row("minimum altitude", _f(min_alt, 3), "km")
    t.row("peak heating rate", _f(peak_q, 2), "W/cm^2")
    t.row("peak load factor (samples)", _f(data["peak_load_g"], 3), "g")
    if final["final_apogee_altitude_km"] is not None:
        t.row("exit orbit apogee altitude", _f(final["final_apogee_altitude_km"], 1), "km")
        t.row("dV2 to circularise there", _f(final["delta_v2_km_s"]), "km/s")
    emit(args, out, data, t)
    return EXIT_OK


register(Command(
    name="simulate",
    help="fly the pass in time at a constant lift coefficient",
    description=(
        "Integrate the time-domain equations of motion from the entry state at the top of the "
        "atmosphere with a constant C_L until the vehicle leaves the atmosphere, reaches the "
        "surface or runs out of time, and print the final state, the flight time, the minimum "
        "altitude and the peak heating rate (report eq. 29)."
    ),
    add_arguments=_simulate_arguments,
    run=_simulate,
    examples=("aeroassist simulate --cl 0.5",
              "aeroassist simulate --config examples/report.toml --cl 0.3 --model full --json"),
))



# -- aeroassist solve --------------------------------------------------------------------------
SOLVE_METHODS = ("collocation", "shooting", "multiple-shooting", "direct")


def _solve_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_option(parser)
    parser.add_argument("--c2", metavar="X", type=finite_float, default=None,
                        help="the drag weight c2bar of the cost (32) (default: the config's)")
    parser.add_argument("--cl-min", metavar="X", type=finite_float, default=None,
                        help="lower bound on C_L (default: the config's, or unbounded)")
    parser.add_argument("--cl-max", metavar="X", type=finite_float, default=None,
                        help="upper bound on C_L (default: the config's, or unbounded)")
    parser.add_argument("--method", choices=SOLVE_METHODS, default="collocation",
                        help="indirect: collocation (default), shooting, multiple-shooting; or "
                             "direct (collocation NLP with IPOPT)")
    parser.add_argument("--nodes", metavar="N", type=int, default=16,
                        help="multiple-shooting intervals (default 16)")
    parser.add_argument("--out", metavar="DIR", default="aeroassist-solve",
                        help="folder for solution.json (default ./aeroassist-solve)")
    add_json_option(parser)
    _direct_cli_arguments(parser)


def _direct_cli_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the direct method (path limits); see aeroassist.solvers.direct."""
    parser.add_argument("--qdot-max", metavar="X", type=positive_float, default=None,
                        help="heating-rate limit, W/cm^2 (direct method)")
    parser.add_argument("--load-max", metavar="X", type=positive_float, default=None,
                        help="load-factor limit sqrt(L^2+D^2)/(m g0), g (direct method)")
    parser.add_argument("--minimize-peak-qdot", action="store_true",
                        help="find the lowest peak heating rate of any admissible pass "
                             "(direct method)")


def problem_for_solve(args: argparse.Namespace) -> TransferProblem:
    """The problem of ``aeroassist solve``: the config with --c2, --cl-min/max, limits applied."""
    import dataclasses

    problem = problem_from_args(args)
    if args.c2 is not None:
        problem = problem.with_weights(c2bar=args.c2)
    if args.cl_min is not None or args.cl_max is not None:
        lo = args.cl_min if args.cl_min is not None else problem.vehicle.C_L_min
        hi = args.cl_max if args.cl_max is not None else problem.vehicle.C_L_max
        problem = problem.with_cl_bounds(lo, hi)
    if getattr(args, "qdot_max", None) is not None or getattr(args, "load_max", None) is not None:
        limits = dataclasses.replace(
            problem.limits,
            qdot_max_w_cm2=args.qdot_max if args.qdot_max is not None
            else problem.limits.qdot_max_w_cm2,
            load_max_g=args.load_max if args.load_max is not None else problem.limits.load_max_g,
        )
        problem = problem.replace(limits=limits)
    return problem


def solution_table(solution, title: str) -> Table:
    """The summary table of a Solution (used by solve and study)."""
    s = solution.summary()
    v = solution.verification
    t = Table()
    t.section(title)
    t.row("status", "converged" if solution.success else "FAILED", solution.message)
    t.row("J, cost (32)", _f(s["cost"], 8))
    t.row("flight time", _f(s["flight_time_s"], 2), "s")
    t.row("minimum altitude", _f(s["min_altitude_km"], 3), "km")
    t.row("peak heating rate", _f(s["peak_qdot_w_cm2"], 2), "W/cm^2")
    t.row("peak load factor", _f(s["peak_load_g"], 3), "g")
    t.row("maximum flight-path angle", _f(s["max_gamma_deg"], 4), "deg")
    t.row("C_L at entry", _f(s["C_L_entry"], 5))
    t.row("C_L at exit", _f(s["C_L_exit"], 5))
    t.row("exit speed", _f(s["exit_V"], 8), "km/s")
    t.row("exit flight-path angle", _f(s["exit_gamma"], 8), "rad")
    t.row("dV2 to circularise", _f(s["delta_v2_km_s"], 6), "km/s")
    t.row("iterations", str(s["iterations"]))
    t.row("function evaluations", str(s["function_evaluations"]))
    t.row("solve time", _f(s["solve_time_s"], 3), "s")
    for k, val in solution.residuals.items():
        t.row(f"residual {k}", f"{val:.3g}")
    if v:
        t.section("Verification (time-domain re-integration with C_L(e), and dH/de)")
        for k, unit in (("exit_V_error", "km/s"), ("exit_gamma_error", "rad"),
                        ("exit_radius_error_km", "km"), ("dH_de_error", "relative")):
            if k in v:
                t.row(k, f"{v[k]:.3g}", unit)
    for c in solution.extra.get("constraints", []) or []:
        t.section("Path constraints") if c is solution.extra["constraints"][0] else None
        ranges = ", ".join(f"[{a:.4f}, {b:.4f}]" for a, b in c.get("active_e_ranges", []))
        t.row(f"{c['name']} <= {c['limit']:g} {c.get('unit', '')}",
              f"max {c.get('max_value', float('nan')):.4g}", f"active on e in {ranges or 'none'}")
    return t


def _solve(args: argparse.Namespace, out: TextIO) -> int:
    import pathlib

    from .solvers import solve

    problem = problem_for_solve(args)
    if args.nodes < 1:
        raise UserError(f"--nodes {args.nodes}: must be >= 1")
    direct_only = args.qdot_max is not None or args.load_max is not None or args.minimize_peak_qdot
    if direct_only and args.method != "direct":
        raise UserError("--qdot-max, --load-max and --minimize-peak-qdot need --method direct")
    if args.method == "direct":
        from .solvers.direct import solve_direct

        solution = solve_direct(problem, minimize_peak_qdot=args.minimize_peak_qdot, throw=False)
    else:
        solution = solve(problem, method=args.method, nodes=args.nodes, throw=False)
    folder = pathlib.Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    data = solution.to_json_dict()
    if not solution.success:  # never a plausible-looking trajectory from a failed solve
        for k in ("e", "t", "V", "gamma", "C_L", "p_V", "p_gamma", "altitude_km", "qdot_w_cm2",
                  "load_g"):
            data[k] = []
    path = folder / "solution.json"
    path.write_text(json.dumps(_jsonable(data), indent=1, allow_nan=False) + "\n")
    bounds = problem.cl_bounds
    label = (f"{args.method}, c2bar = {problem.cost.c2bar:g}, C_L "
             + ("unbounded" if bounds is None else f"in [{bounds[0]:g}, {bounds[1]:g}]"))
    if args.json:
        out.write(json.dumps(_jsonable(solution.summary() | {"message": solution.message,
                                                             "solution_json": str(path)}),
                             indent=2, allow_nan=False) + "\n")
    else:
        out.write(solution_table(solution, f"Optimal pass ({label}; {config_label(args)})")
                  .render())
        out.write(f"\nwrote {path}\n")
    if not solution.success:
        sys.stderr.write(f"{PROG}: solve failed: {solution.message}\n")
        return EXIT_FAILURE
    return EXIT_OK


register(Command(
    name="solve",
    help="solve the optimal pass (indirect or direct method) and write solution.json",
    description=(
        "Solve the optimal control problem of the atmospheric pass (report sections 3-4): "
        "minimise J = int (c1bar V^3/C_D + c2bar/V) de subject to the energy-domain dynamics "
        "(20)-(21), the entry and exit states and the C_L bounds. The indirect methods solve "
        "the necessary conditions (co-states by automatic differentiation, the control law "
        "minimising the Hamiltonian over the admissible C_L) from an automatic initial guess; "
        "every solution is verified by re-integrating the time-domain equations (7)-(9) with "
        "C_L flown as a function of energy. Prints a summary and writes DIR/solution.json "
        "(km, km/s, s, rad, W/cm^2). Exit status 0 only for a converged, verified solution."
    ),
    add_arguments=_solve_arguments,
    run=_solve,
    examples=("aeroassist solve",
              "aeroassist solve --c2 0 --cl-min -1 --cl-max 1 --method multiple-shooting",
              "aeroassist solve --method direct --qdot-max 80 --out run1"),
))


# -- the parser and main -------------------------------------------------------------------
_DESCRIPTION = """\
Optimal guidance of aeroassisted coplanar orbital transfer with the energy model of the report
"Optimal Aeroassisted Coplanar Orbital Transfer Using an Energy Model": a vehicle leaves a high
circular orbit, dips into the atmosphere to lose energy by drag, and climbs out to a low orbit.
The lift coefficient C_L is the control; the atmospheric pass is described with the energy
e = -E/m as the independent variable (report eqs. 20-21).

Units are km, s and kg, angles in degrees or radians as each name says. A problem is described
by a TOML file (--config FILE, see examples/report.toml); without one, the report's case is used.
"""

_EXIT_STATUS = """\
exit status:
  0  success
  1  a numerical failure (the message says which)
  2  a usage or configuration error (one line on stderr)
"""


def build_parser() -> argparse.ArgumentParser:
    """The parser with every registered command."""
    examples = [ex for cmd in _COMMANDS.values() for ex in cmd.examples]
    epilog = "examples:\n" + "".join(f"  {ex}\n" for ex in examples) + "\n" + _EXIT_STATUS
    parser = _Parser(prog=PROG, description=_DESCRIPTION, epilog=epilog,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for cmd in _COMMANDS.values():
        p = sub.add_parser(
            cmd.name, help=cmd.help, description=textwrap.fill(cmd.description, width=88),
            epilog=("examples:\n" + "".join(f"  {ex}\n" for ex in cmd.examples)
                    if cmd.examples else None),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        cmd.add_arguments(p)
    return parser


def _one_line(message: str) -> str:
    return " ".join(str(message).split()) or "unknown error"


def _fail(message: str, status: int = EXIT_USAGE) -> int:
    print(f"{PROG}: error: {_one_line(message)}", file=sys.stderr)
    return status


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except _UsageError as exc:
        return _fail(str(exc))
    except SystemExit as exc:  # --help and --version
        return int(exc.code or 0) if not isinstance(exc.code, str) else _fail(exc.code)
    if args.command is None:
        return _fail(f"no command given; the commands are {', '.join(_COMMANDS)} "
                     f"(see '{PROG} --help')")
    try:
        return _COMMANDS[args.command].run(args, sys.stdout)
    except (UserError, ConfigError, ValueError) as exc:
        return _fail(str(exc))
    except RuntimeError as exc:
        return _fail(str(exc), EXIT_FAILURE)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())

