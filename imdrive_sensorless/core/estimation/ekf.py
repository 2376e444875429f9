"""
Baseline: 5th-order extended Kalman filter with the speed as a random-walk state.

The approach the paper argues against (Section II): state ``[i_sa, i_sb, psi_ra, psi_rb, w_el]``
with ``w_el+ = w_el`` plus process noise. The electrical prediction is the same Euler descriptor
model the DKF uses, ``x+ = E^-1 (F(w) x + B u)`` (eqs. (9)-(10)), so the comparison isolates the
structural choice (speed as a state of one nonlinear filter versus a separate adaptation), not a
discretisation difference; it is linearised at every step (``dx+/dw = E^-1 T_s [0, 0, -psi_b,
psi_a]``). Covariance update in Joseph form. Same interface and health checks as
:class:`~.estimator.SensorlessEstimator`.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from .descriptor import DescriptorModel
from .estimator import Estimate, EstimatorBase
from .estimator_config import EstimatorConfig

__all__ = ['SpeedEKF']


class SpeedEKF(EstimatorBase):
    """EKF on ``[i_s, psi_r, w_el]`` (kind 'ekf')."""

    KINDS = ('ekf',)

    def _configure(self, config: EstimatorConfig) -> None:
        p = config.motor
        model = DescriptorModel(p, config.T_s)
        self._Einv = np.linalg.inv(model.E)
        self._F0 = model.F(0.0)
        self._B = model.B
        self._Q = np.diag([config.ekf_q_current] * 2 + [config.ekf_q_flux] * 2
                          + [config.ekf_q_speed])
        self._R = config.ekf_r * np.eye(2)
        self._n_p = p.n_p
        self._adapt_k = int(math.ceil(config.adapt_after_s / config.T_s))

    def reset(self, i_s_ab: complex = 0j) -> None:
        """Restart at ``x = [i_s_ab, 0, 0]`` with the configured initial variances."""
        cfg = self.config
        self.x = np.array([i_s_ab.real, i_s_ab.imag, 0.0, 0.0, 0.0])
        self.P = np.diag([cfg.ekf_p0_current] * 2 + [cfg.ekf_p0_flux] * 2 + [cfg.ekf_p0_speed])
        self.last_u = 0j
        self.k = 0
        self._held: float | None = None
        self._adapt_k = int(math.ceil(cfg.adapt_after_s / cfg.T_s))
        self.health.reset()

    def preset_speed(self, w_el: float, hold: bool = False) -> None:
        """
        Start the speed state at ``w_el`` (rad/s, electrical); used by a flying start.

        The start-up freeze is lifted; with ``hold`` the speed stays at ``w_el`` until
        ``release_speed``.
        """
        self.x[4] = w_el
        self._adapt_k = self.k
        self._held = w_el if hold else None

    def release_speed(self) -> None:
        """Let the speed state move from the held speed (the flying start's hand-over)."""
        self._held = None
        self._adapt_k = self.k

    def step(self, u_s_ab: complex, i_s_ab: complex) -> Estimate:
        """Predict with ``u_k``, update with ``i_{k+1}``; return the estimate."""
        cfg = self.config
        h = self.health
        accepted, u = self._gate(u_s_ab, i_s_ab)
        self.k += 1
        T = cfg.T_s
        ia, ib, pa, pb, w = self.x
        held = self._held
        speed_free = (held is None and self.k > self._adapt_k
                      and math.hypot(pa, pb) > cfg.psi_min_wb)
        if not speed_free:
            w = 0.0 if held is None else held
        F = self._F0.copy()
        F[2, 3] = -T * w
        F[3, 2] = T * w
        A = np.zeros((5, 5))
        A[:4, :4] = self._Einv @ F
        A[:4, 4] = self._Einv @ np.array([0.0, 0.0, -T * pb, T * pa])
        A[4, 4] = 1.0
        x = np.empty(5)
        x[:4] = A[:4, :4] @ self.x[:4] + self._Einv @ (self._B @ np.array([u.real, u.imag]))
        x[4] = w
        P = A @ self.P @ A.T + self._Q
        if not speed_free:                  # speed held (at zero during pre-fluxing)
            P[4, :] = 0.0
            P[:, 4] = 0.0
            P[4, 4] = cfg.ekf_p0_speed
        nu = complex('nan')
        nis = float('nan')
        if accepted:
            S = P[:2, :2] + self._R
            S_inv = np.linalg.inv(S)
            K = P[:, :2] @ S_inv
            r = np.array([i_s_ab.real - x[0], i_s_ab.imag - x[1]])
            nu = complex(r[0], r[1])
            nis = float(r @ S_inv @ r)
            x = x + K @ r
            IKH = np.eye(5)
            IKH[:, :2] -= K
            P = IKH @ P @ IKH.T + K @ self._R @ K.T
        lim = cfg.w_max_el_rad_s
        x[4] = min(max(x[4], -lim), lim)
        P = 0.5 * (P + P.T)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))
                and np.all(np.linalg.eigvalsh(P) > 0.0)):
            x = self.x.copy()
            P = np.diag([cfg.ekf_p0_current] * 2 + [cfg.ekf_p0_flux] * 2 + [cfg.ekf_p0_speed])
            h.diverged = True
        self.x, self.P = x, P
        psi = complex(x[2], x[3])
        diverged = h.observe(abs(psi), x[4], nis, accepted)
        est = Estimate(psi, complex(x[0], x[1]), float(x[4]), float(x[4]) / self._n_p,
                       cmath.phase(psi), nu, nis, not accepted, h.rejected_count, diverged,
                       speed_free)
        self._auto_reset(diverged, i_s_ab if accepted else 0j)
        return est
