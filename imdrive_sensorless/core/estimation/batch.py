"""
Many DKF/RDKF + TLS/RLS estimators stepped at once, in parallel over streams.

Each stream has its own configuration (nominal parameters, detuning, Q/R, uncertainty, gains)
and its own data, or all share the same data. A stream is the very kernel of
:class:`~.estimator.SensorlessEstimator` (:mod:`.sensorless_step`) on its row of the batch's
constants and states, so stream ``n`` reproduces the single estimator of ``configs[n]``. Kinds
'dkf' and 'rdkf' with the fixed lambda rule.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from . import sensorless_step as kernels
from .estimator import EstimateSeries, packed_constants
from .estimator_config import EstimatorConfig
from .health import H, N_HEALTH

__all__ = ['BatchEstimator']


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
        self.configs = list(configs)
        self.B = len(configs)
        self._packed = np.array([packed_constants(c) for c in configs])
        self.s = np.zeros((self.B, kernels.N_STATE))
        self.h = np.zeros((self.B, N_HEALTH))
        self.reset()

    @property
    def kernel_arrays(self) -> tuple:
        """``(constants, state, health)`` of the compiled step, one row per stream."""
        return self._packed, self.s, self.h

    def reset(self, i_s_ab: NDArray | complex = 0j) -> None:
        """Restart every stream (eq. (19) on ``i_s_ab``)."""
        i0 = np.broadcast_to(np.asarray(i_s_ab, complex), (self.B,))
        for b in range(self.B):
            kernels.sensorless_reset(self._packed[b], self.s[b], self.h[b], complex(i0[b]))

    @property
    def rejected_count(self) -> NDArray[np.int64]:
        """Return the rejected samples so far, per stream."""
        return self.h[:, H.REJECTED].astype(np.int64)

    def _inputs(self, u, i, shape) -> tuple[NDArray, NDArray]:
        return (np.broadcast_to(np.asarray(u, complex), shape),
                np.broadcast_to(np.asarray(i, complex), shape))

    def step(self, u_s_ab, i_s_ab) -> tuple[NDArray, ...]:
        """One sample for every stream; returns the :class:`Estimate` fields as arrays."""
        u, i = self._inputs(u_s_ab, i_s_ab, (self.B,))
        return kernels.batch_step(self._packed, self.s, self.h, u, i)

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
        u, i = self._inputs(u.reshape(len(u), -1), i.reshape(len(i), -1), (len(u), self.B))
        return EstimateSeries(*kernels.batch_run(self._packed, self.s, self.h, u, i))
