"""Configuration files: a :class:`~aeroassist.problem.TransferProblem` from TOML, and back.

A configuration file has the sections of ``examples/report.toml``::

    [earth]       mu_km3_s2, radius_km, rotation_rad_s
    [atmosphere]  model = "exponential" | "us1976" | "nrlmsis", top_altitude_km, and
                  rho0_kg_km3, scale_height_km                     (exponential)
                  f107, f107a, ap, latitude_deg, longitude_deg, date, version   (nrlmsis)
    [vehicle]     C_D0, K, mass_to_area_kg_m2, C_L_min, C_L_max (the bounds are optional),
                  C_L_trim (the trimmed C_L of bank-angle control, ``--control bank``)
    [heating]     model = "report" (A) | "sutton-graves" (nose_radius_m, k_si)
    [entry]       speed_km_s, gamma_deg or gamma_rad (not both), altitude_km,
                  latitude_deg or latitude_rad, heading = "ascending" | "descending"
    [exit]        speed_km_s, gamma_deg or gamma_rad (not both), altitude_km
    [cost]        c1bar, c2bar
    [orbits]      initial_altitude_km, perigee_radius_km, inclination_deg or inclination_rad
    [limits]      qdot_max_w_cm2, load_max_g, dynamic_pressure_max_kpa, min_altitude_km

The orbit plane (``[orbits] inclination_*``, ``[entry] latitude_*`` and ``heading``: where on
the plane the pass enters the atmosphere, northbound or southbound) and ``[earth] rotation_rad_s``
are seen by the full, rotating equations only; the entry and exit states are then inertial.

Any section or key left out takes the report's value (section 5; the limits are then not imposed
and the control is unbounded).  Unknown sections and keys, wrong types and unphysical values are
errors: a :class:`ConfigError` whose message names the file, the ``[section] key`` and the
problem, e.g. ``bad.toml: [vehicle] K = -1: must be in (0, 100]``.  The ranges themselves are
checked by the dataclasses of :mod:`aeroassist.problem` and :mod:`aeroassist.models`, so a file and
the Python API accept exactly the same problems.  Nothing is silently clamped or ignored.

The NRLMSIS indices are always explicit: nothing is downloaded.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
import re
import tomllib
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ._validate import in_range
from .constants import DEG
from .models.atmosphere import (
    REPORT_ATMOSPHERE,
    ExponentialAtmosphere,
    NRLMSISAtmosphere,
    US1976Atmosphere,
)
from .models.heating import REPORT_HEATING, ReportHeating, SuttonGraves
from .models.vehicle import REPORT_VEHICLE, Vehicle
from .problem import BoundaryState, CostWeights, Earth, Orbits, PathLimits, TransferProblem

__all__ = [
    "SECTIONS",
    "ConfigError",
    "dumps",
    "load_problem",
    "load_trim",
    "problem_from_mapping",
    "problem_to_mapping",
    "trim_from_mapping",
]


class ConfigError(ValueError):
    """A configuration that cannot be turned into a problem; the message names file and key."""


#: The keys each section accepts (``atmosphere`` and ``heating`` depend on their ``model``).
SECTIONS: dict[str, tuple[str, ...]] = {
    "earth": ("mu_km3_s2", "radius_km", "rotation_rad_s"),
    "atmosphere": ("model", "top_altitude_km", "rho0_kg_km3", "scale_height_km", "f107", "f107a",
                   "ap", "latitude_deg", "longitude_deg", "date", "version"),
    "vehicle": ("C_D0", "K", "mass_to_area_kg_m2", "C_L_min", "C_L_max", "C_L_trim"),
    "heating": ("model", "A", "nose_radius_m", "k_si"),
    "entry": ("speed_km_s", "gamma_deg", "gamma_rad", "altitude_km", "latitude_deg",
              "latitude_rad", "heading"),
    "exit": ("speed_km_s", "gamma_deg", "gamma_rad", "altitude_km"),
    "cost": ("c1bar", "c2bar"),
    "orbits": ("initial_altitude_km", "perigee_radius_km", "inclination_deg", "inclination_rad"),
    "limits": ("qdot_max_w_cm2", "load_max_g", "dynamic_pressure_max_kpa", "min_altitude_km"),
}

#: Keys that belong to each atmosphere model (``model`` and ``top_altitude_km`` are common).
_ATMOSPHERE_MODEL_KEYS: dict[str, tuple[str, ...]] = {
    "exponential": ("rho0_kg_km3", "scale_height_km"),
    "us1976": (),
    "nrlmsis": ("f107", "f107a", "ap", "latitude_deg", "longitude_deg", "date", "version"),
}
#: NRLMSIS keys that must be given (explicit space weather and place; nothing is downloaded).
_NRLMSIS_REQUIRED = ("f107", "f107a", "ap", "latitude_deg", "longitude_deg", "date")

_HEATING_MODEL_KEYS: dict[str, tuple[str, ...]] = {
    "report": ("A",),
    "sutton-graves": ("nose_radius_m", "k_si"),
}

# The report's entry and exit states (section 5): 10 km/s at -6 deg, 8 km/s at 0.01 rad.
_REPORT_ENTRY = (10.0, -6.0 * DEG)
_REPORT_EXIT = (8.0, 0.01)

_FIELD = re.compile(r"\b(" + "|".join(SECTIONS) + r")\.([A-Za-z_][A-Za-z0-9_]*)")


# -- reading ---------------------------------------------------------------------------------
def load_problem(path: str | Path) -> TransferProblem:
    """Read a TOML configuration file and return the validated problem.

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    TransferProblem

    Raises
    ------
    ConfigError
        If the file cannot be read, is not TOML, or describes an invalid problem; the message names
        the file, the ``[section] key`` and what is wrong.
    """
    return problem_from_mapping(_read(path), source=str(path))


def _read(path: str | Path) -> dict:
    """The parsed TOML of ``path``; a ConfigError naming the file when it cannot be read."""
    source = str(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"{source}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{source}: is a directory, not a configuration file") from None
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML (not UTF-8 text): {exc.reason}") from None
    return data


#: The allowed range of ``[vehicle] C_L_trim`` (:class:`aeroassist.guidance.bank.BankControl`).
C_L_TRIM_RANGE = (0.0, 5.0)
#: The default trimmed lift coefficient (the feasible trim points of the report's case are
#: 0.3-0.6: :mod:`aeroassist.guidance.bank`).
DEFAULT_C_L_TRIM = 0.5
#: The default K'/K of bank control's plan (:class:`aeroassist.guidance.bank.BankControl`).
DEFAULT_PLAN_K_FRACTION = 0.1


def trim_from_mapping(data: Mapping[str, Any], source: str = "<config>") -> float | None:
    """``[vehicle] C_L_trim`` of a parsed configuration (None when absent), validated.

    The trimmed lift coefficient is not part of the problem: it is the bank-angle control's
    (``--control bank``), which poses its own plan problem from it.
    """
    table = data.get("vehicle", {}) if isinstance(data, Mapping) else {}
    if not isinstance(table, Mapping) or "C_L_trim" not in table:
        return None
    sec = _Section(source, "vehicle", table)
    value = sec.number("C_L_trim")
    try:
        in_range("vehicle.C_L_trim", value, *C_L_TRIM_RANGE, lo_open=True)
    except ValueError as exc:
        raise ConfigError(_name_fields(source, str(exc), {"vehicle": sec})) from None
    return value


def load_trim(path: str | Path) -> float | None:
    """``[vehicle] C_L_trim`` of the configuration file ``path`` (None when absent).

    Raises
    ------
    ConfigError
        If the file cannot be read or the value is not a number in (0, 5].
    """
    return trim_from_mapping(_read(path), source=str(path))


def problem_from_mapping(data: Mapping[str, Any], source: str = "<config>") -> TransferProblem:
    """Build the validated problem from a parsed configuration (TOML tables as nested mappings).

    Parameters
    ----------
    data : mapping
        Section name -> mapping of key -> value, as ``tomllib`` returns it.
    source : str
        Name of the configuration used in error messages (normally the file name).

    Returns
    -------
    TransferProblem

    Raises
    ------
    ConfigError
        For unknown sections or keys, wrong types, and every value the problem's dataclasses
        reject (the message names ``source``, the ``[section] key`` and the allowed range).
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: the configuration must be a table of sections")
    for name, table in data.items():
        if name not in SECTIONS:
            raise ConfigError(
                f"{source}: unknown section [{name}]; the sections are "
                + ", ".join(f"[{s}]" for s in SECTIONS)
            )
        if not isinstance(table, Mapping):
            raise ConfigError(
                f"{source}: [{name}] must be a table (a [{name}] section), not "
                f"{_type_name(table)}"
            )
        for key in table:
            if key not in SECTIONS[name]:
                raise ConfigError(
                    f"{source}: [{name}] unknown key {key!r}; the keys are "
                    + ", ".join(SECTIONS[name])
                )
    sections = {name: _Section(source, name, data.get(name, {})) for name in SECTIONS}
    earth = sections["earth"].build(Earth)
    atmosphere = _atmosphere(sections["atmosphere"])
    trim_from_mapping(data, source)  # validated here too: a bad value fails every command
    vehicle = sections["vehicle"].build(Vehicle, defaults=REPORT_VEHICLE, skip=("C_L_trim",))
    heating = _heating(sections["heating"])
    entry = _boundary(sections["entry"], _REPORT_ENTRY)
    exit_ = _boundary(sections["exit"], _REPORT_EXIT)
    cost = sections["cost"].build(CostWeights)
    orbits = _orbits(sections["orbits"], sections["entry"])
    limits = sections["limits"].build(PathLimits)
    try:
        return TransferProblem(earth=earth, atmosphere=atmosphere, vehicle=vehicle,
                               heating=heating, entry=entry, exit=exit_, cost=cost,
                               limits=limits, orbits=orbits)
    except ValueError as exc:
        raise ConfigError(_name_fields(source, str(exc), sections)) from None


class _Section:
    """One section of a configuration: typed access to its keys, errors that name them."""

    def __init__(self, source: str, name: str, table: Mapping[str, Any]) -> None:
        self.source, self.name, self.table = source, name, dict(table)

    def error(self, key: str | None, problem: str) -> ConfigError:
        where = f"[{self.name}]" if key is None else f"[{self.name}] {key}"
        if key is not None and key in self.table:
            where += f" = {_show(self.table[key])}"
        return ConfigError(f"{self.source}: {where}: {problem}")

    def has(self, key: str) -> bool:
        return key in self.table

    def number(self, key: str, default: float | None = None) -> float | None:
        """The key's value as a float (ints and floats only; NaN is left to the range checks)."""
        if key not in self.table:
            return default
        value = self.table[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, f"must be a number, not {_type_name(value)}")
        return float(value)

    def string(self, key: str, default: str | None = None) -> str | None:
        if key not in self.table:
            return default
        value = self.table[key]
        if not isinstance(value, str):
            raise self.error(key, f"must be a string, not {_type_name(value)}")
        return value

    def choice(self, key: str, choices: Mapping[str, Any] | tuple[str, ...], default: str) -> str:
        value = self.string(key, default)
        if value not in choices:
            raise self.error(key, "must be one of " + ", ".join(f'"{c}"' for c in choices))
        return value

    def only(self, allowed: tuple[str, ...], why: str) -> None:
        """Reject keys not in ``allowed`` (e.g. a key of another model)."""
        for key in self.table:
            if key not in allowed:
                raise self.error(key, f"not used {why}; remove it")

    def build(self, cls: Callable[..., Any], defaults: Any = None, skip: tuple[str, ...] = (),
              **fixed: Any) -> Any:
        """``cls(**keys)`` with the section's numbers (not those in ``skip``); the dataclass
        validates the ranges."""
        kwargs = {k: self.number(k) for k in self.table if k not in fixed and k not in skip}
        if defaults is not None:
            base = {f.name: getattr(defaults, f.name) for f in dataclasses.fields(defaults)}
            kwargs = {**base, **kwargs}
        return self.call(cls, **kwargs, **fixed)

    def call(self, cls: Callable[..., Any], **kwargs: Any) -> Any:
        try:
            return cls(**kwargs)
        except ValueError as exc:
            raise ConfigError(_name_fields(self.source, str(exc), {self.name: self})) from None


def _atmosphere(sec: _Section):
    model = sec.choice("model", _ATMOSPHERE_MODEL_KEYS, "exponential")
    sec.only(("model", "top_altitude_km", *_ATMOSPHERE_MODEL_KEYS[model]),
             f'by model = "{model}"')
    top = sec.number("top_altitude_km", REPORT_ATMOSPHERE.top_altitude_km)
    if model == "exponential":
        return sec.call(
            ExponentialAtmosphere,
            rho0_kg_km3=sec.number("rho0_kg_km3", REPORT_ATMOSPHERE.rho0_kg_km3),
            scale_height_km=sec.number("scale_height_km", REPORT_ATMOSPHERE.scale_height_km),
            top_altitude_km=top,
        )
    if model == "us1976":
        return sec.call(US1976Atmosphere, top_altitude_km=top)
    for key in _NRLMSIS_REQUIRED:
        if not sec.has(key):
            raise sec.error(key, 'required by model = "nrlmsis" (the solar and geomagnetic '
                                 "indices, place and date are explicit; nothing is downloaded)")
    date = sec.table["date"]
    if isinstance(date, _dt.datetime):
        if date.tzinfo is not None:
            date = date.astimezone(_dt.UTC).replace(tzinfo=None)
    elif isinstance(date, _dt.date):
        date = _dt.datetime(date.year, date.month, date.day)
    elif not isinstance(date, str):
        raise sec.error("date", f"must be a date-time (e.g. 2000-03-21T12:00:00), not "
                                f"{_type_name(date)}")
    return sec.call(
        NRLMSISAtmosphere,
        f107=sec.number("f107"), f107a=sec.number("f107a"), ap=sec.number("ap"),
        latitude_deg=sec.number("latitude_deg"), longitude_deg=sec.number("longitude_deg"),
        date=date, top_altitude_km=top, version=sec.number("version", 2.1),
    )


def _heating(sec: _Section):
    model = sec.choice("model", _HEATING_MODEL_KEYS, "report")
    sec.only(("model", *_HEATING_MODEL_KEYS[model]), f'by model = "{model}"')
    if model == "report":
        return sec.call(ReportHeating, A=sec.number("A", REPORT_HEATING.A))
    if not sec.has("nose_radius_m"):
        raise sec.error("nose_radius_m", 'required by model = "sutton-graves"')
    kwargs = {"nose_radius_m": sec.number("nose_radius_m")}
    if sec.has("k_si"):
        kwargs["k_si"] = sec.number("k_si")
    return sec.call(SuttonGraves, **kwargs)


#: ``[entry] heading``: the pass enters northbound or southbound.
_HEADINGS = {"ascending": True, "descending": False}


def _angle(sec: _Section, stem: str, lo: float, hi: float) -> float:
    """``stem_deg`` (checked in degrees) or ``stem_rad`` of a section (not both), rad; 0 if
    neither."""
    if sec.has(f"{stem}_deg") and sec.has(f"{stem}_rad"):
        raise sec.error(f"{stem}_deg", f"give {stem}_deg or {stem}_rad, not both")
    if sec.has(f"{stem}_deg"):
        return sec.call(in_range, name=f"{sec.name}.{stem}_deg", value=sec.number(f"{stem}_deg"),
                        lo=lo, hi=hi, unit="deg") * DEG
    return sec.number(f"{stem}_rad", 0.0)


def _orbits(sec: _Section, entry: _Section) -> Orbits:
    plane = {"inclination_rad": _angle(sec, "inclination", 0.0, 180.0),
             "entry_latitude_rad": _angle(entry, "latitude", -90.0, 90.0),
             "entry_ascending": _HEADINGS[entry.choice("heading", _HEADINGS, "ascending")]}
    kwargs = {k: sec.number(k) for k in ("initial_altitude_km", "perigee_radius_km")
              if sec.has(k)}
    try:
        return Orbits(**kwargs, **plane)
    except ValueError as exc:
        # the entry point's fields live in Orbits but are keys of [entry]
        text = str(exc).replace("orbits.entry_latitude_rad", "entry.latitude_rad")
        raise ConfigError(_name_fields(sec.source, text, {"orbits": sec, "entry": entry})
                          ) from None


def _boundary(sec: _Section, report: tuple[float, float]) -> BoundaryState:
    if sec.has("gamma_deg") and sec.has("gamma_rad"):
        raise sec.error("gamma_deg", "give gamma_deg or gamma_rad, not both")
    speed = sec.number("speed_km_s", report[0])
    if sec.has("gamma_deg"):
        # The range of TransferProblem's gamma_rad, checked in degrees so that the message speaks
        # the unit the file used: entry in (-90, 0) deg, exit in [0, 90) deg.
        lo, hi, lo_open = (-90.0, 0.0, True) if sec.name == "entry" else (0.0, 90.0, False)
        gamma_deg = sec.call(in_range, name=f"{sec.name}.gamma_deg",
                             value=sec.number("gamma_deg"), lo=lo, hi=hi, lo_open=lo_open,
                             hi_open=True, unit="deg")
        gamma = gamma_deg * DEG
    else:
        gamma = sec.number("gamma_rad", report[1])
    return BoundaryState(speed, gamma, sec.number("altitude_km"))  # latitude, heading: _orbits


def _name_fields(source: str, message: str, sections: Mapping[str, _Section]) -> str:
    """Rewrite ``section.key`` in a dataclass's message as ``[section] key``, prefixed by the file.

    A range error on ``gamma_rad`` when the file gave ``gamma_deg`` names the key the file used.
    """

    def repl(m: re.Match) -> str:
        section, key = m.group(1), m.group(2)
        sec = sections.get(section)
        if key.endswith("_rad") and sec is not None and sec.has(key[:-4] + "_deg"):
            return f"[{section}] {key[:-4]}_deg (as {key})"
        return f"[{section}] {key}"

    text = _FIELD.sub(repl, message)
    if not text.startswith("["):
        # Messages about a whole part ("exit state (...) gives an apogee ..." or "vehicle: ...").
        for name in SECTIONS:
            if text.startswith(f"{name} ") or text.startswith(f"{name}:"):
                text = f"[{name}]" + text[len(name):]
                break
    return f"{source}: {text}"


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, (_dt.date, _dt.time)):
        return "a date/time"
    return type(value).__name__


def _show(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, str):
        return json.dumps(value)
    return str(value)


# -- writing ---------------------------------------------------------------------------------
def problem_to_mapping(problem: TransferProblem) -> dict[str, dict[str, Any]]:
    """The configuration of ``problem`` (the inverse of :func:`problem_from_mapping`).

    Every section is written in full (nothing relies on defaults), angles in radians, so that
    ``problem_from_mapping(problem_to_mapping(p))`` rebuilds ``p``.  Optional values that are not
    set (control bounds, limits) are left out.

    Raises
    ------
    ValueError
        If the problem's atmosphere or heating model has no configuration form (a
        :class:`~aeroassist.models.atmosphere.PerturbedAtmosphere` or a custom table).
    """
    atm = problem.atmosphere
    if isinstance(atm, ExponentialAtmosphere):
        atmosphere = {"model": "exponential", "rho0_kg_km3": atm.rho0_kg_km3,
                      "scale_height_km": atm.scale_height_km}
    elif isinstance(atm, US1976Atmosphere):
        atmosphere = {"model": "us1976"}
    elif isinstance(atm, NRLMSISAtmosphere):
        atmosphere = {"model": "nrlmsis", **atm.indices}
    else:
        raise ValueError(f"atmosphere: a {type(atm).__name__} has no configuration-file form")
    atmosphere["top_altitude_km"] = atm.top_altitude_km
    heat = problem.heating
    if isinstance(heat, ReportHeating):
        heating = {"model": "report", "A": heat.A}
    elif isinstance(heat, SuttonGraves):
        heating = {"model": "sutton-graves", "nose_radius_m": heat.nose_radius_m,
                   "k_si": heat.k_si}
    else:
        raise ValueError(f"heating: a {type(heat).__name__} has no configuration-file form")
    veh = problem.vehicle

    def state(s: BoundaryState) -> dict[str, float]:
        out = {"speed_km_s": s.speed_km_s, "gamma_rad": s.gamma_rad}
        if s.altitude_km is not None:
            out["altitude_km"] = s.altitude_km
        return out

    lim = problem.limits
    return {
        "earth": {"mu_km3_s2": problem.earth.mu_km3_s2, "radius_km": problem.earth.radius_km,
                  "rotation_rad_s": problem.earth.rotation_rad_s},
        "atmosphere": atmosphere,
        "vehicle": {k: v for k, v in (("C_D0", veh.C_D0), ("K", veh.K),
                                      ("mass_to_area_kg_m2", veh.mass_to_area_kg_m2),
                                      ("C_L_min", veh.C_L_min), ("C_L_max", veh.C_L_max))
                    if v is not None},
        "heating": heating,
        "entry": {**state(problem.entry), "latitude_rad": problem.orbits.entry_latitude_rad,
                  "heading": "ascending" if problem.orbits.entry_ascending else "descending"},
        "exit": state(problem.exit),
        "cost": {"c1bar": problem.cost.c1bar, "c2bar": problem.cost.c2bar},
        "orbits": {"initial_altitude_km": problem.orbits.initial_altitude_km,
                   "perigee_radius_km": problem.orbits.perigee_radius_km,
                   "inclination_rad": problem.orbits.inclination_rad},
        "limits": {k: getattr(lim, k) for k in SECTIONS["limits"] if getattr(lim, k) is not None},
    }


def dumps(mapping: Mapping[str, Mapping[str, Any]]) -> str:
    """Write a configuration mapping (sections of scalars) as TOML text that ``tomllib`` reads.

    Floats are written with ``repr``, so they read back bit for bit.
    """
    lines: list[str] = []
    for name, table in mapping.items():
        if lines:
            lines.append("")
        lines.append(f"[{name}]")
        for key, value in table.items():
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, (_dt.datetime, _dt.date)):
        return value.isoformat()
    raise TypeError(f"cannot write {type(value).__name__} to TOML")
