"""
Where a sweep's batches run: in this process, in local worker processes, or on a Dask cluster.

Every backend runs the same :func:`~..core.sweep.batch.run_batch` on the same batches, so a run's
row is the same wherever it ran. Results come back as batches finish (not in order).

``dask``: a batch is one task of a ``distributed`` cluster (``dask scheduler`` and ``dask worker
ADDRESS`` on the hosts). The spec and the loaded scenarios travel to the workers once (scattered);
the workers run this package's code, so they need the package installed, at the version of the
client (checked before any task is sent). :meth:`DaskBackend.map_tasks` sends other work the
same way (``imdrive-tune``'s cost evaluations, a population at a time).
"""

from __future__ import annotations

from concurrent.futures import as_completed, ProcessPoolExecutor
import multiprocessing
import os
from typing import Any, Callable, Iterator, Mapping, Sequence

from ..core.sim.scenario import Scenario
from ..core.sweep.batch import run_batch
from ..core.sweep.spec import Batch, SweepSpec
from ..optional import MissingExtra, require

__all__ = ['run_local', 'run_processes', 'DaskBackend', 'package_version', 'BackendError',
           'check_backend']

Rows = list[dict[str, Any]]


class BackendError(RuntimeError):
    """A backend cannot run the sweep (the message says why)."""


def check_backend(backend: str, scheduler: str | None) -> None:
    """Refuse ``--backend dask`` without ``--scheduler``, and a scheduler for another backend."""
    if backend == 'dask' and not scheduler:
        raise ValueError('--backend dask needs --scheduler ADDRESS (e.g. tcp://host:8786)')
    if scheduler and backend != 'dask':
        raise ValueError('--scheduler is for --backend dask')


def package_version() -> str:
    """Return the installed version of this package (what the workers must run too)."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version('imdrive_sensorless')
    except PackageNotFoundError:
        return 'not installed'


def run_local(spec: SweepSpec, batches: Sequence[Batch], scenarios: Mapping[str, Scenario]
              ) -> Iterator[tuple[Batch, Rows]]:
    """Run the batches one after the other in this process (each in parallel over its runs)."""
    for b in batches:
        yield b, run_batch(spec, b, scenarios)


_WORKER: dict[str, Any] = {}


def _init_worker(spec: SweepSpec, scenarios: Mapping[str, Scenario], threads: int) -> None:
    import numba
    numba.set_num_threads(threads)
    _WORKER.update(spec=spec, scenarios=scenarios)


def _worker_batch(batch: Batch) -> Rows:
    return run_batch(_WORKER['spec'], batch, _WORKER['scenarios'])


def run_processes(spec: SweepSpec, batches: Sequence[Batch], scenarios: Mapping[str, Scenario],
                  workers: int) -> Iterator[tuple[Batch, Rows]]:
    """Run the batches in ``workers`` local processes, the cores shared out among them."""
    threads = max(1, (os.cpu_count() or 1) // workers)
    ctx = multiprocessing.get_context('spawn')
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                             initargs=(spec, dict(scenarios), threads)) as pool:
        futures = {pool.submit(_worker_batch, b): b for b in batches}
        try:
            for f in as_completed(futures):
                yield futures[f], f.result()
        finally:
            for f in futures:
                f.cancel()


class DaskBackend:
    """A connection to a ``distributed`` scheduler; :meth:`run` sends one task per batch."""

    def __init__(self, address: str, timeout_s: float = 5.0) -> None:
        try:
            Client = require('distributed').Client
        except MissingExtra as err:
            raise BackendError(str(err)) from None
        try:
            self.client = Client(address, timeout=f'{timeout_s}s', set_as_default=False)
        except (OSError, TimeoutError, ValueError) as err:
            raise BackendError(f'the scheduler at {address} does not answer '
                               f'({type(err).__name__}: {err})') from None
        try:
            ours = package_version()
            theirs = self.client.run(package_version)
            if not theirs:
                raise BackendError(f'the scheduler at {address} has no workers')
            wrong = {w: v for w, v in theirs.items() if v != ours}
            if wrong:
                w, v = next(iter(wrong.items()))
                raise BackendError(f'worker {w} runs imdrive_sensorless {v}, this client '
                                   f'{ours} ({len(wrong)} of {len(theirs)} workers differ)')
        except BackendError:
            self.close()
            raise

    @property
    def n_workers(self) -> int:
        """Return the number of workers the scheduler has now."""
        return len(self.client.scheduler_info(n_workers=-1)['workers'])

    def run(self, spec: SweepSpec, batches: Sequence[Batch], scenarios: Mapping[str, Scenario]
            ) -> Iterator[tuple[Batch, Rows]]:
        """Send the batches as tasks; yield each as it finishes."""
        from distributed import as_completed as completed
        # in a list (a dict would be scattered value by value), under new keys (an earlier
        # run's data of the same content may still be being released)
        spec_f, scen_f = self.client.scatter([spec, dict(scenarios)], broadcast=True,
                                             hash=False)
        futures = {self.client.submit(run_batch, spec_f, b, scen_f, pure=False): b
                   for b in batches}
        try:
            for f in completed(futures, loop=self.client.loop):
                yield futures[f], f.result()
        finally:
            self.client.cancel(list(futures))

    def map_tasks(self, fn: Callable[..., Any], items: Sequence[Any], *shared: Any) -> list[Any]:
        """
        Return ``[fn(item, *shared) for item in items]``, one task per item, in order.

        ``shared`` travels to the workers once (scattered); ``fn`` must be importable there.
        """
        shared_f = self.client.scatter(list(shared), broadcast=True, hash=False)
        futures = [self.client.submit(fn, item, *shared_f, pure=False) for item in items]
        try:
            return self.client.gather(futures)
        finally:
            self.client.cancel(futures)

    def close(self) -> None:
        """Close the connection (the cluster keeps running)."""
        self.client.close()
