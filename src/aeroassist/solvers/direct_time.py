"""The time-domain transcription: a second check of the energy-domain reduction.

The same optimal pass, posed in time as the report first poses it (section 3): states ``(r, V,
gamma)`` with the planar equations (7)-(9) of :func:`~aeroassist.dynamics.time_domain.
planar_rates`, free final time ``T``, the cost (30) ``J = int_0^T (c1 Qdot^2 + c2 D/m) dt``, entry
and exit at the top of the atmosphere.  Nothing of the energy-domain reduction (the chain rule,
the elimination of r by (19), the rates (20)-(21)) enters: if both transcriptions give the same J,
the reduction is right.  The running cost is the energy model's running cost times ``de/dt``
(the model's single definition of (30), divided there by ``de/dt`` to give (32)), with ``e`` from
``r, V`` by (16)-(18).

The transcription is the Radau collocation of :mod:`.direct` on ``tau = t/T``, with ``T`` a
decision variable.  Its controls are handled the same way: as C_L enters (7)-(9) and (30) only
through ``C_L`` and ``C_D``, phase 1 uses the convex hull of the drag polar, ``C_D0 + K C_L^2 <=
C_D <= chord`` (the hodograph form, free of spurious minimisers of H), and phase 2 the lift form;
without C_L bounds a trust box ``|C_L| <= b`` is imposed and must be inactive: ``b`` is
``cl_trust`` or 1.5 times the largest ``|C_L|`` of the energy-domain solution it starts from
(whose own box the direct method has already adapted to the Hamiltonian, see :mod:`.direct`).

The multipliers of the defects estimate the time-domain co-states ``(lam_r, lam_V, lam_gamma)``;
since the energy-domain value function is ``W(e, V, gamma) = U(r(e, V), V, gamma)`` with ``r =
2 mu/(V^2 + 2 e)``, the energy-domain co-states follow as ``p_V = lam_V - lam_r r^2 V / mu`` and
``p_gamma = lam_gamma``, so the Solution carries them like every other method.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..dynamics.energy_domain import energy_model
from ..dynamics.time_domain import planar_rates
from .direct import CollocationSchedule, VerificationTolerances
from .mesh import active_runs, bound_activity, refinement_pieces, split_mesh, transition_intervals
from .nlp import BlockNLP, ipopt_status, run_ipopt
from .radau import Radau
from .result import Solution, SolveError, Status, message_for

__all__ = ["DirectTime", "solve_direct_time"]

_HODOGRAPH, _LIFT = "hodograph", "lift"


#: The time-domain check's exit tolerance, looser than the energy-domain direct method's 1e-6:
#: its C_L(t) is flown against time while the exit is judged at the top of the atmosphere, and
#: measured on the report's case with C_L in [-1, 1] it misses by 3.7e-6 km/s (1.6e-7 without
#: bounds; the J it checks agrees to 1e-8).  Stated in each verification's "tolerances".
TIME_TOLERANCES = VerificationTolerances(exit_V_km_s=1e-5, exit_gamma_rad=1e-5)


@dataclass(frozen=True, slots=True)
class DirectTime:
    """Time-domain direct collocation: ``DirectTime(mesh=60, degree=4).solve(problem, guess)``.

    Parameters
    ----------
    mesh : int
        Initial number of (uniform) intervals in ``t/T``.
    degree : int
        Radau points per interval.
    tol : float
        Refinement stops when J changes by less than ``tol`` (relative) and no interval's defect
        estimate exceeds ``defect_tol``.
    defect_tol : float
        Largest estimated local error per interval (scaled states).
    max_intervals, max_refinements : int
        Limits of the refinement.
    cl_trust : float
        Smallest trust box ``|C_L| <= b`` on problems without C_L bounds (``b`` is at least 1.5
        times the guess's largest ``|C_L|``); must be inactive.
    ipopt_tol : float
    verify : bool
        Fly the found C_L(e) with the time-domain simulator (as :mod:`.direct` does).
    tolerances : VerificationTolerances
        Default :data:`TIME_TOLERANCES` (exit 1e-5 km/s, rad; see there why not 1e-6).
    """

    mesh: int = 60
    degree: int = 4
    tol: float = 1e-9
    defect_tol: float = 1e-7
    max_intervals: int = 800
    max_refinements: int = 10
    cl_trust: float = 3.0
    ipopt_tol: float = 1e-10
    verify: bool = True
    tolerances: VerificationTolerances = TIME_TOLERANCES

    name = "direct-time"

    def __post_init__(self) -> None:
        if int(self.mesh) < 2 or not 1 <= int(self.degree) <= 8:
            raise ValueError("direct_time: mesh >= 2 intervals and degree in 1..8")
        for name in ("tol", "defect_tol", "cl_trust", "ipopt_tol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"direct_time.{name} = {v!r}: must be a finite number > 0")

    def solve(self, problem, initial_guess: Solution, *, throw: bool = True) -> Solution:
        """Solve ``problem`` from an energy-domain solution; see :func:`solve_direct_time`."""
        sol = _TimeSolve(self, problem).run(initial_guess)
        if throw and not sol.success:
            raise SolveError(sol)
        return sol


def solve_direct_time(problem, initial_guess: Solution | None = None, *, throw: bool = True,
                      **options) -> Solution:
    """Solve the pass by direct collocation in the time domain (free final time, cost (30)).

    Parameters
    ----------
    problem : TransferProblem
        Its C_L bounds apply (the path limits are not imposed in this check).
    initial_guess : Solution, optional
        A solution of the energy-domain problem (any method) with a time history ``t``; by default
        :func:`~aeroassist.solvers.direct.solve_direct` provides it.  A solution of this
        transcription (e.g. of a neighbouring weight) also starts it on its final mesh.
    throw : bool
        Raise :class:`~aeroassist.solvers.result.SolveError` unless successful.
    **options :
        Fields of :class:`DirectTime`.

    Returns
    -------
    Solution
        ``method = "direct-time"``; ``cost`` is J of (30); the trajectory at the Radau points
        (``e`` from (16)-(18), which increases along the pass); ``p_V, p_gamma`` mapped from the
        time-domain multipliers; ``extra["T"]`` the flight time, ``extra["lam_r"]`` etc.
    """
    if initial_guess is None:
        from .direct import solve_direct

        initial_guess = solve_direct(problem, verify=False, throw=False)
        if initial_guess.status != Status.SUCCESS:
            # verification can only turn a success into a failure: this is the verified
            # solve's failure too
            raise SolveError(initial_guess)
    return DirectTime(**options).solve(problem, initial_guess, throw=throw)


class _TimeNLP:
    """The time-domain NLP on one mesh: states (r, V, gamma), controls, and T."""

    def __init__(self, problem, mesh: np.ndarray, degree: int, form: str,
                 cl_bounds: tuple[float, float], T_ref: float) -> None:
        self.problem, self.form, self.cl_bounds, self.T_ref = problem, form, cl_bounds, T_ref
        veh = problem.vehicle
        C_D0, K = veh.C_D0, veh.K
        R = self.rad = Radau(degree)
        d = self.d = degree
        self.mesh = mesh = np.asarray(mesh, dtype=float)
        N = self.N = mesh.size - 1
        M = self.M = N * d
        self.h = h = np.diff(mesh)
        self.tau = np.r_[0.0, (mesh[:-1, None] + h[:, None] * R.tau[None, 1:]).ravel()]
        r_top = problem.top_radius_km
        self.x_off = np.array([r_top, 0.0, 0.0])
        gref = max(abs(problem.entry.gamma_rad), abs(problem.exit.gamma_rad), math.radians(1.0))
        self.xs = np.array([10.0, problem.entry.speed_km_s, gref])
        self.nu = 2 if form == _HODOGRAPH else 1
        em = energy_model(problem)
        mu = problem.earth.mu_km3_s2

        # planar equations (7)-(9) and the cost (30) = (32) x de/dt, as functions of the controls
        r, V, g, C = ca.SX.sym("r"), ca.SX.sym("V"), ca.SX.sym("g"), ca.SX.sym("C")
        e_of = mu / r - 0.5 * V * V  # eq. (16), (18)
        rates = ca.vertcat(*planar_rates(problem, r, V, g, C))
        pth = em.path(e_of, ca.vertcat(V, g), C)
        cost = em.L(e_of, ca.vertcat(V, g), C) / pth[4]  # (32) x de/dt = (30)
        base = ca.Function("base", [r, V, g, C], [rates, cost])
        x, u = ca.SX.sym("x", 3), ca.SX.sym("u", self.nu)
        if form == _HODOGRAPH:
            # f = f0 + f1 C_D + f2 C_L, derived from three evaluations (exact for this model)
            def split(k):
                f0, fp, fm = (base(x[0], x[1], x[2], c)[k] for c in (0.0, 1.0, -1.0))
                f2 = 0.5 * (fp - fm)
                f1 = (0.5 * (fp + fm) - f0) / K
                return f0 - f1 * C_D0, f1, f2

            (a0, a1, a2), (b0, b1, b2) = split(0), split(1)
            Cl, Cd = u[0], u[1]
            frates, fcost = a0 + a1 * Cd + a2 * Cl, b0 + b1 * Cd + b2 * Cl
        else:
            frates, fcost = base(x[0], x[1], x[2], u[0])[:2]
        self.fun = ca.Function("form", [x, u], [frates, fcost])
        if form == _HODOGRAPH:  # the split must reproduce the model on the polar
            x0 = [r_top - 20.0, 0.9 * problem.entry.speed_km_s, 0.01]
            for c in (-2.3, 0.4, 3.1):
                ref = np.r_[np.asarray(base(*x0, c)[0]).ravel(), float(base(*x0, c)[1])]
                out = self.fun(x0, [c, C_D0 + K * c * c])
                got = np.r_[np.asarray(out[0]).ravel(), float(out[1])]
                if not np.allclose(got, ref, rtol=1e-9, atol=1e-14):
                    raise NotImplementedError("the planar model is not affine in (C_L, C_D)")

        nzx, nzu = 3 * (d + 1), self.nu * d
        nz = nzx + nzu + 1
        z = ca.SX.sym("z", nz)
        a = ca.SX.sym("a", 2)
        p = ca.SX.sym("p", 1)
        xb = ca.reshape(z[:nzx], 3, d + 1)
        ub = ca.reshape(z[nzx:nzx + nzu], self.nu, d)
        T = z[nz - 1] * T_ref
        xsc = ca.repmat(ca.DM(self.xs), 1, d)
        Xp = xb[:, 1:] * xsc + ca.repmat(ca.DM(self.x_off), 1, d)
        F, Lr = self.fun.map(d)(Xp, ub)
        rows, lbc, ubc = [ca.vec(ca.mtimes(xb, ca.DM(R.C)) - a[1] * T * F / xsc)], [0.0] * 3 * d, \
            [0.0] * 3 * d
        self.n_defect = 3 * d
        if form == _HODOGRAPH:
            # C_D0 + K C_L^2 <= C_D (the polar's epigraph) and C_D below the chord of the bounds
            lo, hi = cl_bounds
            rows.append((C_D0 + K * ub[0, :] ** 2 - ub[1, :]).T)
            lbc += [-np.inf] * d
            ubc += [0.0] * d
            slope = K * (lo + hi)
            icpt = C_D0 - K * lo * hi
            rows.append((ub[1, :] - slope * ub[0, :] - icpt).T)
            lbc += [-np.inf] * d
            ubc += [0.0] * d
        quad = a[1] * T * ca.mtimes(Lr, ca.DM(R.B)) / p[0]
        phi = ca.Function("interval", [z, a, p], [ca.vertcat(*rows), quad])
        self.quad_fn = ca.Function("quad", [z, a, p], [quad]).map(N)
        self.nc = len(lbc)
        self.nx = 3 * (M + 1)
        self.nw = self.nx + self.nu * M + 1
        idx = np.zeros((N, nz), dtype=int)
        for k in range(N):
            xi = [3 * (k * d + r_) + c for r_ in range(d + 1) for c in range(3)]
            ui = [self.nx + self.nu * (k * d + r_) + c for r_ in range(d) for c in range(self.nu)]
            idx[k] = [*xi, *ui, self.nw - 1]
        self.idx = idx
        self.data = np.vstack([mesh[:-1], h])
        rows_bc = list(range(6))
        cols_bc = [0, 1, 2, 3 * M, 3 * M + 1, 3 * M + 2]
        Abc = ca.DM(ca.Sparsity.triplet(6, self.nw, rows_bc, cols_bc), 1.0)
        self.blocks = BlockNLP(phi, idx, self.data, self.nw, Abc)
        x1 = (np.array([r_top, problem.entry.speed_km_s, problem.entry.gamma_rad]) - self.x_off) \
            / self.xs
        x2 = (np.array([r_top, problem.exit.speed_km_s, problem.exit.gamma_rad]) - self.x_off) \
            / self.xs
        self.lbg = np.r_[np.tile(lbc, N), x1, x2]
        self.ubg = np.r_[np.tile(ubc, N), x1, x2]
        self.ng = self.lbg.size
        # the altitude window of the energy-domain NLP: 20 km .. top + 40 km
        rE = problem.earth.radius_km
        lbX = np.array([(rE + 20.0 - r_top) / 10.0, 0.05 / self.xs[1], -1.2 / gref])
        ubX = np.array([40.0 / 10.0, 2.0, 1.2 / gref])
        if form == _HODOGRAPH:
            cdmax = C_D0 + K * max(cl_bounds[0] ** 2, cl_bounds[1] ** 2)
            lbU, ubU = np.tile([cl_bounds[0], C_D0], M), np.tile([cl_bounds[1], cdmax], M)
        else:
            lbU, ubU = np.full(M, cl_bounds[0]), np.full(M, cl_bounds[1])
        self.lbw = np.r_[np.tile(lbX, M + 1), lbU, 0.05]
        self.ubw = np.r_[np.tile(ubX, M + 1), ubU, 20.0]

    def pack(self, r, V, g, C_L, T) -> np.ndarray:
        X = (np.vstack([r, V, g]) - self.x_off[:, None]) / self.xs[:, None]
        C_L = np.asarray(C_L, dtype=float)
        U = (np.vstack([C_L, self.problem.vehicle.drag_coefficient(C_L)])
             if self.form == _HODOGRAPH else C_L[None, :])
        w = np.r_[X.ravel(order="F"), U.ravel(order="F"), T / self.T_ref]
        return np.clip(w, self.lbw, self.ubw)

    def unpack(self, w):
        w = np.asarray(w, dtype=float).ravel()
        X = w[: self.nx].reshape(self.M + 1, 3).T * self.xs[:, None] + self.x_off[:, None]
        U = w[self.nx: self.nx + self.nu * self.M].reshape(self.M, self.nu).T
        return X, U, float(w[-1]) * self.T_ref

    def cost(self, w, J_ref) -> float:
        Z = np.asarray(w, dtype=float)[self.idx].T
        return float(np.sum(np.asarray(self.quad_fn(Z, self.data, J_ref)))) * J_ref

    def defect_estimate(self, X, U, T) -> np.ndarray:
        d = self.d
        pts = np.r_[0.0, self.rad.tau[1:]]
        s = 0.5 * (pts[:-1] + pts[1:])
        k = np.arange(self.N)[:, None] * d + np.arange(d + 1)[None, :]
        Xk = np.transpose(X[:, k], (1, 0, 2))
        Uk = np.transpose(U.reshape(self.nu, self.N, d), (1, 0, 2))
        bx, dbx = self.rad.state_basis(s)
        bu = self.rad.control_basis(s)
        Xs = np.einsum("nij,sj->nis", Xk, bx)
        dX = np.einsum("nij,sj->nis", Xk, dbx) / self.h[:, None, None]
        Us = np.einsum("nij,sj->nis", Uk, bu)
        F = np.asarray(self.fun(np.transpose(Xs, (1, 0, 2)).reshape(3, -1),
                                np.transpose(Us, (1, 0, 2)).reshape(self.nu, -1))[0])
        F = F.reshape(3, self.N, d)
        res = (np.transpose(dX, (1, 0, 2)) - T * F) / self.xs[:, None, None]
        return np.abs(res).max(axis=(0, 2)) * self.h

    def costates(self, lam_g, J_ref) -> np.ndarray:
        """(lam_r, lam_V, lam_gamma) (3, M+1) from the defect and entry multipliers."""
        lam = np.asarray(lam_g, dtype=float)
        L = lam[: self.N * self.nc].reshape(self.N, self.nc)[:, : self.n_defect]
        L = L.reshape(self.N, self.d, 3).reshape(self.M, 3).T
        wts = np.tile(self.rad.B, self.N)
        p = -L * J_ref / (wts[None, :] * self.xs[:, None])
        p0 = -lam[self.N * self.nc: self.N * self.nc + 3] * J_ref / self.xs
        return np.hstack([p0[:, None], p])


class _TimeSolve:
    def __init__(self, opts: DirectTime, problem) -> None:
        self.o, self.problem = opts, problem
        b = problem.cl_bounds
        lo, hi = (-math.inf, math.inf) if b is None else b
        self.trust = (math.isinf(lo), math.isinf(hi))
        self.box = opts.cl_trust
        self.cl_bounds = (-opts.cl_trust if math.isinf(lo) else lo,
                          opts.cl_trust if math.isinf(hi) else hi)
        self.nit = self.nfev = 0
        self.history: list[dict] = []

    def _solve(self, nlp: _TimeNLP, w0, J_ref, mode: str):
        o = {"tol": self.o.ipopt_tol, "max_iter": 3000,
             "acceptable_tol": 1e-7, "acceptable_iter": 10, "mu_strategy": "adaptive"}
        if mode == "warm":
            o.update(mu_init=1e-4)
        elif mode == "polish":
            o.update(mu_strategy="monotone", mu_init=1e-9, bound_push=1e-10, bound_frac=1e-10,
                     max_iter=200)
        solver = nlp.blocks.solver(o)
        out = run_ipopt(solver, x0=w0, p=[J_ref], lbx=nlp.lbw, ubx=nlp.ubw, lbg=nlp.lbg,
                        ubg=nlp.ubg)
        w, status = out["w"], out["return_status"]
        self.nit += out["nit"]
        self.nfev += out["nfev"]
        J = nlp.cost(w, J_ref) if np.all(np.isfinite(w)) else math.nan
        self.history.append({"intervals": nlp.N, "form": nlp.form, "ipopt": status,
                             "iterations": out["nit"], "J": J})
        ok = ipopt_status(status) == Status.SUCCESS
        return {"nlp": nlp, "w": w, "lam_g": out["lam_g"], "J": J,
                "J_ref": J_ref, "ok": ok and math.isfinite(J), "status": status}

    def _start(self, guess: Solution, nlp: _TimeNLP):
        tr = guess.trajectory
        t = np.asarray(tr["t"], dtype=float)
        T = float(t[-1] - t[0])
        s = (t - t[0]) / T
        mu = self.problem.earth.mu_km3_s2
        r = 2.0 * mu / (np.asarray(tr["V"]) ** 2 + 2.0 * np.asarray(tr["e"]))
        cols = [np.interp(nlp.tau, s, a) for a in (r, tr["V"], tr["gamma"], tr["C_L"])]
        C = np.clip(cols[3][1:], *self.cl_bounds)
        return nlp.pack(cols[0], cols[1], cols[2], C, T), T

    def run(self, guess: Solution) -> Solution:
        started = time.perf_counter()
        o = self.o
        C_guess = np.asarray(guess.trajectory["C_L"], dtype=float)
        if any(self.trust) and np.all(np.isfinite(C_guess)):
            self.box = max(o.cl_trust, 1.5 * float(np.max(np.abs(C_guess))))
            b = self.problem.cl_bounds
            lo, hi = (-math.inf, math.inf) if b is None else b
            self.cl_bounds = (-self.box if math.isinf(lo) else lo,
                              self.box if math.isinf(hi) else hi)
        T0 = float(guess.trajectory["t"][-1] - guess.trajectory["t"][0])
        mesh0 = np.linspace(0.0, 1.0, o.mesh + 1)
        # from a solution of this transcription: its final mesh (a neighbouring weight's
        # refined mesh needs no refinement again: 1-2 NLPs instead of 4-6 in the study)
        m = guess.extra.get("mesh") if guess.method == "direct-time" else None
        if isinstance(m, dict) and m.get("degree") == o.degree and m.get("tau") is not None:
            mesh0 = np.asarray(m["tau"], dtype=float)
        nlp = _TimeNLP(self.problem, mesh0, o.degree, _HODOGRAPH, self.cl_bounds, T0)
        w0, _ = self._start(guess, nlp)
        J_ref = max(abs(float(guess.cost)), 1e-6) if math.isfinite(guess.cost) else 1.0
        res = self._solve(nlp, w0, J_ref, "cold")
        mesh_ok, note = False, ""
        for _ in range(o.max_refinements):
            if not res["ok"]:
                break
            nlp = res["nlp"]
            X, U, T = nlp.unpack(res["w"])
            err = nlp.defect_estimate(X, U, T)
            C_L = U[0]
            dC = np.abs(np.diff(C_L.reshape(nlp.N, nlp.d), axis=1)).max(axis=1) \
                if nlp.d > 1 else np.zeros(nlp.N)
            flag = err > o.defect_tol
            lo, hi = self.cl_bounds
            act = bound_activity(C_L, lo, hi)
            junction = transition_intervals(act, nlp.N, nlp.d)
            long_junction = junction & (nlp.h > 1e-3)
            flag_du = (dC > 0.05) | long_junction
            if not (flag.any() or flag_du.any()):
                mesh_ok, note = True, "no interval to refine"
                break
            pieces = refinement_pieces(err, o.defect_tol, nlp.d, halve=flag_du)
            if pieces.sum() > o.max_intervals:
                note = f"mesh limit {o.max_intervals} intervals"
                break
            new = _TimeNLP(self.problem, split_mesh(nlp.mesh, pieces), o.degree, nlp.form,
                           self.cl_bounds, nlp.T_ref)
            Xn, Un = _interp_time(nlp, X, U, new.tau)
            wn = np.r_[((Xn - new.x_off[:, None]) / new.xs[:, None]).ravel(order="F"),
                       Un[:, 1:].ravel(order="F"), T / new.T_ref]
            nxt = self._solve(new, np.clip(wn, new.lbw, new.ubw), J_ref, "warm")
            if not nxt["ok"]:
                res = nxt
                break
            change = abs(nxt["J"] - res["J"]) / abs(nxt["J"])
            res = nxt
            Xn, Un, Tn = new.unpack(nxt["w"])
            if (change < o.tol and not (new.defect_estimate(Xn, Un, Tn) > 10 * o.defect_tol).any()
                    and not long_junction.any()):
                mesh_ok, note = True, f"relative change of J {change:.2g}"
                break
        if res["ok"]:
            pol = self._polish(res)
            if pol is not None:
                res = pol
        return self._assemble(res, mesh_ok, note, started)

    def _polish(self, res):
        nlp = res["nlp"]
        X, U, T = nlp.unpack(res["w"])
        lift = _TimeNLP(self.problem, nlp.mesh, nlp.d, _LIFT, self.cl_bounds, nlp.T_ref)
        C0 = np.clip(U[0], *self.cl_bounds)
        sl = slice(lift.nx, lift.nx + lift.M)
        lo = np.maximum(C0 - 0.05, self.cl_bounds[0])
        hi = np.minimum(C0 + 0.05, self.cl_bounds[1])
        lift.lbw[sl], lift.ubw[sl] = lo, hi
        w0 = lift.pack(X[0], X[1], X[2], C0, T)
        pol = self._solve(lift, w0, res["J_ref"], "polish")
        if not pol["ok"]:
            return None
        Cp = lift.unpack(pol["w"])[1][0]
        if (((lo > self.cl_bounds[0]) & (Cp <= lo + 1e-9)).any()
                or ((hi < self.cl_bounds[1]) & (Cp >= hi - 1e-9)).any()
                or abs(pol["J"] - res["J"]) > 1e-6 * abs(res["J"])):
            return None
        return pol

    def _assemble(self, res, mesh_ok, note, started) -> Solution:
        pr = self.problem
        nlp: _TimeNLP = res["nlp"]
        X, U, T = nlp.unpack(res["w"])
        r, V, g = X
        C_L = U[0]
        b0 = nlp.rad.control_basis(np.array([0.0]))[0]
        C_full = np.r_[float(C_L[: nlp.d] @ b0), C_L]
        mu = pr.earth.mu_km3_s2
        e = mu / r - 0.5 * V * V
        em = energy_model(pr)
        finite = bool(np.all(np.isfinite(np.r_[r, V, g, C_full])))
        pq = em.path_quantities(e, V, g, C_full) if finite else {}
        lam = nlp.costates(res["lam_g"], res["J_ref"])
        p_V = lam[1] - lam[0] * r * r * V / mu
        traj = {"e": e, "t": T * nlp.tau, "V": V, "gamma": g, "C_L": C_full, "p_V": p_V,
                "p_gamma": lam[2]}
        for k in ("altitude_km", "qdot_w_cm2", "load_g", "dynamic_pressure_kpa"):
            traj[k] = pq.get(k, np.full(e.shape, np.nan))
        trust_hit = []
        for side in (0, 1):
            if self.trust[side] and finite:
                b = self.cl_bounds[side]
                hit = np.abs(C_L - b) <= 1e-4 * abs(b)
                trust_hit += active_runs(hit, e[1:])
        verification: dict = {}
        if not res["ok"]:
            status = ipopt_status(res["status"])
            status = Status.NLP_FAILED if status == Status.SUCCESS else status
            detail = f"IPOPT: {res['status']} on {nlp.N} intervals"
        elif trust_hit:
            status, detail = Status.DEGENERATE_CONTROL, (
                f"|C_L| reached the trust bound {self.box:g} (1.5 times the energy-domain "
                f"solution's largest |C_L|, at least cl_trust = {self.o.cl_trust:g})")
        elif not mesh_ok:
            status, detail = Status.MESH_LIMIT, note
        elif not np.all(np.diff(e) > 0):
            status, detail = Status.VERIFICATION_FAILED, "the energy is not monotonic in time"
        else:
            status, detail = Status.SUCCESS, f"{nlp.N} intervals of degree {nlp.d}, {note}"
        sched = None
        if finite:
            sched = CollocationSchedule(T * nlp.mesh, C_L.reshape(nlp.N, nlp.d), nlp.d,
                                        pr.cl_bounds)
        if status == Status.SUCCESS and self.o.verify and sched is not None:
            verification = _verify_time(pr, sched, float(T), self.o.tolerances)
            if not verification["passed"]:
                status = Status.VERIFICATION_FAILED
                detail = "; ".join(verification["failures"])
        g_all = np.asarray(nlp.blocks.fg(res["w"], res["J_ref"])[1]).ravel()
        blk = g_all[: nlp.N * nlp.nc].reshape(nlp.N, nlp.nc)
        residuals = {"max_defect": float(np.max(np.abs(blk[:, : nlp.n_defect]))),
                     "boundary": float(np.max(np.abs(g_all[nlp.N * nlp.nc:]
                                                     - nlp.lbg[nlp.N * nlp.nc:])))}
        return Solution(
            success=status == Status.SUCCESS, status=status, message=message_for(status, detail),
            method="direct-time", nit=self.nit, nfev=self.nfev, residuals=residuals,
            cost=float(res["J"]), trajectory=traj, verification=verification, problem=pr,
            p0=np.array([p_V[0], lam[2, 0]]), solve_time_s=time.perf_counter() - started,
            extra={"T": float(T), "lam_r": lam[0], "lam_V": lam[1], "lam_gamma": lam[2],
                   "history": self.history, "form": nlp.form, "control_of_t": sched,
                   "mesh": {"intervals": nlp.N, "degree": nlp.d, "tau": nlp.mesh.tolist(),
                            "converged": mesh_ok, "note": note}},
        )


def _verify_time(problem, sched, T: float, tol: VerificationTolerances) -> dict:
    """Fly C_L(t) (the collocation's own piecewise polynomial, held at its last value after T)
    and compare the exit (the crossing of the top of the atmosphere) with the required state.

    The flight is :func:`~aeroassist.solvers.verification.fly_schedule` (compiled CVODES, rtol
    = atol = 1e-12, the schedule's polynomials as CasADi expressions of t, on a grid of at most
    0.1 s up to 1.3 T; scipy's DOP853 through a Python right-hand side took ~2 s per flight in
    the study)."""
    from ._core import quiet_failures
    from .verification import fly_schedule

    t_max = max(1.3 * T, T + 30.0)
    try:
        with quiet_failures():
            fly = fly_schedule(problem, lambda t: sched.expression(ca.fmin(t, T)),
                               (problem.e1, problem.e2), t_max, rtol=1e-12, atol=1e-12,
                               n_grid=max(2000, int(t_max / 0.1)), of="time", stop="exit")
        status, t_f = fly["time_domain_status"], fly["time_domain_flight_time_s"]
        dV, dg = fly["exit_V_error"], fly["exit_gamma_error"]
    except RuntimeError as exc:
        status, t_f, dV, dg = f"failed ({exc})", math.nan, math.inf, math.inf
    out = {"time_domain_status": status, "time_domain_flight_time_s": t_f,
           "exit_V_error": float(dV), "exit_gamma_error": float(dg),
           "exit_time_error_s": float(t_f - T),
           "control_interpolation": "CollocationSchedule in t",
           "tolerances": {"exit_V_km_s": tol.exit_V_km_s, "exit_gamma_rad": tol.exit_gamma_rad}}
    bad = []
    if status != "exit":
        bad.append(f"the re-integration ended by {status}")
    if not abs(out["exit_V_error"]) <= tol.exit_V_km_s:
        bad.append(f"exit V error {out['exit_V_error']:.3g} km/s")
    if not abs(out["exit_gamma_error"]) <= tol.exit_gamma_rad:
        bad.append(f"exit gamma error {out['exit_gamma_error']:.3g} rad")
    out["passed"], out["failures"] = not bad, bad
    return out


def _interp_time(nlp: _TimeNLP, X, U, tau_new):
    """States (3, n) and controls (nu, n) of ``nlp``'s interpolants at ``tau_new``."""
    d = nlp.d
    k = np.clip(np.searchsorted(nlp.mesh, tau_new, side="right") - 1, 0, nlp.N - 1)
    s = (tau_new - nlp.mesh[k]) / nlp.h[k]
    kk = np.arange(nlp.N)[:, None] * d + np.arange(d + 1)[None, :]
    Xk = np.transpose(X[:, kk], (1, 0, 2))
    Uk = np.transpose(U.reshape(nlp.nu, nlp.N, d), (1, 0, 2))
    bx, _ = nlp.rad.state_basis(s)
    bu = nlp.rad.control_basis(s)
    return (np.einsum("nij,nj->in", Xk[k], bx), np.einsum("nij,nj->in", Uk[k], bu))
