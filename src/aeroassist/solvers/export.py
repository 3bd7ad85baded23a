"""The re-planner exported as self-contained C (``aeroassist export-guidance``).

The exported program is the engine's re-planner (:func:`~aeroassist.solvers.engine.replan_engine`)
for one problem, on the converged mesh of its design solve: the Radau IIA collocation equations
of the scaled TPBVP, a damped Newton with a banded LU and the homotopy from the previous plan,
written in plain C (``replanner.c``, a port of the engine's Python steps; no LAPACK, no
allocation, no Python at run time).  The rates, their Jacobian and the quadrature integrands at
one point are the engine's own point function
(:func:`~aeroassist.solvers.engine.symbolic_point_functions`, CasADi AD of the one model),
generated as C by CasADi (``aa_point.c``).  The mesh, the Radau tables, the scales and the design
plan (the first re-plan's warm start) are data (``aa_config.h``, ``aa_data.c``); c2bar, the
density factor, the start energy and state and the exit state are run-time inputs
(``aa_inputs`` in ``replanner.h``).  ``main.c`` is a driver: ``key=value`` inputs in, the plan's
nodes out.  Build: ``make`` or ``cc -O2 -std=c99 -o replan main.c replanner.c aa_data.c
aa_point.c -lm``.

The Python engine factors the same Newton matrix by condensation (:mod:`._band`); the exported
C keeps the band LU of the whole matrix (no per-interval workspace): the same linear system, the
plans equal to the Newton tolerance (``tests/test_export.py``: 1e-10).
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from . import engine as _engine
from .result import Solution

#: The hand-written files copied from the package (solvers/export_c/).
TEMPLATES = ("replanner.h", "replanner.c", "main.c", "Makefile")

#: The command line that builds the driver (also in the exported README.md).
BUILD_COMMAND = "cc -O2 -std=c99 -o replan main.c replanner.c aa_data.c aa_point.c -lm"


@dataclass(frozen=True)
class ExportedReplanner:
    """What :func:`export_replanner` wrote.

    Attributes
    ----------
    out : Path
        The folder.
    files : tuple of str
        The files written (names in ``out``).
    intervals, degree, nodes : int
        The mesh: N intervals of d Radau points, ``N d + 1`` nodes.
    cost : float
        J of the design plan (the exported warm start).
    """

    out: Path
    files: tuple
    intervals: int
    degree: int
    nodes: int
    cost: float


def _array(name: str, values, ctype: str = "const double") -> str:
    vals = [repr(float(v)) for v in np.ravel(values)]
    if not all(np.isfinite(np.ravel(values))):
        raise ValueError(f"export: {name} has non-finite values")
    lines = ",\n  ".join(", ".join(vals[i : i + 4]) for i in range(0, len(vals), 4))
    return f"{ctype} {name}[{len(vals)}] = {{\n  {lines}\n}};\n"


def export_replanner(
    problem, out, *, design: Solution, opts: _engine.Engine | None = None
) -> ExportedReplanner:
    """Write the re-planner of ``problem`` as C into the folder ``out``.

    Parameters
    ----------
    problem : TransferProblem
        The design problem (its compiled model is exported; its entry and exit states, c2bar
        and e1, e2 are the defaults of the inputs).
    out : path
        The folder (created if missing; the exported files are overwritten).
    design : Solution
        A converged engine Solution of ``problem`` (``extra["engine"]``): its mesh is the
        re-planner's, its nodes the first warm start.
    opts : Engine, optional
        ``tol`` and ``max_iter`` become the inputs' defaults (default ``Engine()``).

    Returns
    -------
    ExportedReplanner
    """
    opts = opts or _engine.Engine()
    g = design.extra.get("engine") if isinstance(design, Solution) else None
    if g is None or not design.success:
        raise ValueError("export: the design must be a converged engine Solution")
    if _engine._model_key(design.problem, 0) != _engine._model_key(problem, 0):
        raise ValueError("export: the design Solution is not of this problem's model")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    d = int(g["degree"])
    mesh = _engine._mesh(np.asarray(g["mesh"], float), _engine._radau(d))
    full, _ = _engine.symbolic_point_functions(problem, prefix="aa")
    cg = ca.CodeGenerator("aa_point.c", {"with_header": True})
    cg.add(full)
    cg.generate(str(out) + os.sep)
    kl = mesh.kl
    config = f"""/* Written by aeroassist export-guidance: the mesh and sizes of this re-planner. */
#ifndef AA_CONFIG_H
#define AA_CONFIG_H
#define AA_N {mesh.N}            /* intervals */
#define AA_D {d}                /* Radau points per interval */
#define AA_NPTS {mesh.n_pts}        /* nodes: N d + 1 */
#define AA_NX {mesh.n}          /* unknowns: 4 per node */
#define AA_NPARAMS {_engine.N_PARAMS}
#define AA_KL {kl}
#define AA_KU {mesh.ku}
#define AA_LDAB {mesh.ld}       /* 2 kl + ku + 1 (LAPACK band storage) */
#define AA_TOL {opts.tol!r}
#define AA_MAX_ITER {int(opts.max_iter)}
#define AA_HOMOTOPY_BUDGET 40
#define AA_POINT_SZ_W {int(full.sz_w())}
#define AA_POINT_SZ_IW {int(full.sz_iw())}
#endif
"""
    P = np.asarray(g["P"], float)
    entry = (problem.e1, problem.entry.speed_km_s, problem.entry.gamma_rad)
    exit_ = (problem.e2, problem.exit.speed_km_s, problem.exit.gamma_rad)
    data = "".join(
        [
            "/* Written by aeroassist export-guidance: mesh, Radau tables, scales and the design\n"
            f" * plan of the problem (J = {design.cost!r}). */\n",
            '#include "aa_config.h"\n\n',
            _array("aa_b", mesh.b),
            _array("aa_h", mesh.h),
            _array("aa_s", mesh.s),
            _array("aa_A", mesh.R.A),  # row-major A[j][l]
            _array("aa_coef", mesh._coef),  # Lagrange basis j, monomial power p (lowest first)
            _array("aa_D_scale", g["D"]),
            _array("aa_P_design", P),
            _array("aa_W_design", np.asarray(g["W"], float).T),  # point-major
            _array("aa_design_inputs", [*entry, *exit_, problem.cost.c2bar, 0.0]),
        ]
    )
    (out / "aa_config.h").write_text(config)
    (out / "aa_data.c").write_text(data)
    src = resources.files("aeroassist.solvers") / "export_c"
    for name in TEMPLATES:
        with resources.as_file(src / name) as path:
            shutil.copyfile(path, out / name)
    (out / "README.md").write_text(_readme(problem, design, mesh))
    files = ("aa_point.c", "aa_point.h", "aa_config.h", "aa_data.c", *TEMPLATES, "README.md")
    return ExportedReplanner(out, files, mesh.N, d, mesh.n_pts, float(design.cost))


def _readme(problem, design, mesh) -> str:
    return f"""# Exported re-planner (aeroassist export-guidance)

The optimal pass of the energy model re-solved in plain C: the Radau IIA collocation (degree
{mesh.d}) of the necessary conditions on the design solve's mesh ({mesh.N} intervals, {mesh.n_pts}
nodes, {mesh.n} unknowns), a damped Newton with a banded LU and a homotopy from the previous
plan. No Python, no LAPACK, no allocation at run time.

Build and run:

    make                     # or: {BUILD_COMMAND}
    ./replan                 # the design problem: J = {design.cost!r}
    ./replan c2bar=1.1 density_factor=1.1
    ./replan e0=E V0=V gamma0=GAMMA          # a re-plan from energy E (km^2/s^2) and state V, gamma

Inputs (key=value; units km, s, rad): e0 V0 gamma0 (start; default the entry e1 =
{problem.e1!r}), e2 V2 gamma2 (exit), c2bar, density_factor (multiplies the design's density),
tol, max_iter, homotopy_budget. Output: `key value` lines (status, message, nit,
homotopy_steps, residual, cost, flight_time_s, nodes) and one line per node
`e V gamma p_V p_gamma C_L t J`. Exit status 0 converged, 1 not converged, 2 bad input.

API (replanner.h): `aa_default_inputs`, `aa_replan(inputs, previous_plan_or_NULL, plan, work)`;
a plan is the warm start of the next re-plan. Files: aa_point.c/.h (CasADi-generated rates,
Jacobian and quadrature integrands at one point), aa_config.h and aa_data.c (mesh, Radau
tables, scales, design plan), replanner.c (Newton, banded LU, homotopy), main.c (driver).
"""
