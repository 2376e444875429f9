"""
Load torque: piecewise profiles, viscous friction, powder brake and driving loads.

Sign convention: a positive load torque opposes positive speed (motoring); a negative value in a
``constant`` profile drives the shaft (regenerating operation of the motor). A ``brake`` profile
gives the torque of a powder brake, always opposing motion and smooth through zero speed:
``T_set tanh(w / w_smooth)``.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
import math
from typing import Any, Mapping, Sequence

from ..jit import kernel

__all__ = ['LoadProfile', 'load_torque']

_MODES = ('constant', 'brake')


@dataclass(frozen=True)
class LoadProfile:
    """
    Piecewise-constant load torque in time plus viscous friction.

    Parameters
    ----------
    steps : sequence of (t_s, torque_n_m)
        From time ``t_s`` (s) on the set torque is ``torque_n_m`` (N m); zero before the first.
    mode : str
        ``'constant'`` (the torque as given, driving when negative) or ``'brake'``.
    viscous_n_m_s : float
        Extra viscous load coefficient (N m s / rad), opposing motion.
    brake_smooth_rad_s : float
        Speed over which the brake torque reverses (rad/s).

    """

    steps: tuple[tuple[float, float], ...] = ()
    mode: str = 'constant'
    viscous_n_m_s: float = 0.0
    brake_smooth_rad_s: float = 0.5

    def __post_init__(self) -> None:
        if self.mode not in _MODES:
            raise ValueError(f'LoadProfile.mode must be one of {_MODES}, got {self.mode!r}')
        steps = tuple((float(t), float(v)) for t, v in self.steps)
        for t, v in steps:
            if not (math.isfinite(t) and math.isfinite(v)):
                raise ValueError(f'LoadProfile.steps entries must be finite, got {(t, v)!r}')
        times = [t for t, _ in steps]
        if times != sorted(times):
            raise ValueError(f'LoadProfile.steps times must be increasing, got {times!r}')
        if self.mode == 'brake' and any(v < 0.0 for _, v in steps):
            raise ValueError('LoadProfile.steps: a brake torque cannot be negative (a powder '
                             'brake cannot drive); use mode "constant" for a driving load')
        if not (math.isfinite(self.viscous_n_m_s) and self.viscous_n_m_s >= 0.0):
            raise ValueError(f'LoadProfile.viscous_n_m_s must be >= 0, got '
                             f'{self.viscous_n_m_s!r}')
        if not (math.isfinite(self.brake_smooth_rad_s) and self.brake_smooth_rad_s > 0.0):
            raise ValueError(f'LoadProfile.brake_smooth_rad_s must be > 0, got '
                             f'{self.brake_smooth_rad_s!r}')
        object.__setattr__(self, 'steps', steps)
        object.__setattr__(self, '_times', times)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any] | None, *, where: str = 'load') -> LoadProfile:
        """Build from ``{steps: [[t, T], ...], mode, viscous_n_m_s, brake_smooth_rad_s}``."""
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ValueError(f'{where}: expected a mapping, got {type(data).__name__}')
        allowed = {'steps', 'mode', 'viscous_n_m_s', 'brake_smooth_rad_s'}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ValueError(f'{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}')
        steps: Sequence = data.get('steps', ())
        try:
            pairs = tuple((float(t), float(v)) for t, v in steps)
        except (TypeError, ValueError) as err:
            raise ValueError(f'{where}.steps must be a list of [t_s, torque_n_m] pairs: '
                             f'{err}') from None
        try:
            return cls(steps=pairs, mode=data.get('mode', 'constant'),
                       viscous_n_m_s=float(data.get('viscous_n_m_s', 0.0)),
                       brake_smooth_rad_s=float(data.get('brake_smooth_rad_s', 0.5)))
        except ValueError as err:
            raise ValueError(f'{where}: {err}') from None

    def set_torque(self, t_s: float) -> float:
        """Return the profile (set) torque (N m) at a time, before brake and friction."""
        k = bisect.bisect_right(self._times, t_s)
        return self.steps[k - 1][1] if k else 0.0

    def torque(self, t_s: float, w_mech: float) -> float:
        """Return the load in N m at time ``t_s`` and speed ``w_mech`` (rad/s)."""
        return load_torque(self.set_torque(t_s), float(self.mode == 'brake'),
                           self.brake_smooth_rad_s, self.viscous_n_m_s, 1.0, 0.0, float(w_mech))


@kernel
def load_torque(T_set, brake, smooth, visc, scale, offset, w_mech):
    """
    Load torque (N m) at speed ``w_mech`` (rad/s) of a profile whose set torque is ``T_set``.

    ``brake`` (1.0 or 0.0) turns the set torque into a powder brake's ``T_set tanh(w /
    smooth)``; ``visc`` adds viscous friction; ``scale`` and ``offset`` are the plant's live
    multiplier and extra torque: ``scale (base + visc w) + offset``.
    """
    base = T_set * math.tanh(w_mech / smooth) if brake else T_set
    return scale * (base + visc * w_mech) + offset
