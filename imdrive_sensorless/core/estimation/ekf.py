"""
Baseline: 5th-order extended Kalman filter with the speed as a random-walk state.

The approach the paper argues against (Section II): state ``[i_sa, i_sb, psi_ra, psi_rb, w_el]``
with ``w_el+ = w_el`` plus process noise. The electrical prediction is the same Euler descriptor
model the DKF uses, ``x+ = E^-1 (F(w) x + B u)`` (eqs. (9)-(10)), so the comparison isolates the
structural choice (speed as a state of one nonlinear filter versus a separate adaptation), not a
discretisation difference; it is linearised at every step (``dx+/dw = E^-1 T_s [0, 0, -psi_b,
psi_a]``). Covariance update in Joseph form. Same interface and health checks as
:class:`~.estimator.SensorlessEstimator`.

The sample is a kernel (:mod:`..jit`) over a constants array (:func:`pack`), the state (``x``,
``P`` and counters, slots ``X_*``) and the health state, with the signature of
:func:`~.sensorless_step.sensorless_step`, so the compiled closed loop and ``run`` take either.
The 5x5 algebra is written out as loops (numpy's BLAS calls cost more than they compute at
this size).
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from numpy.typing import NDArray

from .descriptor import DescriptorModel
from .estimator import KernelEstimator
from .estimator_config import EstimatorConfig
from .health import (H, health_gate, health_observe, health_reset, HealthConstants,
                     N_HEALTH_CONSTANTS, unpack_limits)
from ..jit import complex_slot, kernel, layout

__all__ = ['SpeedEKF', 'pack', 'ekf_reset', 'ekf_step', 'N_PACKED', 'N_EKF_STATE']

# constants: E^-1, F(0), B (row-major), the diagonal of Q, r, then scalars and health limits
_C, N_PACKED = layout('EkfConstants', f"""
    EINV:16 F0:16 B:8 Q:5 R N_P T_S P0_I P0_PSI P0_W ADAPT_K0 AUTO_RESET
    LIMITS:{N_HEALTH_CONSTANTS}""")
# state: x, P (row-major), the last finite voltage, counters and the held speed
X, N_EKF_STATE = layout('EkfState', 'X:5 P:25 U_RE U_IM K ADAPT_K HELD HELD_W')


def pack(config: EstimatorConfig) -> NDArray[np.float64]:
    """Return the constants array of :func:`ekf_step` for ``config``."""
    p = config.motor
    model = DescriptorModel(p, config.T_s)
    q = [config.ekf_q_current] * 2 + [config.ekf_q_flux] * 2 + [config.ekf_q_speed]
    scalars = [config.ekf_r, float(p.n_p), config.T_s, config.ekf_p0_current,
               config.ekf_p0_flux, config.ekf_p0_speed,
               float(math.ceil(config.adapt_after_s / config.T_s)), float(config.auto_reset)]
    return np.concatenate([np.linalg.inv(model.E).ravel(), model.F(0.0).ravel(),
                           model.B.ravel(), q, scalars, HealthConstants.packed(config)])


@kernel
def _p0(C, s):
    """Set ``P`` to the configured initial variances."""
    for j in range(25):
        s[X.P + j] = 0.0
    s[X.P + 0] = s[X.P + 6] = C[_C.P0_I]
    s[X.P + 12] = s[X.P + 18] = C[_C.P0_PSI]
    s[X.P + 24] = C[_C.P0_W]


@kernel
def ekf_reset(C, s, h, i0):
    """Restart at ``x = [i0, 0, 0]`` with the configured variances, counters 0."""
    s[:] = 0.0
    s[0], s[1] = i0.real, i0.imag
    _p0(C, s)
    s[X.ADAPT_K] = C[_C.ADAPT_K0]
    health_reset(h)


@kernel
def _mul(A, B, b_transposed):
    """Return ``A @ B`` (``A @ B.T`` with ``b_transposed``) of small square arrays, as loops."""
    n = A.shape[0]
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            a = 0.0
            for m in range(n):
                a += A[i, m] * (B[j, m] if b_transposed else B[m, j])
            out[i, j] = a
    return out


@kernel
def _positive_definite(P):
    """Whether the symmetric 5x5 ``P`` is positive definite (its Cholesky factor exists)."""
    L = np.zeros((5, 5))
    for j in range(5):
        d = P[j, j]
        for m in range(j):
            d -= L[j, m] * L[j, m]
        if not d > 0.0:
            return False
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, 5):
            a = P[i, j]
            for m in range(j):
                a -= L[i, m] * L[j, m]
            L[i, j] = a / L[j, j]
    return True


@kernel
def _predict(C, s, u, w, speed_free):
    """Return the prediction ``x+`` and its covariance ``A P A^T + Q`` (5 and 5x5 arrays)."""
    T = C[_C.T_S]
    Einv = C[_C.EINV:_C.EINV + 16].reshape((4, 4))
    F = C[_C.F0:_C.F0 + 16].copy().reshape((4, 4))
    Bm = C[_C.B:_C.B + 8].reshape((4, 2))
    F[2, 3] = -T * w
    F[3, 2] = T * w
    A = np.zeros((5, 5))
    A[:4, :4] = _mul(Einv, F, False)
    dw = (0.0, 0.0, -T * s[3], T * s[2])          # d(F x)/dw
    for i in range(4):
        a = 0.0
        for m in range(4):
            a += Einv[i, m] * dw[m]
        A[i, 4] = a
    A[4, 4] = 1.0
    x = np.empty(5)
    for i in range(4):
        a = 0.0
        for j in range(4):
            a += A[i, j] * s[j]
        b = 0.0
        for m in range(4):
            b += Einv[i, m] * (Bm[m, 0] * u.real + Bm[m, 1] * u.imag)
        x[i] = a + b
    x[4] = w
    P = _mul(_mul(A, s[X.P:X.P + 25].reshape((5, 5)), False), A, True)
    for i in range(5):
        P[i, i] += C[_C.Q + i]
    if not speed_free:                  # speed held (at zero during pre-fluxing)
        for j in range(5):
            P[4, j] = 0.0
            P[j, 4] = 0.0
        P[4, 4] = C[_C.P0_W]
    return x, P


@kernel
def _update(C, x, P, i_in):
    """Update with the measured current (Joseph form); return ``(nu, nis)``."""
    r = C[_C.R]
    s11, s12, s21, s22 = P[0, 0] + r, P[0, 1], P[1, 0], P[1, 1] + r
    det = s11 * s22 - s12 * s21
    i11, i12, i21, i22 = s22 / det, -s12 / det, -s21 / det, s11 / det
    K = np.empty((5, 2))
    for j in range(5):
        K[j, 0] = P[j, 0] * i11 + P[j, 1] * i21
        K[j, 1] = P[j, 0] * i12 + P[j, 1] * i22
    r0, r1 = i_in.real - x[0], i_in.imag - x[1]
    nis = r0 * (i11 * r0 + i12 * r1) + r1 * (i21 * r0 + i22 * r1)
    for j in range(5):
        x[j] += K[j, 0] * r0 + K[j, 1] * r1
    IKH = np.eye(5)
    for j in range(5):
        IKH[j, 0] -= K[j, 0]
        IKH[j, 1] -= K[j, 1]
    M = _mul(_mul(IKH, P, False), IKH, True)
    for i in range(5):
        for j in range(5):
            P[i, j] = M[i, j] + r * (K[i, 0] * K[j, 0] + K[i, 1] * K[j, 1])
    return complex(r0, r1), nis


@kernel
def ekf_step(C, s, h, u_in, i_in):
    """Predict with ``u_k``, update with ``i_{k+1}``; return the estimate's fields."""
    accepted, u = health_gate(h, C[_C.LIMITS:], s, X.U_RE, u_in, i_in)
    lim = unpack_limits(C[_C.LIMITS:])
    s[X.K] += 1.0
    held = s[X.HELD] != 0.0
    speed_free = (not held and s[X.K] > s[X.ADAPT_K]
                  and math.hypot(s[2], s[3]) > lim.psi_min)
    w = s[4] if speed_free else (s[X.HELD_W] if held else 0.0)
    x, P = _predict(C, s, u, w, speed_free)
    nu, nis = complex(math.nan, 0.0), math.nan
    if accepted:
        nu, nis = _update(C, x, P, i_in)
    x[4] = min(max(x[4], -lim.w_max), lim.w_max)
    ok = True
    for i in range(5):
        ok = ok and math.isfinite(x[i])
        for j in range(i, 5):
            P[i, j] = P[j, i] = 0.5 * (P[i, j] + P[j, i])
            ok = ok and math.isfinite(P[i, j])
    if ok and _positive_definite(P):
        s[:5] = x
        s[X.P:X.P + 25] = P.ravel()
    else:                                        # keep x, restart P; flag the divergence
        _p0(C, s)
        h[H.DIVERGED] = 1.0
    psi = complex(s[2], s[3])
    w_el = s[4]
    diverged = health_observe(h, C[_C.LIMITS:], abs(psi), w_el, nis, accepted)
    est = (psi, complex(s[0], s[1]), w_el, w_el / C[_C.N_P], cmath.phase(psi), nu, nis,
           not accepted, int(h[H.REJECTED]), diverged, speed_free)
    if diverged and C[_C.AUTO_RESET] != 0.0:
        count = h[H.REJECTED]
        h[H.RESETS] += 1.0
        ekf_reset(C, s, h, i_in if accepted else 0j)
        h[H.REJECTED] = count
    return est


class SpeedEKF(KernelEstimator):
    """EKF on ``[i_s, psi_r, w_el]`` (kind 'ekf'); a reset starts at ``[i0, 0, 0]``."""

    KINDS = ('ekf',)
    kernel_step = staticmethod(ekf_step)
    kernel_reset = staticmethod(ekf_reset)
    pack = staticmethod(pack)
    n_state = N_EKF_STATE
    last_u = complex_slot('s', X.U_RE, 'The last finite voltage (V).')

    @property
    def x(self) -> NDArray[np.float64]:
        """Return the state ``[i_sa, i_sb, psi_ra, psi_rb, w_el]`` (a view)."""
        return self.s[:5]

    @property
    def P(self) -> NDArray[np.float64]:
        """Return the state covariance (5x5, a view)."""
        return self.s[X.P:X.P + 25].reshape(5, 5)

    @property
    def k(self) -> int:
        """Return the number of samples since the last reset."""
        return int(self.s[X.K])

    def preset_speed(self, w_el: float, hold: bool = False) -> None:
        """
        Start the speed state at ``w_el`` (rad/s, electrical); used by a flying start.

        The start-up freeze is lifted; with ``hold`` the speed stays at ``w_el`` until
        ``release_speed``.
        """
        self.s[4] = w_el
        self.s[X.ADAPT_K] = self.s[X.K]
        self.s[X.HELD], self.s[X.HELD_W] = float(hold), w_el

    def release_speed(self) -> None:
        """Let the speed state move from the held speed (the flying start's hand-over)."""
        self.s[X.HELD] = 0.0
        self.s[X.ADAPT_K] = self.s[X.K]
