"""
Closed-loop simulation in one process: plant + sensors + estimator + PI cascade at 12 kHz.

Per period ``k`` (the package's sample timing, :mod:`.plant`): the controller computes ``u_k``
from the feedback at ``k`` and the measured current ``i_k``; the plant applies it and is
measured at ``k+1``; the estimator takes ``(u_k, i_{k+1})``. Sensorless feedback is the
estimator's speed and flux; sensored feedback the encoder's PLL speed and a current-model flux
(the estimator still runs alongside, so its errors are recorded in both modes). Deterministic
for a seed. ``simulate_batch`` runs many scenario / estimator / feedback combinations as numpy
arrays, the same numbers as one ``simulate`` each.
"""

from __future__ import annotations

import time
from typing import Callable, NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray

from .scenario import Scenario
from ..control.controller import (ARRAY_OPS, cascade_step, ControllerGains, current_model_step,
                                  CurrentModelFlux, PICascade)
from ..drive.batch_plant import BatchPlant
from ..drive.plant import DrivePlant
from ..estimation.batch_estimator import BatchEstimator
from ..estimation.estimators import make_estimator

__all__ = ['SimResult', 'simulate', 'simulate_batch', 'Run']

ProgressFn = Callable[[int, int], None]


class SimResult(NamedTuple):
    """Signals of one closed-loop run, one row per sample ``k = 1..N`` (SI units)."""

    t_s: NDArray[np.float64]
    w_ref: NDArray[np.float64]           # reference, mechanical rad/s
    w_mech: NDArray[np.float64]          # true speed
    w_encoder: NDArray[np.float64]       # encoder PLL speed
    w_est: NDArray[np.float64]           # estimator's mechanical speed
    psi_r: NDArray[np.complex128]        # true rotor flux (Wb)
    psi_est: NDArray[np.complex128]      # estimated rotor flux
    i_meas: NDArray[np.complex128]       # measured stator current (A)
    i_est: NDArray[np.complex128]        # estimated stator current
    i_true: NDArray[np.complex128]       # true stator current
    u_cmd: NDArray[np.complex128]        # voltage command that led to this sample (V)
    T_e: NDArray[np.float64]             # electromagnetic torque (N m)
    T_L: NDArray[np.float64]             # load torque (N m)
    i_d_ref: NDArray[np.float64]
    i_q_ref: NDArray[np.float64]
    limited: NDArray[np.bool_]           # speed loop at the current limit
    diverged: NDArray[np.bool_]
    tripped: NDArray[np.bool_]
    wall_s: float                        # wall time of the loop (s)
    feedback: str = 'sensorless'         # what closed the loop
    theta_mech: NDArray | None = None    # true rotor angle (rad)
    encoder_angle: NDArray | None = None  # encoder angle (rad)
    sample0: tuple | None = None         # sample 0: (i_meas, encoder angle, encoder speed)
    flux_reference_wb: float = 0.5       # the controller's rotor-flux reference (Wb)


class Run(NamedTuple):
    """One member of a batch: scenario, estimator kind, feedback and seed."""

    scenario: Scenario
    estimator: str = 'rdkf'
    feedback: str = 'sensorless'
    seed: int | None = None


def _n_samples(scenario: Scenario, T_s: float) -> int:
    return int(round(scenario.duration_s / T_s))


def simulate(scenario: Scenario, estimator: str = 'rdkf', feedback: str = 'sensorless',
             seed: int | None = None, progress: ProgressFn | None = None,
             estimator_overrides: dict | None = None) -> SimResult:
    """Run one scenario in closed loop; ``estimator`` is a kind ('rdkf', 'dkf', 'ekf', ...)."""
    plant_cfg = scenario.plant_config()
    rng = np.random.default_rng(scenario.seed if seed is None else seed)
    plant = DrivePlant(plant_cfg, rng)
    est_cfg = scenario.estimator_config(estimator, **(estimator_overrides or {}))
    est = make_estimator(est_cfg)
    ctrl = PICascade(scenario.controller_config(feedback))
    flux_model = CurrentModelFlux(ctrl.config.motor, plant_cfg.T_s)
    T_s = plant_cfg.T_s
    n = _n_samples(scenario, T_s)
    ref = scenario.speed_reference
    s = plant.sample
    est.reset(s.i_s_ab_meas)
    w_fb, psi_fb = 0.0, 0j
    rf = np.empty((n, 9))
    rc = np.empty((n, 7), complex)
    rb = np.empty((n, 3), bool)
    ang = np.empty((n, 2))
    sample0 = (s.i_s_ab_meas, s.encoder_angle, s.encoder_speed)
    sensored = feedback == 'sensored'
    t0 = time.perf_counter()
    for k in range(n):
        t = k * T_s
        w_ref = ref(t)
        i_k = s.i_s_ab_meas
        if sensored:
            psi_fb = flux_model.psi
            w_fb = s.encoder_speed
        u = ctrl.step(w_ref, w_fb, psi_fb, i_k)
        if sensored:
            flux_model.step(i_k, s.encoder_speed)
        s = plant.step(u)
        e = est.step(u, s.i_s_ab_meas)
        if not sensored:
            w_fb, psi_fb = e.w_mech, e.psi_r_ab
        rf[k] = (s.t_s, w_ref, s.w_mech, s.encoder_speed, e.w_mech, s.T_e, s.T_L,
                 ctrl.i_d_ref, ctrl.i_q_ref)
        rc[k] = (s.psi_r, e.psi_r_ab, s.i_s_ab_meas, e.i_s_ab, s.i_s, u, 0j)
        rb[k] = (ctrl.limited, e.diverged, s.tripped)
        ang[k] = (s.theta_mech, s.encoder_angle)
        if progress is not None and k % 6000 == 0:
            progress(k, n)
    wall = time.perf_counter() - t0
    if progress is not None:
        progress(n, n)
    return SimResult(t_s=rf[:, 0], w_ref=rf[:, 1], w_mech=rf[:, 2], w_encoder=rf[:, 3],
                     w_est=rf[:, 4], psi_r=rc[:, 0], psi_est=rc[:, 1], i_meas=rc[:, 2],
                     i_est=rc[:, 3], i_true=rc[:, 4], u_cmd=rc[:, 5], T_e=rf[:, 5],
                     T_L=rf[:, 6], i_d_ref=rf[:, 7], i_q_ref=rf[:, 8], limited=rb[:, 0],
                     diverged=rb[:, 1], tripped=rb[:, 2], wall_s=wall, feedback=feedback,
                     theta_mech=ang[:, 0], encoder_angle=ang[:, 1], sample0=sample0,
                     flux_reference_wb=ctrl.config.flux_reference_wb)


def _stack_gains(gains: Sequence[ControllerGains]) -> ControllerGains:
    return ControllerGains(**{f: np.array([getattr(g, f) for g in gains])
                              for f in ControllerGains.__dataclass_fields__})


def _current_models(ctrl_cfgs: Sequence, T_s: float) -> tuple[NDArray, NDArray, NDArray]:
    """Return the current models' ``1/T_r``, ``L_m/T_r`` and pole pairs, one per run."""
    mods = [CurrentModelFlux(c.motor, T_s) for c in ctrl_cfgs]
    return (np.array([m.inv_T_r for m in mods]), np.array([m.L_m_over_T_r for m in mods]),
            np.array([m.n_p for m in mods], dtype=float))


def _reference_table(runs: Sequence[Run], T_s: float, n: int) -> tuple[NDArray, NDArray]:
    """Return the speed references, one row per distinct profile, and each run's row."""
    profiles: list = []
    index = []
    for r in runs:
        if r.scenario.speed_reference not in profiles:
            profiles.append(r.scenario.speed_reference)
        index.append(profiles.index(r.scenario.speed_reference))
    return np.array([[p(k * T_s) for k in range(n)] for p in profiles]), np.array(index)


def simulate_batch(runs: Sequence[Run], progress: ProgressFn | None = None,
                   record: bool = True) -> list[SimResult] | float:
    """
    Run many closed loops at once (kinds 'rdkf'/'dkf'); one :class:`SimResult` per run.

    All runs share the control period and the duration. With ``record=False`` nothing is
    stored and the wall time (s) is returned (benchmarks).
    """
    if not runs:
        raise ValueError('simulate_batch: no runs')
    durations = {r.scenario.duration_s for r in runs}
    if len(durations) != 1:
        raise ValueError(f'simulate_batch: runs must share duration_s, got {sorted(durations)}')
    B = len(runs)
    plant_cfgs = [r.scenario.plant_config() for r in runs]
    rngs = [np.random.default_rng(r.scenario.seed if r.seed is None else r.seed) for r in runs]
    plant = BatchPlant(plant_cfgs, rngs)
    est = BatchEstimator([r.scenario.estimator_config(r.estimator) for r in runs])
    ctrl_cfgs = [r.scenario.controller_config(r.feedback) for r in runs]
    g = _stack_gains([ControllerGains.design(c) for c in ctrl_cfgs])
    sensored = np.array([r.feedback == 'sensored' for r in runs])
    fm_inv_T_r, fm_gain, fm_n_p = _current_models(ctrl_cfgs, plant.T_s)
    T_s = plant.T_s
    n = int(round(durations.pop() / T_s))
    ref_table, index = _reference_table(runs, T_s, n)
    s = plant.sample
    est.reset(s.i_s_ab_meas)
    state = [np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B), np.ones(B, complex)]
    w_fb = np.zeros(B)
    psi_fb = np.zeros(B, complex)
    psi_model = np.zeros(B, complex)
    if record:
        rf = np.empty((n, 9, B))
        rc = np.empty((n, 6, B), complex)
        rb = np.empty((n, 3, B), bool)
    t0 = time.perf_counter()
    for k in range(n):
        w_ref = ref_table[index, k]
        i_k = s.i_s_ab_meas
        enc = s.encoder_speed
        w_use = np.where(sensored, enc, w_fb)
        psi_use = np.where(sensored, psi_model, psi_fb)
        u, i_d_ref, i_q_ref, limited = cascade_step(g, state, w_ref, w_use, psi_use, i_k,
                                                    ARRAY_OPS)
        psi_model = current_model_step(psi_model, i_k, fm_n_p * enc, T_s, fm_inv_T_r, fm_gain,
                                       np.exp)
        s = plant.step(u)
        psi_e, i_e, _, w_m, _, _, _, _, _, diverged, _ = est.step(u, s.i_s_ab_meas)
        w_fb, psi_fb = w_m, psi_e
        if record:
            rf[k] = (np.full(B, s.t_s), w_ref, s.w_mech, s.encoder_speed, w_m, s.T_e, s.T_L,
                     i_d_ref, i_q_ref)
            rc[k] = (s.psi_r, psi_e, s.i_s_ab_meas, i_e, s.i_s, u)
            rb[k] = (limited, diverged, s.tripped)
        if progress is not None and k % 6000 == 0:
            progress(k, n)
    wall = time.perf_counter() - t0
    if progress is not None:
        progress(n, n)
    if not record:
        return wall
    return _batch_results(rf, rc, rb, wall, runs, ctrl_cfgs)


def _batch_results(rf: NDArray, rc: NDArray, rb: NDArray, wall: float, runs: Sequence[Run],
                   ctrl_cfgs: Sequence) -> list[SimResult]:
    """Split the recorded batch arrays (sample, signal, run) into one result per run."""
    B = len(runs)
    return [SimResult(t_s=rf[:, 0, j], w_ref=rf[:, 1, j], w_mech=rf[:, 2, j],
                      w_encoder=rf[:, 3, j], w_est=rf[:, 4, j], psi_r=rc[:, 0, j],
                      psi_est=rc[:, 1, j], i_meas=rc[:, 2, j], i_est=rc[:, 3, j],
                      i_true=rc[:, 4, j], u_cmd=rc[:, 5, j], T_e=rf[:, 5, j], T_L=rf[:, 6, j],
                      i_d_ref=rf[:, 7, j], i_q_ref=rf[:, 8, j], limited=rb[:, 0, j],
                      diverged=rb[:, 1, j], tripped=rb[:, 2, j], wall_s=wall / B,
                      feedback=runs[j].feedback,
                      flux_reference_wb=ctrl_cfgs[j].flux_reference_wb)
            for j in range(B)]
