"""
The optional libraries: pip packages with no rosdep key, each behind a pip extra.

A ROS user's ``rosdep install`` can install only what rosdistro has a key for. ``pyarrow``,
``distributed``, ``foxglove-sdk`` and ``motulator`` have none, so the features that need them
import them when used (:func:`require`) and, when one is absent, say in one line which extra
installs it; every other command works without them. ``setup.py``'s ``extras_require`` names
the same extras (a test checks the two against each other).
"""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ['EXTRAS', 'MissingExtra', 'require', 'missing_message']

#: module -> (pip extra, pip package, the feature that needs it)
EXTRAS: dict[str, tuple[str, str, str]] = {
    'pyarrow': ('parquet', 'pyarrow', "imdrive-sweep's Parquet store"),
    'distributed': ('dask', 'distributed', 'imdrive-sweep --backend dask'),
    'foxglove': ('live', 'foxglove-sdk', 'the live view (--foxglove)'),
    'motulator': ('crosscheck', 'motulator',
                  'imdrive-observer-check, imdrive-pwm-check and imdrive-fw-check '
                  '(Python >= 3.12)'),
}


class MissingExtra(ValueError):
    """An optional library is not installed (the message names the pip extra)."""


def missing_message(module: str) -> str:
    """Return the one line that says what needs ``module`` and which extra installs it."""
    extra, package, feature = EXTRAS[module]
    return (f"{feature} needs the '{package}' package, which is not installed: "
            f"pip install 'imdrive_sensorless[{extra}]'")


def require(module: str) -> ModuleType:
    """Import the optional ``module``, or raise :class:`MissingExtra` naming its extra."""
    if module not in EXTRAS:
        raise KeyError(f'{module!r} is not an optional library; they are {sorted(EXTRAS)}')
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtra(missing_message(module)) from None
