"""argparse types shared by the command line and the solvers' option declarations: each one
rejects a malformed or out-of-range value with a message naming the value and the allowed range."""

from __future__ import annotations

import argparse
import math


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


def nonnegative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    x = finite_float(text)
    if not x >= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return x


def count(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 1")
    return n
