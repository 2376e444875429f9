"""
Many DKF/RDKF + TLS/RLS estimators stepped at once, vectorised over streams.

Each stream has its own configuration (nominal parameters, detuning, Q/R, uncertainty, gains)
and its own data, or all share the same data. The recursion is the very code of
:class:`~.estimator.SensorlessEstimator` (:func:`~.flux_filter.flux_filter_step` and the speed
laws are written with operators only) run on numpy arrays, so stream ``n`` reproduces the single
estimator of ``configs[n]`` to round-off. Kinds 'dkf' and 'rdkf' with the fixed lambda rule.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from .estimator import EstimateSeries, filter_constants
from .estimator_config import EstimatorConfig
from .flux_filter import flux_filter_init, flux_filter_step, FluxFilterConstants
from .speed import rls_update, tls_exin_update

__all__ = ['BatchEstimator']


def _stacked_constants(configs: Sequence[EstimatorConfig]) -> FluxFilterConstants:
    consts = [filter_constants(c) for c in configs]
    fields = {f.name: np.array([getattr(c, f.name) for c in consts])
              for f in dataclasses.fields(FluxFilterConstants)}
    return FluxFilterConstants(**fields)


class BatchEstimator:
    """``B`` estimators; ``step(u, i)`` takes length-``B`` complex arrays (or scalars)."""

    def __init__(self, configs: Sequence[EstimatorConfig]) -> None:
        if len(configs) == 0:
            raise ValueError('BatchEstimator: need at least one configuration')
        for n, c in enumerate(configs):
            if c.kind not in ('rdkf', 'dkf') or c.lambda_rule != 'fixed':
                raise ValueError(f'BatchEstimator: configs[{n}] is kind {c.kind!r} with '
                                 f'lambda_rule {c.lambda_rule!r}; batches run dkf/rdkf with '
                                 f'the fixed lambda rule')
            if c.rs_adaptation:
                raise ValueError(f'BatchEstimator: configs[{n}] has rs_adaptation on; the '
                                 f'batch runs the fixed-R_s filter (use SensorlessEstimator)')
            if c.T_s != configs[0].T_s:
                raise ValueError(f'BatchEstimator: configs[{n}].T_s={c.T_s!r} differs from '
                                 f'configs[0].T_s={configs[0].T_s!r}')
        self.configs = list(configs)
        self.B = len(configs)
        self.c = _stacked_constants(configs)

        def arr(name: str) -> NDArray:
            return np.array([getattr(c, name) for c in configs], dtype=float)

        self._T_s = configs[0].T_s
        self._w1 = 1.0 - self._T_s / np.array([c.motor.T_r for c in configs])
        self._w2 = self._T_s * np.array([c.motor.L_m / c.motor.T_r for c in configs])
        self._n_p = np.array([c.motor.n_p for c in configs], dtype=float)
        self._tls = np.array([c.speed_law == 'tls' for c in configs])
        self._mu, self._scale, self._eps = arr('tls_mu'), arr('tls_scale_rad_s'), arr('tls_eps')
        self._tau, self._psi_min, self._w_max = arr('rls_forgetting'), arr('psi_min_wb'), \
            arr('w_max_el_rad_s')
        self._i_max = arr('i_max_a')
        self._adapt_k = np.array([int(math.ceil(c.adapt_after_s / c.T_s)) for c in configs])
        self._nis_window = np.array([c.nis_window for c in configs])
        self._nis_upper = arr('nis_upper')
        self._nis_persist = np.array([c.nis_persist for c in configs])
        self._auto = np.array([c.auto_reset for c in configs])
        self._rls_p0 = arr('rls_p0')
        self.reset()

    def reset(self, i_s_ab: NDArray | complex = 0j) -> None:
        """Restart every stream (eq. (19) on ``i_s_ab``)."""
        self._reset_mask(np.ones(self.B, bool), np.broadcast_to(np.asarray(i_s_ab, complex),
                                                                (self.B,)))
        self.rejected_count = np.zeros(self.B, np.int64)

    def _reset_mask(self, mask: NDArray, i0: NDArray) -> None:
        xi, xp, p11, p12, p22 = flux_filter_init(self.c, np.asarray(i0, complex))
        if not hasattr(self, 'xi'):
            self.xi, self.xp, self.p11, self.p12, self.p22 = xi, xp, p11, p12, p22
            self.w_el = np.zeros(self.B)
            self.P_w = self._rls_p0.copy()
            self.k = np.zeros(self.B, np.int64)
            self.established = np.zeros(self.B, bool)
            self.diverged = np.zeros(self.B, bool)
            self._nis_sum = np.zeros(self.B)
            self._nis_n = np.zeros(self.B, np.int64)
            self._nis_high = np.zeros(self.B, np.int64)
            return
        for name, val in (('xi', xi), ('xp', xp), ('p11', p11), ('p12', p12), ('p22', p22)):
            setattr(self, name, np.where(mask, val, getattr(self, name)))
        self.w_el = np.where(mask, 0.0, self.w_el)
        self.P_w = np.where(mask, self._rls_p0, self.P_w)
        self.k = np.where(mask, 0, self.k)
        for name in ('established', 'diverged'):
            setattr(self, name, np.where(mask, False, getattr(self, name)))
        for name in ('_nis_sum', '_nis_n', '_nis_high'):
            setattr(self, name, np.where(mask, 0, getattr(self, name)))

    def step(self, u_s_ab, i_s_ab) -> tuple[NDArray, ...]:
        """One sample for every stream; returns the :class:`Estimate` fields as arrays."""
        B = self.B
        u_in = np.broadcast_to(np.asarray(u_s_ab, complex), (B,))
        i_in = np.broadcast_to(np.asarray(i_s_ab, complex), (B,))
        u_ok = np.isfinite(u_in)
        accepted = u_ok & np.isfinite(i_in) & (np.abs(i_in) <= self._i_max)
        self.rejected_count = self.rejected_count + ~accepted
        u = np.where(u_ok, u_in, getattr(self, '_last_u', np.zeros(B, complex)))
        self._last_u = u
        z = np.where(accepted, i_in, 0j)
        zw = np.where(accepted, 1.0 / self.c.r, 0.0)
        xi0, xp0 = self.xi, self.xp
        xi, xp, p11, p12, p22, nu, s = flux_filter_step(self.c, xi0, xp0, self.p11, self.p12,
                                                        self.p22, u, z, self.w_el, zw)
        bad = ~((p11 > 0.0) & (p22 > 0.0) & (p11 * p22 - np.abs(p12) ** 2 > 0.0)
                & np.isfinite(np.abs(xi) + np.abs(xp)))
        self.xi, self.xp = np.where(bad, xi0, xi), np.where(bad, xp0, xp)
        self.p11 = np.where(bad, self.c.p0, p11)
        self.p12 = np.where(bad, 0j, p12)
        self.p22 = np.where(bad, self.c.p0, p22)
        self.diverged |= bad
        self.k = self.k + 1
        adapting = accepted & (np.abs(xp0) > self._psi_min) & (self.k > self._adapt_k)
        w = self.w_el
        if self._tls.any():
            theta = tls_exin_update(w / self._scale, xp0, self.xp, xi0, self._w1, self._w2,
                                    self._T_s, self._scale, self._mu, self._eps)
            w_tls = theta * self._scale
        else:
            w_tls = w
        if (~self._tls).any():
            w_rls, P_w = rls_update(w, self.P_w, xp0, self.xp, xi0, self._w1, self._w2,
                                    self._T_s, self._tau)
            self.P_w = np.where(adapting & ~self._tls, P_w, self.P_w)
        else:
            w_rls = w
        w_new = np.clip(np.where(self._tls, w_tls, w_rls), -self._w_max, self._w_max)
        self.w_el = np.where(adapting, w_new, w)
        nis = np.where(accepted, (nu.real ** 2 + nu.imag ** 2) / s, np.nan)
        psi_abs = np.abs(self.xp)
        self.established |= psi_abs > self._psi_min
        self.diverged |= self.established & (psi_abs < 0.2 * self._psi_min)
        self.diverged |= (np.abs(self.w_el) >= self._w_max) | ~np.isfinite(self.w_el)
        fin = accepted & np.isfinite(nis)
        self._nis_sum = self._nis_sum + np.where(fin, nis, 0.0)
        self._nis_n = self._nis_n + fin
        full = self._nis_n >= self._nis_window
        mean = np.where(full, self._nis_sum / np.maximum(self._nis_n, 1), 0.0)
        self._nis_high = np.where(full, np.where(mean > self._nis_upper, self._nis_high + 1, 0),
                                  self._nis_high)
        self.diverged |= full & (self._nis_high >= self._nis_persist)
        self._nis_sum = np.where(full, 0.0, self._nis_sum)
        self._nis_n = np.where(full, 0, self._nis_n)
        out = (self.xp, self.xi, self.w_el, self.w_el / self._n_p, np.angle(self.xp),
               np.where(accepted, nu, np.nan + 0j), nis, ~accepted, self.rejected_count.copy(),
               self.diverged.copy(), adapting)
        reset = self.diverged & self._auto
        if reset.any():
            self._reset_mask(reset, np.where(accepted, i_in, 0j))
        return out

    def run(self, u: NDArray, i: NDArray, i0: NDArray | complex | None = None
            ) -> EstimateSeries:
        """
        ``step`` over ``N`` samples; ``u``, ``i`` shaped ``(N,)`` (shared) or ``(N, B)``.

        Returns an :class:`EstimateSeries` whose arrays are shaped ``(N, B)``.
        """
        if i0 is not None:
            self.reset(i0)
        u = np.asarray(u, complex)
        i = np.asarray(i, complex)
        if u.shape != i.shape or u.ndim not in (1, 2) or (u.ndim == 2 and u.shape[1] != self.B):
            raise ValueError(f'run: u and i must both be (N,) or (N, {self.B}), got {u.shape} '
                             f'and {i.shape}')
        rows = [self.step(a, b) for a, b in zip(u, i)]
        dtypes = (complex, complex, float, float, float, complex, float, bool, np.int64, bool,
                  bool)
        return EstimateSeries(*(np.array(col, dtype=d) for col, d in zip(zip(*rows), dtypes)))
