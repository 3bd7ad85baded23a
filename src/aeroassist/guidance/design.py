"""The guidance's offline product: the nominal optimal pass and the stored-trajectory table.

:func:`design` solves the problem's optimal pass (the report's unbounded case by default) with the
package's indirect solver, and, for the stored-trajectory law, the optimal passes at a set of
density biases (the report's "trajectories computed off-line and stored", §3), each warm-started
from its neighbour and verified in the time domain like every Solution.  The result,
:class:`GuidanceDesign`, holds only arrays, so it pickles small and ships to Monte Carlo workers;
it is cached on disk (:data:`~aeroassist.solvers.fast.CACHE_DIR`) under a key made of the
problem, the table's definition and the package's source, so a second run -- or a worker, or a
resumed run -- loads it instead of solving again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import math
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..models.atmosphere import PerturbedAtmosphere
from ..orbits import exit_delta_v2, final_orbit_altitude
from ..solvers import SolveError, Status, solve
from ..solvers._core import quiet_failures
from ..solvers.fast import CACHE_DIR

#: Density biases of the default stored table (the dispersion parameter of the table).
DEFAULT_TABLE_BIASES = (0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
#: Energies per stored trajectory (uniform in the nominal pass's time).
DEFAULT_TABLE_POINTS = 401
#: At least this many samples of the nominal pass (:func:`_dense`).
DENSE_POINTS = 6001

_SOURCE_PACKAGES = ("solvers", "ocp", "dynamics", "models")


@dataclass(frozen=True)
class StoredTable:
    """Optimal C_L(e) at a set of density biases, on one energy grid.

    ``biases`` (m,), ``e`` (n,) increasing from e1 to e2, ``C_L`` (m, n) -- row j is the
    optimal pass of the problem with the density multiplied by ``biases[j]``, flown from the
    nominal entry state.  ``peak_qdot_w_cm2`` (m,) and ``cost`` (m,) are those
    passes' figures.
    """

    biases: np.ndarray
    e: np.ndarray
    C_L: np.ndarray
    peak_qdot_w_cm2: np.ndarray
    cost: np.ndarray

    @property
    def storage_bytes(self) -> int:
        """On-board storage as 8-byte floats: the C_L values, the shared energy grid and the
        bias values."""
        return 8 * (self.C_L.size + self.e.size + self.biases.size)

    def weights(self, bias: float) -> tuple[int, float]:
        """Row j and weight w of ``bias``: the value is ``(1 - w) row_j + w row_j+1``, linear in
        log(bias); outside the table the end row (clamped)."""
        lb = np.log(self.biases)
        x = float(np.clip(math.log(bias), lb[0], lb[-1]))
        j = int(np.clip(np.searchsorted(lb, x, side="right") - 1, 0, lb.size - 2))
        return j, (x - lb[j]) / (lb[j + 1] - lb[j])


@dataclass(frozen=True)
class GuidanceDesign:
    """The nominal optimal pass as arrays, its figures, and (optionally) the stored table.

    ``e, t, V, gamma, p_V, p_gamma, C_L`` (n,) sample the nominal Solution (strictly increasing
    e); ``summary`` holds its scalar figures; ``fingerprint`` identifies the design (cache key).
    ``model`` is the energy model the pass was solved on and the guidance plans with when it is
    not ``problem`` (the rotating design, :func:`design` with ``rotating=True``): the same
    problem with the Earth-relative flow's dynamic-pressure factor in its density and the
    heating weight that goes with it; ``problem`` stays the truth's.
    """

    problem: object
    e: np.ndarray
    t: np.ndarray
    V: np.ndarray
    gamma: np.ndarray
    p_V: np.ndarray
    p_gamma: np.ndarray
    C_L: np.ndarray
    summary: dict
    fingerprint: str
    table: StoredTable | None = None
    meta: dict = field(default_factory=dict)
    model: object = None

    @property
    def plan_problem(self):
        """The energy model the guidance plans and estimates the density with (``model``, or
        ``problem`` when the design is not rotating)."""
        return self.problem if self.model is None else self.model

    @property
    def Z(self) -> np.ndarray:
        """(V, gamma, p_V, p_gamma) (4, n)."""
        return np.vstack([self.V, self.gamma, self.p_V, self.p_gamma])

    @property
    def exit_state(self) -> tuple[float, float]:
        """The nominal pass's exit speed (km/s) and flight-path angle (rad)."""
        return float(self.V[-1]), float(self.gamma[-1])

    @property
    def delta_v2_km_s(self) -> float:
        """The nominal ΔV2 (circularisation after the exit), km/s."""
        return float(self.summary["delta_v2_km_s"])


def _source_hash() -> str:
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256(__version__.encode())
    for pkg in _SOURCE_PACKAGES:
        for path in sorted((root / pkg).glob("*.py")):
            if path.name == "fast.py":  # the re-planner: not used by the design
                continue
            h.update(path.name.encode())
            h.update(path.read_bytes())
    for name in ("problem.py", "orbits.py", "guidance/design.py"):
        h.update((root / name).read_bytes())
    return h.hexdigest()[:16]


def problem_fingerprint(problem) -> str:
    """A stable hash of a problem (its pickle; the repr when it does not pickle)."""
    try:
        data = pickle.dumps(problem, protocol=4)
    except (pickle.PicklingError, TypeError, AttributeError):
        data = repr(problem).encode()
    return hashlib.sha256(data).hexdigest()[:16]


def _unique(e, *arrays):
    keep = np.concatenate([[True], np.diff(e) > 0])
    return (np.asarray(e)[keep], *(np.asarray(a)[keep] for a in arrays))


def _dense(sol, e, t, V, g, pV, pg, cl):
    """The samples at the solution's nodes and at :data:`DENSE_POINTS` energies uniform in e.

    The compiled engine's Solution has its (few hundred) collocation nodes only; the closed
    loop's nominal plan and grid are built from the design's samples, and from 416 nodes it
    fails where it did not from the 5,880-7,985 samples of collocation or multiple shooting
    (measured, full rotating truth, seed 1 sample 43: 32 of 33 re-plans failed and a skip-out,
    against 3 of 72 and an exit).  Between the nodes the values are the Solution's own
    interpolant (``extra["costate_of_e"]``: cubic Hermite through the TPBVP slopes) and the
    monotone cubic of t(e); at the nodes they are unchanged.
    """
    from scipy.interpolate import PchipInterpolator

    ct = sol.extra.get("costate_of_e")
    if ct is None or e.size >= DENSE_POINTS:
        return e, t, V, g, pV, pg, cl
    grid = np.union1d(e, np.linspace(e[0], e[-1], DENSE_POINTS))
    Z = ct(grid)
    at = np.searchsorted(grid, e)  # the nodes keep their values exactly
    Z[:, at] = np.vstack([V, g, pV, pg])
    c = np.asarray(ct.control(grid), float)
    c[at] = cl
    return grid, PchipInterpolator(e, t)(grid), Z[0], Z[1], Z[2], Z[3], c


def _from_solution(sol, problem, fingerprint, table=None) -> GuidanceDesign:
    tr = sol.trajectory
    e, t, V, g, pV, pg, cl = _dense(sol, *_unique(tr["e"], tr["t"], tr["V"], tr["gamma"],
                                                  tr["p_V"], tr["p_gamma"], tr["C_L"]))
    s = sol.summary()
    summary = {k: s[k] for k in ("cost", "flight_time_s", "min_altitude_km", "peak_qdot_w_cm2",
                                 "peak_load_g", "exit_V", "exit_gamma", "delta_v2_km_s",
                                 "C_L_min", "C_L_max")}
    summary["final_altitude_km"] = final_orbit_altitude(problem, s["exit_V"], s["exit_gamma"])
    summary["target_delta_v2_km_s"] = exit_delta_v2(problem)
    return GuidanceDesign(problem, e, t, V, g, pV, pg, cl, summary, fingerprint, table,
                          {"method": sol.method, "solve_time_s": sol.solve_time_s})


def _table(problem, nominal, biases, points) -> StoredTable:
    tr = nominal.trajectory
    e_n, t_n = _unique(tr["e"], tr["t"])
    grid = np.interp(np.linspace(t_n[0], t_n[-1], points), t_n, e_n)
    grid[0], grid[-1] = problem.e1, problem.e2
    biases = np.asarray(sorted(biases), float)
    rows, peaks, costs = [None] * biases.size, np.empty(biases.size), np.empty(biases.size)
    j0 = int(np.argmin(np.abs(np.log(biases))))
    order = list(range(j0, biases.size)) + list(range(j0 - 1, -1, -1))
    solved = {}
    for j in order:
        k = float(biases[j])
        if abs(k - 1.0) < 1e-12:
            sol = nominal
        else:
            q = problem.replace(atmosphere=PerturbedAtmosphere(problem.atmosphere,
                                                               density_bias=k))
            nb = j - 1 if j > j0 else j + 1
            sol = solve(q, guess=solved.get(nb, nominal))  # raises if it does not converge
        solved[j] = sol
        sched = sol.control_schedule()
        rows[j] = np.array([float(sched(x)) for x in grid])
        s = sol.summary()
        peaks[j], costs[j] = s["peak_qdot_w_cm2"], s["cost"]
    return StoredTable(biases, grid, np.vstack(rows), peaks, costs)




def rotating_model(problem, factor: float):
    """The energy model of ``problem`` as the vehicle flies it over the rotating Earth, to the
    order of a constant ``factor = (V_rel / V)^2``.

    The drag and lift are the Earth-relative flow's, ``rho V_rel^2 / 2`` (eqs. 12, 14, truth
    (1)-(6)), where the energy model has ``rho V^2 / 2``: the model's density is multiplied by
    ``factor``.  The heating term of the cost is ``c1 int qdot^2 dt`` (eq. 30) with the
    relative speed in (29), ``qdot^2 dt = 2 A^2 V_rel^4 / (V S_bar C_D) de`` (the drag's power
    on the inertial velocity is ``D V``), i.e. ``factor^2`` times the model's ``c1bar V^3 / C_D``
    (eq. 32): the same weights ratio is ``c2bar / factor^2`` (c2bar is a run-time parameter of
    the compiled engine, c1bar is not).  ``factor = 1`` returns ``problem``.
    """
    f = float(factor)
    if not 0.0 < f <= 10.0:
        raise ValueError(f"factor = {factor!r}: must be in (0, 10]")
    if f == 1.0:
        return problem
    return problem.replace(
        atmosphere=PerturbedAtmosphere(problem.atmosphere, density_bias=f)
    ).with_weights(c2bar=problem.cost.c2bar / (f * f))


def _rotating_design(problem, *, table_biases, table_points, cache, direct_fallback):
    """:func:`design` with ``rotating=True``: the design solved for the flow the vehicle sees."""
    from .truth import design_heating

    def factor(d):  # (V_rel/V)^2 at the Earth-relative heating peak of design d's pass
        h = design_heating(d)
        i = int(np.argmax(h.qdot_relative))
        return float((h.V_relative[i] / h.V[i]) ** 2)

    d0 = design(problem, cache=cache, direct_fallback=direct_fallback)  # the inertial pass
    f = factor(d0)
    model = rotating_model(problem, f)
    dm = design(model, table_biases=table_biases, table_points=table_points, cache=cache,
                direct_fallback=direct_fallback)
    fp = hashlib.sha256(f"{dm.fingerprint}|rotating".encode()).hexdigest()[:20]
    out = dataclasses.replace(dm, problem=problem, model=model, fingerprint=fp)
    # the factor on the rotating design's own pass: the fixed point's residual
    f1 = factor(out)
    out.meta.update(rotation_factor=f, rotation_factor_own_pass=f1)
    return out


def design(problem, *, table_biases=None, table_points: int = DEFAULT_TABLE_POINTS,
           cache: bool = True, direct_fallback: bool = False,
           rotating: bool = False) -> GuidanceDesign:
    """Solve the nominal optimal pass (and the stored table when ``table_biases`` is given).

    Parameters
    ----------
    problem : TransferProblem
        The design problem (e.g. ``TransferProblem.report_case(1.0)``, unbounded C_L).
    table_biases : sequence of float, optional
        Density biases of the stored trajectories (must include 1, the nominal); None: no table.
    table_points : int
        Energies per stored trajectory.
    cache : bool
        Load from / save to the disk cache.
    direct_fallback : bool
        When the indirect solve fails, take the direct method's pass (its NLP converged; the
        time-domain re-integration of its open-loop C_L(e) may miss the exit -- a bang-bang
        schedule, e.g. bank-angle control's plan, :mod:`.bank`) as the nominal, with its status
        and message in ``meta`` (for a closed loop, whose re-plans correct the miss).  Not with
        a table.
    rotating : bool
        Solve the design for the flow the vehicle sees over the rotating Earth (the full
        truth; ``problem.earth.rotation_rad_s``, nothing changes when it is 0): the energy model
        :func:`rotating_model` with the factor ``(V_rel/V)^2`` at the Earth-relative heating
        peak of the inertial design (:func:`~aeroassist.guidance.truth.design_heating`),
        ``model`` of the result; ``meta["rotation_factor"]`` is that factor and
        ``meta["rotation_factor_own_pass"]`` the same on the rotating design's own pass.

    Returns
    -------
    GuidanceDesign

    Raises
    ------
    SolveError
        If the nominal pass or a stored trajectory does not converge.
    """
    if table_biases is not None:
        tb = tuple(float(b) for b in table_biases)
        if len(tb) < 2 or any(not b > 0 for b in tb) or min(abs(b - 1.0) for b in tb) > 1e-12:
            raise ValueError(f"table_biases = {table_biases!r}: need >= 2 positive biases "
                             f"including 1")
        if int(table_points) != table_points or table_points < 8:
            raise ValueError(f"table_points = {table_points!r}: must be an integer >= 8")
    else:
        tb = None
    if rotating and problem.earth.rotation_rad_s != 0.0:
        return _rotating_design(problem, table_biases=table_biases, table_points=table_points,
                                cache=cache, direct_fallback=direct_fallback)
    # The energy model is posed in the orbit plane: the plane and the entry point on it
    # (problem.orbits' inclination, latitude, heading) change nothing it solves, so the solve is
    # keyed (and cached) without them; the design carries the whole problem and a fingerprint
    # that includes them (it keys the per-process guidance objects and Monte Carlo stores).
    planar = problem.replace(orbits=dataclasses.replace(
        problem.orbits, inclination_rad=0.0, entry_latitude_rad=0.0, entry_ascending=True))
    fb = "|direct-fallback" if direct_fallback else ""
    key = hashlib.sha256(
        f"{problem_fingerprint(planar)}|{tb}|{table_points}|{_source_hash()}{fb}".encode()
    ).hexdigest()[:20]
    fingerprint = key if planar == problem else hashlib.sha256(
        f"{key}|{problem_fingerprint(problem)}".encode()).hexdigest()[:20]
    path = CACHE_DIR / f"design_{key}.pkl"
    if cache and path.exists():
        try:
            with path.open("rb") as fh:
                d = pickle.load(fh)
            if isinstance(d, GuidanceDesign) and d.fingerprint == key:
                return d if planar == problem else dataclasses.replace(
                    d, problem=problem, fingerprint=fingerprint)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError):
            pass
    indirect = None
    with quiet_failures():
        nominal = solve(planar, throw=not direct_fallback or tb is not None)
        if not nominal.success:
            from ..solvers.direct import solve_direct

            indirect = nominal
            # the automatic guess of a bounded problem solved the direct method already and
            # ended with its verdict (RELAXED_CONTROL) when the indirect methods have no
            # extremal to converge to: that is the same pass, not solved a second time
            nominal = (indirect if indirect.method == "direct"
                       else solve_direct(planar, throw=False))
            # RELAXED_CONTROL: the optimum flies vertical lift between the bounds at the
            # bounds' drag (a chattering C_L) -- what a bank-angle vehicle flies by rolling
            if nominal.status not in (Status.SUCCESS, Status.VERIFICATION_FAILED,
                                      Status.RELAXED_CONTROL):
                raise SolveError(nominal)
        table = None if tb is None else _table(planar, nominal, tb, int(table_points))
    d = _from_solution(nominal, planar, key, table)
    if indirect is not None:  # the direct fallback: what failed and what the design is
        d.meta.update(status=int(nominal.status), message=nominal.message,
                      indirect_status=int(indirect.status), indirect_message=indirect.message)
    if cache:
        CACHE_DIR.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        pickle.dump(d, buf, protocol=4)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_bytes(buf.getvalue())
        tmp.replace(path)
    return d if planar == problem else dataclasses.replace(d, problem=problem,
                                                           fingerprint=fingerprint)
