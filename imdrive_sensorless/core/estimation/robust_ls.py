"""
Regularised and robust regularised least squares (paper eqs. (23)-(32), Sayed 2001 lemma).

These general real-matrix solvers are the reference the filters are checked against: the DKF
step is the regularised LS problem (23) with the identifications (25), the RDKF step the robust
problem (26) with the identifications (32). Corrected readings (docs/paper.md section 6.1)::

    min_x max_{||D|| <= 1}  ||x||^2_Q + ||(A + dA) x - (b + db)||^2_W,  [dA db] = M D [N_a N_b]
    x^ = [Q^ + A' W^ A]^-1 [A' W^ b + lam N_a' N_b]
    Q^ = Q + lam N_a' N_a,   W^ = W + W M (lam I - M' W M)^+ M' W
    lam = argmin_{lam > ||M' W M||} G(lam),
    G(lam) = ||x(lam)||^2_Q + lam ||N_a x(lam) - N_b||^2 + ||A x(lam) - b||^2_{W(lam)}
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

__all__ = ['regularized_ls', 'RobustLSProblem', 'descriptor_step_problem']


def regularized_ls(Q: NDArray, A: NDArray, W: NDArray, b: NDArray) -> NDArray:
    """Solve eq. (23): ``min x'Qx + (Ax - b)' W (Ax - b)``; returns ``x^``, eq. (24)."""
    return np.linalg.solve(Q + A.T @ W @ A, A.T @ W @ b)


@dataclass(frozen=True)
class RobustLSProblem:
    """Data of the robust regularised LS problem (26)-(27)."""

    Q: NDArray
    A: NDArray
    W: NDArray
    b: NDArray
    M: NDArray
    N_a: NDArray
    N_b: NDArray

    @property
    def lambda_lower(self) -> float:
        """``lambda_l = ||M' W M||_2``; ``lambda`` must exceed it (notes 4.4 item 2)."""
        return float(np.linalg.norm(self.M.T @ self.W @ self.M, 2))

    def weights(self, lam: float) -> tuple[NDArray, NDArray]:
        """``(Q(lam), W(lam))`` of eq. (31) with the corrected ``+ lam N_a' N_a``."""
        Qh = self.Q + lam * self.N_a.T @ self.N_a
        MWM = self.M.T @ self.W @ self.M
        Wh = self.W + self.W @ self.M @ np.linalg.pinv(lam * np.eye(MWM.shape[0]) - MWM) \
            @ self.M.T @ self.W
        return Qh, Wh

    def x_of(self, lam: float) -> NDArray:
        """``x(lam)`` of eq. (31)."""
        Qh, Wh = self.weights(lam)
        return np.linalg.solve(Qh + self.A.T @ Wh @ self.A,
                               self.A.T @ Wh @ self.b + lam * self.N_a.T @ self.N_b)

    def information(self, lam: float) -> NDArray:
        """``Q^ + A' W^ A``: its inverse is the error covariance of ``x^``."""
        Qh, Wh = self.weights(lam)
        return Qh + self.A.T @ Wh @ self.A

    def G(self, lam: float) -> float:
        """Return the worst-case cost of eq. (31) at ``lam`` (its ``-lam`` reads ``+lam``)."""
        x = self.x_of(lam)
        _, Wl = self.weights(lam)
        r = self.A @ x - self.b
        n = self.N_a @ x - self.N_b
        return float(x @ self.Q @ x + lam * n @ n + r @ Wl @ r)

    def worst_case_cost(self, x: NDArray) -> float:
        """
        Worst case over the contractions of the cost (26) at a given ``x``.

        ``max_D ||x||_Q^2 + ||r + M D n||_W^2`` with ``r = Ax - b``, ``n = N_a x - N_b``
        equals ``min_{lam > ||M'WM||} ||x||_Q^2 + r' W(lam) r + lam ||n||^2`` (the duality
        behind the lemma); evaluated here by a bounded scalar search.
        """
        lo = self.lambda_lower
        r = self.A @ x - self.b
        n = self.N_a @ x - self.N_b
        base = float(x @ self.Q @ x)
        if lo == 0.0:
            return base + float(r @ self.W @ r)

        def bound(t: float) -> float:
            lam = lo * (1.0 + np.exp(t))
            _, Wl = self.weights(lam)
            return base + float(r @ Wl @ r) + lam * float(n @ n)

        res = minimize_scalar(bound, bounds=(-25.0, 25.0), method='bounded',
                              options={'xatol': 1e-12})
        return float(res.fun)

    def optimal_lambda(self, factor_max: float = 1e6) -> float:
        """``lambda^ = argmin G`` over ``(lambda_l, factor_max lambda_l]`` (scipy, bounded)."""
        lo = self.lambda_lower
        if lo == 0.0:
            return 0.0
        res = minimize_scalar(lambda t: self.G(lo * (1.0 + np.exp(t))),
                              bounds=(np.log(1e-6), np.log(factor_max)), method='bounded',
                              options={'xatol': 1e-10})
        return float(lo * (1.0 + np.exp(res.x)))

    def solve(self, lam: float) -> tuple[NDArray, NDArray]:
        """Return ``(x^, P)`` with ``P = (Q^ + A' W^ A)^-1`` at the given ``lambda``."""
        info = self.information(lam)
        return self.x_of(lam), np.linalg.inv(info)


def descriptor_step_problem(E: NDArray, F: NDArray, B: NDArray, H: NDArray, Q: NDArray,
                            R: NDArray, P: NDArray, x: NDArray, u: NDArray, z: NDArray,
                            N_e: NDArray, N_f: NDArray, M_f: NDArray | None = None,
                            data_uncertainty: bool = True) -> RobustLSProblem:
    """
    Identifications (32): one RDKF step as a robust LS problem in ``[x_k - x^, x_{k+1}]``.

    ``M = [M_f; 0]`` (``M_f`` default ``I``; no measurement uncertainty, ``M_h = 0``),
    ``N_a = [-N_f, N_e]``, ``N_b = N_f x^`` (``db = dF x^``; ``data_uncertainty=False``:
    ``N_b = 0``, exact data, an uncertain regressor only). With ``N_e = N_f = 0`` it is the DKF
    step, identifications (25).
    """
    r, n = E.shape
    m = H.shape[0]
    k = N_f.shape[0]
    M_f = np.eye(r, k) if M_f is None else np.asarray(M_f, float)
    A = np.block([[-F, E], [np.zeros((m, n)), H]])
    b = np.concatenate([F @ x + B @ u, z])
    Qreg = np.block([[np.linalg.inv(P), np.zeros((n, n))], [np.zeros((n, n)), np.zeros((n, n))]])
    W = np.block([[np.linalg.inv(Q), np.zeros((r, m))],
                  [np.zeros((m, r)), np.linalg.inv(R)]])
    robust = bool(np.any(N_e) or np.any(N_f))
    M = np.vstack([M_f, np.zeros((m, k))]) if robust else np.zeros((r + m, k))
    N_a = np.hstack([-N_f, N_e])
    N_b = N_f @ x if data_uncertainty else np.zeros(k)
    return RobustLSProblem(Q=Qreg, A=A, W=W, b=b, M=M, N_a=N_a, N_b=N_b)
