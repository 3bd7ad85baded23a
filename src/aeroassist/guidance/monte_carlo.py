"""Monte Carlo over dispersions on Dask, with a store that an interrupted run resumes from.

Sample ``i`` of a run with ``seed`` flies the dispersion drawn from
``numpy.random.default_rng([seed, i])`` (:func:`~aeroassist.guidance.dispersions.sample_rng`):
nothing depends on which worker flies it or when, so the stored samples are bit-identical
whatever the engine.  Engines (:func:`run_montecarlo`):

* ``"inprocess"`` -- a plain loop in this process (the default for one worker);
* ``"local"`` -- a ``dask.distributed.LocalCluster`` of ``workers`` processes with one thread
  each (the default for more than one worker);
* ``"cluster"`` -- an existing ``dask.distributed`` scheduler at ``scheduler`` (an address).

Every engine runs the same function, :func:`fly_sample`.  The heavy objects (the compiled
re-planner, the nominal plan) are built once per worker process and cached
(:func:`~aeroassist.guidance.laws.context`); the design (arrays only) is scattered to the
workers once.  The client writes each sample to the :class:`~.store.SampleStore` as it finishes.

Faults:

* a flight that raises is stored with outcome ``"error"`` and its message (:data:`ERROR`), is
  counted in the statistics, and the run goes on;
* a Dask worker that dies (killed, out of memory) loses the samples it was flying; the scheduler
  gives them to another worker, and the client stores each index once.  A sample that has
  killed ``distributed.scheduler.allowed-failures`` + 1 workers is stored as an ``"error"``
  (``KilledWorker``);
* a scheduler that does not answer within :data:`CONNECT_TIMEOUT_S` is a :class:`SchedulerError`
  (one line; the CLI exits 2).  Any other loss of the cluster mid-run is a ``RuntimeError``
  naming it; the samples stored so far are kept and ``--resume`` continues.

Dask's own log lines (worker deaths, restarts, reconnections) go to ``dask.log`` next to the
store, never to the terminal.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .design import GuidanceDesign
from .dispersions import DispersionModel
from .store import SampleStore, error_row, row_from_result
from .truth import OUTCOMES, TruthSettings, design_heating, fly

ENGINES = ("inprocess", "local", "cluster")
#: The outcome of a flight that failed: it raised, or killed every worker that flew it.
ERROR = "error"
#: The outcomes a store holds: the truth simulation's and :data:`ERROR`.
STORED_OUTCOMES = (*OUTCOMES, ERROR)
#: Error messages listed in montecarlo.json (all are counted; every one is in the store).
LISTED_ERRORS = 20
#: Seconds to wait for a scheduler to answer (distributed's default is 30).
CONNECT_TIMEOUT_S = 10.0
#: Loggers that dask.distributed gives a stderr handler (distributed.config.initialize_logging),
#: and asyncio's, which a cluster shutting down may write to.
_DASK_LOGGERS = ("distributed", "tornado", "bokeh", "asyncio")
#: Metrics with statistics in montecarlo.json (over the samples where they are finite).
METRICS = ("exit_V_error", "exit_gamma_error", "delta_v2_km_s", "delta_v2_error_km_s",
           "apogee_altitude_km", "peak_qdot_w_cm2", "peak_load_g", "min_altitude_km",
           "max_abs_C_L", "flight_time_s", "exit_inclination_error_deg", "reversals")
#: |dV2 - nominal dV2| of a good pass, km/s (the issue's 20 m/s).
DV2_TOLERANCE_KM_S = 0.020
#: The heating-rate limit the report quotes, W/cm^2.
QDOT_LIMIT_W_CM2 = 100.0
#: Peak heating of a good pass relative to the design's (the issue's 1.1 x), the design's as the
#: vehicle sees it (:func:`heating_reference`).
QDOT_DESIGN_RATIO = 1.1
#: |exit inclination - the orbit plane's| of a good pass, deg (the issue's 0.05 deg).
INCLINATION_TOLERANCE_DEG = 0.05


@dataclass(frozen=True)
class MonteCarloSpec:
    """Everything a worker needs to fly sample ``i`` (picklable, arrays only)."""

    design: GuidanceDesign
    law: object
    dispersions: DispersionModel
    seed: int
    settings: TruthSettings = field(default_factory=TruthSettings)

    def definition(self) -> dict:
        """The run's definition as stored in (and checked against) the store."""
        s = self.settings
        return {
            "law": self.law.describe(),
            "seed": int(self.seed),
            "dispersions": self.dispersions.as_dict(),
            "truth": {"model": s.model, "floor_altitude_km": s.floor_altitude_km,
                      "skip_margin_km_s": s.skip_margin_km_s, "t_max_s": s.t_max_s,
                      "rtol": s.rtol, "atol": s.atol, "max_step_s": s.max_step_s,
                      "trajectory_step_s": s.trajectory_step_s,
                      **({} if s.control is None else {"control": s.control.describe()})},
            "design": self.design.fingerprint,
        }


class SchedulerError(OSError):
    """The dask.distributed scheduler cannot be reached (or the address is not one)."""


def fly_sample(spec: MonteCarloSpec, index: int) -> tuple[dict, dict]:
    """Fly sample ``index`` of the run; returns its ``samples`` and ``timings`` rows.

    A flight that raises is returned as an ``"error"`` row with the exception's message: one
    flight's failure is that sample's outcome, not the run's end.
    """
    dispersion = spec.dispersions.sample_index(spec.seed, index)
    started = time.perf_counter()
    try:
        result = fly(spec.design, spec.law, dispersion, settings=spec.settings)
    except Exception as exc:  # any failure of the flight is recorded, see above
        return error_row(index, dispersion, _message(exc), time.perf_counter() - started)
    return row_from_result(index, result)


def _message(exc: BaseException) -> str:
    """One line naming the exception; memory addresses (CasADi's "Function interval (0x...)")
    are masked so that the stored row does not depend on the process that flew it."""
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    text = re.sub(r"0x[0-9a-fA-F]+", "0x...", text)
    return text if len(text) <= 500 else text[:497] + "..."


@dataclass(frozen=True)
class Progress:
    """Progress of a run: samples done (this session and stored before), rate, remaining time."""

    done: int
    total: int
    resumed: int
    elapsed_s: float

    @property
    def rate(self) -> float:
        """Samples per second in this session."""
        new = self.done - self.resumed
        return new / self.elapsed_s if self.elapsed_s > 0 and new > 0 else math.nan

    @property
    def remaining_s(self) -> float:
        """Estimated time to the end of the run at this session's rate, s (NaN before a rate)."""
        r = self.rate
        return (self.total - self.done) / r if r and math.isfinite(r) else math.nan


def run_montecarlo(
    spec: MonteCarloSpec,
    samples: int,
    store_path,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    engine: str | None = None,
    resume: bool = False,
    progress: Callable[[Progress], None] | None = None,
) -> dict:
    """Fly samples ``0 .. samples-1`` and store them; return the statistics of the stored run.

    Parameters
    ----------
    spec : MonteCarloSpec
    samples : int
        Number of samples.
    store_path : str or Path
        The SQLite store (created; with ``resume`` an existing run is continued).
    workers : int
        Worker processes of the local cluster.
    scheduler : str, optional
        Address of a ``dask.distributed`` scheduler (engine ``"cluster"``).
    engine : {"inprocess", "local", "cluster"}, optional
        Default: ``"cluster"`` with a scheduler, else ``"inprocess"`` for one worker and
        ``"local"`` for more.
    resume : bool
        Skip the samples already stored (the definition must match).
    progress : callable, optional
        Called with a :class:`Progress` after each sample.

    Returns
    -------
    dict
        :func:`statistics` of the stored samples (a flight that failed is a sample with
        outcome :data:`ERROR`, counted in ``error_fraction`` and ``error_count``).

    Raises
    ------
    SchedulerError
        The scheduler did not answer within :data:`CONNECT_TIMEOUT_S`.
    RuntimeError
        The cluster failed otherwise mid-run; the samples stored so far are kept.
    StoreError
        The store holds another run, or this one without ``resume``.
    """
    if int(samples) != samples or samples < 1:
        raise ValueError(f"samples = {samples!r}: must be an integer >= 1")
    if int(workers) != workers or workers < 1:
        raise ValueError(f"workers = {workers!r}: must be an integer >= 1")
    if engine is None:
        engine = "cluster" if scheduler else ("inprocess" if workers == 1 else "local")
    if engine not in ENGINES:
        raise ValueError(f"engine = {engine!r}: must be one of {', '.join(ENGINES)}")
    if engine == "cluster" and not scheduler:
        raise ValueError("engine 'cluster' needs a scheduler address")
    with SampleStore(store_path, spec.definition(), resume=resume) as store:
        done = store.indices()
        pending = [i for i in range(int(samples)) if i not in done]
        resumed = len([i for i in done if i < samples])
        started = time.perf_counter()
        count = resumed

        def report():
            if progress is not None:
                progress(Progress(count, int(samples), resumed, time.perf_counter() - started))

        report()
        if engine == "inprocess":
            for i in pending:
                row, timing = fly_sample(spec, i)
                store.write(row, timing)
                count += 1
                report()
        else:
            log = Path(store_path).with_name("dask.log")
            with contextlib.closing(_dask_results(spec, pending, workers, scheduler, engine,
                                                  log)) as results:
                for row, timing in results:
                    store.write(row, timing)
                    count += 1
                    report()
        return statistics(store, spec, samples)


@contextlib.contextmanager
def dask_logs(path=None):
    """Send dask.distributed's log lines to the file ``path`` (appended), or nowhere with
    ``None``, instead of stderr; the loggers are restored on exit."""
    import distributed  # noqa: F401 -- its import installs the stderr handlers replaced here

    if path is None:
        handler: logging.Handler = logging.NullHandler()
    else:
        handler = logging.FileHandler(path, mode="a", encoding="utf-8", delay=True)
        handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s "
                                               "%(message)s"))
    saved = []
    for name in list(logging.root.manager.loggerDict):
        if name.split(".")[0] in _DASK_LOGGERS:
            lg = logging.getLogger(name)
            if lg.handlers or name in _DASK_LOGGERS:
                saved.append((lg, lg.handlers[:], lg.propagate))
                lg.handlers[:] = [handler]
                lg.propagate = False
    try:
        yield
    finally:
        for lg, handlers, propagate in saved:
            lg.handlers[:] = handlers
            lg.propagate = propagate
        handler.close()


def connect(scheduler: str, *, timeout_s: float = CONNECT_TIMEOUT_S):
    """A ``dask.distributed.Client`` of the scheduler at ``scheduler``.

    Raises
    ------
    SchedulerError
        No scheduler answered within ``timeout_s`` (or the address is not one); one line.
    """
    from dask.distributed import Client
    from distributed.comm import parse_address
    from distributed.comm.registry import get_backend

    try:
        get_backend(parse_address(scheduler)[0])
    except (ValueError, TypeError) as exc:
        raise SchedulerError(f"--scheduler {scheduler}: not a dask scheduler address "
                             f"({' '.join(str(exc).split())})") from None
    _probe_tcp(scheduler, timeout_s)
    try:
        return Client(scheduler, timeout=timeout_s, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        root = exc
        while root.__cause__ is not None:  # e.g. the ConnectionRefusedError behind the timeout
            root = root.__cause__
        text = " ".join(str(root).split())
        why = (f" ({type(root).__name__}{': ' + text if text else ''})" if root is not exc
               else "")
        raise SchedulerError(f"--scheduler {scheduler}: no dask scheduler answered within "
                             f"{timeout_s:g} s{why}") from None


def _probe_tcp(scheduler: str, timeout_s: float) -> None:
    """A refused TCP connection is said as such at once: dask's Client retries until its
    timeout, and what it reports then depends on the machine's load (a CancelledError under
    load, measured, instead of the ConnectionRefusedError behind it)."""
    import socket

    from distributed.comm import get_address_host_port, parse_address

    if parse_address(scheduler)[0] not in ("tcp", "tls"):
        return
    try:
        host, port = get_address_host_port(scheduler)
        socket.create_connection((host, port), timeout=timeout_s).close()
    except ConnectionRefusedError as exc:
        text = " ".join(str(exc).split())
        raise SchedulerError(f"--scheduler {scheduler}: no dask scheduler answered within "
                             f"{timeout_s:g} s (ConnectionRefusedError: {text})") from None
    except (OSError, ValueError):
        return  # anything else: dask's own connection attempt decides and says why


def check_scheduler(scheduler: str, *, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Connect to the scheduler and disconnect (to fail before any work); see :func:`connect`."""
    with dask_logs(None):
        connect(scheduler, timeout_s=timeout_s).close()


def _identity(x):
    return x


def _dask_results(spec, pending, workers, scheduler, engine, log_path):
    """Yield (row, timing) of ``pending`` samples as the Dask workers finish them, each index
    once (a sample recomputed after a worker died is not yielded twice)."""
    if not pending:
        return
    from dask.distributed import LocalCluster, as_completed
    from distributed.scheduler import KilledWorker

    with dask_logs(log_path):
        cluster = None
        if engine == "local":
            cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = connect(cluster.scheduler_address)
        else:
            client = connect(scheduler)
        futures = {}
        try:
            # The spec as a task, not scattered data: a task's result that died with its
            # worker is recomputed, scattered data would be lost for good.
            tag = uuid.uuid4().hex
            spec_f = client.submit(_identity, spec, key=f"aeroassist-spec-{tag}")
            futures = {client.submit(fly_sample, spec_f, i, key=f"aeroassist-sample-{i}-{tag}"):
                       i for i in pending}
            seen = set()
            for fut in as_completed(futures, loop=client.loop):
                i = futures[fut]
                if i in seen:
                    continue
                try:
                    out = fut.result()
                except KilledWorker as exc:
                    out = error_row(i, spec.dispersions.sample_index(spec.seed, i),
                                    _message(exc))
                except Exception as exc:  # the cluster failed, not a flight
                    raise RuntimeError(f"dask: sample {i}: {_message(exc)}; the samples stored "
                                       f"so far are kept (--resume continues; dask's log: "
                                       f"{log_path})") from None
                seen.add(i)
                fut.release()
                yield out
        finally:
            if futures:
                client.cancel(list(futures))
            client.close()
            if cluster is not None:
                cluster.close()


def _stats(values) -> dict:
    v = np.asarray([x for x in values if math.isfinite(x)], float)
    if v.size == 0:
        return {"n": 0, "mean": None, "std": None, "p1": None, "p99": None, "p99_abs": None,
                "min": None, "max": None}
    return {"n": int(v.size), "mean": float(np.mean(v)), "std": float(np.std(v)),
            "p1": float(np.percentile(v, 1)), "p99": float(np.percentile(v, 99)),
            "p99_abs": float(np.percentile(np.abs(v), 99)), "min": float(np.min(v)),
            "max": float(np.max(v))}


def statistics(store: SampleStore, spec: MonteCarloSpec, samples: int | None = None) -> dict:
    """The run's figures (montecarlo.json): fractions of outcomes, statistics per metric, the
    guidance updates (count, failures, iterations, wall time) and the law's storage cost."""
    rows = [r for r in store.rows() if samples is None or r["idx"] < samples]
    n = len(rows)
    out: dict = {
        "law": spec.law.name,
        # what was flown: bank control's closed loop is its corrector (BankControl.law_options)
        "law_options": (spec.law.describe() if spec.settings.control is None
                        else spec.settings.control.law_options(spec.law)),
        "samples": n,
        "seed": int(spec.seed),
        "dispersions": spec.dispersions.as_dict(),
        "truth_model": spec.settings.model,
        "nominal": {k: spec.design.summary[k] for k in ("exit_V", "exit_gamma", "delta_v2_km_s",
                                                        "peak_qdot_w_cm2", "peak_load_g",
                                                        "final_altitude_km")},
    }
    for o in STORED_OUTCOMES:
        out[f"{o}_fraction"] = sum(r["outcome"] == o for r in rows) / n if n else math.nan
    errors = [r for r in rows if r["outcome"] == ERROR]
    out["error_count"] = len(errors)
    out["errors"] = [{"sample": r["idx"], "message": r["message"]}
                     for r in errors[:LISTED_ERRORS]]
    good = [r for r in rows if r["outcome"] == "exit"
            and abs(r["delta_v2_error_km_s"]) <= DV2_TOLERANCE_KM_S]
    out["dv2_within_20ms_fraction"] = len(good) / n if n else math.nan
    out["qdot_under_100_fraction"] = (sum(r["peak_qdot_w_cm2"] < QDOT_LIMIT_W_CM2 for r in rows)
                                      / n if n else math.nan)
    out.update(heating_reference(spec))
    q_design = out[out["qdot_reference"]]
    out["qdot_within_110pct_fraction"] = (sum(r["peak_qdot_w_cm2"] <= QDOT_DESIGN_RATIO
                                              * q_design for r in rows) / n if n else math.nan)
    out["inclination_within_005deg_fraction"] = (
        sum(r["outcome"] == "exit" and abs(r["exit_inclination_error_deg"])
            <= INCLINATION_TOLERANCE_DEG for r in rows) / n if n else math.nan)
    for m in METRICS:
        out[m] = _stats([r[m] for r in rows])
    times = store.update_times()
    updates = sum(r["updates"] for r in rows)
    failed = sum(r["failed_updates"] for r in rows)
    out["guidance_updates"] = {
        "count": int(updates),
        "failed": int(failed),
        "failed_fraction": failed / updates if updates else None,
        "iterations_per_update": (sum(r["update_iterations"] for r in rows) / updates
                                  if updates else None),
        "median_time_s": float(np.median(times)) if times.size else None,
        "p90_time_s": float(np.percentile(times, 90)) if times.size else None,
        "max_time_s": float(np.max(times)) if times.size else None,
    }
    walls = store.wall_times()
    out["wall_time_per_flight_s"] = float(np.mean(walls)) if walls.size else None
    table = spec.design.table
    if spec.law.name == "stored" and table is not None:
        out["storage_bytes"] = table.storage_bytes
    out.update(world(spec))
    add_wilson_intervals(out, n)
    return out


def heating_reference(spec: MonteCarloSpec) -> dict:
    """The design's peak heating rate the flights' peaks are held against (<= 1.1 x).

    ``design_peak_qdot_inertial_w_cm2`` is the design's own figure: (29) at the inertial speed
    of the energy model, posed in the non-rotating orbit plane.
    ``design_peak_qdot_relative_w_cm2`` is the design's pass as the vehicle sees it, (29) at
    the speed relative to the truth's atmosphere (:func:`~.truth.design_heating`; the planar
    truth and a zero rotation rate do not rotate: there it is the inertial figure, exactly).
    ``qdot_reference`` names the one the ratio uses: the relative one -- the truth's heating
    is the Earth-relative flow's, and over the rotating Earth the inertial figure is not what
    a flight of the design heats (retrograde 1.171 x it, prograde 0.847 x).  With the full
    truth the CLI flies the rotating design (``design(..., rotating=True)``), solved for that
    flow: its relative figure is its own prediction (the inertial one is its model's).
    """
    inertial = float(spec.design.summary["peak_qdot_w_cm2"])
    omega = 0.0 if spec.settings.model == "planar" else None
    relative = design_heating(spec.design, omega=omega).peak_relative_w_cm2
    return {"design_peak_qdot_inertial_w_cm2": inertial,
            "design_peak_qdot_relative_w_cm2": relative,
            "qdot_reference": "design_peak_qdot_relative_w_cm2"}


def world(spec: MonteCarloSpec) -> dict:
    """What the flights were flown in: the frame of the exit figures (the guidance's inertial
    frame; the planar truth does not rotate), the control and the navigation."""
    nav = getattr(spec.dispersions, "nav", None)
    return {"frame": "inertial", "control": spec.settings.control_name,
            "nav": "perfect" if nav is None else {"errors": nav.as_dict()}}


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial fraction k/n (95 % for the default z).

    ``(p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)``: unlike the normal
    approximation it stays inside [0, 1] and is not empty at k = 0 or k = n (40 of 40 gives
    [0.912, 1]).
    """
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    z2 = z * z
    centre = p + z2 / (2 * n)
    half = z * math.sqrt(p * (1.0 - p) / n + z2 / (4 * n * n))
    d = 1.0 + z2 / n
    return max(0.0, (centre - half) / d), min(1.0, (centre + half) / d)


def add_wilson_intervals(out: dict, n: int) -> None:
    """Add ``<name>_ci95 = [lo, hi]`` beside every ``<name>_fraction`` of ``out`` (over ``n``
    samples) and beside the failed fraction of the guidance updates."""
    for key in [k for k in out if k.endswith("_fraction")]:
        f = out[key]
        if isinstance(f, float) and math.isfinite(f):
            out[f"{key}_ci95"] = list(wilson_interval(round(f * n), n))
    g = out.get("guidance_updates", {})
    if g.get("count"):
        g["failed_fraction_ci95"] = list(wilson_interval(int(g["failed"]), int(g["count"])))
