"""
Tuning an estimator kind's free parameters, the same way for every kind (``imdrive-tune``).

Each kind has a search space (:data:`SPACES`): its Kalman noise and initial covariances, its
TLS step and scale, the EKF's covariances, the MRAS PI, the observer's gain and speed pole, and
with ``rs_adaptation`` the R_s law's time constant. Every parameter is searched on a log scale
between stated bounds. The cost of a parameter set (:func:`cost`) is the mean over a set of
closed-loop runs of the speed-error rms after the pre-flux (mechanical rad/s, capped at
:data:`UNSTABLE_COST`), an unstable run (``metrics.stable``) counting :data:`UNSTABLE_COST`.

The training set (:func:`training_runs`) is the paper's five scenarios (the detuned step among
them) on the nominal plant and on plants drawn from the mismatch box (R_s +-20 %, R_r +-30 %,
L_m +-10 %, uniform), over a few noise seeds, cut to a common length so that they run as one
batch of the compiled closed loop (3 s keeps the detuned step's transient). The held-out set
(:func:`held_out_runs`) is what the tuner never sees: the other scenarios at full length (the
zero crossing and regeneration under rated load, 150 rad/s under 5 N m, 3 rad/s under 4 N m) on
other draws and seeds.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

from .sim.closed_loop import Run, simulate_batch
from .sim.metrics import PRE_FLUX_S, stable
from .sim.robustness import MISMATCH_CUBE
from .sim.scenario import Scenario

__all__ = ['TunedParameter', 'SPACES', 'UNSTABLE_COST', 'TRAINING_SCENARIOS',
           'HELD_OUT_SCENARIOS', 'space', 'training_runs', 'held_out_runs', 'cost',
           'to_overrides', 'to_unit']

UNSTABLE_COST = 20.0          # rad/s: an unstable run's cost, and the cap of a stable one's


class TunedParameter(NamedTuple):
    """A configuration field searched on a log scale in ``[low, high]``."""

    field: str
    low: float
    high: float


_KALMAN = (TunedParameter('q_current', 1e-4, 1.0), TunedParameter('q_flux', 1e-5, 1e-1),
           TunedParameter('p0', 1.0, 1e3), TunedParameter('tls_mu', 5e-3, 0.5),
           TunedParameter('tls_scale_rad_s', 30.0, 3000.0))
SPACES: dict[str, tuple[TunedParameter, ...]] = {
    'rdkf': _KALMAN,
    'dkf': _KALMAN,
    'ekf': (TunedParameter('ekf_q_current', 1e-4, 1.0), TunedParameter('ekf_q_flux', 1e-8, 1e-2),
            TunedParameter('ekf_q_speed', 1e-2, 1e2), TunedParameter('ekf_r', 1e-4, 1.0),
            TunedParameter('ekf_p0_speed', 1.0, 1e4)),
    'mras': (TunedParameter('mras_kp', 10.0, 1e4), TunedParameter('mras_ki', 1e2, 1e6),
             TunedParameter('mras_cutoff_rad_s', 0.5, 50.0)),
    'rfo': (TunedParameter('rfo_zeta', 0.02, 2.0),
            TunedParameter('rfo_speed_bandwidth_hz', 5.0, 300.0)),
}
_RS = TunedParameter('rs_adaptation_time_s', 0.02, 5.0)

TRAINING_SCENARIOS = ('paper-trapezoid', 'paper-load', 'paper-low-speed',
                      'paper-low-speed-load', 'paper-step-detuned')
HELD_OUT_SCENARIOS = ('stress-zero-crossing', 'stress-low-speed-regen',
                      'corner-high-speed-load', 'corner-low-speed-load')


def space(kind: str, rs_adaptation: bool = False) -> tuple[TunedParameter, ...]:
    """Return the search space of ``kind`` (with the R_s law's time constant when adapting)."""
    if kind not in SPACES:
        raise ValueError(f'no search space for kind {kind!r}; tunable: {sorted(SPACES)}')
    if rs_adaptation and kind not in ('rdkf', 'dkf', 'rfo'):
        raise ValueError(f'kind {kind!r} has no R_s adaptation')
    return SPACES[kind] + ((_RS,) if rs_adaptation else ())


def to_overrides(params: Sequence[TunedParameter], unit: Sequence[float]) -> dict[str, float]:
    """Map a point of the unit cube to configuration values (log scale)."""
    out = {}
    for p, x in zip(params, unit):
        x = min(max(float(x), 0.0), 1.0)
        out[p.field] = float(math.exp(math.log(p.low) + x * (math.log(p.high) - math.log(p.low))))
    return out


def to_unit(params: Sequence[TunedParameter], values: dict[str, float]) -> list[float]:
    """Map configuration values into the unit cube (clipped to the bounds)."""
    return [min(max((math.log(values[p.field]) - math.log(p.low))
                    / (math.log(p.high) - math.log(p.low)), 0.0), 1.0) for p in params]


def _draws(n: int, seed: int) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    return [{k: float(rng.uniform(-v, v)) for k, v in sorted(MISMATCH_CUBE.items())}
            for _ in range(n)]


def training_runs(load: Callable[[str], Scenario], draws: int = 3, seeds: Sequence[int] = (0,),
                  duration_s: float = 3.0, draw_seed: int = 1) -> list[Scenario]:
    """
    Return the training set: the training scenarios cut to ``duration_s``.

    Each on the nominal plant and on ``draws`` plants of the mismatch box, once per seed (the
    scenario's ``seed``).
    """
    cut = [dataclasses.replace(sc, duration_s=min(duration_s, sc.duration_s), windows={})
           for sc in map(load, TRAINING_SCENARIOS)]
    return _on_plants(cut, [{}] + _draws(draws, draw_seed), seeds)


def held_out_runs(load: Callable[[str], Scenario], draws: int = 3, seeds: Sequence[int] = (7,),
                  draw_seed: int = 99) -> list[Scenario]:
    """Return the held-out set: other scenarios at full length, other draws and seeds."""
    return _on_plants([load(n) for n in HELD_OUT_SCENARIOS], [{}] + _draws(draws, draw_seed),
                      seeds)


def _on_plants(scenarios: Sequence[Scenario], plants: Sequence[dict[str, float]],
               seeds: Sequence[int]) -> list[Scenario]:
    """Return every scenario on every plant deviation (over its own), once per seed."""
    return [dataclasses.replace(sc, plant_deviations={**sc.plant_deviations, **dev}, seed=seed)
            for sc in scenarios for dev in plants for seed in seeds]


def cost(kind: str, overrides: dict[str, Any], runs: Sequence[Scenario]) -> dict[str, Any]:
    """
    Simulate ``runs`` with ``kind`` and ``overrides``; return the cost and its parts.

    Runs of one length go as one batch. ``{'cost', 'unstable', 'rms'}``: the mean cost (rad/s),
    the number of unstable runs and each run's speed-error rms after the pre-flux.
    """
    by_length: dict[float, list[int]] = {}
    for n, sc in enumerate(runs):
        by_length.setdefault(sc.duration_s, []).append(n)
    rms = [math.nan] * len(runs)
    ok = [False] * len(runs)
    for members in by_length.values():
        results = simulate_batch([Run(runs[n], kind, 'sensorless', runs[n].seed, overrides)
                                  for n in members])
        for n, r in zip(members, results):
            after = r.t_s >= min(PRE_FLUX_S, runs[n].duration_s / 2)
            e = r.w_est[after] - r.w_mech[after]
            rms[n] = float(np.sqrt(np.mean(e * e))) if e.size else math.nan
            ok[n] = stable(r) and math.isfinite(rms[n])
    each = [min(x, UNSTABLE_COST) if good else UNSTABLE_COST for x, good in zip(rms, ok)]
    return {'cost': float(np.mean(each)), 'unstable': int(sum(not g for g in ok)),
            'rms': rms}
