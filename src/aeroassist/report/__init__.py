"""The study's report: ``report.html``, ``summary.json``, one CSV per trajectory, the figures.

:func:`write_study` is the one writer; it takes an explicit output folder and writes

* ``summary.json`` -- :func:`aeroassist.study.study_summary` plus the problem's parameters and
  the names of the files written;
* ``report.html`` -- self-contained (the figures are embedded as base64 PNG), rendered from the
  *same* dictionary as ``summary.json``: every number in a table carries ``data-key`` (its path
  in ``summary.json``) and ``data-value`` (its exact value), and its text is that value in the
  table's format, so the two cannot disagree;
* ``trajectories/<case>_<method>.csv`` -- each successful solution's samples;
* ``figures/*.png`` and ``*.svg`` -- per case (indirect and direct together) against time, against
  energy, and altitude against speed; and the same three as overlays per group of cases.

Failed solves appear as failed, with their messages; they get no CSV and no figure.
"""

from __future__ import annotations

import base64
import csv
import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import plots

# the figures' specs and drawing live apart, light to import for the figure workers
from .._figures import CurveData, FigureSpec, _render_timed
from .._figures import _save as _save  # report.planechange draws with it
from .._figures import render_figure as render_figure
from .._json import jsonable
from ..study import GROUPS, CaseResult, StudyResult, study_summary
from .html import render_html

__all__ = [
    "CSV_COLUMNS",
    "FORMATS",
    "FigureRenderer",
    "StudyFiles",
    "figure_specs",
    "problem_parameters",
    "render_html",
    "write_solution_csv",
    "write_study",
]

#: The columns of a trajectory CSV: (column name, trajectory key, scale).
CSV_COLUMNS: tuple[tuple[str, str, float], ...] = (
    ("e_km2_s2", "e", 1.0),
    ("t_s", "t", 1.0),
    ("V_km_s", "V", 1.0),
    ("gamma_rad", "gamma", 1.0),
    ("gamma_deg", "gamma", 180.0 / math.pi),
    ("C_L", "C_L", 1.0),
    ("p_V", "p_V", 1.0),
    ("p_gamma", "p_gamma", 1.0),
    ("altitude_km", "altitude_km", 1.0),
    ("qdot_w_cm2", "qdot_w_cm2", 1.0),
    ("load_g", "load_g", 1.0),
    ("dynamic_pressure_kpa", "dynamic_pressure_kpa", 1.0),
)

#: How each number of a case's table is shown (a format spec for ``format(value, spec)``).
FORMATS: dict[str, str] = {
    "J": ".6f",
    "flight_time_s": ".2f",
    "min_altitude_km": ".3f",
    "peak_qdot_w_cm2": ".3f",
    "peak_load_g": ".3f",
    "max_gamma_deg": ".4f",
    "C_L_min": ".4f",
    "C_L_max": ".4f",
    "delta_v1_km_s": ".5f",
    "delta_v2_km_s": ".5f",
    "aeroassisted_total_km_s": ".5f",
    "hohmann_total_km_s": ".5f",
    "saving_km_s": ".5f",
    "iterations": "d",
    "solve_time_s": ".2f",
    "exit_V_error_km_s": ".2e",
    "exit_gamma_error_rad": ".2e",
    "exit_tolerance": ".0e",
    "dH_de_error": ".2e",
    "max_path_violation": ".2e",
    "qdot_max_w_cm2": ".3f",
    "min_peak_qdot_w_cm2": ".3f",
    # the cross-check
    "J_indirect": ".8f",
    "J_direct": ".8f",
    "J_direct_time": ".8f",
    "J_time_domain": ".8f",
    "max_relative_difference": ".2e",
    "methods_relative_difference": ".2e",
    "time_domain_relative_difference": ".2e",
}

_LABELS: dict[str, str] = {
    "J": "J, cost (32)",
    "flight_time_s": "flight time",
    "min_altitude_km": "minimum altitude",
    "peak_qdot_w_cm2": "peak heating rate Q̇",
    "peak_load_g": "peak load factor",
    "max_gamma_deg": "maximum flight-path angle γ",
    "C_L_min": "C_L, lowest",
    "C_L_max": "C_L, highest",
    "delta_v1_km_s": "ΔV1, de-orbit",
    "delta_v2_km_s": "ΔV2, circularise after exit",
    "aeroassisted_total_km_s": "ΔV1 + ΔV2, aeroassisted total",
    "hohmann_total_km_s": "Hohmann ΔV, all-propulsive",
    "saving_km_s": "saving against Hohmann",
    "iterations": "iterations",
    "solve_time_s": "solve time",
    "exit_V_error_km_s": "verification: exit V error",
    "exit_gamma_error_rad": "verification: exit γ error",
    "exit_tolerance": "verification: exit tolerance (V, γ)",
    "dH_de_error": "verification: dH/de check",
    "max_path_violation": "verification: path-limit violation",
    "qdot_max_w_cm2": "heating-rate limit Q̇ max",
    "min_peak_qdot_w_cm2": "lowest attainable peak Q̇",
}



@dataclass(frozen=True)
class StudyFiles:
    """What :func:`write_study` wrote (paths relative to ``folder``)."""

    folder: Path
    report: Path
    summary: Path
    csvs: tuple[Path, ...]
    figures: tuple[Path, ...]


# =============================================================================================
# CSV
# =============================================================================================
def write_solution_csv(solution, path: str | Path) -> Path:
    """Write a successful solution's trajectory as CSV (header = :data:`CSV_COLUMNS` names).

    Raises ``ValueError`` for a failed solution: its arrays are not a pass.
    """
    if not solution.success:
        raise ValueError(f"not writing the trajectory of a failed solve ({solution.message})")
    path = Path(path)
    tr = solution.trajectory
    cols = [np.asarray(tr[k], dtype=float) * s for _, k, s in CSV_COLUMNS]
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow([c[0] for c in CSV_COLUMNS])
        for row in zip(*cols):
            w.writerow([f"{v:.12g}" for v in row])
    return path


# =============================================================================================
# Figures
# =============================================================================================
def _light(sol):
    """The solution without what a figure does not need (compiled functions, dense outputs)."""
    keep = {k: sol.extra[k] for k in ("min_peak_qdot_w_cm2",) if k in sol.extra}
    return dataclasses.replace(sol, extra=keep, verification={})


def _case_curves(c: CaseResult) -> tuple[CurveData, ...]:
    curves = []
    for which, name, style, color in (
            ("indirect", "indirect", "-", plots.COLORS[0]),
            ("direct", "direct", "--", plots.COLORS[1]),
            ("direct_time", "direct, time domain", ":", plots.COLORS[2])):
        sol = getattr(c, which)
        if sol is not None and sol.success:
            how = "" if sol.method in (which, which.replace("_", "-")) else f" ({sol.method})"
            curves.append(CurveData(f"{name}{how}, J = {sol.cost:.6f}", _light(sol), color,
                                    style, c.case.objective == "cost"))
    return tuple(curves)


def case_figure_specs(c: CaseResult) -> list[FigureSpec]:
    """The figures of one case (none when it failed)."""
    if not c.success:
        return []
    t = c.case.title
    curves = _case_curves(c)
    specs = [FigureSpec(
        f"{c.name}_{'time' if x == 't' else 'energy'}",
        f"{t}: the optimal pass {what} (indirect solid, direct dashed, direct in the time "
        "domain dotted; thin dotted lines are the limits that apply"
        + ("; the co-states of this min-max case belong to its peak objective and are not "
           "drawn" if c.case.objective != "cost" else "") + ").",
        f"case-{c.name}", "trajectory", t, curves, x)
        for x, what in (("t", "against time"), ("e", "against energy"))]
    specs.append(FigureSpec(f"{c.name}_altitude_speed", f"{t}: altitude against speed.",
                            f"case-{c.name}", "altitude_speed", t, curves))
    return specs


_OVERLAY_STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)), (0, (8, 2)))


def group_figure_specs(result: StudyResult) -> list[FigureSpec]:
    """The overlays: one figure set per group of cases, one line per successful case."""
    specs: list[FigureSpec] = []
    for gname, members in result.groups().items():
        ok = [c for c in members if c.success]
        if not ok:
            continue
        title = GROUPS.get(gname, gname)
        # distinct dashes as well as colours: passes that coincide stay distinguishable
        curves = tuple(CurveData(c.case.title, _light(c.solution), plots.COLORS[i % 8],
                                 _OVERLAY_STYLES[i % len(_OVERLAY_STYLES)],
                                 c.case.objective == "cost") for i, c in enumerate(ok))
        for x, what in (("t", "against time"), ("e", "against energy")):
            specs.append(FigureSpec(
                f"overlay_{gname}_{'time' if x == 't' else 'energy'}",
                f"{title}: V, γ, altitude, Q̇, C_L, load factor and co-states {what}, one line "
                "per case (the answering method of each; the co-states of a min-max case "
                "belong to its peak objective and are not drawn).", f"group-{gname}",
                "trajectory", title, curves, x))
        specs.append(FigureSpec(
            f"overlay_{gname}_altitude_speed",
            f"{title}: altitude against speed, with the entry (○), exit (□) and lowest (▽) "
            "points.", f"group-{gname}", "altitude_speed", title, curves))
    return specs


def _signature(spec: FigureSpec) -> tuple:
    """What a figure shows, to tell whether two specs of one stem draw the same picture (each
    curve's label, style, J and number of samples)."""
    return (spec.stem, spec.caption, spec.section, spec.kind, spec.title, spec.x,
            tuple((c.label, c.color, c.linestyle, c.costates, c.solution.cost,
                   len(c.solution.trajectory["t"])) for c in spec.curves))


def _ready_overlays(expected, received: dict[str, CaseResult]) -> list[FigureSpec]:
    """The overlays of the groups whose cases (and the cases they reference) are all solved,
    drawn from exactly the cases the whole study's overlay of that group shows."""
    out: list[FigureSpec] = []
    groups: dict[str, list] = {}
    for c in expected:
        groups.setdefault(c.group, []).append(c)
    for gname, members in groups.items():
        need = {c.name for c in members} | {r for c in members for r in c.references}
        if not need <= set(received):
            continue
        part = StudyResult(cases=tuple(received[c.name] for c in expected if c.name in need),
                           total_time_s=0.0, started="", direct_available=True,
                           direct_time_available=True)
        out += [s for s in group_figure_specs(part) if s.section == f"group-{gname}"]
    return out


def figure_specs(result: StudyResult) -> list[FigureSpec]:
    """Every figure of a study: the overlays per group, then the figures of each case."""
    return group_figure_specs(result) + [s for c in result.cases for s in case_figure_specs(c)]


class FigureRenderer:
    """Draws a study's figures, in worker processes while the study is still solving.

    ``submit_case`` queues a case's figures as soon as it is solved (pass it as ``on_case`` to
    :func:`~aeroassist.study.run_study`); :func:`write_study` queues the overlays and collects
    everything.  With ``workers=0`` the figures are drawn in this process, when collected.
    """

    def __init__(self, folder: str | Path, *, vector_format: str | None = "svg", dpi: int = 110,
                 workers: int = 1) -> None:
        if vector_format not in ("svg", "pdf", None):
            raise ValueError(f"vector_format = {vector_format!r}: must be 'svg', 'pdf' or None")
        self.folder = Path(folder) / "figures"
        self.folder.mkdir(parents=True, exist_ok=True)
        self.vector, self.dpi = vector_format, int(dpi)
        self._pool = None
        if workers > 0:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(max_workers=workers,
                                             mp_context=multiprocessing.get_context("spawn"))
        self._jobs: dict[str, tuple[FigureSpec, Any]] = {}
        #: figures drawn and the CPU seconds they took (in whichever process drew them)
        self.drawn = 0
        self.cpu_s = 0.0
        #: figures queued early whose final version showed other curves (drawn twice)
        self.redrawn = 0

    def submit(self, spec: FigureSpec) -> None:
        """Queue a figure (once per stem), drawn in a worker process or when collected."""
        if spec.stem in self._jobs:
            return
        fut = (self._pool.submit(_render_timed, spec, self.folder, self.vector, self.dpi)
               if self._pool is not None else None)
        self._jobs[spec.stem] = (spec, fut)

    def expect(self, cases) -> None:
        """The study's cases (StudyCase), so that :meth:`submit_case` can queue each group's
        overlays as soon as that group's cases are solved (not all at the end)."""
        self._expected = list(cases)
        self._received: dict[str, CaseResult] = {}

    def submit_case(self, case: CaseResult) -> None:
        """Queue the figures of a solved case (and the overlays of a group it completes)."""
        for spec in case_figure_specs(case):
            self.submit(spec)
        expected = getattr(self, "_expected", None)
        if not expected:
            return
        self._received[case.name] = case
        for spec in _ready_overlays(expected, self._received):
            self.submit(spec)

    def collect(self, specs: Sequence[FigureSpec],
                on_figure: Callable[[int, int, str], None] | None = None):
        """Yield ``(spec, png, paths)`` for ``specs`` in order, drawing what is not queued (or
        what was queued early with other content: an overlay is redrawn unless its queued spec
        shows the same curves)."""
        for spec in specs:
            queued = self._jobs.get(spec.stem)
            if queued is not None and _signature(queued[0]) != _signature(spec):
                del self._jobs[spec.stem]
                self.redrawn += 1
            self.submit(spec)
        try:
            for k, spec in enumerate(specs):
                if on_figure is not None:
                    on_figure(k, len(specs), spec.stem)
                _, fut = self._jobs[spec.stem]
                if fut is None:
                    _, png, paths, cpu = _render_timed(spec, self.folder, self.vector, self.dpi)
                else:
                    _, png, paths, cpu = fut.result()
                self.drawn += 1
                self.cpu_s += cpu
                yield spec, png, paths
        finally:
            self.close()

    def close(self) -> None:
        """Stop the worker processes."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


# =============================================================================================
# The problem's parameters
# =============================================================================================
def problem_parameters(problem) -> list[dict[str, Any]]:
    """Every parameter of the problem with its unit, as rows ``{group, name, symbol, value,
    unit, note}`` (the weights, bounds and limits that vary by case are in the case tables)."""
    from ..models.atmosphere import ExponentialAtmosphere
    from ..orbits import final_orbit_altitude, hohmann_delta_v

    rows: list[dict[str, Any]] = []

    def row(group, name, symbol, value, unit="", note=""):
        rows.append({"group": group, "name": name, "symbol": symbol,
                     "value": value if isinstance(value, str) else float(value),
                     "unit": unit, "note": note})

    E = problem.earth
    row("Earth", "gravitational parameter", "μ", E.mu_km3_s2, "km^3/s^2")
    row("Earth", "mean radius", "r_E", E.radius_km, "km")
    row("Earth", "rotation rate", "ω", E.rotation_rad_s, "rad/s",
        "not in the planar model (7)-(9)")
    atm = problem.atmosphere
    row("Atmosphere", "model", "", atm.name)
    if isinstance(atm, ExponentialAtmosphere):
        row("Atmosphere", "density at zero altitude", "ρ0", atm.rho0_kg_km3, "kg/km^3",
            f"= {atm.rho0_kg_km3 * 1e-9:.4g} kg/m³; the report's fitted constant, not the real "
            "sea-level density" if atm.rho0_kg_km3 > 1e10 else "")
        row("Atmosphere", "scale height", "β̄", atm.scale_height_km, "km")
    row("Atmosphere", "top of the atmosphere", "h_a", atm.top_altitude_km, "km",
        f"radius r_a = {problem.top_radius_km:g} km")
    v = problem.vehicle
    row("Vehicle", "zero-lift drag coefficient", "C_D0", v.C_D0)
    row("Vehicle", "induced-drag factor", "K", v.K)
    row("Vehicle", "maximum lift-to-drag ratio", "(L/D)max", v.lift_to_drag_max, "",
        "1/(2 sqrt(C_D0 K))")
    row("Vehicle", "mass-to-area ratio", "m/S", v.mass_to_area_kg_m2, "kg/m^2")
    h = problem.heating
    row("Heating", "model", "", type(h).__name__)
    row("Heating", "heating constant", "A", h.A, "W/cm² per (kg/km³)^½ (km/s)³",
        "Q̇ = A ρ^½ V³, eq. (29)")
    if hasattr(h, "nose_radius_m"):
        row("Heating", "nose radius", "R_n", h.nose_radius_m, "m")
    for name, s, sub in (("Entry", problem.entry, "h"), ("Exit", problem.exit, "ℓ")):
        # the report's symbols in (27)-(28): V_h, γ_h at entry, V_ℓ, γ_ℓ at exit
        row(name, "speed", f"V_{sub}", s.speed_km_s, "km/s")
        row(name, "flight-path angle", f"γ_{sub}", s.gamma_deg, "deg",
            f"{s.gamma_rad:.6g} rad")
    row("Energy", "entry energy e1 = μ/r_a − V²/2", "e1", problem.e1, "km^2/s^2")
    row("Energy", "exit energy e2", "e2", problem.e2, "km^2/s^2")
    row("Cost", "heating weight", "c̄1", problem.cost.c1bar, "",
        "c̄2 and the C_L bounds vary by case")
    row("Cost", "time-domain heating weight c1 = c̄1 S̄/(2A²)", "c1", problem.c1_time_domain,
        "", "eq. (33)")
    o = problem.orbits
    mu, rE = E.mu_km3_s2, E.radius_km
    row("Orbits", "initial circular orbit altitude", "h_1", o.initial_altitude_km, "km")
    row("Orbits", "de-orbit perigee radius", "r_p", o.perigee_radius_km, "km")
    try:
        h2 = final_orbit_altitude(problem)
        row("Orbits", "final orbit altitude (apogee after the exit)", "h_2", h2, "km",
            f"{final_orbit_altitude(problem, gamma=0.0):.1f} km after a horizontal exit")
        row("Orbits", "all-propulsive Hohmann ΔV", "ΔV_H",
            hohmann_delta_v(mu, rE + o.initial_altitude_km, rE + h2), "km/s")
    except ValueError:
        pass
    return rows


# =============================================================================================
# The writer
# =============================================================================================
def write_study(
    result: StudyResult,
    folder: str | Path,
    *,
    vector_format: str | None = "svg",
    dpi: int = 110,
    on_figure: Callable[[int, int, str], None] | None = None,
    renderer: FigureRenderer | None = None,
    plane_change=None,
    problem=None,
) -> StudyFiles:
    """Write the study's files into ``folder`` (created if needed).

    Parameters
    ----------
    result : StudyResult
    folder : str or Path
    vector_format : {"svg", "pdf", None}
        The vector copy of every figure (besides the PNG).
    dpi : int
        PNG resolution.
    on_figure : callable, optional
        ``on_figure(i, n, stem)`` before each figure is collected (for a progress display).
    renderer : FigureRenderer, optional
        The renderer that has been drawing the cases' figures while the study ran (its
        ``vector_format`` and ``dpi`` apply); by default they are drawn here, in this process.
    plane_change : PlaneChangeStudy, optional
        The plane-change study (:func:`aeroassist.study.planechange.run_plane_change_study`):
        its table goes into ``summary.json`` (``plane_change``) and ``report.html``, its
        figures into ``figures/``.
    problem : TransferProblem, optional
        The problem whose parameters the report lists when ``result`` has no case (a study of
        the plane change only); default: the first case's.

    Returns
    -------
    StudyFiles
    """
    if vector_format not in ("svg", "pdf", None):
        raise ValueError(f"vector_format = {vector_format!r}: must be 'svg', 'pdf' or None")
    folder = Path(folder)
    if renderer is None:
        renderer = FigureRenderer(folder, vector_format=vector_format, dpi=dpi, workers=0)
    elif renderer.folder.resolve() != (folder / "figures").resolve():
        raise ValueError(f"renderer: draws into {renderer.folder}, not {folder / 'figures'}")
    figdir, csvdir = folder / "figures", folder / "trajectories"
    for d in (folder, figdir, csvdir):
        d.mkdir(parents=True, exist_ok=True)
    summary = study_summary(result)
    first = result.cases[0].problem if result.cases else problem
    if first is None:
        raise ValueError("problem: needed when the study has no case")
    summary["problem"] = {"parameters": problem_parameters(first)}
    try:
        from ..config import problem_to_mapping

        summary["problem"]["configuration"] = problem_to_mapping(first)
    except ValueError:
        pass
    import time

    timings = summary.setdefault("timings", {})
    c0 = time.process_time()
    csvs: list[Path] = []
    for c, rec in zip(result.cases, summary["cases"]):
        rec["files"] = {"csv": [], "figures": []}
        for which in ("indirect", "direct", "direct_time"):
            sol = getattr(c, which)
            if sol is not None and sol.success:
                p = write_solution_csv(sol, csvdir / f"{c.name}_{which}.csv")
                csvs.append(p)
                rec["files"]["csv"].append(str(p.relative_to(folder)))
    timings["csv_cpu_s"] = time.process_time() - c0
    images: dict[str, list[tuple[str, str, str]]] = {}
    figures: list[Path] = []
    w0, c0 = time.perf_counter(), time.process_time()
    cpu_before, drawn_before = renderer.cpu_s, renderer.drawn
    specs = figure_specs(result)
    by_name = {c["name"]: c for c in summary["cases"]}
    for spec, png, paths in renderer.collect(specs, on_figure):
        figures += paths
        images.setdefault(spec.section, []).append(
            (spec.stem, spec.caption, base64.b64encode(png).decode("ascii")))
        if spec.section.startswith("case-"):
            by_name[spec.section[5:]]["files"]["figures"] += [str(p.relative_to(folder))
                                                              for p in paths]
    # the figures' own CPU (in the worker process, most of it while the study was solving),
    # and the wait here for those not drawn yet plus the base64 of every PNG
    timings["figures_cpu_s"] = renderer.cpu_s - cpu_before
    timings["figures_drawn"] = renderer.drawn - drawn_before
    timings["figures_redrawn"] = renderer.redrawn
    timings["figures_collect_wall_s"] = time.perf_counter() - w0
    timings["figures_collect_cpu_s"] = time.process_time() - c0
    if plane_change is not None:
        from .planechange import plane_change_figures

        summary["plane_change"] = plane_change.summary()
        summary["success"] = bool(summary["success"] and plane_change.success)
        for stem, caption, png, paths in plane_change_figures(
                plane_change, figdir, vector=renderer.vector, dpi=renderer.dpi):
            figures += paths
            images.setdefault("plane-change", []).append(
                (stem, caption, base64.b64encode(png).decode("ascii")))
    summary["files"] = {
        "report": "report.html", "summary": "summary.json",
        "csv": [str(p.relative_to(folder)) for p in csvs],
        "figures": [str(p.relative_to(folder)) for p in figures],
    }
    summary_text = json.dumps(jsonable(summary), indent=1, allow_nan=False) + "\n"
    # the HTML from exactly what summary.json holds (parsed back: same floats, same Nones); the
    # HTML shows no timing, so its own CPU time is added to summary.json afterwards
    c0 = time.process_time()
    report_path = folder / "report.html"
    report_path.write_text(render_html(json.loads(summary_text), images,
                                       vector=renderer.vector), encoding="utf-8")
    timings["html_cpu_s"] = time.process_time() - c0
    summary_text = json.dumps(jsonable(summary), indent=1, allow_nan=False) + "\n"
    summary_path = folder / "summary.json"
    summary_path.write_text(summary_text)
    return StudyFiles(folder=folder, report=report_path, summary=summary_path,
                      csvs=tuple(csvs), figures=tuple(figures))


