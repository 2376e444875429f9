"""
The estimators' kernels by number, so that one compiled loop runs whichever is asked for.

numba caches a kernel that takes another kernel as an argument for the process that compiled
it only, so every new process would compile the closed loop again; a number and a branch cache
like any kernel. Each estimator class names its ``kernel_step``; :func:`kind_of` gives its
number.
"""

from __future__ import annotations

from .ekf import ekf_step
from .mras import mras_step
from .reduced_observer import rfo_step
from .sensorless_step import _series, _store, sensorless_step
from ..jit import called, kernel

__all__ = ['SENSORLESS', 'EKF', 'MRAS', 'RFO', 'kind_of', 'estimator_step', 'estimator_run']

STEPS = (sensorless_step, ekf_step, mras_step, rfo_step)   # a kind's number is its place here
SENSORLESS, EKF, MRAS, RFO = range(len(STEPS))
_SENSORLESS, _EKF, _MRAS, _RFO = (called(step) for step in STEPS)


def kind_of(estimator) -> int:
    """Return the number of ``estimator``'s kernel (its class's ``kernel_step``)."""
    return STEPS.index(estimator.kernel_step)


@kernel
def estimator_step(kind, C, s, h, u, i):
    """Run the sample kernel of estimator ``kind`` (one of ``SENSORLESS`` .. ``RFO``)."""
    if kind == EKF:
        return _EKF(C, s, h, u, i)
    if kind == MRAS:
        return _MRAS(C, s, h, u, i)
    if kind == RFO:
        return _RFO(C, s, h, u, i)
    return _SENSORLESS(C, s, h, u, i)


def _run_sensorless(C, s, h, u, i):
    out = _series(u.shape[0])
    for j in range(u.shape[0]):
        _store(out, j, sensorless_step(C, s, h, u[j], i[j]))
    return out


def _run_ekf(C, s, h, u, i):
    out = _series(u.shape[0])
    for j in range(u.shape[0]):
        _store(out, j, ekf_step(C, s, h, u[j], i[j]))
    return out


def _run_mras(C, s, h, u, i):
    out = _series(u.shape[0])
    for j in range(u.shape[0]):
        _store(out, j, mras_step(C, s, h, u[j], i[j]))
    return out


def _run_rfo(C, s, h, u, i):
    out = _series(u.shape[0])
    for j in range(u.shape[0]):
        _store(out, j, rfo_step(C, s, h, u[j], i[j]))
    return out


# one loop per kind with its sample inlined, in the order of STEPS (docs/benchmarks.md: `run`
# against a sample called); each compiles when first asked for
_RUNS = tuple(called(run) for run in (_run_sensorless, _run_ekf, _run_mras, _run_rfo))


def estimator_run(kind, C, s, h, u, i):
    """Run estimator ``kind``'s sample over whole arrays; return the estimate fields as arrays."""
    return _RUNS[kind](C, s, h, u, i)
