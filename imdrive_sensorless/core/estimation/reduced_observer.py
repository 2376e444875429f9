"""
The field's reference observer: the reduced-order flux observer with speed adaptation (kind 'rfo').

Hinkkanen, Harnefors, Luomi, "Reduced-order flux observers with stator-resistance adaptation for
speed-sensorless induction motor drives", IEEE TPEL 25(5), 2010 (doi 10.1109/TPEL.2009.2039650),
with the stabilising gain of Harnefors, Hinkkanen, IEEE TIE 55(3), 2008 (doi
10.1109/TIE.2007.909077); the form motulator ships as its sensorless induction-machine observer
(``motulator/drive/control/_im_observers.py``), which ``imdrive-observer-check`` runs beside this
one.

Inverse-Gamma model (``L_M = L_m^2/L_r``, ``L_sgm = sigma L_s``, ``R_R = R_r (L_m/L_r)^2``,
``alpha = R_R / L_M = 1/T_r``; its rotor flux ``psi_R = (L_m/L_r) psi_r``), in coordinates
turning at the estimated synchronous speed ``w_c = w_m + w_r``, the state the stator flux
``psi_s``::

    psi_R = psi_s - L_sgm i_s
    w_r   = w_rb Im(psi_s psi_R*) / Re(psi_s psi_R*)          (w_rb = R_R (1/L_sgm + 1/L_M))
    voltage model:  dpsi_s/dt = u_s - R_s i_s - j w_c psi_s + k_1 e + k_2 e*
    current model:  dpsi_R/dt = R_R i_s - (alpha - j w_m) psi_R - j w_c psi_R
    k_1 = (alpha/2 + zeta |w_m|) / (alpha - j w_m),   k_2 = (psi_R / psi_R*) k_1

and ``e`` the difference of the two models' rotor flux (per second). ``k_2`` makes the
flux-error dynamics independent of the speed estimate (2008). The speed adapts on the error's
imaginary part in flux coordinates, ``dw_M/dt = k_w eps``, ``eps = -Im(e / psi_R) / n_p``,
``k_w`` the pole ``alpha_o = 2 pi rfo_speed_bandwidth_hz`` matched to the forward-Euler step
(``(1 - exp(-alpha_o T_s)) / T_s``). The optional R_s adaptation (``rs_adaptation``) is the
gradient law on the error's part along the current: an R_s error ``dR`` lowers the voltage
model's flux by ``dR i_s T_s`` a sample, so ``e = dR i_s`` and ``dR_s/dt = -Re(e i_s*) / (tau
|i_s|^2)`` takes it away with the time constant ``tau`` (``rs_adaptation_time_s``); frozen after
a reset and below ``rs_adaptation_min_current_a``, it fades to nothing at
``rs_adaptation_speed_max_rad_s`` as the filter kinds' law does.

During the filter kinds' start-up freeze (``adapt_after_s`` after a reset: the paper's DC
pre-flux, where the speed carries no information) the speed is held at zero and the observer
is the current model alone (the stator flux set from its rotor-flux prediction, no correction):
at the held zero speed that model is exact, so the frame stays put. Neither of motulator's
choices holds the detuned step (R_s, R_r +30 %, L_m -20 %): adapting from the first sample, the
speed estimate drifts to 30 rad/s at standstill and the machine over-fluxes 4x (2 of 3 seeds
unstable); holding the speed but correcting, the correction turns the frame and the current
vector drags the machine to -64 rad/s. With the current model it holds in every seed, peak
17.6 rad/s (``test_reduced_observer.py``). ``imdrive-observer-check`` sets no freeze.

Discretised as motulator 0.18 does (Bottura et al. 1993; Hinkkanen et al., IEEE TIA 2018):
at each sampling instant the estimate is corrected with the error the period before left,
``e = (psi_R,pred - psi_R) / T_s``, then both models are predicted to the next instant with the
hold-equivalent of the rotating-frame integrator (the voltage held in stator coordinates, the
rest in the frame), and the speed takes one forward-Euler step. In the package's timing
(:mod:`.estimator`) ``step(u_k, i_{k+1})`` is motulator's ``compute_output(u_k, i_k)`` and
``update`` at instant ``k`` (``i_k`` kept from the step before), and returns the prediction at
``k+1`` with its flux read on ``i_{k+1}``. The estimate's innovation is the error as a current,
``T_s e / L_sgm`` (A): what the flying start compares.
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
from ..jit import array_slot, complex_slot, kernel, layout

__all__ = ['ReducedOrderObserver', 'pack', 'rfo_reset', 'rfo_step', 'N_PACKED', 'N_RFO_STATE',
           'inverse_gamma', 'hold_equivalent']

# constants, then the health limits (HealthConstants)
_C, N_PACKED = layout('RfoConstants', f"""
    R_S R_R L_SGM ALPHA W_RB N_P T_S ZETA K_W ADAPT_K0 AUTO_RESET LR_LM
    RS_ON RS_TAU RS_K0 RS_IMIN RS_WMAX LIMITS:{N_HEALTH_CONSTANTS}""")
# state: the stator flux (frame coordinates) and the current model's rotor-flux prediction
# for the present instant, the frame angle, the speed, the present current (stationary) and
# whether it was measured, the R_s in use, the flying start's hold, counters, the health
# gate's last voltage
O, N_RFO_STATE = layout('RfoState', """
    PSI_RE PSI_IM PRED_RE PRED_IM THETA W_M I_RE I_IM I_OK STARTED
    RS HELD HELD_W ADAPT_K K U_RE U_IM""")
_TWO_PI = 2.0 * math.pi


def inverse_gamma(R_s: float, R_r: float, L_s: float, L_r: float, L_m: float
                  ) -> tuple[float, float, float]:
    """Return the inverse-Gamma ``(R_R, L_sgm, L_M)`` of a T-model machine."""
    k = L_m / L_r
    return R_r * k * k, L_s - L_m * k, L_m * k


def pack(config: EstimatorConfig) -> NDArray[np.float64]:
    """Return the constants array of :func:`rfo_step` for ``config``."""
    p, T = config.motor, config.T_s
    R_R, L_sgm, L_M = inverse_gamma(p.R_s, p.R_r, p.L_s, p.L_r, p.L_m)
    k_w = -math.expm1(-_TWO_PI * config.rfo_speed_bandwidth_hz * T) / T
    return np.concatenate([[
        p.R_s, R_R, L_sgm, R_R / L_M, R_R * (1.0 / L_sgm + 1.0 / L_M), float(p.n_p), T,
        config.rfo_zeta, k_w, float(math.ceil(config.adapt_after_s / T)),
        float(config.auto_reset), p.L_r / p.L_m, float(config.rs_adaptation),
        config.rs_adaptation_time_s, float(math.ceil(config.rs_adaptation_after_s / T)),
        config.rs_adaptation_min_current_a, config.rs_adaptation_speed_max_rad_s],
        HealthConstants.packed(config)])


@kernel
def rfo_reset(C, s, h, i0):
    """Restart demagnetised, at zero speed, with the nominal R_s; ``i0`` the present current."""
    s[:] = 0.0
    s[O.RS] = C[_C.R_S]
    s[O.ADAPT_K] = C[_C.ADAPT_K0]
    s[O.I_RE], s[O.I_IM], s[O.I_OK] = i0.real, i0.imag, 1.0
    health_reset(h)


@kernel
def hold_equivalent(T, w):
    """Return ``(Phi, Gamma)`` of ``dpsi/dt = u + v - j w psi`` over ``T`` (the docstring)."""
    x = 0.5 * w * T
    half = cmath.exp(complex(0.0, -x))
    sinc = math.sin(x) / x if abs(x) > 1e-8 else 1.0 - x * x / 6.0
    return half * half, T * sinc * half


@kernel
def _adapt_rs(C, s, e, i):
    """One step of the optional R_s adaptation (the module docstring)."""
    mag2 = i.real * i.real + i.imag * i.imag
    if C[_C.RS_ON] == 0.0 or s[O.K] <= C[_C.RS_K0] or mag2 < C[_C.RS_IMIN] * C[_C.RS_IMIN]:
        return
    fade = max(0.0, 1.0 - abs(s[O.W_M]) / C[_C.RS_WMAX])
    r = s[O.RS] - C[_C.T_S] * fade * (e * i.conjugate()).real / (C[_C.RS_TAU] * mag2)
    s[O.RS] = min(max(r, 0.1 * C[_C.R_S]), 10.0 * C[_C.R_S])


@kernel
def _speed(C, s, eps, fresh, psi_abs):
    """Step the speed on ``eps``; return whether it adapted (held, frozen or not)."""
    limits = unpack_limits(C[_C.LIMITS:])
    n_p, lim = C[_C.N_P], limits.w_max
    if s[O.HELD] != 0.0:
        s[O.W_M] = s[O.HELD_W] / n_p
        return False
    if not (fresh and s[O.K] > s[O.ADAPT_K] and C[_C.LR_LM] * psi_abs > limits.psi_min):
        return False
    s[O.W_M] = min(max(s[O.W_M] + C[_C.T_S] * C[_C.K_W] * eps, -lim / n_p), lim / n_p)
    return True


@kernel
def _correct_and_predict(C, s, u, i, e, w_m, w_c):
    """Correct the flux with ``e``, predict both models and the frame to the next instant."""
    T, L, alpha = C[_C.T_S], C[_C.L_SGM], C[_C.ALPHA]
    psi_s = complex(s[O.PSI_RE], s[O.PSI_IM])
    psi_R = psi_s - L * i
    k_1 = complex(0.5 * alpha + C[_C.ZETA] * abs(w_m), 0.0) / complex(alpha, -w_m)
    proj = psi_R / psi_R.conjugate() if abs(psi_R) > 0.0 else 0j
    psi_s = psi_s + T * (k_1 * e + k_1 * proj * e.conjugate())
    psi_R = psi_s - L * i
    phi, gam = hold_equivalent(T, w_c)
    psi_s = phi * (psi_s + T * u) - gam * s[O.RS] * i
    phi, gam = hold_equivalent(T, w_c - w_m)
    pred = phi * psi_R + gam * (C[_C.R_R] * i - alpha * psi_R)
    theta = s[O.THETA] + T * w_c
    if theta > math.pi or theta < -math.pi:
        theta -= _TWO_PI * math.floor((theta + math.pi) / _TWO_PI)
    s[O.PSI_RE], s[O.PSI_IM], s[O.PRED_RE], s[O.PRED_IM] = psi_s.real, psi_s.imag, \
        pred.real, pred.imag
    s[O.THETA] = theta


@kernel
def rfo_step(C, s, h, u_in, i_in):
    """Take ``u_k`` (over period k) and ``i_{k+1}``; return the estimate at ``k+1``."""
    accepted, u_ab = health_gate(h, C[_C.LIMITS:], s, O.U_RE, u_in, i_in)
    T, n_p, L = C[_C.T_S], C[_C.N_P], C[_C.L_SGM]
    s[O.K] += 1.0
    rot = cmath.exp(complex(0.0, -s[O.THETA]))
    i = rot * complex(s[O.I_RE], s[O.I_IM])              # i_k, in the frame at instant k
    w_m = n_p * s[O.W_M]
    psi_s = complex(s[O.PSI_RE], s[O.PSI_IM])
    psi_R = psi_s - L * i
    prod = psi_s * psi_R.conjugate()
    w_c = w_m + (C[_C.W_RB] * prod.imag / prod.real if prod.real > 0.0 else 0.0)
    fresh = s[O.STARTED] != 0.0 and s[O.I_OK] != 0.0
    e = (complex(s[O.PRED_RE], s[O.PRED_IM]) - psi_R) / T if fresh else 0j
    psi_abs = abs(psi_R)
    eps = -(e / psi_R).imag / n_p if psi_abs > 0.0 else 0.0
    adapting = _speed(C, s, eps, fresh, psi_abs)
    if fresh:
        _adapt_rs(C, s, e, i)
    if fresh and s[O.K] <= s[O.ADAPT_K] and s[O.HELD] == 0.0:
        # the start-up freeze: the current model alone (the module docstring)
        pred = complex(s[O.PRED_RE], s[O.PRED_IM]) + L * i
        s[O.PSI_RE], s[O.PSI_IM] = pred.real, pred.imag
        e = 0j
    _correct_and_predict(C, s, rot * u_ab, i, e, w_m, w_c)
    s[O.STARTED] = 1.0
    if accepted:
        s[O.I_RE], s[O.I_IM], s[O.I_OK] = i_in.real, i_in.imag, 1.0
    else:
        s[O.I_OK] = 0.0                     # the next step predicts on the last current only
    if not math.isfinite(s[O.PSI_RE] + s[O.PSI_IM] + s[O.PRED_RE] + s[O.W_M] + s[O.RS]):
        rfo_reset(C, s, h, complex(s[O.I_RE], s[O.I_IM]))
        h[H.DIVERGED] = 1.0
    i_now = complex(s[O.I_RE], s[O.I_IM])
    psi_s_ab = complex(s[O.PSI_RE], s[O.PSI_IM]) * cmath.exp(complex(0.0, s[O.THETA]))
    psi_r = C[_C.LR_LM] * (psi_s_ab - L * i_now)
    w_el = n_p * s[O.W_M]
    diverged = health_observe(h, C[_C.LIMITS:], abs(psi_r), w_el, math.nan, False)
    nu = (T / L) * e / rot if fresh else complex(math.nan, 0.0)
    est = (psi_r, i_now, w_el, s[O.W_M], cmath.phase(psi_r), nu, math.nan, not accepted,
           int(h[H.REJECTED]), diverged, adapting)
    if diverged and C[_C.AUTO_RESET] != 0.0:
        count = h[H.REJECTED]
        h[H.RESETS] += 1.0
        rfo_reset(C, s, h, i_now)
        h[H.REJECTED] = count
    return est


class ReducedOrderObserver(KernelEstimator):
    """Reduced-order flux observer with speed adaptation (kind 'rfo'); the module docstring."""

    KINDS = ('rfo',)
    kernel_step = staticmethod(rfo_step)
    kernel_reset = staticmethod(rfo_reset)    # demagnetised, at zero speed, the nominal R_s
    pack = staticmethod(pack)
    n_state = N_RFO_STATE
    last_u = complex_slot('s', O.U_RE, 'The last finite voltage (V).')
    psi_s = complex_slot('s', O.PSI_RE, 'Stator flux, estimated synchronous frame (Wb).')
    theta_c = array_slot('s', O.THETA, "The frame's angle (rad).")
    w_mech = array_slot('s', O.W_M, 'Adapted mechanical speed (rad/s).')
    R_s = array_slot('s', O.RS, 'The stator resistance in use (ohm; adapted or nominal).')
    k = array_slot('s', O.K, 'Samples since the last reset.', int)

    def state(self, i_s_ab: complex) -> tuple[complex, complex]:
        """Return the present ``(rotor flux, stator current)`` (Wb, A; alpha-beta)."""
        C = self._packed
        psi_s = complex(self.s[O.PSI_RE], self.s[O.PSI_IM]) * cmath.exp(1j * self.theta_c)
        return C[_C.LR_LM] * (psi_s - C[_C.L_SGM] * complex(i_s_ab)), i_s_ab

    def preset_speed(self, w_el: float, hold: bool = False) -> None:
        """
        Start the speed at ``w_el`` (rad/s, electrical); used by a flying start.

        The start-up freeze is lifted; with ``hold`` the speed stays at ``w_el`` until
        ``release_speed``.
        """
        self.s[O.W_M] = w_el / self.config.motor.n_p
        self.s[O.ADAPT_K] = self.s[O.K]
        self.s[O.HELD], self.s[O.HELD_W] = float(hold), w_el

    def release_speed(self) -> None:
        """Let the speed adapt from the held speed (the flying start's hand-over)."""
        self.s[O.HELD] = 0.0
        self.s[O.ADAPT_K] = self.s[O.K]
