"""``aeroassist montecarlo``: dispersed guided passes on Dask, resumable."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TextIO

from .._argtypes import finite_float
from .._json import jsonable
from ._common import (
    EXIT_OK,
    Command,
    Table,
    UserError,
    _f,
    add_json_option,
    add_quiet_option,
    emit,
    problem_from_args,
    register,
)
from .guide import (
    _bank_control,
    _guidance_common_arguments,
    _guidance_design,
    _guidance_law,
    _navigation_model,
)
from .progress import SampleProgress


def _montecarlo_arguments(parser: argparse.ArgumentParser) -> None:
    _guidance_common_arguments(parser)
    parser.add_argument("--samples", metavar="N", type=int, required=True,
                        help="number of dispersed flights")
    parser.add_argument("--seed", metavar="N", type=int, default=1,
                        help="run seed; sample i draws from numpy default_rng([seed, i]) "
                             "(default 1)")
    parser.add_argument("--workers", metavar="K", type=int, default=1,
                        help="1 (default): in this process; K > 1: a local dask.distributed "
                             "cluster of K processes")
    parser.add_argument("--scheduler", metavar="ADDR", default=None,
                        help="run on the dask.distributed scheduler at ADDR instead")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run stored in --out (same law, seed, dispersions); "
                             "samples already stored are not recomputed")
    parser.add_argument("--out", metavar="DIR", default="aeroassist-montecarlo",
                        help="folder for montecarlo.json, samples.sqlite, the figures and "
                             "index.html (default ./aeroassist-montecarlo)")
    parser.add_argument("--density-bias-range", metavar="X", type=finite_float, default=0.3,
                        help="density bias uniform in 1 +- X (default 0.3)")
    parser.add_argument("--scale-height-range", metavar="X", type=finite_float, default=0.1,
                        help="scale-height error uniform in +- X (default 0.1)")
    parser.add_argument("--profile-rms", metavar="X", type=finite_float, default=0.1,
                        help="rms of the random density profile, wavelengths 10-60 km "
                             "(default 0.1)")
    parser.add_argument("--cd0-range", metavar="X", type=finite_float, default=0.1,
                        help="C_D0 scale uniform in 1 +- X (default 0.1)")
    parser.add_argument("--k-range", metavar="X", type=finite_float, default=0.1,
                        help="K scale uniform in 1 +- X (default 0.1)")
    parser.add_argument("--entry-gamma-range", metavar="DEG", type=finite_float, default=0.1,
                        help="entry flight-path angle error uniform in +- DEG (default 0.1)")
    parser.add_argument("--entry-speed-range", metavar="KM_S", type=finite_float, default=0.0,
                        help="entry speed error uniform in +- KM_S (default 0)")
    parser.add_argument("--no-plots", action="store_true",
                        help="write montecarlo.json and the store only")
    add_json_option(parser)
    add_quiet_option(parser)


def _montecarlo(args: argparse.Namespace, out: TextIO) -> int:
    import base64
    import io
    import pathlib

    from ..guidance import DispersionModel, TruthSettings
    from ..guidance.monte_carlo import (
        MonteCarloSpec,
        SchedulerError,
        check_scheduler,
        run_montecarlo,
    )
    from ..guidance.plots import exit_scatter_figure, fan_figure, histograms_figure
    from ..guidance.store import SampleStore, StoreError
    from ..report.html import montecarlo_html

    if args.samples < 1:
        raise UserError(f"--samples {args.samples}: must be >= 1")
    if args.workers < 1:
        raise UserError(f"--workers {args.workers}: must be >= 1")
    if args.seed < 0:
        raise UserError(f"--seed {args.seed}: must be >= 0")
    dispersions = DispersionModel(
        density_bias=args.density_bias_range, scale_height_error=args.scale_height_range,
        profile_rms=args.profile_rms, cd0=args.cd0_range, k=args.k_range,
        entry_gamma_deg=args.entry_gamma_range, entry_speed_km_s=args.entry_speed_range,
        nav=_navigation_model(args))
    problem = problem_from_args(args)
    control = _bank_control(args)
    law = _guidance_law(args)
    if args.scheduler:  # an unreachable scheduler fails now, in one line, before the design
        try:
            check_scheduler(args.scheduler)
        except SchedulerError as exc:
            raise UserError(str(exc)) from None
    des = _guidance_design(problem, law, out, control, rotating=args.model == "full")
    spec = MonteCarloSpec(des, law, dispersions, args.seed,
                          TruthSettings(model=args.model, control=control))
    folder = pathlib.Path(args.out)
    store_path = folder / "samples.sqlite"
    try:
        stats = run_montecarlo(spec, args.samples, store_path, workers=args.workers,
                               scheduler=args.scheduler, resume=args.resume,
                               progress=SampleProgress(sys.stderr, quiet=args.quiet))
    except (StoreError, SchedulerError) as exc:
        raise UserError(str(exc)) from None
    files = {"montecarlo_json": folder / "montecarlo.json", "store": store_path}
    if (folder / "dask.log").exists():
        files["dask_log"] = folder / "dask.log"
    if not args.no_plots:
        with SampleStore(store_path, spec.definition(), resume=True) as store:
            rows = [r for r in store.rows(trajectories=True) if r["idx"] < args.samples]
        title = f"{law.name}, {len(rows)} flights, seed {args.seed}"
        figs = [("histograms.png", "Exit errors, dV2 against the nominal, apogee altitude, "
                 "peak heating rate and load", histograms_figure(rows, title=title)),
                ("exit_scatter.png", "Exit speed error against exit flight-path angle error",
                 exit_scatter_figure(rows, title=title)),
                ("fan.png", "Trajectory fan: altitude against time and speed",
                 fan_figure(rows, title=title))]
        embedded = []
        for name, caption, fig in figs:
            buf = io.BytesIO()
            fig.savefig(buf, format="png", dpi=100)
            (folder / name).write_bytes(buf.getvalue())
            embedded.append((name, caption, base64.b64encode(buf.getvalue()).decode()))
            files[name.removesuffix(".png")] = folder / name
        (folder / "index.html").write_text(montecarlo_html(stats, embedded))
        files["html"] = folder / "index.html"
    stats["files"] = {k: str(v) for k, v in files.items()}
    files["montecarlo_json"].write_text(json.dumps(jsonable(stats), indent=1,
                                                   allow_nan=False) + "\n")
    g = stats["guidance_updates"]
    t = Table()
    t.section(f"Monte Carlo: {law.name}, {stats['samples']} flights, seed {args.seed} "
              f"({args.model} truth, {args.control} control)")
    for k in ("exit", "skip", "impact", "timeout", "diverged", "error"):
        t.row(f"{k} fraction", _f(stats[f"{k}_fraction"], 4))
    if stats["error_count"]:
        first = stats["errors"][0]
        t.row("failed flights", str(stats["error_count"]),
              f"e.g. sample {first['sample']}: {first['message'][:60]}")
    t.row("|dV2 - nominal| <= 20 m/s", _f(stats["dv2_within_20ms_fraction"], 4))
    t.row("peak heating rate < 100 W/cm^2", _f(stats["qdot_under_100_fraction"], 4))
    ref = stats.get(stats.get("qdot_reference", ""), float("nan"))
    t.row("peak heating <= 1.1 x design's", _f(stats["qdot_within_110pct_fraction"], 4),
          f"design {ref:.2f} W/cm^2, "
          f"{'earth-relative' if args.model == 'full' else 'inertial'} flow")
    t.row("|exit inclination error| <= 0.05 deg",
          _f(stats["inclination_within_005deg_fraction"], 4))
    if stats["reversals"]["mean"] is not None:
        t.row("bank reversals per flight mean, max",
              f"{stats['reversals']['mean']:.3g}, {stats['reversals']['max']:.0f}")
    for key, scale, unit in (("exit_V_error", 1e3, "m/s"), ("exit_gamma_error", 1e3, "mrad"),
                             ("delta_v2_km_s", 1e3, "m/s"), ("peak_qdot_w_cm2", 1.0, "W/cm^2"),
                             ("peak_load_g", 1.0, "g")):
        st = stats[key]
        vals = ", ".join("nan" if st[m] is None else f"{st[m] * scale:.4g}"
                         for m in ("mean", "std", "p99"))
        t.row(f"{key} mean, std, p99", vals, unit)
    if g["count"]:
        t.row("guidance updates (failed)", f"{g['count']} ({g['failed']})")
        t.row("median update time", _f(g["median_time_s"] * 1e3, 2), "ms")
    if "storage_bytes" in stats:
        t.row("stored table", str(stats["storage_bytes"]), "bytes")
    t.section("Files")
    for k, v in stats["files"].items():
        t.row(k, v)
    emit(args, out, stats, t)
    return EXIT_OK


register(Command(
    name="montecarlo",
    help="Monte Carlo of a guidance law over dispersions (Dask; resumable store)",
    description=(
        "Fly N dispersed passes with a guidance law (see 'aeroassist guide') and write "
        "montecarlo.json (outcome fractions; mean, std and 99th percentile of the exit errors, "
        "dV2, peak heating rate and load; the guidance updates), samples.sqlite (one row per "
        "flight, written as flights finish), histograms, an exit-state scatter, a trajectory "
        "fan and index.html. Sample i draws its dispersions from numpy default_rng([seed, i]), "
        "so results do not depend on the number of workers. Runs in this process, on a local "
        "dask.distributed cluster (--workers K) or on a scheduler (--scheduler ADDR); an "
        "interrupted run continues with --resume and recomputes nothing stored. A flight that "
        "fails is stored and counted as outcome 'error' with its message, and the run goes on; "
        "the samples of a dask worker that dies are flown again by another; dask's own log "
        "goes to DIR/dask.log."
    ),
    add_arguments=_montecarlo_arguments,
    run=_montecarlo,
    examples=("aeroassist montecarlo --law closed-loop --samples 200 --workers 2",
              "aeroassist montecarlo --law open-loop --samples 1000 --out mc-ol --resume"),
))
