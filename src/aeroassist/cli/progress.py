"""Progress of the long commands: a live ``rich`` bar with the time left on a terminal, plain lines
elsewhere (a pipe, a log file, a test), nothing with ``--quiet``.

:class:`ProgressBar` follows the study (events with a case, a stage and a state);
:class:`SampleProgress` follows a Monte Carlo run (samples done, rate, time left).  Both take the
stream they write to (the study writes progress to stdout, or to stderr when stdout carries JSON)
and whether it is a terminal (default: ``stream.isatty()``).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from typing import TextIO

__all__ = ["ProgressBar", "SampleProgress", "is_terminal", "working"]


def is_terminal(stream: TextIO) -> bool:
    """Whether ``stream`` is a terminal (False for anything that cannot say)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def _live(stream: TextIO, unit: str):
    """A ``rich`` progress display on ``stream``: bar, count, elapsed and remaining time."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    console = Console(file=stream, force_terminal=True, highlight=False)
    return Progress(
        BarColumn(bar_width=24), MofNCompleteColumn(), TextColumn(unit),
        TextColumn("{task.description}"), TimeElapsedColumn(), TextColumn("left"),
        TimeRemainingColumn(), console=console, transient=True, refresh_per_second=4,
    )


@contextlib.contextmanager
def working(stream: TextIO, text: str, *, quiet: bool = False):
    """A live spinner with the elapsed time on a terminal while a long solve runs (nothing
    elsewhere, or with ``quiet``)."""
    if quiet or not is_terminal(stream):
        yield
        return
    from rich.console import Console

    console = Console(file=stream, force_terminal=True, highlight=False)
    started = time.perf_counter()
    with console.status(text) as status:
        stop = threading.Event()

        def tick() -> None:
            while not stop.wait(0.5):
                status.update(f"{text}  {time.perf_counter() - started:.0f} s")

        thread = threading.Thread(target=tick, daemon=True)
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join(timeout=1.0)


class ProgressBar:
    """Progress of ``aeroassist study``: a live bar on a terminal, plain lines otherwise.

    On a terminal the bar, the current case and its solver's state, the elapsed and the remaining
    time are redrawn in place; each finished case leaves a line above the bar.  Elsewhere every
    event is one plain line.

    Parameters
    ----------
    stream : text stream
    total : int
        Number of cases.
    tty : bool, optional
        Draw the live bar (default: ``stream.isatty()``).
    quiet : bool
        Write nothing.
    """

    def __init__(self, stream: TextIO, total: int, *, tty: bool | None = None,
                 quiet: bool = False) -> None:
        self.stream, self.total = stream, max(int(total), 1)
        self.tty = is_terminal(stream) if tty is None else tty
        self.quiet = quiet
        self.done = 0
        self._lock = threading.Lock()
        self._live = None
        self._task = None
        if self.tty and not quiet:
            self._live = _live(stream, "cases")
            self._task = self._live.add_task("starting", total=self.total)
            self._live.start()

    def _line(self, text: str) -> None:
        if self.quiet:
            return
        with self._lock:
            if self._live is not None:
                self._live.console.print(text, markup=False)
            else:
                self.stream.write(text + "\n")
                self.stream.flush()

    def update(self, event) -> None:
        """The callback of :func:`aeroassist.study.run_study`."""
        head = f"[{event.index + 1:>2}/{event.total}] {event.case}"
        if event.stage in ("done", "failed"):
            self.done += 1  # cases of parallel lanes finish out of order
            mark = "ok    " if event.stage == "done" else "FAILED"
            self._line(f"{mark} {head}: {event.state}  ({event.elapsed_s:.1f} s)")
            if self._live is not None:
                self._live.update(self._task, completed=self.done)
        elif self._live is not None:
            self._live.update(self._task, description=f"{event.case} · {event.stage}: "
                                                      f"{event.state}")
        else:
            self._line(f"       {head}: {event.stage}: {event.state}  ({event.elapsed_s:.1f} s)")

    def phase(self, text: str) -> None:
        """A stage after the solves (figures, files)."""
        if self._live is not None:
            self._live.update(self._task, description=text)
        else:
            self._line(f"       {text}")

    def close(self) -> None:
        """Remove the live bar (the finished cases' lines stay)."""
        if self._live is not None:
            self._live.stop()
            self._live = None


class SampleProgress:
    """Progress of a Monte Carlo run: the callback of
    :func:`aeroassist.guidance.monte_carlo.run_montecarlo`.

    On a terminal a live bar with the rate and the time left; elsewhere a line every tenth of
    the run (and at its end).
    """

    def __init__(self, stream: TextIO, *, tty: bool | None = None, quiet: bool = False) -> None:
        self.stream = stream
        self.tty = is_terminal(stream) if tty is None else tty
        self.quiet = quiet
        self._last = -1
        self._live = None
        self._task = None
        self._t0 = time.perf_counter()

    def __call__(self, p) -> None:
        """Show a :class:`~aeroassist.guidance.monte_carlo.Progress`."""
        if self.quiet:
            return
        rate = f"{p.rate:.2f} samples/s" if math.isfinite(p.rate) else "-- samples/s"
        resumed = f"  ({p.resumed} resumed)" if p.resumed else ""
        if self.tty:
            if self._live is None:
                self._live = _live(self.stream, "samples")
                self._task = self._live.add_task("", total=max(p.total, 1))
                self._live.start()
            self._live.update(self._task, completed=p.done, description=rate + resumed)
            if p.done >= p.total:
                self.close()
            return
        step = max(p.total // 10, 1)
        if p.done // step != self._last or p.done >= p.total:
            self._last = p.done // step
            eta = (f"{p.remaining_s / 60:.1f} min left" if math.isfinite(p.remaining_s)
                   else "-- left")
            n = 24
            filled = round(n * p.done / max(p.total, 1))
            self.stream.write(f"[{'#' * filled}{'-' * (n - filled)}] {p.done}/{p.total} samples"
                              f"  {rate}  {eta}{resumed}\n")
            self.stream.flush()

    def close(self) -> None:
        """Remove the live bar."""
        if self._live is not None:
            self._live.stop()
            self._live = None
