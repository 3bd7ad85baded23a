"""The compiled engine (solvers/engine.py) against the independent indirect solvers.

J of the engine's Radau collocation is checked against multiple shooting (CVODES at 1e-12 with
variational equations, a different discretisation) started from the same automatic guess, on the
report's case and on the bounded case C_L in [-1, 1] (a saturated arc and a switching point).
"""

from __future__ import annotations

import numpy as np
import pytest

from aeroassist import TransferProblem
from aeroassist.models.atmosphere import PerturbedAtmosphere
from aeroassist.ocp.hamiltonian import ocp_model
from aeroassist.solvers import (
    Engine,
    SolveError,
    Status,
    automatic_guess,
    solve,
    solve_engine,
    solve_multiple_shooting,
)
from aeroassist.solvers import engine as E
from aeroassist.solvers.radau import Radau


def _pair(problem):
    guess = automatic_guess(problem)
    ms = solve_multiple_shooting(problem, guess, tol=1e-12, verify=False)
    en = solve_engine(problem, guess)
    return ms, en


@pytest.fixture(scope="module")
def report_pair():
    return _pair(TransferProblem.report_case(1.0))


@pytest.fixture(scope="module")
def bounded_pair():
    return _pair(TransferProblem.report_case(1.0, cl_bounds=(-1.0, 1.0)))


def test_engine_matches_multiple_shooting_on_the_report_case(report_pair):
    ms, en = report_pair
    assert en.success and en.verification["passed"]
    assert en.method == "engine" and en.extra["backend"] == "c"
    assert abs(en.cost - ms.cost) <= 1e-8 * ms.cost
    # the co-states at entry agree too (different discretisations of the same TPBVP)
    assert np.allclose(en.p0, ms.p0, rtol=1e-6)


def test_engine_matches_multiple_shooting_with_bounds_and_puts_the_switch_on_the_mesh(bounded_pair):
    ms, en = bounded_pair
    assert en.success and en.verification["passed"]
    assert abs(en.cost - ms.cost) <= 1e-8 * ms.cost
    # C_L in [-1, 1] leaves the bound +1 once (near e = 24.87, see benchmarks/README.md); that
    # switch is a mesh point
    sw = en.extra["switches_e"]
    assert sw.size == 1 and 24.8 < sw[0] < 24.95
    b = en.extra["engine"]["mesh"]
    e_mesh = en.problem.e1 + (en.problem.e2 - en.problem.e1) * b
    assert np.min(np.abs(e_mesh - sw[0])) <= E.PIN_TOL * (en.problem.e2 - en.problem.e1)
    assert np.max(en.C_L) <= 1.0 + 1e-12


def test_parametric_rates_equal_the_model_of_each_problem():
    """c2bar and the density factor are inputs of one compiled function: its rates equal those
    of the symbolic model built for the changed problem."""
    base = TransferProblem.report_case(1.0)
    changed = TransferProblem.report_case(
        1.7, atmosphere=PerturbedAtmosphere(base.atmosphere, density_bias=1.3)
    )
    fn = E.point_function(changed)
    assert fn is E.point_function(base)
    m = ocp_model(changed)
    D = np.array([10.0, 0.1, 3.0, 20.0])
    s = np.linspace(0.05, 0.95, 9)
    e = changed.e1 + (changed.e2 - changed.e1) * s
    Z = np.vstack([10.0 - 2.0 * s, -0.1 + 0.13 * s, 1.0 + s, 10.0 * (1.0 - 1.7 * s)])
    f, Jf, q, _, _ = fn(s, Z / D[:, None], E.parameters(changed, D))
    De = changed.e2 - changed.e1
    f_ref = m.evaluate(m.rhs, e, Z) * De / D[:, None]
    q_ref = m.evaluate(m.quad, e, Z) * De
    assert np.allclose(f, f_ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(f_ref)))
    assert np.allclose(q, q_ref, rtol=1e-10, atol=0)
    J_ref = np.stack([np.asarray(m.jac(e[i], Z[:, i])) for i in range(s.size)], axis=-1)
    J_ref = J_ref * De / D[:, None, None] * D[None, :, None]
    assert np.allclose(Jf, J_ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(J_ref)))


def test_residual_jacobian_equals_finite_differences(report_pair):
    _, en = report_pair
    p = en.problem
    g = en.extra["engine"]
    radau = Radau(5)
    mesh = E._Mesh(np.linspace(0.0, 1.0, 4), radau)  # a small mesh: a dense check is cheap
    W = E._Mesh(g["mesh"], radau).evaluate(g["W"], mesh.s)
    W = W * (1.0 + 0.01 * np.sin(np.arange(W.size)).reshape(W.shape))  # off the solution
    fn = E.point_function(p)
    P = E.parameters(p, g["D"])
    ts, te = E._targets(p, g["D"])

    def res(w):
        return mesh.residual(w.reshape(-1, 4).T, fn(mesh.s, w.reshape(-1, 4).T, P)[0], ts, te)

    w0 = W.T.ravel()
    ab = mesh.band(fn(mesh.s, W, P)[1])
    n, kl, ku = mesh.n, mesh.kl, mesh.ku
    A = np.zeros((n, n))
    for j in range(n):
        for i in range(max(0, j - ku), min(n, j + kl + 1)):
            A[i, j] = ab[kl + ku + i - j, j]
    A_fd = np.empty((n, n))
    for j in range(n):
        h = 1e-6 * max(1.0, abs(w0[j]))
        wp, wm = w0.copy(), w0.copy()
        wp[j] += h
        wm[j] -= h
        A_fd[:, j] = (res(wp) - res(wm)) / (2 * h)
    assert np.max(np.abs(A - A_fd)) <= 1e-6 * np.max(np.abs(A_fd))
    # nothing outside the band
    assert np.all(A_fd[np.abs(np.subtract.outer(np.arange(n), np.arange(n))) > kl] == 0.0)


def _kernel_off_the_solution(report_pair):
    """(compiled kernel, mesh, nodes 1 % off the engine's solution, their raw point values,
    targets) of the report case; skips without a C compiler."""
    from aeroassist.solvers import _band

    kern = _band.kernel()
    if kern is None:
        pytest.skip("no C compiler: the engine uses LAPACK")
    _, en = report_pair
    g = en.extra["engine"]
    mesh = E._Mesh(g["mesh"], Radau(5))
    W = g["W"] * (1.0 + 0.01 * np.sin(np.arange(g["W"].size)).reshape(g["W"].shape))
    raw = E.point_function(en.problem).raw(mesh.s, W, g["P"])
    return kern, mesh, W, raw, E._targets(en.problem, g["D"])


def test_compiled_band_and_lu_equal_numpy_and_lapack(report_pair):
    """The Newton system of the compiled kernel (solvers/_band.py) against _Mesh.residual,
    _Mesh.band and LAPACK's dgbtrf/dgbtrs (the path without a compiler), off the solution,
    both exit modes."""
    from scipy.linalg import lapack

    kern, mesh, W, raw, (ts, te) = _kernel_off_the_solution(report_pair)
    Jf = raw[4:20].reshape(4, 4, mesh.s.size, order="F")
    b = -mesh.residual(W, raw[:4], ts, te)  # the Newton step's right-hand side
    for exit_w in (None, np.array([3.0e4, 2.0e5])):
        r = kern.residual(mesh.N, mesh.d, mesh.h, mesh.A, W, raw, ts, te, exit_w)
        r_ref = mesh.residual(W, raw[:4], ts, te, exit_w)
        assert np.max(np.abs(r - r_ref)) <= 1e-14 * np.max(np.abs(r_ref))  # order of the sums
        ab = np.empty((mesh.ld, mesh.n), order="F")
        kern.band(mesh.N, mesh.d, mesh.h, mesh.A, raw, mesh.kl, mesh.ku, mesh.ld, ab, exit_w)
        ref = mesh.band(Jf, exit_w)
        assert np.array_equal(ab[mesh.kl :], ref[mesh.kl :])  # rows above kl: LU workspace
        piv = np.empty(mesh.n, dtype=np.int32)
        assert kern.factor(ab, mesh.kl, mesh.ku, piv) == 0
        lu, lpiv, info = lapack.dgbtrf(ref, mesh.kl, mesh.ku)
        assert info == 0 and np.array_equal(piv, lpiv)  # the same pivots (dgbtf2's order)
        x = kern.solve(ab, mesh.kl, mesh.ku, piv, b)
        x_ref = lapack.dgbtrs(lu, mesh.kl, mesh.ku, b, lpiv)[0]
        # the same operations up to the order of the sums in the back substitution, amplified
        # by the conditioning of the system 1 % off the solution (steps of 1e14; measured
        # difference 1.6e-11 relative)
        assert np.max(np.abs(x - x_ref)) <= 1e-9 * np.max(np.abs(x_ref))


def test_condensed_factorisation_solves_the_same_system_as_the_band_lu(report_pair):
    """The engine's default factorisation (interior nodes eliminated per interval, then a band
    in the mesh points: _band.Kernel.condensed) against the band LU of the whole matrix,
    off the solution, both exit modes."""
    kern, mesh, W, raw, (ts, te) = _kernel_off_the_solution(report_pair)
    for exit_w in (None, np.array([3.0e4, 2.0e5])):
        b = -kern.residual(mesh.N, mesh.d, mesh.h, mesh.A, W, raw, ts, te, exit_w)
        ab = np.empty((mesh.ld, mesh.n), order="F")
        kern.band(mesh.N, mesh.d, mesh.h, mesh.A, raw, mesh.kl, mesh.ku, mesh.ld, ab, exit_w)
        piv = np.empty(mesh.n, dtype=np.int32)
        assert kern.factor(ab, mesh.kl, mesh.ku, piv) == 0
        x_ref = kern.solve(ab, mesh.kl, mesh.ku, piv, b)
        info, solve_c = kern.condensed(mesh.N, mesh.d, mesh.h, mesh.A, raw, exit_w)
        assert info == 0
        x = solve_c(b)
        # different pivots and sums, amplified by the conditioning 1 % off the solution (as in
        # the test above: steps of 1e14)
        assert np.max(np.abs(x - x_ref)) <= 1e-9 * np.max(np.abs(x_ref))


def test_warm_iterations_and_the_predictors_leave_the_answer_unchanged(report_pair, monkeypatch):
    """Work counters of the warm path (Newton factorisations, not timings) and the converged J
    with and without each device that only moves the iterates: the chord step, the
    condensed factorisation, the density tangent predictor, the tangent from the guess's kept
    factorisation.  Regression values: the "nit"
    column of ``python benchmarks/bench_speed.py`` (the same warm rows): c2bar 1 (2 without
    the chord step), entry gamma +0.05 deg 4 (5), density x1.1 6 (10 without the predictor,
    measured by the same calls with the predictor replaced); J the same to 5e-14 relative."""
    import dataclasses
    import math

    _, en = report_pair
    p = en.problem
    ent = p.entry
    rows = {
        "c2": TransferProblem.report_case(1.1),
        "gamma": p.replace(
            entry=dataclasses.replace(ent, gamma_rad=ent.gamma_rad + math.radians(0.05))
        ),
        "density": TransferProblem.report_case(
            1.0, atmosphere=PerturbedAtmosphere(p.atmosphere, density_bias=1.1)
        ),
    }

    def run():
        out = {k: solve(q, method="engine", guess=en, verify=False) for k, q in rows.items()}
        assert all(w.success for w in out.values())
        return out

    ref = run()
    assert ref["c2"].nit == 1 and ref["gamma"].nit <= 4 and ref["density"].nit <= 6
    variants = {
        "no chord": ("CHORD", False),
        "band LU": ("CONDENSE", False),
        "no predictor": ("_density_tangent", lambda mesh, fn, W, P_old, k_new: W),
        "no kept factorisation": ("KEEP_FACTORS", 0),
    }
    for name, (attr, value) in variants.items():
        with monkeypatch.context() as m:
            m.setattr(E, attr, value)
            other = run()
        for k, w in other.items():
            assert abs(w.cost - ref[k].cost) <= 1e-12 * ref[k].cost, (name, k)
        if name == "no chord":
            assert other["c2"].nit == 2 and other["gamma"].nit > ref["gamma"].nit
        if name == "no predictor":
            assert other["density"].nit >= ref["density"].nit + 3


def test_warm_solves_reuse_the_compiled_function(report_pair):
    ms, en = report_pair
    before = E.CODE_GENERATIONS
    c2 = TransferProblem.report_case(1.1)
    warm = solve(c2, method="engine", guess=en, verify=False)
    dense = TransferProblem.report_case(
        1.0, atmosphere=PerturbedAtmosphere(en.problem.atmosphere, density_bias=1.3)
    )
    warm2 = solve(dense, method="engine", guess=en, verify=False)
    denser = TransferProblem.report_case(
        1.0, atmosphere=PerturbedAtmosphere(en.problem.atmosphere, density_bias=1.1)
    )
    warm3 = solve(denser, method="engine", guess=en, verify=False)
    assert E.CODE_GENERATIONS == before
    assert warm.success and warm2.success and warm3.success
    assert warm.nit <= 4
    # the first-order (tangent) density predictor: 6 Newton iterations in all (measured; 10
    # from the unchanged nodes)
    assert warm3.nit <= 7
    # the warm c2bar = 1.1 solve against multiple shooting started from the same warm guess
    ref = solve_multiple_shooting(c2, ms, tol=1e-12, verify=False)
    assert abs(warm.cost - ref.cost) <= 1e-8 * ref.cost


def test_a_failed_solve_returns_a_failed_solution_with_diagnostics(report_pair):
    _, en = report_pair
    p = TransferProblem.report_case(1.0)
    poor = type("G", (), {})()
    poor.e = np.linspace(p.e1, p.e2, 50)
    poor.Z = np.vstack(
        [np.linspace(10.0, 8.0, 50), np.full(50, -0.05), np.full(50, 1.0), np.full(50, 1.0)]
    )
    sol = solve_engine(p, poor, opts=Engine(max_iter=2), verify=False, throw=False)
    assert not sol.success
    assert sol.status in (
        Status.MAX_ITERATIONS,
        Status.LINE_SEARCH_FAILED,
        Status.SINGULAR_JACOBIAN,
        Status.INTEGRATION_FAILED,
    )
    assert sol.residuals["collocation_max"] > 1e-10 and sol.nit >= 1
    with pytest.raises(SolveError) as err:
        solve_engine(p, poor, opts=Engine(max_iter=2), verify=False)
    assert err.value.solution.status == sol.status
    # a mesh limit is reported as such
    capped = solve_engine(
        p, en, opts=Engine(mesh_tol=1e-13, max_intervals=90), verify=False, throw=False
    )
    assert capped.status == Status.MESH_LIMIT and not capped.success
    assert "max_intervals" in capped.message


def test_engine_options_are_validated():
    with pytest.raises(ValueError, match="degree"):
        Engine(degree=3)
    with pytest.raises(ValueError, match="max_intervals"):
        Engine(intervals=50, max_intervals=10)


def test_compiled_reflight_agrees_with_dop853(report_pair, bounded_pair):
    """engine.reflight (CVODES on CasADi expressions, the verification's time-domain check)
    against scipy's DOP853 with a Python right-hand side (dynamics.time_domain.simulate), both
    flying the solution's C_L(e) through the planar equations of motion (7)-(9)."""
    from aeroassist.dynamics.time_domain import simulate
    from aeroassist.solvers.verification import CostateTrajectory

    for _, en in (report_pair, bounded_pair):
        Z = np.vstack([en.trajectory[k] for k in ("V", "gamma", "p_V", "p_gamma")])
        fl = E.reflight(en.problem, en.e, Z)
        ct = CostateTrajectory(en.problem, en.e, Z)
        p = en.problem
        run = simulate(p, ct.control, stop_energy=p.e2, rtol=1e-12, atol=1e-12, max_step=1.0)
        _, V, g = run.exit_state
        assert fl["time_domain_status"] == "energy"
        assert run.status in ("energy", "exit")  # e2 and the top of the atmosphere coincide
        assert abs(fl["exit_V_error"] - (V - p.exit.speed_km_s)) <= 3e-7
        assert abs(fl["exit_gamma_error"] - (g - p.exit.gamma_rad)) <= 3e-7
        assert abs(fl["time_domain_flight_time_s"] - run.flight_time_s) <= 1e-2
        assert abs(fl["exit_V_error"]) <= 1e-6 and abs(fl["exit_gamma_error"]) <= 1e-6
        # the verification's figures are the compiled re-flight's
        assert en.verification["exit_V_error"] == pytest.approx(fl["exit_V_error"], abs=1e-9)


def test_unverified_solutions_carry_the_collocation_polynomials(report_pair):
    """extra['costate_of_e'] of an unverified engine solution is its own polynomial: at the
    samples it returns the trajectory, its control is the trajectory's C_L, and between them it
    agrees with the verified solution's Hermite interpolant."""
    _, en = report_pair
    fast = solve_engine(en.problem, en, verify=False)
    ct = fast.extra["costate_of_e"]
    Z = np.vstack([fast.trajectory[k] for k in ("V", "gamma", "p_V", "p_gamma")])
    assert np.allclose(ct(fast.e), Z, rtol=1e-12, atol=1e-12)
    # the polynomial re-evaluated at the nodes differs from the nodes by roundoff (monomial form,
    # co-states ~500); the law amplifies it where h1 ~ 0 (measured max 4.3e-10)
    assert np.max(np.abs(ct.control(fast.e) - fast.C_L)) <= 1e-8
    mid = 0.5 * (fast.e[1:] + fast.e[:-1])
    herm = en.extra["costate_of_e"](mid)
    assert np.max(np.abs(ct(mid)[:2] - herm[:2]) / np.abs(Z[:2]).max(axis=1)[:, None]) < 1e-6
    assert fast.extra["control_of_e"](fast.e[5]) == pytest.approx(fast.C_L[5], abs=1e-8)


def test_the_cold_quick_path_meets_the_full_search_extremal(report_pair, bounded_pair):
    """solve(problem) cold goes the quick way (a coarse co-state scan, or a coarse direct solve
    with bounds, then the engine) and ends on the extremal the full search leads the engine to."""
    for _, en in (report_pair, bounded_pair):
        cold = solve(en.problem)
        assert cold.extra["automatic_guess"] == "quick" and cold.method == "engine"
        assert cold.verification["passed"]
        assert abs(cold.cost - en.cost) <= 1e-10 * en.cost


def test_the_full_path_runs_when_the_quick_one_finds_nothing(report_pair, monkeypatch):
    from aeroassist.solvers import initial_guess

    monkeypatch.setattr(initial_guess, "quick", lambda problem, **kw: iter(()))
    _, en = report_pair
    sol = solve(en.problem)
    assert sol.extra["automatic_guess"] is True and sol.verification["passed"]
    assert abs(sol.cost - en.cost) <= 1e-10 * en.cost
