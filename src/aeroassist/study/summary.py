"""The study's JSON-ready summary (``summary.json``: the numbers of the report's tables)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..solvers.result import Solution
from .results import (
    CROSS_CHECK_RTOL,
    NUMBER_FIELDS,
    TIME_DOMAIN_RTOL,
    CaseResult,
    StudyResult,
    _opt,
)


def case_summary(result: CaseResult) -> dict[str, Any]:
    """The JSON-ready record of a case (the numbers of the report's tables and more)."""
    case = result.case
    pr = result.problem
    bounds = pr.cl_bounds

    def sol_record(sol: Solution | None) -> dict[str, Any] | None:
        if sol is None:
            return None
        rec: dict[str, Any] = {
            "success": bool(sol.success), "status": int(sol.status), "message": sol.message,
            "method": sol.method, "J": _opt(sol.cost), "iterations": int(sol.nit),
            "function_evaluations": int(sol.nfev), "solve_time_s": float(sol.solve_time_s),
            "residuals": {k: _opt(v) for k, v in sol.residuals.items()},
        }
        ver = {k: (bool(v) if isinstance(v, (bool, np.bool_)) else _opt(v))
               for k, v in (sol.verification or {}).items()
               if isinstance(v, (bool, np.bool_, int, float, np.floating))}
        rec["verification"] = ver
        if "constraints" in sol.extra:
            rec["constraints"] = sol.extra["constraints"]
        if "min_peak_qdot_w_cm2" in sol.extra:
            rec["min_peak_qdot_w_cm2"] = _opt(sol.extra["min_peak_qdot_w_cm2"])
        return rec

    return {
        "name": case.name,
        "title": case.title,
        "group": case.group,
        "objective": case.objective,
        "success": result.success,
        "status": "converged" if result.success else "FAILED",
        "message": result.message,
        "method": result.primary_method,
        "c1bar": pr.cost.c1bar,
        "c2bar": pr.cost.c2bar,
        "cl_bounds": None if bounds is None else [_opt(bounds[0]), _opt(bounds[1])],
        "limits": {k: v for k, v in dataclasses.asdict(pr.limits).items() if v is not None},
        "numbers": result.numbers(),
        "cross_check": result.cross_check(),
        "indirect": sol_record(result.indirect),
        "direct": sol_record(result.direct),
        "direct_time": sol_record(result.direct_time),
        "time_domain": {k: {kk: (_opt(vv) if isinstance(vv, float) else vv)
                            for kk, vv in v.as_dict().items()}
                        for k, v in result.time_domain.items()},
        "attempts": [a.as_dict() for a in result.attempts],
        "notes": list(result.notes),
        "timings_s": dict(result.timings),
    }


def study_summary(result: StudyResult) -> dict[str, Any]:
    """The JSON-ready record of a study (``summary.json``)."""
    from .. import __version__

    return {
        "aeroassist_version": __version__,
        "started": result.started,
        "total_time_s": result.total_time_s,
        "timings": dict(result.timings),
        "success": result.success,
        "direct_available": result.direct_available,
        "direct_time_available": result.direct_time_available,
        "cross_check_rtol": CROSS_CHECK_RTOL,
        "time_domain_rtol": TIME_DOMAIN_RTOL,
        "units": dict(NUMBER_FIELDS),
        "cases": [case_summary(c) for c in result.cases],
        "checks": result.checks(),
    }
