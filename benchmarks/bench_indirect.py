"""Benchmark of the indirect method (issue 3): the report's four cases and the bounded ones.

Not a test (it takes minutes).  Run:  python benchmarks/bench_indirect.py [--quick]

For each case ``solve(problem)`` with no other argument (automatic initial guess) is timed and the
section-5 features are printed; then single shooting, multiple shooting and collocation are run
from that solution and compared (J relative difference, max |C_L(e) difference|); finally the
trend of flight time, J and C_L with c2bar (the report says the duration grows as c2bar -> 0).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from aeroassist import TransferProblem
from aeroassist.solvers import solve, solve_collocation, solve_multiple_shooting, solve_shooting

C2S = (2.0, 1.0, 0.6, 0.0)
BOUNDS = (None, (-1.0, 1.0), (-0.5, 1.5))


def features(sol):
    tr = sol.trajectory
    g = np.degrees(tr["gamma"])
    i = int(np.argmax(g))
    return {
        "J": sol.cost,
        "t_f": sol.flight_time_s,
        "CL0": tr["C_L"][0],
        "CLf": tr["C_L"][-1],
        "gmax": g[i],
        "V_knee": tr["V"][i],
        "qmax": float(np.max(tr["qdot_w_cm2"])),
        "hmin": float(np.min(tr["altitude_km"])),
        "sat": float(np.mean(np.isclose(tr["C_L"], np.min(tr["C_L"]))
                             | np.isclose(tr["C_L"], np.max(tr["C_L"])))),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="only c2bar = 1")
    args = ap.parse_args()
    c2s = (1.0,) if args.quick else C2S
    sols = {}
    print("| bounds | c2bar | solve s | method | J | flight s | C_L(e1) | C_L(e2) | gamma max deg "
          "| V at gamma max | peak Qdot W/cm^2 | min alt km |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for b in BOUNDS:
        for c2 in c2s:
            p = TransferProblem.report_case(c2, cl_bounds=b)
            t0 = time.perf_counter()
            s = solve(p, throw=False)
            dt = time.perf_counter() - t0
            sols[(b, c2)] = s
            if not s.success:
                print(f"| {b} | {c2} | {dt:.1f} | FAILED: {s.message} |")
                continue
            f = features(s)
            print(f"| {b or 'none'} | {c2} | {dt:.1f} | {s.method} | {f['J']:.8f} | {f['t_f']:.1f} "
                  f"| {f['CL0']:.4f} | {f['CLf']:.4f} | {f['gmax']:.3f} | {f['V_knee']:.3f} "
                  f"| {f['qmax']:.2f} | {f['hmin']:.2f} |")
    print("\nCross-method agreement (from each automatic solution):")
    print("| bounds | c2bar | method | converged | nit | time s | J rel. diff vs MS | "
          "max dC_L vs MS |")
    print("|---|---|---|---|---|---|---|---|")
    for (b, c2), ref in sols.items():
        if not ref.success:
            continue
        p = ref.problem
        e = np.linspace(p.e1, p.e2, 8001)
        runs = {}
        for name, fn in (("multiple-shooting", solve_multiple_shooting),
                         ("collocation", solve_collocation), ("shooting", solve_shooting)):
            t0 = time.perf_counter()
            runs[name] = (fn(p, ref, throw=False), time.perf_counter() - t0)
        ms = runs["multiple-shooting"][0]
        for name, (s, dt) in runs.items():
            if s.success and ms.success:
                dJ = (s.cost - ms.cost) / ms.cost
                dC = float(np.max(np.abs(s.extra["costate_of_e"].control(e)
                                         - ms.extra["costate_of_e"].control(e))))
            else:
                dJ = dC = math.nan
            print(f"| {b or 'none'} | {c2} | {name} | {s.success} | {s.nit} | {dt:.2f} | {dJ:.2e} "
                  f"| {dC:.2e} |")
    if not args.quick:
        print("\nTrend with c2bar (unbounded): the report says the duration grows as c2bar -> 0.")
        for c2 in C2S:
            s = sols[(None, c2)]
            if s.success:
                f = features(s)
                print(f"  c2bar = {c2}: flight time {f['t_f']:.2f} s, J = {f['J']:.6f}, "
                      f"C_L(e1) = {f['CL0']:.4f}, C_L(e2) = {f['CLf']:.4f}, "
                      f"peak Qdot {f['qmax']:.2f} W/cm^2")
        a, b = sols[(None, C2S[0])], sols[(None, C2S[-1])]
        if a.success and b.success:
            p = a.problem
            e = np.linspace(p.e1, p.e2, 8001)
            d = np.abs(a.extra["costate_of_e"].control(e) - b.extra["costate_of_e"].control(e))
            i = int(np.argmax(d))
            print(f"  max |C_L(e), c2bar = {C2S[0]} - c2bar = {C2S[-1]}| = {d[i]:.4f} at "
                  f"e = {e[i]:.3f} km^2/s^2 (e1 = {p.e1:.3f}); J({C2S[0]}) - J({C2S[-1]}) = "
                  f"{a.cost - b.cost:.4f}")


if __name__ == "__main__":
    main()
