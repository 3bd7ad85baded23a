"""The study's figures as picklable specs, and their drawing and saving.

Apart from :mod:`aeroassist.report` so that the study's figure workers (spawned processes that
unpickle a :class:`FigureSpec` and call :func:`_render_timed`) import matplotlib, NumPy and
:mod:`aeroassist.plots` only, not the study and the solvers it imports (~0.8 s CPU less per
worker, measured on the loaded machine); :mod:`aeroassist.report` re-exports these names.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import plots

__all__ = ["CurveData", "FigureSpec", "render_figure"]


@dataclass(frozen=True)
class CurveData:
    """What a figure needs of a solution (picklable: a figure can be drawn in another process)."""

    label: str
    solution: Any
    color: str
    linestyle: Any
    costates: bool

    def curve(self) -> plots.Curve:
        """The plottable curve of this solution."""
        return plots.Curve(
            self.label,
            self.solution,
            color=self.color,
            linestyle=self.linestyle,
            costates=self.costates,
        )


@dataclass(frozen=True)
class FigureSpec:
    """A figure to draw: file stem, caption, the report section it belongs to, and its content
    (``kind`` "trajectory" against ``x`` = "t" or "e", or "altitude_speed")."""

    stem: str
    caption: str
    section: str
    kind: str
    title: str
    curves: tuple[CurveData, ...]
    x: str = "t"

    def draw(self):
        """Draw the figure (a matplotlib Figure; a trajectory figure re-uses this process's
        previous one of the same layout, see :func:`aeroassist.plots.trajectory_figure`)."""
        curves = [c.curve() for c in self.curves]
        if self.kind == "altitude_speed":
            return plots.altitude_speed_figure(curves, title=self.title)
        fig = plots.trajectory_figure(
            curves, x=self.x, title=self.title, figure=_LAST_FIGURE.get(self.x)
        )
        _LAST_FIGURE[self.x] = fig
        return fig


#: The last trajectory figure drawn in this process, per x axis (re-used by the next one).
_LAST_FIGURE: dict[str, Any] = {}


def _save(fig, folder: Path, stem: str, vector: str | None, dpi: int) -> tuple[bytes, list[Path]]:
    """Render the figure once at ``dpi`` (its constrained layout then frozen, so the PNG and the
    vector copy show the same layout, computed once) and write ``stem.png`` (+ vector copy)."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    fig.set_dpi(dpi)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    fig.set_layout_engine("none")
    w, h = canvas.get_width_height()
    image = Image.frombuffer("RGBA", (w, h), canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
    buf = io.BytesIO()
    # zlib level 1: the same pixels, ~10 % larger files, 40 % less encoding time than level 6
    image.save(buf, format="png", dpi=(dpi, dpi), compress_level=1)
    png = buf.getvalue()
    paths = [folder / f"{stem}.png"]
    paths[0].write_bytes(png)
    if vector:
        with matplotlib.rc_context({"svg.fonttype": "none"}):
            p = folder / f"{stem}.{vector}"
            fig.savefig(p, format=vector)
        paths.append(p)
    return png, paths


def render_figure(
    spec: FigureSpec, folder: Path, vector: str | None, dpi: int
) -> tuple[str, bytes, list[Path]]:
    """Draw and save one figure; returns ``(stem, PNG bytes, paths written)``."""
    png, paths = _save(spec.draw(), Path(folder), spec.stem, vector, dpi)
    return spec.stem, png, paths


def _render_timed(
    spec: FigureSpec, folder: Path, vector: str | None, dpi: int
) -> tuple[str, bytes, list[Path], float]:
    """:func:`render_figure` and the CPU seconds it took (of the process that drew it)."""
    import time

    c0 = time.process_time()
    stem, png, paths = render_figure(spec, folder, vector, dpi)
    return stem, png, paths, time.process_time() - c0
