"""
``imdrive-sweep``: closed-loop runs over parameters, scenarios, estimators and seeds, at scale.

``imdrive-sweep SPEC.yaml --out DIR`` expands the spec (``config/sweeps/``; see
``docs/nodes.md``) into numbered runs, runs them in batches of the compiled batched closed loop
(here, in ``--workers`` local processes, or on a Dask cluster with ``--backend dask
--scheduler ADDRESS``) and writes a row per run to ``DIR/runs.parquet`` (``--csv``: also
``runs.csv``). ``--resume`` continues a killed sweep. ``imdrive-sweep report DIR`` prints the
summary table and writes the plots.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time
from typing import Sequence

from ._progress import Progress
from ..config import (estimator_presets, load_scenario, package_config_dir, parse_yaml,
                      read_config_text)
from ..core.sweep.spec import MAX_RUNS
from ..optional import require

__all__ = ['main']


def _run_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-sweep',
                                 description=__doc__.strip().split('\n\n')[0],
                                 epilog='imdrive-sweep report DIR --help: the report')
    ap.add_argument('spec', metavar='SPEC.yaml',
                    help='the sweep spec (a path, or the name of one in config/sweeps/)')
    ap.add_argument('--out', type=Path, required=True, help='output directory')
    ap.add_argument('--backend', choices=('local', 'dask'), default='local')
    ap.add_argument('--workers', type=int, default=1,
                    help='local processes (default 1: this process, its batches in parallel '
                         'over the cores)')
    ap.add_argument('--scheduler', metavar='ADDRESS',
                    help='the Dask scheduler (tcp://host:8786) for --backend dask')
    ap.add_argument('--resume', action='store_true',
                    help='continue the sweep in --out: skip the batches already written')
    ap.add_argument('--csv', action='store_true', help='also write DIR/runs.csv')
    ap.add_argument('--limit', type=int, metavar='N',
                    help='run at most N batches now (the rest with --resume later)')
    ap.add_argument('--progress', action='store_true',
                    help='draw the progress bar even when stderr is not a terminal')
    ap.add_argument('--max-runs', type=int, default=MAX_RUNS, metavar='N',
                    help=f'refuse a spec of more than N runs (default {MAX_RUNS}), counted '
                         f'before any is made')
    return ap


def _report_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-sweep report',
                                 description='Summary table and plots of a finished sweep.')
    ap.add_argument('dir', type=Path, metavar='DIR')
    ap.add_argument('--window', default=None,
                    help="metric window (default: the scenario's first own window, else 'run')")
    ap.add_argument('--x', help='swept parameter on the x axis (default: the first swept)')
    ap.add_argument('--y', help='swept parameter on the y axis (default: the second swept)')
    ap.add_argument('--no-plot', action='store_true')
    return ap


def _spec_path(text: str) -> Path:
    path = Path(text)
    try:
        exists = path.exists()
    except OSError as err:             # a name longer than a file name can be (ENAMETOOLONG)
        raise ValueError(f'{text[:80]}...: {err.strerror or err}') from None
    if exists or path.suffix in ('.yaml', '.yml') and '/' in text:
        return path
    shipped = package_config_dir() / 'sweeps' / f'{text}.yaml'
    return shipped if shipped.exists() else path


def _load(spec_arg: str, max_runs: int = MAX_RUNS):
    """Return ``(spec, its text, its parsed data, scenarios by name)``, or raise ValueError."""
    from ..core.sweep.spec import SweepSpec
    path = _spec_path(spec_arg)
    text = read_config_text(path, 'sweep spec')
    try:
        data = parse_yaml(text)
    except ValueError as err:
        raise ValueError(f'{path}: {err}') from None
    spec = SweepSpec.from_mapping(data, max_runs=max_runs, presets=estimator_presets())
    scenarios = {}
    for name in spec.scenarios:
        try:
            scenarios[name] = load_scenario(name)
        except (ValueError, OSError) as err:
            raise ValueError(f'sweep.scenarios: {name!r}: {err}') from None
    spec.validate(scenarios)
    return spec, text, data, scenarios


def _run(args: argparse.Namespace) -> int:
    require('pyarrow')
    from ..sweep_runner import backends
    from ..sweep_runner.store import SweepStore
    if args.workers < 1:
        raise ValueError(f'--workers: at least 1, got {args.workers}')
    backends.check_backend(args.backend, args.scheduler)
    spec, text, data, scenarios = _load(args.spec, args.max_runs)
    batches = spec.batches({n: s.duration_s for n, s in scenarios.items()})
    dask = backends.DaskBackend(args.scheduler) if args.backend == 'dask' else None
    try:
        store = SweepStore(args.out, text, data, args.resume, parse=parse_yaml)
        done = store.done()
        todo = [b for b in batches if b.batch_id not in done]
        if args.limit is not None:
            todo = todo[:max(args.limit, 0)]
        n_done = sum(len(b.runs) for b in batches if b.batch_id in done)
        n_todo = sum(len(b.runs) for b in todo)
        where = (f'dask at {args.scheduler} ({dask.n_workers} workers)' if dask else
                 f'{args.workers} local process' + ('es' if args.workers > 1 else ''))
        print(f'imdrive-sweep {spec.name}: {spec.n_runs} runs in {len(batches)} batches'
              + (f', {n_done} done before' if n_done else '') + f'; running {n_todo} on '
              f'{where}', flush=True)
        if dask:
            stream = dask.run(spec, todo, scenarios)
        elif args.workers > 1:
            stream = backends.run_processes(spec, todo, scenarios, args.workers)
        else:
            stream = backends.run_local(spec, todo, scenarios)
        bar = Progress(n_todo, 'sweep', force=args.progress, rate_unit='runs')
        t0, n = time.perf_counter(), 0
        for batch, rows in stream:
            store.write_batch(batch.batch_id, rows)
            n += len(rows)
            bar.update(n)
        bar.close()
        wall = time.perf_counter() - t0
    finally:
        if dask:
            dask.close()
    complete = len(store.done()) == len(batches)
    if not complete:
        print(f'{n} runs in {wall:.1f} s ({n / wall if wall else 0:.1f} runs/s); '
              f'{len(batches) - len(store.done())} batches left: --resume to run them')
        return 0
    table = store.finish(csv=args.csv)
    stable = sum(table.column('stable').to_pylist())
    print(f'{n} runs in {wall:.1f} s ({n / wall if wall else 0:.1f} runs/s); '
          f'{table.num_rows} runs in {args.out / "runs.parquet"}'
          + (' and runs.csv' if args.csv else '') + f'; {stable} stable')
    return 0


def _report(args: argparse.Namespace) -> int:
    require('pyarrow')
    from ..sweep_runner import report
    from ..sweep_runner.store import read_runs
    table = read_runs(args.dir)
    window = args.window
    print(report.format_summary(report.summary(table, window)), end='')
    if args.no_plot:
        return 0
    params = report.swept(table)
    for axis in (args.x, args.y):
        if axis is not None and axis not in params:
            raise ValueError(f'--x/--y: {axis!r} is not a swept parameter of this sweep; '
                             f'swept: {params}')
    x = args.x or (params[0] if params else None)
    y = args.y or next((p for p in params if p != x), None)
    out = [report.plot_distributions(table, args.dir / 'error_distribution.png', window)]
    if x and y:
        out.append(report.plot_maps(table, x, y, args.dir / 'maps.png', window))
    else:
        print('(maps need two swept parameters; this sweep has '
              f'{len(params)})')
    print('wrote ' + ', '.join(str(p) for p in out))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``imdrive-sweep``; 2 on a bad spec, option or directory (one line on stderr)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    reporting = bool(argv) and argv[0] == 'report'
    ap = _report_parser() if reporting else _run_parser()
    args = ap.parse_args(argv[1:] if reporting else argv)
    from ..sweep_runner.backends import BackendError
    try:
        return _report(args) if reporting else _run(args)
    except (ValueError, BackendError) as err:
        ap.exit(2, f'{ap.prog}: error: {err}\n')
    except KeyboardInterrupt:
        print(f'\n{ap.prog}: interrupted; the finished batches are kept: --resume to continue',
              file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
