"""The plant's side of the loop: the command gate and the watchdog."""

from __future__ import annotations

import math
from typing import Callable

from .events import ERROR, EventLog, INFO, WARN
from .pairing import finite
from ..drive.plant import DrivePlant
from ..drive.plant_step import GATES_OFF

__all__ = ['CommandGate', 'PlantLoop']


class CommandGate:
    """The plant's check of one voltage command: ``check(k_cmd, k_plant, u) -> reason``."""

    def __init__(self, u_limit: float) -> None:
        self.u_limit = u_limit

    def check(self, k_cmd: int, k_plant: int, u: complex) -> str | None:
        """Return ``None`` for a command to apply now, else why not."""
        if not finite(u):
            return 'nonfinite'
        if abs(u) > self.u_limit:
            return 'out of range'
        if k_cmd < k_plant:
            return 'stale'
        if k_cmd > k_plant:
            return 'future'
        return None


class PlantLoop:
    """
    The plant's side: commands in, steps out, the watchdog (see the module's rules).

    ``command(k, u, now)`` and ``tick(now)`` return how many samples the plant stepped (the
    node publishes the new sample after each). ``now`` is a monotonic time (s) passed in.
    ``mode`` is 'lockstep', 'free_run' (``tick`` paces the plant at ``realtime_factor``) or
    'realtime': lockstep paced to the wall clock at ``realtime_factor`` (1.0: real time).
    There the present sample is published no earlier than ``due`` (the node waits for it),
    one period after the last; its command is due one period after that. A command later
    than that is a deadline miss: counted (``deadline_misses``, ``worst_lateness_s``), a
    rejection episode in the log, applied all the same (the numbers stay the simulation's),
    and the next sample is due at once (the schedule restarts from the miss).
    """

    MODES = ('lockstep', 'free_run', 'realtime')

    def __init__(self, plant: DrivePlant, mode: str = 'lockstep', timeout_s: float = 1.0,
                 hold_s: float = 0.2, off_step_s: float = 0.01, realtime_factor: float = 0.1,
                 u_limit: float | None = None, n_end: int | None = None,
                 before_step: Callable[[], None] | None = None) -> None:
        if mode not in self.MODES:
            raise ValueError(f"mode must be one of {', '.join(self.MODES)}, got {mode!r}")
        self.plant = plant
        self.mode = mode
        self.timeout_s = timeout_s
        self.hold_s = hold_s
        self.off_step_s = off_step_s
        self.realtime_factor = realtime_factor
        self.gate = CommandGate(u_limit if u_limit is not None
                                else plant.config.inverter.V_dc)
        self.n_end = n_end
        self.before_step = before_step
        self.log = EventLog('plant')
        self.started = False
        self.finished = False
        self.inverter_off = False
        self.off_reason = ''
        self.timeouts = 0
        self.late = 0
        self.u_applied = 0j
        self.reset_at: int | None = None     # sample of the last fault reset (announced)
        self._last_step = 0.0
        self._alive_at = -1e9
        self._cmd: tuple[int, complex] | None = None
        self._cmd_wall = -1e9
        self._free_next = 0.0
        self.due = 0.0                       # realtime: when the present sample goes out
        self.deadline_misses = 0
        self.worst_lateness_s = 0.0

    @property
    def k(self) -> int:
        """Return the present sample."""
        return self.plant.k

    def start(self, now: float) -> None:
        """Begin the run (the first sample is published by the node)."""
        self.started = True
        self._last_step = now
        self._free_next = now
        self.due = now
        self._cmd_wall = now              # the first command has timeout_s to come

    def resume(self, now: float) -> None:
        """Go on after a pause (the node was inactive): the watchdog and pace restart now."""
        self._last_step = now
        self._free_next = now
        self.due = now
        self._cmd_wall = now
        self._alive_at = -1e9

    def commands_stopped(self, why: str) -> None:
        """
        Turn the inverter off at once: the controller said it stopped commanding (``why``).

        The same state as after a command timeout, without waiting for it: the plant steps
        slowly with the gates off, and the first command of a controller back turns them on.
        """
        if self.finished or not self.started:
            return
        self._cmd = None
        self._last_step = -math.inf           # lockstep: the next tick steps, inverter off
        self._cmd_wall = -math.inf
        if not self.inverter_off:
            self.inverter_off = True
            self.off_reason = why
            self.log.add(WARN, self.plant.k, f'plant: {why} at sample {self.plant.k}: '
                                             f'inverter off')

    def _step(self, u: complex, now: float) -> int:
        if self.before_step is not None:
            self.before_step()
        was = self.plant.sample.tripped
        # what the inverter applies over the period: nothing with its gates off, a trip latched
        # or GATES_OFF (the estimator sees the currents vanish, the controller undoes its PI
        # steps)
        self.u_applied = 0j if was or not finite(u) else u
        self.plant.step(u)
        self._last_step = now
        s = self.plant.sample
        if s.tripped and not was:
            self.log.add(ERROR, s.k, f'plant: over-current trip at sample {s.k} (|i_s| = '
                                     f'{abs(s.i_s):.2f} A, trip level '
                                     f'{self.plant.config.inverter.trip_current_a:g} A): '
                                     f'inverter off until plant/reset_fault')
        if self.n_end is not None and s.k >= self.n_end:
            self.finished = True
        return 1

    def command(self, k: int, u: complex, now: float) -> int:
        """Take the command stamped ``k``; return the samples stepped (0 or 1)."""
        if self.finished or not self.started:
            return 0
        reason = self.gate.check(k, self.plant.k, u)
        if self.mode == 'free_run':
            # a free-running plant holds the newest command it got (late ones are normal)
            if reason in (None, 'stale'):
                if self._cmd is None or k >= self._cmd[0]:
                    self._cmd = (k, u)
                    self._cmd_wall = now
            else:
                self.log.reject(reason, k, 'command')
            return 0
        if reason is not None:
            if reason == 'stale':
                self._alive_at = now             # a controller answers: wait for it
            self.log.reject(reason, k, 'command')
            return 0
        if self.inverter_off:
            self.inverter_off = False
            self.log.add(INFO, k, f'plant: commands are back at sample {k}: inverter on')
            self.due = now
        elif self.mode == 'realtime':
            self._pace(k, now)
        return self._step(u, now)

    def _pace(self, k: int, now: float) -> None:
        """Check the command for ``k`` against its deadline; set when ``k + 1`` goes out."""
        deadline = self.due + self.plant.config.T_s / self.realtime_factor
        late = now - deadline
        if late > 0.0:
            self.deadline_misses += 1
            self.worst_lateness_s = max(self.worst_lateness_s, late)
            self.log.reject('deadline missed', k, 'command')
            self.due = now
        else:
            self.due = deadline

    def tick(self, now: float) -> int:
        """Run the watchdog (lockstep) or the pace (free run); return the samples stepped."""
        if self.finished or not self.started:
            return 0
        if self.mode == 'free_run':
            return self._free(now)
        if self.inverter_off and now - self._alive_at < self.hold_s:
            return 0              # a controller is back and catching up: hold the sample
        if now - self._last_step > self.timeout_s:
            if not self.inverter_off:
                self.inverter_off = True
                self.off_reason = 'command timeout'
                self.timeouts += 1
                self.log.add(WARN, self.plant.k, f'plant: no command for sample '
                                                 f'{self.plant.k} in {self.timeout_s:g} s: '
                                                 f'inverter off')
            # keep the simulation going slowly with the inverter's gates off (the stator is
            # open and the motor coasts): one sample per tick, so a returning controller has a
            # tick to answer it
            n = self._step(GATES_OFF, now)
            self._last_step = now - self.timeout_s + self.off_step_s
            self.due = now
            return n
        return 0

    def _free(self, now: float) -> int:
        # one sample per call when it is due (the node calls again while it returns 1)
        if now - self._free_next > 1.0:
            self._free_next = now                        # do not try to catch up forever
        if now < self._free_next:
            return 0
        u = GATES_OFF
        if self._cmd is not None and now - self._cmd_wall <= self.timeout_s:
            k_cmd, u = self._cmd
            if k_cmd != self.plant.k:
                self.late += 1                          # held: the last command, counted
            if self.inverter_off:
                self.inverter_off = False
                self.log.add(INFO, self.plant.k, 'plant: commands are back: inverter on')
        elif not self.inverter_off and now - self._cmd_wall > self.timeout_s:
            self.inverter_off = True
            self.off_reason = 'command timeout'
            self.timeouts += 1
            self.log.add(WARN, self.plant.k, f'plant: no command in {self.timeout_s:g} s: '
                                             f'inverter off')
        self._free_next += self.plant.config.T_s / self.realtime_factor
        return self._step(u, now)

    def reset_fault(self) -> bool:
        """Clear a latched trip; the drive restarts at the present sample (``reset_at``)."""
        if not self.plant.clear_trip():
            return False
        self.reset_at = self.plant.k
        self.log.add(WARN, self.plant.k, f'plant: over-current trip cleared at sample '
                                         f'{self.plant.k}; estimator and controller restart '
                                         f'from this sample')
        return True

    @property
    def level(self) -> str:
        """Diagnostics level: error when tripped, warn with the inverter off."""
        if self.plant.sample.tripped:
            return ERROR
        return WARN if self.inverter_off else INFO

    @property
    def state(self) -> str:
        """Diagnostics message."""
        if self.plant.sample.tripped:
            return 'over-current trip'
        if self.inverter_off:
            return f'inverter off: {self.off_reason}'
        if self.finished:
            return 'done'
        return 'running' if self.started else 'waiting for subscribers'
