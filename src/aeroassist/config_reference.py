"""The configuration reference, generated from the code that validates a configuration.

One source: the keys are :data:`aeroassist.config.SECTIONS`, the defaults are the report's case as
:func:`aeroassist.config.problem_to_mapping` writes it, and the allowed range of every number is
what the validator itself says when it is given a value far outside it (the messages of
:mod:`aeroassist._validate` and the dataclasses' ``__post_init__``).  Only the one-line
descriptions are written here, in :data:`KEY_HELP`; a key without one is an error, so the
reference cannot fall behind the schema.  The documentation site renders :func:`markdown`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from .config import SECTIONS, ConfigError, problem_from_mapping, problem_to_mapping

__all__ = ["KEY_HELP", "SECTION_HELP", "allowed", "markdown"]

#: What each section describes.
SECTION_HELP: dict[str, str] = {
    "earth": "The central body (report: μ = 398600 km³/s², r_E = 6371 km).",
    "atmosphere": "The density model; `model` selects which of the other keys apply.",
    "vehicle": "The drag polar C_D = C_D0 + K C_L² (eq. 11), the ballistic ratio and the optional "
               "bounds of the control C_L.",
    "heating": "The stagnation-point heating law; `model` selects which of the other keys apply.",
    "entry": "The state at the top of the atmosphere where the pass starts (eq. 27).",
    "exit": "The state at the top of the atmosphere where the pass ends (eq. 28).",
    "cost": "The weights of the cost (32), J = ∫ (c̄1 V³/C_D + c̄2/V) de.",
    "orbits": "The orbits around the pass: the initial circular orbit and the de-orbit ellipse.",
    "limits": "Path constraints, imposed by the direct method; none is imposed by default.",
}

#: One line per ``(section, key)``: what it is (the unit is in the key's name).
KEY_HELP: dict[tuple[str, str], str] = {
    ("earth", "mu_km3_s2"): "gravitational parameter μ",
    ("earth", "radius_km"): "mean radius r_E (the altitude h = r − r_E, eq. 25)",
    ("earth", "rotation_rad_s"): "rotation rate ω; enters the full equations (1)-(6) only",
    ("atmosphere", "model"): '"exponential" (eq. 24), "us1976" or "nrlmsis"',
    ("atmosphere", "top_altitude_km"): "top of the atmosphere: where the pass starts and ends",
    ("atmosphere", "rho0_kg_km3"): "exponential: the fitted density constant ρ0 of eq. (24) "
                                   "(the report's 7.769e10 is not a real sea-level density)",
    ("atmosphere", "scale_height_km"): "exponential: the scale height β⁻¹ of eq. (24)",
    ("atmosphere", "f107"): "nrlmsis: daily F10.7 solar flux (sfu), required",
    ("atmosphere", "f107a"): "nrlmsis: 81-day mean F10.7 (sfu), required",
    ("atmosphere", "ap"): "nrlmsis: daily geomagnetic Ap index, required",
    ("atmosphere", "latitude_deg"): "nrlmsis: geodetic latitude of the density profile, required",
    ("atmosphere", "longitude_deg"): "nrlmsis: longitude of the density profile, required",
    ("atmosphere", "date"): "nrlmsis: UTC date-time of the profile (TOML date-time), required",
    ("atmosphere", "version"): "nrlmsis: model version, 2.0 or 2.1",
    ("vehicle", "C_D0"): "zero-lift drag coefficient (eq. 11)",
    ("vehicle", "K"): "induced-drag factor (eq. 11)",
    ("vehicle", "mass_to_area_kg_m2"): "mass over reference area m/S (S̄ = S/m, eq. 14)",
    ("vehicle", "C_L_min"): "lower bound of the lift coefficient (optional; none: unbounded)",
    ("vehicle", "C_L_max"): "upper bound of the lift coefficient (optional; none: unbounded)",
    ("vehicle", "C_L_trim"): "trimmed lift coefficient of bank-angle control (`--control bank`; "
                             "optional, default 0.5; `--cl-trim` overrides it): the vehicle "
                             "flies C_L_trim and its drag C_D0 + K C_L_trim², the plan the "
                             "vertical lift C_L_trim cos σ",
    ("heating", "model"): '"report" (Q̇ = A ρ^½ V³, eq. 29) or "sutton-graves"',
    ("heating", "A"): "report: the constant of eq. (29), W/cm² for ρ in kg/km³ and V in km/s",
    ("heating", "nose_radius_m"): "sutton-graves: nose radius, required",
    ("heating", "k_si"): "sutton-graves: the constant k in SI units",
    ("entry", "speed_km_s"): "speed",
    ("entry", "gamma_deg"): "flight-path angle (negative: descending); or gamma_rad, not both",
    ("entry", "gamma_rad"): "flight-path angle in radians; or gamma_deg, not both",
    ("entry", "altitude_km"): "altitude; must equal the top of the atmosphere",
    ("entry", "latitude_deg"): "latitude where the pass starts (full equations: where on the "
                               "orbit plane the entry happens; at most the inclination); or "
                               "latitude_rad, not both",
    ("entry", "latitude_rad"): "the entry latitude in radians; or latitude_deg, not both",
    ("entry", "heading"): '"ascending" or "descending": which crossing of the entry latitude '
                          "(the heading follows from the inclination)",
    ("exit", "speed_km_s"): "speed",
    ("exit", "gamma_deg"): "flight-path angle (positive: climbing); or gamma_rad, not both",
    ("exit", "gamma_rad"): "flight-path angle in radians; or gamma_deg, not both",
    ("exit", "altitude_km"): "altitude; must equal the top of the atmosphere",
    ("cost", "c1bar"): "weight of the heating term, c̄1 = 2A²c1/S̄ (eq. 33)",
    ("cost", "c2bar"): "weight of the drag term, c̄2 = c2 (eq. 33)",
    ("orbits", "initial_altitude_km"): "altitude of the initial circular orbit",
    ("orbits", "perigee_radius_km"): "perigee radius of the de-orbit ellipse (inside the "
                                     "atmosphere)",
    ("orbits", "inclination_deg"): "inclination of the orbit plane (0: equatorial prograde, "
                                   "180: retrograde); or inclination_rad, not both",
    ("orbits", "inclination_rad"): "the inclination in radians; or inclination_deg, not both",
    ("limits", "qdot_max_w_cm2"): "heating-rate limit",
    ("limits", "load_max_g"): "aerodynamic load-factor limit √(L² + D²)/(m g0)",
    ("limits", "dynamic_pressure_max_kpa"): "dynamic-pressure limit ½ρV²",
    ("limits", "min_altitude_km"): "lowest admissible altitude",
}

# A valid context for the keys that belong to one model of their section.
_CONTEXT: dict[tuple[str, str], dict[str, Any]] = {
    **{("atmosphere", k): {"model": "nrlmsis", "f107": 150.0, "f107a": 150.0, "ap": 4.0,
                           "latitude_deg": 0.0, "longitude_deg": 0.0,
                           "date": "2024-03-20T12:00:00"}
       for k in ("f107", "f107a", "ap", "latitude_deg", "longitude_deg", "date", "version")},
    ("heating", "nose_radius_m"): {"model": "sutton-graves"},
    ("heating", "k_si"): {"model": "sutton-graves", "nose_radius_m": 1.0},
}
_TEXT_KEYS = {("atmosphere", "model"), ("heating", "model"), ("atmosphere", "date"),
              ("entry", "heading")}
_PROBE = 1.0e30


#: Other sections a probe needs (the entry latitude's range depends on the inclination: a
#: polar orbit reaches every latitude).
_OTHER_SECTIONS: dict[tuple[str, str], dict[str, dict[str, Any]]] = {
    ("entry", "latitude_deg"): {"orbits": {"inclination_deg": 90.0}},
    ("entry", "latitude_rad"): {"orbits": {"inclination_deg": 90.0}},
}


def _rejection(section: str, key: str, value: Any) -> str | None:
    """The validator's reason for rejecting ``[section] key = value``, or None if accepted."""
    table = {**_CONTEXT.get((section, key), {}), key: value}
    try:
        problem_from_mapping({**_OTHER_SECTIONS.get((section, key), {}), section: table},
                             "probe")
    except ConfigError as exc:
        text = str(exc)
        return text.split(": ", 2)[-1] if text.count(": ") >= 2 else text
    except Exception:  # a model that accepts the value but cannot evaluate it
        return None
    return None


def allowed(section: str, key: str) -> str:
    """The allowed values of ``[section] key``, in the validator's own words."""
    if (section, key) in _TEXT_KEYS:
        return "text (see the description)"
    low = _rejection(section, key, -_PROBE)
    high = _rejection(section, key, _PROBE)
    if low is not None and low == high:
        return low
    parts = [p for p in (low, high) if p is not None]
    if not parts:
        return "any finite number"
    return "; ".join(parts)


def _default(defaults: Mapping[str, Mapping[str, Any]], section: str, key: str) -> str:
    value = defaults.get(section, {}).get(key)
    if value is None:
        if section == "entry" and key == "gamma_deg":
            return f"{math.degrees(defaults['entry']['gamma_rad']):.6g}"
        if section == "exit" and key == "gamma_deg":
            return f"{math.degrees(defaults['exit']['gamma_rad']):.6g}"
        return "—"
    if isinstance(value, str):
        return f'"{value}"'
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def markdown() -> str:
    """The reference as Markdown: one table per section (key, report default, allowed, meaning).

    Raises
    ------
    KeyError
        A key of :data:`~aeroassist.config.SECTIONS` has no entry in :data:`KEY_HELP` (or a
        section none in :data:`SECTION_HELP`).
    """
    from .problem import TransferProblem

    missing = [f"[{s}] {k}" for s, keys in SECTIONS.items() for k in keys
               if (s, k) not in KEY_HELP]
    missing += [f"[{s}]" for s in SECTIONS if s not in SECTION_HELP]
    if missing:
        raise KeyError(f"no description for {', '.join(missing)} in aeroassist.config_reference")
    defaults = problem_to_mapping(TransferProblem.report_case(c2=1.0))
    lines: list[str] = []
    for section, keys in SECTIONS.items():
        lines += [f"## `[{section}]`", "", SECTION_HELP[section], "",
                  "| key | report's value | allowed | meaning |", "|---|---|---|---|"]
        for key in keys:
            lines.append(f"| `{key}` | {_default(defaults, section, key)} | "
                         f"{allowed(section, key)} | {KEY_HELP[(section, key)]} |")
        lines.append("")
    return "\n".join(lines)
