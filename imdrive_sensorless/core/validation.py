"""Checks shared by the configuration dataclasses: numbers, positive values, data to dataclass."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Mapping

import numpy as np

__all__ = ['require_positive', 'require_nonnegative', 'as_float', 'as_int', 'dataclass_from']


def require_positive(owner: str, **values: float) -> None:
    """Raise ``ValueError`` naming the first value that is not finite and > 0."""
    for name, value in values.items():
        if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
            raise ValueError(f'{owner}.{name} must be a number, got {value!r}')
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(f'{owner}.{name} must be finite and > 0, got {value!r}')


def require_nonnegative(owner: str, **values: float) -> None:
    """Raise ``ValueError`` naming the first value that is not a finite number >= 0 (no bool)."""
    for name, value in values.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f'{owner}.{name} must be finite and >= 0, got {value!r}')


def as_float(value: Any, where: str) -> float:
    """Return ``value`` as a float; ``ValueError`` naming ``where`` if it is not a number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{where} must be a number, got {value!r}')
    return float(value)


def as_int(value: Any, where: str) -> int:
    """Return ``value`` as an int; ``ValueError`` naming ``where`` if it is not an integer."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f'{where} must be an integer, got {value!r}')
    return int(value)


def dataclass_from(typ: type, data: Any, where: str,
                   nested: Mapping[str, Callable[[Any, str], Any]] | None = None,
                   lists_to_tuples: bool = False) -> Any:
    """
    Build the dataclass ``typ`` from plain data (e.g. parsed YAML).

    Keys that are not fields raise ``ValueError`` naming them; ``nested[key](value, where)``
    builds a sub-object; a ``TypeError``/``ValueError`` of the constructor is re-raised as
    ``ValueError`` prefixed with ``where``.
    """
    if not isinstance(data, Mapping):
        raise ValueError(f'{where}: expected a mapping, got {type(data).__name__}')
    names = {f.name for f in dataclasses.fields(typ)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f'{where}: unknown key(s) {unknown}; allowed: {sorted(names)}')
    values = {k: tuple(v) if lists_to_tuples and isinstance(v, list) else v
              for k, v in data.items()}
    for key, build in (nested or {}).items():
        if key in values:
            values[key] = build(values[key], f'{where}.{key}')
    try:
        return typ(**values)
    except (TypeError, ValueError) as err:
        raise ValueError(f'{where}: {err}') from None
