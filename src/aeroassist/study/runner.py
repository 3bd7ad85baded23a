"""Running the study: each case by its ladder of methods and starts, with progress events."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ..orbits import impulse_budget
from ..solvers.result import Solution, SolveError
from .cases import StudyCase
from .results import (
    CROSS_CHECK_RTOL,
    TIME_DOMAIN_RTOL,
    Attempt,
    CaseResult,
    StudyResult,
    TimeDomainCost,
    path_violation,
    peak_qdot,
    time_domain_cost,
)


# =============================================================================================
# Progress
# =============================================================================================
@dataclass(frozen=True, slots=True)
class StudyProgress:
    """What the study is doing, sent to the progress callback.

    ``index`` counts cases from 0; ``stage`` is ``"start"``, ``"indirect"``, ``"direct"``,
    ``"direct-time"``, ``"time-domain"``, ``"done"`` or ``"failed"``; ``state`` says what the
    solver is doing in words; ``elapsed_s`` is the study's wall-clock time so far.
    """

    index: int
    total: int
    case: str
    stage: str
    state: str
    elapsed_s: float


# =============================================================================================
# Solving
# =============================================================================================
def direct_available() -> tuple[bool, str]:
    """Whether the direct method can be imported (and why not)."""
    try:
        from ..solvers.direct import solve_direct  # noqa: F401
    except ImportError as exc:  # pragma: no cover - depends on the installation
        return False, f"direct method not available: {exc}"
    return True, ""


def _direct_time_solver():
    """The direct time-domain transcription's solve function, or None if it is not there."""
    try:
        from ..solvers.direct_time import solve_direct_time
    except ImportError:
        return None
    return solve_direct_time


def _run_direct(problem, case: StudyCase, guess) -> Solution:
    """The direct cross-check: the one place the study calls the direct method."""
    from ..solvers.direct import solve_direct

    o = case.options
    return solve_direct(problem, mesh=o.direct_mesh, tol=o.direct_tol, initial_guess=guess,
                        minimize_peak_qdot=case.objective == "min_peak_qdot",
                        cl_trust=o.cl_trust, throw=False)


def _run_direct_time(fn, problem, guess) -> Solution:
    """The time-domain transcription (cost (30), free final time; C_L bounds, no path limits)."""
    return fn(problem, initial_guess=guess, throw=False)


#: The compiled engine of the study's indirect solves: 16 output samples per interval besides
#: its Radau nodes (the collocation polynomials evaluated there), so that the extremes the
#: study reports from the samples (peak load factor, lowest altitude, C_L range) do not depend
#: on the mesh.  Measured on c2bar = 1, C_L in [-1, 1] (benchmarks/README.md): at the nodes
#: alone (521 samples) the peak load factor is 7.05397 against 7.05454 from multiple shooting's
#: 7,985 samples; with 16 (2,185 samples) 7.0545380 against 7.0545379, for 0.14 s instead of
#: 0.06 s per solve (multiple shooting: 0.7 s).  J does not depend on the samples.  Warm solves
#: only: a solve from the automatic guess keeps its defaults (its continuation fallbacks end in
#: multiple shooting, which takes no engine strategy), so the first case of a series has the
#: engine's nodes alone, as before.
_ENGINE_SAMPLES = 16


def _engine_options(method: str) -> dict:
    """The engine's strategy for a warm study solve by ``method`` (only "auto" and "engine"
    take it; with a guess, "auto" drops it before its multiple-shooting fallback)."""
    if method not in ("auto", "engine"):
        return {}
    from ..solvers.engine import Engine

    return {"opts": Engine(samples=_ENGINE_SAMPLES)}


def _call(fn: Callable[[], Solution]) -> tuple[Solution | None, str]:
    """Run a solve; a raised failure becomes a message (a study never stops at one case)."""
    try:
        sol = fn()
    except SolveError as exc:
        return exc.solution, exc.solution.message
    except (RuntimeError, ValueError, ArithmeticError, TypeError) as exc:
        return None, f"{type(exc).__name__}: {exc}"
    return sol, sol.message


class _Runner:
    def __init__(self, cases: Sequence[StudyCase], progress, *,
                 elsewhere: frozenset[str] = frozenset(), started: float | None = None) -> None:
        self.cases = list(cases)
        self.progress = progress
        self.started = time.perf_counter() if started is None else started
        #: cases solved in another lane (process): a start that needs one defers the case
        self.elsewhere = elsewhere
        self.results: dict[str, CaseResult] = {}
        self.direct_ok, self.direct_why = direct_available()
        self.direct_time = _direct_time_solver()

    def tell(self, i: int, case: StudyCase, stage: str, state: str) -> None:
        if self.progress is not None:
            self.progress(StudyProgress(i, len(self.cases), case.name, stage, state,
                                        time.perf_counter() - self.started))

    def solved(self, name: str) -> Solution | None:
        """The successful indirect solution of an earlier case (the warm starts use these)."""
        r = self.results.get(name)
        sol = None if r is None else r.indirect
        return sol if sol is not None and sol.success else None

    def run_case(self, i: int, case: StudyCase) -> CaseResult:
        t_case = time.perf_counter()
        self.tell(i, case, "start", case.title)
        run = _CaseRun(self, i, case)
        if case.qdot_fraction is not None:
            ref, frac = case.qdot_fraction
            rs = self.results[ref].solution
            if rs is None:
                run.notes.append(f"the reference case {ref} failed, so the heating-rate limit "
                                 f"({100 * frac:g} % of its peak) is undefined; not solved")
                return self._result(run, t_case, failed_reason="reference case failed")
            # the solution's peak along its interpolant, not its largest sample (which depends
            # on how densely the method samples its output: see peak_qdot)
            peak = peak_qdot(rs)
            run.problem = run.problem.replace(limits=dataclasses.replace(
                run.problem.limits, qdot_max_w_cm2=frac * peak))
            run.notes.append(f"heating-rate limit {frac * peak:.6g} W/cm^2 = {100 * frac:g} % "
                             f"of the peak {peak:.6g} W/cm^2 of {ref}")
        o = case.options
        if o.indirect:
            run.indirect_method()
        elif case.indirect_applies:
            run.notes.append("indirect method: not run (switched off)")
        else:
            why = "a min-max objective" if case.objective == "min_peak_qdot" else "path limits"
            run.notes.append(f"indirect method: not applicable ({why}; the necessary conditions "
                             "of report section 4 have no state constraints)")
        if o.direct:
            run.direct_method(all_starts=True)
            run.direct_time_method()
        return self._result(run, t_case)

    def _result(self, run: _CaseRun, t_case: float, *,
                failed_reason: str | None = None) -> CaseResult:
        case, notes, i = run.case, run.notes, run.index
        time_domain: dict[str, TimeDomainCost] = {}
        timings = {fam: sum(a.time_s for a in run.attempts if a.family == fam)
                   for fam in ("indirect", "direct", "direct_time")}
        timings |= {f"{fam}_cpu": sum(a.cpu_s for a in run.attempts if a.family == fam)
                    for fam in ("indirect", "direct", "direct_time")}
        for label, sol in (("indirect", run.indirect), ("direct", run.direct)):
            if sol is None or not sol.success:
                continue
            if time_domain:  # only the answering solution (the first successful one)
                break
            self.tell(i, case, "time-domain", f"re-integrating the {label} C_L(e) in time")
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                time_domain[label] = _flown(sol, label) or time_domain_cost(
                    sol, samples_per_s=case.options.time_domain_samples_per_s, of=label)
            except (RuntimeError, ValueError) as exc:
                notes.append(f"time-domain re-integration of the {label} solution failed: {exc}")
            timings[f"time_domain_{label}"] = time.perf_counter() - t0
            timings[f"time_domain_{label}_cpu"] = time.process_time() - c0
        primary = next((s for s in (run.indirect, run.direct) if s is not None and s.success),
                       None)
        budget = None
        if primary is not None:
            V, g = primary.exit_state
            try:
                budget = impulse_budget(run.problem, V, g)
            except ValueError as exc:
                notes.append(f"impulse budget: {exc}")
        timings["total"] = time.perf_counter() - t_case
        timings["total_cpu"] = time.process_time() - run.cpu_started
        res = CaseResult(case=case, problem=run.problem, indirect=run.indirect,
                         direct=run.direct, direct_time=run.direct_time_solution,
                         time_domain=time_domain, budget=budget, attempts=tuple(run.attempts),
                         notes=tuple(notes), timings={f"{k}_s": v for k, v in timings.items()})
        xc = res.cross_check()
        if xc["agree"] is False:
            notes.append(f"CROSS-CHECK DISAGREES: the methods' J differ by "
                         f"{xc['methods_relative_difference'] or 0:.3g} (tolerance "
                         f"{CROSS_CHECK_RTOL:g}) and the time-domain cost (30) by "
                         f"{xc['time_domain_relative_difference'] or 0:.3g} (tolerance "
                         f"{TIME_DOMAIN_RTOL:g}), relative")
            res = dataclasses.replace(res, notes=tuple(notes))
        if res.success:
            self.tell(i, case, "done",
                      f"J = {float(res.solution.cost):.6f} ({res.primary_method})")
        else:
            self.tell(i, case, "failed", failed_reason or res.message)
        return res


def _flown(sol: Solution, label: str) -> TimeDomainCost | None:
    """The time-domain flight the solve's verification made already (its compiled re-flight,
    :func:`~aeroassist.solvers.verification.fly_schedule`, integrates the cost (30) and
    records the path extremes), so the pass is flown once; None where there is none to reuse
    (then :func:`time_domain_cost` flies it)."""
    v = sol.verification
    keys = ("time_domain_J", "time_domain_peak_qdot_w_cm2", "time_domain_peak_load_g",
            "time_domain_peak_dynamic_pressure_kpa", "time_domain_min_altitude_km")
    if not all(k in v for k in keys):
        return None
    return TimeDomainCost(
        J=v["time_domain_J"], status=v["time_domain_status"],
        flight_time_s=v["time_domain_flight_time_s"],
        peak_qdot_w_cm2=v["time_domain_peak_qdot_w_cm2"],
        min_altitude_km=v["time_domain_min_altitude_km"],
        peak_load_g=v["time_domain_peak_load_g"], exit_V_error=v["exit_V_error"],
        exit_gamma_error=v["exit_gamma_error"], exit_radius_error_km=v["exit_radius_error_km"],
        max_path_violation=path_violation(
            sol, v["time_domain_peak_qdot_w_cm2"], v["time_domain_peak_load_g"],
            v["time_domain_peak_dynamic_pressure_kpa"], v["time_domain_min_altitude_km"]),
        of=label)


class _CaseRun:
    """The solves of one case: attempts in order, each recorded."""

    def __init__(self, runner: _Runner, index: int, case: StudyCase) -> None:
        self.runner, self.index, self.case = runner, index, case
        self.cpu_started = time.process_time()
        self.problem = case.problem
        self.notes: list[str] = []
        self.attempts: list[Attempt] = []
        self.indirect: Solution | None = None
        self.direct: Solution | None = None
        self.direct_time_solution: Solution | None = None
        self._direct_starts: set[str] = set()

    def tell(self, stage: str, state: str) -> None:
        self.runner.tell(self.index, self.case, stage, state)

    def attempt(self, family: str, method: str, start: str, fn) -> Solution | None:
        t0, c0 = time.perf_counter(), time.process_time()
        sol, msg = _call(fn)
        ok = sol is not None and sol.success
        self.attempts.append(Attempt(family, method, start, ok, msg, time.perf_counter() - t0,
                                     time.process_time() - c0))
        return sol

    @staticmethod
    def ok(sol: Solution | None) -> bool:
        return sol is not None and sol.success

    # -- the indirect method ---------------------------------------------------------------
    def indirect_method(self) -> None:
        from ..solvers import continue_to, solve

        o, pr = self.case.options, self.problem
        for start in o.indirect_starts:
            if start == "warm":
                for ref in self.case.warm_from:
                    g = self.runner.solved(ref)
                    if g is None:
                        continue
                    self.tell("indirect", f"{o.warm_method}, warm start from {ref}")
                    self.indirect = self.attempt(
                        "indirect", o.warm_method, f"warm start from {ref}",
                        lambda g=g: solve(pr, method=o.warm_method, guess=g, nodes=o.nodes,
                                          throw=False, **_engine_options(o.warm_method)))
                    if self.ok(self.indirect):
                        return
            elif start == "continuation":
                for ref in self.case.continue_from:
                    if ref in self.runner.elsewhere:
                        raise _Deferred(ref)
                    g = self.runner.solved(ref)
                    if g is None:
                        continue
                    self.tell("indirect", f"continuation (homotopy) from {ref}")
                    self.indirect = self.attempt(
                        "indirect", "continuation", f"homotopy from {ref}",
                        lambda g=g: continue_to(g, pr, method=o.warm_method, throw=False))
                    if self.ok(self.indirect):
                        return
            elif start == "direct":
                if not (o.direct and self.runner.direct_ok):
                    continue
                self.direct_method(all_starts=False)
                if self.ok(self.direct):
                    d = self.direct
                    self.tell("indirect", f"{o.warm_method}, from the direct solution")
                    self.indirect = self.attempt(
                        "indirect", o.warm_method, "from the direct solution",
                        lambda d=d: solve(pr, method=o.warm_method, guess=d, nodes=o.nodes,
                                          throw=False, **_engine_options(o.warm_method)))
                    if self.ok(self.indirect):
                        return
            else:  # "automatic"
                self.tell("indirect", f"{o.scratch_method} from the automatic initial guess")
                self.indirect = self.attempt(
                    "indirect", o.scratch_method, "automatic initial guess",
                    lambda: solve(pr, method=o.scratch_method, nodes=o.nodes, throw=False))
                if self.ok(self.indirect):
                    return

    # -- the direct method -----------------------------------------------------------------
    def direct_method(self, *, all_starts: bool) -> None:
        """The direct solve.

        As the cross-check of an indirect solution it starts from the direct solutions of the
        warm-start cases (the neighbouring weight's final mesh, states and multipliers: ~5x
        less CPU than a generic start, and still nothing owed to any indirect solution, since
        the first case of a series starts from the generic guess), then from the generic
        guess, and, if those fail and ``all_starts``, from the indirect solution and the
        warm-start cases' answers.  Where it answers the case alone (path limits, min-max),
        the warm-start cases' answers come first, then their direct solutions, the generic
        guess last.
        """
        if not self.runner.direct_ok:
            if not any(n.startswith("direct: not available") for n in self.notes):
                self.notes.append(f"direct: not available ({self.runner.direct_why})")
            return
        neighbours: list[tuple[str, Solution | None]] = []
        for ref in self.case.warm_from:
            r = self.runner.results.get(ref)
            if r is not None and self.ok(r.direct):
                neighbours.append((f"from the direct solution of {ref}", r.direct))
        warm: list[tuple[str, Solution | None]] = []
        if all_starts:
            if self.ok(self.indirect):
                warm.append(("from the indirect solution", self.indirect))
            for ref in self.case.warm_from:
                r = self.runner.results.get(ref)
                if r is not None and r.solution is not None:
                    warm.append((f"warm start from {ref}", r.solution))
        generic: list[tuple[str, Solution | None]] = [("generic start", None)]
        # a cross-check starts from the neighbour's direct solution; a case the direct method
        # answers alone from the indirect answers of its warm-start cases first (measured on the
        # heating-limited case: 66 + ~25 IPOPT iterations from the unconstrained indirect pass,
        # 165 + ~20 from the unconstrained direct one), then from their direct solutions
        starts = (neighbours + generic + warm if self.case.indirect_applies
                  else warm + neighbours + generic)
        name = "direct (min peak Qdot)" if self.case.objective == "min_peak_qdot" else "direct"
        for label, g in starts:
            if self.ok(self.direct):
                return
            if label in self._direct_starts:
                continue
            self._direct_starts.add(label)
            self.tell("direct", f"direct collocation (IPOPT), {label}")
            sol = self.attempt("direct", name, label,
                               lambda g=g: _run_direct(self.problem, self.case, g))
            if sol is not None:
                self.direct = sol

    def direct_time_method(self) -> None:
        fn = self.runner.direct_time
        if fn is None:
            self.notes.append("direct time-domain transcription: not available "
                              "(aeroassist.solvers.direct_time is not there yet)")
            return
        if self.case.objective != "cost" or self.problem.limits.any:
            self.notes.append("direct time-domain transcription: not applicable (it imposes no "
                              "path limits and minimises the cost (30) only)")
            return
        # from the neighbouring weight's time-domain solution (its refined mesh: ~2 NLPs
        # instead of ~5); the first of a series from the energy-domain solution
        for ref in self.case.warm_from:
            r = self.runner.results.get(ref)
            if r is not None and self.ok(r.direct_time):
                g = r.direct_time
                self.tell("direct-time", f"direct collocation in the time domain, from {ref}")
                self.direct_time_solution = self.attempt(
                    "direct_time", "direct (time domain)",
                    f"from the time-domain solution of {ref}",
                    lambda g=g: _run_direct_time(fn, self.problem, g))
                if self.ok(self.direct_time_solution):
                    return
        g = self.indirect if self.ok(self.indirect) else self.direct
        self.tell("direct-time", "direct collocation in the time domain")
        self.direct_time_solution = self.attempt(
            "direct_time", "direct (time domain)",
            "from the energy-domain solution" if self.ok(g) else "generic start",
            lambda: _run_direct_time(fn, self.problem, g if self.ok(g) else None))


class _Deferred(Exception):
    """A case reached a start that needs a case of another lane (a fallback start: the
    homotopy from the unbounded case of the same weight); its lane stops there and the main
    process solves it, and the rest of that lane, once every lane is done."""


def study_lanes(cases: Sequence[StudyCase], workers: int) -> list[list[int]]:
    """The cases split into at most ``workers`` lanes that can be solved in parallel.

    Cases linked by a warm start or a heating reference (what every case's first tries use)
    share a lane; the homotopy starts (``continue_from``, a fallback tried only after the warm
    and direct starts failed) may cross lanes: a case that gets there is deferred (solved in the
    main process after every lane, with all results), so the outcome is that of the sequential
    study.  Lanes are balanced by their number of cases, the lane of the first case first;
    within a lane, cases keep the study's order.
    """
    parent = list(range(len(cases)))
    index = {c.name: i for i, c in enumerate(cases)}

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, c in enumerate(cases):
        hard = (*c.warm_from, *((c.qdot_fraction[0],) if c.qdot_fraction else ()))
        for ref in hard:
            a, b = root(i), root(index[ref])
            parent[max(a, b)] = min(a, b)
    chains: dict[int, list[int]] = {}
    for i in range(len(cases)):
        chains.setdefault(root(i), []).append(i)
    n = max(1, min(int(workers), len(chains)))
    lanes: list[list[int]] = [[] for _ in range(n)]
    for chain in sorted(chains.values(), key=lambda ch: (-len(ch), ch[0])):
        min(lanes, key=len).extend(chain)
    lanes = [sorted(lane) for lane in lanes if lane]
    lanes.sort(key=lambda lane: lane[0])
    return lanes


def _dumps(obj) -> bytes:
    """Pickle a case result (its compiled CasADi functions included)."""
    import pickle

    import casadi as ca

    with ca.global_pickle_context():
        return pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)


def _loads(blob: bytes):
    import pickle

    import casadi as ca

    with ca.global_unpickle_context():
        return pickle.loads(blob)


def _lane_main(blob: bytes, lane: list[int], queue, started_epoch: float) -> None:
    """A worker process: solve the cases ``lane`` of the pickled case list in order and send
    each result (and the progress events) to ``queue``; stop at a deferred case."""
    cases = _loads(blob)
    names = {cases[i].name for i in lane}
    started = time.perf_counter() - (time.time() - started_epoch)
    runner = _Runner(cases, lambda ev: queue.put(("progress", ev)), started=started,
                     elsewhere=frozenset(c.name for c in cases if c.name not in names))
    for i in lane:
        try:
            res = runner.run_case(i, cases[i])
        except _Deferred:
            break
        runner.results[cases[i].name] = res
        queue.put(("case", i, _dumps(res)))
    queue.put(("done", time.process_time()))


def run_study(
    cases: Sequence[StudyCase],
    *,
    progress: Callable[[StudyProgress], None] | None = None,
    on_case: Callable[[CaseResult], None] | None = None,
    workers: int = 1,
) -> StudyResult:
    """Solve every case (indirect, cross-checked by direct; see the module notes).

    Parameters
    ----------
    cases : sequence of StudyCase
        Unique names; a case may only reference (warm start, continuation, heating reference)
        cases before it.
    progress : callable, optional
        Called with a :class:`StudyProgress` at every stage of every case.
    on_case : callable, optional
        Called with each :class:`CaseResult` as soon as the case is done (e.g. to start drawing
        its figures while the next case is solved).
    workers : int
        Processes solving independent chains of cases at once (:func:`study_lanes`: the
        default study has two, the unbounded series with the heating-limited and the unbounded
        min-peak cases, and the bounded series with its min-peak case); 1 solves everything
        here, in order.  Every case is solved the same way and from the same starts either way
        (the results are those of the sequential study); with more than one lane, cases reach
        ``on_case`` and ``progress`` in the order they finish.  The lanes are "spawn"
        processes: a script that calls this with ``workers > 1`` needs the ``if __name__ ==
        "__main__":`` guard (without it the worker fails to start, and this process then
        solves that lane's cases itself, after its own).

    Returns
    -------
    StudyResult
        Every case, failed ones included (with their messages); ``timings`` has the wall time
        and the CPU seconds of the solves, per lane (``lane_cpu_s``: this process first) and in
        total (``solve_cpu_s``).
    """
    import datetime as _dt

    names: list[str] = []
    for c in cases:
        if not isinstance(c, StudyCase):
            raise ValueError("cases: each must be a StudyCase")
        if c.name in names:
            raise ValueError(f"case names must be unique: {c.name!r} appears twice")
        for ref in c.references:
            if ref not in names:
                raise ValueError(f"case {c.name}: references {ref!r}, which is not an earlier "
                                 "case of the study")
        names.append(c.name)
    if not names:
        raise ValueError("cases: the study has no case")
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers = {workers!r}: must be an integer >= 1")
    started = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    cpu0 = time.process_time()
    lanes = study_lanes(cases, workers)
    mine = lanes[0]
    runner = _Runner(cases, progress, elsewhere=frozenset(
        cases[i].name for lane in lanes[1:] for i in lane))
    pending: list[int] = []  # cases this process solves after the lanes (deferred ones)
    lane_cpu: list[float] = []
    procs, queue = [], None
    if len(lanes) > 1:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        queue = ctx.Queue()
        blob = _dumps(list(cases))
        epoch = time.time() - (time.perf_counter() - runner.started)
        procs = [ctx.Process(target=_lane_main, args=(blob, lane, queue, epoch), daemon=True)
                 for lane in lanes[1:]]
        for p in procs:
            p.start()
    running = len(procs)

    def take(block: bool) -> None:
        """Handle the workers' messages (wait for one if ``block``)."""
        nonlocal running
        import queue as _queue

        while running:
            try:
                msg = queue.get(timeout=1.0) if block else queue.get_nowait()
            except _queue.Empty:
                if block and not any(p.is_alive() for p in procs):
                    running = 0  # a worker died: its unsolved cases are solved here
                if not block:
                    return
                continue
            if msg[0] == "progress":
                if progress is not None:
                    progress(msg[1])
            elif msg[0] == "case":
                res = _loads(msg[2])
                runner.results[cases[msg[1]].name] = res
                if on_case is not None:
                    on_case(res)
            else:
                running -= 1
                lane_cpu.append(float(msg[1]))
            if block:
                return

    if procs and progress is not None:
        own = progress

        def forward(ev: StudyProgress) -> None:
            own(ev)
            take(block=False)

        runner.progress = forward
    for k, i in enumerate(mine):
        try:
            runner.results[cases[i].name] = runner.run_case(i, cases[i])
        except _Deferred:
            pending = mine[k:]
            break
        if on_case is not None:
            on_case(runner.results[cases[i].name])
        if procs:
            take(block=False)
    own_cpu = time.process_time() - cpu0
    while running:
        take(block=True)
    for p in procs:
        p.join(timeout=10.0)
    runner.progress = progress
    runner.elsewhere = frozenset()
    c1 = time.process_time()
    for i in sorted(set(pending) | {i for i in range(len(cases))
                                    if cases[i].name not in runner.results}):
        runner.results[cases[i].name] = runner.run_case(i, cases[i])
        if on_case is not None:
            on_case(runner.results[cases[i].name])
    own_cpu += time.process_time() - c1
    wall = time.perf_counter() - runner.started
    return StudyResult(
        cases=tuple(runner.results[n] for n in names),
        total_time_s=wall,
        started=started,
        direct_available=runner.direct_ok,
        direct_time_available=runner.direct_time is not None,
        timings={"solve_wall_s": wall, "solve_cpu_s": own_cpu + sum(lane_cpu),
                 "lanes": [[cases[i].name for i in lane] for lane in lanes],
                 "lane_cpu_s": [own_cpu, *lane_cpu]},
    )
