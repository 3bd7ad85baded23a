"""A direct cross-check of :func:`~.energy_indirect.solve_plane_change`: the report's pass with a
plane change transcribed in the *time* domain (Legendre-Gauss-Radau collocation, IPOPT).

The time-domain problem is the one the energy-domain TPBVP was derived from: the equations
(1)-(6) at omega = 0 (:func:`~aeroassist.dynamics.time_domain.full_rates`, without the
longitude) for ``x = (phi, r, V, gamma, psi)``, the lift components ``(C_L cos(sigma), C_L
sin(sigma))`` as controls (the report's unbounded C_L with sigma in [-pi/2, pi/2]), free final
time, the cost (30) ``J = int
(c1 Qdot^2 + c2 D/m) dt`` (equal to (32) by eq. 33), entry at the top of the atmosphere with
``phi = psi = 0``, exit at the top with ``V = V_l``, ``gamma = gamma_l`` and ``cos(phi)
cos(psi) = cos(delta_i)``.  No path limits.  The collocation machinery (points, derivative
matrix, weights, mesh refinement rule) is that of :mod:`.direct` (Betts' problem).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..dynamics.time_domain import aerodynamics, full_rates
from ..solvers.nlp import ipopt_solver, run_ipopt
from ..solvers.radau import Radau
from .direct import _refine

__all__ = ["ReportPlaneChangeDirect"]

_IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True, slots=True)
class ReportPlaneChangeDirect:
    """LGR collocation of the report's plane change in time: ``ReportPlaneChangeDirect().solve(
    problem, guess)``.

    Parameters
    ----------
    mesh : int
        Initial intervals (clustered at both ends).
    degree : int
        Radau points per interval.
    refinements : int
        Mesh refinements after the first solve (each splits the intervals whose defect
        estimate exceeds ``defect_tol``); the history of J over the meshes is returned.
    defect_tol, ipopt_tol : float
    """

    mesh: int = 40
    degree: int = 6
    refinements: int = 2
    defect_tol: float = 1e-9
    ipopt_tol: float = 1e-12

    def solve(self, problem, guess) -> dict:
        """Solve from ``guess`` (a :class:`~aeroassist.solvers.result.Solution` with ``t, V,
        gamma, C_L`` and optionally ``sigma, psi, phi``; its altitude gives r).

        Returns a dict: ``success``, ``J``, ``t_f_s``, ``history`` (per mesh: intervals, J,
        t_f, IPOPT status, iterations, largest defect estimate), ``t_s``, ``X`` (5, n) and the
        controls ``t_u_s``, ``U`` (2, m), the lift components ``(C_L cos(sigma), C_L
        sin(sigma))``.
        """
        col = Radau(int(self.degree))
        s = np.linspace(0.0, 1.0, int(self.mesh) + 1)
        mesh = 0.5 * s + 0.5 * (0.5 - 0.5 * np.cos(np.pi * s))
        tr = guess.trajectory
        T0 = float(tr["t"][-1] - tr["t"][0])
        tg = (np.asarray(tr["t"]) - tr["t"][0]) / T0
        rE = problem.earth.radius_km
        zeros = np.zeros_like(tg)
        Xg = np.vstack(
            [
                tr.get("phi", zeros),
                tr["altitude_km"] + rE,
                tr["V"],
                tr["gamma"],
                tr.get("psi", zeros),
            ]
        )
        sig = tr.get("sigma", zeros)
        Ug = np.vstack([tr["C_L"] * np.cos(sig), tr["C_L"] * np.sin(sig)])
        history, out = [], None
        w_prev = None
        for it in range(int(self.refinements) + 1):
            nlp = _NLP(problem, col, mesh)
            if w_prev is None:
                w0 = nlp.pack_from(tg, Xg, Ug, T0)
            else:
                w0 = nlp.pack_from(*w_prev)
            res = nlp.run(w0)
            X, U, T = nlp.split(res["w"])
            err = nlp.defect_estimate(res["w"])
            history.append(
                {
                    "intervals": len(mesh) - 1,
                    "J": res["f"],
                    "t_f_s": T,
                    "ipopt": res["return_status"],
                    "nit": res["nit"],
                    "max_defect_estimate": float(err.max()),
                }
            )
            out = {
                "success": res["return_status"] in _IPOPT_OK,
                "J": res["f"],
                "t_f_s": T,
                "history": history,
                "t_s": nlp.tau_x * T,
                "X": X,
                "t_u_s": nlp.tau_u * T,
                "U": U,
            }
            if not out["success"] or it == int(self.refinements):
                break
            w_prev = (nlp.tau_x, X, np.hstack([U[:, :1], U]), T)
            mesh = _refine(mesh, err, self.defect_tol, col.d)
        return out


class _NLP:
    """One transcription on one mesh (states scaled by ``_XS``)."""

    def __init__(self, problem, col: Radau, mesh: np.ndarray) -> None:
        self.problem, self.col, self.mesh = problem, col, mesh
        N, d = len(mesh) - 1, col.d
        self.N, self.d = N, d
        nx, nu = N * d + 1, N * d
        self.nx, self.nu = nx, nu
        self.h = np.diff(mesh)
        self.tau_x = np.r_[0.0, (mesh[:-1, None] + self.h[:, None] * col.tau[None, 1:]).ravel()]
        self.tau_u = self.tau_x[1:]
        rE = problem.earth.radius_km
        r_top = problem.top_radius_km
        self.XS = np.array([0.1, 100.0, problem.entry.speed_km_s, 0.1, 0.1])
        self.XO = np.array([0.0, rE, 0.0, 0.0, 0.0])  # r scaled as (r - rE)/100
        xs, us = ca.SX.sym("x", 5), ca.SX.sym("u", 2)
        x = ca.DM(self.XO) + ca.DM(self.XS) * xs
        phi, r, V, gamma, psi = (x[i] for i in range(5))
        x6 = ca.vertcat(0.0, phi, r, V, gamma, psi)
        C, sg = ca.SX.sym("C"), ca.SX.sym("sg")
        _, d_phi, d_r, d_V, d_g, d_psi = full_rates(problem, x6, C, sg, omega=0.0)
        f = ca.vertcat(d_phi, d_r, d_V, d_g, d_psi) / ca.DM(self.XS)
        a = aerodynamics(problem, r, V, C)
        L = problem.c1_time_domain * a["qdot"] ** 2 + problem.cost.c2bar * a["D_m"]  # (30)
        fl = ca.vertcat(f, L)

        # The controls are the lift components u = (C_L cos(sigma), C_L sin(sigma)): (1)-(6)
        # and (30) are A + B C_L^2 + Lc C_L cos(sigma) + Ls C_L sin(sigma), read off exactly
        # (Ls by AD at sigma = 0).  In (C_L, sigma) sigma jumps by pi where C_L changes sign
        # with lift across the plane, which a polynomial control cannot follow (measured: J
        # 4e-5 above the indirect optimum at 5 deg).  The report's case (C_L unbounded, sigma
        # in [-pi/2, pi/2]) is u in the whole plane; other bounds are not supported here.
        def at(c, b):
            return ca.substitute(fl, ca.vertcat(C, sg), ca.vertcat(c, b))

        A0 = at(0.0, 0.0)
        Lc = 0.5 * (at(1.0, 0.0) - at(-1.0, 0.0))
        B2 = 0.5 * (at(1.0, 0.0) + at(-1.0, 0.0)) - A0
        Ls = ca.substitute(ca.jacobian(fl, sg), ca.vertcat(C, sg), ca.vertcat(1.0, 0.0))
        out = A0 + B2 * (us[0] ** 2 + us[1] ** 2) + Lc * us[0] + Ls * us[1]
        self.f = ca.Function("f", [xs, us], [out[:5], out[5]])
        X = ca.SX.sym("X", 5, nx)
        U = ca.SX.sym("U", 2, nu)
        T = ca.SX.sym("T")
        F, Lq = self.f.map(nu)(X[:, 1:], U)
        C = ca.DM(col.C)
        g = []
        J = 0
        for k in range(N):
            Xk = X[:, k * d : k * d + d + 1]
            g.append(ca.vec(ca.mtimes(Xk, C) - self.h[k] * T * F[:, k * d : (k + 1) * d]))
            J += self.h[k] * T * ca.dot(ca.DM(col.B), Lq[k * d : (k + 1) * d].T)
        self.n_dyn = 5 * nu
        xf = ca.DM(self.XO) + ca.DM(self.XS) * X[:, -1]
        c = math.cos(problem.plane.delta_i_rad)
        g += [
            xf[1] - r_top,
            xf[2] - problem.exit.speed_km_s,
            xf[3] - problem.exit.gamma_rad,
            ca.cos(xf[0]) * ca.cos(xf[4]) - c,
        ]
        w = ca.vertcat(ca.vec(X), ca.vec(U), T)
        self.nlp = {"x": w, "f": J, "g": ca.vertcat(*g)}
        ng = self.n_dyn + 4
        self.lbg = self.ubg = np.zeros(ng)
        x0 = (
            np.array([0.0, r_top, problem.entry.speed_km_s, problem.entry.gamma_rad, 0.0]) - self.XO
        ) / self.XS
        lo = np.array([-15.0, 0.0, 0.1, -10.0, -15.0])  # scaled: |phi|, |psi| <= 1.5 rad
        hi = np.array([15.0, (r_top - rE + 1.0) / 100.0, 1.5, 10.0, 15.0])
        LX = np.repeat(lo[:, None], nx, axis=1)
        UX = np.repeat(hi[:, None], nx, axis=1)
        LX[:, 0] = UX[:, 0] = x0
        if problem.cl_bounds is not None or problem.plane.sigma_bounds != (
            -0.5 * math.pi,
            0.5 * math.pi,
        ):
            raise ValueError(
                "vehicle.C_L_min/C_L_max, plane.sigma_min_rad/sigma_max_rad: the direct "
                "cross-check takes the report's unbounded C_L and sigma in [-pi/2, pi/2]"
            )
        LU = np.full((2, nu), -math.inf)
        UU = np.full((2, nu), math.inf)
        self.lbx = np.r_[LX.ravel(order="F"), LU.ravel(order="F"), 10.0]
        self.ubx = np.r_[UX.ravel(order="F"), UU.ravel(order="F"), 5000.0]

    def split(self, w):
        """``(X (5, nx) unscaled, U (2, nu), T)`` from the NLP variables."""
        w = np.asarray(w, dtype=float).ravel()
        nX = 5 * self.nx
        X = w[:nX].reshape((5, self.nx), order="F")
        U = w[nX : nX + 2 * self.nu].reshape((2, self.nu), order="F")
        return self.XO[:, None] + self.XS[:, None] * X, U, float(w[-1])

    def pack_from(self, tau, X, U, T):
        """NLP variables interpolated from samples at ``tau`` in [0, 1] (unscaled X)."""
        Xi = np.vstack([np.interp(self.tau_x, tau, row) for row in X])
        Ui = np.vstack([np.interp(self.tau_u, tau, row) for row in U])
        Xs = (Xi - self.XO[:, None]) / self.XS[:, None]
        return np.r_[Xs.ravel(order="F"), Ui.ravel(order="F"), T]

    def run(self, w0):
        """IPOPT from ``w0``: :func:`~aeroassist.solvers.nlp.run_ipopt`'s ``{w, f,
        return_status, nit, ...}``."""
        ipopt = {"tol": 1e-12, "max_iter": 500, "acceptable_tol": 1e-10, "constr_viol_tol": 1e-12}
        return run_ipopt(ipopt_solver("pc_report", self.nlp, ipopt), x0=w0, lbx=self.lbx,
                         ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)

    def defect_estimate(self, w):
        """Largest scaled dynamics residual of each interval between the Radau points."""
        Xu, U, T = self.split(w)
        X = (Xu - self.XO[:, None]) / self.XS[:, None]
        col, d = self.col, self.d
        s = np.sort(np.r_[0.5 * (col.tau[:-1] + col.tau[1:]), 0.25 * col.tau[1]])
        Vs, Ds = col.state_basis(s)
        Cs = col.control_basis(s)
        err = np.zeros(self.N)
        for k in range(self.N):
            Xk = X[:, k * d : k * d + d + 1]
            Uk = U[:, k * d : (k + 1) * d]
            fs = np.asarray(self.f.map(len(s))(Xk @ Vs.T, Uk @ Cs.T)[0])
            err[k] = float(np.max(np.abs(Xk @ Ds.T - self.h[k] * T * fs)))
        return err
