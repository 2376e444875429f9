"""
``imdrive-tune KIND``: tune a kind's free parameters; score them on runs the tuner never saw.

    imdrive-tune ekf --trials 200 --out tune_ekf
    imdrive-tune rdkf --rs-adaptation --trials 200 --out tune_rdkf_rs

Every kind is tuned the same way (:mod:`..core.tune`): its search space, the same training set
(the paper's five scenarios cut to ``--duration`` seconds, on the nominal plant and
``--draws`` plants of the mismatch box, ``--seeds`` noise seeds: 20 runs by default), the same
cost (mean speed-error rms after the pre-flux, an unstable run counting 20 rad/s) and the same
budget (``--trials`` cost evaluations). The optimiser is scipy's differential evolution on the
unit cube of the log-scaled parameters, seeded with the kind's defaults. Every evaluation is
appended to ``OUT/trials.jsonl``; run again with the same arguments and the study goes on where
it stopped (the optimiser is deterministic for its ``--seed``, so the evaluations already made
are read back, not simulated again). At the end the defaults and the best set are scored on the
held-out runs, and ``OUT/preset.yaml`` holds the best set with the command and budget that made
it; ``OUT/tune.json`` the figures.

``--backend dask --scheduler ADDRESS`` costs each population of the optimiser at once, one task
per trial on the cluster's workers (scipy's deferred updating: the same method, the population
updated once a generation instead of trial by trial, so its trials differ from a local study's).
"""

from __future__ import annotations

import argparse
from functools import partial
import json
import math
from pathlib import Path
import shlex
import sys
import time
from typing import Any, Callable

import numpy as np
from scipy.optimize import differential_evolution

from . import interruptible
from ._documents import write_json
from ._progress import Progress
from ..config import load_scenario
from ..core.estimation.estimator_config import EstimatorConfig
from ..core.tune import (cost, held_out_runs, space, to_overrides, to_unit, training_runs,
                         UNSTABLE_COST)

__all__ = ['main']


class _Trials:
    """The study's evaluations, kept in ``trials.jsonl`` (one JSON object per line)."""

    def __init__(self, path: Path, resume: bool) -> None:
        self.path = path
        self.done: dict[str, dict[str, Any]] = {}
        if path.exists() and not resume:
            raise ValueError(f'{path} exists: pass --resume to go on with that study, or '
                             f'another --out')
        if path.exists():
            for n, line in enumerate(path.read_text().splitlines()):
                try:
                    t = json.loads(line)
                    self.done[self.key(t['unit'])] = t
                except (ValueError, KeyError, TypeError):
                    print(f'imdrive-tune: {path}:{n + 1}: not a trial, skipped', file=sys.stderr)

    @staticmethod
    def key(unit) -> str:
        return ','.join(f'{float(x):.12g}' for x in unit)

    def record(self, unit, overrides: dict[str, Any], c: dict[str, Any]) -> dict[str, Any]:
        """Keep one evaluation (:func:`~..core.tune.cost`'s result) and return its trial."""
        trial = {'n': len(self.done), 'unit': [float(x) for x in unit], 'overrides': overrides,
                 'cost': c['cost'], 'unstable': c['unstable']}
        self.done[self.key(unit)] = trial
        with self.path.open('a') as f:
            f.write(json.dumps(trial) + '\n')
        return trial


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-tune', description=__doc__.strip().split(
        '\n\n')[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('kind', help='estimator kind: rdkf, dkf, ekf, mras, rfo')
    ap.add_argument('--rs-adaptation', action='store_true',
                    help='tune with the R_s adaptation on (rdkf, dkf, rfo): its time constant too')
    ap.add_argument('--trials', type=int, default=200, help='cost evaluations (default 200)')
    ap.add_argument('--draws', type=int, default=3,
                    help='mismatch-box plants besides the nominal one (default 3)')
    ap.add_argument('--seeds', type=int, default=1, help='noise seeds per run (default 1)')
    ap.add_argument('--duration', type=float, default=3.0,
                    help='training runs cut to this many seconds (default 3)')
    ap.add_argument('--seed', type=int, default=0, help="the optimiser's seed (default 0)")
    ap.add_argument('--out', type=Path, required=True, help='output directory')
    ap.add_argument('--resume', action='store_true', help='go on with the study in --out')
    ap.add_argument('--backend', choices=('local', 'dask'), default='local',
                    help='where the cost evaluations run (dask: a population at a time, one '
                         'task per trial)')
    ap.add_argument('--scheduler', metavar='ADDRESS',
                    help='the Dask scheduler (tcp://host:8786) for --backend dask')
    ap.add_argument('--no-held-out', action='store_true', help='skip the held-out scoring')
    return ap


def _check(args: argparse.Namespace) -> None:
    if not 1 <= args.trials <= 100000:
        raise ValueError(f'--trials: 1 .. 100000, got {args.trials}')
    if not 0 <= args.draws <= 100 or not 1 <= args.seeds <= 100:
        raise ValueError('--draws: 0 .. 100 and --seeds: 1 .. 100')
    if not (math.isfinite(args.duration) and 1.0 <= args.duration <= 60.0):
        raise ValueError(f'--duration: 1 .. 60 s, got {args.duration}')
    from ..sweep_runner.backends import check_backend
    check_backend(args.backend, args.scheduler)


def _base(args: argparse.Namespace) -> dict[str, Any]:
    """Return the overrides every trial shares (the R_s adaptation switched on)."""
    return {'rs_adaptation': True} if args.rs_adaptation else {}


class _Population:
    """
    A map-like for the optimiser (``workers``): a population's new trials as Dask tasks.

    The trials not yet in ``trials`` (within the budget left) are costed on the cluster and
    recorded; the optimiser's own function then reads every one back.
    """

    def __init__(self, backend, kind: str, base: dict, params, runs, trials: '_Trials',
                 left: Callable[[], int]) -> None:
        self.backend, self.kind, self.base, self.params = backend, kind, base, params
        self.runs, self.trials, self.left = runs, trials, left

    def __call__(self, func: Callable, population) -> list[float]:
        units = [np.asarray(u, dtype=float) for u in population]
        new, seen = [], set()
        for u in units:
            key = self.trials.key(u)
            if key not in self.trials.done and key not in seen:
                seen.add(key)
                new.append(u)
        new = new[:max(self.left(), 0)]
        overrides = [{**self.base, **to_overrides(self.params, u)} for u in new]
        for u, o, c in zip(new, overrides,
                           self.backend.map_tasks(partial(cost, self.kind), overrides, self.runs)):
            self.trials.record(u, o, c)
        return [func(u) for u in units]


def _study(args: argparse.Namespace, params, runs, trials: _Trials,
           backend=None) -> dict[str, Any]:
    """Run the optimiser within the budget; return the best trial (``backend``: Dask)."""
    kind = args.kind
    base = _base(args)
    defaults = EstimatorConfig(kind=kind)
    x0 = to_unit(params, {p.field: getattr(defaults, p.field) for p in params})
    prog = Progress(args.trials, f'imdrive-tune {kind} ({len(runs)} runs a trial)',
                    rate_unit='trials')
    count = [0]
    best: dict[str, Any] = {}

    def f(unit: np.ndarray) -> float:
        if count[0] >= args.trials:
            return math.inf                         # over budget: the optimiser stops below
        key = trials.key(unit)
        t = trials.done.get(key)
        if t is None:
            overrides = {**base, **to_overrides(params, unit)}
            t = trials.record(unit, overrides, cost(kind, overrides, runs))
        count[0] += 1
        prog.update(count[0])
        if not best or t['cost'] < best['cost']:
            best.clear()
            best.update(t)
        return t['cost']

    popsize = max(2, min(15, args.trials // (5 * len(params))))
    # on Dask the population is costed at once (scipy's deferred updating); here one trial
    # after the other (immediate updating, the shipped presets' algorithm)
    parallel = {} if backend is None else {
        'updating': 'deferred',
        'workers': _Population(backend, kind, base, params, runs, trials,
                               lambda: args.trials - count[0])}
    differential_evolution(f, [(0.0, 1.0)] * len(params), x0=x0, seed=args.seed,
                           popsize=popsize, maxiter=10**6, polish=False, tol=0.0, atol=0.0,
                           init='latinhypercube',
                           callback=lambda *a, **k: count[0] >= args.trials, **parallel)
    prog.close()
    return best


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Tune, score on the held-out set, write the preset and the figures."""
    _check(args)
    params = space(args.kind, args.rs_adaptation)
    runs = training_runs(load_scenario, args.draws, range(args.seeds), args.duration)
    backend = None
    if args.backend == 'dask':                  # before anything is written: it may not answer
        from ..sweep_runner.backends import DaskBackend
        backend = DaskBackend(args.scheduler)
        print(f'imdrive-tune: dask at {args.scheduler} ({backend.n_workers} workers)',
              flush=True)
    t0 = time.perf_counter()
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        trials = _Trials(args.out / 'trials.jsonl', args.resume)
        best = _study(args, params, runs, trials, backend)
    finally:
        if backend is not None:
            backend.close()
    wall = time.perf_counter() - t0
    base = _base(args)
    default_train = cost(args.kind, base, runs)
    doc: dict[str, Any] = {
        'kind': args.kind, 'overrides': best['overrides'], 'trials': args.trials,
        'training_runs': len(runs), 'wall_s': round(wall, 1),
        'training': {'default': default_train['cost'], 'tuned': best['cost'],
                     'default_unstable': default_train['unstable'],
                     'tuned_unstable': best['unstable']},
        'space': {p.field: [p.low, p.high] for p in params},
        'command': 'imdrive-tune ' + ' '.join(shlex.quote(a) for a in args.argv),
    }
    if not args.no_held_out:
        held = held_out_runs(load_scenario)
        d, t = cost(args.kind, base, held), cost(args.kind, best['overrides'], held)
        doc['held_out'] = {'runs': len(held), 'default': d['cost'], 'tuned': t['cost'],
                           'default_unstable': d['unstable'], 'tuned_unstable': t['unstable']}
    write_json(args.out / 'tune.json', doc)
    preset = {'kind': args.kind, 'overrides': best['overrides'],
              'made_by': doc['command'], 'budget': f'{args.trials} trials of {len(runs)} runs',
              'training_cost_rad_s': best['cost'],
              'held_out_cost_rad_s': doc.get('held_out', {}).get('tuned')}
    import yaml
    (args.out / 'preset.yaml').write_text(_preset_header(doc)
                                          + yaml.safe_dump(preset, sort_keys=False))
    return doc


def _preset_header(doc: dict[str, Any]) -> str:
    """Return the comment a preset file opens with: what made it and what it scored."""
    tr = doc['training']
    lines = [f"{doc['kind']} tuned by imdrive-tune (docs/findings.md): {doc['command']}",
             f"{doc['trials']} trials of {doc['training_runs']} training runs in "
             f"{doc['wall_s']:g} s.",
             'Cost (the mean speed-error rms after the pre-flux, an unstable run counting '
             f'{UNSTABLE_COST:g} rad/s):',
             f"training {tr['default']:.3f} -> {tr['tuned']:.3f} rad/s (unstable "
             f"{tr['default_unstable']} -> {tr['tuned_unstable']})"]
    if 'held_out' in doc:
        h = doc['held_out']
        lines[-1] += (f"; held out ({h['runs']} runs) {h['default']:.3f} -> {h['tuned']:.3f} "
                      f"rad/s (unstable {h['default_unstable']} -> {h['tuned_unstable']}).")
    return ''.join(f'# {line}\n' for line in lines)


@interruptible('imdrive-tune')
def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    from ..sweep_runner.backends import BackendError
    args = _parser().parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else list(argv)       # the command, as given
    try:
        doc = run(args)
    except (ValueError, BackendError) as err:
        print(f'imdrive-tune: error: {err}', file=sys.stderr)
        return 2
    tr = doc['training']
    print(f"{doc['kind']}: {doc['trials']} trials of {doc['training_runs']} runs in "
          f"{doc['wall_s']:g} s")
    print(f"  training cost (rad/s): default {tr['default']:.3f} ({tr['default_unstable']} "
          f"unstable), tuned {tr['tuned']:.3f} ({tr['tuned_unstable']} unstable)")
    if 'held_out' in doc:
        h = doc['held_out']
        print(f"  held-out cost ({h['runs']} runs): default {h['default']:.3f} "
              f"({h['default_unstable']} unstable), tuned {h['tuned']:.3f} "
              f"({h['tuned_unstable']} unstable)")
    print('  tuned: ' + ', '.join(f'{k} = {v:.4g}' for k, v in doc['overrides'].items()
                                  if k != 'rs_adaptation'))
    print(f'wrote {args.out}/preset.yaml, tune.json, trials.jsonl')
    return 0


if __name__ == '__main__':
    sys.exit(main())
