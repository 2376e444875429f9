"""The estimator's side of the loop: pairing, flying starts, recovery, drive reset."""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from .events import ERROR, EventLog, INFO, WARN
from .pairing import finite, SamplePairing
from ..drive.inverter import bus_error_voltage, compensated_voltage, InverterConfig
from ..estimation.estimator import Estimate
from ..estimation.estimator_config import EstimatorConfig
from ..estimation.factory import AnyEstimator, make_estimator
from ..estimation.flying_start import candidate_speeds, FlyingStart

__all__ = ['FlyingStartSettings', 'VoltageInput', 'VOLTAGE_INPUTS', 'EstimatorLoop']

# what the estimator is fed: the controller's command (compensated) or the applied voltage
VOLTAGE_INPUTS = ('command', 'applied')


class FlyingStartSettings(NamedTuple):
    """The estimator's flying start: on/off, window, range, spacing (mechanical rad/s)."""

    enabled: bool = True
    window: int = 600
    speed_max: float = 150.0
    speed_step: float = 15.0
    verify: int = 3000           # samples the hand-over is watched for


class VoltageInput(NamedTuple):
    """
    What the estimator is told the inverter applied over a period.

    ``sensed``: the applied voltage, measured (a drive with voltage sensing). Otherwise the
    reference the inverter executed (the controller's command, zero with the gates off) through
    the dead-time and device-drop compensation designed on an inverter's error voltage (V per
    phase) and current band (A): :func:`~..drive.inverter.compensated_voltage` with the current
    measured when the period was set. A drive that measures its bus (a DC link) scales the
    dead time's part of the error with the bus measured then: ``error_voltage + dead_time_ratio
    (u_dc - V_dc)`` (``dead_time_ratio = t_d f_sw``).
    """

    sensed: bool = False
    error_voltage: float = 0.0
    current_band_a: float = 0.05
    dead_time_ratio: float = 0.0
    V_dc: float = 325.0
    bus: bool = False                   # the drive measures its bus (plant/dc_bus)

    @classmethod
    def design(cls, mode: str, inverter: InverterConfig, bus: bool = False) -> 'VoltageInput':
        """Return the input ``mode`` ('command' or 'applied') compensated on ``inverter``."""
        if mode not in VOLTAGE_INPUTS:
            raise ValueError(f'the voltage input of the estimator must be one of '
                             f'{list(VOLTAGE_INPUTS)}, got {mode!r}')
        return cls(mode == 'applied', inverter.error_voltage, inverter.current_band_a,
                   inverter.dead_time_s * inverter.switching_frequency_hz, inverter.V_dc, bus)

    @property
    def needs_bus(self) -> bool:
        """Whether the estimator pairs the measured bus with its samples (key 'dc')."""
        return self.bus and not self.passes_through

    @property
    def passes_through(self) -> bool:
        """Whether the estimator gets the input as it is (sensed, or an ideal inverter)."""
        return self.sensed or self.error_voltage == 0.0

    def error_at(self, u_dc: float | None) -> float:
        """
        Return the compensated error voltage (V per phase) on a measured bus ``u_dc``.

        :func:`~..drive.inverter.bus_error_voltage`; a non-finite reading is ignored.
        """
        if u_dc is None or not math.isfinite(u_dc):
            return self.error_voltage
        return bus_error_voltage(self.error_voltage, self.dead_time_ratio, u_dc, self.V_dc)

    def estimate(self, u: complex, i_prev: complex, u_dc: float | None = None) -> complex:
        """Return the voltage the estimator is fed for ``u`` (the input on the wire)."""
        if self.passes_through:
            return u
        return compensated_voltage(u, i_prev, self.error_at(u_dc), self.current_band_a)

    def estimate_series(self, u: Sequence[complex], i_prev: Sequence[complex],
                        u_dc: Sequence[float] | None = None) -> np.ndarray:
        """
        :meth:`estimate` of each sample (a recording: ``i_prev[k]``, ``u_dc[k]`` set period ``k``).

        A non-finite current is replaced by the last finite one before it, as the loop does.
        """
        u = np.asarray(u, dtype=complex)
        if self.passes_through:
            return u.copy()
        out = np.empty_like(u)
        last = 0j
        bus = [None] * len(u) if u_dc is None else np.asarray(u_dc, dtype=float)
        for k, (a, b) in enumerate(zip(u, np.asarray(i_prev, dtype=complex))):
            if math.isfinite(b.real) and math.isfinite(b.imag):
                last = b
            out[k] = self.estimate(a, last, None if bus[k] is None else float(bus[k]))
        return out


class EstimatorLoop:
    """
    The estimator's side: pairs currents and voltage, runs the estimator (see the rules).

    ``put(k, key, value)`` with key 'i' (A, alpha-beta), 'u' (V: the input ``voltage`` names)
    or, when the compensation needs the measured bus (``voltage.needs_bus``), 'dc' (V) returns
    ``(k, estimate)`` once sample ``k`` is complete (``estimate`` is ``None`` for the
    initial state, eq. (19), whose flux and current are ``initial()``), else ``None``.
    """

    def __init__(self, config: EstimatorConfig,
                 flying: FlyingStartSettings = FlyingStartSettings(), max_gap: int = 24,
                 confirm: int = 24, voltage: VoltageInput = VoltageInput()) -> None:
        self.config = config
        self.flying = flying
        self.voltage = voltage
        self._i_prev = 0j               # the current measured when the period was set
        self._bus_prev: float | None = None     # and the bus then
        self.log = EventLog('estimator')
        keys = ('i', 'u', 'dc') if voltage.needs_bus else ('i', 'u')
        self.pairing = SamplePairing(keys, self.log, max_gap=max_gap, confirm=confirm)
        self.core: AnyEstimator = make_estimator(config)
        self.search: FlyingStart | None = None
        self.k: int | None = None
        self.last: Estimate | None = None
        self.searches = 0
        self.failed_searches = 0
        self.recoveries = 0
        self.diverged = False
        self._verify_until = -1
        self._search_range = 0.0
        self._next_recovery = -1
        self._reset_at: int | None = None
        self._staged: EstimatorConfig | None = None
        self._gates_off = False         # the speed is held: the inverter applies nothing

    def reconfigure(self, config: EstimatorConfig) -> None:
        """Stage a new configuration; it lands between samples (not during a search)."""
        self._staged = config

    def request_reset(self, k: int) -> None:
        """Restart at sample ``k`` (the drive restarts there after a fault reset)."""
        self._reset_at = k

    def put(self, k: int, key: str, value: complex) -> tuple[int, Estimate | None] | None:
        """Store one value; return ``(k, estimate)`` once sample ``k`` is complete."""
        slot = self.pairing.put(k, key, value)
        if slot is None:
            return None
        est = self._estimate(k, slot['i'], slot['u'])
        bus = slot.get('dc')
        if bus is not None and math.isfinite(bus):
            self._bus_prev = bus
        return k, est

    def initial(self, i: complex) -> tuple[complex, complex]:
        """Flux and current of the initial state (eq. (19))."""
        return self.core.state(i)

    def _estimate(self, k: int, i: complex, u: complex) -> Estimate | None:
        if self._staged is not None and self.search is None:
            self.core.reconfigure(self._staged)
            self.config, self._staged = self._staged, None
        restart = self._reset_at is not None and k >= self._reset_at
        # k <= self.k only on a new time line (the pairing re-anchored); a long gap means the
        # machine went on without this estimator
        if self.k is None or restart or k <= self.k or k > self.k + self.flying.verify:
            if restart:
                self._reset_at = None
                self.log.add(WARN, k, f'estimator: drive reset at sample {k}: restarting')
            elif self.k is not None:
                self.log.add(WARN, k, f'estimator: no sample between {self.k} and {k}: '
                                      f'restarting')
            self.k = k
            i0 = i if finite(i) else 0j
            self._i_prev = i0
            self.core = make_estimator(self.config)
            self.core.reset(i0)
            self.diverged = False
            if k > 0:
                self._fly(k, i0, 'joined a running loop')
            return None
        self.k = k
        self._hold_while_off(u)
        u = self.voltage.estimate(u, self._i_prev, self._bus_prev)
        if finite(i):
            self._i_prev = i
        if self.search is not None:
            est = self.search.step(u, i)
            if self.search.done:
                self._hand_over(k, est)
        else:
            est = self.core.step(u, i)
            self._watch(k, est, i)
        self.last = est
        return est

    def _hold_while_off(self, u: complex) -> None:
        """
        Hold the speed while the inverter applies nothing; let it adapt again after.

        With its gates off the plant applies nothing (``u`` exactly 0) and the stator is open:
        no current, no information on the speed, and the speed law adapts on the model's
        mismatch (a driven stator against an open one): the DKF's speed fell from 37 to 5
        rad/s in 90 such samples while the machine coasted at 40 (``imdrive-sim --faults``, a
        controller down). The machine keeps its speed through a short coast, so the estimate
        keeps it too.
        """
        off = u == 0j
        if off == self._gates_off or self.search is not None or self.config.kind == 'mras':
            return
        if off and self.last is not None and not self.diverged \
                and math.isfinite(self.last.w_el):
            self.core.preset_speed(self.last.w_el, hold=True)
            self._gates_off = True
        elif not off:
            self.core.release_speed()
            self._gates_off = False

    def _fly(self, k: int, i: complex, why: str) -> None:
        f = self.flying
        if not f.enabled or self.config.kind == 'mras':
            return
        speeds = candidate_speeds(f.speed_max, f.speed_step)
        self.search = FlyingStart(self.config, i, speeds, f.window)
        self._search_range = self.search.speed_bound
        self.searches += 1
        self.log.add(INFO, k, f'estimator: {why} at sample {k}: flying start over '
                              f'{len(speeds)} candidate speeds')

    def _hand_over(self, k: int, est: Estimate) -> None:
        s = self.search
        self.core, self.search = s.chosen, None
        self._verify_until = k + self.flying.verify
        how = 'conclusive' if s.conclusive else f'inconclusive after {s.retries_used} retries'
        self.log.add(INFO if s.conclusive else WARN, k,
                     f'estimator: flying start done at sample {k}: {est.w_mech:.2f} rad/s '
                     f'({how})')

    def _watch(self, k: int, est: Estimate, i: complex) -> None:
        bad = est.diverged or not math.isfinite(est.w_mech)
        if k <= self._verify_until and not bad and abs(est.w_mech) > 1.5 * self._search_range:
            bad = True
        if bad and not self.diverged:
            self.diverged = True
            self.log.add(ERROR, k, f'estimator: diverged at sample {k} (speed '
                                   f'{est.w_mech:.1f} rad/s, |psi| {abs(est.psi_r_ab):.3f} Wb)')
        if bad and k >= self._next_recovery and self.flying.enabled \
                and self.config.kind != 'mras':
            if k <= self._verify_until:
                self.failed_searches += 1
            self.recoveries += 1
            self._next_recovery = k + self.flying.verify
            i0 = i if finite(i) else 0j
            self._fly(k, i0, 'recovering from divergence')
        elif not bad and self.diverged:
            self.diverged = False
            self.log.add(INFO, k, f'estimator: healthy again at sample {k} '
                                  f'({est.w_mech:.2f} rad/s)')

    @property
    def searching(self) -> bool:
        """Return whether a flying start runs (the estimate is its best candidate so far)."""
        return self.search is not None

    @property
    def health(self):
        """Counters and flags of the running estimator."""
        return self.core.health
