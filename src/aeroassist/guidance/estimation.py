"""Density estimation from the measured drag (the vehicle knows its acceleration, not the density).

At each measurement the guidance divides the measured drag acceleration ``D/m`` by the drag its
*model* predicts at the navigated state and the flown C_L -- the nominal atmosphere and the
nominal drag polar -- so the ratio ``k = D_meas / D_model`` is the density ratio times the drag
polar's error (C_D0 and K errors are absorbed into k; the lift is then mispredicted by the same
factor, which the re-planning corrects as a disturbance).

:class:`DensityEstimator` fits ``log k(h) = sum_j P_j xi^j``, ``xi = (h - h_ref)/h_scale``, to all
the measurements so far by weighted least squares (an exponential forgetting in time is optional),
with a ridge prior pulling the altitude terms to zero while the measured altitudes span little.
One term is a density factor; two let the guidance follow a scale-height error -- which the
descent measures over the very altitudes of the climb-out, so the plan for the climb anticipates
it.  ``P`` is the re-planner's density model (:mod:`aeroassist.solvers.fast`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..dynamics.time_domain import aerodynamics


class DensityEstimator:
    """Least-squares fit of the measured log density ratio against altitude.

    Parameters
    ----------
    problem : TransferProblem
        The guidance's model (nominal atmosphere and drag polar).
    terms : int
        Number of polynomial terms P (1 = a density factor, 2 = factor and altitude gradient).
    h_ref, h_scale : float
        Reference altitude and scale of xi, km (as the re-planner's).
    memory_s : float or None
        Time constant of the exponential forgetting, s (None = keep every measurement with equal
        weight: the truth atmosphere here depends on altitude only).
    prior : float
        Weight of the ridge prior on the altitude terms, relative to the total measurement
        weight: it damps the gradient while the measured altitudes span a few km.
    """

    def __init__(self, problem, *, terms: int = 2, h_ref: float = 110.0, h_scale: float = 15.0,
                 memory_s: float | None = None, prior: float = 1e-3) -> None:
        if int(terms) != terms or not 1 <= terms <= 6:
            raise ValueError(f"terms = {terms!r}: must be an integer in [1, 6]")
        if memory_s is not None and not memory_s > 0:
            raise ValueError(f"memory_s = {memory_s!r}: must be > 0 or None")
        self.problem = problem
        self.terms = int(terms)
        self.h_ref, self.h_scale = float(h_ref), float(h_scale)
        self.memory_s = memory_s
        self.prior = float(prior)
        self._t: list[float] = []
        self._h: list[float] = []
        self._y: list[float] = []
        self._rE = problem.earth.radius_km
        self._drag = None

    def model_drag(self, r, V, C_L) -> np.ndarray:
        """D/m (km/s^2) the guidance's model predicts at radius ``r``, speed ``V`` and ``C_L``
        (eq. 14 through :func:`~aeroassist.dynamics.time_domain.aerodynamics`)."""
        r, V, C_L = (np.atleast_1d(np.asarray(x, float)) for x in (r, V, C_L))
        if self._drag is None:
            rs, Vs, cs = ca.SX.sym("r"), ca.SX.sym("V"), ca.SX.sym("C_L")
            self._drag = ca.Function("model_drag", [rs, Vs, cs],
                                     [aerodynamics(self.problem, rs, Vs, cs)["D_m"]])
        return np.asarray(self._drag(r[None, :], V[None, :], C_L[None, :])).ravel()

    def add(self, t, r, V, C_L, drag_accel) -> None:
        """Record measurements at times ``t`` (arrays or scalars): the navigated radius and
        speed, the flown C_L and the measured drag acceleration D/m (km/s^2)."""
        t, r, V, C_L, D = (np.atleast_1d(np.asarray(x, float)) for x in (t, r, V, C_L,
                                                                         drag_accel))
        model = self.model_drag(r, V, C_L)
        ok = (model > 0) & (D > 0)
        self._t.extend(t[ok].tolist())
        self._h.extend((r[ok] - self._rE).tolist())
        self._y.extend(np.log(D[ok] / model[ok]).tolist())

    def latest(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The last ``n`` measurements used: times (s), altitudes (km) and log density ratios
        ``log(D_meas / D_model)`` (the heat-rate limiter's local density, not the fit)."""
        n = min(int(n), len(self._y))
        sl = slice(len(self._y) - n, None)
        return (np.asarray(self._t[sl]), np.asarray(self._h[sl]), np.asarray(self._y[sl]))

    @property
    def count(self) -> int:
        """Number of drag measurements used so far."""
        return len(self._y)

    def params(self, t_now: float) -> np.ndarray:
        """The fitted P (terms,) at time ``t_now`` (zeros before any measurement)."""
        P = np.zeros(self.terms)
        if not self._y:
            return P
        y = np.asarray(self._y)
        xi = (np.asarray(self._h) - self.h_ref) / self.h_scale
        w = (np.ones_like(y) if self.memory_s is None
             else np.exp(-(t_now - np.asarray(self._t)) / self.memory_s))
        X = np.vander(xi, self.terms, increasing=True)
        G = X.T @ (w[:, None] * X)
        b = X.T @ (w * y)
        G[1:, 1:] += np.eye(self.terms - 1) * self.prior * float(np.sum(w))
        try:
            P = np.linalg.solve(G, b)
        except np.linalg.LinAlgError:
            P[0] = float(np.sum(w * y) / np.sum(w))
        return P

    def factor(self, P, altitude_km) -> np.ndarray:
        """The density factor k(h) of parameters P."""
        xi = (np.asarray(altitude_km, float) - self.h_ref) / self.h_scale
        return np.exp(np.polynomial.polynomial.polyval(xi, np.asarray(P, float)))

