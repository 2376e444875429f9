"""
Health of an estimator, common to every kind: the input gate, the NIS windows, divergence.

A sample with a NaN/inf or absurd current (``|i| > i_max_a``) or voltage is rejected and
counted. Divergence is flagged (latched until reset) on a flux collapse after the flux was
established, a speed at its bound, or the NIS mean above ``nis_upper`` for ``nis_persist``
windows of ``nis_window`` samples. The state is a float64 array (layout ``H``) so that the
compiled estimators (:mod:`.sensorless_step`) and :class:`EstimatorHealth` run the same kernels.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .estimator_config import EstimatorConfig
from ..jit import array_slot, kernel, layout

__all__ = ['EstimatorHealth', 'HealthConstants', 'health_accept', 'health_gate', 'health_observe',
           'health_reset', 'H', 'N_HEALTH', 'N_HEALTH_CONSTANTS', 'unpack_limits']

# slots of the health state
H, N_HEALTH = layout('HealthState', 'REJECTED DIVERGED ESTABLISHED RESETS NIS_SUM NIS_N '
                                    'NIS_HIGH NIS_MEAN')


class HealthConstants(NamedTuple):
    """The configuration's health limits (see :class:`EstimatorConfig`)."""

    i_max: float
    psi_min: float
    w_max: float
    nis_window: float
    nis_upper: float
    nis_persist: float

    @classmethod
    def packed(cls, config: EstimatorConfig) -> NDArray[np.float64]:
        """Return the limits of ``config`` as the array the kernels take."""
        return np.array(cls(config.i_max_a, config.psi_min_wb, config.w_max_el_rad_s,
                            float(config.nis_window), config.nis_upper,
                            float(config.nis_persist)))


N_HEALTH_CONSTANTS = len(HealthConstants._fields)


@kernel
def unpack_limits(a):
    """Return the :class:`HealthConstants` of a packed array (``packed``)."""
    return HealthConstants(a[0], a[1], a[2], a[3], a[4], a[5])


@kernel
def health_reset(h):
    """Clear the counters and flags except the number of resets."""
    resets = h[H.RESETS]
    h[:] = 0.0
    h[H.RESETS] = resets


@kernel
def health_accept(h, limits, u, i):
    """Return False (and count) when the sample ``(u, i)`` must be rejected."""
    hc = unpack_limits(limits)
    ok = (math.isfinite(u.real) and math.isfinite(u.imag) and math.isfinite(i.real)
          and math.isfinite(i.imag) and abs(i) <= hc.i_max)
    if not ok:
        h[H.REJECTED] += 1.0
    return ok


@kernel
def health_gate(h, limits, s, at, u_in, i_in):
    """
    Return ``(accepted, u)``: :func:`health_accept` of the sample, and the voltage to use.

    A non-finite ``u_in`` is replaced by the last finite voltage, kept in slots ``at``,
    ``at + 1`` of the estimator's state ``s``.
    """
    accepted = health_accept(h, limits, u_in, i_in)
    if math.isfinite(u_in.real) and math.isfinite(u_in.imag):
        u = u_in
    else:
        u = complex(s[at], s[at + 1])            # the last finite voltage
    s[at], s[at + 1] = u.real, u.imag
    return accepted, u


@kernel
def health_observe(h, limits, psi_abs, w_el, nis, accepted):
    """Update the divergence checks; return the (latched) divergence flag."""
    hc = unpack_limits(limits)
    if psi_abs > hc.psi_min:
        h[H.ESTABLISHED] = 1.0
    elif h[H.ESTABLISHED] != 0.0 and psi_abs < 0.2 * hc.psi_min:
        h[H.DIVERGED] = 1.0                                      # flux collapse
    if abs(w_el) >= hc.w_max or not math.isfinite(w_el):
        h[H.DIVERGED] = 1.0                                      # speed at its bound
    if accepted and math.isfinite(nis):
        h[H.NIS_SUM] += nis
        h[H.NIS_N] += 1.0
        if h[H.NIS_N] >= hc.nis_window:
            h[H.NIS_MEAN] = h[H.NIS_SUM] / h[H.NIS_N]
            h[H.NIS_HIGH] = h[H.NIS_HIGH] + 1.0 if h[H.NIS_MEAN] > hc.nis_upper else 0.0
            if h[H.NIS_HIGH] >= hc.nis_persist:
                h[H.DIVERGED] = 1.0                              # NIS persistently high
            h[H.NIS_SUM] = 0.0
            h[H.NIS_N] = 0.0
    return h[H.DIVERGED] != 0.0


class EstimatorHealth:
    """The health state of one estimator, over the array ``h`` its kernels update."""

    def __init__(self, config: EstimatorConfig) -> None:
        self.h = np.zeros(N_HEALTH)
        self.config = config
        self.reset()

    @property
    def config(self) -> EstimatorConfig:
        """Return the configuration whose limits apply."""
        return self._config

    @config.setter
    def config(self, config: EstimatorConfig) -> None:
        self._config = config
        self.limits = HealthConstants.packed(config)

    def reset(self) -> None:
        """Clear counters and flags (the number of resets is kept)."""
        health_reset(self.h)

    rejected_count = array_slot('h', H.REJECTED, 'Rejected samples so far.', int)
    diverged = array_slot('h', H.DIVERGED, 'Divergence flagged (latched until reset).', bool)
    established = array_slot('h', H.ESTABLISHED, 'The flux has been established once.', bool)
    reset_count = array_slot('h', H.RESETS, 'Automatic resets so far.', int)
    nis_mean = array_slot('h', H.NIS_MEAN, 'The NIS mean of the last full window.', float)
