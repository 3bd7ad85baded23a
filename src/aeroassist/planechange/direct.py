"""Direct transcription of the plane change in the time domain: LGR collocation, IPOPT, mesh
refinement, co-states from the multipliers.

The energy-domain direct method's NLP is tied to its problem, so this module has its own small
Legendre-Gauss-Radau transcription (on the package's Radau tables, :mod:`aeroassist.solvers.radau`)
on ``tau = t / T`` in [0, 1], ``T`` free:

* states ``X`` (5, N d + 1) at the interval starts and the Radau points (the last is the
  interval's end), controls ``U`` (2, N d) at the Radau points, the final time ``T``;
* defects ``X_k C - h_k T f(X_k, U_k) = 0`` (d per interval and state);
* the heating limit as ``ln(q/q_coeff) <= ln(qdot_max/q_coeff)`` at every Radau point;
* ``h(T) = h_exit`` and ``cos(phi_T) cos(psi_T) = cos(delta_i)`` (for ``delta_i = 0``, where
  that constraint has no gradient: ``psi_T = 0`` and, after the heating rows, ``phi_T = 0``);
* optionally (``exit_apogee_radius_km``), after the heating rows, the exit orbit's apogee:
  ``eps R^2 + R - h^2/2 = 0``, the apsis equation in scaled units (mu = 1);
* objective ``-v(T) + eps sum |dU/dtau|^2 dtau``: a tiny control-rate penalty that makes the
  controls determinate where they do nothing (the near-vacuum ends); its effect on ``v(T)`` is
  measured by re-solving with another ``eps`` (:func:`regularisation_effect`).

With ``L = -v(T) + lam_g . g`` (CasADi's sign), the co-state at Radau point r of interval k is
``lambda(t_kr) = -lam_g[k, r] / B_r`` (``B`` the Radau weights on [0, 1]; the ``h_k`` of the
quadrature cancels against the ``h_k`` that multiplies the defect); transversality then requires
``lambda_v(T) = -1`` and, the final time being free and the system autonomous, ``H = lambda . f =
0`` all along: both are reported.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from ..solvers.nlp import ipopt_solver, run_ipopt
from ..solvers.radau import Radau
from ..solvers.result import Status, message_for
from .dynamics import N_U, N_X, functions
from .problem import PlaneChangeProblem

__all__ = ["PlaneChangeDirect", "PlaneChangeSolution", "costates_at", "reintegrate"]

_IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class PlaneChangeSolution:
    """A direct solution.  Arrays are sampled at the nodes ``t_s`` (n,) (states) and at the Radau
    points ``t_u_s`` (m,) (controls, co-states, H); states are in km, km/s and rad."""

    success: bool
    status: Status
    message: str
    nit: int
    v_f_km_s: float
    t_f_s: float
    t_s: np.ndarray
    states: dict
    t_u_s: np.ndarray
    C_L: np.ndarray
    sigma_rad: np.ndarray
    qdot_w_cm2: np.ndarray
    costates: np.ndarray
    hamiltonian: np.ndarray
    mesh: np.ndarray
    degree: int
    history: list = field(default_factory=list)
    active: dict = field(default_factory=dict)
    max_defect_estimate: float = math.nan
    X_bar: np.ndarray | None = None
    U: np.ndarray | None = None
    T_bar: float = math.nan
    #: Multipliers of ``h(T) = h_exit`` and ``cos(phi) cos(psi) = cos(delta_i)`` (the ``nu_h``,
    #: ``nu`` of the indirect method's transversality conditions).
    terminal_multipliers: tuple[float, float] = (math.nan, math.nan)

    @property
    def peak_qdot_w_cm2(self) -> float:
        """Largest heating rate at the collocation points, W/cm^2."""
        return float(np.max(self.qdot_w_cm2))


@dataclass(frozen=True, slots=True)
class PlaneChangeDirect:
    """LGR collocation with mesh refinement: ``PlaneChangeDirect(mesh=24, degree=6).solve(p)``.

    Parameters
    ----------
    mesh : int
        Initial number of intervals; the initial mesh is clustered at both ends (where the
        vehicle leaves and meets the atmosphere).
    degree : int
        Radau points per interval.
    defect_tol : float
        Refinement splits every interval whose largest scaled dynamics residual (times its
        width) exceeds this.
    v_tol : float
        and stops when, in addition, ``v(T)`` changed by less than this (relative) from the
        previous mesh's solution (or the guess's).
    max_refinements, max_intervals : int
    eps_rate : float
        Weight of the control-rate penalty (see the module doc).
    ipopt_tol : float
    """

    mesh: int = 24
    degree: int = 6
    defect_tol: float = 1e-10
    v_tol: float = 1e-11
    max_refinements: int = 8
    max_intervals: int = 600
    eps_rate: float = 1e-10
    ipopt_tol: float = 1e-13
    max_iter: int = 3000

    def __post_init__(self) -> None:
        if int(self.mesh) < 2 or not 2 <= int(self.degree) <= 12:
            raise ValueError("mesh >= 2 intervals and degree in 2..12")
        for name in ("defect_tol", "v_tol", "ipopt_tol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r}: must be a finite number > 0")
        if not (math.isfinite(self.eps_rate) and self.eps_rate >= 0):
            raise ValueError(f"eps_rate = {self.eps_rate!r}: must be a finite number >= 0")

    def solve(
        self,
        problem: PlaneChangeProblem,
        guess: PlaneChangeSolution | None = None,
        *,
        mesh: np.ndarray | None = None,
        warm_start: bool = True,
    ) -> PlaneChangeSolution:
        """Solve with mesh refinement from ``guess`` (a previous solution) or a generic guess.

        ``warm_start=False``: the first NLP starts from ``guess`` with IPOPT's cold settings
        (adaptive barrier parameter) -- for a guess that solved *another* problem (e.g. a step
        of a continuation in ``delta_i``), from which the warm settings (barrier parameter
        1e-9) stall; the refinements are warm either way.
        """
        col = Radau(int(self.degree))
        if mesh is None:
            s = np.linspace(0.0, 1.0, int(self.mesh) + 1)
            mesh = 0.5 * s + 0.5 * (0.5 - 0.5 * np.cos(np.pi * s))
        mesh = np.asarray(mesh, dtype=float)
        history: list[dict] = []
        prev = guess
        if prev is None and problem.qdot_max_w_cm2 is not None:
            # A low heating limit can make IPOPT give up from the generic guess (measured:
            # 600 BTU/ft^2/s, Infeasible_Problem_Detected); the problem without it is easy, and
            # its solution on the initial mesh is the starting point.
            free = dataclasses.replace(problem, qdot_max_w_cm2=None)
            nlp = _NLP(self, free, col, mesh)
            res = nlp.run(nlp.guess(None))
            if res["return_status"] in _IPOPT_OK:
                prev = nlp.solution(res, [])
        # The guess's v(T) counts as the previous solve's (a re-solve on a given mesh converges
        # if v(T) moves by less than v_tol from it).
        v_prev = math.nan if guess is None else guess.v_f_km_s
        nit = 0
        sol = None
        for it in range(int(self.max_refinements) + 1):
            nlp = _NLP(self, problem, col, mesh)
            w0 = nlp.guess(prev)
            res = nlp.run(w0, warm=prev is not None and (warm_start or it > 0))
            nit += res["nit"]
            sol = nlp.solution(res, history)
            err = nlp.defect_estimate(res["w"])
            v = sol.v_f_km_s
            history.append(
                {
                    "intervals": len(mesh) - 1,
                    "v_f_km_s": v,
                    "t_f_s": sol.t_f_s,
                    "ipopt": res["return_status"],
                    "nit": res["nit"],
                    "max_defect_estimate": float(err.max()),
                }
            )
            if res["return_status"] not in _IPOPT_OK:
                return _replace(
                    sol,
                    success=False,
                    status=Status.NLP_FAILED,
                    nit=nit,
                    message=message_for(Status.NLP_FAILED, res["return_status"]),
                    max_defect_estimate=float(err.max()),
                )
            converged = err.max() <= self.defect_tol and abs(v - v_prev) <= self.v_tol * abs(v)
            if converged:
                return _replace(sol, nit=nit, max_defect_estimate=float(err.max()))
            if it == self.max_refinements:
                break
            new = _refine(mesh, err, self.defect_tol, col.d)
            if len(new) - 1 > self.max_intervals:
                return _replace(
                    sol,
                    success=False,
                    status=Status.MESH_LIMIT,
                    nit=nit,
                    message=message_for(Status.MESH_LIMIT, f"{len(new) - 1} intervals needed"),
                    max_defect_estimate=float(err.max()),
                )
            mesh, prev, v_prev = new, sol, v
        return _replace(
            sol,
            success=False,
            status=Status.MAX_ITERATIONS,
            nit=nit,
            message=message_for(Status.MAX_ITERATIONS, f"{self.max_refinements} mesh refinements"),
            max_defect_estimate=float(history[-1]["max_defect_estimate"]),
        )


def _replace(sol, **changes):
    return dataclasses.replace(sol, **changes)


def _refine(mesh: np.ndarray, err: np.ndarray, tol: float, d: int) -> np.ndarray:
    """Split each interval with ``err > tol`` into ``ceil((err/tol)^(1/(d+1)))`` pieces (2..4)."""
    pts = [mesh[:1]]
    for k in range(len(mesh) - 1):
        a, b = mesh[k], mesh[k + 1]
        n = 1
        if err[k] > tol:
            n = int(min(4, max(2, math.ceil((err[k] / tol) ** (1.0 / (d + 1))))))
        pts.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(pts)


class _NLP:
    def __init__(
        self, opts: PlaneChangeDirect, problem: PlaneChangeProblem, col: Radau, mesh: np.ndarray
    ) -> None:
        self.opts, self.problem, self.col, self.mesh = opts, problem, col, mesh
        fns = functions(problem)
        self.fns = fns
        sc = fns.scales
        self.sc = sc
        N, d = len(mesh) - 1, col.d
        self.N, self.d = N, d
        nx, nu = N * d + 1, N * d
        self.nx, self.nu = nx, nu
        X = ca.SX.sym("X", N_X, nx)
        U = ca.SX.sym("U", N_U, nu)
        T = ca.SX.sym("T")
        self.h = np.diff(mesh)
        # Node times tau (nx,) and Radau-point times (nu,)
        self.tau_x = np.r_[0.0, (mesh[:-1, None] + self.h[:, None] * col.tau[None, 1:]).ravel()]
        self.tau_u = self.tau_x[1:]
        F = fns.f.map(nu)(X[:, 1:], U)
        C = ca.DM(col.C)
        g = []
        for k in range(N):
            Xk = X[:, k * d : k * d + d + 1]
            g.append(ca.vec(ca.mtimes(Xk, C) - self.h[k] * T * F[:, k * d : (k + 1) * d]))
        g = [ca.vertcat(*g)]
        lbg = [np.zeros(N_X * nu)]
        ubg = [np.zeros(N_X * nu)]
        # Terminal conditions
        xf = X[:, -1]
        h_exit_bar = problem.exit_altitude_km / sc.scale_height_km
        if problem.delta_i_rad > 0.0:
            incl = ca.cos(xf[0]) * ca.cos(xf[4]) - math.cos(problem.delta_i_rad)
        else:
            # cos(phi) cos(psi) = 1 has no gradient at its solution: psi_f = 0 here, phi_f = 0
            # among the trailing constraints
            incl = xf[4]
        g += [xf[1] - h_exit_bar, incl]
        lbg += [np.zeros(2)]
        ubg += [np.zeros(2)]
        self.n_dyn = N_X * nu
        ratio = problem.qdot_max_ratio
        self.heat = ratio is not None
        if self.heat:
            g.append(ca.vec(fns.log_q.map(nu)(X[:, 1:])))
            lbg.append(np.full(nu, -np.inf))
            ubg.append(np.full(nu, math.log(ratio)))
        # Trailing terminal constraints (after the heating rows, whose multipliers are read by
        # position): phi_f = 0 for delta_i = 0, the exit orbit's apogee.
        trailing = []
        if problem.delta_i_rad == 0.0:
            trailing.append(xf[0])
        if problem.exit_apogee_radius_km is not None:
            # An apsis R of the orbit through (r, v, gamma) solves eps R^2 + R - h^2/2 = 0 (mu = 1,
            # eps = v^2/2 - 1/r, h = r v cos(gamma)); R above the exit radius is the apogee.
            R = problem.exit_apogee_radius_km / sc.length_km
            r_f = 1.0 + sc.eta * xf[1]
            eps = 0.5 * xf[2] * xf[2] - 1.0 / r_f
            h_f = r_f * xf[2] * ca.cos(xf[3])
            trailing.append(eps * R * R + R - 0.5 * h_f * h_f)
        self.n_trailing = len(trailing)
        if trailing:
            g.append(ca.vertcat(*trailing))
            lbg.append(np.zeros(len(trailing)))
            ubg.append(np.zeros(len(trailing)))
        # Objective: -v(T) plus the control-rate penalty over consecutive Radau points
        dt = np.diff(self.tau_u)
        dU = U[:, 1:] - U[:, :-1]
        wts = ca.DM(1.0 / dt).T
        pen = ca.sum2(ca.sum1(dU * dU) * wts)
        J = -xf[2] + opts.eps_rate * pen
        w = ca.vertcat(ca.vec(X), ca.vec(U), T)
        self.nlp = {"x": w, "f": J, "g": ca.vertcat(*g)}
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        # Bounds
        x0 = np.array(
            [
                0.0,
                problem.entry_altitude_km / sc.scale_height_km,
                problem.entry_speed_km_s / sc.speed_km_s,
                problem.entry_gamma_rad,
                0.0,
            ]
        )
        self.x0 = x0
        lo = np.array([-1.5, 0.0, 0.3, -0.6, -1.5])
        hi = np.array([1.5, 2.0 * x0[1], max(1.3, 1.01 * x0[2]), 0.6, 1.5])
        LX = np.repeat(lo[:, None], nx, axis=1)
        UX = np.repeat(hi[:, None], nx, axis=1)
        LX[:, 0] = UX[:, 0] = x0
        LU = np.repeat(np.array([0.0, problem.sigma_min_rad])[:, None], nu, axis=1)
        UU = np.repeat(np.array([problem.C_L_max, problem.sigma_max_rad])[:, None], nu, axis=1)
        self.lbx = np.r_[LX.ravel(order="F"), LU.ravel(order="F"), 0.2]
        self.ubx = np.r_[UX.ravel(order="F"), UU.ravel(order="F"), 5.0]
        self.X, self.U, self.T = X, U, T

    # -- variables ---------------------------------------------------------------------------
    def split(self, w):
        w = np.asarray(w, dtype=float).ravel()
        nX = N_X * self.nx
        X = w[:nX].reshape((N_X, self.nx), order="F")
        U = w[nX : nX + N_U * self.nu].reshape((N_U, self.nu), order="F")
        return X, U, float(w[-1])

    def guess(self, prev: PlaneChangeSolution | None) -> np.ndarray:
        if prev is None:
            X, U, T = _generic_guess(self.problem, self.sc, self.tau_x, self.tau_u)
        else:
            X = _interp_state(prev, self.tau_x)
            U = _interp_control(prev, self.tau_u, self.problem)
            T = prev.T_bar
        return np.r_[X.ravel(order="F"), U.ravel(order="F"), T]

    def run(self, w0: np.ndarray, warm: bool = False) -> dict:
        ipopt = {
            "tol": self.opts.ipopt_tol,
            "max_iter": self.opts.max_iter,
            "acceptable_tol": 1e-10,
            "acceptable_iter": 50,
            "constr_viol_tol": 1e-13,
            "mu_strategy": "adaptive",
            "nlp_scaling_method": "none",
        }
        if warm:
            # From the previous mesh's solution: a fixed small barrier parameter and bound push
            # keep IPOPT near it.  With the adaptive strategy the zero initial multipliers (dual
            # infeasibility 1) made it raise mu to 10^-1.6 and wander to another KKT point (a
            # skip to the altitude box, t_f = 2626 s) from the converged 97-interval solution;
            # monotone from mu = 1e-9 re-converges in 4 iterations.
            ipopt.update(mu_strategy="monotone", mu_init=1e-9, bound_push=1e-12,
                         bound_frac=1e-12)
        return run_ipopt(ipopt_solver("pc", self.nlp, ipopt), x0=w0, lbx=self.lbx,
                         ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)

    # -- a posteriori ------------------------------------------------------------------------
    def defect_estimate(self, w: np.ndarray) -> np.ndarray:
        """Largest residual ``|x_poly' - T f(x_poly, u_poly)| h_k`` of each interval, sampled
        between the Radau points (where collocation does not force it to zero)."""
        X, U, T = self.split(w)
        col, d = self.col, self.d
        s = np.sort(np.r_[0.5 * (col.tau[:-1] + col.tau[1:]), 0.25 * col.tau[1]])
        Vs, Ds = col.state_basis(s)
        Cs = col.control_basis(s)
        err = np.zeros(self.N)
        for k in range(self.N):
            Xk = X[:, k * d : k * d + d + 1]
            Uk = U[:, k * d : (k + 1) * d]
            xs = Xk @ Vs.T
            us = Uk @ Cs.T
            fs = np.asarray(self.fns.f.map(len(s))(xs, us))
            res = Xk @ Ds.T - self.h[k] * T * fs
            err[k] = float(np.max(np.abs(res)))
        return err

    def solution(self, res: dict, history: list) -> PlaneChangeSolution:
        p, sc = self.problem, self.sc
        X, U, T = self.split(res["w"])
        lam = res["lam_g"][: self.n_dyn].reshape((N_X, self.nu), order="F")
        B = np.tile(self.col.B, self.N)
        costates = -lam / B[None, :]
        Hs = np.asarray(self.fns.H.map(self.nu)(X[:, 1:], U, costates)).ravel()
        t_s = self.tau_x * T * sc.time_s
        t_u = self.tau_u * T * sc.time_s
        qdot = self.fns.qdot_w_cm2(p, X[:, 1:])
        states = {
            "phi_rad": X[0],
            "altitude_km": X[1] * sc.scale_height_km,
            "V_km_s": X[2] * sc.speed_km_s,
            "gamma_rad": X[3],
            "psi_rad": X[4],
        }
        lam_g = res["lam_g"][: len(res["lam_g"]) - self.n_trailing]
        active = _active_arcs(p, t_u, qdot, U, lam_g, self)
        ok = res["return_status"] in _IPOPT_OK
        st = Status.SUCCESS if ok else Status.NLP_FAILED
        msg = (
            "converged: IPOPT solved the NLP and the mesh refinement met its tolerances"
            if ok
            else message_for(st, res["return_status"])
        )
        return PlaneChangeSolution(
            success=ok,
            status=st,
            message=msg,
            nit=res["nit"],
            v_f_km_s=float(X[2, -1] * sc.speed_km_s),
            t_f_s=float(T * sc.time_s),
            t_s=t_s,
            states=states,
            t_u_s=t_u,
            C_L=U[0].copy(),
            sigma_rad=U[1].copy(),
            qdot_w_cm2=qdot,
            costates=costates,
            hamiltonian=Hs,
            mesh=self.mesh.copy(),
            degree=self.d,
            history=history,
            active=active,
            X_bar=X,
            U=U,
            T_bar=T,
            terminal_multipliers=(
                float(res["lam_g"][self.n_dyn]),
                float(res["lam_g"][self.n_dyn + 1]),
            ),
        )


_ACTIVE_REL = 1e-7


def _runs(mask: np.ndarray, t: np.ndarray) -> list[list[float]]:
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if start is not None and (not m or i == len(mask) - 1):
            end = i if m else i - 1
            out.append([float(t[start]), float(t[end])])
            start = None
    return out


def _active_arcs(p, t_u, qdot, U, lam_g, nlp) -> dict:
    """Where each limit holds with equality (to a relative 1e-7 of its range), as time runs."""
    out = {}
    if p.qdot_max_w_cm2 is not None:
        out["qdot_max"] = _runs(qdot >= p.qdot_max_w_cm2 * (1.0 - _ACTIVE_REL), t_u)
        # The multipliers tell an arc from a touch point: their sum over the arc, per point.
        mu = lam_g[nlp.n_dyn + 2 :]
        out["qdot_max_multipliers"] = [
            {
                "t_s": [a, b],
                "points": int(np.sum((t_u >= a) & (t_u <= b))),
                "sum": float(np.sum(mu[(t_u >= a) & (t_u <= b)])),
            }
            for a, b in out["qdot_max"]
        ]
    span = p.C_L_max
    out["C_L_min"] = _runs(U[0] <= _ACTIVE_REL * span, t_u)
    out["C_L_max"] = _runs(U[0] >= p.C_L_max - _ACTIVE_REL * span, t_u)
    span = p.sigma_max_rad - p.sigma_min_rad
    out["sigma_min"] = _runs(U[1] <= p.sigma_min_rad + _ACTIVE_REL * span, t_u)
    out["sigma_max"] = _runs(U[1] >= p.sigma_max_rad - _ACTIVE_REL * span, t_u)
    return out


def _generic_guess(problem, sc, tau_x, tau_u):
    """A dip to about 60 km and back, speed falling by 15 %, heading turning by delta_i."""
    x0 = np.array(
        [
            0.0,
            problem.entry_altitude_km / sc.scale_height_km,
            problem.entry_speed_km_s / sc.speed_km_s,
            problem.entry_gamma_rad,
            0.0,
        ]
    )
    hb_f = problem.exit_altitude_km / sc.scale_height_km
    hb_low = 60.0 / sc.scale_height_km
    s = tau_x
    X = np.empty((N_X, len(s)))
    X[0] = 0.05 * np.sin(np.pi * s) * problem.delta_i_rad
    X[1] = x0[1] + (hb_f - x0[1]) * s - (x0[1] - hb_low) * np.sin(np.pi * s)
    X[2] = x0[2] * (1.0 - 0.15 * s)
    X[3] = x0[3] * np.cos(np.pi * s)
    X[4] = problem.delta_i_rad * s
    U = np.vstack([np.full(len(tau_u), 0.5), np.full(len(tau_u), 1.0)])
    T = 1000.0 / sc.time_s
    return X, U, T


def _interp_state(sol: PlaneChangeSolution, tau_new: np.ndarray) -> np.ndarray:
    col = Radau(sol.degree)
    return np.vstack([_poly_eval(sol.mesh, col, sol.X_bar[i], tau_new, True) for i in range(N_X)])


def _interp_control(sol: PlaneChangeSolution, tau_new: np.ndarray, problem) -> np.ndarray:
    """The controls' polynomials at ``tau_new``, clipped to the bounds (they may overshoot
    between Radau points)."""
    col = Radau(sol.degree)
    U = np.vstack([_poly_eval(sol.mesh, col, sol.U[i], tau_new, False) for i in range(N_U)])
    lo = np.array([0.0, problem.sigma_min_rad])
    hi = np.array([problem.C_L_max, problem.sigma_max_rad])
    return np.clip(U, lo[:, None], hi[:, None])


def costates_at(sol: PlaneChangeSolution, tau: np.ndarray) -> np.ndarray:
    """The multiplier co-state estimates (5, n) at ``tau = t/T`` (n,), by each interval's
    degree d-1 polynomial through its Radau-point values (as the controls are)."""
    col = Radau(sol.degree)
    tau = np.atleast_1d(np.asarray(tau, dtype=float))
    return np.vstack([_poly_eval(sol.mesh, col, sol.costates[i], tau, False) for i in range(N_X)])


def _poly_eval(mesh, col: Radau, values: np.ndarray, tau_new, state: bool) -> np.ndarray:
    """Evaluate the collocation polynomial (state: degree d through the interval's d+1 nodes;
    control: degree d-1 through its d Radau points) at ``tau_new``."""
    d = col.d
    k = np.clip(np.searchsorted(mesh, tau_new, side="right") - 1, 0, len(mesh) - 2)
    s = (tau_new - mesh[k]) / (mesh[k + 1] - mesh[k])
    out = np.empty(len(tau_new))
    if state:
        V, _ = col.state_basis(s)
        for i in range(len(tau_new)):
            out[i] = V[i] @ values[k[i] * d : k[i] * d + d + 1]
    else:
        V = col.control_basis(s)
        for i in range(len(tau_new)):
            out[i] = V[i] @ values[k[i] * d : (k[i] + 1) * d]
    return out


def reintegrate(
    problem: PlaneChangeProblem,
    sol: PlaneChangeSolution,
    *,
    rtol: float = 1e-13,
    atol: float = 1e-14,
) -> dict:
    """Fly the found controls with the time-domain equations (DOP853, interval by interval, the
    controls being the collocation's degree d-1 polynomials clipped to their bounds) and
    compare the end state with the terminal conditions and with the collocation's.

    Returns
    -------
    dict
        ``h_f_error_km``, ``cos_error`` (``cos phi cos psi - cos delta_i``), ``v_f_km_s`` and
        ``v_f_rel_diff`` (against the collocation), ``max_state_diff`` (scaled, at the nodes).
    """
    fns = functions(problem)
    sc = fns.scales
    col = Radau(sol.degree)
    mesh, T, d = sol.mesh, sol.T_bar, sol.degree
    lo = np.array([0.0, problem.sigma_min_rad])
    hi = np.array([problem.C_L_max, problem.sigma_max_rad])
    x = sol.X_bar[:, 0].copy()
    max_diff = 0.0
    for k in range(len(mesh) - 1):
        Uk = sol.U[:, k * d : (k + 1) * d]
        a, b = mesh[k], mesh[k + 1]

        def rhs(tau, y, Uk=Uk, a=a, b=b):
            s = (tau - a) / (b - a)
            u = np.clip(Uk @ col.control_basis(np.array([s]))[0], lo, hi)
            return T * np.asarray(fns.f(y, u)).ravel()

        r = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=rtol, atol=atol)
        if not r.success:
            raise RuntimeError(f"re-integration failed in interval {k}: {r.message}")
        x = r.y[:, -1]
        max_diff = max(max_diff, float(np.max(np.abs(x - sol.X_bar[:, (k + 1) * d]))))
    h_err = x[1] * sc.scale_height_km - problem.exit_altitude_km
    cos_err = math.cos(x[0]) * math.cos(x[4]) - math.cos(problem.delta_i_rad)
    v_f = x[2] * sc.speed_km_s
    return {
        "h_f_error_km": float(h_err),
        "h_f_rel_error": float(h_err / problem.exit_altitude_km),
        "cos_error": float(cos_err),
        "v_f_km_s": float(v_f),
        "v_f_rel_diff": float((v_f - sol.v_f_km_s) / sol.v_f_km_s),
        "max_state_diff": max_diff,
    }
