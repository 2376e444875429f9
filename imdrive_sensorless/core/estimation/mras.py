"""
Baseline: classic rotor-flux MRAS speed estimator (Schauder).

Reference model: the voltage model ``psi_r = (L_r/L_m) (int(u - R_s i) - sigma_L_s i)``;
adjustable model: the current model ``dpsi_r/dt = (L_m/T_r) i - psi_r/T_r + j w psi_r``
(exact zero-order-hold step, :func:`~.controller.current_model_step`).
The pure integrator of the voltage model drifts, so both models go through the same high-pass
``s / (s + w_c)`` (the voltage model as a leaky integrator), which keeps them comparable. The
speed comes from a PI on the normalised cross product
``eps = Im(conj(psi_i) psi_v) / |psi_i|^2`` (the angle between the two fluxes).

The sample is a kernel (:mod:`..jit`) with the signature of
:func:`~.sensorless_step.sensorless_step`: constants (:func:`pack`), state (slots ``M_*``),
health state.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from numpy.typing import NDArray

from .estimator import KernelEstimator
from .estimator_config import EstimatorConfig
from .health import (H, health_gate, health_observe, health_reset, HealthConstants,
                     N_HEALTH_CONSTANTS, unpack_limits)
from ..control.controller import current_model_step
from ..jit import array_slot, complex_slot, kernel, layout

__all__ = ['RotorFluxMRAS', 'pack', 'mras_reset', 'mras_step', 'N_PACKED', 'N_MRAS_STATE']

# constants, then the health limits (HealthConstants: i_max, psi_min, w_max, ...)
_C, N_PACKED = layout('MrasConstants', f"""
    R_S LR_LM SIGMA_L_S T_S WC INV_T_R LM_T_R ADAPT_K0 KP KI N_P AUTO_RESET
    LIMITS:{N_HEALTH_CONSTANTS}""")
# state: the voltage model's leaky integral, the low-passes, the current model, the speed PI
M, N_MRAS_STATE = layout('MrasState', """
    LAM_RE LAM_IM ILP_RE ILP_IM PSI_RE PSI_IM PLP_RE PLP_IM INTEG
    W_EL IPREV_RE IPREV_IM U_RE U_IM K""")


def pack(config: EstimatorConfig) -> NDArray[np.float64]:
    """Return the constants array of :func:`mras_step` for ``config``."""
    p, T = config.motor, config.T_s
    return np.concatenate([[p.R_s, p.L_r / p.L_m, p.sigma_L_s, T, config.mras_cutoff_rad_s,
                            1.0 / p.T_r, p.L_m / p.T_r, float(math.ceil(config.adapt_after_s / T)),
                            config.mras_kp, config.mras_ki, float(p.n_p),
                            float(config.auto_reset)], HealthConstants.packed(config)])


@kernel
def mras_reset(C, s, h, i0):
    """Restart with both models demagnetised and the speed at zero."""
    s[:] = 0.0
    s[M.IPREV_RE], s[M.IPREV_IM] = i0.real, i0.imag
    health_reset(h)


@kernel
def mras_step(C, s, h, u_in, i_in):
    """Advance both models over period k with ``u_k``, ``i_k``; adapt on ``i_{k+1}``."""
    accepted, u = health_gate(h, C[_C.LIMITS:], s, M.U_RE, u_in, i_in)
    T, wc = C[_C.T_S], C[_C.WC]
    limits = unpack_limits(C[_C.LIMITS:])
    psi_min, lim = limits.psi_min, limits.w_max
    i0 = complex(s[M.IPREV_RE], s[M.IPREV_IM])
    lam = complex(s[M.LAM_RE], s[M.LAM_IM])
    i_lp = complex(s[M.ILP_RE], s[M.ILP_IM])
    lam += T * (u - C[_C.R_S] * i0 - wc * lam)
    i_lp += T * wc * (i0 - i_lp)
    psi_v = C[_C.LR_LM] * (lam - C[_C.SIGMA_L_S] * (i0 - i_lp))
    psi_i = current_model_step(complex(s[M.PSI_RE], s[M.PSI_IM]), i0, s[M.W_EL], T,
                               C[_C.INV_T_R], C[_C.LM_T_R])
    psi_lp = complex(s[M.PLP_RE], s[M.PLP_IM])
    psi_lp += T * wc * (psi_i - psi_lp)
    psi_ih = psi_i - psi_lp
    s[M.K] += 1.0
    adapting = s[M.K] > C[_C.ADAPT_K0] and abs(psi_i) > psi_min
    if adapting:
        den = max(abs(psi_ih) ** 2, psi_min ** 2)
        eps = (psi_ih.conjugate() * psi_v).imag / den
        integ = min(max(s[M.INTEG] + T * C[_C.KI] * eps, -lim), lim)
        s[M.INTEG] = integ
        s[M.W_EL] = min(max(C[_C.KP] * eps + integ, -lim), lim)
    s[M.LAM_RE], s[M.LAM_IM], s[M.ILP_RE], s[M.ILP_IM] = lam.real, lam.imag, i_lp.real, \
        i_lp.imag
    s[M.PSI_RE], s[M.PSI_IM], s[M.PLP_RE], s[M.PLP_IM] = psi_i.real, psi_i.imag, psi_lp.real, \
        psi_lp.imag
    if accepted:
        s[M.IPREV_RE], s[M.IPREV_IM] = i_in.real, i_in.imag
    if not math.isfinite(abs(psi_i) + s[M.W_EL]):
        mras_reset(C, s, h, complex(s[M.IPREV_RE], s[M.IPREV_IM]))
        h[H.DIVERGED] = 1.0
    psi = complex(s[M.PSI_RE], s[M.PSI_IM])
    i_prev = complex(s[M.IPREV_RE], s[M.IPREV_IM])
    w_el = s[M.W_EL]
    diverged = health_observe(h, C[_C.LIMITS:], abs(psi), w_el, math.nan, False)
    est = (psi, i_prev, w_el, w_el / C[_C.N_P], cmath.phase(psi), complex(math.nan, 0.0),
           math.nan, not accepted, int(h[H.REJECTED]), diverged, adapting)
    if diverged and C[_C.AUTO_RESET] != 0.0:
        count = h[H.REJECTED]
        h[H.RESETS] += 1.0
        mras_reset(C, s, h, i_prev)
        h[H.REJECTED] = count
    return est


class RotorFluxMRAS(KernelEstimator):
    """Rotor-flux MRAS (kind 'mras'); the flux estimate is the current model's."""

    KINDS = ('mras',)
    kernel_step = staticmethod(mras_step)
    kernel_reset = staticmethod(mras_reset)   # both models demagnetised, the speed at zero
    pack = staticmethod(pack)
    n_state = N_MRAS_STATE
    last_u = complex_slot('s', M.U_RE, 'The last finite voltage (V).')
    psi_i = complex_slot('s', M.PSI_RE, "The current model's rotor flux (Wb).")
    w_el = array_slot('s', M.W_EL, 'Adapted electrical speed (rad/s).')
    k = array_slot('s', M.K, 'Samples since the last reset.', int)

    def preset_speed(self, w_el: float) -> None:
        """Start the adaptation at ``w_el`` (rad/s, electrical); used by a flying start."""
        self.s[M.INTEG] = self.s[M.W_EL] = w_el
