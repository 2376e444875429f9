"""
One syntax for changing a configuration: a key and an absolute or a relative value.

A value is absolute (``q_flux: 2.0e-2``, ``R_s: 3.1``, ``--set q_flux=2e-3``) or a signed
percentage, a change relative to the value it replaces (``R_s: +30%``, ``--set L_m=-20%``).
Every tool takes its changes through here: ``imdrive-sim --set``, ``imdrive-replay --set``,
``imdrive-robustness --plant`` and a scenario's ``plant.overrides``, ``estimator.overrides``
and ``controller`` (the command-line text is parsed by :func:`imdrive_sensorless.config.
parse_assignments`).

The motor keys (:data:`MOTOR_KEYS`) change a motor; they are resolved to relative deviations of
the base motor (:func:`motor_deviations`) and applied by :func:`deviate`: ``R_s``, ``R_r`` and
``L_m`` with the leakage inductances held (a magnetising-inductance change moves ``L_s`` and
``L_r`` with it, as :func:`~imdrive_sensorless.core.params.detune` does), then ``L_s`` and
``L_r`` where they are given (their leakage changes).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, MISSING, replace
import math
from typing import Any, Mapping

from .params import detune, MotorParams

__all__ = ['MOTOR_KEYS', 'Relative', 'as_setting', 'split_motor', 'motor_deviations',
           'deviate', 'resolve', 'defaults', 'apply_settings']

MOTOR_KEYS = ('R_s', 'R_r', 'L_m', 'L_s', 'L_r')


@dataclass(frozen=True)
class Relative:
    """A change relative to the value it replaces: ``Relative(0.3)`` is ``+30%``."""

    fraction: float

    def __str__(self) -> str:
        return f'{100.0 * self.fraction:+g}%'

    def of(self, base: float) -> float:
        """Return the changed value of ``base``."""
        return base * (1.0 + self.fraction)


def as_setting(value: Any, where: str) -> Any:
    """Return ``value`` with a percentage string (``'+30%'``) as a :class:`Relative`."""
    if isinstance(value, str) and value.strip().endswith('%'):
        text = value.strip()[:-1]
        try:
            frac = float(text) / 100.0
        except ValueError:
            frac = math.nan
        if not math.isfinite(frac) or frac <= -1.0:
            raise ValueError(f'{where}: a relative change is a signed percentage above -100% '
                             f'(e.g. +30%), got {value!r}')
        return Relative(frac)
    return value


def split_motor(settings: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Return ``(motor keys, the other keys)`` of ``settings``."""
    motor = {k: v for k, v in settings.items() if k in MOTOR_KEYS}
    return motor, {k: v for k, v in settings.items() if k not in MOTOR_KEYS}


def motor_deviations(base: MotorParams, changes: Mapping[str, Any],
                     where: str) -> dict[str, float]:
    """Return the motor ``changes`` (absolute or :class:`Relative`) as deviations of ``base``."""
    out = {}
    for key, value in changes.items():
        if key not in MOTOR_KEYS:
            raise ValueError(f'{where}: {key!r} is not a motor parameter; motor keys: '
                             f'{", ".join(MOTOR_KEYS)}')
        if isinstance(value, Relative):
            frac = value.fraction
        elif isinstance(value, (int, float)) and not isinstance(value, bool) \
                and math.isfinite(value) and value > 0.0:
            frac = float(value) / getattr(base, key) - 1.0
        else:
            raise ValueError(f'{where}.{key}: an absolute value > 0 or a change such as '
                             f'+30%, got {value!r}')
        out[key] = frac
    return out


def deviate(motor: MotorParams, deviations: Mapping[str, float]) -> MotorParams:
    """
    Return ``motor`` with relative ``deviations`` of :data:`MOTOR_KEYS` applied (see above).

    A key that is not a motor parameter, or a deviation that is not a finite number above
    -100 %, raises ``ValueError`` naming it.
    """
    for key, frac in deviations.items():
        if key not in MOTOR_KEYS:
            raise ValueError(f'deviation {key!r} is not a motor parameter; motor keys: '
                             f'{", ".join(MOTOR_KEYS)}')
        if isinstance(frac, bool) or not isinstance(frac, (int, float)) \
                or not math.isfinite(frac) or frac <= -1.0:
            raise ValueError(f'deviation {key}: a finite fraction above -1 (-100 %), '
                             f'got {frac!r}')
    held = {k: deviations[k] for k in ('R_s', 'R_r', 'L_m') if k in deviations}
    out = detune(motor, **held) if held else motor
    own = {k: getattr(motor, k) * (1.0 + deviations[k]) for k in ('L_s', 'L_r')
           if k in deviations}
    return out.replace(**own) if own else out


def resolve(settings: Mapping[str, Any], base: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Return ``settings`` with each :class:`Relative` taken of its value in ``base``."""
    out = {}
    for key, value in settings.items():
        if isinstance(value, Relative):
            b = base.get(key)
            if isinstance(b, bool) or not isinstance(b, (int, float)):
                raise ValueError(f'{where}.{key}: a relative change needs a number, and '
                                 f'{key} is {b!r}')
            value = value.of(float(b))
        out[key] = value
    return out


def defaults(cls: type) -> dict[str, Any]:
    """Return the plain default values of the dataclass ``cls`` (what a change replaces)."""
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}


def apply_settings(config: Any, settings: Mapping[str, Any], where: str) -> Any:
    """
    Return the dataclass ``config`` with ``settings`` replaced (each absolute or relative).

    Unknown keys and invalid values raise ``ValueError`` naming ``where`` and the key.
    """
    names = {f.name for f in fields(config)}
    unknown = sorted(set(settings) - names)
    if unknown:
        raise ValueError(f'{where}: unknown setting(s) {unknown}')
    values = resolve(settings, {k: getattr(config, k) for k in settings}, where)
    try:
        return replace(config, **values)
    except (TypeError, ValueError) as err:
        raise ValueError(f'{where}: {err}') from None
