"""Benchmark of cold solves and warm re-solves (issue 3): every method side by side, in one run.

Not a test (it takes minutes).  Run from the repository:

    python benchmarks/bench_resolve.py [--repeats 5] [--quick] [--bounded] [--profile]

The base case is the report's unbounded case, c2bar = 1 (``TransferProblem.report_case(1.0)``);
``--bounded`` adds the same tables for C_L in [-1, 1].  Neighbouring problems: c2bar 1 -> 1.1,
entry flight-path angle -0.05 deg and +0.05 deg, density x 1.1 (``rho0`` of the exponential
atmosphere times 1.1; the re-planner takes it as its run-time density factor ``P = (log 1.1,)``).

* cold, on the base problem: ``solve(p)`` (automatic guess), ``solve_direct(p)`` (the IPOPT
  baseline, with and without its time-domain verification), plain ``scipy.integrate.solve_bvp``
  on the unscaled state/co-state system (the OCP model's numeric right-hand side and AD
  Jacobian, tol 1e-7) from a linear-in-e guess, and the compiled re-planner from that guess;
* warm, for each neighbour: shooting, multiple shooting and collocation from the base solution
  (``verify=False`` and ``verify=True``), plain ``solve_bvp`` from the base solution (500 of its
  samples; and all of them unless ``--quick``), ``solve_direct(initial_guess=base_direct)``, and
  :class:`~aeroassist.solvers.fast.Replanner` re-solving the whole pass from the entry state
  (e0 = e1) warm from its base plan, with 40 and 80 intervals (defaults: exit exact, then as a
  penalty, 10 Newton iterations each, then the homotopy; and 80 with 15 iterations).  c2bar is
  compiled into a re-planner, so the c2bar neighbour uses a second re-planner built for
  c2bar = 1.1 (its build and compile time is excluded; the density and the entry state are
  run-time inputs);
* the reference of each neighbour is ``solve(q)`` cold with default tolerances (timed too, with
  ``solve_direct(q)`` cold: the ratio column is cold IPOPT of the same neighbour, without its
  verification, over the warm time).

Every call is made once first (its time is the "first" column: for the Python solvers a new
problem builds its CasADi functions then), then ``--repeats`` more times (fewer for calls slower
than 1 s / 10 s: the "n" column) and the median is reported.  J rel is against the reference;
max dC_L is over 2001 energies from e1 to e2 (each method's own C_L(e) interpolant); "flown
miss" is the exit state reached by flying the method's C_L(e) in the time domain (planar
(7)-(9), rtol 1e-12) against the required exit state.  Failures are reported as such.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import os
import pstats
import statistics
import sys
import time

import numpy as np
from scipy.integrate import solve_bvp

from aeroassist import TransferProblem
from aeroassist.constants import DEG
from aeroassist.dynamics.time_domain import simulate
from aeroassist.models.atmosphere import ExponentialAtmosphere
from aeroassist.ocp.hamiltonian import ocp_model
from aeroassist.problem import BoundaryState
from aeroassist.solvers import solve, solve_collocation, solve_multiple_shooting, solve_shooting
from aeroassist.solvers.direct import solve_direct
from aeroassist.solvers.fast import Replanner
from aeroassist.solvers.verification import CostateTrajectory

INTERVALS = (40, 80)
BVP_TOL = 1e-7


# -- helpers ---------------------------------------------------------------------------------
class quiet_stderr:
    """Discard fd 2 (CasADi prints the inputs of failed trial integrations there)."""

    def __enter__(self):
        sys.stderr.flush()
        self.saved = os.dup(2)
        self.null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(self.null, 2)

    def __exit__(self, *exc):
        os.dup2(self.saved, 2)
        os.close(self.saved)
        os.close(self.null)


def timed(fn, repeats: int):
    """(result of the last call, first-call seconds, median seconds of the repeats, repeats)."""
    with quiet_stderr():
        t0 = time.perf_counter()
        out = fn()
        first = time.perf_counter() - t0
        n = repeats if first < 1.0 else min(repeats, 2) if first < 10.0 else 1
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            out = fn()
            ts.append(time.perf_counter() - t0)
    return out, first, statistics.median(ts), n


def load() -> str:
    return "load average (1, 5, 15 min): " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


class Result:
    """A method's answer in one shape: success, iterations, J, C_L(e) and a C_L(e) to fly."""

    def __init__(self, success, nit, J, cl_vec=None, schedule=None, status="", exit_own=None):
        self.success, self.nit, self.J, self.status = bool(success), nit, J, status
        self.cl_vec, self.schedule, self.exit_own = cl_vec, schedule, exit_own


def from_solution(sol) -> Result:
    if not np.all(np.isfinite(sol.trajectory["V"])):
        return Result(False, sol.nit, math.nan, status=sol.status.name)
    sched = sol.extra.get("control_of_e")
    ct = sol.extra.get("costate_of_e")
    if ct is not None and sol.method != "direct":
        cl_vec = ct.control
    else:
        def cl_vec(e, s=sched):
            return np.array([s(float(x)) for x in e])
    return Result(sol.success, sol.nit, sol.cost, cl_vec, sched, sol.status.name,
                  sol.exit_state)


def plain_bvp(q, x, y, max_nodes: int = 50000):
    """``solve_bvp`` used plainly: the unscaled system z' = F(e, z) of the OCP model, its AD
    Jacobian, the four boundary conditions, J by Simpson's rule on the nodes and midpoints of
    the returned interpolant afterwards (inside the timing)."""
    m = ocp_model(q)
    ya = (q.entry.speed_km_s, q.entry.gamma_rad)
    yb = (q.exit.speed_km_s, q.exit.gamma_rad)

    def f(e, z):
        return np.asarray(m.rhs(e[None, :], z))

    def fj(e, z):
        return np.asarray(m.jac(e[None, :], z)).reshape(4, -1, 4).transpose(0, 2, 1)

    def bc(a, b):
        return np.array([a[0] - ya[0], a[1] - ya[1], b[0] - yb[0], b[1] - yb[1]])

    with np.errstate(all="ignore"):
        r = solve_bvp(f, bc, x, y, fun_jac=fj, tol=BVP_TOL, max_nodes=max_nodes)
    J = math.nan
    if np.all(np.isfinite(r.y)):
        xm = 0.5 * (r.x[1:] + r.x[:-1])
        L = np.asarray(m.quad(np.concatenate([r.x, xm])[None, :],
                              np.hstack([r.sol(r.x), r.sol(xm)])))[0]
        n = r.x.size
        J = float(np.sum(np.diff(r.x) / 6.0 * (L[: n - 1] + 4.0 * L[n:] + L[1:n])))
    return r, J


def from_bvp(q, out) -> Result:
    r, J = out
    ok = r.status == 0 and math.isfinite(J)
    if not np.all(np.isfinite(r.y)):
        return Result(False, r.niter, math.nan, status=f"status {r.status}")
    m = ocp_model(q)
    ct = CostateTrajectory(q, r.x, r.y)

    def sched(e):
        return float(m.control(e, r.sol(float(e))))

    def cl_vec(e):
        return ct.control(e)

    msg = "" if ok else {1: "MESH_LIMIT", 2: "SINGULAR_JACOBIAN",
                         3: "TOLERANCE_NOT_MET"}.get(r.status, str(r.status))
    return Result(ok, r.niter, J, cl_vec, sched, msg, (float(r.y[0, -1]), float(r.y[1, -1])))


def from_plan(R, q, out) -> Result:
    res, J = out
    if not res.converged:
        return Result(False, res.nit, math.nan, status=res.status.name)
    plan = res.plan
    m = ocp_model(q)
    ct = CostateTrajectory(q, plan.e, plan.Z)

    def sched(e):
        return float(m.control(e, ct(float(e))))

    def cl_vec(e):
        return R.control(e, plan.costates(e), plan.params)

    return Result(True, res.nit, J, cl_vec, sched,
                  f"{res.exit}, {res.steps} step{'s' if res.steps > 1 else ''}", plan.exit_state)


def fly(q, sched):
    """Exit misses (km/s, rad) of C_L(e) flown in the time domain from the entry state."""
    try:
        run = simulate(q, sched, stop_energy=q.e2, rtol=1e-12, atol=1e-12, max_step=1.0)
    except (RuntimeError, ValueError):
        return math.nan, math.nan
    _, V, g = run.exit_state
    return V - q.exit.speed_km_s, g - q.exit.gamma_rad


class ReplanSolve:
    """One full-pass re-solve and the J of its plan (both inside the timing)."""

    def __init__(self, R, x0, guess, params=(0.0,), grid=None, **options):
        self.R, self.x0, self.guess, self.params, self.grid = R, x0, guess, params, grid
        self.options = options

    def __call__(self):
        R = self.R
        res = R.solve(R.problem.e1, self.x0, self.guess, params=self.params, grid=self.grid,
                      **self.options)
        return res, (R.cost(res.plan) if res.converged else math.nan)


# -- the cases -------------------------------------------------------------------------------
def neighbours(p, quick: bool):
    """(label, problem, Replanner c2bar, re-plan density parameters, entry state)."""
    V, g = p.entry.speed_km_s, p.entry.gamma_rad
    c2 = p.cost.c2bar
    atm = p.atmosphere
    dense = p.replace(atmosphere=ExponentialAtmosphere(atm.rho0_kg_km3 * 1.1,
                                                       atm.scale_height_km,
                                                       atm.top_altitude_km))
    out = [
        ("c2bar 1 -> 1.1", p.with_weights(c2bar=c2 + 0.1), c2 + 0.1, (0.0,), (V, g)),
        ("entry gamma -0.05 deg", p.replace(entry=BoundaryState(V, g - 0.05 * DEG)), c2, (0.0,),
         (V, g - 0.05 * DEG)),
        ("entry gamma +0.05 deg", p.replace(entry=BoundaryState(V, g + 0.05 * DEG)), c2, (0.0,),
         (V, g + 0.05 * DEG)),
        ("density x 1.1", dense, c2, (math.log(1.1),), (V, g)),
    ]
    return [o for o in out if not (quick and o[0] == "entry gamma +0.05 deg")]


def fmt(x, f=".3g"):
    return "—" if x is None or not math.isfinite(x) else f"{x:{f}}"


def ms(s):
    return f"{s * 1e3:.1f}" if s < 10.0 else f"{s * 1e3:.0f}"


def row_metrics(q, r: Result, ref: Result, e_grid):
    if not r.success or r.cl_vec is None:
        return "—", "—", "—"
    rel = r.J / ref.J - 1.0
    dcl = float(np.max(np.abs(r.cl_vec(e_grid) - ref.cl_vec(e_grid))))
    dV, dg = fly(q, r.schedule)
    return fmt(rel, ".2e"), fmt(dcl, ".1e"), f"{fmt(dV * 1e3, '.2g')} / {fmt(dg * 1e3, '.2g')}"


def bench_case(p, args, title: str) -> None:
    print(f"\n## {title}\n")
    print(load())
    R0 = args.repeats
    e_grid = np.linspace(p.e1, p.e2, 2001)

    # -- the base solutions (once), the re-planners (build/compile excluded) ----------------
    with quiet_stderr():
        base = solve(p)
        base_direct = solve_direct(p)
    Zb = np.vstack([base.V, base.gamma, base.p_V, base.p_gamma])
    keep = np.concatenate([[True], np.diff(base.e) > 0])
    eb, Zb = base.e[keep], Zb[:, keep]
    idx = np.unique(np.linspace(0, eb.size - 1, 500).astype(int))
    x_entry = (p.entry.speed_km_s, p.entry.gamma_rad)
    replanners, base_plans = {}, {}
    for N in INTERVALS:
        R = Replanner(p, intervals=N)
        grid = R.grid_from_plan(p.e1, e_plan=base.e, t_plan=base.t)
        res = R.solve(p.e1, x_entry, base.extra["costate_of_e"], grid=grid, exit="exact",
                      max_iter=30)
        if not res.converged:
            raise RuntimeError(f"base plan N={N}: {res.message}")
        replanners[(N, p.cost.c2bar)], base_plans[N] = R, res.plan
        R.cost(res.plan)

    # -- cold, on the base problem -----------------------------------------------------------
    print("\n### Cold solves of the base problem\n")
    print("| method | success | iterations | first ms | median ms | n | J | J rel to solve(p) "
          "| max dC_L | flown miss dV m/s / dgamma mrad | note |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    ref0 = from_solution(base)
    x_lin = np.linspace(p.e1, p.e2, 200)
    y_lin = np.vstack([np.linspace(p.entry.speed_km_s, p.exit.speed_km_s, x_lin.size),
                       np.linspace(p.entry.gamma_rad, p.exit.gamma_rad, x_lin.size),
                       np.ones(x_lin.size), -np.ones(x_lin.size)])
    y_inf = y_lin.copy()  # co-states linear between the optimal end values (an informed guess)
    y_inf[2] = np.linspace(base.p_V[0], base.p_V[-1], x_lin.size)
    y_inf[3] = np.linspace(base.p_gamma[0], base.p_gamma[-1], x_lin.size)
    R80 = replanners[(80, p.cost.c2bar)]
    grid_e = np.linspace(p.e1, p.e2, R80.N + 1)

    def lin_guess(e):
        return np.vstack([np.interp(e, x_lin, row) for row in y_inf])

    cold = [
        ("solve(p), automatic guess", lambda: solve(p, throw=False), from_solution, ""),
        ("solve_direct(p), verify=True (default)", lambda: solve_direct(p, throw=False),
         from_solution, ""),
        ("solve_direct(p), verify=False", lambda: solve_direct(p, verify=False, throw=False),
         from_solution, ""),
        ("plain solve_bvp, linear states, co-states (1, -1)",
         lambda: plain_bvp(p, x_lin, y_lin), lambda o: from_bvp(p, o), ""),
        ("plain solve_bvp, linear states and co-states between the optimal end values",
         lambda: plain_bvp(p, x_lin, y_inf), lambda o: from_bvp(p, o), "max_nodes 50000"),
        ("Replanner N=80 from that linear guess, uniform-in-e grid",
         lambda: ReplanSolve(R80, x_entry, lin_guess, grid=grid_e)(),
         lambda o: from_plan(R80, p, o), ""),
    ]
    cold_direct_base = None
    for label, fn, conv, note in cold:
        out, first, med, n = timed(fn, R0)
        r = conv(out)
        if label.startswith("solve_direct(p), verify=False"):
            cold_direct_base = med
        rel, dcl, miss = row_metrics(p, r, ref0, e_grid)
        print(f"| {label} | {'yes' if r.success else 'FAILED ' + r.status} | {r.nit} "
              f"| {ms(first)} | {ms(med)} | {n} | {fmt(r.J, '.10f')} | {rel} | {dcl} | {miss} "
              f"| {note} |")
    sys.stdout.flush()

    # -- warm, for each neighbour ------------------------------------------------------------
    summary = []
    for label, q, c2, P, x0 in neighbours(p, args.quick):
        print(f"\n### {label} — warm re-solves from the base solution\n")
        print(load())
        ref_sol, rf, rm, rn = timed(lambda q=q: solve(q, throw=False), R0)
        ref = from_solution(ref_sol)
        if not ref.success:
            print(f"reference solve(q) FAILED: {ref_sol.message}")
            continue
        dcold, df, dm, dn = timed(lambda q=q: solve_direct(q, verify=False, throw=False), R0)
        for N in INTERVALS:
            if (N, c2) not in replanners:
                replanners[(N, c2)] = Replanner(q, intervals=N)  # c2bar is compiled in
        print(f"\nreference `solve(q)` cold: J = {ref.J:.10f}, {ms(rm)} ms (first {ms(rf)}, "
              f"n {rn}); "
              f"cold `solve_direct(q, verify=False)`: {'ok' if dcold.success else 'FAILED'}, "
              f"J = {dcold.cost:.10f}, {ms(dm)} ms (first {ms(df)}, n {dn}), {dcold.nit} IPOPT "
              f"iterations (the ratio's numerator)\n")
        print("| method | success | iterations | first ms | median ms | n | cold IPOPT / warm "
              "| J | J rel | max dC_L | flown miss dV m/s / dgamma mrad | note |")
        print("|---|---|---|---|---|---|---|---|---|---|---|---|")
        warm = []
        for name, fn in (("shooting", solve_shooting),
                         ("multiple shooting", solve_multiple_shooting),
                         ("collocation", solve_collocation)):
            for v in (False, True):
                warm.append((f"{name}, verify={v}",
                             lambda fn=fn, v=v, q=q: fn(q, base, throw=False, verify=v),
                             from_solution))
        warm.append(("plain solve_bvp from 500 base samples",
                     lambda q=q: plain_bvp(q, eb[idx], Zb[:, idx]),
                     lambda o, q=q: from_bvp(q, o)))
        if not args.quick:
            warm.append((f"plain solve_bvp from all {eb.size} base samples",
                         lambda q=q: plain_bvp(q, eb, Zb), lambda o, q=q: from_bvp(q, o)))
        for v in (False, True):
            warm.append((f"solve_direct warm, verify={v}",
                         lambda q=q, v=v: solve_direct(q, initial_guess=base_direct, verify=v,
                                                       throw=False), from_solution))
        for N in INTERVALS:
            R = replanners[(N, c2)]
            warm.append((f"Replanner N={N}, full pass from e1",
                         ReplanSolve(R, x0, base_plans[N], params=P),
                         lambda o, R=R, q=q: from_plan(R, q, o)))
        R = replanners[(80, c2)]
        warm.append(("Replanner N=80, max_iter=15 (not the default 10)",
                     ReplanSolve(R, x0, base_plans[80], params=P, max_iter=15),
                     lambda o, R=R, q=q: from_plan(R, q, o)))
        for name, fn, conv in warm:
            out, first, med, n = timed(fn, R0)
            r = conv(out)
            rel, dcl, miss = row_metrics(q, r, ref, e_grid)
            ratio = dm / med
            summary.append((label, name, r.success, med, ratio))
            rtxt = f"{ratio:.1f}" if r.success else "—"
            print(f"| {name} | {'yes' if r.success else 'FAILED ' + r.status} | {r.nit} "
                  f"| {ms(first)} | {ms(med)} | {n} | {rtxt} | {fmt(r.J, '.10f')} | {rel} "
                  f"| {dcl} | {miss} | {r.status if r.success else ''} |")
            sys.stdout.flush()
    print(f"\nCold IPOPT of the base problem (verify=False): {ms(cold_direct_base)} ms.")
    print("\nTargets (warm < 10 ms and >= 100x faster than the same neighbour's cold IPOPT):\n")
    print("| neighbour | method | success | median ms | ratio | < 10 ms | >= 100x |")
    print("|---|---|---|---|---|---|---|")
    for label, name, ok, med, ratio in summary:
        if name.startswith("Replanner") or (ok and med < 0.1):
            print(f"| {label} | {name} | {'yes' if ok else 'FAILED'} | {ms(med)} | {ratio:.0f} "
                  f"| {'yes' if ok and med < 0.01 else 'no'} "
                  f"| {'yes' if ok and ratio >= 100 else 'no'} |")
    best = [s for s in summary if s[2] and not s[1].startswith("Replanner")]
    if best:
        b = min(best, key=lambda s: s[3])
        print(f"\nFastest successful Python-solver warm re-solve: {b[1]} ({b[0]}), "
              f"{ms(b[3])} ms, ratio {b[4]:.1f}")
    print("\n" + load())

    if args.profile:
        label, q, c2, P, x0 = neighbours(p, True)[0]
        for name, fn in (("shooting", solve_shooting),
                         ("multiple shooting", solve_multiple_shooting)):
            print(f"\n### Profile: {name}, verify=False, {label} (warm)\n")
            with quiet_stderr():
                fn(q, base, throw=False, verify=False)
                pr = cProfile.Profile()
                pr.enable()
                fn(q, base, throw=False, verify=False)
                pr.disable()
            buf = io.StringIO()
            pstats.Stats(pr, stream=buf).sort_stats("cumulative").print_stats(18)
            print("```\n" + buf.getvalue().strip() + "\n```")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5, help="timed repeats after the first call")
    ap.add_argument("--quick", action="store_true",
                    help="3 repeats, no +0.05 deg neighbour, no full-sample solve_bvp")
    ap.add_argument("--bounded", action="store_true", help="also the C_L in [-1, 1] case")
    ap.add_argument("--profile", action="store_true",
                    help="profile the warm shooting and multiple shooting (c2bar neighbour)")
    args = ap.parse_args()
    if args.quick:
        args.repeats = min(args.repeats, 3)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")
    t0 = time.perf_counter()
    print(f"# bench_resolve.py: {args.repeats} repeats{' (quick)' if args.quick else ''}, "
          f"{os.cpu_count()} CPUs")
    bench_case(TransferProblem.report_case(1.0), args, "report_case(1.0), C_L unbounded")
    if args.bounded:
        bench_case(TransferProblem.report_case(1.0, cl_bounds=(-1.0, 1.0)), args,
                   "report_case(1.0), C_L in [-1, 1]")
    print(f"\nTotal {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
