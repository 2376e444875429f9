"""Stamps and pairing: which samples a reader takes, and the slots of one sample."""

from __future__ import annotations

import math
from typing import Any, Sequence

from .events import EventLog, WARN

__all__ = ['finite', 'StampGate', 'SamplePairing']


_isfinite = math.isfinite


def finite(value: Any) -> bool:
    """Return whether a number, complex or tuple of them is finite throughout."""
    t = type(value)           # once per message: the exact types first, then the subclasses
    if t is float:
        return _isfinite(value)
    if t is complex:
        return _isfinite(value.real) and _isfinite(value.imag)
    if t is tuple or isinstance(value, tuple):
        return all(map(finite, value))
    if isinstance(value, complex):
        return _isfinite(value.real) and _isfinite(value.imag)
    return _isfinite(value)


class StampGate:
    """
    A reader's notion of "now" on one time line (see the module's rules).

    ``check(k, last)`` returns ``None`` to take sample ``k`` or the reason to reject it;
    ``last`` is the reader's last completed sample (-1: none). ``newest`` is the newest sample
    taken; ``reanchored`` counts the re-anchorings on a consistent new time line.
    """

    def __init__(self, max_gap: int = 24, confirm: int = 24,
                 streams: Sequence[str] = ('',)) -> None:
        if max_gap < 1 or confirm < 2:
            raise ValueError(f'StampGate needs max_gap >= 1 and confirm >= 2, got {max_gap} '
                             f'and {confirm}')
        self.max_gap = max_gap
        self.confirm = confirm
        self.streams = frozenset(streams)
        self.newest: int | None = None
        self.reanchored = 0
        # a new time line being confirmed: its latest sample, the streams that sample has
        # come on, and how many successive samples came on every stream
        self._cand: tuple[int, set, int] | None = None

    def check(self, k: int, last: int, evidence: bool = True, stream: str = '') -> str | None:
        """
        Return ``None`` (take ``k``) or the reason ('future', 'past', 'reanchor').

        ``evidence`` False (a non-finite value): the stamp neither moves ``newest`` nor, when
        rejected, counts towards a new time line, so a run of NaN samples stamped ahead cannot
        move the readers there. ``stream`` names the stream of a reader of several (the
        ``streams`` of the gate): a sample counts towards a new line once every stream has it.
        """
        newest = self.newest
        if newest is None:
            if k <= last:                  # before the loop's first sample (stamps are >= 0)
                return 'past'
            if evidence:                   # a NaN takes its slot but anchors nothing
                self.newest = k
            return None
        if k <= last:
            reason = 'past'
        elif k > max(newest, last) + self.max_gap:
            reason = 'future'
        else:
            if evidence:
                if k > newest:             # a run of NaN samples cannot walk "now" ahead
                    self.newest = k
                self._cand = None          # the present line is alive: no new one yet
            return None
        if evidence and (k < last - self.max_gap or reason == 'future'):
            if self._candidate(k, stream):
                return 'reanchor'
        return reason

    def _candidate(self, k: int, stream: str) -> bool:
        c = self._cand
        if c is not None and k == c[0]:
            seen, count = c[1], c[2]
            if stream in seen:
                return False                       # the same stream again: no evidence
            seen = seen | {stream}
        else:
            # the next sample of the candidate line, once its latest came on every stream
            go_on = c is not None and c[0] < k <= c[0] + 2 and c[1] >= self.streams
            seen, count = {stream}, (c[2] if go_on else 0)
        if seen >= self.streams:
            count += 1
        self._cand = (k, seen, count)
        if count >= self.confirm:
            self._cand = None
            self.newest = k
            self.reanchored += 1
            return True
        return False


class SamplePairing:
    """
    Pairs the messages of one sample that arrive on several streams (``keys``).

    ``put(k, key, value)`` returns the complete slot (a dict) once every key of sample ``k`` is
    in, else ``None``. Stamps go through a :class:`StampGate`; rejections are counted in
    ``log``. When a slot completes, older incomplete ones are dropped (``dropped``); at most
    ``limit`` incomplete slots are kept. ``reset()`` forgets the time line.
    """

    def __init__(self, keys: Sequence[str], log: EventLog, limit: int = 24000,
                 max_gap: int = 24, confirm: int = 24) -> None:
        self.keys = tuple(keys)
        self._known = frozenset(self.keys)
        self.log = log
        self.limit = limit
        self._gate_args = (max_gap, confirm)
        self.reset()

    def reset(self) -> None:
        """Forget every slot and the time line (the next sample anchors it)."""
        self.gate = StampGate(*self._gate_args, streams=self.keys)
        self.slots: dict[int, dict] = {}
        self._replaced: set[int] = set()     # samples where a finite value replaced a NaN
        self._nonfinite: dict[int, int] = {}   # the non-finite values a waiting slot holds
        self.last = -1
        self.dropped = 0
        self.clean = True                    # the last completed slot was finite throughout

    def has(self, k: int, key: str) -> bool:
        """Return whether a finite ``key`` of sample ``k`` is waiting in its slot."""
        slot = self.slots.get(k)
        return slot is not None and key in slot and finite(slot[key])

    def put(self, k: int, key: str, value: Any) -> dict | None:
        """Store one value; return the slot of ``k`` once it is complete and due."""
        if key not in self._known:
            raise KeyError(f'{key!r} is not one of the keys {self.keys}')
        ok = finite(value)
        verdict = self.gate.check(k, self.last, ok, key)
        if verdict == 'reanchor':
            self.log.add(WARN, k, f'{self.log.name}: the loop time line moved to sample {k} '
                                  f'({self.gate.confirm} successive samples): re-anchored')
            self.slots.clear()
            self._replaced.clear()
            self._nonfinite.clear()
            self.last = -1
        elif verdict is not None:
            self.log.reject(verdict, k, key)
            return None
        if not ok:
            self.log.reject('nonfinite', k, key)
        slot = self.slots.get(k)
        if slot is None:
            slot = self.slots[k] = {}
        elif key in slot:
            old = slot[key]
            if not (ok and not finite(old)):
                self.log.reject('conflict' if old != value and ok else 'duplicate', k, key)
                return None
            # a finite value replaces a NaN that came first (stamped ahead of the loop): the
            # sample's other real values are on their way too, so it waits for them
            self._replaced.add(k)
            self._nonfinite[k] -= 1
        if not ok:
            self._nonfinite[k] = self._nonfinite.get(k, 0) + 1
        slot[key] = value
        if len(slot) == len(self.keys) and self._due(k, slot):
            return self._complete(k, slot)
        if len(self.slots) > self.limit:
            for old_k in sorted(self.slots)[:len(self.slots) - self.limit]:
                self._drop(old_k)
        return None

    def _due(self, k: int, slot: dict) -> bool:
        """
        Return whether the complete slot of ``k`` is taken now.

        A slot of finite values is. One holding a NaN (a sensor's NaN) is taken only when it
        is the next sample, no NaN of it was replaced (then its real values are on their way)
        and it holds a finite value too: every sample of the loop does (the plant's applied
        voltage is finite), and a slot of NaNs alone, stamped just ahead of the loop by
        another participant, must not run the reader past the loop one sample at a time.
        It waits for the real values, which replace the NaNs.
        """
        bad = self._nonfinite.get(k, 0)
        if not bad:
            return True
        return (bad < len(slot) and k not in self._replaced
                and (self.last < 0 or k == self.last + 1))

    def _drop(self, k: int) -> None:
        del self.slots[k]
        self._replaced.discard(k)
        self._nonfinite.pop(k, None)
        self.dropped += 1

    def _complete(self, k: int, slot: dict) -> dict:
        self._replaced.discard(k)
        self.clean = not self._nonfinite.pop(k, 0)
        del self.slots[k]
        self.last = k
        if self.slots:
            for old_k in [j for j in self.slots if j < k]:
                self._drop(old_k)
        return slot
