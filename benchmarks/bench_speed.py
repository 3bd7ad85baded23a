"""Speed and accuracy of the compiled engine (issue 11), in one process.

Not a test.  Run from the repository:

    python benchmarks/bench_speed.py [--repeats 30] [--cold-repeats 3] [--profile ROW]

Rows (report case c2bar = 1, and C_L in [-1, 1]):

* ``cold solve(p)``: the cold path of ``solve`` -- the quick guess (one coarse co-state scan;
  with C_L bounds a coarse direct solve), the engine, and the verification (the compiled
  time-domain re-flight, the dH/de and minimum-principle checks); the first cold solve of the
  process (which builds the symbolic models) is printed on its own line;
* ``engine from the automatic guess``: the engine alone, verified and unverified (the guess
  computed once beforehand: this is what the engine itself costs on a cold start);
* warm ``solve(neighbour, method="engine", guess=solution, verify=False)`` for c2bar 1 -> 1.1,
  entry gamma +-0.05 deg, density x0.7, x1.1, x1.3 (``PerturbedAtmosphere(density_bias=k)``,
  a run-time input of the compiled function), and C_L in [-1, 1] with c2bar 1 -> 1.1;
  one verified warm solve per neighbour is timed too (the "verified" column).

Columns: median and p99 wall time over the repeats, ("nit") the Newton factorisations and
("passes") the mesh passes of the last solve, the ratio of the median to a cold
``solve_direct(p)`` (IPOPT on the project's direct transcription, Radau degree 5, adaptive mesh,
unverified; run once per base case), and J's relative error against a reference converged to a
1e-12 Newton residual on a finer mesh of degree 6 (``Engine(degree=6, tol=1e-12,
mesh_tol=1e-9)``), itself checked against multiple shooting (CVODES rtol = atol = 1e-12,
tol 1e-12; the "MS ref" column: its relative difference to the engine reference).
Wall times depend on the machine's load (printed); the "CPU ms" column is the process CPU time
(median, and its 99th percentile), which a shared machine's load inflates much less.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import math
import os
import pstats
import time

import numpy as np

from aeroassist import TransferProblem
from aeroassist.models.atmosphere import PerturbedAtmosphere
from aeroassist.solvers import Engine, automatic_guess, solve, solve_engine, solve_multiple_shooting
from aeroassist.solvers import engine as E
from aeroassist.solvers.direct import solve_direct

REFERENCE = Engine(degree=6, tol=1e-12, mesh_tol=1e-9, max_intervals=2000)


def _timed(fn, n):
    """Run ``fn`` n times: its last result, wall times and process CPU times (s)."""
    out, ts, cpu = None, [], []
    for _ in range(n):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        ts.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return out, np.array(ts), np.array(cpu)


def _reference(problem, guess):
    ref = solve_engine(problem, guess, opts=REFERENCE, verify=False)
    ms = solve_multiple_shooting(problem, guess, tol=1e-12, verify=False, throw=False)
    return ref.cost, (ms.cost - ref.cost) / ref.cost if ms.success else math.nan


def _row(label, times, direct_s, sol, J_ref, ms_rel, verified_s=math.nan):
    ts, cpu = times
    rel = (sol.cost - J_ref) / J_ref
    ms = f"{ms_rel:+.1e}" if math.isfinite(ms_rel) else "MS failed"
    p99 = float(np.percentile(ts, 99))
    print(
        f"| {label} | {np.median(ts) * 1e3:.1f} | {p99 * 1e3:.1f} | {np.median(cpu) * 1e3:.1f} | "
        f"{np.percentile(cpu, 99) * 1e3:.1f} | "
        f"{np.median(ts) / direct_s:.4f} | {rel:+.1e} | {ms:} | {sol.nit} | "
        f"{sol.extra.get('mesh_passes', '')} | {sol.extra.get('intervals', '')} | "
        f"{sol.status.name} | "
        + (f"{verified_s * 1e3:.0f} |" if math.isfinite(verified_s) else "|"),
        flush=True,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--cold-repeats", type=int, default=3)
    ap.add_argument(
        "--profile",
        default=None,
        help="profile the warm row with this label ('cold': the cold solves)",
    )
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()}")
    base = TransferProblem.report_case(1.0)
    bounded = TransferProblem.report_case(1.0, cl_bounds=(-1.0, 1.0))
    t = time.perf_counter()
    E.point_function(base)
    E.point_function(bounded)
    print(
        f"point functions built/loaded in {time.perf_counter() - t:.2f} s "
        f"(code generations: {E.CODE_GENERATIONS})"
    )
    header = (
        "| row | median ms | p99 ms | CPU ms | CPU p99 ms | / IPOPT cold | J rel err | MS ref "
        "| nit | passes | intervals | status | verified ms |"
    )
    rows = []
    for name, p in (("report case", base), ("C_L in [-1, 1]", bounded)):
        d, ts_d, _ = _timed(lambda p=p: solve_direct(p, throw=False), 1)
        direct_s = float(ts_d[0])
        print(f"{name}: cold solve_direct {direct_s:.2f} s, J {d.cost:.10f}, {d.status.name}")
        first, ts_1, cpu_1 = _timed(lambda p=p: solve(p), 1)
        print(
            f"{name}: first cold solve(p) in the process {ts_1[0] * 1e3:.0f} ms wall, "
            f"{cpu_1[0] * 1e3:.0f} ms CPU, J {first.cost:.12f}, guess "
            f"{first.extra.get('automatic_guess')}"
        )
        guess = automatic_guess(p)
        J_ref, ms_rel = _reference(p, guess)
        cold, *ts_c = _timed(lambda p=p: solve(p), args.cold_repeats)
        if args.profile == "cold":
            cProfile.runctx(
                "solve(p)", globals(), {"solve": solve, "p": p}, "/tmp/bench_speed.prof"
            )
            pstats.Stats("/tmp/bench_speed.prof").sort_stats("cumtime").print_stats(20)
        rows.append(
            (
                f"cold solve(p), {name}, verified",
                ts_c,
                direct_s,
                cold,
                J_ref,
                ms_rel,
            )
        )
        sv, *ts_v = _timed(lambda p=p, g=guess: solve_engine(p, g), args.cold_repeats)
        rows.append(
            (
                f"engine from the automatic guess, {name}, verified",
                ts_v,
                direct_s,
                sv,
                J_ref,
                ms_rel,
            )
        )
        su, *ts_u = _timed(lambda p=p, g=guess: solve_engine(p, g, verify=False), args.repeats)
        rows.append(
            (
                f"engine from the automatic guess, {name}, unverified",
                ts_u,
                direct_s,
                su,
                J_ref,
                ms_rel,
            )
        )
        ent = p.entry
        if p is base:
            nbrs = {
                "c2bar 1 -> 1.1": TransferProblem.report_case(1.1),
                "entry gamma +0.05 deg": p.replace(
                    entry=dataclasses.replace(ent, gamma_rad=ent.gamma_rad + math.radians(0.05))
                ),
                "entry gamma -0.05 deg": p.replace(
                    entry=dataclasses.replace(ent, gamma_rad=ent.gamma_rad - math.radians(0.05))
                ),
            }
            for k in (0.7, 1.1, 1.3):
                nbrs[f"density x{k}"] = p.replace(
                    atmosphere=PerturbedAtmosphere(p.atmosphere, density_bias=k)
                )
        else:
            nbrs = {
                "C_L in [-1, 1], c2bar 1 -> 1.1": TransferProblem.report_case(
                    1.1, cl_bounds=(-1.0, 1.0)
                )
            }
        for label, q in nbrs.items():
            J_q, ms_q = _reference(q, su)
            gen = E.CODE_GENERATIONS
            w, *ts_w = _timed(
                lambda q=q, g=su: solve(q, method="engine", guess=g, verify=False), args.repeats
            )
            assert E.CODE_GENERATIONS == gen, "a warm solve generated code"
            _, ts_wv, _ = _timed(lambda q=q, g=su: solve(q, method="engine", guess=g), 1)
            rows.append((f"warm {label}", ts_w, direct_s, w, J_q, ms_q, float(ts_wv[0])))
            if args.profile and args.profile in label:
                cProfile.runctx(
                    "for _ in range(20): solve(q, method='engine', guess=su, verify=False)",
                    globals(),
                    {"solve": solve, "q": q, "su": su},
                    "/tmp/bench_speed.prof",
                )
                pstats.Stats("/tmp/bench_speed.prof").sort_stats("tottime").print_stats(12)
    print()
    print(header)
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        _row(*r)
    print(f"\nload average at end: {os.getloadavg()}; code generations: {E.CODE_GENERATIONS}")


if __name__ == "__main__":
    main()
