"""The time of ``aeroassist study`` (issue 11: <= 30 s on an idle 2-core machine).

Runs the command in a fresh process, as a user does, and prints its wall time, the CPU time
of it and of every process it started (solver lanes, figure workers, the C compiler), the load
average before and after, and the CPU seconds by phase from its ``summary.json`` (``timings``:
the solves per lane, the figures, the CSV files, the HTML; per case: each method's attempts).

    python benchmarks/bench_study.py                 # the default study, a fresh compile cache
    python benchmarks/bench_study.py --warm          # the cache of the previous --warm run
    python benchmarks/bench_study.py -- --workers 1  # anything after -- goes to the command

"Cold" is a user's first run: ``AEROASSIST_CACHE`` points at an empty folder, so the compiled
engine is generated and built in the run.  Wall times depend on the machine's load (printed):
on a loaded machine compare the CPU seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="the study's folder (default: a temporary one)")
    ap.add_argument(
        "--warm",
        action="store_true",
        help="use (and keep) the compile cache in ./.cache-aeroassist-bench instead of a fresh one",
    )
    ap.add_argument("rest", nargs="*", help="further arguments of `aeroassist study` (after --)")
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory(prefix="bench-study-")
    out = Path(args.out or Path(tmp.name) / "study")
    env = dict(os.environ)
    env["AEROASSIST_CACHE"] = (
        str(Path(".cache-aeroassist-bench").resolve())
        if args.warm
        else str(Path(tmp.name) / "cache")
    )
    cmd = [sys.executable, "-m", "aeroassist", "study", "--out", str(out), "--quiet", *args.rest]
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    print(f"command: {' '.join(cmd[1:])}  (AEROASSIST_CACHE {'warm' if args.warm else 'cold'})")
    print(f"exit status {proc.returncode}; load average {load0[0]:.1f} -> {load1[0]:.1f}")
    print(
        f"wall {wall:.1f} s; CPU {ru.ru_utime:.1f} s user + {ru.ru_stime:.1f} s system "
        "(the command and every process it started)"
    )
    if proc.returncode not in (0, 1):
        sys.stderr.write(proc.stderr)
        return 1
    s = json.loads((out / "summary.json").read_text())
    t = s["timings"]
    lanes = ", ".join(
        f"{len(lane)} cases {cpu:.1f} s" for lane, cpu in zip(t["lanes"], t["lane_cpu_s"])
    )
    print(f"solves: {t['solve_wall_s']:.1f} s wall, {t['solve_cpu_s']:.1f} s CPU (lanes: {lanes})")
    print(
        f"figures: {t['figures_drawn']} drawn, {t['figures_cpu_s']:.1f} s CPU in the workers; "
        f"collected {t['figures_collect_wall_s']:.1f} s after the solves"
    )
    print(f"CSV {t['csv_cpu_s']:.2f} s CPU, HTML {t['html_cpu_s']:.2f} s CPU")
    print(f"{'case':<26}{'indirect':>9}{'direct':>8}{'time-dom':>9}{'total':>8}  (CPU s)")
    for c in s["cases"]:
        x = c["timings_s"]
        print(
            f"{c['name']:<26}{x['indirect_cpu_s']:>9.2f}{x['direct_cpu_s']:>8.2f}"
            f"{x['direct_time_cpu_s']:>9.2f}{x['total_cpu_s']:>8.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
