"""Benchmark of the guidance (issue 6): re-plan time, the 1,000-flight Monte Carlo, throughput.

Not a test (the Monte Carlo takes tens of minutes).  Run from the repository:

    python benchmarks/bench_guidance.py update [--flights 40]
    python benchmarks/bench_guidance.py montecarlo [--samples 1000] [--workers 2] [--out DIR]
    python benchmarks/bench_guidance.py stored [--samples 200]
    python benchmarks/bench_guidance.py between [--flights 50]
    python benchmarks/bench_guidance.py throughput [--flights 40]
    python benchmarks/bench_guidance.py rotating [--samples 200] [--workers 2]
                                                 [--control bank [--cl-trim 1.0]]
                                                 [--nav errors]
    python benchmarks/bench_guidance.py heating
    python benchmarks/bench_guidance.py limiter [--samples 227,822,1,890] [--intervals 1,0.5]

* ``update``: every closed-loop guidance update (a warm re-solve of the remaining optimal pass
  from the current state, :class:`~aeroassist.solvers.fast.Replanner`) of ``--flights``
  dispersed flights (the acceptance dispersions, seed 99): median / p90 / max wall time, the
  Newton iterations, and the fraction that fail to converge (and keep the last good plan).
* ``montecarlo``: ``--samples`` dispersed flights per law -- open loop, stored table, closed
  loop -- with the acceptance dispersions (seed 1), side by side.  Each law has its store in
  ``--out`` and the run resumes (``--resume`` semantics), so an interrupted benchmark continues.
* ``stored``: the stored-table law against its storage: tables of 7, 13 and 25 rows over the
  density bias 0.7-1.3, flown on ``--samples`` flights dispersed in the density bias only (the
  table's own parameter) and on the full acceptance dispersions, beside the open loop.
* ``between``: what the closed loop flies between re-plans -- the plan's C_L(e)
  (``schedule``, the default) or the control law on the plan's co-states at the measured state
  (``costate``) -- on ``--flights`` dispersed flights (seed 5).
* ``throughput``: the same ``--flights`` closed-loop flights on a local dask.distributed cluster
  of 1 and of 2 worker processes: flights per second and the scaling efficiency
  ``rate(2) / (2 rate(1))`` (the cluster start-up is excluded; the workers build their compiled
  re-planner on their first flight, which is included).
* ``rotating`` (issue 10): ``--samples`` dispersed closed-loop flights per orbit plane --
  equatorial prograde, equatorial retrograde, 51.6 deg (entering at 30 deg N, ascending) -- in
  the full rotating equations (1)-(6): exit fraction, the fraction within 20 m/s of the design's
  inertial dV2, the fraction whose peak heating rate is within 1.1 x the design's -- the
  design's pass with the Earth-relative speed in (29), ``design_peak_qdot_relative_w_cm2`` of
  montecarlo.json (and, beside it, the energy model's own inertial-speed figure) -- and within
  1.1 x the nominal full-truth flight's, the exit inclination error, the failed re-plan
  fraction, each with its 95 % Wilson interval.  ``--nav errors`` adds the navigation errors
  (the CLI's default sigmas; stores ``*-nav.sqlite``).  ``--control bank``
  flies bank-angle control (:mod:`aeroassist.guidance.bank`, trim ``--cl-trim``) instead of
  C_L; the table adds the fraction within 0.05 deg of the plane's inclination and the bank
  reversals per flight.  The 1,000-flight runs of issue 10: ``--samples 1000``.
* ``heating`` (issue 10): per orbit plane, the design's peak heating rate at the inertial and
  at the Earth-relative speed (:func:`~aeroassist.guidance.truth.design_heating`), the ratio,
  the analytic (V_rel/V)^3 at the peak, the equatorial closed form and the nominal closed-loop
  flight's peak in the full rotating truth -- for the inertial design and for the rotating one
  (``design(..., rotating=True)``; its second way: the model's peak times (V_rel/V)^2).
  ``rotating --heating-limit 1.1`` flies the closed loop's heat-rate limiter.
* ``limiter`` (issue 10, session 5): the heat-rate limiter (``heating_limit=1.1``) on single
  Monte Carlo samples (seed 7, navigation errors, equatorial prograde, full truth) fed by the
  estimator's fit (``heating_estimate="fit"``, refreshed at the 5 s updates) and by the latest
  measured drag handed over every ``--intervals`` seconds: peak / the design's as the vehicle
  sees it, dV2 error, failed re-plans and the CPU time of each flight.

Wall-clock figures depend on the machine and on what else runs on it; benchmarks/README.md says
what machine the recorded figures come from.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

from aeroassist import Orbits, TransferProblem
from aeroassist.guidance import (
    ClosedLoop,
    DispersionModel,
    OpenLoop,
    StoredTrajectories,
    design,
    fly,
)
from aeroassist.guidance.bank import BankControl
from aeroassist.guidance.design import DEFAULT_TABLE_BIASES
from aeroassist.guidance.monte_carlo import (
    MonteCarloSpec,
    fly_sample,
    heating_reference,
    run_montecarlo,
    wilson_interval,
)
from aeroassist.guidance.navigation import NavigationModel
from aeroassist.guidance.store import SampleStore
from aeroassist.guidance.truth import TruthSettings, design_heating

PROBLEM = TransferProblem.report_case(1.0)  # the report's unbounded case, c2bar = 1


def _design():
    return design(PROBLEM, table_biases=DEFAULT_TABLE_BIASES)


def bench_update(args) -> dict:
    des = _design()
    law = ClosedLoop()
    model = DispersionModel()
    fly(des, law, model.sample_index(99, 0))  # build and load the compiled re-planner first
    records = []
    t0 = time.perf_counter()
    for i in range(args.flights):
        f = fly(des, law, model.sample_index(99, i))
        records.extend(f.updates)
    wall = time.perf_counter() - t0
    times = np.array([u.time_s for u in records])
    ok = np.array([u.converged for u in records])
    nit = np.array([u.nit for u in records])
    penalty = np.array([u.exit_mode == "penalty" for u in records])
    out = {
        "flights": args.flights,
        "updates": int(times.size),
        "median_ms": float(np.median(times) * 1e3),
        "p90_ms": float(np.percentile(times, 90) * 1e3),
        "p99_ms": float(np.percentile(times, 99) * 1e3),
        "max_ms": float(np.max(times) * 1e3),
        "median_converged_ms": float(np.median(times[ok]) * 1e3),
        "failed_fraction": float(1.0 - ok.mean()),
        "median_iterations": float(np.median(nit)),
        "mean_iterations": float(np.mean(nit)),
        "penalty_fraction_of_converged": float(penalty[ok].mean()),
        "wall_s": wall,
    }
    print(f"closed-loop updates of {args.flights} dispersed flights: {out['updates']} updates")
    print(f"  wall time per update: median {out['median_ms']:.2f} ms, p90 {out['p90_ms']:.2f}, "
          f"p99 {out['p99_ms']:.1f}, max {out['max_ms']:.1f} ms")
    print(f"  failed to converge: {out['failed_fraction'] * 100:.2f} % (last good plan kept)")
    print(f"  Newton iterations: median {out['median_iterations']:.0f}, mean "
          f"{out['mean_iterations']:.2f}; exit as a penalty in "
          f"{out['penalty_fraction_of_converged'] * 100:.1f} % of the converged re-plans")
    return out


LAWS = {"open-loop": OpenLoop(), "stored": StoredTrajectories(), "closed-loop": ClosedLoop()}
ROWS = (("exit_fraction", None, ""), ("skip_fraction", None, ""),
        ("impact_fraction", None, ""), ("dv2_within_20ms_fraction", None, ""),
        ("qdot_under_100_fraction", None, ""))
STATS = (("exit_V_error", 1e3, "m/s"), ("exit_gamma_error", 1e3, "mrad"),
         ("delta_v2_km_s", 1e3, "m/s"), ("delta_v2_error_km_s", 1e3, "m/s"),
         ("peak_qdot_w_cm2", 1.0, "W/cm^2"), ("peak_load_g", 1.0, "g"))


def _fmt(x, scale=1.0, f=".4g"):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else \
        f"{x * scale:{f}}"


def bench_montecarlo(args) -> dict:
    des = _design()
    out_dir = Path(args.out)
    results = {}
    for name in args.laws.split(","):
        law = LAWS[name]
        spec = MonteCarloSpec(des, law, DispersionModel(), seed=args.seed)
        t0 = time.perf_counter()

        def progress(p, name=name):
            if p.done % max(args.samples // 20, 1) == 0 or p.done == p.total:
                print(f"  {name}: {p.done}/{p.total}  {p.rate:.2f}/s", file=sys.stderr,
                      flush=True)

        s = run_montecarlo(spec, args.samples, out_dir / f"{name}.sqlite", workers=args.workers,
                           resume=True, progress=progress)
        s["benchmark_wall_s"] = time.perf_counter() - t0
        results[name] = s
    names = list(results)
    print(f"\n{args.samples} dispersed flights per law (seed {args.seed}; density bias "
          "+-30 %, scale height +-10 %, profile 10 % rms at 10-60 km, C_D0 and K +-10 %, "
          "entry gamma +-0.1 deg; planar truth)")
    print("| | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for key, _, _ in ROWS:
        print(f"| {key} | " + " | ".join(_fmt(results[n][key], 1.0, ".4f") for n in names)
              + " |")
    for key, scale, unit in STATS:
        for m in ("mean", "std", "p99"):
            print(f"| {key} {m} ({unit}) | "
                  + " | ".join(_fmt(results[n][key][m], scale) for n in names) + " |")
    for n in names:
        g = results[n]["guidance_updates"]
        if n == "closed-loop" and g["count"]:
            print(f"closed-loop updates: {g['count']}, failed {g['failed']} "
                  f"({g['failed_fraction'] * 100:.2f} %), median {g['median_time_s'] * 1e3:.2f} "
                  f"ms")
        if "storage_bytes" in results[n]:
            print(f"stored table: {results[n]['storage_bytes']} bytes")
    return results


def bench_stored(args) -> dict:
    bias_only = DispersionModel(scale_height_error=0.0, profile_rms=0.0, cd0=0.0, k=0.0,
                                entry_gamma_deg=0.0)
    out = {}
    cases = [("open-loop", None, OpenLoop())]
    for rows in (7, 13, 25):
        biases = tuple(float(b) for b in np.round(np.linspace(0.7, 1.3, rows), 4))
        cases.append((f"stored {rows} rows", biases, StoredTrajectories(biases=biases)))
    print(f"{args.samples} flights per column (seed {args.seed})")
    print("| law | table bytes | dispersions | exit | skip | impact | within 20 m/s | "
          "|dV2 err| p50 (m/s) | |dV2 err| p99 (m/s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, biases, law in cases:
        des = design(PROBLEM, table_biases=biases)
        for dname, model in (("bias only", bias_only), ("all", DispersionModel())):
            spec = MonteCarloSpec(des, law, model, seed=args.seed)
            path = Path(args.out) / f"stored-{label.replace(' ', '-')}-{dname.replace(' ', '-')}"
            s = run_montecarlo(spec, args.samples, f"{path}.sqlite", workers=args.workers,
                               resume=True)
            st = s["delta_v2_error_km_s"]
            with SampleStore(f"{path}.sqlite", spec.definition(), resume=True) as store:
                e = np.array([r["delta_v2_error_km_s"] for r in store.rows()
                              if r["idx"] < args.samples])
            e = np.abs(e[np.isfinite(e)]) * 1e3
            size = des.table.storage_bytes if biases else 0
            p50 = f"{np.median(e):.3g}" if e.size else "—"
            print(f"| {label} | {size} | {dname} | {s['exit_fraction']:.3f} | "
                  f"{s['skip_fraction']:.3f} | {s['impact_fraction']:.3f} | "
                  f"{s['dv2_within_20ms_fraction']:.3f} | {p50} | "
                  f"{_fmt(st['p99_abs'], 1e3)} |", flush=True)
            out[f"{label} / {dname}"] = s
    return out


def bench_between(args) -> dict:
    des = _design()
    model = DispersionModel()
    out = {}
    print(f"{args.flights} dispersed closed-loop flights (seed 5) per mode")
    print("| between updates | exit | |dV2 err| rms (m/s) | max (m/s) | failed re-plans | "
          "wall s/flight |")
    print("|---|---|---|---|---|---|")
    for between in ("schedule", "costate"):
        law = ClosedLoop(between=between)
        t0 = time.perf_counter()
        res = [fly(des, law, model.sample_index(5, i)) for i in range(args.flights)]
        wall = (time.perf_counter() - t0) / args.flights
        e = np.array([r.delta_v2_error_km_s for r in res]) * 1e3
        fin = e[np.isfinite(e)]
        failed = sum(r.failed_updates for r in res) / max(sum(r.update_count for r in res), 1)
        exits = sum(r.outcome == "exit" for r in res) / len(res)
        rms = float(np.sqrt(np.mean(fin**2))) if fin.size else math.nan
        mx = float(np.max(np.abs(fin))) if fin.size else math.nan
        print(f"| {between} | {exits:.3f} | {rms:.3f} | {mx:.3f} | {failed * 100:.2f} % | "
              f"{wall:.2f} |", flush=True)
        out[between] = {"exit_fraction": exits, "rms_m_s": rms, "max_m_s": mx,
                        "failed_fraction": failed, "wall_s_per_flight": wall}
    return out


def bench_throughput(args) -> dict:
    from dask.distributed import Client, LocalCluster

    des = _design()
    spec = MonteCarloSpec(des, ClosedLoop(), DispersionModel(), seed=7)
    rates = {}
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            spec_f = client.scatter(spec, broadcast=True)
            t0 = time.perf_counter()
            futures = [client.submit(fly_sample, spec_f, i, pure=False)
                       for i in range(args.flights)]
            client.gather(futures)
            wall = time.perf_counter() - t0
        rates[workers] = args.flights / wall
        print(f"{workers} worker(s): {args.flights} closed-loop flights in {wall:.1f} s = "
              f"{rates[workers]:.3f} flights/s")
    eff = rates[2] / (2.0 * rates[1])
    print(f"scaling efficiency rate(2) / (2 rate(1)) = {eff:.2f} "
          f"(os.cpu_count() = {os.cpu_count()})")
    return {"flights": args.flights, "flights_per_s": rates, "scaling_efficiency": eff}


#: The orbit planes of issue 10: (label, inclination deg, entry latitude deg).
PLANES = (("equatorial prograde", 0.0, 0.0), ("equatorial retrograde", 180.0, 0.0),
          ("51.6 deg, 30 deg N ascending", 51.6, 30.0))


def bench_rotating(args) -> dict:
    out_dir = Path(args.out)
    law = ClosedLoop(heating_limit=args.heating_limit)
    control = BankControl(C_L_trim=args.cl_trim) if args.control == "bank" else None
    settings = TruthSettings(model="full", control=control)
    # --nav errors: the CLI's default sigmas (guidance/navigation.py)
    dispersions = DispersionModel(nav=NavigationModel() if args.nav == "errors" else None)
    results = {}
    print(f"closed loop, full rotating truth, {args.control} control, acceptance dispersions, "
          f"navigation {args.nav}, seed {args.seed}")
    print("| orbit | flights | exit | within 20 m/s of dV2 | peak qdot <= 1.1 design (as "
          "flown: Earth-relative V) | <= 1.1 design (inertial V, before) | "
          "peak qdot <= 1.1 nominal flight | inclination within 0.05 deg | reversals mean "
          "(max) | failed re-plans | nominal inclination change (deg) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for label, inc, lat in PLANES:
        p = PROBLEM.replace(orbits=Orbits(inclination_rad=math.radians(inc),
                                          entry_latitude_rad=math.radians(lat)))
        # lift control: the rotating design (the CLI's with --model full)
        des = design(p, rotating=True) if control is None else design(control.plan_problem(p))
        nominal = fly(des, law, settings=settings)
        spec = MonteCarloSpec(des, law, dispersions, seed=args.seed, settings=settings)
        t0 = time.perf_counter()
        tag = ("" if control is None else f"-bank{args.cl_trim:g}") + (
            "-nav" if args.nav == "errors" else "") + (
            "" if args.heating_limit is None else f"-qlim{args.heating_limit:g}")
        path = out_dir / f"rotating-{inc:g}-{lat:g}{tag}.sqlite"
        s = run_montecarlo(spec, args.samples, path, workers=args.workers, resume=True)
        with SampleStore(path, spec.definition(), resume=True) as store:
            rows = [r for r in store.rows() if r["idx"] < args.samples]
        n = len(rows)
        ref = heating_reference(spec)  # the design's peak as the vehicle sees it
        q_design, q_inertial = ref[ref["qdot_reference"]], ref["design_peak_qdot_inertial_w_cm2"]

        def frac(ok, n=n):
            k = int(sum(ok))
            return {"fraction": k / n, "ci95": list(wilson_interval(k, n))}

        r = {"samples": n, "nominal_flight": nominal.summary(),
             **ref,
             "exit": frac(r_["outcome"] == "exit" for r_ in rows),
             "dv2_within_20ms": {"fraction": s["dv2_within_20ms_fraction"],
                                 "ci95": s["dv2_within_20ms_fraction_ci95"]},
             "peak_qdot_within_1.1_design": {"fraction": s["qdot_within_110pct_fraction"],
                                             "ci95": s["qdot_within_110pct_fraction_ci95"]},
             "peak_qdot_within_1.1_design_inertial": frac(
                 r_["peak_qdot_w_cm2"] <= 1.1 * q_inertial for r_ in rows),
             "peak_qdot_within_1.1_nominal_flight": frac(
                 r_["peak_qdot_w_cm2"] <= 1.1 * nominal.peak_qdot_w_cm2 for r_ in rows),
             "inclination_within_0.05deg": {
                 "fraction": s["inclination_within_005deg_fraction"],
                 "ci95": s["inclination_within_005deg_fraction_ci95"]},
             "exit_inclination_error_deg": s["exit_inclination_error_deg"],
             "reversals": s["reversals"],
             "delta_v2_error_km_s": s["delta_v2_error_km_s"],
             "guidance_updates": s["guidance_updates"],
             "wall_s": time.perf_counter() - t0}
        # the statistics' fraction is the count against the reference (a check of both)
        assert r["peak_qdot_within_1.1_design"]["fraction"] == frac(
            r_["peak_qdot_w_cm2"] <= 1.1 * q_design for r_ in rows)["fraction"]
        results[label] = r
        g = s["guidance_updates"]
        print(f"| {label} | {n} | {r['exit']['fraction']:.4f} {_ci(r['exit'])} | "
              f"{r['dv2_within_20ms']['fraction']:.4f} {_ci(r['dv2_within_20ms'])} | "
              f"{r['peak_qdot_within_1.1_design']['fraction']:.4f} "
              f"{_ci(r['peak_qdot_within_1.1_design'])} | "
              f"{r['peak_qdot_within_1.1_design_inertial']['fraction']:.4f} "
              f"{_ci(r['peak_qdot_within_1.1_design_inertial'])} | "
              f"{r['peak_qdot_within_1.1_nominal_flight']['fraction']:.4f} "
              f"{_ci(r['peak_qdot_within_1.1_nominal_flight'])} | "
              f"{r['inclination_within_0.05deg']['fraction']:.4f} "
              f"{_ci(r['inclination_within_0.05deg'])} | "
              f"{s['reversals']['mean'] or 0:.2f} ({s['reversals']['max'] or 0:.0f}) | "
              f"{g['failed_fraction'] * 100:.2f} % {_ci({'ci95': g['failed_fraction_ci95']}, 100)}"
              f" | {nominal.exit_inclination_deg - inc:+.3f} |", flush=True)
    return results


def bench_heating(args) -> dict:
    """The design's heating as the vehicle sees it (issue 10): per orbit plane, (29) on the
    design's pass with the Earth-relative speed (truth.design_heating), checked against the
    analytic (V_rel/V)^3 at the peak, against the equatorial closed form and against the
    nominal closed-loop flight in the full rotating truth."""
    out = {}
    print("| orbit | design | (V_rel/V)^2 at the peak, f | model's peak (W/cm^2) | "
          "relative peak (frames.py) | model's peak x f | equatorial closed form | "
          "nominal full-truth flight | flight / relative |")
    print("|---|---|---|---|---|---|---|---|---|")
    w = PROBLEM.earth.rotation_rad_s
    for label, inc, lat in PLANES:
        p = PROBLEM.replace(orbits=Orbits(inclination_rad=math.radians(inc),
                                          entry_latitude_rad=math.radians(lat)))
        for rot in (False, True):
            out[f"{label}{' rotating' if rot else ''}"] = _heating_row(label, p, w, lat, inc,
                                                                       rot)
    return out


def _heating_row(label, p, w, lat, inc, rotating) -> dict:
    """One row of ``bench_heating``: the inertial design or the rotating one."""
    d = design(p, rotating=rotating)
    h = design_heating(d)
    i = int(np.argmax(h.qdot_relative))
    f2 = float((h.V_relative[i] / h.V[i]) ** 2)
    closed = "—"
    if lat == 0.0 and inc in (0.0, 180.0):
        # the equator, east (prograde) or west: the flow relative to the atmosphere is
        # slower / faster by omega r in the horizontal, independent of frames.py
        r = PROBLEM.earth.mu_km3_s2 / (d.e + 0.5 * d.V ** 2)
        sign = -1.0 if inc == 0.0 else 1.0
        Vr = np.hypot(d.V * np.cos(d.gamma) + sign * w * r, d.V * np.sin(d.gamma))
        q = h.qdot_inertial * (Vr / d.V) ** 3  # (29): qdot ~ sqrt(rho) V^3
        closed = f"{q.max():.3f}"
    f = fly(d, ClosedLoop(), settings=TruthSettings(model="full"))
    # the second way: the model's own peak times f (drag matched, qdot_true = qdot_model f;
    # for the inertial design f is not in its model: (V_rel/V)^3 instead)
    two = h.peak_inertial_w_cm2 * (f2 if rotating else f2 ** 1.5)
    print(f"| {label} | {'rotating' if rotating else 'inertial'} | {f2:.4f} | "
          f"{h.peak_inertial_w_cm2:.3f} | {h.peak_relative_w_cm2:.3f} | {two:.3f} | "
          f"{closed} | {f.peak_qdot_w_cm2:.3f} ({f.outcome}) | "
          f"{f.peak_qdot_w_cm2 / h.peak_relative_w_cm2:.4f} |", flush=True)
    return {**h.as_dict(), "rotating": rotating, "factor": f2, "second_way_w_cm2": two,
            "equatorial_closed_form_w_cm2": closed,
            "nominal_flight_peak_w_cm2": f.peak_qdot_w_cm2,
            "nominal_flight_outcome": f.outcome}


def bench_limiter(args) -> dict:
    """The heat-rate limiter fed by the fit or by the measured drag, on single samples."""
    d = design(PROBLEM, rotating=True)
    ref = design_heating(d).peak_relative_w_cm2
    model = DispersionModel(nav=NavigationModel())
    laws = [("fit", ClosedLoop(heating_limit=1.1, heating_estimate="fit"))]
    laws += [(f"measured {dt:g} s", ClosedLoop(heating_limit=1.1,
                                               heating_measure_interval_s=dt))
             for dt in (float(x) for x in args.intervals.split(","))]
    print("| sample | limiter | peak / design | dV2 error (m/s) | failed re-plans | CPU (s) |")
    print("|---|---|---|---|---|---|")
    out = {}
    for i in (int(x) for x in args.samples.split(",")):
        disp = model.sample_index(7, i)
        for name, law in laws:
            started = time.process_time()
            f = fly(d, law, disp, settings=TruthSettings(model="full"))
            cpu = time.process_time() - started
            out[f"{i} {name}"] = {"peak_ratio": f.peak_qdot_w_cm2 / ref, "outcome": f.outcome,
                                  "dv2_error_m_s": 1e3 * f.delta_v2_error_km_s,
                                  "failed_updates": f.failed_updates, "cpu_s": cpu}
            print(f"| {i} | {name} | {f.peak_qdot_w_cm2 / ref:.4f} ({f.outcome}) | "
                  f"{1e3 * f.delta_v2_error_km_s:+.2f} | {f.failed_updates} of "
                  f"{f.update_count} | {cpu:.2f} |", flush=True)
    return out


def _ci(d, scale=1.0):
    lo, hi = d["ci95"]
    return f"[{lo * scale:.4f}, {hi * scale:.4f}]"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    u = sub.add_parser("update", help="closed-loop update time and failure fraction")
    u.add_argument("--flights", type=int, default=40)
    m = sub.add_parser("montecarlo", help="the 1,000-flight Monte Carlo of every law")
    m.add_argument("--samples", type=int, default=1000)
    m.add_argument("--workers", type=int, default=2)
    m.add_argument("--seed", type=int, default=1)
    m.add_argument("--laws", default="open-loop,stored,closed-loop")
    m.add_argument("--out", default="bench-guidance")
    st = sub.add_parser("stored", help="the stored table against its storage")
    st.add_argument("--samples", type=int, default=200)
    st.add_argument("--workers", type=int, default=2)
    st.add_argument("--seed", type=int, default=1)
    st.add_argument("--out", default="bench-guidance")
    b = sub.add_parser("between", help="schedule or co-state feedback between re-plans")
    b.add_argument("--flights", type=int, default=50)
    t = sub.add_parser("throughput", help="flights per second on 1 and 2 workers")
    t.add_argument("--flights", type=int, default=40)
    ro = sub.add_parser("rotating", help="closed loop in the full rotating truth, per orbit")
    ro.add_argument("--samples", type=int, default=200)
    ro.add_argument("--workers", type=int, default=2)
    ro.add_argument("--seed", type=int, default=1)
    ro.add_argument("--out", default="bench-guidance")
    ro.add_argument("--control", choices=("lift", "bank"), default="lift")
    ro.add_argument("--cl-trim", type=float, default=1.0)
    ro.add_argument("--nav", choices=("perfect", "errors"), default="perfect",
                    help="navigation errors (errors: the CLI's default sigmas)")
    ro.add_argument("--heating-limit", type=float, default=None,
                    help="the closed loop's heat-rate limiter (ClosedLoop(heating_limit=...))")
    he = sub.add_parser("heating", help="the design's peak heating in the Earth-relative flow")
    li = sub.add_parser("limiter", help="the heat-rate limiter: fit-fed or measured drag")
    li.add_argument("--samples", default="227,822,1,890",
                    help="Monte Carlo sample indices of seed 7 (comma-separated)")
    li.add_argument("--intervals", default="1,0.5",
                    help="measurement hand-over intervals of the measured-drag limiter, s")
    for p in (u, m, st, b, t, ro, he, li):
        p.add_argument("--json", metavar="FILE", default=None, help="also write the figures")
    args = ap.parse_args(argv)
    result = {"update": bench_update, "montecarlo": bench_montecarlo, "stored": bench_stored,
              "between": bench_between, "throughput": bench_throughput,
              "rotating": bench_rotating, "heating": bench_heating,
              "limiter": bench_limiter}[args.what](args)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
