"""
One batch of a sweep: its runs as one compiled batched closed loop, and a row of figures per run.

A run's row holds its number, scenario, estimator label and kind, seed, the swept values
(``p:<key>`` columns), the stability verdict and the speed and flux errors per metric window
(``<window>:<metric>``; the window ``run`` is the whole run after the pre-flux) with the
window's slip bound (the speed error the design R_r must make there), and the wall
time of its batch. The figures are those of :mod:`..sim.metrics` (``speed_error = w_est -
w_true``, mechanical rad/s).
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import numpy as np

from .spec import apply_parameters, Batch, SweepSpec
from ..sim.closed_loop import Run, SimResult, simulate_batch
from ..sim.metrics import error_stats, FLUX_FROM_S, PRE_FLUX_S, slip_bound, stable
from ..sim.scenario import Scenario

__all__ = ['run_batch', 'run_windows', 'METRICS']

# the figures of each window, in column order; the slip bound is the speed error any
# estimator on the design R_r must make there (``metrics.slip_bound``)
METRICS = ('speed_error_mean_rad_s', 'speed_error_rms_rad_s', 'speed_error_max_abs_rad_s',
           'flux_magnitude_error_mean_wb', 'slip_bound_rad_s')


def run_windows(spec: SweepSpec, scenario: Scenario) -> dict[str, tuple[float, float]]:
    """Return the windows of a run: ``run`` (after the pre-flux), then the spec's or scenario's."""
    own = spec.windows if spec.windows is not None else scenario.windows
    return {'run': (min(PRE_FLUX_S, scenario.duration_s / 2), scenario.duration_s + 1e-9),
            **own}


def _window_figures(r: SimResult, t0: float, t1: float, scenario: Scenario) -> dict[str, float]:
    m = (r.t_s >= t0) & (r.t_s < t1)
    out = dict.fromkeys(METRICS, float('nan'))
    out['slip_bound_rad_s'] = slip_bound(r, scenario, t0, t1)
    out.update(error_stats('speed_error', r.w_est[m] - r.w_mech[m]))
    f = m & (r.t_s >= FLUX_FROM_S)
    if f.any():
        out['flux_magnitude_error_mean_wb'] = float(np.mean(np.abs(r.psi_est[f])
                                                            - np.abs(r.psi_r[f])))
    return out


def run_batch(spec: SweepSpec, batch: Batch, scenarios: Mapping[str, Scenario]
              ) -> list[dict[str, Any]]:
    """Run ``batch`` of ``spec`` (``scenarios``: the loaded scenarios by name); one row per run."""
    t0 = time.perf_counter()
    runs, built = [], {}
    for sr in batch.runs:
        kind, overrides = spec.estimators[sr.estimator]
        key = (sr.scenario, tuple((k, v) for k, v in sr.params if not k.startswith('estimator.')))
        if key not in built:
            built[key] = apply_parameters(scenarios[sr.scenario], dict(key[1]))[0]
        est = {k.split('.', 1)[1]: v for k, v in sr.params if k.startswith('estimator.')}
        runs.append(Run(built[key], kind, spec.feedback, sr.seed, {**overrides, **est}))
    results = simulate_batch(runs)
    rows = []
    for sr, run, r in zip(batch.runs, runs, results):
        row: dict[str, Any] = {'run_id': sr.run_id, 'batch_id': batch.batch_id,
                               'scenario': scenarios[sr.scenario].name, 'estimator': sr.estimator,
                               'kind': run.estimator, 'feedback': spec.feedback,
                               'seed': sr.seed}
        row.update({f'p:{k}': v for k, v in sr.params})
        row['stable'] = stable(r)
        row['tripped'] = bool(r.tripped.any())
        row['diverged'] = bool(r.diverged.any())
        for wname, (w0, w1) in run_windows(spec, run.scenario).items():
            row.update({f'{wname}:{k}': v
                        for k, v in _window_figures(r, w0, w1, run.scenario).items()})
        rows.append(row)
    wall = time.perf_counter() - t0
    for row in rows:
        row['batch_wall_s'] = wall
    return rows
