"""``aeroassist study``: the report's parametric study, its files and its progress."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TextIO

from .._argtypes import finite_float, positive_float
from .._fdio import redirect_fd
from .._json import jsonable
from ._common import (
    EXIT_FAILURE,
    EXIT_OK,
    PROG,
    Command,
    UserError,
    add_config_option,
    add_json_option,
    add_quiet_option,
    problem_from_args,
    register,
)
from .progress import ProgressBar

STUDY_GROUPS = ("unbounded", "bounded", "heating", "plane-change")
#: The groups run when ``--groups`` is not given (the plane change is asked for by name).
DEFAULT_GROUPS = ("unbounded", "bounded", "heating")
PLANE_ORBITS = ("report", "geo-leo")
#: Worker processes that draw the study's figures while it solves (two: the figures of the
#: last cases and the last overlays are drawn at once after the solves, on both cores).
STUDY_FIGURE_WORKERS = 2
#: Processes solving independent chains of cases at once (``--workers``; the default study has
#: two chains: the unbounded series with the heating cases on it, and the bounded series).
STUDY_SOLVE_WORKERS = 2


def _float_list(text: str) -> list[float]:
    """argparse type: comma-separated finite numbers."""
    try:
        values = [finite_float(x.strip()) for x in text.split(",") if x.strip()]
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: {exc}") from None
    if not values:
        raise argparse.ArgumentTypeError(f"{text!r}: give at least one number")
    return values


def _study_arguments(parser: argparse.ArgumentParser) -> None:
    add_config_option(parser)
    parser.add_argument("--out", metavar="DIR", default="aeroassist-study",
                        help="output folder for report.html, summary.json, trajectories/ and "
                             "figures/ (default ./aeroassist-study)")
    parser.add_argument("--c2", metavar="LIST", type=_float_list, default=[2.0, 1.0, 0.6, 0.0],
                        help="the drag weights c2bar of the series, comma-separated (default "
                             "the report's 2,1,0.6,0; c1bar is the config's)")
    parser.add_argument("--cl-bounds", metavar="LO,HI", type=_float_list, default=None,
                        help="C_L bounds of the bounded cases (default: the config's, else -1,1)")
    parser.add_argument("--qdot-fraction", metavar="F", type=positive_float, default=0.9,
                        help="heating-limited case: Qdot max as a fraction of the peak of the "
                             "unconstrained case with the config's c2bar (default 0.9; a "
                             "[limits] qdot_max_w_cm2 in the config is used instead)")
    parser.add_argument("--groups", metavar="LIST", default=",".join(DEFAULT_GROUPS),
                        help="which groups of cases to run, comma-separated: unbounded (the "
                             "report's), bounded, heating (default these three), plane-change "
                             "(the aeroassisted plane change against the all-propulsive "
                             "Hohmann transfer, for the report's orbits and GEO -> 500 km LEO)")
    parser.add_argument("--delta-i", metavar="LIST", type=_float_list,
                        default=[0.0, 5.0, 10.0, 20.0, 28.5],
                        help="plane-change group: the inclination changes, deg, in [0, 90) "
                             "(default 0,5,10,20,28.5)")
    parser.add_argument("--plane-orbits", metavar="LIST", default=",".join(PLANE_ORBITS),
                        help="plane-change group: which transfers, comma-separated: report (the "
                             "report's orbits), geo-leo (GEO -> 500 km LEO) (default both)")
    parser.add_argument("--coarse", action="store_true",
                        help="quick, coarse settings (direct mesh 30, tolerance 1e-6): for "
                             "trying things out, not for results")
    parser.add_argument("--cl-trust", metavar="X", type=positive_float, default=None,
                        help="the direct method's initial trust box |C_L| <= X of the cases "
                             "without C_L bounds (default 3, at most 100); it grows where the "
                             "Hamiltonian's minimiser lies beyond it")
    parser.add_argument("--workers", metavar="N", type=int, default=STUDY_SOLVE_WORKERS,
                        help="processes solving independent chains of cases at once (default "
                             f"{STUDY_SOLVE_WORKERS}: the unbounded and the bounded series; 1: "
                             "everything in one process, in order; the results are the same)")
    parser.add_argument("--vector", choices=("svg", "pdf", "none"), default="svg",
                        help="vector copy of every figure besides the PNG (default svg)")
    parser.add_argument("--dpi", metavar="N", type=int, default=110,
                        help="PNG resolution (default 110)")
    add_json_option(parser)
    add_quiet_option(parser)


def _study(args: argparse.Namespace, out: TextIO) -> int:
    import os
    import pathlib
    import time

    from ..report import FigureRenderer, write_study
    from ..study import SolveOptions, default_cases, run_study

    base = problem_from_args(args)
    groups = [g.strip() for g in args.groups.split(",") if g.strip()]
    bad = [g for g in groups if g not in STUDY_GROUPS]
    if bad or not groups:
        raise UserError(f"--groups {args.groups}: the groups are {', '.join(STUDY_GROUPS)}")
    bounds = None
    if args.cl_bounds is not None:
        if len(args.cl_bounds) != 2 or not args.cl_bounds[0] < args.cl_bounds[1]:
            raise UserError(f"--cl-bounds {','.join(f'{x:g}' for x in args.cl_bounds)}: give "
                            "LO,HI with LO < HI")
        bounds = (args.cl_bounds[0], args.cl_bounds[1])
    if not 1 <= args.dpi <= 600:
        raise UserError(f"--dpi {args.dpi}: must be in 1..600")
    if not 1 <= args.workers <= 64:
        raise UserError(f"--workers {args.workers}: must be in 1..64")
    trust = {}
    if args.cl_trust is not None:
        from ..solvers.direct import Direct

        cap = Direct().cl_trust_max
        if args.cl_trust > cap:  # the direct method's own check, said as a one-line error
            raise UserError(f"--cl-trust {args.cl_trust:g}: must be <= {cap:g} (the largest "
                            "trust box of the direct method)")
        trust["cl_trust"] = float(args.cl_trust)
    options = SolveOptions.coarse(**trust) if args.coarse else SolveOptions(**trust)
    energy_groups = [g for g in groups if g != "plane-change"]
    cases = (default_cases(base, c2_values=args.c2, cl_bounds=bounds,
                           qdot_fraction=args.qdot_fraction, groups=energy_groups,
                           options=options) if energy_groups else [])
    plane = _plane_change_setup(args, base) if "plane-change" in groups else None
    folder = pathlib.Path(args.out)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {args.out}: cannot create the folder: {exc.strerror}") from None
    log_path = folder / "solver-messages.log"
    # progress goes to stdout, or to stderr with --json (stdout is then pure JSON)
    progress_fd = os.dup(2) if args.json else None
    stream = os.fdopen(progress_fd, "w") if progress_fd is not None else out
    progress = ProgressBar(stream, max(len(cases), 1), quiet=args.quiet)
    t0 = time.perf_counter()
    renderer = None
    plane_change = None
    try:
        with redirect_fd(2, log_path):
            # the figures of each case are drawn in a worker process while the next is solved
            renderer = FigureRenderer(folder, dpi=args.dpi,
                                      workers=STUDY_FIGURE_WORKERS if cases else 0,
                                      vector_format=None if args.vector == "none"
                                      else args.vector)
            if cases:
                renderer.expect(cases)
                result = run_study(cases, progress=progress.update,
                                   on_case=renderer.submit_case, workers=args.workers)
            else:
                result = _no_cases()
            if plane is not None:
                from ..study.planechange import run_plane_change_study

                pairs, values, pc_options = plane
                plane_change = run_plane_change_study(
                    base, pairs=pairs, delta_i_deg=values, options=pc_options,
                    progress=lambda text: progress.phase(f"plane change: {text}"))
            progress.phase("writing the figures, CSVs, summary.json and report.html")
            files = write_study(
                result, folder, renderer=renderer, plane_change=plane_change, problem=base,
                on_figure=lambda i, n, stem: progress.phase(f"figure {i + 1}/{n}: {stem}"))
    finally:
        if renderer is not None:
            renderer.close()
        progress.close()
        if progress_fd is not None:
            stream.flush()
            stream.close()
    elapsed = time.perf_counter() - t0
    log_note = ""
    if log_path.exists() and log_path.stat().st_size == 0:
        log_path.unlink()
    elif log_path.exists():
        n = len(log_path.read_text(errors="replace").splitlines())
        log_note = f" (the solvers' own diagnostics, {n} lines: {log_path})"
    failed = [c.name for c in result.cases if not c.success]
    if plane_change is not None:
        failed += [f"plane change {r.pair.name} {r.delta_i_deg:g} deg" for r in plane_change.rows
                   if not r.success]
    disagree = [c for c in result.cases if c.cross_check()["agree"] is False]
    if args.json:
        summary = json.loads(files.summary.read_text())
        summary["files"] = {"folder": str(folder), "report": str(files.report),
                            "summary": str(files.summary), "csv": [str(p) for p in files.csvs],
                            "figures": [str(p) for p in files.figures]}
        out.write(json.dumps(jsonable(summary), indent=1, allow_nan=False) + "\n")
    else:
        if result.cases:
            out.write(_study_table(result))
        if plane_change is not None:
            out.write(plane_change_table(plane_change))
        out.write(f"\nwrote {files.report}, {files.summary}, {len(files.csvs)} CSV files and "
                  f"{len(files.figures)} figure files in {elapsed:.1f} s{log_note}\n")
    if failed or disagree:
        what = []
        if failed:
            n_all = len(result.cases) + (0 if plane_change is None else len(plane_change.rows))
            what.append(f"{len(failed)} of {n_all} cases FAILED (" + ", ".join(failed) + ")")
        if disagree:
            what.append("the cross-check disagrees for " + ", ".join(c.name for c in disagree))
        sys.stderr.write(f"{PROG}: study: {'; '.join(what)}; see {files.report}\n")
        return EXIT_FAILURE
    return EXIT_OK


def _no_cases():
    """The empty result of the energy-domain cases (a study of the plane change only)."""
    import datetime as _dt

    from ..study import StudyResult, direct_available

    return StudyResult(cases=(), total_time_s=0.0,
                       started=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                       direct_available=direct_available()[0], direct_time_available=False)


def _plane_change_setup(args, base):
    """The plane-change group's orbit pairs, inclination changes and options, from the
    command line (one-line errors for bad values)."""
    from ..study.planechange import PlaneChangeOptions, default_orbit_pairs

    values = args.delta_i
    bad = [v for v in values if not 0.0 <= v < 90.0]
    if bad:
        raise UserError(f"--delta-i {','.join(f'{v:g}' for v in values)}: each inclination "
                        "change must be in [0, 90) deg")
    names = [n.strip() for n in args.plane_orbits.split(",") if n.strip()]
    unknown = [n for n in names if n not in PLANE_ORBITS]
    if unknown or not names:
        raise UserError(f"--plane-orbits {args.plane_orbits}: the transfers are "
                        + ", ".join(PLANE_ORBITS))
    try:
        pairs = [p for p in default_orbit_pairs(base) if p.name in names]
    except ValueError as exc:
        raise UserError(f"plane-change group: {exc}") from None
    from ..models.atmosphere import ExponentialAtmosphere

    if not isinstance(base.atmosphere, ExponentialAtmosphere):
        raise UserError(f"--groups plane-change: needs the report's exponential atmosphere, not "
                        f"{base.atmosphere.name}")
    options = PlaneChangeOptions.coarse() if args.coarse else PlaneChangeOptions()
    return pairs, values, options


def plane_change_table(study) -> str:
    """The plane-change study as a text table (one row per orbit pair and inclination change)."""
    head = ("transfer", "di deg", "status", "aero km/s", "Hohmann km/s", "saving km/s",
            "saving %", "di->burn km/s", "split km/s", "split di pass", "Qdot_max W/cm2",
            "h_min km", "C_L [min,max]", "sigma deg [min,max]")
    rows = []

    def f(v, d):
        return "-" if v is None else f"{v:.{d}f}"

    for r in study.rows:
        n = r.numbers
        cl = "-" if n["C_L_min"] is None else f"[{n['C_L_min']:.3f}, {n['C_L_max']:.3f}]"
        sg = ("-" if n["sigma_min_deg"] is None
              else f"[{n['sigma_min_deg']:.1f}, {n['sigma_max_deg']:.1f}]")
        rows.append((r.pair.name, f"{r.delta_i_deg:g}", n["status"],
                     f(n["aeroassisted_total_km_s"], 5), f(n["hohmann_total_km_s"], 5),
                     f(n["saving_km_s"], 5), f(n["saving_percent"], 2),
                     f(n["aeroassisted_deorbit_plane_change_total_km_s"], 5),
                     f(n["split_total_km_s"], 5), f(n["split_pass_delta_i_deg"], 3),
                     f(n["peak_qdot_w_cm2"], 2), f(n["min_altitude_km"], 3), cl, sg))
    widths = [max(len(x[i]) for x in (head, *rows)) for i in range(len(head))]
    lines = ["", "plane change (aero: de-orbit + pass turning di + circularise; di->burn: the "
             "plane change in the de-orbit burn, coplanar pass; split: the cheapest split between "
             "the burn and a solved pass)"]
    lines.append("  ".join(h.rjust(w) for h, w in zip(head, widths)))
    lines += ["  ".join(v.rjust(w) for v, w in zip(x, widths)) for x in rows]
    for r in study.rows:
        if not r.success:
            msg = "no solve" if r.solution is None else r.solution.message
            lines.append(f"FAILED plane change {r.pair.name} di = {r.delta_i_deg:g} deg: {msg}")
    for pair in study.pairs():
        reach = study.reach(pair)
        big, est = reach["largest_converged_delta_i_deg"], reach["turn_estimate_deg"]
        lines.append(f"{pair.name}: largest delta_i of a converged pass "
                     f"{'-' if big is None else f'{big:g}'} deg; (L/D)max ln(V_entry/V_exit) "
                     f"turn estimate {'-' if est is None else f'{est:.2f}'} deg")
    lines.append(f"cross-check: {study.cross_check}")
    return "\n".join(lines) + "\n"


def _study_table(result) -> str:
    """The study's numbers as a text table (one row per case)."""
    head = ("case", "status", "J", "J direct", "J time dom.", "t_f s", "h_min km",
            "Qdot_max W/cm2", "gamma_max deg", "C_L range", "dV1+dV2 km/s")
    rows = []
    for c in result.cases:
        n = c.numbers()
        x = c.cross_check()

        def f(v, d):
            return "-" if v is None else f"{v:.{d}f}"

        rng = ("-" if n["C_L_min"] is None else f"[{n['C_L_min']:.3f}, {n['C_L_max']:.3f}]")
        rows.append((c.name, "ok" if c.success else "FAILED", f(n["J"], 6), f(x["J_direct"], 6),
                     f(x["J_time_domain"], 6), f(n["flight_time_s"], 1),
                     f(n["min_altitude_km"], 2), f(n["peak_qdot_w_cm2"], 2),
                     f(n["max_gamma_deg"], 3), rng, f(n["aeroassisted_total_km_s"], 4)))
    widths = [max(len(r[i]) for r in (head, *rows)) for i in range(len(head))]
    lines = ["  ".join(h.ljust(w) if i < 2 else h.rjust(w) for i, (h, w) in
                       enumerate(zip(head, widths)))]
    for r in rows:
        lines.append("  ".join(v.ljust(w) if i < 2 else v.rjust(w) for i, (v, w) in
                               enumerate(zip(r, widths))))
    for c in result.cases:
        if not c.success:
            lines.append(f"FAILED {c.name}: {c.message}")
    return "\n".join(lines) + "\n"


register(Command(
    name="study",
    help="the report's parametric study and beyond: report.html, summary.json, CSVs, figures",
    description=(
        "Run the parametric study of report section 5 -- c1bar = 0.001 (the config's), c2bar "
        "in {2.0, 1.0, 0.6, 0.0}, C_L unbounded (its Figures 2-5) -- and what the report could "
        "not obtain: the same weights with C_L in [-1, 1], a heating-limited pass (Qdot max at "
        "90 % of the unconstrained peak for the config's c2bar, 1.0 for the report) and the "
        "lowest attainable peak heating rate with and without the C_L bounds. Each case is "
        "solved by the indirect method and cross-checked by the direct one (the path-limited "
        "and min-max cases by the direct method, checked by re-integration in time); every "
        "solution is flown again in the time domain and its cost (30) evaluated. Writes "
        "DIR/report.html (self-contained), DIR/summary.json (the tables' numbers), "
        "DIR/trajectories/*.csv and DIR/figures/*.png and *.svg. Progress is a bar on a "
        "terminal, plain lines otherwise. Exit status 1 if a case failed or a cross-check "
        "disagrees (the files are written anyway, with the failure shown)."
    ),
    add_arguments=_study_arguments,
    run=_study,
    examples=("aeroassist study",
              "aeroassist study --config examples/us1976_low_ld.toml --out us1976-study",
              "aeroassist study --groups unbounded --c2 1 --coarse --out quick"),
))
