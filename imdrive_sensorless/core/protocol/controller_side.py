"""The controller's side of the loop: pairing, held inputs, skips, unapplied commands."""

from __future__ import annotations

import cmath
from collections import deque
import math
from typing import Any, Callable

from .events import ERROR, EventLog, WARN
from .pairing import finite, SamplePairing
from ..control.controller import ControllerConfig, CurrentModelFlux, PICascade

__all__ = ['ControllerLoop']


class ControllerLoop:
    """
    The controller's side: pairs the inputs of a sample, runs the cascade (see the rules).

    ``put(k, key, value)`` returns ``(k, u)`` (the command to publish) once sample ``k`` is
    complete and still current, else ``None``. Keys: 'i' (measured current), 'ua' (the
    voltage the plant applied over ``(k-1, k]``) and 'w', 'psi' (sensorless feedback) or
    'enc' (encoder speed, sensored); with ``bus``, 'dc' (the measured DC-bus voltage: the
    command is limited to what it modulates, ``PICascade.set_bus``). ``reference`` gives the
    speed reference at a time (s).

    A sensorless 'w' is ``w_mech`` or ``(w_mech, searching)``: ``searching`` true while the
    estimator's flying start runs, whose interim speed is the best candidate so far, not the
    machine's.
    Closing the speed loop on it drove the machine 30-45 rad/s past its reference while the
    search ran, and holding only the speed loop is not enough: the current loops then turn
    the machine's magnetising current with the candidate's flux angle, and the machine
    follows the candidate (15 rad/s dragged to 29 by a 30 rad/s candidate,
    ``imdrive-sim --faults``). So while the search runs the controller sends the last command
    of a trusted sample, turned on at that sample's synchronous speed for every sample since:
    the machine keeps its flux, slip and torque, as under a held V/f command, and the cascade
    does not step. That command is only as good as the machine's state is unchanged. With the
    inverter's gates off the stator is open: the flux decays with ``T_r`` and the load slows
    the machine (``T_L / J``: 500 rad/s^2 for a 3 N m brake on the substitute motor). So for a
    search that starts after a drive reset, or more than ``hold_limit`` samples after the
    trusted sample (an open stator's flux keeps 3/4 of itself for ``T_r ln(4/3)``: 365 samples
    here; decided at the search's first sample, for the whole search), the cascade runs on the
    search's estimates, as without a search. Measured with ``imdrive-sim --faults`` under a
    3 N m brake at -100, 40 and 150 rad/s: held after 351 samples off (an estimator respawned
    in 8 s), the machine stayed within 17 rad/s below its reference (the coast); the cascade
    on the estimates drove it up to 41 rad/s off; held after 800, it tripped at 150 rad/s.
    ``held_for_search`` counts the held samples.
    """

    def __init__(self, config: ControllerConfig, sensored: bool,
                 reference: Callable[[float], float], reference_limit: float = 500.0,
                 max_gap: int = 24, confirm: int = 24, bus: bool = False) -> None:
        self.config = config
        self.sensored = sensored
        self.reference_fn = reference
        self.reference_limit = reference_limit
        self.log = EventLog('controller')
        keys = ('i', 'ua', 'enc') if sensored else ('i', 'ua', 'w', 'psi')
        if bus:
            keys += ('dc',)
        self.pairing = SamplePairing(keys, self.log, max_gap=max_gap, confirm=confirm)
        self.core = PICascade(config)
        self.flux_model = CurrentModelFlux(config.motor, config.T_s)
        self.topic_reference: float | None = None
        self.samples = 0
        self.limited_count = 0
        self.skipped = 0
        self.unapplied = 0
        self.held_inputs = 0
        self.bad_commands = 0
        self.last_k = -1
        self.held_for_search = 0
        self._trusted: tuple[int, complex, float] | None = None   # k, u, synchronous rad/s
        self._holding: bool | None = None    # this search holds the command (None: no search)
        self._held = {'i': 0j, 'ua': 0j, 'w': 0.0, 'psi': 0j, 'enc': 0.0, 'dc': config.V_dc_v}
        self._sent: tuple[int, complex, list] | None = None
        self._recent: deque[complex] = deque(maxlen=24)   # the last commands sent
        self._u_last = 0j              # the last command and its rotation per sample
        self._rot = 1.0 + 0j
        self._reset_at: int | None = None
        self._staged: ControllerConfig | None = None

    @property
    def hold_limit(self) -> int:
        """Return the samples after a trusted command it may be held for (the docstring)."""
        return int(self.config.motor.T_r * math.log(4.0 / 3.0) / self.config.T_s)

    def reconfigure(self, config: ControllerConfig) -> None:
        """Stage a new configuration; it lands before the next controlled sample."""
        self._staged = config

    def request_reset(self, k: int) -> None:
        """Zero the integrators at sample ``k`` (a fault reset restarts the drive there)."""
        self._reset_at = k

    def set_reference(self, w_mech: float) -> str | None:
        """Take a speed reference from the topic; return why it was rejected, or ``None``."""
        if not math.isfinite(w_mech):
            reason = 'not finite'
        elif abs(w_mech) > self.reference_limit:
            reason = f'outside +-{self.reference_limit:g} rad/s'
        else:
            self.topic_reference = w_mech
            return None
        self.log.reject(reason, max(self.last_k, 0), f'speed reference {w_mech!r}')
        return reason

    def reference(self, t: float) -> float:
        """Return the speed reference in force at time ``t`` (s)."""
        if self.topic_reference is not None:
            return self.topic_reference
        return self.reference_fn(t)

    def put(self, k: int, key: str, value: Any) -> tuple[int, complex] | None:
        """Store one value; return ``(k, u)`` to publish once sample ``k`` is complete."""
        slot = self.pairing.put(k, key, value)
        if slot is None:
            return None
        return self._control(k, slot)

    def _undo_unapplied(self, k: int, u_applied: complex) -> None:
        # sample k reports the voltage applied over (k-1, k]: if that is not the command sent
        # for k-1, the plant did not take it (its watchdog stepped on with the inverter off
        # while the command was in flight, a trip, or a plant that did not hear this
        # controller yet); the PI step of k-1 then acted on nothing and is undone, so the
        # integrators do not wind up against an undriven plant. A free-running plant applies
        # the newest command it has: a late command of this controller (one of its recent
        # ones) is applied, only later, and its step stands (committed here).
        sent = self._sent
        if sent is not None and sent[0] == k - 1 and u_applied != sent[1] \
                and u_applied not in self._recent:
            self.core.discard()
            self.unapplied += 1
            self.log.reject('not applied by the plant: PI step undone', k - 1, 'command')
        self.core.commit()
        self._sent = None

    def _inputs(self, slot: dict) -> tuple[dict, bool]:
        """Return the slot with non-finite values replaced by the last finite ones, and ok."""
        held = self._held
        if self.pairing.clean:
            held.update(slot)
            return slot, True
        out = {}
        ok = True
        for key, v in slot.items():
            if finite(v):
                held[key] = v
                out[key] = v
            else:
                ok = False
                out[key] = held[key]
        return out, ok

    def _hold(self) -> complex:
        """
        Return the last command advanced by its last rotation (a sample with bad inputs).

        The PI cascade does not step on stale inputs (it would integrate a frozen error: 200
        held samples at 150 rad/s and 5 N m tripped the inverter, ``imdrive-sim --faults``);
        the voltage vector goes on turning at the synchronous speed, as the machine does.
        """
        self.held_inputs += 1
        self._u_last = self._u_last * self._rot
        return self._u_last

    def _hold_for_search(self, k: int) -> tuple[int, complex]:
        """Return the command while the estimator's flying start runs (the class docstring)."""
        self.held_for_search += 1
        k0, u0, w_sync = self._trusted
        u = u0 * cmath.exp(1j * w_sync * self.config.T_s * (k - k0))
        self._sent = (k, u)
        self._recent.append(u)
        self._u_last, self.last_k = u, k
        return k, u

    def _control(self, k: int, slot: dict) -> tuple[int, complex] | None:
        v, ok = self._inputs(slot)
        self._undo_unapplied(k, v['ua'])
        if self.pairing.has(k + 1, 'i') or self.pairing.has(k + 1, 'ua'):
            # the plant has moved on (its watchdog stepped with the inverter off while this
            # sample waited for its estimate; its sample k+1 came, even with a NaN current): a
            # command for k would be ignored, and a PI step on it would wind the loops up
            # against a plant that was not driven
            self.skipped += 1
            self.log.reject('the plant has moved on', k, 'sample')
            return None
        if self._reset_at is not None and k >= self._reset_at:
            self._reset_at = None
            self.core.reset()
            self.flux_model.psi = 0j
            self._trusted = self._holding = None
            self.log.add(WARN, k, f'controller: drive reset at sample {k}: integrators zeroed')
        if self._staged is not None:
            self.config, self._staged = self._staged, None
            self.core.reconfigure(self.config)
        if not ok:
            u = self._hold()
            self._sent = (k, u)
            self.last_k = k
            return k, u
        if 'dc' in v:
            self.core.set_bus(v['dc'])
        i = v['i']
        searching = False
        if self.sensored:
            w_fb, psi_fb = v['enc'], self.flux_model.psi
        else:
            w_fb, psi_fb = v['w'], v['psi']
            if isinstance(w_fb, tuple):
                w_fb, searching = w_fb
            if not searching:
                self._holding = None
            elif self._holding is None:             # a search begins: hold, or not, for all of it
                self._holding = self._trusted is not None \
                    and k - self._trusted[0] <= self.hold_limit
            if self._holding:
                return self._hold_for_search(k)
        u = self.core.output(self.reference(k * self.config.T_s), w_fb, psi_fb, i)
        if not finite(u):
            self.bad_commands += 1
            self.log.add(ERROR, k, f'controller: the cascade gave a non-finite command at '
                                   f'sample {k}: integrators reset, 0 V sent')
            self.core.reset()
            u = 0j
        self._sent = (k, u)
        self._recent.append(u)
        m = abs(u) * abs(self._u_last)
        self._rot = (u * self._u_last.conjugate()) / m if m > 1e-9 else 1.0 + 0j
        self._u_last = u
        if self.sensored:
            self.flux_model.step(i, v['enc'])
        else:
            g = self.core.gains
            w_sync = g.n_p * w_fb + g.slip_gain * self.core.i_q_ref / max(abs(psi_fb), 0.05)
            self._trusted = (k, u, w_sync)
        self.samples += 1
        self.limited_count += bool(self.core.limited)
        self.last_k = k
        return k, u
