"""
Flying start: catch a machine that is already turning when an estimator (re)starts.

An estimator started from rest (flux 0, speed 0) on a machine turning at tens of rad/s lies
outside the TLS basin (``theta * w > -1``, docs/findings.md) and diverges. A drive joining a
running machine therefore searches the speed: a bank of estimators of the same configuration,
each held at one candidate speed (no adaptation), runs on the same samples; the one whose
current innovation stays smallest (exponentially filtered ``|i - i_hat|^2``) is the estimate
while the search lasts, and at the end it becomes the estimator, its speed adaptation released
from the candidate speed (within half a spacing of the machine's, inside the TLS basin).
Candidates that adapt during the search drift off their grid points and blur the contrast
(measured: a candidate started at 105 rad/s ended at 70 on a machine at 40).

The innovation says nothing about the speed while the rotor flux is small (a drive restarted
after its inverter was off for a while meets a demagnetised machine), so the search window
counts only samples at which the best candidate's flux is established (``psi_min_wb``); it waits
for that at most ``wait`` samples. A candidate flagged diverged drops out. The search is
*conclusive* when its best candidate is still in and its filtered innovation is clearly below
the others' (``contrast``); otherwise it is restarted from the latest current, up to
``retries`` times, and the last best is taken.
"""

from __future__ import annotations

import math

import numpy as np

from .estimator import Estimate, EstimateSeries
from .estimator_config import EstimatorConfig
from .factory import AnyEstimator, make_estimator

__all__ = ['FlyingStart', 'candidate_speeds', 'run_joined']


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

    ``done`` turns true when a conclusive search ended (or the retries ran out); ``chosen`` is
    then the estimator to go on with (its state is the search's, so the hand-over has no jump)
    and ``conclusive`` says which. ``retries_used`` counts restarted searches.
    """

    def __init__(self, config: EstimatorConfig, i_s_ab: complex, speeds_mech: np.ndarray,
                 window: int = 600, forgetting: float = 0.99, wait: int = 12000,
                 retries: int = 3, contrast: float = 0.5) -> None:
        if window < 1:
            raise ValueError(f'flying start window must be >= 1 sample, got {window}')
        if not 0.0 < forgetting < 1.0:
            raise ValueError(f'flying start forgetting must be in (0, 1), got {forgetting}')
        if not 0.0 < contrast <= 1.0:
            raise ValueError(f'flying start contrast must be in (0, 1], got {contrast}')
        if config.kind == 'mras':
            raise ValueError('flying start needs an estimator with a current innovation '
                             '(rdkf, dkf, ekf, rfo); mras has none')
        speeds = np.asarray(speeds_mech, float)
        if speeds.ndim != 1 or speeds.size == 0 or not np.all(np.isfinite(speeds)):
            raise ValueError('flying start needs a non-empty list of finite candidate speeds')
        self.config = config
        self.window = int(window)
        self.wait = int(wait)
        self.retries = int(retries)
        self.contrast = float(contrast)
        self.forgetting = forgetting
        self.speeds_mech = speeds
        spacing = float(np.min(np.diff(np.sort(speeds)))) if speeds.size > 1 else 0.0
        self.speed_bound = float(np.max(np.abs(speeds))) + max(spacing, 1.0)
        self.retries_used = 0
        self.conclusive = False
        self._finished = False
        self._start(i_s_ab)

    def _start(self, i_s_ab: complex) -> None:
        self.bank: list[AnyEstimator] = []
        for w in self.speeds_mech:
            est = make_estimator(self.config)
            est.reset(i_s_ab)
            est.preset_speed(float(w) * self.config.motor.n_p, hold=True)
            self.bank.append(est)
        self.cost = np.zeros(len(self.bank))
        self.out = np.zeros(len(self.bank), bool)
        self.n = 0                   # samples with the flux established
        self.waited = 0              # samples of this search so far
        self.best = int(np.argmin(np.abs(self.speeds_mech)))

    @property
    def done(self) -> bool:
        """Return whether the search is over."""
        return self._finished

    @property
    def chosen(self) -> AnyEstimator:
        """Return the estimator with the smallest filtered innovation."""
        return self.bank[self.best]

    def in_range(self, w_mech: float) -> bool:
        """Return whether a speed lies in the searched range (one spacing of margin)."""
        return math.isfinite(w_mech) and abs(w_mech) <= self.speed_bound

    def step(self, u_s_ab: complex, i_s_ab: complex) -> Estimate:
        """Step every candidate on the sample; return the best candidate's estimate."""
        lam = self.forgetting
        out = []
        for j, est in enumerate(self.bank):
            e = est.step(u_s_ab, i_s_ab)
            out.append(e)
            if self.out[j]:
                continue
            if not self.in_range(e.w_mech) or e.diverged:
                self.out[j] = True
                self.cost[j] = math.inf
            elif not e.rejected:
                inn = e.innovation.real ** 2 + e.innovation.imag ** 2
                self.cost[j] = lam * self.cost[j] + (inn if math.isfinite(inn) else 1e12)
        if not self.out.all():
            self.best = int(np.argmin(self.cost))
        best = out[self.best]
        self.waited += 1
        if abs(best.psi_r_ab) > self.config.psi_min_wb:
            self.n += 1
        if self.n >= self.window or self.waited >= self.wait:
            self._end(i_s_ab)
        return best

    def _end(self, i_s_ab: complex) -> None:
        live = self.cost[~self.out]
        self.conclusive = bool(
            self.n >= self.window and live.size > 0 and (
                live.size == 1 or self.cost[self.best] <= self.contrast * float(np.median(live))))
        if self.conclusive or self.retries_used >= self.retries:
            self._finished = True
            self.chosen.release_speed()
            return
        self.retries_used += 1
        self._start(i_s_ab)


def run_joined(config: EstimatorConfig, u: np.ndarray, i: np.ndarray, i0: complex,
               speeds_mech: np.ndarray, window: int = 600) -> tuple[EstimateSeries, int]:
    """
    Estimate a record that begins with the machine already running (a recording joined late).

    A flying start on the first samples, then the chosen estimator over the rest, as
    ``estimator_node`` does when it joins a running loop. Returns the estimates (one per
    sample, like ``run``) and the number of samples the search took.
    """
    search = FlyingStart(config, i0, speeds_mech, window)
    u = np.asarray(u, complex)
    i = np.asarray(i, complex)
    head = []
    n = 0
    for a, b in zip(u.tolist(), i.tolist()):
        head.append(search.step(a, b))
        n += 1
        if search.done:
            break
    first = EstimateSeries.stack(head)
    if n == len(u):
        return first, n
    rest = search.chosen.run(u[n:], i[n:])
    return EstimateSeries(*(np.concatenate([a, b]) for a, b in zip(first, rest))), n
