"""
Baseline: classic rotor-flux MRAS speed estimator (Schauder).

Reference model: the voltage model ``psi_r = (L_r/L_m) (int(u - R_s i) - sigma_L_s i)``;
adjustable model: the current model ``dpsi_r/dt = (L_m/T_r) i - psi_r/T_r + j w psi_r``
(exact zero-order-hold step, :func:`~.controller.current_model_step`).
The pure integrator of the voltage model drifts, so both models go through the same high-pass
``s / (s + w_c)`` (the voltage model as a leaky integrator), which keeps them comparable. The
speed comes from a PI on the normalised cross product
``eps = Im(conj(psi_i) psi_v) / |psi_i|^2`` (the angle between the two fluxes).
"""

from __future__ import annotations

import cmath
import math


from .estimator import Estimate, EstimatorBase
from .estimator_config import EstimatorConfig
from ..control.controller import current_model_step

__all__ = ['RotorFluxMRAS']


class RotorFluxMRAS(EstimatorBase):
    """Rotor-flux MRAS (kind 'mras'); the flux estimate is the current model's."""

    KINDS = ('mras',)

    def _configure(self, config: EstimatorConfig) -> None:
        self._adapt_k = int(math.ceil(config.adapt_after_s / config.T_s))

    def reset(self, i_s_ab: complex = 0j) -> None:
        """Restart with both models demagnetised and the speed at zero."""
        self.lam = 0j          # leaky integral of u - R_s i
        self.i_lp = 0j         # low-pass of i (for its high-pass)
        self.psi_i = 0j        # current model
        self.psi_lp = 0j       # low-pass of the current model (for its high-pass)
        self.integ = 0.0
        self.w_el = 0.0
        self.i_prev = complex(i_s_ab)
        self.last_u = 0j
        self.k = 0
        self.health.reset()

    def preset_speed(self, w_el: float) -> None:
        """Start the adaptation at ``w_el`` (rad/s, electrical); used by a flying start."""
        self.integ = self.w_el = w_el

    def step(self, u_s_ab: complex, i_s_ab: complex) -> Estimate:
        """Advance both models over period k with ``u_k``, ``i_k``; adapt on ``i_{k+1}``."""
        cfg = self.config
        p = cfg.motor
        T = cfg.T_s
        h = self.health
        accepted, u = self._gate(u_s_ab, i_s_ab)
        i0 = self.i_prev
        wc = cfg.mras_cutoff_rad_s
        self.lam += T * (u - p.R_s * i0 - wc * self.lam)
        self.i_lp += T * wc * (i0 - self.i_lp)
        psi_v = (p.L_r / p.L_m) * (self.lam - p.sigma_L_s * (i0 - self.i_lp))
        self.psi_i = current_model_step(complex(self.psi_i), complex(i0), float(self.w_el), T,
                                        1.0 / p.T_r, p.L_m / p.T_r)
        self.psi_lp += T * wc * (self.psi_i - self.psi_lp)
        psi_ih = self.psi_i - self.psi_lp
        self.k += 1
        adapting = self.k > self._adapt_k and abs(self.psi_i) > cfg.psi_min_wb
        if adapting:
            den = max(abs(psi_ih) ** 2, cfg.psi_min_wb ** 2)
            eps = (psi_ih.conjugate() * psi_v).imag / den
            self.integ += T * cfg.mras_ki * eps
            lim = cfg.w_max_el_rad_s
            self.integ = min(max(self.integ, -lim), lim)
            self.w_el = min(max(cfg.mras_kp * eps + self.integ, -lim), lim)
        if accepted:
            self.i_prev = complex(i_s_ab)
        if not math.isfinite(abs(self.psi_i) + self.w_el):
            self.reset(self.i_prev)
            h.diverged = True
        diverged = h.observe(abs(self.psi_i), self.w_el, float('nan'), False)
        est = Estimate(self.psi_i, self.i_prev, self.w_el, self.w_el / p.n_p,
                       cmath.phase(self.psi_i), complex('nan'), float('nan'), not accepted,
                       h.rejected_count, diverged, adapting)
        self._auto_reset(diverged, self.i_prev)
        return est
