"""
Flying start: catch a machine that is already turning when an estimator (re)starts.

An estimator started from rest (flux 0, speed 0) on a machine turning at tens of rad/s lies
outside the TLS basin (``theta * w > -1``, README) and diverges. A drive joining a running
machine therefore searches the speed: a bank of estimators of the same configuration, each
started at one candidate speed, runs on the same samples; the one whose current innovation
stays smallest (exponentially filtered ``|i - i_hat|^2``) is the estimate while the search
lasts, and after ``window`` samples it becomes the estimator.
"""

from __future__ import annotations

import numpy as np

from .estimator import Estimate
from .estimator_config import EstimatorConfig
from .estimators import AnyEstimator, make_estimator

__all__ = ['FlyingStart', 'candidate_speeds']


def candidate_speeds(w_max_mech: float, step: float) -> np.ndarray:
    """Return the mechanical candidate speeds ``-w_max .. w_max`` (rad/s) with ``step``."""
    if not (w_max_mech > 0 and step > 0):
        raise ValueError(f'flying start needs a positive speed range and step, got '
                         f'{w_max_mech!r} and {step!r}')
    n = int(np.floor(w_max_mech / step))
    return step * np.arange(-n, n + 1)


class FlyingStart:
    """
    Speed search over a bank of estimators; ``step`` returns the best estimate so far.

    ``done`` turns true after ``window`` samples; ``chosen`` is then the estimator to go on
    with (its state is the search's, so the hand-over has no jump).
    """

    def __init__(self, config: EstimatorConfig, i_s_ab: complex, speeds_mech: np.ndarray,
                 window: int = 600, forgetting: float = 0.99) -> None:
        if window < 1:
            raise ValueError(f'flying start window must be >= 1 sample, got {window}')
        if not 0.0 < forgetting < 1.0:
            raise ValueError(f'flying start forgetting must be in (0, 1), got {forgetting}')
        if config.kind == 'mras':
            raise ValueError('flying start needs an estimator with a current innovation '
                             '(rdkf, dkf, ekf); mras has none')
        self.window = int(window)
        self.forgetting = forgetting
        self.speeds_mech = np.asarray(speeds_mech, float)
        self.bank: list[AnyEstimator] = []
        for w in self.speeds_mech:
            est = make_estimator(config)
            est.reset(i_s_ab)
            est.preset_speed(float(w) * config.motor.n_p)
            self.bank.append(est)
        self.cost = np.zeros(len(self.bank))
        self.n = 0
        self.best = int(np.argmin(np.abs(self.speeds_mech)))

    @property
    def done(self) -> bool:
        """Return whether the search is over."""
        return self.n >= self.window

    @property
    def chosen(self) -> AnyEstimator:
        """Return the estimator with the smallest filtered innovation."""
        return self.bank[self.best]

    def step(self, u_s_ab: complex, i_s_ab: complex) -> Estimate:
        """Step every candidate on the sample; return the best candidate's estimate."""
        lam = self.forgetting
        out = []
        for j, est in enumerate(self.bank):
            e = est.step(u_s_ab, i_s_ab)
            inn = abs(e.innovation) ** 2
            self.cost[j] = lam * self.cost[j] + (inn if np.isfinite(inn) else 1e12)
            out.append(e)
        self.best = int(np.argmin(self.cost))
        self.n += 1
        return out[self.best]
