"""Tight C_L boxes: where the direct method's optimum is a relaxed (chattering) control.

    python benchmarks/bench_bounds.py [--boxes 0.36 0.7 0.9 1.0 free]

For each box C_L in [-b, b] (``free``: the report's case without bounds) the direct method's
status, J, the relaxation gap of its hodograph phase (0 on the drag polar; ``extra
["relaxation_gap"]``), the e span of a relaxed optimum, the exit-speed miss of the NLP's lift
flown in the time domain, and the wall time.  A gap above 1e-3 with the lift-form polish
rejected and the flown lift missing the exit is RELAXED_CONTROL (solvers/direct.py).  Figures in
benchmarks/README.md ("Tight C_L boxes").
"""

from __future__ import annotations

import argparse
import time

from aeroassist import TransferProblem
from aeroassist.solvers.direct import solve_direct


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--boxes",
        nargs="+",
        default=["free", "1.0", "0.9", "0.7", "0.36"],
        help="half-widths b of C_L in [-b, b], or 'free'",
    )
    args = ap.parse_args(argv)
    print(
        "| C_L box | direct status | J | relaxation gap | relaxed e span | exit V miss km/s "
        "| wall s |"
    )
    print("|---|---|---|---|---|---|---|")
    for box in args.boxes:
        b = None if box == "free" else float(box)
        p = TransferProblem.report_case(1.0, cl_bounds=None if b is None else (-b, b))
        t0 = time.perf_counter()
        d = solve_direct(p, throw=False)
        wall = time.perf_counter() - t0
        span = d.extra.get("relaxed_e_span")
        span_txt = "-" if span is None else f"[{span[0]:.4f}, {span[1]:.4f}]"
        miss = d.verification.get("exit_V_error", float("nan"))
        label = "free" if b is None else f"[-{b:g}, {b:g}]"
        print(
            f"| {label} | {d.status.name} | {d.cost:.8g} | {d.extra['relaxation_gap']:.2g} "
            f"| {span_txt} | {miss:.2g} | {wall:.1f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
