"""``aeroassist guide``: one guided pass; the options shared with ``montecarlo``."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TextIO

from .._argtypes import finite_float, positive_float
from .._json import jsonable
from ..config import DEFAULT_C_L_TRIM, DEFAULT_PLAN_K_FRACTION
from ..constants import DEG
from ._common import (
    EXIT_OK,
    PROG,
    Command,
    Table,
    UserError,
    _f,
    add_config_option,
    add_json_option,
    config_label,
    emit,
    problem_from_args,
    register,
)

GUIDANCE_LAWS = ("open-loop", "stored", "closed-loop")
#: The heat-rate limiter's default with --model full, lift control and the closed loop: the
#: issue's 1.1 x the design's peak (benchmarks/README.md, "Lift control: heating").
DEFAULT_HEATING_LIMIT = 1.1


def _heating_limit_arg(text: str):
    """argparse type of --heating-limit: a finite number or ``off``."""
    return "off" if text.strip().lower() == "off" else finite_float(text)


def _guidance_common_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_option(parser)
    parser.add_argument("--law", choices=GUIDANCE_LAWS, default="closed-loop",
                        help="closed-loop (default): re-solve the remaining optimal pass every "
                             "--update-interval seconds from the current state; open-loop: the "
                             "nominal optimal C_L(e); stored: a table of optima over the density "
                             "bias, interpolated at the bias estimated from the measured drag")
    parser.add_argument("--model", choices=("planar", "full"), default="planar",
                        help="truth equations: planar (7)-(9) (default) or full (1)-(6) over "
                             "the rotating Earth")
    parser.add_argument("--update-interval", metavar="S", type=positive_float, default=5.0,
                        help="seconds between guidance updates (stored, closed-loop; default 5)")
    parser.add_argument("--heating-limit", metavar="RATIO|off", type=_heating_limit_arg,
                        default=None,
                        help="closed-loop with --model full and lift control: hold the peak "
                             "heating rate under RATIO x the design's peak as the vehicle sees "
                             "it, less an 8 %% margin (the heat-rate limiter, from the measured "
                             "drag); default: on at "
                             f"{DEFAULT_HEATING_LIMIT:g} with --model full, lift control and "
                             "the closed loop, 'off' flies the plan alone. The planar report "
                             "world (--model planar) flies the plan alone and refuses a RATIO")
    parser.add_argument("--nav", choices=("perfect", "errors"), default="perfect",
                        help="perfect (default): the guidance sees the true state and drag; "
                             "errors: entry-state knowledge errors and accelerometer bias and "
                             "noise drawn per flight (sigmas: --nav-* options)")
    for opt, dflt, what in (("--nav-radius-km", 0.1, "entry radius knowledge error, km"),
                            ("--nav-speed-m-s", 1.0, "entry speed knowledge error, m/s"),
                            ("--nav-gamma-deg", 0.005, "entry flight-path angle knowledge "
                                                       "error, deg"),
                            ("--accel-bias-ug", 50.0, "accelerometer bias, micro-g"),
                            ("--accel-noise-ug", 10.0, "accelerometer noise per measurement, "
                                                       "micro-g")):
        parser.add_argument(opt, metavar="X", type=finite_float, default=dflt,
                            help=f"1-sigma {what} with --nav errors (default {dflt:g})")
    parser.add_argument("--control", choices=("lift", "bank"), default="lift",
                        help="lift (default): the vehicle flies the commanded C_L; bank: it "
                             "flies --cl-trim and modulates the bank angle so that the vertical "
                             "lift follows the plan, with bank reversals (needs --model full); "
                             "the plan is posed with the trimmed vehicle's drag, which the closed "
                             "loop's re-planner does not converge on yet "
                             "(benchmarks/README.md)")
    parser.add_argument("--cl-trim", metavar="X", type=finite_float, default=None,
                        help="with --control bank: trimmed lift coefficient C_L_trim, in (0, 5] "
                             "(default: the configuration's [vehicle] C_L_trim, else "
                             f"{DEFAULT_C_L_TRIM:g})")
    for opt, dflt, what in (
                            ("--bank-margin", 0.1, "the plan's |C_L| <= (1 - margin) C_L_trim, "
                                                   "margin in [0, 0.5]"),
                            ("--bank-plan-k", DEFAULT_PLAN_K_FRACTION,
                             "the plan's induced-drag factor K' as a fraction of K, in (0, 1] "
                             "(C_D0' = C_D(C_L_trim) - K' C_L_trim^2: the plan's drag at "
                             "C_L_trim is the vehicle's)"),
                            ("--bank-rate", 20.0, "bank-rate limit, deg/s, in (0, 90]"),
                            ("--bank-accel", 5.0, "bank-acceleration limit, deg/s^2, in (0, 90]"),
                            ("--corridor-entry", 0.5, "lateral corridor half-width at the entry "
                                                      "energy, deg, in (0, 10]"),
                            ("--corridor-exit", 0.02, "lateral corridor half-width at the exit "
                                                      "energy, deg, in (0, --corridor-entry]")):
        parser.add_argument(opt, metavar="X", type=finite_float, default=dflt,
                            help=f"with --control bank: {what} (default {dflt:g})")


def _bank_control(args: argparse.Namespace):
    """The BankControl of --control bank (None for --control lift); a bad value exits 2."""
    from ..guidance.bank import BankControl

    if args.control == "lift":
        return None
    if args.model != "full":
        raise UserError("--control bank: needs --model full (the planar equations have no "
                        "heading to bank into)")
    trim = args.cl_trim
    if trim is None and getattr(args, "config", None) is not None:
        from ..config import load_trim

        trim = load_trim(args.config)
    try:
        return BankControl(C_L_trim=DEFAULT_C_L_TRIM if trim is None else trim,
                           margin=args.bank_margin, plan_K_fraction=args.bank_plan_k,
                           max_rate_deg_s=args.bank_rate, max_accel_deg_s2=args.bank_accel,
                           corridor_entry_deg=args.corridor_entry,
                           corridor_exit_deg=args.corridor_exit)
    except ValueError as exc:
        names = {"vehicle.C_L_trim": "--cl-trim", "bank margin": "--bank-margin",
                 "bank plan K fraction": "--bank-plan-k",
                 "bank rate limit": "--bank-rate", "bank acceleration limit": "--bank-accel",
                 "corridor at entry": "--corridor-entry", "corridor at exit": "--corridor-exit"}
        text = str(exc)
        for k, v in names.items():
            text = text.replace(k, v) if text.startswith(k) else text
        raise UserError(text) from None


def _guidance_law(args: argparse.Namespace):
    from ..guidance import law_from_name

    limit = args.heating_limit
    if limit is not None and limit != "off":
        if args.law != "closed-loop":
            raise UserError("--heating-limit: only with --law closed-loop")
        if not 0.5 <= limit <= 10.0:
            raise UserError(f"--heating-limit {limit:g}: must be in [0.5, 10]")
        # the limiter's reference is the design's peak as the vehicle sees it over the
        # rotating Earth; the planar report world flies the plan alone, the bank channel its
        # predictor-corrector (which has no limiter)
        if getattr(args, "model", "planar") != "full":
            raise UserError("--heating-limit: only with --model full (the planar report world "
                            "flies the plan alone)")
        if getattr(args, "control", "lift") != "lift":
            raise UserError("--heating-limit: only with --control lift (the bank "
                            "predictor-corrector has no heat-rate limiter)")
    elif limit is None and args.law == "closed-loop" and getattr(args, "model", "") == "full" \
            and getattr(args, "control", "lift") == "lift":
        limit = DEFAULT_HEATING_LIMIT
    if limit is not None and limit != "off":
        return law_from_name(args.law, update_interval_s=args.update_interval,
                             heating_limit=limit)
    if args.law == "open-loop":
        return law_from_name("open-loop")
    return law_from_name(args.law, update_interval_s=args.update_interval)


def _navigation_model(args: argparse.Namespace):
    """The NavigationModel of --nav errors (None for --nav perfect)."""
    from ..guidance.navigation import NavigationModel

    if args.nav == "perfect":
        return None
    return NavigationModel(radius_km=args.nav_radius_km, speed_m_s=args.nav_speed_m_s,
                           gamma_deg=args.nav_gamma_deg, accel_bias_micro_g=args.accel_bias_ug,
                           accel_noise_micro_g=args.accel_noise_ug)


def _design_peak(des, model: str) -> dict:
    """The design's peak heating rate as the vehicle sees it, with its frame."""
    from ..guidance.truth import design_heating

    h = design_heating(des, omega=0.0 if model == "planar" else None)
    return {"nominal_peak_qdot_w_cm2": h.peak_relative_w_cm2,
            "nominal_peak_qdot_frame": "inertial" if h.omega == 0.0 else "earth-relative",
            "nominal_peak_qdot_inertial_w_cm2": h.peak_inertial_w_cm2}


def _guidance_design(problem, law, out: TextIO, control=None, rotating: bool = False):
    from ..guidance import design

    biases = getattr(law, "biases", None)
    sys.stderr.write(f"{PROG}: nominal optimal pass{' and stored table' if biases else ''} "
                     f"(solved once, then loaded from the cache)\n")
    if control is not None:  # the plan's vehicle: trimmed drag, bounded lift (BankControl)
        return control.design(problem, table_biases=biases)
    # the full truth: the design solved for the Earth-relative flow the vehicle sees
    return design(problem, table_biases=biases, rotating=rotating)


def _guide_arguments(parser: argparse.ArgumentParser) -> None:
    _guidance_common_arguments(parser)
    parser.add_argument("--seed", metavar="N", type=int, default=None,
                        help="draw the dispersions of Monte Carlo sample --sample of a run with "
                             "seed N (the montecarlo defaults); the options below override "
                             "single values. Without --seed the flight is nominal except for "
                             "the options given")
    parser.add_argument("--sample", metavar="I", type=int, default=0,
                        help="the Monte Carlo sample index with --seed (default 0)")
    parser.add_argument("--density-bias", metavar="X", type=positive_float, default=None,
                        help="true/model density factor (1.2 = 20 %% denser)")
    parser.add_argument("--scale-height-error", metavar="X", type=finite_float, default=None,
                        help="relative scale-height error (0.1 = 10 %% larger)")
    parser.add_argument("--profile-rms", metavar="X", type=finite_float, default=None,
                        help="rms of the random density profile (0.1 = 10 %%); its seed is "
                             "--seed (0 without)")
    parser.add_argument("--cd0-scale", metavar="X", type=positive_float, default=None,
                        help="true C_D0 / model C_D0")
    parser.add_argument("--k-scale", metavar="X", type=positive_float, default=None,
                        help="true K / model K")
    parser.add_argument("--entry-gamma-error", metavar="DEG", type=finite_float, default=None,
                        help="entry flight-path angle error, deg")
    parser.add_argument("--entry-speed-error", metavar="KM_S", type=finite_float, default=None,
                        help="entry speed error, km/s")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="also write DIR/flight.json (summary, every guidance update, the "
                             "trajectory)")
    add_json_option(parser)


def _guide_dispersion(args: argparse.Namespace):
    import dataclasses

    from ..guidance import Dispersion, DispersionModel

    nav = _navigation_model(args)
    if args.seed is not None:
        if args.seed < 0 or args.sample < 0:
            raise UserError(f"--seed {args.seed} --sample {args.sample}: must be >= 0")
        d = DispersionModel(nav=nav).sample_index(args.seed, args.sample)
    else:
        d = Dispersion()
        if nav is not None:  # the navigation errors of sample --sample of seed 0
            d = dataclasses.replace(d, nav=DispersionModel(nav=nav).sample_index(
                0, max(args.sample, 0)).nav)
    changes = {}
    for opt, field in (("density_bias", "density_bias"),
                       ("scale_height_error", "scale_height_error"),
                       ("profile_rms", "profile_rms"), ("cd0_scale", "cd0_scale"),
                       ("k_scale", "k_scale"), ("entry_speed_error", "entry_speed_error_km_s")):
        v = getattr(args, opt)
        if v is not None:
            changes[field] = v
    if args.entry_gamma_error is not None:
        changes["entry_gamma_error_rad"] = args.entry_gamma_error * DEG
    if args.profile_rms is not None and args.seed is None:
        changes["profile_seed"] = 0
    return dataclasses.replace(d, **changes) if changes else d


def _guide(args: argparse.Namespace, out: TextIO) -> int:
    import pathlib

    import numpy as np

    from ..guidance import TruthSettings, fly

    problem = problem_from_args(args)
    control = _bank_control(args)
    dispersion = _guide_dispersion(args)
    law = _guidance_law(args)
    des = _guidance_design(problem, law, out, control, rotating=args.model == "full")
    result = fly(des, law, dispersion, settings=TruthSettings(model=args.model, control=control))
    s = result.summary()
    nominal_dv2 = des.delta_v2_km_s
    data = {"config": config_label(args), "law": law.describe(), "truth_model": args.model,
            "control_options": {"control": "lift"} if control is None else control.describe(),
            "dispersion": dispersion.as_dict(), **s,
            "nominal_delta_v2_km_s": nominal_dv2,
            "nominal_exit_V_km_s": des.summary["exit_V"],
            "nominal_exit_gamma_rad": des.summary["exit_gamma"],
            "nominal_apogee_altitude_km": des.summary["final_altitude_km"],
            # the design's peak as the vehicle sees it (Earth-relative flow; the planar truth
            # does not rotate) and the energy model's own inertial-speed figure
            **_design_peak(des, args.model),
            # the exit orbit from the inertial exit velocity, and the Earth-relative exit state
            "exit_inertial": result.exit_inertial, "exit_relative": result.exit_relative}
    if args.out is not None:
        folder = pathlib.Path(args.out)
        folder.mkdir(parents=True, exist_ok=True)
        full = dict(data, updates=[u.as_dict() for u in result.updates],
                    trajectory={k: np.asarray(v).tolist() for k, v in result.trajectory.items()})
        path = folder / "flight.json"
        path.write_text(json.dumps(jsonable(full), indent=1, allow_nan=False) + "\n")
        data["flight_json"] = str(path)
    meaning = {"exit": "left the atmosphere", "skip": "left the atmosphere too fast (skip-out)",
               "impact": "fell below the floor altitude", "timeout": "still in the atmosphere",
               "diverged": "the truth integration failed"}
    t = Table()
    t.section(f"Guided pass: {law.name} ({args.model} truth, {args.control} control, "
              f"{config_label(args)})")
    d = dispersion
    t.row("density bias", _f(d.density_bias), "true/model")
    t.row("scale-height error", _f(d.scale_height_error), "relative")
    t.row("density profile rms", _f(d.profile_rms), f"(seed {d.profile_seed})")
    t.row("C_D0, K scale", f"{d.cd0_scale:.4f}, {d.k_scale:.4f}")
    t.row("entry errors", f"{d.entry_speed_error_km_s * 1e3:.2f} m/s, "
          f"{d.entry_gamma_error_rad / DEG:.4f}", "deg")
    t.section("Outcome")
    t.row("outcome", result.outcome, meaning[result.outcome])
    t.row("flight time", _f(s["flight_time_s"], 2), "s")
    t.row("exit speed error", _f(s["exit_V_error"] * 1e3, 4), "m/s")
    t.row("exit flight-path angle error", _f(s["exit_gamma_error"] * 1e3, 5), "mrad")
    t.row("exit orbit apogee altitude", _f(s["apogee_altitude_km"], 2), "km")
    t.row("dV2 to circularise there", _f(s["delta_v2_km_s"] * 1e3, 3), "m/s")
    t.row("dV2 - nominal dV2", _f(s["delta_v2_error_km_s"] * 1e3, 3),
          f"m/s (nominal {nominal_dv2 * 1e3:.3f})")
    t.row("frame of the exit figures", s["frame"])
    if args.model == "full" and result.exit_relative:
        rel = result.exit_relative
        t.row("exit orbit inclination", _f(s["exit_inclination_deg"], 4),
              f"deg (error {_f(s['exit_inclination_error_deg'], 4)})")
        t.row("Earth-relative exit speed, angle",
              f"{rel['speed_km_s']:.6f} km/s, {rel['gamma_rad']:.6f}", "rad")
    t.row("peak heating rate", _f(s["peak_qdot_w_cm2"], 2),
          f"W/cm^2 (design {data['nominal_peak_qdot_w_cm2']:.2f}, "
          f"{data['nominal_peak_qdot_frame']} flow)")
    if control is not None:
        t.row("bank reversals", str(s["reversals"]))
        t.row("max bank rate, acceleration", f"{s['max_bank_rate_deg_s']:.3f} deg/s, "
              f"{s['max_bank_accel_deg_s2']:.3f}", "deg/s^2")
    t.row("peak load factor", _f(s["peak_load_g"], 3), "g")
    t.row("minimum altitude", _f(s["min_altitude_km"], 2), "km")
    if result.updates:
        t.section("Guidance updates")
        t.row("updates", str(s["updates"]))
        if law.name == "closed-loop":
            t.row("failed (last good plan kept)", str(s["failed_updates"]))
            t.row("median Newton iterations", _f(s["median_update_iterations"], 1))
        t.row("median update time", _f(s["median_update_time_s"] * 1e3, 2), "ms")
        t.row("last density factor estimate", _f(result.updates[-1].density_factor, 4))
    if args.out is not None:
        t.section("Files")
        t.row("flight", data["flight_json"])
    emit(args, out, data, t)
    return EXIT_OK


register(Command(
    name="guide",
    help="fly one guided pass through a dispersed atmosphere",
    description=(
        "Fly the pass in the time domain through an atmosphere and a vehicle that are not the "
        "model's -- density bias, scale-height error, a random density profile, C_D0 and K "
        "errors, entry errors -- with one guidance law: the nominal optimal C_L(e) (open-loop), "
        "a table of optima over the density bias interpolated at the bias estimated from the "
        "measured drag (stored), or re-solving the remaining optimal pass every few seconds "
        "from the current state with the density model fitted to the measured drag "
        "(closed-loop; a failed re-solve keeps the last good plan). Prints the exit errors, the "
        "apogee and dV2 they imply, the peak heating rate and load, and the guidance updates."
    ),
    add_arguments=_guide_arguments,
    run=_guide,
    examples=("aeroassist guide --law closed-loop --density-bias 1.2",
              "aeroassist guide --law stored --seed 3 --sample 17 --json"),
))
