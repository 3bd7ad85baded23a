"""Benchmark of the exported re-planner, and of the engine as the closed loop's re-planner.

Not a test.  Run from the repository (``nice``; the machine may be shared):

    python benchmarks/bench_export.py export [--repeat 50]
    python benchmarks/bench_export.py closed-loop [--flights 40] [--replanners engine,fast]

* ``export``: ``export_replanner`` of the report's case (c2bar = 1, unbounded C_L) into a
  temporary folder, built with ``cc -O2``, and run (``repeat=N``: the CPU time per re-plan
  from the driver's ``clock()``) on the design problem, c2bar 1 -> 1.1, density x 0.7, x 0.9,
  x 1.1, x 1.3 and two mid-pass starts; beside each, the Python engine's re-plan on the same
  mesh (``engine.replan_engine``, process CPU time, median of 5) and the largest difference of
  the two plans (node values relative to each column's scale, and J).
* ``closed-loop``: ``--flights`` dispersed closed-loop flights (the acceptance dispersions,
  seed ``--seed``) per re-planner (``ClosedLoop(replanner=...)``, ``engine`` with
  ``max_iter=--engine-max-iter`` (30) and ``fast`` with its defaults):
  the failed re-plans, the re-plan's wall time (``UpdateRecord.time_s``) and, for the engine,
  its process CPU time (the machine may be loaded), the Newton iterations, how often the exit
  was imposed as a penalty, the exit fraction and the dV2 error.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from aeroassist import TransferProblem
from aeroassist.models.atmosphere import PerturbedAtmosphere
from aeroassist.solvers import Engine, solve
from aeroassist.solvers.engine import replan_engine
from aeroassist.solvers.export import BUILD_COMMAND, export_replanner

PROBLEM = TransferProblem.report_case(1.0)
COLUMNS = ("e", "V", "gamma", "p_V", "p_gamma", "C_L", "t", "J")

#: Bins of the closed loop's Newton-iteration histogram (label, lowest, highest).
NIT_BINS = (("0", 0, 0), ("1", 1, 1), ("2", 2, 2), ("3", 3, 3), ("4-5", 4, 5), ("6-10", 6, 10),
            ("11-30", 11, 30), (">30", 31, 10**9))


def _run_c(program, **inputs):
    args = [f"{k}={float(v)!r}" for k, v in inputs.items()]
    proc = subprocess.run([str(program), *args], capture_output=True, text=True)
    head, rows = {}, []
    for line in proc.stdout.splitlines():
        w = line.split()
        if line.startswith("#"):
            continue
        if len(w) == 8:
            rows.append([float(x) for x in w])
        else:
            head[w[0]] = " ".join(w[1:])
    return head, np.array(rows).T


def _cpu(fn, n=5):
    times = []
    for _ in range(n):
        t0 = time.process_time()
        out = fn()
        times.append(time.process_time() - t0)
    return out, float(np.median(times))


def bench_export(args) -> dict:
    sol = solve(PROBLEM, method=Engine(), verify=False)
    out = Path(tempfile.mkdtemp(prefix="aeroassist-export-"))
    res = export_replanner(PROBLEM, out, design=sol)
    subprocess.run(BUILD_COMMAND, shell=True, cwd=out, check=True, capture_output=True)
    prog = out / "replan"
    _, full = _run_c(prog)

    def density(k):
        return PROBLEM.replace(atmosphere=PerturbedAtmosphere(PROBLEM.atmosphere, density_bias=k))

    cases = [
        ("design", PROBLEM, {}, {}),
        ("c2bar 1 -> 1.1", TransferProblem.report_case(1.1), {"c2bar": 1.1}, {}),
    ]
    for k in (0.7, 0.9, 1.1, 1.3):
        cases.append((f"density x {k}", density(k), {"density_factor": k}, {}))
    for i in (100, 300):
        e0, V0, g0 = full[0, i], full[1, i] + 0.005, full[2, i]
        cases.append(
            (
                f"mid-pass e0 = {e0:.3f}, V0 + 5 m/s",
                PROBLEM,
                {"e0": e0, "V0": V0, "gamma0": g0},
                {"e0": e0, "x0": (V0, g0)},
            )
        )
    rows = []
    print(
        f"exported re-planner: {res.intervals} intervals x {res.degree} Radau points, "
        f"{res.nodes} nodes, {4 * res.nodes} unknowns; {args.repeat} runs per C row"
    )
    print(
        "| case | C status | Newton its | C CPU per re-plan (ms) | Python replan_engine CPU "
        "(ms) | max node difference | J difference (relative) |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, q, cin, pin in cases:
        head, nodes = _run_c(prog, repeat=args.repeat, **cin)
        py, py_cpu = _cpu(lambda q=q, pin=pin: replan_engine(q, sol, **pin))
        tr = py.trajectory
        ref = np.vstack([tr[c] for c in COLUMNS[:-1]])
        scale = np.maximum(1.0, np.max(np.abs(ref), axis=1, keepdims=True))
        dn = float(np.max(np.abs(nodes[:7] - ref) / scale))
        dj = abs(float(head["cost"]) - py.cost) / py.cost
        c_ms = float(head["cpu_s_per_replan"]) * 1e3
        rows.append(
            {
                "case": name,
                "status": int(head["status"]),
                "nit": int(head["nit"]),
                "python_nit": py.nit,
                "c_cpu_ms": c_ms,
                "python_cpu_ms": py_cpu * 1e3,
                "node_difference": dn,
                "J_difference": dj,
            }
        )
        print(
            f"| {name} | {head['status']} | {head['nit']} | {c_ms:.2f} | {py_cpu * 1e3:.1f} "
            f"| {dn:.1e} | {dj:.1e} |"
        )
    return {"rows": rows, "nodes": res.nodes}


def bench_closed_loop(args) -> dict:
    from aeroassist.guidance import ClosedLoop, DispersionModel, design, engine_guide, fly

    des = design(PROBLEM)
    cpu = []
    original = engine_guide.replan_engine

    def timed(*a, **kw):  # the re-plan's process CPU time (wall time is the load's)
        t0 = time.process_time()
        out = original(*a, **kw)
        cpu.append(time.process_time() - t0)
        return out

    model = DispersionModel()
    out = {}
    for name in args.replanners.split(","):
        law = ClosedLoop(
            replanner=name, **({"max_iter": args.engine_max_iter} if name == "engine" else {})
        )
        fly(des, law)  # build the context (compiled functions, design plan) first
        cpu.clear()
        engine_guide.replan_engine = timed
        flights = []
        t0 = time.perf_counter()
        try:
            for i in range(args.flights):
                flights.append(fly(des, law, model.sample_index(args.seed, i)))
        finally:
            engine_guide.replan_engine = original
        wall = time.perf_counter() - t0
        ups = [u for f in flights for u in f.updates]
        ok = np.array([u.converged for u in ups])
        wt = np.array([u.time_s for u in ups])
        nit = np.array([u.nit for u in ups])
        pen = np.array([u.exit_mode == "penalty" for u in ups])
        dv = np.array([f.summary()["delta_v2_error_km_s"] for f in flights]) * 1e3
        exited = np.array([f.summary()["outcome"] == "exit" for f in flights])
        r = {
            "flights": args.flights,
            "updates": int(ok.size),
            "failed": int((~ok).sum()),
            "failed_fraction": float(1 - ok.mean()),
            "median_wall_ms": float(np.median(wt) * 1e3),
            "p90_wall_ms": float(np.percentile(wt, 90) * 1e3),
            "median_cpu_ms": float(np.median(cpu) * 1e3) if cpu else None,
            "p90_cpu_ms": float(np.percentile(cpu, 90) * 1e3) if cpu else None,
            "median_nit": float(np.median(nit)),
            "nit_percentiles": {q: float(np.percentile(nit, q)) for q in (90, 99)},
            "max_nit": int(nit.max()),
            "nit_histogram": {
                label: int(((nit >= lo) & (nit <= hi)).sum())
                for label, lo, hi in NIT_BINS
            },
            "p99_cpu_ms": float(np.percentile(cpu, 99) * 1e3) if cpu else None,
            "penalty_fraction": float(pen[ok].mean()),
            "exit_fraction": float(exited.mean()),
            "dv2_error_rms_ms": float(np.sqrt(np.nanmean(dv[exited] ** 2))),
            "dv2_error_max_abs_ms": float(np.nanmax(np.abs(dv[exited]))),
            "wall_s": wall,
        }
        out[name] = r
        cpu_txt = (
            f", CPU median {r['median_cpu_ms']:.2f} ms, p90 {r['p90_cpu_ms']:.2f}" if cpu else ""
        )
        print(
            f"replanner={name}: {args.flights} dispersed flights (seed {args.seed}), "
            f"{r['updates']} re-plans: failed {r['failed']} ({r['failed_fraction'] * 100:.2f} "
            f"%); wall median {r['median_wall_ms']:.2f} ms, p90 {r['p90_wall_ms']:.2f}"
            f"{cpu_txt}; Newton its median {r['median_nit']:.0f}; exit as a penalty in "
            f"{r['penalty_fraction'] * 100:.1f} %; exit fraction {r['exit_fraction']:.3f}; "
            f"dV2 error rms {r['dv2_error_rms_ms']:.2f} m/s, max "
            f"{r['dv2_error_max_abs_ms']:.2f} m/s; {wall:.0f} s wall"
        )
        print(
            f"  Newton iterations per re-plan: p90 {r['nit_percentiles'][90]:.0f}, p99 "
            f"{r['nit_percentiles'][99]:.0f}, max {r['max_nit']}; histogram "
            + ", ".join(f"{k}: {v}" for k, v in r["nit_histogram"].items())
            + (f"; CPU p99 {r['p99_cpu_ms']:.2f} ms" if cpu else "")
        )
    return out


def main(argv=None) -> int:
    """Run one section (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="section", required=True)
    p = sub.add_parser("export")
    p.add_argument("--repeat", type=int, default=50)
    p = sub.add_parser("closed-loop")
    p.add_argument("--flights", type=int, default=40)
    p.add_argument("--seed", type=int, default=99)
    p.add_argument("--replanners", default="engine,fast")
    p.add_argument("--engine-max-iter", type=int, default=30)
    ap.add_argument("--json", metavar="FILE", default=None)
    args = ap.parse_args(argv)
    out = {"export": bench_export, "closed-loop": bench_closed_loop}[args.section](args)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
