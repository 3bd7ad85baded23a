"""Figures of optimal passes, like the report's Figures 2-5 (matplotlib, Agg backend).

Every function takes :class:`~aeroassist.solvers.result.Solution` objects with labels and returns
a :class:`matplotlib.figure.Figure`; nothing here writes a file (:mod:`aeroassist.report` saves
them).  A failed solution is refused (``ValueError``): a figure never shows a trajectory that did
not converge.

Units on the axes: time s, energy ``e = -E/m`` km^2/s^2, speed km/s, flight-path angle deg,
altitude km, heating rate W/cm^2, load factor g; the co-states ``p_V``, ``p_gamma`` are the
sensitivities of J (32) to V (per km/s) and to gamma (per rad).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")  # no display, ever: figures are saved by report.py

import numpy as np
from matplotlib.figure import Figure

from .solvers.result import Solution

__all__ = [
    "PANELS",
    "Curve",
    "altitude_speed_figure",
    "trajectory_figure",
]


@dataclass(frozen=True, slots=True)
class Panel:
    """One panel: the trajectory key, the axis label with its unit, and a scale factor."""

    key: str
    label: str
    scale: float = 1.0


#: The panels of a trajectory figure, as in the report's Figures 2-5 (plus the load factor).
PANELS: tuple[Panel, ...] = (
    Panel("V", "speed V (km/s)"),
    Panel("gamma", "flight-path angle γ (deg)", 180.0 / math.pi),
    Panel("altitude_km", "altitude h (km)"),
    Panel("qdot_w_cm2", "heating rate Q̇ (W/cm²)"),
    Panel("C_L", "lift coefficient C_L (–)"),
    Panel("load_g", "load factor (g)"),
    Panel("p_V", "co-state p_V (J per km/s)"),
    Panel("p_gamma", "co-state p_γ (J per rad)"),
)

_X = {"t": "time t (s)", "e": "energy e = −E/m (km²/s²)"}

#: Colours of the cases on overlays (colour-blind-safe, Okabe-Ito), and of the methods.
COLORS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
          "#F0E442")


@dataclass(frozen=True)
class Curve:
    """A solution to draw: its legend label, colour and line style.

    ``limits=True`` draws the problem's limits that apply (Q̇ max, C_L bounds, load factor,
    minimum altitude, the lowest peak Q̇ of a min-max solution) in the curve's colour;
    ``costates=False`` leaves the co-state panels out for this curve (e.g. the multipliers of a
    min-max solution, which belong to the peak objective, not to J).
    """

    label: str
    solution: Solution
    color: str = COLORS[0]
    linestyle: str | tuple = "-"
    limits: bool = True
    costates: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.solution, Solution):
            raise ValueError(f"{self.label}: not a Solution")
        if not self.solution.success:
            raise ValueError(f"{self.label}: the solve failed ({self.solution.message}); a "
                             "failed solution is not drawn")


def _thin(n: int, keep: int = 1500, must: Sequence[int] = ()) -> np.ndarray:
    """Indices of at most ``keep`` samples, evenly spaced in index (the solvers' clustering is
    kept), always with the first, the last and the ``must`` ones."""
    if n <= keep:
        return np.arange(n)
    idx = np.unique(np.r_[np.linspace(0, n - 1, keep).round().astype(int), list(must)])
    return idx


def _limits(sol: Solution) -> dict[str, list[tuple[float, str]]]:
    """The horizontal lines each panel gets for a solution's problem."""
    pr = sol.problem
    lim = pr.limits
    out: dict[str, list[tuple[float, str]]] = {}
    if lim.qdot_max_w_cm2 is not None:
        out.setdefault("qdot_w_cm2", []).append((lim.qdot_max_w_cm2, "Q̇ max"))
    peak = sol.extra.get("min_peak_qdot_w_cm2")
    if peak is not None and lim.qdot_max_w_cm2 is None:
        out.setdefault("qdot_w_cm2", []).append((float(peak), "lowest peak Q̇"))
    b = pr.cl_bounds
    if b is not None:
        for v, name in ((b[0], "C_L min"), (b[1], "C_L max")):
            if math.isfinite(v):
                out.setdefault("C_L", []).append((v, name))
    if lim.load_max_g is not None:
        out.setdefault("load_g", []).append((lim.load_max_g, "load max"))
    if lim.min_altitude_km is not None:
        out.setdefault("altitude_km", []).append((lim.min_altitude_km, "h min"))
    return out


def _emptied(fig: Figure, key: tuple) -> np.ndarray | None:
    """The axes of ``fig``, an earlier :func:`trajectory_figure` of the same layout ``key``,
    with every artist drawn into them removed and their scaling reset (None if ``fig`` has
    another layout).  Re-using a figure keeps its axes and their tick objects, whose creation
    is ~40 % of drawing a new one."""
    from matplotlib.ticker import AutoLocator, ScalarFormatter

    if getattr(fig, "_aeroassist_layout", None) != key:
        return None
    axes = fig._aeroassist_axes
    for ax in axes:
        for art in [*ax.lines, *ax.texts, *ax.collections, *ax.patches]:
            art.remove()
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        ax.relim()
        ax.set_autoscale_on(True)
        ax.margins(x=matplotlib.rcParams["axes.xmargin"], y=matplotlib.rcParams["axes.ymargin"])
        if not isinstance(ax.yaxis.get_major_locator(), AutoLocator):  # set_yticks([]) before
            ax.yaxis.set_major_locator(AutoLocator())
            ax.yaxis.set_major_formatter(ScalarFormatter())
    for leg in list(fig.legends):
        leg.remove()
    if fig._suptitle is not None:
        fig._suptitle.remove()
        fig._suptitle = None
    return axes


def trajectory_figure(curves: Sequence[Curve], *, x: str = "t", title: str = "",
                      panels: Sequence[Panel] = PANELS, figure: Figure | None = None) -> Figure:
    """V, γ, altitude, Q̇, C_L, load factor and the co-states against time or energy.

    Parameters
    ----------
    curves : sequence of Curve
        The solutions (one per case on an overlay; indirect and direct of one case on a case
        figure).  Each gets a legend entry; the limits of its problem are drawn dotted.
    x : {"t", "e"}
        Against time (s) or against the energy e = −E/m (km²/s²).
    title : str
    panels : sequence of Panel
    figure : matplotlib.figure.Figure, optional
        A figure returned by this function before, to draw into instead of a new one when it
        has the same layout (the same ``x``, panels and legend rows): its curves, limits,
        legend and title are replaced, its axes and tick objects kept (a third less drawing
        time; the picture is the same as a new figure's).  A figure of another layout is left
        alone and a new one returned.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if x not in _X:
        raise ValueError(f"x = {x!r}: must be 't' or 'e'")
    if not curves:
        raise ValueError("trajectory_figure: no curve to draw")
    ncol = 4
    nrow = math.ceil(len(panels) / ncol)
    width = 3.6 * ncol
    legend_cols = _legend_columns([c.label for c in curves], width - 0.4)
    legend_rows = math.ceil(len(curves) / legend_cols)
    # A fixed layout (inches chosen for these labels) instead of constrained layout, which
    # costs a third of the drawing time; panels share the time/energy axis within a column.
    height = 2.6 * nrow + 0.55 + 0.62 + 0.2 * legend_rows
    key = (x, tuple(panels), legend_rows)
    axes = None if figure is None else _emptied(figure, key)
    if axes is not None:
        fig = figure
    else:
        fig = Figure(figsize=(width, height))
        gs = fig.add_gridspec(nrow, ncol, left=0.72 / width, right=1.0 - 0.12 / width,
                              bottom=(0.62 + 0.2 * legend_rows) / height,
                              top=1.0 - 0.5 / height, wspace=0.36, hspace=0.1)
        axes = np.asarray(gs.subplots(sharex=True, squeeze=False)).ravel()
        fig._aeroassist_layout, fig._aeroassist_axes = key, axes
    drawn: dict[str, list[tuple[float, str, str]]] = {}
    for c in curves:
        tr = c.solution.trajectory
        must = [int(np.nanargmax(tr["qdot_w_cm2"]))]
        idx = _thin(len(tr[x]), must=must)
        xs = np.asarray(tr[x], dtype=float)[idx]
        lims = _limits(c.solution) if c.limits else {}
        for ax, p in zip(axes, panels):
            if p.key in ("p_V", "p_gamma") and not c.costates:
                ax.plot([], [], color=c.color, linestyle=c.linestyle, label=c.label)
                continue
            ys = np.asarray(tr[p.key], dtype=float)[idx] * p.scale
            ax.plot(xs, ys, color=c.color, linestyle=c.linestyle, linewidth=1.4,
                    label=c.label)
            for value, name in lims.get(p.key, []):
                seen = drawn.setdefault(p.key, [])
                if any(abs(v - value) <= 1e-6 * max(1.0, abs(value)) for v, _, _ in seen):
                    continue  # one line per limit (a bound shared by cases)
                seen.append((value, name, c.color))
                ax.axhline(value, color=c.color, linestyle=":", linewidth=1.1)
    for ax, p in zip(axes, panels):
        _label_limits(ax, drawn.get(p.key, []))
        if p.key in ("p_V", "p_gamma") and not any(c.costates for c in curves):
            ax.text(0.5, 0.5, "not drawn: the multipliers of a\nmin-max solution belong to its\n"
                    "peak objective, not to J", transform=ax.transAxes, ha="center",
                    va="center", fontsize=8, color="0.35")
            ax.set_yticks([])
    for k, (ax, p) in enumerate(zip(axes, panels)):
        if k >= len(panels) - ncol:  # the bottom row carries the shared axis's label
            ax.set_xlabel(_X[x])
        else:
            ax.tick_params(labelbottom=False)
        ax.set_ylabel(p.label)
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.tick_params(labelsize=8)
        ax.xaxis.label.set_size(8.5)
        ax.yaxis.label.set_size(8.5)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", bbox_to_anchor=(0.5, 0.04 / height),
               ncol=legend_cols, fontsize=8.5, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11, y=1.0 - 0.12 / height, va="top")
    return fig


def _legend_columns(labels: Sequence[str], width_in: float, fontsize: float = 8.5) -> int:
    """As many legend columns as fit in ``width_in`` inches (entries as wide as the longest)."""
    longest = max(len(t) for t in labels)
    entry = longest * 0.55 * fontsize / 72.0 + 0.75  # text (mean glyph ~0.55 em) + handle, gaps
    return max(1, min(len(labels), 4, int(width_in // entry)))


def _label_limits(ax, limits: list[tuple[float, str, str]]) -> None:
    """Name each limit line inside the axes: alternately at the right and the left end (so two
    close limits do not overwrite each other), below the line when it is near the top."""
    if not limits:
        return
    ax.margins(y=0.08)
    lo, hi = ax.get_ylim()
    for k, (value, name, color) in enumerate(sorted(limits)):
        lo, hi = min(lo, value), max(hi, value)
        ax.set_ylim(lo, hi)
        near_top = (value - lo) > 0.85 * (hi - lo)
        right = k % 2 == 0
        ax.annotate(f"{name} {value:.4g}", xy=(0.985 if right else 0.015, value),
                    xycoords=("axes fraction", "data"), xytext=(0, -2 if near_top else 2),
                    textcoords="offset points", ha="right" if right else "left",
                    va="top" if near_top else "bottom", fontsize=7, color=color,
                    bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none",
                          "alpha": 0.75})


def altitude_speed_figure(curves: Sequence[Curve], *, title: str = "") -> Figure:
    """Altitude against speed, with the entry and exit points (and the limits in altitude).

    Parameters
    ----------
    curves : sequence of Curve
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not curves:
        raise ValueError("altitude_speed_figure: no curve to draw")
    ncol = 2 if max(len(c.label) for c in curves) <= 38 else 1
    rows = math.ceil((len(curves) + 3) / ncol)  # the curves and the entry, exit, lowest marks
    fig = Figure(figsize=(6.4, 4.4 + 0.17 * rows), layout="constrained")
    ax = fig.subplots()
    marked = False
    for c in curves:
        tr = c.solution.trajectory
        idx = _thin(len(tr["V"]), must=[int(np.nanargmin(tr["altitude_km"]))])
        V = np.asarray(tr["V"], dtype=float)[idx]
        h = np.asarray(tr["altitude_km"], dtype=float)[idx]
        ax.plot(V, h, color=c.color, linestyle=c.linestyle, linewidth=1.4, label=c.label)
        ax.plot(V[0], h[0], marker="o", color=c.color, markersize=6, linestyle="none")
        ax.plot(V[-1], h[-1], marker="s", color=c.color, markersize=6, linestyle="none")
        i = int(np.argmin(h))
        ax.plot(V[i], h[i], marker="v", color=c.color, markersize=5, linestyle="none")
        lim = c.solution.problem.limits
        if c.limits and lim.min_altitude_km is not None:
            ax.axhline(lim.min_altitude_km, color=c.color, linestyle=":", linewidth=1.0)
        if not marked:
            pr = c.solution.problem
            # labels inside the axes (V decreases to the right): entry right of its point,
            # exit left of its point
            ax.annotate(f"entry {pr.entry.speed_km_s:g} km/s, {pr.entry.gamma_deg:.2f}°",
                        xy=(V[0], h[0]), xytext=(8, -4), textcoords="offset points",
                        ha="left", va="top", fontsize=8)
            ax.annotate(f"exit {pr.exit.speed_km_s:g} km/s, {pr.exit.gamma_deg:.2f}°",
                        xy=(V[-1], h[-1]), xytext=(-8, -4), textcoords="offset points",
                        ha="right", va="top", fontsize=8)
            marked = True
    ax.plot([], [], marker="o", color="0.3", linestyle="none", label="entry")
    ax.plot([], [], marker="s", color="0.3", linestyle="none", label="exit")
    ax.plot([], [], marker="v", color="0.3", linestyle="none", label="lowest point")
    ax.set_xlabel("speed V (km/s)")
    ax.set_ylabel("altitude h (km)")
    ax.invert_xaxis()  # the pass runs from high speed to low, left to right
    ax.grid(True, linewidth=0.4, alpha=0.5)
    ax.margins(x=0.12, y=0.08)
    fig.legend(*ax.get_legend_handles_labels(), fontsize=8, loc="outside lower center",
               ncol=ncol, frameon=False)
    if title:
        ax.set_title(title, fontsize=10)
    return fig
