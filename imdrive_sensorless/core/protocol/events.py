"""State changes and rejection episodes of the loop's state machines."""

from __future__ import annotations

from collections import Counter
from typing import NamedTuple

__all__ = ['Event', 'EventLog', 'INFO', 'WARN', 'ERROR']

INFO, WARN, ERROR = 'info', 'warn', 'error'


class Event(NamedTuple):
    """One state change to log: level ('info', 'warn', 'error'), sample, text."""

    level: str
    sample: int
    text: str


class EventLog:
    """
    State changes for the node to log once, and rejection episodes.

    ``reject(reason, k, what)`` counts; the first rejection of a reason starts its episode and
    is an event naming the sample. ``period()`` (called once per diagnostics period) closes the
    episodes that saw no rejection in the period, with one summary event each.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self.events: list[Event] = []
        self.counts: Counter[str] = Counter()
        self._episode: dict[str, list] = {}            # reason -> [count, last k, in period]

    def add(self, level: str, k: int, text: str) -> None:
        """Record a state change."""
        self.events.append(Event(level, k, text))
        if len(self.events) > 1000:                       # a node that never drains
            del self.events[:500]

    def reject(self, reason: str, k: int, what: str) -> None:
        """Count one rejection; the first of an episode becomes an event."""
        self.counts[reason] += 1
        ep = self._episode.get(reason)
        if ep is None:
            self._episode[reason] = [1, k, True]
            self.add(WARN, k, f'{self.name}: rejected {what} at sample {k} ({reason}); more '
                              f'of these are summed until they stop')
        else:
            ep[0] += 1
            ep[1] = k
            ep[2] = True

    def period(self) -> None:
        """Close the rejection episodes that had no rejection since the last call."""
        for reason, ep in list(self._episode.items()):
            if ep[2]:
                ep[2] = False
                continue
            del self._episode[reason]
            self.add(INFO, ep[1], f'{self.name}: {reason} rejections stopped: {ep[0]} in the '
                                  f'episode, the last at sample {ep[1]}')

    @property
    def rejecting(self) -> bool:
        """Return whether a rejection episode is open."""
        return bool(self._episode)

    def drain(self) -> list[Event]:
        """Return and forget the pending events."""
        out, self.events = self.events, []
        return out
