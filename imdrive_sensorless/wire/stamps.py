"""
Sample ``k`` <-> header stamp: the stamp of every sample-carrying message is ``k T_s``.

Stamps are integer nanoseconds on the wire (``sec``, ``nanosec``); ``k T_s`` is rounded to the
nearest nanosecond, and a stamp maps back to the nearest sample. The functions take Python ints
or numpy arrays (element-wise) alike.
"""

from __future__ import annotations

import numpy as np

__all__ = ['NS_PER_S', 'stamp_ns', 'sample_of_ns', 'split_ns', 'join_ns']

NS_PER_S = 1_000_000_000


def stamp_ns(k, T_s: float):
    """Return the stamp of sample ``k`` in integer nanoseconds (``k T_s``, rounded)."""
    if isinstance(k, np.ndarray):
        return np.round(k * T_s * 1e9).astype(np.int64)
    return int(round(k * T_s * 1e9))


def sample_of_ns(t_ns, T_s: float):
    """Return the sample index of a stamp in integer nanoseconds (the nearest sample)."""
    if isinstance(t_ns, np.ndarray):
        return np.round(t_ns / (T_s * 1e9)).astype(np.int64)
    return int(round(t_ns / (T_s * 1e9)))


def split_ns(t_ns):
    """Return ``(sec, nanosec)`` of a stamp in nanoseconds (the header's two fields)."""
    return t_ns // NS_PER_S, t_ns % NS_PER_S


def join_ns(sec, nanosec):
    """Return the stamp in nanoseconds of the header fields ``sec`` and ``nanosec``."""
    return sec * NS_PER_S + nanosec
