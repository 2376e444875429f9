"""
Figures of merit of a closed-loop run, per run and per time window (docs/paper.md section 9).

Conventions: ``speed_error = w_est - w_true`` (mechanical rad/s); the paper's own figure is the
measured (encoder) minus estimated speed, reported as ``paper_error_*``; tracking is
``w_true - w_ref``. The flux angle error is ``angle(psi_est / psi_true)``.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from .closed_loop import SimResult
from .scenario import Scenario
from ..drive.steady_state import slip_speed_error

__all__ = ['run_metrics', 'window_metrics', 'estimation_errors', 'error_stats', 'settling_time',
           'stable', 'slip_bound', 'PRE_FLUX_S']

FLUX_FROM_S = 0.3          # flux errors are measured once the machine is fluxed
PRE_FLUX_S = 0.5           # the scenarios flux the machine first; run figures start after
FLUX_BAND = (0.5, 2.0)     # a run keeps the true flux within this factor of its reference ...
FLUX_BAND_FROM_S = 0.4     # ... from this time on (the flux loop builds it from t = 0)


def error_stats(prefix: str, e: np.ndarray) -> dict[str, float]:
    """Return ``PREFIX_rms_rad_s``, ``PREFIX_max_abs_rad_s``, ``PREFIX_mean_rad_s`` of ``e``."""
    if e.size == 0:
        return {}
    return {f'{prefix}_rms_rad_s': float(np.sqrt(np.mean(e * e))),
            f'{prefix}_max_abs_rad_s': float(np.max(np.abs(e))),
            f'{prefix}_mean_rad_s': float(np.mean(e))}


def settling_time(t: np.ndarray, w: np.ndarray, w_ref: np.ndarray, t_change: float,
                  band_rad_s: float = 1.0, rel: float = 0.02) -> float:
    """Time (s) after ``t_change`` until ``|w - w_ref|`` stays within the band; inf if never."""
    m = t >= t_change
    if not m.any():
        return float('inf')
    band = np.maximum(band_rad_s, rel * np.abs(w_ref[m]))
    out = np.abs(w[m] - w_ref[m]) > band
    if not out.any():
        return 0.0
    last = np.nonzero(out)[0][-1]
    if last == out.size - 1:
        return float('inf')
    return float(t[m][last + 1] - t_change)


def slip_bound(r: SimResult, scenario: Scenario, t0: float, t1: float) -> float:
    """
    Return the slip bound of run ``r`` of ``scenario`` over ``[t0, t1)``.

    That is the speed error (estimated - true, rad/s) that any estimator on the scenario's
    design R_r must make in steady state against its plant's R_r, at the window's mean torque
    and rotor flux (``steady_state.slip_speed_error``); nan for a window without flux.
    """
    m = (r.t_s >= t0) & (r.t_s < t1)
    psi = float(np.mean(np.abs(r.psi_r[m]))) if m.any() else 0.0
    if not psi > 0.0:
        return float('nan')
    true = scenario.plant_config().motor
    return slip_speed_error(scenario.design_motor().R_r, true.R_r, true.n_p,
                            float(np.mean(r.T_e[m])), psi)


def stable(r: SimResult) -> bool:
    """
    Whether the run stayed under control.

    No trip, finite signals, the machine fluxed (the true rotor flux within
    ``FLUX_BAND`` times the cascade's flux reference, lowered above base speed with field
    weakening, from ``FLUX_BAND_FROM_S`` on: a machine that never
    fluxed, or that an estimator's low flux reading over-fluxed, is not under control), the
    speed tracking the reference at the end (last 0.2 s) within ``5 + 10 %`` of the largest
    reference; for a sensorless run also no divergence flag and the estimate within
    ``10 + 20 %`` of the true speed after the start (for a sensored run the estimator only
    runs alongside).
    """
    scale = float(np.max(np.abs(r.w_ref)))
    run = r.t_s >= PRE_FLUX_S
    tail = r.t_s >= r.t_s[-1] - 0.2
    finite = bool(np.all(np.isfinite(r.w_est)) and np.all(np.isfinite(r.w_mech)))
    since = r.t_s >= FLUX_BAND_FROM_S
    flux = np.abs(r.psi_r[since]) / r.psi_ref[since]
    fluxed = bool(flux.size == 0 or (np.all(flux >= FLUX_BAND[0])
                                     and np.all(flux <= FLUX_BAND[1])))
    ok = finite and fluxed and not r.tripped.any() \
        and np.max(np.abs(r.w_mech[tail] - r.w_ref[tail])) < 5.0 + 0.1 * scale
    if r.feedback == 'sensorless':
        ok = ok and not r.diverged.any() \
            and np.max(np.abs(r.w_est[run] - r.w_mech[run])) < 10.0 + 0.2 * scale
    return bool(ok)


def estimation_errors(t: NDArray, t0: float, t1: float, w_est: NDArray, w_encoder: NDArray,
                      i_meas: NDArray, i_est: NDArray, psi_est: NDArray,
                      w_true: NDArray | None = None, psi_true: NDArray | None = None,
                      w_ref: NDArray | None = None) -> dict[str, float]:
    """
    Speed, flux and current errors of an estimate over ``[t0, t1)``.

    Against the encoder always; against the true speed and flux when given (a simulation, a
    bag with the truth); the tracking error of the true speed when ``w_ref`` is given too.
    """
    m = (t >= t0) & (t < t1)
    out: dict[str, float] = {'t0_s': t0, 't1_s': t1}
    if w_true is not None:
        out.update(error_stats('speed_error', w_est[m] - w_true[m]))
    out.update(error_stats('speed_error_vs_encoder', w_est[m] - w_encoder[m]))
    if w_true is not None and w_ref is not None:
        out.update(error_stats('tracking_error', w_true[m] - w_ref[m]))
    paper = w_encoder[m] - w_est[m]
    if paper.size:
        out.update({'paper_error_min_rad_s': float(np.min(paper)),
                    'paper_error_max_rad_s': float(np.max(paper)),
                    'paper_error_mean_rad_s': float(np.mean(paper))})
    f = m & (t >= FLUX_FROM_S)
    if psi_true is not None and f.any():
        dpsi = np.abs(psi_est[f]) - np.abs(psi_true[f])
        ang = np.angle(psi_est[f] / np.where(np.abs(psi_true[f]) > 1e-9, psi_true[f], 1.0))
        out.update({'flux_magnitude_error_rms_wb': float(np.sqrt(np.mean(dpsi ** 2))),
                    'flux_magnitude_error_mean_wb': float(np.mean(dpsi)),
                    'flux_angle_error_rms_rad': float(np.sqrt(np.mean(ang ** 2))),
                    'flux_angle_error_max_abs_rad': float(np.max(np.abs(ang)))})
    di = i_meas[m] - i_est[m]
    if di.size:
        out['current_estimation_error_rms_a'] = float(np.sqrt(np.mean(np.abs(di) ** 2)))
    return out


def window_metrics(r: SimResult, t0: float, t1: float) -> dict[str, float]:
    """Speed, tracking, flux and current errors of a simulated run over ``[t0, t1)``."""
    return estimation_errors(r.t_s, t0, t1, r.w_est, r.w_encoder, r.i_meas, r.i_est, r.psi_est,
                             w_true=r.w_mech, psi_true=r.psi_r, w_ref=r.w_ref)


def _load_steps(r: SimResult) -> list[float]:
    d = np.diff(r.T_L)
    jumps = np.nonzero(np.abs(d) > 0.5)[0]
    steps = []
    for j in jumps:
        t = float(r.t_s[j + 1])
        if not steps or t - steps[-1] > 0.05:
            steps.append(t)
    return steps


def run_metrics(r: SimResult, windows: Mapping[str, tuple[float, float]] | None = None
                ) -> dict[str, Any]:
    """Whole-run figures (after the pre-flux), per-window figures, transients, stability."""
    start = min(PRE_FLUX_S, float(r.t_s[-1]) / 2)
    out: dict[str, Any] = window_metrics(r, start, float(r.t_s[-1]) + 1e-9)
    out['stable'] = stable(r)
    out['diverged'] = bool(r.diverged.any())
    out['tripped'] = bool(r.tripped.any())
    out['current_limited_fraction'] = float(np.mean(r.limited))
    out['max_current_a'] = float(np.max(np.abs(r.i_true)))
    n = r.t_s.size
    out['compute_us_per_sample'] = r.wall_s / n * 1e6
    out['realtime_factor'] = float(r.t_s[-1]) / r.wall_s if r.wall_s > 0 else float('inf')
    # transients: settling after each change of the reference's slope, dip after load steps
    dref = np.diff(r.w_ref)
    kinks = np.nonzero(np.abs(np.diff(np.sign(np.round(dref, 9)))) > 0)[0]
    changes = sorted({float(r.t_s[k + 1]) for k in kinks})
    out['settling_times_s'] = {f'{t:.3f}': settling_time(r.t_s, r.w_mech, r.w_ref, t)
                               for t in changes if t > 0.4}
    dips = {}
    for t in _load_steps(r):
        m = (r.t_s >= t) & (r.t_s < t + 1.0)
        e = r.w_mech[m] - r.w_ref[m]
        if e.size:
            k = int(np.argmax(np.abs(e)))
            dips[f'{t:.3f}'] = {'dip_rad_s': float(e[k]),
                                'recovery_s': settling_time(r.t_s, r.w_mech, r.w_ref, t)}
    out['load_steps'] = dips
    out['windows'] = {name: window_metrics(r, t0, t1)
                      for name, (t0, t1) in (windows or {}).items()}
    return out
