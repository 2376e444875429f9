"""
Compiling the hot paths: one implementation, run compiled by numba or as plain Python.

Every kernel is a plain Python function over floats, complex numbers and numpy arrays,
decorated with :func:`kernel` (``numba.njit``) or :func:`parallel_kernel` (the same with
``parallel=True``, for loops over a batch written with :func:`prange`). With
``NUMBA_DISABLE_JIT=1`` numba leaves the functions as they are, so the very same code runs in
the interpreter (the test suite runs the core tests that way too).

A kernel takes its constants as a float64 array and turns them into a named tuple with a small
kernel of its own (e.g. ``flux_filter.unpack_constants``), so the equations read ``c.e11`` both
compiled and in Python; a named tuple passed from Python costs ~3 us per call to unbox, an array
~0.1 us.

**The cache.** Compiled kernels are cached on disk, so a process after the first loads them
instead of compiling. numba checks only the source file of the function it caches, while a
kernel inlines kernels of other modules; so the cache lives in a directory named after a hash of
every source file of ``core`` and of the Python and numba versions, under ``$NUMBA_CACHE_DIR``
when it is set, else ``$XDG_CACHE_HOME/imdrive_sensorless`` (default
``~/.cache/imdrive_sensorless``). Any change of the core's code starts a new directory;
directories unused for 30 days are removed. It also keeps the cache out of an installed
package's directory, which may be read-only.
"""

from __future__ import annotations

from collections import namedtuple
import hashlib
import os
from pathlib import Path
import shutil
import sys
import time

import numba

__all__ = ['kernel', 'called', 'parallel_kernel', 'prange', 'cache_dir', 'layout', 'array_slot',
           'complex_slot']

prange = numba.prange

_PRUNE_AFTER_S = 30 * 86400.0


def _sources_digest() -> str:
    core = Path(__file__).resolve().parent
    h = hashlib.sha256()
    # a cache belongs to one interpreter and one numba: two venvs (make test, make test-noble)
    # share the directory's parent without overwriting each other's entries
    h.update(f'{sys.version_info[:2]} numba {numba.__version__}'.encode())
    for path in sorted(core.rglob('*.py')):
        h.update(str(path.relative_to(core)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _base_dir() -> Path:
    if os.environ.get('NUMBA_CACHE_DIR'):
        return Path(os.environ['NUMBA_CACHE_DIR'])
    xdg = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(xdg) / 'imdrive_sensorless'


def _prune(base: Path, keep: Path) -> None:
    """Remove the cache directories of other sources that were not used for 30 days."""
    now = time.time()
    for old in base.glob('kernels-*'):
        try:
            if old != keep and now - old.stat().st_mtime > _PRUNE_AFTER_S:
                shutil.rmtree(old, ignore_errors=True)
        except OSError:
            pass


def _use_cache_dir() -> Path:
    base = _base_dir()
    path = base / f'kernels-{_sources_digest()}'
    try:
        path.mkdir(parents=True, exist_ok=True)
        os.utime(path)
    except OSError:
        return path                  # numba then falls back to its own locations
    numba.config.CACHE_DIR = str(path)
    _prune(base, path)
    return path


cache_dir = _use_cache_dir()


def kernel(fn):
    """
    Compile ``fn`` with numba (nopython, cached), inlined into the kernels that call it.

    Inlining (numba's ``inline='always'``) takes the call overhead out of a sample
    (``docs/benchmarks.md``: the estimator's ``run``).
    """
    return numba.njit(cache=True, inline='always')(fn)


def called(k):
    """
    Return kernel ``k`` compiled once as a function of its own (not inlined where called).

    For a kernel that big callers reach through a branch (:mod:`.estimation.kernel_kinds`):
    inlining all of them made the closed loop take ~30 s to compile; a call costs a few ns.
    """
    fn = getattr(k, 'py_func', k)            # (the function itself with NUMBA_DISABLE_JIT)
    return numba.njit(cache=True)(fn)


def parallel_kernel(fn):
    """Compile ``fn`` with numba's parallel loops (``prange``), cached."""
    return numba.njit(cache=True, parallel=True)(fn)


def layout(name: str, slots: str) -> tuple[tuple, int]:
    """
    Return the slot layout of a kernel's float64 array, and its length.

    ``slots`` names the slots in order, separated by blanks; ``NAME:n`` is a block of ``n``
    slots. The layout is a named tuple (class ``name``) whose field ``NAME`` is the index of
    that slot (of a block's first), so a kernel reads ``s[S.NAME]`` compiled (numba takes a
    global tuple as a constant) and in Python alike, and a slot inserted moves every later one
    with it.
    """
    fields, index, at = [], [], 0
    for item in slots.split():
        field, _, width = item.partition(':')
        n = int(width) if width else 1
        if n < 0:
            raise ValueError(f'layout {name}: slot {field} has a negative width {n}')
        fields.append(field)
        index.append(at)
        at += n
    return namedtuple(name, fields)(*index), at


def array_slot(array: str, i: int, doc: str, kind: type = float) -> property:
    """
    Return a property over slot ``i`` of the float64 state array ``self.<array>``.

    A kernel keeps its state in such an array; the property reads it as ``kind`` (float, int
    or bool) and writes it back as a float.
    """
    def get(self):
        return kind(getattr(self, array)[i])

    def put(self, value):
        getattr(self, array)[i] = float(value)
    return property(get, put, doc=doc)


def complex_slot(array: str, i: int, doc: str) -> property:
    """Return a property over the complex number in slots ``i``, ``i + 1`` of ``self.<array>``."""
    def get(self):
        a = getattr(self, array)
        return complex(a[i], a[i + 1])

    def put(self, value):
        a = getattr(self, array)
        a[i], a[i + 1] = value.real, value.imag
    return property(get, put, doc=doc)
