"""A block-structured NLP with exact, assembled derivatives, solved by IPOPT.

Shared by the Radau transcriptions of :mod:`aeroassist.solvers.direct` (energy domain) and
:mod:`aeroassist.solvers.direct_time` (time domain): the constraints and the cost are sums of
per-interval blocks, so one SX function of an interval, mapped over the mesh, gives the NLP's
gradient, Jacobian and Lagrangian Hessian without building them symbolically at full size.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .result import Status

__all__ = ["IPOPT_STATUS", "BlockNLP", "ipopt_solver", "ipopt_status", "run_ipopt"]


class BlockNLP:
    """``min sum_k q(z_k)  s.t.  lbg <= [c(z_1); ...; c(z_N); A w] <= ubg``, ``z_k = w[idx[k]]``.

    ``phi(z, a, p) -> (c, q)`` is an SX function of one interval's variables ``z`` (nz,), its data
    ``a`` (per-interval column of ``data``) and the global parameters ``p``.  The gradient, the
    Jacobian and the upper triangle of the Lagrangian Hessian are evaluated per block by mapped SX
    functions and assembled with constant sparse matrices, so the cost of building the NLP does not
    grow with the mesh.
    """

    def __init__(self, phi: ca.Function, idx: np.ndarray, data: np.ndarray, nw: int,
                 A: ca.DM | None = None) -> None:
        idx = np.asarray(idx, dtype=int)
        N, nz = idx.shape
        nc = phi.size1_out(0)
        npar = phi.size1_in(2)
        self.N, self.nz, self.nc, self.nw = N, nz, nc, nw
        iu, ju = np.triu_indices(nz)
        blk_c, blk_q, blk_grad, blk_jac, blk_hess = _interval_functions(phi)
        m_c, m_q = blk_c.map(N), blk_q.map(N)
        m_gq, m_jc, m_h = blk_grad.map(N), blk_jac.map(N), blk_hess.map(N)
        A = ca.DM(0, nw) if A is None else ca.DM(A)
        self.ng = N * nc + A.size1()
        W = ca.MX.sym("x", nw)
        P = ca.MX.sym("p", npar)
        LF = ca.MX.sym("lam_f")
        LG = ca.MX.sym("lam_g", self.ng)
        Z = ca.reshape(W[idx.ravel().tolist()], nz, N)
        D = ca.DM(np.asarray(data, dtype=float).reshape(-1, N))
        # the constraints and the cost from separate functions: IPOPT evaluates f and g
        # separately, and each then computes only its own half of the interval
        C, Q = m_c(Z, D, P), m_q(Z, D, P)
        f = ca.sum2(Q)
        g = ca.vertcat(ca.vec(C), ca.mtimes(A, W))
        # gradient: scatter-add of the block gradients
        Ag = ca.DM(ca.Sparsity.triplet(nw, N * nz, idx.ravel().tolist(),
                                       np.arange(N * nz).tolist()), 1.0)
        Q1, GQ = m_gq(Z, D, P)
        grad = ca.mtimes(Ag, ca.vec(GQ))
        # Jacobian: each block entry is one nonzero (constraint rows belong to one block)
        kk, ii, jj = np.meshgrid(np.arange(N), np.arange(nc), np.arange(nz), indexing="ij")
        src = (kk * nc * nz + jj * nc + ii).ravel()
        rows = np.r_[(kk * nc + ii).ravel(), np.asarray(A.sparsity().get_triplet()[0], int)
                     + N * nc]
        cols = np.r_[idx[kk.ravel(), jj.ravel()], np.asarray(A.sparsity().get_triplet()[1], int)]
        spJ, mapping = ca.Sparsity.triplet(self.ng, nw, rows.tolist(), cols.tolist(), True)
        order = np.empty(spJ.nnz(), dtype=int)
        order[np.asarray(mapping, dtype=int)] = np.arange(len(mapping))
        C1, JC = m_jc(Z, D, P)
        vals = ca.vertcat(ca.vec(JC)[src.tolist()], ca.DM(A.nonzeros()))
        jac = ca.MX(spJ, vals[order.tolist()])
        # Hessian (upper triangle): sum of the blocks' entries that land on the same nonzero
        nu = len(iu)
        kk2, uu = np.meshgrid(np.arange(N), np.arange(nu), indexing="ij")
        gi = idx[kk2.ravel(), iu[uu.ravel()]]
        gj = idx[kk2.ravel(), ju[uu.ravel()]]
        spH, mapping = ca.Sparsity.triplet(nw, nw, np.minimum(gi, gj).tolist(),
                                           np.maximum(gi, gj).tolist(), True)
        Ah = ca.DM(ca.Sparsity.triplet(spH.nnz(), N * nu, list(mapping),
                                       (kk2 * nu + uu).ravel().tolist()), 1.0)
        HB = m_h(Z, D, P, LF, ca.reshape(LG[: N * nc], nc, N))
        hessian = ca.MX(spH, ca.mtimes(Ah, ca.vec(HB)))
        self.W, self.P, self.f, self.g = W, P, f, g
        self.fg = ca.Function("nlp_fg", [W, P], [f, g])
        self._grad = ca.Function("nlp_grad_f", [W, P], [Q1 @ np.ones((N, 1)), grad],
                                 ["x", "p"], ["f", "grad_f_x"])
        self._jac = ca.Function("nlp_jac_g", [W, P], [ca.vertcat(ca.vec(C1), ca.mtimes(A, W)), jac],
                                ["x", "p"], ["g", "jac_g_x"])
        self._hess = ca.Function("nlp_hess_l", [W, P, LF, LG], [hessian],
                                 ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        BlockNLP.assembled += 1

    #: NLPs assembled, and interval derivatives built symbolically (the rest re-used), in
    #: this process: work counters for tests
    assembled = 0
    derived = 0

    def solver(self, ipopt: dict) -> ca.Function:
        """An IPOPT solver of this NLP with the assembled derivatives (``ipopt``: its options)."""
        nlp = {"x": self.W, "p": self.P, "f": self.f, "g": self.g}
        return ipopt_solver("direct", nlp, ipopt, grad_f=self._grad, jac_g=self._jac,
                            hess_lag=self._hess)


#: The interval functions' derivatives by the interval function's serialisation (a refined
#: mesh, or a re-solve, has the same interval function: only the map over the mesh changes).
_INTERVAL_CACHE: dict[str, tuple[ca.Function, ...]] = {}


def _interval_functions(phi: ca.Function) -> tuple[ca.Function, ...]:
    """``c``, ``q``, ``(q, dq/dz)``, ``(c, vec dc/dz)`` and the upper triangle of the Lagrangian
    Hessian of one interval, as SX functions (built once per interval function; the same
    expressions as a fresh build, so the same numbers)."""
    import hashlib

    key = hashlib.sha1(phi.serialize().encode()).hexdigest()
    hit = _INTERVAL_CACHE.get(key)
    if hit is not None:
        return hit
    nz, nc, npar = phi.size1_in(0), phi.size1_out(0), phi.size1_in(2)
    z = ca.SX.sym("z", nz)
    a = ca.SX.sym("a", phi.size1_in(1))
    p = ca.SX.sym("p", npar)
    lam = ca.SX.sym("lam", nc)
    sig = ca.SX.sym("sig")
    c, q = phi(z, a, p)
    hess = ca.hessian(sig * q + ca.dot(lam, c), z)[0]
    iu, ju = np.triu_indices(nz)
    # the upper triangle row by row, one indexing of the dense Hessian (column-major)
    hu = ca.vec(ca.densify(hess))[(ju * nz + iu).tolist()]
    out = (ca.Function("blk_c", [z, a, p], [c]), ca.Function("blk_q", [z, a, p], [q]),
           ca.Function("blk_grad", [z, a, p], [q, ca.gradient(q, z)]),
           ca.Function("blk_jac", [z, a, p], [c, ca.vec(ca.densify(ca.jacobian(c, z)))]),
           ca.Function("blk_hess", [z, a, p, sig, lam], [hu]))
    if len(_INTERVAL_CACHE) >= 64:
        _INTERVAL_CACHE.pop(next(iter(_INTERVAL_CACHE)))
    _INTERVAL_CACHE[key] = out
    BlockNLP.derived += 1
    return out


def ipopt_solver(name: str, nlp: dict, ipopt: dict, **options) -> ca.Function:
    """``casadi.nlpsol(name, "ipopt", nlp)``, quiet (no banner, no timings, a failed solve
    returns instead of raising), with the IPOPT options ``ipopt`` and further nlpsol
    ``options``."""
    return ca.nlpsol(name, "ipopt", nlp, {"print_time": False, "error_on_fail": False,
                                          **options,
                                          "ipopt": {"print_level": 0, "sb": "yes", **ipopt}})


def run_ipopt(solver: ca.Function, **args) -> dict:
    """Call an IPOPT ``solver`` (``x0, lbx, ubx, lbg, ubg``, optionally ``p, lam_g0,
    lam_x0``) and collect what the direct methods use: ``w``, ``lam_g``, ``lam_x`` (arrays),
    ``f``, IPOPT's ``return_status``, the iterations ``nit`` and objective evaluations
    ``nfev``, and the wall time ``wall_s``."""
    import time

    t0 = time.perf_counter()
    out = solver(**args)
    wall = time.perf_counter() - t0
    st = solver.stats()
    return {"w": np.asarray(out["x"]).ravel(), "lam_g": np.asarray(out["lam_g"]).ravel(),
            "lam_x": np.asarray(out["lam_x"]).ravel(), "f": float(out["f"]),
            "return_status": str(st.get("return_status", "unknown")),
            "nit": int(st.get("iter_count", 0)), "nfev": int(st.get("n_call_nlp_f", 0)),
            "wall_s": wall}


#: IPOPT's return statuses that the package maps to its own; any other is ``NLP_FAILED``.
IPOPT_STATUS = {
    "Solve_Succeeded": Status.SUCCESS,
    "Solved_To_Acceptable_Level": Status.SUCCESS,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Maximum_Iterations_Exceeded": Status.MAX_ITERATIONS,
}


def ipopt_status(name: str) -> Status:
    """The package's status for IPOPT's return status ``name`` (``NLP_FAILED`` if unmapped)."""
    return IPOPT_STATUS.get(name, Status.NLP_FAILED)
