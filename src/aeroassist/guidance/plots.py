"""Figures of a Monte Carlo run (matplotlib ``Figure`` objects; nothing is written here).

Every function takes the rows of a :class:`~aeroassist.guidance.store.SampleStore` (``rows()``;
``rows(trajectories=True)`` for the fan) and returns a :class:`matplotlib.figure.Figure`, which
the CLI saves.  Units: m/s and mrad for the exit errors, km for altitudes, W/cm^2, g, s.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from .store import trajectory_from_blob

#: Colours of the outcomes (Okabe-Ito, colour-blind safe).
OUTCOME_COLORS = {"exit": "#0072B2", "skip": "#E69F00", "impact": "#D55E00",
                  "timeout": "#CC79A7", "diverged": "#000000"}

_HISTOGRAMS = (
    ("exit_V_error", 1e3, "exit speed error (m/s)"),
    ("exit_gamma_error", 1e3, "exit flight-path angle error (mrad)"),
    ("delta_v2_error_km_s", 1e3, "ΔV2 − nominal ΔV2 (m/s)"),
    ("apogee_altitude_km", 1.0, "apogee altitude of the exit orbit (km)"),
    ("peak_qdot_w_cm2", 1.0, "peak heating rate (W/cm²)"),
    ("peak_load_g", 1.0, "peak load factor (g)"),
)


def _finite(rows, key, scale=1.0):
    v = np.array([r[key] for r in rows], float) * scale
    return v[np.isfinite(v)]


def histograms_figure(rows, *, title: str = "", limits: dict | None = None) -> Figure:
    """Histograms of the exit errors, ΔV2, apogee altitude, peak heating rate and peak load.

    ``limits`` maps a metric to vertical reference lines ``[(value in plotted units, label)]``
    (by default ±20 m/s on ΔV2 and 100 W/cm² on the heating rate).
    """
    limits = {"delta_v2_error_km_s": [(-20.0, "−20 m/s"), (20.0, "+20 m/s")],
              "peak_qdot_w_cm2": [(100.0, "100 W/cm²")]} if limits is None else limits
    fig = Figure(figsize=(13, 7.5), layout="constrained")
    axes = fig.subplots(2, 3)
    for ax, (key, scale, label) in zip(axes.ravel(), _HISTOGRAMS):
        v = _finite(rows, key, scale)
        if v.size:
            ax.hist(v, bins=min(60, max(10, int(math.sqrt(v.size)) * 2)), color="#0072B2",
                    alpha=0.85)
        else:
            ax.text(0.5, 0.5, "no finite values", ha="center", va="center",
                    transform=ax.transAxes)
        for x, lab in limits.get(key, []):
            ax.axvline(x, color="#D55E00", lw=1.2, ls="--")
            ax.text(x, 0.97, f" {lab}", color="#D55E00", fontsize=8, va="top",
                    transform=ax.get_xaxis_transform())
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.set_title(f"n = {v.size}", fontsize=9)
    fig.suptitle(title or "Monte Carlo: exit errors and loads")
    return fig


def exit_scatter_figure(rows, *, title: str = "") -> Figure:
    """Exit speed error against exit flight-path angle error, coloured by outcome (all exits,
    skip-outs included)."""
    fig = Figure(figsize=(7.5, 6), layout="constrained")
    ax = fig.subplots()
    for outcome, color in OUTCOME_COLORS.items():
        sel = [r for r in rows if r["outcome"] == outcome]
        dv = _finite(sel, "exit_V_error", 1e3)
        dg = np.array([r["exit_gamma_error"] for r in sel], float) * 1e3
        dg = dg[np.isfinite(dg)]
        if dv.size and dv.size == dg.size:
            ax.scatter(dg, dv, s=10, color=color, label=f"{outcome} ({dv.size})", alpha=0.75)
    ax.axhline(0.0, color="#888", lw=0.8)
    ax.axvline(0.0, color="#888", lw=0.8)
    ax.set_xlabel("exit flight-path angle error (mrad)")
    ax.set_ylabel("exit speed error (m/s)")
    ax.legend(loc="best", fontsize=9)
    ax.set_title(title or "Exit state errors")
    return fig


def fan_figure(rows, *, max_lines: int = 200, title: str = "") -> Figure:
    """Trajectory fan: altitude against time and against speed for up to ``max_lines`` samples
    (``rows`` from ``SampleStore.rows(trajectories=True)``), coloured by outcome."""
    fig = Figure(figsize=(13, 5.5), layout="constrained")
    ax_t, ax_v = fig.subplots(1, 2)
    seen = set()
    for r in rows[:max_lines]:
        tr = trajectory_from_blob(r["trajectory"])
        color = OUTCOME_COLORS.get(r["outcome"], "#777")
        label = r["outcome"] if r["outcome"] not in seen else None
        seen.add(r["outcome"])
        ax_t.plot(tr["t"], tr["altitude_km"], color=color, lw=0.6, alpha=0.5, label=label)
        ax_v.plot(tr["V"], tr["altitude_km"], color=color, lw=0.6, alpha=0.5)
    ax_t.set_xlabel("time (s)")
    ax_t.set_ylabel("altitude (km)")
    ax_v.set_xlabel("speed (km/s)")
    ax_v.set_ylabel("altitude (km)")
    ax_v.invert_xaxis()
    if seen:
        ax_t.legend(loc="lower right", fontsize=9)
    fig.suptitle(title or f"Trajectory fan ({min(len(rows), max_lines)} samples)")
    return fig
