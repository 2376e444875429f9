"""
Descriptor Kalman filters in their general real-matrix form: the reference implementation.

``DescriptorKF`` is the DKF, eqs. (19), (21)-(22), information form; with uncertainty bounds it is
the robust DKF (RDKF), eqs. (33)-(36) as corrected in docs/paper.md section 6.3::

    P+ = [ E^' (Q^ + F^ P F^')^-1 E^ + H' R^-1 H ]^-1                                     (33)
    x+ = P+ [ E^' (Q^ + F^ P F^')^-1 (F^ x + B^ u) + H' R^-1 z ]                            (34)
    E^ = [E; sqrt(lam) N_e],  F^ = [F; sqrt(lam) N_f],  B^ = [B; 0]
    Q^ = blkdiag(Q - M_f M_f'/lam, I)                                                       (35)
    lam = 1.5 ||M_f' Q^-1 M_f||  (robustification off when the bounds are zero)            (36)

with ``dF = M_f Delta N_f``, ``dE = M_f Delta N_e`` for any ``M_f`` (default ``I``) and no
measurement uncertainty (``M_h = 0``, ``N_h = 0``, so ``R^ = R``; docs/paper.md section 4).

It works for any sizes (the tests run it on random problems against the direct robust LS
solution of :mod:`.robust_ls`). The motor estimator uses the equivalent, much faster complex
2x2 form of :mod:`.flux_filter`, which is checked against this one.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .robust_ls import descriptor_step_problem, RobustLSProblem

__all__ = ['DescriptorKF', 'LAMBDA_RULES']

LAMBDA_RULES = ('fixed', 'optimal')


class DescriptorKF:
    """
    DKF / RDKF on ``E x+ = F x + B u + w``, ``z = H x + v`` (general real matrices).

    Parameters
    ----------
    E, B, H : ndarray
        Model matrices (``E`` square and invertible here; ``[E; H]`` full column rank).
    Q, R : ndarray
        Covariances of the equation error and of the measurement noise.
    P0 : ndarray
        Initial covariance.
    N_e, N_f : ndarray, optional
        Uncertainty bounds (``k`` rows each); both zero or absent: the nominal DKF (Remark 4).
    M_f : ndarray, optional
        Which equations each of the ``k`` uncertainty channels enters (default ``I``).
    data_uncertainty : bool
        ``True``: eq. (32), the data carry ``db = dF x^`` (``N_b = N_f x^``); ``False``:
        ``N_b = 0``, only the correction ``x_k - x^`` meets the uncertainty (the augmented rows
        of ``F^ x^ + B^ u`` are then zero).
    lambda_rule : {'fixed', 'optimal'}
        ``'fixed'``: ``lam = lambda_factor * lam_l`` (eq. (36)); ``'optimal'``: minimise
        ``G(lam)`` of eq. (31) numerically at every step.

    """

    def __init__(self, E: NDArray, B: NDArray, H: NDArray, Q: NDArray, R: NDArray,
                 P0: NDArray, N_e: NDArray | None = None, N_f: NDArray | None = None,
                 M_f: NDArray | None = None, data_uncertainty: bool = True,
                 lambda_rule: Literal['fixed', 'optimal'] = 'fixed',
                 lambda_factor: float = 1.5) -> None:
        if lambda_rule not in LAMBDA_RULES:
            raise ValueError(f'lambda_rule must be one of {LAMBDA_RULES}, got {lambda_rule!r}')
        if not lambda_factor > 1.0:
            raise ValueError(f'lambda_factor must be > 1, got {lambda_factor!r}')
        self.E, self.B, self.H = (np.asarray(a, float) for a in (E, B, H))
        self.Q, self.R, self.P0 = (np.asarray(a, float) for a in (Q, R, P0))
        r, n = self.E.shape
        k = r if N_f is None and N_e is None else np.asarray(
            N_f if N_f is not None else N_e).shape[0]
        self.N_e = np.zeros((k, n)) if N_e is None else np.asarray(N_e, float)
        self.N_f = np.zeros((k, n)) if N_f is None else np.asarray(N_f, float)
        self.M_f = np.eye(r, k) if M_f is None else np.asarray(M_f, float)
        if self.M_f.shape != (r, k) or self.N_e.shape != (k, n) or self.N_f.shape != (k, n):
            raise ValueError(f'uncertainty shapes: M_f {self.M_f.shape}, N_e {self.N_e.shape}, '
                             f'N_f {self.N_f.shape}; need ({r}, k), (k, {n}), (k, {n})')
        self.robust = bool(np.any(self.N_e) or np.any(self.N_f))
        self.data_uncertainty = bool(data_uncertainty)
        self.lambda_rule = lambda_rule
        self.lambda_factor = lambda_factor
        self.lambda_l = float(np.linalg.norm(self.M_f.T @ np.linalg.inv(self.Q) @ self.M_f, 2)) \
            if self.robust else 0.0
        self.x = np.zeros(n)
        self.P = self.P0.copy()
        self.last_lambda = 0.0

    def _hats(self, lam: float, F: NDArray) -> tuple[NDArray, ...]:
        if lam == 0.0:
            return self.E, F, self.B, self.Q
        s = np.sqrt(lam)
        r, k = self.M_f.shape
        E_h = np.vstack([self.E, s * self.N_e])
        F_h = np.vstack([F, s * self.N_f])
        B_h = np.vstack([self.B, np.zeros((k, self.B.shape[1]))])
        Q_h = np.block([[self.Q - self.M_f @ self.M_f.T / lam, np.zeros((r, k))],
                        [np.zeros((k, r)), np.eye(k)]])
        return E_h, F_h, B_h, Q_h

    def initialise(self, z0: NDArray) -> NDArray:
        """Eq. (19) with ``R`` (``N_a = N_b = 0`` at ``k = 0``: the robust step is nominal)."""
        Ri = np.linalg.inv(self.R)
        self.P = np.linalg.inv(np.linalg.inv(self.P0) + self.H.T @ Ri @ self.H)
        self.x = self.P @ self.H.T @ Ri @ np.asarray(z0, float)
        return self.x

    def lambda_for(self, F: NDArray, u: NDArray, z: NDArray) -> float:
        """``lam_k`` by the configured rule (0 for the nominal filter)."""
        if not self.robust:
            return 0.0
        if self.lambda_rule == 'fixed':
            return self.lambda_factor * self.lambda_l
        return self.problem(F, u, z).optimal_lambda()

    def problem(self, F: NDArray, u: NDArray, z: NDArray) -> RobustLSProblem:
        """Return this step as the robust LS problem with the identifications (32)."""
        return descriptor_step_problem(self.E, F, self.B, self.H, self.Q, self.R, self.P,
                                       self.x, np.asarray(u, float), np.asarray(z, float),
                                       self.N_e, self.N_f, self.M_f, self.data_uncertainty)

    def step(self, F: NDArray, u: NDArray, z: NDArray) -> NDArray:
        """Update ``{x^_k|k, P_k|k}`` to ``k+1`` with ``F_k``, ``u_k``, ``z_{k+1}`` (33)-(34)."""
        u = np.asarray(u, float)
        z = np.asarray(z, float)
        lam = self.lambda_for(F, u, z)
        self.last_lambda = lam
        E_h, F_h, B_h, Q_h = self._hats(lam, F)
        S_inv = np.linalg.inv(Q_h + F_h @ self.P @ F_h.T)
        R_inv = np.linalg.inv(self.R)
        P = np.linalg.inv(E_h.T @ S_inv @ E_h + self.H.T @ R_inv @ self.H)
        v = F_h @ self.x + B_h @ u
        if not self.data_uncertainty:
            v[self.E.shape[0]:] = 0.0                        # N_b = 0
        self.x = P @ (E_h.T @ S_inv @ v + self.H.T @ R_inv @ z)
        self.P = P
        return self.x
