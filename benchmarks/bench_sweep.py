"""Continuation sweep over the scale height and C_D0 at c2bar = 1 (issue 3), with its map.

Not a test (the fine grid takes tens of minutes).  Run:

    python benchmarks/bench_sweep.py                 # fine grid: beta 5..10 by 0.5 x 3 C_D0
    python benchmarks/bench_sweep.py --coarse        # the test's grid
    python benchmarks/bench_sweep.py --beta 5 10 6 --cd0 0.03 0.08 3   # any grid (start stop count)

The atmosphere is the report's eq. (24), rho = rho0 exp(-h / beta), with rho0 = 7.769e10 kg/km^3
kept and beta changed (as in the report's section 5, where its shooting failed for small
changes): the density at 100 km then changes by a factor exp(100/7.5 - 100/beta) -- 1.3e-3 at
beta = 5 and 28 at beta = 10 -- so the corners are very different passes.  Each point is
continued from its nearest solved neighbour (:func:`aeroassist.solvers.sweep.sweep`); where every
continuation fails the direct method is run cold, and the indirect method from its pass.  Printed:
the map of total iterations (Newton + collocation, failed steps included), the map of how each
point was solved, J, and the failures with the direct method's diagnosis.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

from aeroassist import TransferProblem
from aeroassist.models.atmosphere import ExponentialAtmosphere
from aeroassist.solvers import solve
from aeroassist.solvers.sweep import sweep

RHO0 = 7.769e10


def make_problem(beta: float, cd0: float) -> TransferProblem:
    p = TransferProblem.report_case(1.0)
    return p.replace(atmosphere=ExponentialAtmosphere(RHO0, beta, p.atmosphere.top_altitude_km),
                     vehicle=dataclasses.replace(p.vehicle, C_D0=cd0))


def table(res, values, fmt) -> str:
    head = "| beta km \\ C_D0 | " + " | ".join(f"{y:.3f}" for y in res.ys) + " |"
    rule = "|---" * (len(res.ys) + 1) + "|"
    rows = [f"| {x:.2f} | " + " | ".join(fmt(values[i][j]) for j in range(len(res.ys))) + " |"
            for i, x in enumerate(res.xs)]
    return "\n".join([head, rule, *rows])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--coarse", action="store_true", help="the test's grid (3 x 2)")
    ap.add_argument("--beta", nargs=3, type=float, metavar=("START", "STOP", "COUNT"))
    ap.add_argument("--cd0", nargs=3, type=float, metavar=("START", "STOP", "COUNT"))
    ap.add_argument("--no-direct", action="store_true", help="no direct-method fallback")
    args = ap.parse_args()
    if args.coarse:
        betas, cd0s = np.array([5.0, 7.5, 10.0]), np.array([0.03, 0.08])
    else:
        betas = np.linspace(*args.beta[:2], int(args.beta[2])) if args.beta else \
            np.linspace(5.0, 10.0, 11)
        cd0s = np.linspace(*args.cd0[:2], int(args.cd0[2])) if args.cd0 else \
            np.linspace(0.03, 0.08, 3)
    print(f"load average {os.getloadavg()}; grid {len(betas)} x {len(cd0s)}", flush=True)
    t0 = time.perf_counter()
    base = solve(TransferProblem.report_case(1.0))
    print(f"base (beta 7.5, C_D0 0.05): J = {base.cost:.8f} in {time.perf_counter() - t0:.1f} s",
          flush=True)

    def progress(pt):
        print(f"  beta {pt.x:5.2f} C_D0 {pt.y:.3f}: {pt.source:14s} J {pt.cost:12.8f} "
              f"it {pt.iterations:5d} steps {pt.steps:3d} {pt.time_s:6.1f} s  "
              f"{'; '.join(pt.attempts)}", flush=True)

    res = sweep(base, make_problem, betas, cd0s, base_xy=(7.5, 0.05),
                direct_fallback=not args.no_direct, progress=progress)
    print(f"\nsweep: {res.time_s:.0f} s, load average {os.getloadavg()}\n")
    pts = res.points
    print("Total iterations (Newton and collocation, failed steps included):\n")
    print(table(res, [[p.iterations for p in r] for r in pts], lambda v: f"{v}"))
    print("\nHow each point was solved (c: continuation, d: indirect from the direct pass, "
          "X: no solution found):\n")
    code = {"continuation": "c", "base": "c", "direct-seeded": "d", "failed": "X"}
    print(table(res, [[code[p.source] for p in r] for r in pts], lambda v: v))
    print("\nJ:\n")
    print(table(res, [[p.cost for p in r] for r in pts], lambda v: f"{v:.5f}"))
    print("\nSeconds per point:\n")
    print(table(res, [[p.time_s for p in r] for r in pts], lambda v: f"{v:.0f}"))
    fails = res.failures()
    print(f"\n{len(fails)} point(s) without a solution:")
    for p in fails:
        print(f"- beta {p.x:.2f}, C_D0 {p.y:.3f}: indirect: {p.message}; direct: "
              f"{p.direct_status}: {p.direct_message}")
    sys.exit(0)


if __name__ == "__main__":
    main()
