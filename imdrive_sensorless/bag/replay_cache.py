"""
A bag's decoded replay inputs, cached beside it so that a second comparison does not read it.

:func:`~.replay.load_replay` reads and decodes a bag into sample-aligned arrays. The arrays
are written to ``.imdrive-replay-cache.npz`` in the bag directory (``FILE.mcap`` gives
``FILE.mcap.imdrive-replay-cache.npz``), under a key made of: the cache format, the load's
options (topic remap, sample period), and for ``metadata.yaml`` and each ``.mcap`` file its
name, size, modification time and a SHA-256 of its MCAP summary section (the last 64 KiB when
it has none). Anything that changes a file changes the key, and a stale or unreadable cache is
read again from the bag. A bag whose directory cannot be written is read each time.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
import struct
from typing import Any

import numpy as np

__all__ = ['ARRAYS', 'cache_path', 'cache_key', 'load_cached', 'store']

FORMAT = 1
SUFFIX = '.imdrive-replay-cache.npz'
_TAIL = 64 * 1024
# the arrays of a ReplayData, in its field order
ARRAYS = ('k', 't', 'u', 'i', 'w_encoder', 'theta_encoder', 'w_true', 'psi_true', 'u_dc')


def cache_path(bag: Path) -> Path:
    """Return where the cache of ``bag`` (directory or ``.mcap`` file) lives."""
    return bag / SUFFIX if bag.is_dir() else bag.with_name(bag.name + SUFFIX)


def _summary_digest(f: Path) -> str:
    """SHA-256 of the MCAP summary section of ``f`` (its last 64 KiB when there is none)."""
    size = f.stat().st_size
    with open(f, 'rb') as fh:
        start = max(size - _TAIL, 0)
        if size >= 8 + 29 + 8:
            # footer: opcode 0x02, length 20, summary_start u64, summary_offset_start u64, crc
            fh.seek(size - 8 - 29)
            foot = fh.read(29)
            if foot[0] == 0x02:
                summary_start = struct.unpack_from('<Q', foot, 9)[0]
                if 0 < summary_start < size:
                    start = summary_start
        fh.seek(start)
        return hashlib.sha256(fh.read()).hexdigest()


def cache_key(bag: Path, files: list[Path], options: dict[str, Any]) -> str:
    """Return the key of a load of ``bag`` (its ``.mcap`` ``files``) with ``options``."""
    parts: list[Any] = [FORMAT, options]
    meta = bag / 'metadata.yaml'
    for f in ([meta] if meta.is_file() else []) + list(files):
        st = f.stat()
        parts.append([f.name, st.st_size, st.st_mtime_ns,
                      _summary_digest(f) if f.suffix == '.mcap' else ''])
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()


def load_cached(bag: Path, key: str) -> dict[str, Any] | None:
    """Return the cached arrays and fields of ``bag`` under ``key``, or None."""
    path = cache_path(bag)
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z['key']) != key:
                return None
            out: dict[str, Any] = {n: (z[n] if n in z.files else None) for n in ARRAYS}
            out['T_s'] = float(z['T_s'])
            out['complete'] = bool(z['complete'])
            out['warnings'] = [str(w) for w in z['warnings']]
            out['topics'] = json.loads(str(z['topics']))
            return out
    except (OSError, ValueError, KeyError, EOFError):
        return None


def store(bag: Path, key: str, arrays: dict[str, Any], T_s: float, complete: bool,
          warnings: list[str], topics: dict[str, str]) -> bool:
    """Write the cache of ``bag``; return False (and leave nothing) when it cannot."""
    path = cache_path(bag)
    tmp = path.with_name(f'{path.name}.{os.getpid()}.tmp')
    fields = {n: a for n, a in arrays.items() if a is not None}
    try:
        with open(tmp, 'wb') as fh:
            np.savez(fh, key=np.array(key), T_s=np.array(T_s), complete=np.array(complete),
                     warnings=np.array(warnings, dtype=str), topics=np.array(json.dumps(topics)),
                     **fields)
        os.replace(tmp, path)
        return True
    except OSError:
        try:
            tmp.unlink()
        except OSError:
            pass
        return False
