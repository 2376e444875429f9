"""
Offline replay: recorded voltages and currents through the core estimators, no DDS between.

The estimators see exactly what ``estimator_node`` sees: per sample ``k`` (header stamp
``k T_s``) the pair (``plant/applied_voltage`` = the command the inverter took over ``(k-1, k]``
through the dead-time and device-drop compensation, or ``plant/terminal_voltage`` as sensed;
``plant/phase_currents`` at ``k``); the first pair initialises (eq. (19)), every later one is
``step(u_k, i_k)``. Figures are those of ``imdrive-sim`` (``core.sim.metrics``):
against the encoder always, against the simulation truth when the bag has it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
import time
from typing import Any, Callable, Mapping

import numpy as np

from .cdr import decode_joint_state, decode_vector3_stamped, Stamped
from .reader import BagData, BagError, read_bag, resolve_topic, TopicData
from .replay_cache import ARRAYS, cache_key, load_cached, store
from ..core.drive.sensors import phase_currents_to_ab
from ..core.estimation.estimator_config import EstimatorConfig
from ..core.estimation.factory import make_estimator
from ..core.estimation.flying_start import candidate_speeds, run_joined
from ..core.estimator_params import config_from_values
from ..core.params import CONTROL_PERIOD_S
from ..core.protocol import FlyingStartSettings, VoltageInput
from ..core.settings import apply_settings, deviate, motor_deviations, split_motor
from ..core.sim.metrics import estimation_errors, PRE_FLUX_S
from ..wire.stamps import sample_of_ns
from ..wire.topics import (JOINT_STATE, REPLAY_BUS, REPLAY_INPUTS, REPLAY_SENSED, REPLAY_TRUTH,
                           VECTOR3_STAMPED)

__all__ = ['ReplayData', 'load_replay', 'EstimatorSpec', 'build_config', 'replay', 'ReplayRun',
           'drive_remap']


@dataclass
class ReplayData:
    """Sample-aligned arrays of a bag (sample index ``k``, stamps in s)."""

    k: np.ndarray
    t: np.ndarray
    # voltage (complex, V) over (k-1, k]: the command the inverter took, or the sensed
    # terminal voltage (REPLAY_SENSED)
    u: np.ndarray
    i: np.ndarray              # measured current (complex, A) at k
    w_encoder: np.ndarray      # encoder speed (rad/s), NaN where absent
    theta_encoder: np.ndarray  # encoder angle (rad), NaN where absent
    w_true: np.ndarray | None  # truth speed, or None
    psi_true: np.ndarray | None
    u_dc: np.ndarray | None    # measured DC-bus voltage (V) at k (REPLAY_BUS), NaN where absent
    T_s: float
    warnings: list
    bag: BagData               # what was read (no payloads when ``cached``)
    cached: bool = False       # the arrays came from the cache beside the bag


def _index(d: Stamped, T_s: float) -> np.ndarray:
    return sample_of_ns(d.t_ns, T_s)


def _by_sample(k: np.ndarray, values: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """``values`` re-indexed on ``keys`` (NaN where the topic has no message of the sample)."""
    out = np.full((len(keys),) + values.shape[1:], np.nan, values.dtype)
    if len(k) == 0:
        return out
    order = np.argsort(k, kind='stable')
    ks = k[order]
    pos = np.searchsorted(ks, keys)
    ok = (pos < len(ks)) & (ks[np.minimum(pos, len(ks) - 1)] == keys)
    out[ok] = values[order][pos[ok]]
    return out


T_S_RANGE = (1e-6, 1.0)          # sample periods a replay accepts (s)
MAX_SAMPLES = 10**9              # one second at 12 kHz is 12 000 samples; this is 23 hours
FAR_GAP = 12000 * 3600           # a gap of more than this many samples splits the recording


def _far_samples(k: np.ndarray) -> tuple[int, int] | None:
    """Return the span of the largest cluster of stamps when some lie far from it, else None."""
    u = np.unique(k)
    if u.size < 2:
        return None
    cut = np.flatnonzero(np.diff(u) > FAR_GAP)
    if cut.size == 0:
        return None
    edges = np.concatenate([[0], cut + 1, [u.size]])
    sizes = np.diff(edges)
    j = int(np.argmax(sizes))
    return int(u[edges[j]]), int(u[edges[j + 1] - 1])


def _keep(decoded, k: np.ndarray, lo: int, hi: int):
    m = (k >= lo) & (k <= hi)
    return decoded._replace(t=decoded.t[m], sec=decoded.sec[m], nanosec=decoded.nanosec[m],
                            values=decoded.values[m]), k[m]


def _stamp_warnings(label: str, t: np.ndarray, k: np.ndarray, values: np.ndarray) -> list[str]:
    """Warnings for stamps that go backwards and for duplicated samples (first one is used)."""
    out = []
    back = int(np.count_nonzero(np.diff(t) < 0))
    if back:
        out.append(f'{label}: {back} stamp(s) go backwards (out of order): samples are '
                   f'aligned by stamp')
    order = np.argsort(k, kind='stable')
    ks, vs = k[order], values[order]
    dup = np.flatnonzero(ks[1:] == ks[:-1])
    if dup.size:
        a, b = vs[dup], vs[dup + 1]
        differ = int(np.count_nonzero(np.any((a != b) & ~(np.isnan(a) & np.isnan(b)),
                                             axis=tuple(range(1, a.ndim))) if a.ndim > 1
                                      else (a != b)))
        out.append(f'{label}: {dup.size} duplicated sample stamp(s)' +
                   (f', {differ} with different values' if differ else '') +
                   ': the first message of each is used')
    return out


# more stamps out of order (or more samples stamped twice with different values) than this
# share of a stream is not a damaged recording but a wrong one: refused, not warned about
DISORDER_LIMIT = 0.01


def _refuse_disorder(path, label: str, t: np.ndarray, k: np.ndarray, values: np.ndarray,
                     T_s: float) -> None:
    """Raise ``BagError`` for a stream whose stamps go back, or clash, in more than 1 %."""
    limit = max(10, int(DISORDER_LIMIT * t.size))
    back = int(np.count_nonzero(np.diff(t) < 0))
    if back > limit:
        raise BagError(f'{path}: {label}: {back} of {t.size} stamps go backwards: not a '
                       f'recording in time order')
    order = np.argsort(k, kind='stable')
    ks, vs = k[order], values[order]
    dup = np.flatnonzero(ks[1:] == ks[:-1])
    a, b = vs[dup], vs[dup + 1]
    differ = int(np.count_nonzero(np.any((a != b) & ~(np.isnan(a) & np.isnan(b)), axis=1))
                 ) if dup.size else 0
    if differ > limit:
        own = np.diff(np.unique(t))
        spacing = f'{float(np.median(own)):.4g} s' if own.size else 'unknown'
        raise BagError(f'{path}: {label}: {differ} of {t.size} messages fall on the sample of '
                       f'another with a different value at a sample period of {T_s:g} s: the '
                       f'period does not match the stamps (their spacing: {spacing}); give '
                       f'the right --sample-period')


def _sample_period(path, cur: Stamped, T_s: float | None) -> float:
    """Return the given sample period, or the whole-rate median of the stamps; checked."""
    if T_s is None:
        d = np.diff(np.unique(cur.t))
        T_s = float(np.median(d)) if d.size else CONTROL_PERIOD_S
        T_s = 1.0 / round(1.0 / T_s) if T_s > 0 else 0.0     # a whole sample rate (Hz)
    if not (math.isfinite(T_s) and T_S_RANGE[0] <= T_s <= T_S_RANGE[1]):
        raise BagError(f'{path}: sample period {T_s!r} s outside {T_S_RANGE[0]:g}..'
                       f'{T_S_RANGE[1]:g} s (give --sample-period)')
    return T_s


def _paired_samples(path, cur: Stamped, volt: Stamped, T_s: float, warnings: list) -> tuple:
    """Return the samples both currents and voltages have, and each stream's indices."""
    kc, kv = _index(cur, T_s), _index(volt, T_s)
    far = _far_samples(np.concatenate([kc, kv]))
    if far is not None:
        lo, hi = far
        n_far = int(np.sum((kc < lo) | (kc > hi)) + np.sum((kv < lo) | (kv > hi)))
        warnings.append(f'{n_far} current/voltage message(s) stamped far outside the '
                        f'recording ({(lo * T_s):.3f}..{(hi * T_s):.3f} s): ignored')
        cur, kc = _keep(cur, kc, lo, hi)
        volt, kv = _keep(volt, kv, lo, hi)
    for label, t, kk, values in (('currents', cur.t, kc, cur.values),
                                 ('voltages', volt.t, kv, volt.values)):
        _refuse_disorder(path, label, t, kk, values, T_s)
        warnings.extend(_stamp_warnings(label, t, kk, values))
    keys = np.intersect1d(kc, kv)
    if keys.size < 2:
        raise BagError(f'{path}: currents and voltages share {keys.size} sample stamp(s)')
    if keys[-1] - keys[0] + 1 > MAX_SAMPLES:
        raise BagError(f'{path}: the stamps span {keys[-1] - keys[0] + 1} samples, more than '
                       f'{MAX_SAMPLES}; check the stamps or --sample-period')
    for label, kk in (('currents', kc), ('voltages', kv)):
        u = np.unique(kk)
        lost = int(u[-1] - u[0] + 1 - u.size)
        if lost:
            warnings.append(f'{label}: {lost} sample(s) missing between the first and last '
                            f'stamp; those samples are skipped')
    unpaired = len(np.setxor1d(kc, kv))
    if unpaired:
        warnings.append(f'{unpaired} sample(s) have a current or a voltage but not both: '
                        f'skipped')
    return keys, cur, kc, volt, kv


def _truth(bag: BagData, name: dict, keys: np.ndarray, T_s: float) -> tuple:
    """Return the simulation truth (speed, flux) on ``keys`` where the bag has it."""
    w_true = psi_true = None
    if name['rotor'] in bag.topics and bag.topics[name['rotor']].msgtype == JOINT_STATE:
        tr = decode_joint_state(bag.topics[name['rotor']].payloads)
        w_true = _by_sample(_index(tr, T_s), tr.values[:, 1], keys)
    if name['flux'] in bag.topics and bag.topics[name['flux']].msgtype == VECTOR3_STAMPED:
        fl = decode_vector3_stamped(bag.topics[name['flux']].payloads)
        xy = _by_sample(_index(fl, T_s), fl.values, keys)
        psi_true = xy[:, 0] + 1j * xy[:, 1]
    return w_true, psi_true


def drive_remap(namespace: str) -> dict[str, str]:
    """Return the remap that reads the drive of ``namespace`` (``/drive1``) of a bag."""
    ns = '/' + namespace.strip('/')
    if ns == '/':
        return {}
    roles = {**REPLAY_INPUTS, **REPLAY_TRUTH, **REPLAY_SENSED, **REPLAY_BUS}
    return {t: ns + t for t in roles.values()}


def load_replay(path, remap: Mapping[str, str] | None = None, T_s: float | None = None,
                progress: Callable[[int, int], None] | None = None,
                cache: bool = True, sensed: bool = False) -> ReplayData:
    """
    Read and align the replay inputs; ``remap`` maps default topic -> the bag's topic.

    ``sensed``: the voltage is read from the terminal voltage (as remapped) instead of the
    command. With ``cache`` the aligned arrays are kept beside the bag and a later load of the
    unchanged bag with the same options reads them instead (:mod:`.replay_cache`).
    """
    remap = {resolve_topic(a): resolve_topic(b) for a, b in (remap or {}).items()}
    if sensed:
        term = REPLAY_SENSED['terminal']
        remap[REPLAY_INPUTS['voltage']] = remap.get(term, term)
    name = {role: remap.get(t, t)
            for role, t in {**REPLAY_INPUTS, **REPLAY_TRUTH, **REPLAY_BUS}.items()}
    path = Path(path)
    key = None
    if cache and path.exists():
        files = [path] if path.is_file() else sorted(path.glob('*.mcap'))
        key = cache_key(path, files, {'remap': sorted(remap.items()), 'T_s': T_s})
        hit = load_cached(path, key)
        if hit is not None:
            bag = BagData(path, {n: TopicData(n, typ) for n, typ in hit['topics'].items()},
                          list(hit['warnings']), hit['complete'])
            return ReplayData(*(hit[n] for n in ARRAYS), hit['T_s'], hit['warnings'], bag,
                              cached=True)
    d = _read_replay(path, name, T_s, progress)
    if key is not None:
        store(path, key, {n: getattr(d, n) for n in ARRAYS}, d.T_s, d.bag.complete, d.warnings,
              {n: td.msgtype for n, td in d.bag.topics.items()})
    return d


def _read_replay(path: Path, name: dict, T_s: float | None,
                 progress: Callable[[int, int], None] | None) -> ReplayData:
    """Read the bag and align its replay inputs (``load_replay`` without the cache)."""
    bag = read_bag(path, topics=set(name.values()), progress=progress)
    bag.require({name['currents']: VECTOR3_STAMPED, name['voltage']: VECTOR3_STAMPED,
                 name['encoder']: JOINT_STATE})
    warnings = list(bag.warnings)
    cur = decode_vector3_stamped(bag.topics[name['currents']].payloads)
    volt = decode_vector3_stamped(bag.topics[name['voltage']].payloads)
    enc = decode_joint_state(bag.topics[name['encoder']].payloads)
    if len(cur.t) < 2:
        raise BagError(f'{path}: {name["currents"]} has {len(cur.t)} message(s); the replay '
                       f'needs at least 2')
    T_s = _sample_period(path, cur, T_s)
    keys, cur, kc, volt, kv = _paired_samples(path, cur, volt, T_s, warnings)
    iabc = _by_sample(kc, cur.values, keys)
    i = phase_currents_to_ab(iabc[:, 0], iabc[:, 1])
    uv = _by_sample(kv, volt.values, keys)
    u = uv[:, 0] + 1j * uv[:, 1]
    enc_xy = _by_sample(_index(enc, T_s), enc.values[:, :2], keys)
    w_true, psi_true = _truth(bag, name, keys, T_s)
    u_dc = None
    if name['bus'] in bag.topics and bag.topics[name['bus']].msgtype == VECTOR3_STAMPED:
        bus = decode_vector3_stamped(bag.topics[name['bus']].payloads)
        u_dc = _by_sample(_index(bus, T_s), bus.values, keys)[:, 0]
    if keys[0] > 0:
        warnings.append(f'the recording starts at sample {keys[0]} ({keys[0] * T_s:.3f} s): it '
                        f'joined a running loop, so each estimator (but mras) starts with a '
                        f'flying start, as estimator_node does')
    return ReplayData(keys, keys * T_s, u, i, enc_xy[:, 1], enc_xy[:, 0], w_true, psi_true, u_dc,
                      T_s, warnings, bag)


@dataclass
class EstimatorSpec:
    """One estimator of a replay: a label, its kind, and settings over the base design."""

    label: str
    kind: str
    settings: dict
    values: dict = field(default_factory=dict)   # estimator_node parameters (--params)


def build_config(base: EstimatorConfig, settings: Mapping[str, Any]) -> EstimatorConfig:
    """
    Apply settings (``core.settings``: motor keys and config fields) to ``base``.

    Motor keys (R_s, R_r, L_m, L_s, L_r) change the design motor, the other keys are
    EstimatorConfig fields; each absolute or a :class:`~imdrive_sensorless.core.settings.
    Relative` change. ValueError names the key.
    """
    motor, other = split_motor(settings)
    where = f'{base.kind} setting'
    design = deviate(base.motor, motor_deviations(base.motor, motor, where))
    return apply_settings(base.replace(motor=design), other, where)


@dataclass
class ReplayRun:
    """One estimator's replay: its config, estimates, wall time and figures."""

    label: str
    config: EstimatorConfig
    w_mech: np.ndarray
    psi: np.ndarray
    i_hat: np.ndarray
    theta: np.ndarray
    diverged: np.ndarray
    rejected: int
    wall_s: float
    metrics: dict


def _metrics(d: ReplayData, w_est, psi, i_hat, diverged, wall: float) -> dict:
    n = len(d.k)
    truth = d.w_true is not None
    t0 = min(PRE_FLUX_S, float(d.t[-1] - d.t[0]) / 2) + float(d.t[0])
    m = estimation_errors(d.t, t0, float(d.t[-1]) + 1e-9, w_est, d.w_encoder, d.i, i_hat, psi,
                          w_true=d.w_true, psi_true=d.psi_true)
    m['diverged'] = bool(diverged.any())
    m['truth_in_bag'] = truth
    m['samples'] = n
    m['realtime_factor'] = float(d.t[-1] - d.t[0]) / wall if wall > 0 else float('inf')
    return m


def replay(d: ReplayData, base: Callable[[str], EstimatorConfig], specs: list[EstimatorSpec],
           progress: Callable[[int, int], None] | None = None,
           voltage: VoltageInput = VoltageInput()) -> dict[str, ReplayRun]:
    """
    Run each spec on the data; ``base(kind)`` gives the design the settings apply to.

    ``voltage`` says what ``d.u`` is and what the estimators are fed, as ``estimator_node``
    (the command through the compensation, with the current of the sample before, and the
    bus measured then when the bag has it; or the sensed voltage as it is).
    """
    out = {}
    n = len(d.k)
    u = voltage.estimate_series(d.u[1:], d.i[:-1], None if d.u_dc is None else d.u_dc[:-1])
    for j, spec in enumerate(specs):
        cfg = build_config(config_from_values(base(spec.kind).replace(T_s=d.T_s), spec.values),
                           spec.settings)
        t0 = time.perf_counter()
        if d.k[0] > 0 and cfg.kind != 'mras':
            # the recording joined a running loop: start as estimator_node does there
            fs = FlyingStartSettings()
            ser, _ = run_joined(cfg, u, d.i[1:], d.i[0],
                                candidate_speeds(fs.speed_max, fs.speed_step), fs.window)
        else:
            ser = make_estimator(cfg).run(u, d.i[1:], i0=d.i[0])
        wall = time.perf_counter() - t0
        w = np.concatenate([[0.0], ser.w_mech])
        psi = np.concatenate([[0j], ser.psi_r_ab])
        i_hat = np.concatenate([[d.i[0]], ser.i_s_ab])
        theta = np.concatenate([[0.0], ser.theta_psi])
        div = np.concatenate([[False], ser.diverged])
        out[spec.label] = ReplayRun(spec.label, cfg, w, psi, i_hat, theta, div,
                                    int(ser.rejected_count[-1]) if n > 1 else 0, wall,
                                    _metrics(d, w, psi, i_hat, div, wall))
        out[spec.label].metrics['rejected_samples'] = out[spec.label].rejected
        if progress is not None:
            progress(j + 1, len(specs))
    return out
