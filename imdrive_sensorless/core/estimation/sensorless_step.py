"""
The DKF/RDKF + TLS/RLS estimator's sample as one compiled kernel: single, over a record, batched.

One implementation (:mod:`..jit`) serves :class:`~.estimator.SensorlessEstimator` (``step``
and ``run``), :class:`~.batch.BatchEstimator` (a batch of streams in parallel) and
so the nodes, the replay and the closed loops. Timing and meaning are those of
:mod:`.estimator`: ``step(u_k, i_{k+1})`` gives the estimate at ``k+1``.

The kernels take three float64 arrays: the constants (:func:`pack`: the flux filter's, then
:class:`StepConstants`, then the health limits), the state (layout ``S``) and the health state
(:mod:`.health`). A step returns the fields of :class:`~.estimator.Estimate` as a tuple.
"""

from __future__ import annotations

import cmath
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .estimator_config import EstimatorConfig
from .flux_filter import (flux_filter_init, flux_filter_step, FluxFilterConstants, N_CONSTANTS,
                          unpack_constants)
from .health import (H, health_gate, health_observe,
                     health_reset, HealthConstants, N_HEALTH_CONSTANTS, unpack_limits)
from .speed import rls_update, tls_exin_update
from ..jit import kernel, layout, parallel_kernel, prange

__all__ = ['StepConstants', 'pack', 'S', 'N_STATE', 'N_STEP', 'N_PACKED', 'sensorless_reset',
           'sensorless_step', 'sensorless_finish', 'batch_step', 'batch_run']

# slots of the state: current and flux estimates, covariance, speed, counters
S, N_STATE = layout('SensorlessState', """
    XI_RE XI_IM XP_RE XP_IM P11 P12_RE P12_IM P22 W_EL THETA
    P_W U_RE U_IM K ADAPT_K R_S HELD GAP""")


class StepConstants(NamedTuple):
    """What the step needs of the configuration beyond the flux filter and the health limits."""

    w1: float                # 1 - T_s / T_r
    w2: float                # T_s L_m / T_r
    n_p: float
    tls: float               # 1: TLS EXIN, 0: RLS
    tls_scale: float
    tls_mu: float
    tls_eps: float
    rls_tau: float
    rls_p0: float
    adapt_k0: float          # start-up freeze (samples)
    gap_max: float           # longest wait after rejected samples (samples)
    rs_on: float
    rs_k: float
    rs_gain: float
    rs_lo: float
    rs_hi: float
    rs_w_fade: float
    rs_min_current: float
    R_s: float               # the design's stator resistance
    auto_reset: float

    @classmethod
    def of(cls, config: EstimatorConfig) -> StepConstants:
        """Return the step constants of ``config``."""
        p, T_s = config.motor, config.T_s
        return cls(1.0 - T_s / p.T_r, T_s * p.L_m / p.T_r, float(p.n_p),
                   float(config.speed_law == 'tls'), config.tls_scale_rad_s, config.tls_mu,
                   config.tls_eps, config.rls_forgetting, config.rls_p0,
                   float(math.ceil(config.adapt_after_s / T_s)), float(round(0.1 / T_s)),
                   float(config.rs_adaptation), float(math.ceil(config.rs_adaptation_after_s
                                                                / T_s)),
                   p.sigma_L_s / config.rs_adaptation_time_s, 0.25 * p.R_s, 4.0 * p.R_s,
                   p.n_p * config.rs_adaptation_speed_max_rad_s,
                   config.rs_adaptation_min_current_a, p.R_s, float(config.auto_reset))


N_STEP = len(StepConstants._fields)
# the packed constants: the flux filter's, the step's, the health limits
_C, N_PACKED = layout('SensorlessConstants', f'FILTER:{N_CONSTANTS} STEP:{N_STEP} '
                                             f'LIMITS:{N_HEALTH_CONSTANTS}')


def pack(filter_constants: FluxFilterConstants, config: EstimatorConfig) -> NDArray:
    """Return the constants array of the kernels for ``config`` and its flux filter."""
    return np.concatenate([filter_constants.pack(), np.array(StepConstants.of(config)),
                           HealthConstants.packed(config)])


@kernel
def _step_constants(a):
    return StepConstants(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10],
                         a[11], a[12], a[13], a[14], a[15], a[16], a[17], a[18], a[19])


@kernel
def _put_filter(s, xi, xp, p11, p12, p22):
    s[S.XI_RE], s[S.XI_IM], s[S.XP_RE], s[S.XP_IM] = xi.real, xi.imag, xp.real, xp.imag
    s[S.P11], s[S.P12_RE], s[S.P12_IM], s[S.P22] = p11, p12.real, p12.imag, p22


@kernel
def sensorless_reset(C, s, h, i0):
    """Restart: eq. (19) initialisation on the current ``i0``, speed 0, counters 0."""
    c = unpack_constants(C[_C.FILTER:_C.STEP])
    k = _step_constants(C[_C.STEP:_C.LIMITS])
    xi, xp, p11, p12, p22 = flux_filter_init(c, i0)
    s[:] = 0.0
    _put_filter(s, xi, xp, p11, p12, p22)
    s[S.P_W] = k.rls_p0
    s[S.ADAPT_K] = k.adapt_k0
    s[S.R_S] = k.R_s
    health_reset(h)


@kernel
def sensorless_step(C, s, h, u_in, i_in):
    """Take ``u_k`` (V) and ``i_{k+1}`` (A), alpha-beta complex; return the estimate."""
    c = unpack_constants(C[_C.FILTER:_C.STEP])
    k = _step_constants(C[_C.STEP:_C.LIMITS])
    accepted, u = health_gate(h, C[_C.LIMITS:], s, S.U_RE, u_in, i_in)
    xi0, xp0 = complex(s[S.XI_RE], s[S.XI_IM]), complex(s[S.XP_RE], s[S.XP_IM])
    z = i_in if accepted else 0j
    zw = 1.0 / c.r if accepted else 0.0
    f11 = c.e11 - c.T_s * s[S.R_S] + c.f11_2 if k.rs_on != 0.0 else c.f11
    xi, xp, p11, p12, p22, nu, var = flux_filter_step(
        c, xi0, xp0, s[S.P11], complex(s[S.P12_RE], s[S.P12_IM]), s[S.P22], u, z, s[S.W_EL],
        zw, f11)
    if k.rs_on != 0.0 and accepted and s[S.K] >= k.rs_k:
        _adapt_rs(k, s, nu, xi0)
    return sensorless_finish(C, s, h, accepted, xi0, xp0, xi, xp, p11, p12, p22, nu, var, i_in)


@kernel
def _adapt_rs(k, s, nu, i_hat):
    """
    Kubota et al. (1993) R_s law on the innovation: ``R^ -= g Re(nu conj(i^)) / |i^|^2``.

    The innovation of an R_s error ``dR`` is ``nu ~ T_s dR i^ / (sigma L_s)``, so with
    ``g = sigma L_s / tau`` the error decays as ``exp(-t / tau)``; ``g`` fades to zero at
    ``rs_adaptation_speed_max_rad_s``.
    """
    a2 = i_hat.real * i_hat.real + i_hat.imag * i_hat.imag
    fade = 1.0 - abs(s[S.W_EL]) / k.rs_w_fade
    if a2 < k.rs_min_current ** 2 or fade <= 0.0:
        return
    r = s[S.R_S] - fade * k.rs_gain * (nu.real * i_hat.real + nu.imag * i_hat.imag) / a2
    s[S.R_S] = k.rs_lo if r < k.rs_lo else k.rs_hi if r > k.rs_hi else r


@kernel
def sensorless_finish(C, s, h, accepted, xi0, xp0, xi, xp, p11, p12, p22, nu, var, i_in):
    """
    Finish the step after the flux filter: covariance check, speed law, health, automatic reset.

    ``xi0``, ``xp0`` are the estimates before the filter step, ``xi`` ... ``var`` its result.
    """
    c = unpack_constants(C[_C.FILTER:_C.STEP])
    k = _step_constants(C[_C.STEP:_C.LIMITS])
    lim = unpack_limits(C[_C.LIMITS:])
    if not (p11 > 0.0 and p22 > 0.0 and p11 * p22 - abs(p12) ** 2 > 0.0
            and math.isfinite(abs(xi) + abs(xp))):
        # covariance lost positive definiteness or the state is not finite: restart the
        # covariance, keep the last good state (counted as a divergence)
        xi, xp = xi0, xp0
        p11, p12, p22 = c.p0, 0j, c.p0
        h[H.DIVERGED] = 1.0
    _put_filter(s, xi, xp, p11, p12, p22)
    s[S.K] += 1.0
    if not accepted:
        s[S.GAP] += 1.0
    elif s[S.GAP] > 0.0:
        # after a run of rejected samples (prediction only) the filter re-converges on the
        # measurements first: the speed law waits as many samples (at most 0.1 s), or it
        # adapts on the filter's transient (imdrive-sim --faults: NaN samples)
        s[S.ADAPT_K] = max(s[S.ADAPT_K], s[S.K] + min(s[S.GAP], k.gap_max))
        s[S.GAP] = 0.0
    adapting = (accepted and abs(xp0) > lim.psi_min and s[S.K] > s[S.ADAPT_K]
                and s[S.HELD] == 0.0)
    if adapting:
        if k.tls != 0.0:
            theta = tls_exin_update(s[S.W_EL] / k.tls_scale, xp0, xp, xi0, k.w1, k.w2, c.T_s,
                                    k.tls_scale, k.tls_mu, k.tls_eps)
            s[S.THETA] = theta
            w = theta * k.tls_scale
        else:
            w, p_w = rls_update(s[S.W_EL], s[S.P_W], xp0, xp, xi0, k.w1, k.w2, c.T_s,
                                k.rls_tau)
            s[S.P_W] = p_w
        s[S.W_EL] = lim.w_max if w > lim.w_max else -lim.w_max if w < -lim.w_max else w
    nis = (nu.real * nu.real + nu.imag * nu.imag) / var if accepted else math.nan
    w_el = s[S.W_EL]
    diverged = health_observe(h, C[_C.LIMITS:], abs(xp), w_el, nis, accepted)
    est = (xp, xi, w_el, w_el / k.n_p, cmath.phase(xp),
           nu if accepted else complex(math.nan, 0.0), nis, not accepted, int(h[H.REJECTED]),
           diverged, adapting)
    if diverged and k.auto_reset != 0.0:
        count = h[H.REJECTED]
        h[H.RESETS] += 1.0
        sensorless_reset(C, s, h, i_in if accepted else 0j)
        h[H.REJECTED] = count
    return est


@kernel
def _series(shape):
    """Return empty arrays of ``shape`` (an int or a tuple) for the 11 estimate fields."""
    return (np.empty(shape, np.complex128), np.empty(shape, np.complex128), np.empty(shape),
            np.empty(shape), np.empty(shape), np.empty(shape, np.complex128), np.empty(shape),
            np.empty(shape, np.bool_), np.empty(shape, np.int64), np.empty(shape, np.bool_),
            np.empty(shape, np.bool_))


@kernel
def _store(out, at, e):
    """Write the estimate ``e`` at index ``at`` (an int or a tuple) of the arrays ``out``."""
    out[0][at], out[1][at], out[2][at], out[3][at], out[4][at], out[5][at] = \
        e[0], e[1], e[2], e[3], e[4], e[5]
    out[6][at], out[7][at], out[8][at], out[9][at], out[10][at] = e[6], e[7], e[8], e[9], e[10]


@parallel_kernel
def batch_step(cs, ss, hs, u, i):
    """One sample for each of the ``B`` streams (rows of ``cs``, ``ss``, ``hs``; ``u``, ``i``)."""
    B = ss.shape[0]
    out = _series(B)
    for b in prange(B):
        _store(out, b, sensorless_step(cs[b], ss[b], hs[b], u[b], i[b]))
    return out


@parallel_kernel
def batch_run(cs, ss, hs, u, i):
    """``N`` samples for each stream (``u``, ``i`` shaped ``(N, B)``); arrays ``(N, B)``."""
    n, B = u.shape
    out = _series((n, B))
    for b in prange(B):
        for j in range(n):
            _store(out, (j, b), sensorless_step(cs[b], ss[b], hs[b], u[j, b], i[j, b]))
    return out
