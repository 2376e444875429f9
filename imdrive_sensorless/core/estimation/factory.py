"""
Building an estimator of any kind from its configuration.

Every kind has the same interface: ``step(u_k, i_{k+1}) -> Estimate``, ``reset(i0)``,
``reconfigure(config)`` (keeps the state), ``run(u, i, i0) -> EstimateSeries`` and ``health``.
"""

from __future__ import annotations

from typing import Union

from .ekf import SpeedEKF
from .estimator import SensorlessEstimator
from .estimator_config import EstimatorConfig
from .mras import RotorFluxMRAS
from .reduced_observer import ReducedOrderObserver

__all__ = ['make_estimator', 'AnyEstimator']

AnyEstimator = Union[SensorlessEstimator, SpeedEKF, RotorFluxMRAS, ReducedOrderObserver]


def make_estimator(config: EstimatorConfig) -> AnyEstimator:
    """Return the estimator of ``config.kind`` (``ESTIMATOR_KINDS``)."""
    if config.kind in ('rdkf', 'dkf'):
        return SensorlessEstimator(config)
    if config.kind == 'ekf':
        return SpeedEKF(config)
    if config.kind == 'rfo':
        return ReducedOrderObserver(config)
    return RotorFluxMRAS(config)
