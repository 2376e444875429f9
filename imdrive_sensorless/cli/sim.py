"""
``imdrive-sim``: closed-loop simulation of a scenario with one or more estimators.

Plant + sensors + estimator + PI cascade in one process at 12 kHz (no ROS). Writes
``OUT/metrics.json`` (per run and per window), ``OUT/<scenario>.png`` and prints a table.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
import sys
import time
from typing import Any

from . import interruptible
from ._documents import write_json
from ._progress import Progress
from .faults import print_fault_table, run_fault_study
from .plots import plot_runs
from ..config import (estimator_presets, list_scenarios, load_scenario, parse_assignments,
                      resolve_estimator)
from ..core.estimation.estimator_config import ESTIMATOR_KINDS
from ..core.param_specs import DEFAULT_ESTIMATOR
from ..core.sim.closed_loop import Run, simulate, simulate_batch
from ..core.sim.metrics import run_metrics


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-sim',
                                 description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--list', action='store_true', help='list the scenarios and exit')
    ap.add_argument('--scenario', help='scenario name (see --list) or path to a .yaml')
    ap.add_argument('--estimator', action='append',
                    choices=list(ESTIMATOR_KINDS) + sorted(estimator_presets()),
                    help='estimator kind or shipped preset (config/presets/, e.g. ekf-tuned; '
                         f'repeat to compare); default {DEFAULT_ESTIMATOR}')
    ap.add_argument('--sensored', action='store_true',
                    help='also run with encoder + current-model feedback (the RDKF alongside)')
    ap.add_argument('--set', '--estimator-set', dest='settings', action='append', default=[],
                    metavar='KEY=VALUE',
                    help='an estimator setting for every run: a config field (q_flux=2e-3) or '
                         'a design motor parameter (R_s=+30%%, L_m=0.3); absolute, or a signed '
                         "percentage of the scenario's value")
    ap.add_argument('--detuning-grid', action='store_true',
                    help='design the estimators on every corner of the uncertainty box (and '
                         'the nominal values); runs as one batch (kinds rdkf, dkf)')
    ap.add_argument('--batch', action='store_true',
                    help='run the dkf/rdkf runs as one vectorised batch (same numbers)')
    ap.add_argument('--seed', type=int, help="noise seed (default: the scenario's)")
    ap.add_argument('--foxglove', type=int, nargs='?', const=8765, metavar='PORT',
                    help='stream the run live to Foxglove (WebSocket on 127.0.0.1:PORT, '
                         'default 8765; 0: any free port) while it runs, paced by '
                         '--foxglove-rtf; the first estimator of the plan')
    ap.add_argument('--foxglove-rtf', type=float, default=1.0, metavar='R',
                    help='with --foxglove: simulated seconds per wall second (default 1)')
    ap.add_argument('--foxglove-wait', type=float, default=0.0, metavar='S',
                    help='with --foxglove: wait up to S s for a client to subscribe first')
    ap.add_argument('--out', type=Path, default=Path('sim_out'), help='output directory')
    ap.add_argument('--no-plot', action='store_true', help='skip the PNG')
    ap.add_argument('--bag', type=Path, metavar='DIR',
                    help="also write the first run as a rosbag2 MCAP bag of the nodes' topics")
    ap.add_argument('--faults', type=Path, metavar='FILE',
                    help="run the nodes' loop rules offline, fault-free and with the faults "
                         'of FILE (e.g. config/faults/paper-load-faults.yaml), and report '
                         'whether the loop held through each (first --estimator)')
    return ap


def _fmt(v: Any) -> str:
    return f'{v:8.3f}' if isinstance(v, float) and math.isfinite(v) else f'{str(v):>8}'


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Simulate, write metrics.json and the plot; return the metrics document."""
    scenario = load_scenario(args.scenario)
    kinds = args.estimator or [DEFAULT_ESTIMATOR]
    scenario = scenario.with_estimator_settings(
        parse_assignments(args.settings, '--set')[''])
    if args.detuning_grid:            # the paper's filter and the DKF (default the RDKF)
        return _detuning_grid(args, scenario, args.estimator or ['rdkf'])
    plan = [(k, 'sensorless') for k in kinds]
    if args.sensored:
        plan.append(('rdkf', 'sensored'))
    n = int(round(scenario.duration_s * 12000))
    prog = Progress(n * len(plan), f'imdrive-sim {scenario.name}')
    results = {}
    done = 0
    batchable = [p for p in plan if p[0] in ('dkf', 'rdkf')] if args.batch else []
    if batchable:
        res = simulate_batch([Run(scenario, k, fb, args.seed) for k, fb in batchable],
                             progress=lambda k, _n: prog.update(k * len(batchable)))
        for (k, fb), r in zip(batchable, res):
            results[k if fb == 'sensorless' else f'{k}+sensored'] = r
        done = n * len(batchable)
    live, view = _live_view(args)            # streams the first run of the plan
    try:
        doc = _simulate_plan(args, scenario, plan, batchable, results, done, n, prog, live)
    finally:
        # after the results are written: a client that hangs cannot keep them from the disk
        if view is not None:
            print('Foxglove live view: stopping the server', flush=True)
            if not view.close():
                print('Foxglove live view: a client did not close in 2 s; exiting anyway',
                      flush=True)
    return doc


def _simulate_plan(args, scenario, plan, batchable, results, done, n, prog, live):
    """Run the plan's remaining runs; write metrics.json, the plot and the bag."""
    for k, fb in plan:
        if (k, fb) in batchable:
            continue
        base = done
        extra = {'on_chunk': live, 'chunk': 120} if live else {}
        live = None
        kind, overrides = resolve_estimator(k)
        r = simulate(scenario, kind, fb, seed=args.seed, estimator_overrides=overrides,
                     progress=lambda i, _n, b=base: prog.update(b + i), **extra)
        results[k if fb == 'sensorless' else f'{k}+sensored'] = r
        done += n
    prog.close()
    doc = {'scenario': scenario.name, 'description': scenario.description,
           'seed': scenario.seed if args.seed is None else args.seed,
           'estimator_overrides': scenario.estimator_overrides,
           'estimator_design_deviations': scenario.estimator_design_deviations,
           'paper': scenario.paper,
           'runs': {label: run_metrics(r, scenario.windows) for label, r in results.items()}}
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / 'metrics.json', doc)
    if not args.no_plot:
        plot_runs(f'{scenario.name}: {scenario.description}', results,
                  args.out / f'{scenario.name}.png')
    if getattr(args, 'bag', None):
        label, first = next(iter(results.items()))
        if first.sample0 is None:
            raise ValueError('--bag needs a single (not --batch) run first')
        from ..bag.sim_bag import write_sim_bag
        motor = scenario.controller_config('sensorless').motor
        bp = Progress(n + 1, f'bag {args.bag}')
        write_sim_bag(args.bag, first, scenario.plant_config().T_s, motor.k_t,
                      progress=lambda k, _n: bp.update(k))
        bp.close()
        doc['bag'] = {'path': str(args.bag), 'run': label}
    return doc


def _live_view(args: argparse.Namespace):
    """Return the ``on_chunk`` that streams a run to Foxglove and the view, or ``None``s."""
    if args.foxglove is None:
        return None, None
    if args.foxglove_rtf <= 0:
        raise ValueError(f'--foxglove-rtf: a positive number, got {args.foxglove_rtf}')
    if args.batch or args.detuning_grid:
        raise ValueError('--foxglove streams one run: not with --batch or --detuning-grid')
    from ..live.foxglove_view import LiveView
    view = LiveView(port=args.foxglove)
    print(f'Foxglove live view: {view.url} (Foxglove: Open connection, Foxglove WebSocket)',
          flush=True)
    if args.foxglove_wait > 0 and not view.wait_for_client(args.foxglove_wait):
        print(f'no Foxglove client within {args.foxglove_wait:g} s: running anyway', flush=True)
    t0 = time.monotonic()

    def on_chunk(r, k0: int, k1: int) -> None:
        view.log(r, k0, k1)
        ahead = float(r.t_s[k1 - 1]) / args.foxglove_rtf - (time.monotonic() - t0)
        if ahead > 0:
            time.sleep(ahead)                  # paced: the view follows the simulated time
        if k1 == r.t_s.size:
            time.sleep(0.5)                    # what is in flight reaches the clients
    return on_chunk, view


def _detuning_grid(args: argparse.Namespace, scenario, kinds: list[str]) -> dict[str, Any]:
    bad = sorted(set(kinds) - {'rdkf', 'dkf'})
    if bad:
        raise ValueError(f'--detuning-grid runs kinds rdkf and dkf, not {bad}')
    box = scenario.estimator_config('rdkf').uncertainty
    corners = [{'R_s': 0.0, 'R_r': 0.0, 'L_m': 0.0}] + list(box.corners())
    runs, labels = [], []
    for k in kinds:
        for c in corners:
            dev = {n: v for n, v in c.items() if v}
            runs.append(Run(dataclasses.replace(scenario, estimator_design_deviations=dev), k,
                            'sensorless', args.seed))
            labels.append(k + ('@' + ','.join(f'{n}{v:+.0%}' for n, v in dev.items())
                               if dev else '@nominal'))
    n = int(round(scenario.duration_s * 12000))
    prog = Progress(n, f'imdrive-sim {scenario.name} detuning grid ({len(runs)} runs)')
    results = dict(zip(labels, simulate_batch(runs, progress=lambda k, _n: prog.update(k))))
    prog.close()
    doc = {'scenario': scenario.name, 'description': scenario.description + ' (detuning grid)',
           'seed': scenario.seed if args.seed is None else args.seed,
           'estimator_overrides': scenario.estimator_overrides, 'paper': scenario.paper,
           'runs': {lab: run_metrics(r, scenario.windows) for lab, r in results.items()}}
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(args.out / 'metrics.json', doc)
    if not args.no_plot:
        plot_runs(f'{scenario.name}: detuning grid', results, args.out / f'{scenario.name}.png')
    return doc


def print_table(doc: dict[str, Any]) -> None:
    """Short comparison table on stdout (speeds mechanical rad/s)."""
    print(f'scenario {doc["scenario"]}: {doc["description"]}')
    cols = ('stable', 'speed_error_rms_rad_s', 'speed_error_max_abs_rad_s',
            'speed_error_mean_rad_s', 'tracking_error_rms_rad_s', 'realtime_factor')
    heads = ('stable', 'err rms', 'err max', 'err mean', 'track rms', 'RT factor')
    print('speed errors: estimated - true, mechanical rad/s')
    width = max([16] + [len(k) + 2 for k in doc['runs']])
    print(f'{"run":<{width}}' + ''.join(f'{h:>14}' for h in heads))
    for label, m in doc['runs'].items():
        print(f'{label:<{width}}' + ''.join(f'{_fmt(m[c]):>14}' for c in cols))
        for wname, w in m['windows'].items():
            print(f'  window {wname} [{w["t0_s"]:.1f}, {w["t1_s"]:.1f}] s: measured - estimated '
                  f'in [{w["paper_error_min_rad_s"]:.2f}, {w["paper_error_max_rad_s"]:.2f}], '
                  f'mean {w["paper_error_mean_rad_s"]:.2f}; error rms '
                  f'{w["speed_error_rms_rad_s"]:.3f}')
    for kind, text in doc.get('paper', {}).items():
        print(f'  paper, {kind}: {text}')


@interruptible('imdrive-sim')
def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    args = _parser().parse_args(argv)
    try:
        if args.list:
            for s in list_scenarios():
                print(f'{s.name:<24} {s.duration_s:5.1f} s  {s.description}')
            return 0
        if not args.scenario:
            print('imdrive-sim: error: give --scenario NAME (see --list)', file=sys.stderr)
            return 2
        if args.faults:
            scenario = load_scenario(args.scenario)
            doc = run_fault_study(scenario, args.faults, (args.estimator or ['rdkf'])[0],
                                  args.seed, args.out, plot=not args.no_plot)
            print_fault_table(doc)
            print(f'wrote {args.out}/faults.json' + ('' if args.no_plot else
                  f' and {args.out}/{scenario.name}-faults.png'))
            return 0 if doc['held_all'] else 1
        doc = run(args)
    except ValueError as err:
        print(f'imdrive-sim: error: {err}', file=sys.stderr)
        return 2
    print_table(doc)
    if 'bag' in doc:
        print(f'wrote bag {doc["bag"]["path"]} ({doc["bag"]["run"]})')
    print(f'wrote {args.out}/metrics.json' + ('' if args.no_plot else
                                              f' and {args.out}/{doc["scenario"]}.png'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
