"""
Speed references as data: piecewise-linear profiles that express steps, ramps and trapezoids.

A profile is a list of ``(t_s, w_mech_rad_s)`` points, linear between points and constant after
the last. Two points at the same time make a step (the later one holds from that instant).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
import math
from typing import Any, Sequence

__all__ = ['SpeedProfile']


@dataclass(frozen=True)
class SpeedProfile:
    """Piecewise-linear mechanical speed reference (rad/s) over time (s)."""

    points: tuple[tuple[float, float], ...] = ((0.0, 0.0),)

    def __post_init__(self) -> None:
        pts = tuple((float(t), float(w)) for t, w in self.points)
        if not pts:
            raise ValueError('SpeedProfile.points must hold at least one [t_s, w_rad_s] point')
        for t, w in pts:
            if not (math.isfinite(t) and math.isfinite(w)):
                raise ValueError(f'SpeedProfile.points entries must be finite, got {(t, w)!r}')
        times = [t for t, _ in pts]
        if any(b < a for a, b in zip(times, times[1:])):
            raise ValueError(f'SpeedProfile.points times must not decrease, got {times!r}')
        object.__setattr__(self, 'points', pts)
        object.__setattr__(self, '_times', times)

    @classmethod
    def from_data(cls, data: Any, *, where: str = 'speed_reference') -> SpeedProfile:
        """Build from ``[[t, w], ...]`` or ``{points: [[t, w], ...]}``."""
        if isinstance(data, dict):
            unknown = sorted(set(data) - {'points'})
            if unknown:
                raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: ['points']")
            data = data.get('points')
        if not isinstance(data, Sequence) or isinstance(data, str):
            raise ValueError(f'{where}: expected a list of [t_s, w_mech_rad_s] points, got '
                             f'{data!r}')
        try:
            pts = tuple((float(t), float(w)) for t, w in data)
        except (TypeError, ValueError):
            raise ValueError(f'{where}: every point must be a pair [t_s, w_mech_rad_s], got '
                             f'{data!r}') from None
        try:
            return cls(points=pts)
        except ValueError as err:
            raise ValueError(f'{where}: {err}') from None

    def __call__(self, t_s: float) -> float:
        """Return the reference (rad/s) at time ``t_s``."""
        pts = self.points
        k = bisect.bisect_right(self._times, t_s)
        if k == 0:
            return pts[0][1]
        if k == len(pts):
            return pts[-1][1]
        (t0, w0), (t1, w1) = pts[k - 1], pts[k]
        return w0 + (w1 - w0) * (t_s - t0) / (t1 - t0)

    @property
    def end_s(self) -> float:
        """Time of the last point (s)."""
        return self.points[-1][0]
