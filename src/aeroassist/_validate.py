"""Validation helpers: a bad value raises a ValueError naming the field and its allowed range."""

from __future__ import annotations

import math
from typing import Any


def finite(name: str, value: Any) -> float:
    """Return ``value`` as a float, or raise if it is not a finite real number."""
    if isinstance(value, bool):
        raise ValueError(f"{name} = {value!r}: must be a finite real number, not a boolean")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: must be a finite real number") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} = {value!r}: must be a finite real number (got NaN or inf)")
    return x


def in_range(
    name: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> float:
    """Check ``lo <(=) value <(=) hi`` and return the value as a float.

    The message names the field, the value and the allowed range, e.g.
    ``vehicle.K = -1.0: must be in (0, inf)``.
    """
    x = finite(name, value)
    bad = (
        (lo is not None and (x <= lo if lo_open else x < lo))
        or (hi is not None and (x >= hi if hi_open else x > hi))
    )
    if bad:
        left = "(" if lo_open or lo is None else "["
        right = ")" if hi_open or hi is None else "]"
        lo_s = "-inf" if lo is None else f"{lo:g}"
        hi_s = "inf" if hi is None else f"{hi:g}"
        u = f" {unit}" if unit else ""
        raise ValueError(f"{name} = {x:g}{u}: must be in {left}{lo_s}, {hi_s}{right}{u}")
    return x


def positive(name: str, value: Any, unit: str = "") -> float:
    """A strictly positive finite number."""
    return in_range(name, value, 0.0, None, lo_open=True, unit=unit)


def optional(name: str, value: Any, check, *args, **kwargs) -> float | None:
    """Apply ``check`` unless ``value`` is None."""
    if value is None:
        return None
    return check(name, value, *args, **kwargs)
