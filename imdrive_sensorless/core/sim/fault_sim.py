"""
The three nodes' loop, offline, with injected faults: ``imdrive-sim --faults FILE``.

The plant, estimator and controller are the same state machines the nodes run
(:mod:`..protocol`); the messages between them travel through an event queue in virtual time (one
hop costs ``hop_s``; the plant's watchdog ticks every 10 ms), and the faults of a plan act on
them: drop, delay, duplicate, corrupt the stamp, NaN the values, inject speed references or
commands, take a node down and start a fresh one, trip the inverter and reset it.

A fault file (YAML) is a list under ``faults``; each entry has ``kind``, ``at_s`` (simulated
time of the first affected sample) and, by kind::

    drop | duplicate | nan:  topic, samples (how many messages)
    delay:                   topic, samples, delay_s (virtual wall time added to each)
    stamp:                   topic, offset (samples added to the stamp; may be negative),
                             samples (default 1): the message's stamp is corrupted
    forge:                   topic, offset, samples: an extra copy with the shifted stamp
    reference:               value (rad/s; may be .nan or .inf), samples (default 1)
    command:                 value (V, applied to both axes; may be .nan), samples
    restart:                 node (estimator | controller), down_s (virtual wall seconds)
    trip:                    reset_after_s (virtual wall seconds until plant/reset_fault)

Topics: currents, voltage (the applied voltage), speed, flux (the estimator's), command.
"""

from __future__ import annotations

from dataclasses import dataclass
import heapq
import math
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray

from .scenario import Scenario
from ..control.controller import ControllerConfig
from ..drive.plant import DrivePlant
from ..estimation.estimator_config import EstimatorConfig
from ..protocol import ControllerLoop, EstimatorLoop, Event, FlyingStartSettings, PlantLoop

__all__ = ['Fault', 'FaultRun', 'FAULT_KINDS', 'TOPICS', 'faults_from_data', 'run_faults',
           'fault_report']

TOPICS = ('currents', 'voltage', 'speed', 'flux', 'command')
FAULT_KINDS = {
    'drop': {'topic', 'samples'}, 'duplicate': {'topic', 'samples'}, 'nan': {'topic', 'samples'},
    'delay': {'topic', 'samples', 'delay_s'}, 'stamp': {'topic', 'offset', 'samples'},
    'forge': {'topic', 'offset', 'samples'},
    'reference': {'value', 'samples'}, 'command': {'value', 'samples'},
    'restart': {'node', 'down_s'}, 'trip': {'reset_after_s'},
}
_NODES = ('estimator', 'controller')


@dataclass(frozen=True)
class Fault:
    """One injected fault (see the module docstring for the fields of each kind)."""

    kind: str
    at_s: float
    topic: str = ''
    samples: int = 1
    delay_s: float = 0.0
    offset: int = 0
    value: float = 0.0
    node: str = ''
    down_s: float = 0.0
    reset_after_s: float = 0.0

    def __post_init__(self) -> None:
        where = f'fault {self.kind!r} at {self.at_s!r} s'
        if self.kind not in FAULT_KINDS:
            raise ValueError(f'fault kind must be one of {sorted(FAULT_KINDS)}, got '
                             f'{self.kind!r}')
        if not (isinstance(self.at_s, (int, float)) and math.isfinite(self.at_s)
                and self.at_s >= 0):
            raise ValueError(f'{where}: at_s must be a finite time >= 0 s')
        need = FAULT_KINDS[self.kind]
        if 'topic' in need and self.topic not in TOPICS:
            raise ValueError(f'{where}: topic must be one of {list(TOPICS)}, got '
                             f'{self.topic!r}')
        if not (isinstance(self.samples, int) and 1 <= self.samples <= 10**7):
            raise ValueError(f'{where}: samples must be an integer in 1..1e7, got '
                             f'{self.samples!r}')
        if 'node' in need and self.node not in _NODES:
            raise ValueError(f'{where}: node must be one of {list(_NODES)}, got {self.node!r}')
        for name in ('delay_s', 'down_s', 'reset_after_s'):
            v = getattr(self, name)
            if name in need and not (math.isfinite(v) and 0 < v <= 600):
                raise ValueError(f'{where}: {name} must be in (0, 600] s, got {v!r}')
        if 'offset' in need and not (isinstance(self.offset, int) and self.offset != 0
                                     and abs(self.offset) < 2**62):
            raise ValueError(f'{where}: offset must be a non-zero integer of samples, got '
                             f'{self.offset!r}')

    @property
    def label(self) -> str:
        """Return a short name for reports."""
        what = self.topic or self.node or ''
        return f'{self.kind} {what} @ {self.at_s:g} s'.replace('  ', ' ')


def faults_from_data(data: Any, where: str = 'faults') -> list[Fault]:
    """Validate a parsed fault file (``{'faults': [...]}``); ``ValueError`` names the key."""
    if not isinstance(data, dict) or set(data) != {'faults'}:
        raise ValueError(f"{where}: expected a mapping with the one key 'faults'")
    items = data['faults']
    if not isinstance(items, list) or not items:
        raise ValueError(f'{where}.faults: expected a non-empty list')
    out = []
    for n, item in enumerate(items):
        at = f'{where}.faults[{n}]'
        if not isinstance(item, dict) or 'kind' not in item or 'at_s' not in item:
            raise ValueError(f"{at}: expected a mapping with 'kind' and 'at_s'")
        kind = item['kind']
        if not isinstance(kind, str) or kind not in FAULT_KINDS:
            raise ValueError(f'{at}.kind: fault kind must be one of {sorted(FAULT_KINDS)}, got '
                             f'{kind!r}')
        allowed = FAULT_KINDS[kind] | {'kind', 'at_s'}
        unknown = sorted(set(item) - allowed)
        if unknown:
            raise ValueError(f'{at}: unknown key(s) {unknown} for kind {kind!r} (allowed: '
                             f'{sorted(allowed)})')
        kw = dict(item)
        for key in ('at_s', 'delay_s', 'down_s', 'reset_after_s', 'value'):
            if key in kw:
                kw[key] = _number(kw[key], f'{at}.{key}')
        try:
            out.append(Fault(**kw))
        except (TypeError, ValueError) as err:
            raise ValueError(f'{at}: {err}') from None
    return out


def _number(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ValueError(f'{where}: expected a number, got {v!r}')
    try:
        return float(v)
    except ValueError:
        raise ValueError(f'{where}: expected a number, got {v!r}') from None


class FaultRun(NamedTuple):
    """What one offline run recorded, one row per plant sample ``k = 0..N``."""

    t_s: NDArray[np.float64]
    w_mech: NDArray[np.float64]
    w_ref: NDArray[np.float64]
    w_est: NDArray[np.float64]           # the estimate of that sample (NaN: none)
    tripped: NDArray[np.bool_]
    inverter_off: NDArray[np.bool_]
    events: list[tuple[float, Event]]     # (virtual wall time, event)
    counters: dict[str, int]
    wall_virtual_s: float


class _Sim:
    """The event queue and the three loops (see :func:`run_faults`)."""

    def __init__(self, scenario: Scenario, est_cfg: EstimatorConfig, ctl_cfg: ControllerConfig,
                 seed: int, faults: Sequence[Fault], hop_s: float,
                 flying: FlyingStartSettings) -> None:
        pc = scenario.plant_config()
        self.T_s = pc.T_s
        self.n_end = int(round(scenario.duration_s / self.T_s))
        self.plant = PlantLoop(DrivePlant(pc, np.random.default_rng(seed)), n_end=self.n_end)
        self.est_cfg, self.ctl_cfg, self.flying = est_cfg, ctl_cfg, flying
        self.scenario = scenario
        self.voltage = scenario.voltage_input()
        self.est: EstimatorLoop | None = self._new_estimator()
        self.ctl: ControllerLoop | None = self._new_controller()
        self.faults = list(faults)
        self.hop_s = hop_s
        self.now = 0.0
        self._q: list = []
        self._seq = 0
        self._hits = [0] * len(self.faults)
        self.w_est: dict[int, float] = {}      # the estimator's speed by sample
        self._ticks = 0
        self.events: list[tuple[float, Event]] = []
        self.rec: list[tuple] = []

    def _new_estimator(self) -> EstimatorLoop:
        return EstimatorLoop(self.est_cfg, self.flying, voltage=self.voltage)

    def _new_controller(self) -> ControllerLoop:
        return ControllerLoop(self.ctl_cfg, False, self.scenario.speed_reference)

    def at(self, t: float, fn: Callable, *args) -> None:
        self._seq += 1
        heapq.heappush(self._q, (t, self._seq, fn, args))

    # -- messages -------------------------------------------------------------------------
    def publish(self, topic: str, k: int, value: Any, deliver: Callable) -> None:
        """Send one message through the faults that act on ``topic`` at sample ``k``."""
        copies, delay = [(k, value)], 0.0
        t_k = k * self.T_s
        for j, f in enumerate(self.faults):
            if f.topic != topic or t_k < f.at_s or self._hits[j] >= f.samples:
                continue
            self._hits[j] += 1
            if f.kind == 'drop':
                copies = []
            elif f.kind == 'duplicate':
                copies = copies + copies
            elif f.kind == 'nan':
                copies = [(kk, _nan_like(v)) for kk, v in copies]
            elif f.kind == 'delay':
                delay += f.delay_s
            elif f.kind == 'stamp':
                copies = [(kk + f.offset, v) for kk, v in copies]
            elif f.kind == 'forge':
                copies = copies + [(kk + f.offset, v) for kk, v in copies]
        for kk, v in copies:
            self.at(self.now + self.hop_s + delay, deliver, kk, v)

    def publish_sample(self) -> None:
        s = self.plant.plant.sample
        k = s.k
        self.rec.append((s.t_s, s.w_mech, self._ref(k), k, s.tripped,
                         self.plant.inverter_off))
        self.publish('currents', k, s.i_s_ab_meas, self._to_both('i', 'i'))
        if self.voltage.sensed:
            # the estimator reads the terminal voltage (no fault acts on that topic)
            self.publish('voltage', k, self.plant.u_applied,
                         lambda kk, v: self._to_controller('ua', kk, v))
            self.publish('terminal_voltage', k, s.u_applied,
                         lambda kk, v: self._to_estimator('u', kk, v))
        else:
            self.publish('voltage', k, self.plant.u_applied, self._to_both('u', 'ua'))
        for j, f in enumerate(self.faults):                   # injected extra messages
            if self._hits[j] >= f.samples or k * self.T_s < f.at_s:
                continue
            if f.kind == 'reference' and self.ctl is not None:
                self._hits[j] += 1
                self.ctl.set_reference(f.value)
            elif f.kind == 'command':
                self._hits[j] += 1
                self.at(self.now + 0.5 * self.hop_s, self._command, k, complex(f.value, f.value))

    def _ref(self, k: int) -> float:
        return self.ctl.reference(k * self.T_s) if self.ctl is not None else math.nan

    def _to_both(self, est_key: str, ctl_key: str) -> Callable:
        def deliver(k: int, v: Any) -> None:
            self._to_estimator(est_key, k, v)
            self._to_controller(ctl_key, k, v)
        return deliver

    def _to_estimator(self, key: str, k: int, v: Any) -> None:
        if self.est is None:
            return
        out = self.est.put(k, key, v)
        if out is None:
            return
        k, e = out
        if e is None:
            psi, _ = self.est.initial(0j)
            w = 0.0
        else:
            psi, w = e.psi_r_ab, e.w_mech
        self.w_est[k] = w
        self.publish('speed', k, (w, float(self.est.searching)),
                     lambda kk, vv: self._to_controller('w', kk, vv))
        self.publish('flux', k, psi, lambda kk, vv: self._to_controller('psi', kk, vv))

    def _to_controller(self, key: str, k: int, v: Any) -> None:
        if self.ctl is None:
            return
        out = self.ctl.put(k, key, v)
        if out is not None:
            self.publish('command', out[0], out[1], self._command)

    def _command(self, k: int, u: complex) -> None:
        if self.plant.command(k, u, self.now):
            self._after_step()

    def _after_step(self) -> None:
        if self.plant.reset_at is not None:
            k = self.plant.reset_at
            self.plant.reset_at = None
            for loop in (self.est, self.ctl):
                if loop is not None:
                    loop.request_reset(k)
        self.publish_sample()

    # -- time -----------------------------------------------------------------------------
    def tick(self) -> None:
        if self.plant.tick(self.now):
            self._after_step()
        self._ticks += 1
        loops = [x for x in (self.plant, self.est, self.ctl) if x is not None]
        if self._ticks % 100 == 0:                  # the nodes' 1 s diagnostics period
            for loop in loops:
                loop.log.period()
        for loop in loops:
            self.events.extend((self.now, e) for e in loop.log.drain())
        if not self.plant.finished:
            self.at(self.now + 0.01, self.tick)

    def node_down(self, node: str, down_s: float) -> None:
        gone = self.est if node == 'estimator' else self.ctl
        if gone is not None:
            self.events.extend((self.now, e) for e in gone.log.drain())
        setattr(self, 'est' if node == 'estimator' else 'ctl', None)
        self.at(self.now + down_s, self.node_up, node)

    def node_up(self, node: str) -> None:
        if node == 'estimator':
            self.est = self._new_estimator()
        else:
            self.ctl = self._new_controller()

    def trip(self, reset_after_s: float) -> None:
        self.plant.plant.trip()
        self.at(self.now + reset_after_s, self.plant.reset_fault)

    def run(self, max_virtual_s: float) -> None:
        self.plant.start(0.0)
        self.publish_sample()
        self.at(0.01, self.tick)
        timed = [(f.at_s, f) for f in self.faults if f.kind in ('restart', 'trip')]
        while self._q and not self.plant.finished and self.now < max_virtual_s:
            while timed and self.plant.k * self.T_s >= timed[0][0]:
                f = timed.pop(0)[1]
                if f.kind == 'restart':
                    self.node_down(f.node, f.down_s)
                else:
                    self.trip(f.reset_after_s)
            self.now, _, fn, args = heapq.heappop(self._q)
            fn(*args)
        end = self.now + 0.01                    # deliver what is in flight at the end
        while self._q and self._q[0][0] <= end:
            self.now, _, fn, args = heapq.heappop(self._q)
            fn(*args)
        for loop in (self.plant, self.est, self.ctl):
            if loop is not None:
                self.events.extend((self.now, e) for e in loop.log.drain())


def _nan_like(v: Any) -> Any:
    return complex(math.nan, math.nan) if isinstance(v, complex) else math.nan


def run_faults(scenario: Scenario, faults: Sequence[Fault], estimator: str = 'rdkf',
               seed: int | None = None, hop_s: float = 1e-4,
               flying: FlyingStartSettings = FlyingStartSettings(),
               max_virtual_s: float | None = None) -> FaultRun:
    """
    Run the scenario through the nodes' loop rules with ``faults`` (may be empty).

    Returns the plant's samples and every logged event. ``max_virtual_s`` bounds the virtual
    wall time (default: the lockstep time of the scenario plus a minute).
    """
    est_cfg = scenario.estimator_config(estimator)
    ctl_cfg = scenario.controller_config('sensorless')
    sim = _Sim(scenario, est_cfg, ctl_cfg, scenario.seed if seed is None else seed, faults,
               hop_s, flying)
    limit = max_virtual_s if max_virtual_s is not None else sim.n_end * 4 * hop_s + 60.0
    sim.run(limit)
    a = np.array(sim.rec, dtype=float).reshape(-1, 6)
    a[:, 3] = [sim.w_est.get(int(k), math.nan) for k in a[:, 3]]
    ctl = sim.ctl
    est = sim.est
    counters = {
        'plant_timeouts': sim.plant.timeouts,
        'plant_rejected_commands': sum(sim.plant.log.counts.values()),
        'controller_rejected': sum(ctl.log.counts.values()) if ctl else 0,
        'controller_held_inputs': ctl.held_inputs if ctl else 0,
        'controller_bad_commands': ctl.bad_commands if ctl else 0,
        'estimator_rejected': sum(est.log.counts.values()) if est else 0,
        'estimator_searches': est.searches if est else 0,
        'estimator_failed_searches': est.failed_searches if est else 0,
        'samples': sim.plant.k,
    }
    return FaultRun(a[:, 0], a[:, 1], a[:, 2], a[:, 3], a[:, 4].astype(bool),
                    a[:, 5].astype(bool), sim.events, counters, sim.now)


def fault_report(nominal: FaultRun, faulty: FaultRun, faults: Sequence[Fault],
                 settle_s: float = 0.5, window_s: float = 0.5,
                 bound_rad_s: float = 5.0) -> list[dict]:
    """
    Return, per fault, the largest speed deviation from the fault-free run and a verdict.

    The window starts ``settle_s`` after the fault's end and lasts ``window_s``; the loop held
    when the deviation stays within ``bound_rad_s`` there, no trip is latched at the end and
    the run reached its end.
    """
    n = min(len(nominal.w_mech), len(faulty.w_mech))
    t = faulty.t_s[:n]
    dev = np.abs(faulty.w_mech[:n] - nominal.w_mech[:n])
    T_s = float(t[1] - t[0]) if n > 1 else 1.0
    complete = len(faulty.w_mech) >= len(nominal.w_mech)
    rows = []
    for f in faults:
        lo = f.at_s + f.samples * T_s + settle_s
        m = (t >= lo) & (t < lo + window_s)
        worst = float(dev[m].max()) if m.any() else math.nan
        held = bool(complete and m.any() and worst <= bound_rad_s and not faulty.tripped[-1])
        rows.append({'fault': f.label, 'window_s': [round(lo, 3), round(lo + window_s, 3)],
                     'max_speed_deviation_rad_s': worst, 'held': held})
    return rows
