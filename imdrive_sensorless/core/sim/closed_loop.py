"""
Closed-loop simulation in one process: plant + sensors + estimator + PI cascade at 12 kHz.

Per period ``k`` (the package's sample timing, :mod:`.plant`): the controller computes ``u_k``
from the feedback at ``k`` and the measured current ``i_k``; the plant applies it and is
measured at ``k+1``; the estimator takes ``(u_k, i_{k+1})``, ``u_k`` what it is told the inverter
applied: by default the reference the inverter executed (the command; zero with its gates off)
through the dead-time and device-drop compensation (``compensated_voltage`` on the scenario's
design inverter and the current ``i_k``), or the applied voltage itself
(``estimator.voltage: applied``). Sensorless feedback is the
estimator's speed and flux; sensored feedback the encoder's PLL speed and a current-model flux
(the estimator still runs alongside, so its errors are recorded in both modes). Deterministic
for a seed. ``simulate_batch`` runs many scenario / estimator / feedback combinations in
parallel, the same numbers as one ``simulate`` each.

Every estimator but the optimal-lambda RDKF is a kernel (DKF/RDKF + TLS/RLS, EKF, MRAS): a run
is then one compiled loop (:func:`_loop`) over the plant's, the cascade's and the estimator's
kernels, called in chunks between the sensor-noise refills and the progress reports; the
optimal-lambda RDKF runs the same period from Python (:func:`_python_loop`).
"""

from __future__ import annotations

import time
from typing import Callable, NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray

from .scenario import Scenario
from ..control.controller import (C, cascade_bus, cascade_step, ControllerGains,
                                  current_model_step, CurrentModelFlux, N_CTRL_STATE, PICascade)
from ..drive import plant_step as P
from ..drive.batch_plant import BatchPlant
from ..drive.inverter import bus_error_voltage, compensated_voltage
from ..drive.plant import DrivePlant
from ..estimation.estimator import E_DIVERGED, E_I_S_AB, E_PSI_R_AB, E_W_MECH
from ..estimation.factory import make_estimator
from ..estimation.kernel_kinds import estimator_step, kind_of
from ..jit import kernel, layout, parallel_kernel, prange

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
    psi_ref: NDArray[np.float64]         # the cascade's rotor-flux reference (Wb)
    limited: NDArray[np.bool_]           # speed loop at the current limit
    diverged: NDArray[np.bool_]
    tripped: NDArray[np.bool_]
    wall_s: float                        # wall time of the loop (s)
    feedback: str = 'sensorless'         # what closed the loop
    theta_mech: NDArray | None = None    # true rotor angle (rad)
    encoder_angle: NDArray | None = None  # encoder angle (rad)
    sample0: tuple | None = None         # sample 0: (i_meas, encoder angle, encoder speed,
    #                                        measured bus, true bus)
    flux_reference_wb: float = 0.5       # the controller's rated flux reference (Wb)
    u_applied: NDArray | None = None     # voltage the inverter applied over that period (V)
    u_est: NDArray | None = None         # voltage the estimator was fed for it (V)
    u_dc: NDArray | None = None          # true DC-bus voltage (V; the ideal bus: V_dc)
    u_dc_meas: NDArray | None = None     # measured DC-bus voltage (V)
    i_choke: NDArray | None = None       # DC choke current (A)
    i_dc: NDArray | None = None          # inverter's DC current over that period (A)
    dc_link: bool = False                # the plant had a DC link (plant.dc_link)


class Run(NamedTuple):
    """One member of a batch: scenario, estimator kind, feedback, seed, estimator overrides."""

    scenario: Scenario
    estimator: str = 'rdkf'
    feedback: str = 'sensorless'
    seed: int | None = None
    estimator_overrides: dict | None = None


def _n_samples(scenario: Scenario, T_s: float) -> int:
    return int(round(scenario.duration_s / T_s))


PROGRESS_EVERY = 6000          # samples between progress reports (0.5 s at 12 kHz)


def simulate(scenario: Scenario, estimator: str = 'rdkf', feedback: str = 'sensorless',
             seed: int | None = None, progress: ProgressFn | None = None,
             estimator_overrides: dict | None = None,
             on_chunk: Callable[[SimResult, int, int], None] | None = None,
             chunk: int = PROGRESS_EVERY) -> SimResult:
    """
    Run one scenario in closed loop; ``estimator`` is a kind ('rdkf', 'dkf', 'ekf', ...).

    The loop runs in chunks of at most ``chunk`` samples; after each, ``on_chunk(r, k0, k1)``
    (when given) sees the result so far, rows ``k0 .. k1 - 1`` new (a live view).
    """
    plant_cfg = scenario.plant_config()
    rng = np.random.default_rng(scenario.seed if seed is None else seed)
    plant = DrivePlant(plant_cfg, rng)
    est_cfg = scenario.estimator_config(estimator, **(estimator_overrides or {}))
    est = make_estimator(est_cfg)
    ctrl = PICascade(scenario.controller_config(feedback))
    flux_model = CurrentModelFlux(ctrl.config.motor, plant_cfg.T_s)
    T_s = plant_cfg.T_s
    n = _n_samples(scenario, T_s)
    s = plant.sample
    est.reset(s.i_s_ab_meas)
    rec = _Record(n)
    sample0 = (s.i_s_ab_meas, s.encoder_angle, s.encoder_speed, s.u_dc_meas, s.u_dc)
    w_ref = np.array([scenario.speed_reference(k * T_s) for k in range(n)])
    # feedback state: w_fb, psi_fb, the current model's psi (complex as two slots)
    fb = np.zeros(5)
    model = _models([scenario], [ctrl.config], [feedback], T_s)[0]
    compiled = getattr(est, 'kernel_arrays', None)
    dc = plant_cfg.dc_link is not None
    t0 = time.perf_counter()
    for k0, k1 in _chunks(n, progress, plant, chunk):
        if compiled is not None:
            _loop(kind_of(est), *plant.kernel_arrays, *compiled, *ctrl.kernel_arrays, model,
                  fb, w_ref, k0, k1, *rec.arrays, True)
        else:
            _python_loop(plant, est, ctrl, flux_model, model, fb, w_ref, k0, k1, rec)
        if on_chunk is not None:
            on_chunk(_result(*rec.arrays, time.perf_counter() - t0, feedback,
                             ctrl.config.flux_reference_wb, sample0, dc), k0, k1)
    wall = time.perf_counter() - t0
    if progress is not None:
        progress(n, n)
    return _result(*rec.arrays, wall, feedback, ctrl.config.flux_reference_wb, sample0, dc)


# the recorded columns, named as the SimResult fields they become, by the array that holds them
REAL, _N_REAL = layout('RealColumns',
                       't_s w_ref w_mech w_encoder w_est T_e T_L i_d_ref i_q_ref psi_ref '
                       'u_dc u_dc_meas i_choke i_dc')
CPLX, _N_CPLX = layout('ComplexColumns', 'psi_r psi_est i_meas i_est i_true u_cmd u_applied u_est')
FLAG, _N_FLAG = layout('FlagColumns', 'limited diverged tripped')
ANGLE, _N_ANGLE = layout('AngleColumns', 'theta_mech encoder_angle')
# a run's model row (_models): the controller's current model, then the estimator's voltage
MODEL, _ = layout('ModelRow', 'n_p T_s inv_T_r gain sensored sensed e_dt band bus tdf vdc')


def _columns(a: NDArray, columns: tuple) -> dict:
    return {name: a[..., j] for name, j in columns._asdict().items()}


def _result(rf: NDArray, rc: NDArray, rb: NDArray, ang: NDArray, wall: float, feedback: str,
            flux_reference_wb: float, sample0: tuple | None = None,
            dc_link: bool = False) -> SimResult:
    """Return the :class:`SimResult` of one run's recorded arrays (:class:`_Record`)."""
    return SimResult(**_columns(rf, REAL), **_columns(rc, CPLX), **_columns(rb, FLAG),
                     **_columns(ang, ANGLE), wall_s=wall, feedback=feedback, sample0=sample0,
                     flux_reference_wb=flux_reference_wb, dc_link=dc_link)


class _Record:
    """The recorded signals of a run (of each run of a batch): reals, complexes, flags, angles."""

    def __init__(self, n: int, B: int | None = None) -> None:
        head = () if B is None else (B,)
        self.arrays = (np.zeros(head + (n, _N_REAL)), np.zeros(head + (n, _N_CPLX), complex),
                       np.zeros(head + (n, _N_FLAG), bool), np.zeros(head + (n, _N_ANGLE)))


def _chunks(n: int, progress: ProgressFn | None, plant: DrivePlant | BatchPlant,
            every: int = PROGRESS_EVERY):
    """
    Yield ``(k0, k1)``: the samples the plant's noise block lasts, split every ``every``.

    Progress is reported at those splits. The noise is drawn before each chunk (the compiled
    loop cannot call the generator).
    """
    k = 0
    while k < n:
        if progress is not None and k % every == 0:
            progress(k, n)
        k1 = min(n, k + plant.draw_noise(), (k // every + 1) * every)
        yield k, k1
        k = k1


@kernel
def _estimator_voltage(model, u, i_k, u_applied, off, u_dc):
    """
    Return what the estimator is told period ``k`` applied (``model``: :func:`_models`).

    The applied voltage (sensed), or the reference the inverter executed (the command, zero
    with its gates ``off``) through the compensation, as ``estimator_node`` computes it; with a
    DC link its dead-time part scales with the bus ``u_dc`` measured at ``k``
    (``VoltageInput.error_at``).
    """
    if model[MODEL.sensed] > 0.5:
        return u_applied
    e_dt = model[MODEL.e_dt]
    if model[MODEL.bus] > 0.5:
        e_dt = bus_error_voltage(e_dt, model[MODEL.tdf], u_dc, model[MODEL.vdc])
    return compensated_voltage(0j if off else u, i_k, e_dt, model[MODEL.band])


@kernel
def _loop(kind, ps, pc, times, torques, noise, ep, es, eh, g, cs, model, fb, w_ref, k0, k1, rf,
          rc, rb, ang, record):
    """
    Run samples ``k0 .. k1 - 1`` of a closed loop, compiled; the noise block must last them.

    ``ps .. noise`` are the plant's arrays (:mod:`..drive.plant_step`), ``ep, es, eh`` the
    estimator's, whose kernel is number ``kind`` (:mod:`..estimation.kernel_kinds`), ``g, cs``
    the cascade's gains and integrators; ``model`` is ``(n_p, T_s, 1/T_r, L_m/T_r,
    sensored)`` of the current model and the estimator's voltage input (:func:`_models`), ``fb``
    the feedback carried between chunks. With
    ``record``, rows ``k`` of ``rf, rc, rb, ang`` get sample ``k + 1``.
    """
    n_p, T_s, inv_T_r = model[MODEL.n_p], model[MODEL.T_s], model[MODEL.inv_T_r]
    gain, sensored = model[MODEL.gain], model[MODEL.sensored] > 0.5
    w_fb, psi_fb, psi_m = fb[0], complex(fb[1], fb[2]), complex(fb[3], fb[4])
    for k in range(k0, k1):
        i_k = complex(ps[P.S.IAB_RE], ps[P.S.IAB_IM])
        enc = ps[P.S.W_EST]
        if sensored:
            psi_fb, w_fb = psi_m, enc
        u_dc = ps[P.S.UDCM]
        if model[MODEL.bus] > 0.5:
            cascade_bus(g, u_dc)
        u, i_d_ref, i_q_ref, limited = cascade_step(g, cs, cs, w_ref[k], w_fb, psi_fb, i_k)
        if sensored:
            psi_m = current_model_step(psi_m, i_k, n_p * enc, T_s, inv_T_r, gain)
        off = ps[P.S.TRIPPED] > 0.5
        P.plant_step(ps, pc, times, torques, noise, u)
        i_meas = complex(ps[P.S.IAB_RE], ps[P.S.IAB_IM])
        u_app = complex(ps[P.S.U_RE], ps[P.S.U_IM])
        u_e = _estimator_voltage(model, u, i_k, u_app, off, u_dc)
        e = estimator_step(kind, ep, es, eh, u_e, i_meas)
        if not sensored:
            w_fb, psi_fb = e[E_W_MECH], e[E_PSI_R_AB]
        if not record:
            continue
        rf[k, REAL.t_s], rf[k, REAL.w_ref] = ps[P.S.K] * T_s, w_ref[k]
        rf[k, REAL.w_mech], rf[k, REAL.w_encoder] = ps[P.S.W], ps[P.S.W_EST]
        rf[k, REAL.w_est], rf[k, REAL.T_e], rf[k, REAL.T_L] = e[E_W_MECH], ps[P.S.TE], ps[P.S.TL]
        rf[k, REAL.i_d_ref], rf[k, REAL.i_q_ref] = i_d_ref, i_q_ref
        rf[k, REAL.psi_ref] = cs[C.PSI_CMD]
        rf[k, REAL.u_dc], rf[k, REAL.u_dc_meas] = ps[P.S.UDC], ps[P.S.UDCM]
        rf[k, REAL.i_choke], rf[k, REAL.i_dc] = ps[P.S.IL], ps[P.S.IDC]
        rc[k, CPLX.psi_r] = complex(ps[P.S.PSI_RE], ps[P.S.PSI_IM])
        rc[k, CPLX.psi_est], rc[k, CPLX.i_meas], rc[k, CPLX.i_est] = e[E_PSI_R_AB], i_meas, \
            e[E_I_S_AB]
        rc[k, CPLX.i_true] = complex(ps[P.S.I_RE], ps[P.S.I_IM])
        rc[k, CPLX.u_cmd], rc[k, CPLX.u_applied], rc[k, CPLX.u_est] = u, u_app, u_e
        rb[k, FLAG.limited], rb[k, FLAG.diverged] = limited, e[E_DIVERGED]
        rb[k, FLAG.tripped] = ps[P.S.TRIPPED] > 0.5
        ang[k, ANGLE.theta_mech], ang[k, ANGLE.encoder_angle] = ps[P.S.THETA], ps[P.S.THETA_Q]
    fb[0], fb[1], fb[2], fb[3], fb[4] = w_fb, psi_fb.real, psi_fb.imag, psi_m.real, psi_m.imag


def _put(row: NDArray, columns: tuple, **values) -> None:
    """Write a record row by column name (a column not given is a ``KeyError``)."""
    row[list(columns)] = [values[name] for name in columns._fields]


def _python_loop(plant: DrivePlant, est, ctrl: PICascade, flux_model: CurrentModelFlux,
                 model, fb, w_ref, k0: int, k1: int, rec: _Record) -> None:
    """:func:`_loop` for an estimator that is not a kernel, its period from Python."""
    rf, rc, rb, ang = rec.arrays
    sensored = model[MODEL.sensored] > 0.5
    s = plant.sample
    w_fb, psi_fb = fb[0], complex(fb[1], fb[2])
    for k in range(k0, k1):
        i_k = s.i_s_ab_meas
        if sensored:
            psi_fb = flux_model.psi
            w_fb = s.encoder_speed
        u_dc = s.u_dc_meas
        if model[MODEL.bus] > 0.5:
            ctrl.set_bus(u_dc)
        u = ctrl.step(w_ref[k], w_fb, psi_fb, i_k)
        if sensored:
            flux_model.step(i_k, s.encoder_speed)
        off = s.tripped
        s = plant.step(u)
        u_e = _estimator_voltage(model, u, i_k, s.u_applied, off, u_dc)
        e = est.step(u_e, s.i_s_ab_meas)
        if not sensored:
            w_fb, psi_fb = e.w_mech, e.psi_r_ab
        _put(rf[k], REAL, t_s=s.t_s, w_ref=w_ref[k], w_mech=s.w_mech, w_encoder=s.encoder_speed,
             w_est=e.w_mech, T_e=s.T_e, T_L=s.T_L, i_d_ref=ctrl.i_d_ref, i_q_ref=ctrl.i_q_ref,
             psi_ref=ctrl.psi_cmd, u_dc=s.u_dc, u_dc_meas=s.u_dc_meas, i_choke=s.i_choke,
             i_dc=s.i_dc)
        _put(rc[k], CPLX, psi_r=s.psi_r, psi_est=e.psi_r_ab, i_meas=s.i_s_ab_meas,
             i_est=e.i_s_ab, i_true=s.i_s, u_cmd=u, u_applied=s.u_applied, u_est=u_e)
        _put(rb[k], FLAG, limited=ctrl.limited, diverged=e.diverged, tripped=s.tripped)
        _put(ang[k], ANGLE, theta_mech=s.theta_mech, encoder_angle=s.encoder_angle)
    fb[0], fb[1], fb[2] = w_fb, psi_fb.real, psi_fb.imag


def _models(scenarios: Sequence[Scenario], ctrl_cfgs: Sequence, feedbacks: Sequence[str],
            T_s: float) -> NDArray:
    """
    Return each run's ``model`` row of :func:`_loop`.

    The controller's current model ``(n_p, T_s, 1/T_r, L_m/T_r, sensored)``, then what the
    estimator is fed: ``applied`` (1: the applied voltage) or the command through the
    compensation of its scenario's design inverter, ``(error voltage, current band)``
    (:func:`~..drive.inverter.compensated_voltage`: on an ideal inverter the estimator gets the
    command bit for bit, as the nodes give it).
    """
    rows = []
    for sc, c, f in zip(scenarios, ctrl_cfgs, feedbacks):
        m, v = CurrentModelFlux(c.motor, T_s), sc.voltage_input()
        row = np.zeros(len(MODEL))
        row[[MODEL.n_p, MODEL.T_s, MODEL.inv_T_r, MODEL.gain]] = m.n_p, T_s, m.inv_T_r, \
            m.L_m_over_T_r
        row[[MODEL.sensored, MODEL.sensed]] = float(f == 'sensored'), float(v.sensed)
        row[[MODEL.e_dt, MODEL.band]] = v.error_voltage, v.current_band_a
        row[[MODEL.bus, MODEL.tdf, MODEL.vdc]] = float(sc.dc_link is not None), \
            v.dead_time_ratio, v.V_dc
        rows.append(row)
    return np.array(rows)


def _reference_table(runs: Sequence[Run], T_s: float, n: int) -> NDArray:
    """Return each run's speed reference, one row per run (each profile evaluated once)."""
    profiles: list = []
    index = []
    for r in runs:
        if r.scenario.speed_reference not in profiles:
            profiles.append(r.scenario.speed_reference)
        index.append(profiles.index(r.scenario.speed_reference))
    table = np.array([[p(k * T_s) for k in range(n)] for p in profiles])
    return table[np.array(index)]


@parallel_kernel
def _batch_loop(kind, PS, PC, TIMES, TORQUES, NOISE, EP, ES, EH, G, CS, MODEL, FB, W_REF, k0, k1,
                rf, rc, rb, ang, record):
    """:func:`_loop` of every run of a batch (the first axis of every array), in parallel."""
    for b in prange(PS.shape[0]):
        _loop(kind, PS[b], PC[b], TIMES[b], TORQUES[b], NOISE[b], EP[b], ES[b],
              EH[b], G[b], CS[b], MODEL[b], FB[b], W_REF[b], k0, k1, rf[b], rc[b], rb[b], ang[b],
              record)


def simulate_batch(runs: Sequence[Run], progress: ProgressFn | None = None,
                   record: bool = True) -> list[SimResult] | float:
    """
    Run many closed loops at once; one :class:`SimResult` per run, equal to its :func:`simulate`.

    All runs share the control period, the duration and the estimator's kernel (the kinds
    'rdkf' and 'dkf' share one; 'ekf', 'mras' and 'rfo' have their own; the optimal-lambda RDKF has
    none). With ``record=False`` nothing is stored and the wall time (s) is returned.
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
    configs = [r.scenario.estimator_config(r.estimator, **(r.estimator_overrides or {}))
               for r in runs]
    ests = [make_estimator(c) for c in configs]
    if any(e.kernel_arrays is None for e in ests):
        raise ValueError('simulate_batch: the optimal-lambda RDKF (lambda_rule: optimal) has no '
                         'compiled sample; run it with simulate')
    kinds = {kind_of(e) for e in ests}
    if len(kinds) != 1:
        raise ValueError(f'simulate_batch: runs must share the estimator kernel, got '
                         f'{sorted({r.estimator for r in runs})}')
    kind = kinds.pop()
    ctrl_cfgs = [r.scenario.controller_config(r.feedback) for r in runs]
    G = np.array([ControllerGains.design(c).pack() for c in ctrl_cfgs])
    CS = np.zeros((B, N_CTRL_STATE))
    CS[:, 4] = 1.0                                       # the flux frame starts along alpha
    T_s = plant.T_s
    n = int(round(durations.pop() / T_s))
    model = _models([r.scenario for r in runs], ctrl_cfgs, [r.feedback for r in runs], T_s)
    w_ref = _reference_table(runs, T_s, n)
    for e, i0 in zip(ests, plant.sample.i_s_ab_meas):
        e.reset(complex(i0))
    EST = tuple(np.stack(a) for a in zip(*(e.kernel_arrays for e in ests)))
    FB = np.zeros((B, 5))
    rec = _Record(n if record else 1, B)
    t0 = time.perf_counter()
    for k0, k1 in _chunks(n, progress, plant):
        _batch_loop(kind, *plant.kernel_arrays, *EST, G, CS, model, FB, w_ref, k0, k1,
                    *rec.arrays, record)
    wall = time.perf_counter() - t0
    if progress is not None:
        progress(n, n)
    if not record:
        return wall
    return _batch_results(*rec.arrays, wall, runs, ctrl_cfgs)


def _batch_results(rf: NDArray, rc: NDArray, rb: NDArray, ang: NDArray, wall: float,
                   runs: Sequence[Run], ctrl_cfgs: Sequence) -> list[SimResult]:
    """Split the recorded batch arrays (run, sample, signal) into one result per run."""
    B = len(runs)
    return [_result(rf[j], rc[j], rb[j], ang[j], wall / B, runs[j].feedback,
                    ctrl_cfgs[j].flux_reference_wb,
                    dc_link=runs[j].scenario.dc_link is not None) for j in range(B)]
