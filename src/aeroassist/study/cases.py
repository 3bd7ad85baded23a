"""The study's cases: what each solves (problem, group, objective) and how (options)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from ..problem import PathLimits, TransferProblem

#: The study's groups of cases, in the order the report shows them, with their titles.
GROUPS: dict[str, str] = {
    "unbounded": "The report's study: C_L unbounded",
    "bounded": "Bounded control (not obtained in the report)",
    "heating": "Heating: unconstrained, heating-limited and the lowest attainable peak",
}

# =============================================================================================
# The specification of a case
# =============================================================================================
#: Starting points of the indirect method, tried in the order a case's options list them.
_INDIRECT_STARTS = ("warm", "automatic", "continuation", "direct")


@dataclass(frozen=True, slots=True)
class SolveOptions:
    """How a case is solved.

    Parameters
    ----------
    indirect : bool
        Solve by the indirect method (only for problems without path limits and with the cost
        (32) as the objective).
    direct : bool
        Solve by the direct method too (the cross-check, or the solution itself when the indirect
        method does not apply).
    warm_method : {"auto", "engine", "multiple-shooting", "collocation", "shooting"}
        Indirect method of warm starts (from another case, the direct solution or continuation).
        ``"auto"``: the compiled engine, with multiple shooting and then collocation if it does
        not converge (0.13-0.26 s CPU per warm solve of the study, verified, against
        0.56-0.72 s for multiple shooting; J the same to 4.1e-10 relative: benchmarks/README.md,
        "Session 5").
    scratch_method : {"auto", "collocation", "multiple-shooting", "shooting"}
        Indirect method of a solve from the automatic initial guess.
    nodes : int
        Multiple-shooting intervals.
    direct_mesh : int
        Initial mesh of the direct method (intervals).
    direct_tol : float
        Mesh-refinement tolerance of the direct method (relative change of the objective).
    time_domain_samples_per_s : float
        Resampling rate of the time-domain re-integration for the quadrature of the cost (30).
    indirect_starts : tuple of str
        Starting points of the indirect method, tried in this order until one converges:
        ``"warm"`` (the solutions of the case's ``warm_from`` cases), ``"automatic"`` (the
        automatic co-state search of :func:`~aeroassist.solvers.solve`), ``"continuation"``
        (homotopy from the ``continue_from`` cases) and ``"direct"`` (the direct solution's
        trajectory and multiplier co-states).  Every try is recorded.
    cl_trust : float
        The direct method's initial trust box ``|C_L| <= cl_trust`` for cases without C_L
        bounds (:class:`~aeroassist.solvers.direct.Direct`; it grows where the Hamiltonian's
        minimiser lies beyond it, up to ``cl_trust_max``).
    """

    indirect: bool = True
    direct: bool = True
    warm_method: str = "auto"
    scratch_method: str = "auto"
    nodes: int = 16
    direct_mesh: int = 60
    direct_tol: float = 1e-8
    time_domain_samples_per_s: float = 20.0
    indirect_starts: tuple[str, ...] = ("warm", "automatic", "continuation", "direct")
    cl_trust: float = 3.0

    def __post_init__(self) -> None:
        from ..solvers.api import METHODS
        from ..solvers.direct import Direct

        for name in ("warm_method", "scratch_method"):
            if getattr(self, name) not in METHODS:
                raise ValueError(f"{name} = {getattr(self, name)!r}: must be one of "
                                 + ", ".join(METHODS))
        bad = [s for s in self.indirect_starts if s not in _INDIRECT_STARTS]
        if bad or not self.indirect_starts:
            raise ValueError(f"indirect_starts = {self.indirect_starts!r}: use "
                             + ", ".join(_INDIRECT_STARTS))
        if int(self.nodes) < 1 or int(self.direct_mesh) < 2:
            raise ValueError("nodes must be >= 1 and direct_mesh >= 2")
        if not (math.isfinite(self.direct_tol) and self.direct_tol > 0):
            raise ValueError(f"direct_tol = {self.direct_tol!r}: must be > 0")
        cap = Direct().cl_trust_max
        if not (isinstance(self.cl_trust, (int, float)) and 0.0 < self.cl_trust <= cap):
            raise ValueError(f"cl_trust = {self.cl_trust!r}: must be in (0, {cap:g}] (the "
                             "direct method's largest trust box)")
        if not (math.isfinite(self.time_domain_samples_per_s)
                and self.time_domain_samples_per_s > 0):
            raise ValueError("time_domain_samples_per_s must be > 0")

    @classmethod
    def coarse(cls, **changes) -> SolveOptions:
        """Quick settings (a coarse direct mesh and tolerance), for smoke tests."""
        return cls(**{"direct_mesh": 30, "direct_tol": 1e-6, "time_domain_samples_per_s": 5.0,
                      **changes})


@dataclass(frozen=True)
class StudyCase:
    """One case of a study.

    Parameters
    ----------
    name : str
        Identifier, unique in a study, used in file names (letters, digits, ``-_.``).
    title : str
        What the case is, for people (e.g. ``"c2bar = 1.0, C_L in [-1, 1]"``).
    problem : TransferProblem
        The problem.  For a case with ``qdot_fraction`` its heating-rate limit is set when the
        study runs, from the reference case's solution.
    group : str
        The overlay group (a key of :data:`GROUPS`, or any other name).
    objective : {"cost", "min_peak_qdot"}
        Minimise J (32), or find the lowest peak heating rate of any admissible pass.
    options : SolveOptions
    warm_from : tuple of str
        Earlier cases whose indirect solutions may warm-start this one, tried in order.
    continue_from : tuple of str
        Earlier cases whose indirect solutions may be continued (homotopy) to this one.
    qdot_fraction : (str, float), optional
        ``(reference case, fraction)``: the heating-rate limit is ``fraction`` times the peak
        heating rate of the reference case's solution.
    """

    name: str
    title: str
    problem: TransferProblem
    group: str = "unbounded"
    objective: str = "cost"
    options: SolveOptions = field(default_factory=SolveOptions)
    warm_from: tuple[str, ...] = ()
    continue_from: tuple[str, ...] = ()
    qdot_fraction: tuple[str, float] | None = None

    def __post_init__(self) -> None:
        if not self.name or not all(c.isalnum() or c in "-_." for c in self.name):
            raise ValueError(f"case name {self.name!r}: use letters, digits and -_. only")
        if self.objective not in ("cost", "min_peak_qdot"):
            raise ValueError(f"case {self.name}: objective = {self.objective!r}: must be "
                             "'cost' or 'min_peak_qdot'")
        if not isinstance(self.problem, TransferProblem):
            raise ValueError(f"case {self.name}: problem must be a TransferProblem")
        if self.qdot_fraction is not None:
            _, frac = self.qdot_fraction
            if not (isinstance(frac, (int, float)) and 0.0 < frac and math.isfinite(frac)):
                raise ValueError(f"case {self.name}: qdot_fraction {frac!r} must be > 0")
        if self.options.indirect and not self.indirect_applies:
            raise ValueError(
                f"case {self.name}: the indirect method does not handle path limits or the "
                "min-max objective; set options=SolveOptions(indirect=False)")
        if not (self.options.indirect or self.options.direct):
            raise ValueError(f"case {self.name}: no method selected (indirect and direct off)")

    @property
    def indirect_applies(self) -> bool:
        """True when the indirect method solves this case (no path limits, cost objective)."""
        return (self.objective == "cost" and not self.problem.limits.any
                and self.qdot_fraction is None)

    @property
    def references(self) -> tuple[str, ...]:
        """The cases this one starts from or takes its heating limit from."""
        refs = (*self.warm_from, *self.continue_from)
        return refs + ((self.qdot_fraction[0],) if self.qdot_fraction else ())


def _weight_label(c2: float) -> str:
    return f"{c2:.1f}" if float(c2).is_integer() or round(c2, 1) == c2 else f"{c2:g}"


def _bounds_label(bounds: tuple[float, float] | None) -> str:
    if bounds is None:
        return "C_L unbounded"
    return f"C_L in [{bounds[0]:g}, {bounds[1]:g}]"


def default_cases(
    base: TransferProblem | None = None,
    *,
    c2_values: Sequence[float] = (2.0, 1.0, 0.6, 0.0),
    cl_bounds: tuple[float, float] | None = None,
    qdot_fraction: float = 0.9,
    groups: Sequence[str] = tuple(GROUPS),
    options: SolveOptions | None = None,
) -> list[StudyCase]:
    """The cases of the default study on ``base`` (the report's problem by default).

    Parameters
    ----------
    base : TransferProblem, optional
        Everything but the weights ``c2bar``, the control bounds and the path limits comes from
        it.  Its ``c2bar`` is the reference weight of the heating cases (1.0 for the report's
        case) and is added to ``c2_values`` if missing.
    c2_values : sequence of float
        The drag weights of the parametric series (the report's 2.0, 1.0, 0.6, 0.0), with the
        ``c1bar`` of ``base``.
    cl_bounds : (float, float), optional
        The control bounds of the bounded cases; default: those of ``base`` if it has any, else
        ``(-1, 1)``.
    qdot_fraction : float
        The heating-limited case limits Qdot to this fraction of the peak of the unconstrained
        reference case; a heating-rate limit in ``base.limits`` is used instead when given.
    groups : sequence of str
        Which groups of :data:`GROUPS` to include (``"heating"`` brings in the unbounded
        reference case it depends on).
    options : SolveOptions, optional
        The solve options of every case (the indirect switch is set per case).

    Returns
    -------
    list of StudyCase
        In an order where every case comes after those it references.

    Notes
    -----
    The parametric series are solved without path limits (the indirect method does not handle
    them); the other limits of ``base`` (load factor, dynamic pressure, minimum altitude) apply
    to the heating cases.
    """
    base = TransferProblem.report_case() if base is None else base
    unknown = [g for g in groups if g not in GROUPS]
    if unknown:
        raise ValueError(f"groups: unknown {', '.join(unknown)}; the groups are "
                         + ", ".join(GROUPS))
    if not 0.0 < qdot_fraction:
        raise ValueError(f"qdot_fraction = {qdot_fraction!r}: must be > 0")
    opts = SolveOptions() if options is None else options
    weights = [float(c) for c in c2_values]
    if not weights and "heating" not in groups:
        raise ValueError("c2_values: give at least one weight")
    ref_c2 = float(base.cost.c2bar)
    if "heating" in groups and ref_c2 not in weights:
        weights.append(ref_c2)
        weights.sort(reverse=True)
    if cl_bounds is None:
        b = base.cl_bounds
        cl_bounds = b if b is not None else (-1.0, 1.0)
    lo, hi = (float(cl_bounds[0]), float(cl_bounds[1]))
    unlimited = base.replace(limits=PathLimits()).with_cl_bounds(None, None)
    series_opts = dataclasses.replace(opts, indirect=True)
    # The bounded series: a warm start from the previous weight; else the direct solution of
    # the same case (from its generic start) as the starting trajectory and co-states, which is
    # ~50x faster than the homotopy from the unbounded solution (the next resort).
    bounded_opts = dataclasses.replace(
        series_opts, indirect_starts=("warm", "direct", "continuation", "automatic"))
    direct_opts = dataclasses.replace(opts, indirect=False, direct=True)
    cases: list[StudyCase] = []
    with_unbounded = "unbounded" in groups or "heating" in groups
    unbounded_names: dict[float, str] = {}
    if with_unbounded:
        previous: list[str] = []
        unbounded_weights = weights if "unbounded" in groups else [ref_c2]
        for c2 in unbounded_weights:
            name = f"unbounded-c2-{_weight_label(c2)}"
            cases.append(StudyCase(
                name=name, title=f"c2bar = {_weight_label(c2)}, C_L unbounded",
                problem=unlimited.with_weights(c2bar=c2),
                group="unbounded" if "unbounded" in groups else "heating",
                options=series_opts, warm_from=tuple(previous[-1:]),
            ))
            unbounded_names[c2] = name
            previous.append(name)
    if "bounded" in groups:
        previous = []
        for c2 in weights:
            name = f"bounded-c2-{_weight_label(c2)}"
            cont = (unbounded_names[c2],) if c2 in unbounded_names else ()
            cases.append(StudyCase(
                name=name, title=f"c2bar = {_weight_label(c2)}, C_L in [{lo:g}, {hi:g}]",
                problem=unlimited.with_weights(c2bar=c2).with_cl_bounds(lo, hi),
                group="bounded", options=bounded_opts, warm_from=tuple(previous[-1:]),
                continue_from=cont,
            ))
            previous.append(name)
    if "heating" in groups:
        other = dataclasses.replace(base.limits, qdot_max_w_cm2=None)
        ref = unbounded_names[ref_c2]
        qmax = base.limits.qdot_max_w_cm2
        peak_base = unlimited.with_weights(c2bar=ref_c2).replace(limits=other)
        if qmax is None:
            title = (f"c2bar = {_weight_label(ref_c2)}, C_L unbounded, Qdot <= "
                     f"{100 * qdot_fraction:g} % of the unconstrained peak")
            heated, frac = peak_base, (ref, float(qdot_fraction))
        else:
            title = f"c2bar = {_weight_label(ref_c2)}, C_L unbounded, Qdot <= {qmax:g} W/cm^2"
            heated = peak_base.replace(limits=dataclasses.replace(other, qdot_max_w_cm2=qmax))
            frac = None
        cases.append(StudyCase(
            name=f"heating-limited-c2-{_weight_label(ref_c2)}", title=title, problem=heated,
            group="heating", options=direct_opts, qdot_fraction=frac, warm_from=(ref,),
        ))
        cases.append(StudyCase(
            name="min-peak-qdot-unbounded", title="lowest peak Qdot, C_L unbounded",
            problem=peak_base, group="heating", objective="min_peak_qdot", options=direct_opts,
            warm_from=(ref,),
        ))
        bounded_ref = f"bounded-c2-{_weight_label(ref_c2)}"
        cases.append(StudyCase(
            name="min-peak-qdot-bounded", title=f"lowest peak Qdot, C_L in [{lo:g}, {hi:g}]",
            problem=peak_base.with_cl_bounds(lo, hi), group="heating",
            objective="min_peak_qdot", options=direct_opts,
            warm_from=(bounded_ref,) if "bounded" in groups else (),
        ))
    return cases
