"""
``imdrive-robustness``: every estimator on the paper's scenarios and a mismatch cube's corners.

The paper and stress scenarios on the nominal plant, and plants at the 8 corners of a mismatch
cube (R_s +-20 %, R_r +-30 %, L_m +-10 %) at 150 rad/s with 5 N m and at 3 rad/s with 4 N m.
``--inverter realistic --compensation-error -0.2`` runs every case on a 1 kW IGBT inverter whose
dead-time compensation is designed 20 % low.

Runs the closed loops in ``--workers`` processes (one run each), shows progress, and writes
``OUT/results.json`` (one record per run), ``OUT/table.md`` (the tables of docs/findings.md) and
``OUT/corners.png`` (mean speed error per corner per estimator).
"""

from __future__ import annotations

import argparse
from concurrent.futures import as_completed, ProcessPoolExecutor
import functools
import json
import math
import os
from pathlib import Path
import statistics
import sys
from typing import Any

from . import interruptible
from ._progress import Progress
from ..config import estimator_presets, load_scenario, parse_assignments
from ..core.params import SUBSTITUTE_750W
from ..core.settings import motor_deviations, Relative
from ..core.sim.robustness import (Case, cases, CORNER_SCENARIOS, INVERTERS, MISMATCH_CUBE,
                                   PAPER_SCENARIOS, run_case, VARIANTS, versus)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-robustness',
                                 description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--estimator', action='append', choices=list(_variants()),
                    help='estimator variant (repeat); default all')
    ap.add_argument('--seed', action='append', type=int, help='noise seed (repeat); default 0')
    ap.add_argument('--scenario', action='append', metavar='NAME',
                    help='nominal-plant scenario, name or .yaml (repeat); default the paper '
                         'and stress scenarios')
    ap.add_argument('--corner-scenario', action='append', metavar='NAME',
                    help='scenario run on the cube corners (repeat); default '
                         + ', '.join(CORNER_SCENARIOS))
    ap.add_argument('--no-nominal', action='store_true', help='skip the nominal-plant runs')
    ap.add_argument('--no-corners', action='store_true', help='skip the mismatch-cube corners')
    ap.add_argument('--plant', action='append', metavar='KEY=VALUE[,...]',
                    help="plant run instead of the cube's corners (repeat), e.g. 'R_s=+20%%' "
                         "or 'R_s=-20%%,R_r=+30%%' (a signed percentage, or an absolute value)")
    ap.add_argument('--inverter', choices=list(INVERTERS),
                    help="the plant's inverter in every run: 'ideal', or 'realistic' (a 1 kW "
                         'IGBT inverter: 2 us dead time, 1.5 V device drop); default: each '
                         "scenario's own")
    ap.add_argument('--compensation-error', type=float, default=0.0, metavar='E',
                    help='with --inverter: the dead-time compensation designed on the '
                         "inverter's values times 1 + E (-0.2: 20 %% low)")
    ap.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                    help='processes (default: the number of cores)')
    ap.add_argument('--out', type=Path, default=Path('robustness_out'), help='output directory')
    ap.add_argument('--no-plot', action='store_true', help='skip the PNG')
    ap.add_argument('--report', type=Path, metavar='RESULTS.json',
                    help='run nothing: write table.md and corners.png of an earlier '
                         'results.json into --out')
    ap.add_argument('--versus', nargs=2, metavar=('A', 'B'), action='append', default=[],
                    help='add to table.md whether variant A beats, ties or loses to B in each '
                         'case (e.g. --versus rdkf rfo)')
    return ap


@functools.lru_cache(maxsize=None)
def _scenario(name: str):
    return load_scenario(name)


@functools.lru_cache(maxsize=None)
def _variants() -> dict[str, tuple[str, dict[str, Any]]]:
    """Return the variants: the built-in ones and the shipped presets (config/presets/)."""
    return {**VARIANTS, **estimator_presets()}


def _run(case: Case) -> dict[str, Any]:
    return run_case(case, _scenario(case.scenario), _variants()[case.variant])


def _plants(items: list[str], corner_scenarios: tuple[str, ...]) -> list[dict[str, float]]:
    """Return the ``--plant`` settings as deviations of the corner scenarios' motor."""
    motors = {_scenario(name).motor for name in corner_scenarios}
    out = []
    for item in items:
        changes = parse_assignments([item], '--plant', split=',')['']
        absolute = any(not isinstance(v, Relative) for v in changes.values())
        if absolute and len(motors) > 1:
            raise ValueError(f'--plant {item!r}: absolute values need corner scenarios on one '
                             f'motor; write the change as a percentage (R_s=+20%)')
        motor = next(iter(motors)) if motors else SUBSTITUTE_750W
        devs = motor_deviations(motor, changes, f'--plant {item!r}')
        bad = sorted(set(devs) - set(MISMATCH_CUBE))
        if bad:
            raise ValueError(f'--plant {item!r}: the cube varies {", ".join(MISMATCH_CUBE)}, '
                             f'not {", ".join(bad)}')
        out.append(devs)
    return out


def _cell(records: list[dict], window: str) -> str:
    """Worst mean and max |error| over the seeds, and how many runs were unstable."""
    ws = [r['windows'][window] for r in records]
    mean = max((w['speed_error_mean_rad_s'] for w in ws), key=abs)
    peak = max(w['speed_error_max_abs_rad_s'] for w in ws)
    bad = sum(not r['stable'] for r in records)
    trips = sum(bool(r.get('tripped')) for r in records)
    text = f'{mean:+.2f} / {peak:.2f}'
    if bad:
        text += f' (unstable {bad}/{len(records)}' + (f', tripped {trips})' if trips else ')')
    return text


def _stability_table(results: list[dict], variants: list[str]) -> str:
    """Count each variant's unstable runs: the paper's scenarios, the others, each corner set."""
    nominal = [r for r in results if not r['plant']]
    groups = {'paper scenarios, nominal plant': [r for r in nominal
                                                 if r['scenario'].startswith('paper-')],
              'other scenarios, nominal plant': [r for r in nominal
                                                 if not r['scenario'].startswith('paper-')]}
    for sc in dict.fromkeys(r['scenario'] for r in results if r['plant']):
        groups[f'`{sc}`, deviated plants'] = [r for r in results
                                              if r['plant'] and r['scenario'] == sc]
    lines = ['Unstable runs (`metrics.stable()` rejects them) of each variant, of the runs made:',
             '', '| runs | ' + ' | '.join(variants) + ' |', '|---|' + '---|' * len(variants)]
    for label, rows in groups.items():
        if not rows:
            continue
        cells = []
        for v in variants:
            mine = [r for r in rows if r['variant'] == v]
            cells.append(f"{sum(not r['stable'] for r in mine)}/{len(mine)}" if mine else '-')
        lines.append(f'| {label} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def _table(results: list[dict], variants: list[str]) -> str:
    seeds = sorted({r['seed'] for r in results})
    head = '| case | ' + ' | '.join(variants) + ' |\n|---|' + '---|' * len(variants) + '\n'
    lines = [f'Speed error (estimated - true, mechanical rad/s): worst mean / max |error| over '
             f'the window and seeds {seeds}; "unstable k/n" counts the runs '
             f'`metrics.stable()` rejects ("tripped": the inverter tripped on over-current, its '
             f'gates off, and the machine coasted to a stop under the load).', '',
             head.rstrip('\n')]
    nominal = [r for r in results if not r['plant']]
    for sc in dict.fromkeys(r['scenario'] for r in nominal):
        rows = [r for r in nominal if r['scenario'] == sc]
        if not rows:
            continue
        for window in rows[0]['windows']:
            cells = [_cell([r for r in rows if r['variant'] == v], window)
                     if any(r['variant'] == v for r in rows) else '-' for v in variants]
            lines.append(f'| `{sc}` {window} | ' + ' | '.join(cells) + ' |')
    pre = [r for r in nominal if r['scenario'] == 'paper-low-speed']
    if pre:
        cells = []
        for v in variants:
            vals = [r['preflux_flux_error'] for r in pre if r['variant'] == v]
            cells.append(f'{100 * max(vals, key=abs):+.1f} %' if vals else '-')
        lines.append('| `paper-low-speed` flux error at the end of pre-fluxing | '
                     + ' | '.join(cells) + ' |')
    corner = [r for r in results if r['plant']]
    if corner:
        lines += ['', 'Plant deviated from the nominal design (by default the corners of the '
                      'mismatch cube); "slip bound": the mean error any estimator on the design '
                      'R_r must make there in steady state (`metrics.slip_bound`, at the '
                      "window's torque and flux; the median over the runs):", '',
                  '| case | ' + ' | '.join(variants) + ' | slip bound |',
                  '|---|' + '---|' * (len(variants) + 1)]
        for sc in dict.fromkeys(r['scenario'] for r in corner):
            for label in dict.fromkeys(r['corner'] for r in corner):
                rows = [r for r in corner if r['scenario'] == sc and r['corner'] == label]
                if not rows:
                    continue
                window = next(iter(rows[0]['windows']))
                cells = [_cell([r for r in rows if r['variant'] == v], window)
                         if any(r['variant'] == v for r in rows) else '-' for v in variants]
                lines.append(f'| `{sc}` {label} | ' + ' | '.join(cells) + ' | '
                             + _bound_cell(rows, window) + ' |')
    return '\n'.join(lines) + '\n'


def _bound_cell(records: list[dict], window: str) -> str:
    """Return the median slip bound of the stable runs of a row (of all if none is stable)."""
    chosen = [r for r in records if r['stable']] or records
    vals = [v for v in (r['windows'][window].get('slip_bound_rad_s', math.nan) for r in chosen)
            if math.isfinite(v)]
    return f'{statistics.median(vals):+.2f}' if vals else '-'


def _paper_table(results: list[dict], variants: list[str]) -> str:
    """Tabulate the paper's own figure (measured - estimated), first seed, nominal plant."""
    nominal = [r for r in results if not r['plant']]
    if not nominal:
        return ''
    seed = min(r['seed'] for r in nominal)
    lines = [f'Measured (encoder) minus estimated speed, rad/s, `[min, max], mean` over the '
             f'window as the paper reports it (seed {seed}):', '',
             '| scenario, window | paper | ' + ' | '.join(variants) + ' |',
             '|---|---|' + '---|' * len(variants)]
    for sc in dict.fromkeys(r['scenario'] for r in nominal):
        rows = {r['variant']: r for r in nominal if r['scenario'] == sc and r['seed'] == seed}
        try:
            paper = _scenario(sc).paper
        except ValueError:
            paper = {}
        claim = ' / '.join(f'{k.upper()}: {v}' for k, v in paper.items()
                           if k in ('rdkf', 'dkf')).replace('|', '\\|') or '-'
        for window in next(iter(rows.values()))['windows']:
            cells = []
            for v in variants:
                if v not in rows:
                    cells.append('-')
                    continue
                w = rows[v]['windows'][window]
                cells.append(f"[{w['paper_error_min_rad_s']:.1f}, "
                             f"{w['paper_error_max_rad_s']:.1f}], "
                             f"{w['paper_error_mean_rad_s']:+.2f}"
                             + ('' if rows[v]['stable'] else ' (unstable)'))
            lines.append(f'| `{sc}` {window} | {claim} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


def _plot(results: list[dict], variants: list[str], path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    labels = list(dict.fromkeys(r['corner'] for r in results if r['plant']))
    scenarios = list(dict.fromkeys(r['scenario'] for r in results if r['plant']))
    fig, axes = plt.subplots(len(scenarios), 1, figsize=(12, 4 * len(scenarios)), sharex=True,
                             squeeze=False)
    axes = axes[:, 0]
    width = 0.8 / len(variants)
    clip = 10.0
    for ax, sc in zip(axes, scenarios):
        for j, v in enumerate(variants):
            vals, bad = [], []
            for label in labels:
                rows = [r for r in results if r['scenario'] == sc and r['corner'] == label
                        and r['variant'] == v]
                w = [next(iter(r['windows'].values()))['speed_error_mean_rad_s'] for r in rows]
                vals.append(float(np.mean(w)) if w else math.nan)
                bad.append(any(not r['stable'] for r in rows))
            x = np.arange(len(labels)) + (j - (len(variants) - 1) / 2) * width
            y = np.clip(vals, -clip, clip)
            bars = ax.bar(x, y, width, label=v)
            for b, is_bad in zip(bars, bad):
                if is_bad:
                    b.set_hatch('xx')
        ax.axhline(0.0, color='k', lw=0.5)
        for lim in (-2.0, 2.0):
            ax.axhline(lim, color='grey', lw=0.5, ls='--')
        ax.set_ylim(-clip, clip)
        ax.set_ylabel('mean speed error (rad/s)')
        ax.set_title(f'{sc} (hatched: unstable; clipped at +-{clip:g})')
    axes[-1].set_xticks(np.arange(len(labels)), labels, rotation=20, fontsize=8)
    axes[0].legend(ncol=len(variants), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _versus_table(results: list[dict], a: str, b: str) -> str:
    rows = versus(results, a, b)
    if not rows:
        raise ValueError(f'--versus: the results hold no case run with both {a!r} and {b!r}')
    tally = {v: sum(r['verdict'] == v for r in rows)
             for v in ('beats', 'ties', 'loses', 'both unstable')}
    out = [f'`{a}` against `{b}`: worst speed-error rms over the seeds (rad/s) and the runs '
           f'stable; a tie is within 10 % + 0.02 rad/s. {a} '
           + ', '.join(f'{v} {n}' for v, n in tally.items()) + '.', '',
           f'| case | {a} | {b} | {a} ... {b} |', '|---|---|---|---|']
    for r in rows:
        n = r['runs']
        out.append(f"| `{r['scenario']}` {r['corner']}, {r['window']} | {r[a]:.2f} "
                   f"({r[a + '_stable']}/{n}) | {r[b]:.2f} ({r[b + '_stable']}/{n}) | "
                   f"{r['verdict']} |")
    return '\n'.join(out) + '\n'


def _inverter_line(results: list[dict]) -> str:
    """Say which inverter the runs ran on (records before the option have none)."""
    kinds = sorted({(r.get('inverter', 'scenario'), r.get('compensation_error', 0.0))
                    for r in results})
    said = '; '.join("each scenario's own" if inv == 'scenario' else
                     f'{inv}, compensation error {100 * e:+.0f} %' for inv, e in kinds)
    return f"The plant's inverter: {said}.\n\n"


def _write_report(results: list[dict], variants: list[str], args: argparse.Namespace) -> None:
    args.out.mkdir(parents=True, exist_ok=True)
    extra = ''.join('\n' + _versus_table(results, *pair) for pair in args.versus)
    (args.out / 'table.md').write_text(_inverter_line(results)
                                       + _stability_table(results, variants) + '\n'
                                       + _table(results, variants) + '\n'
                                       + _paper_table(results, variants) + extra)
    if not args.no_plot and any(r['plant'] for r in results):
        _plot(results, variants, args.out / 'corners.png')


def run(args: argparse.Namespace) -> list[dict]:
    """Run the study; write results.json, table.md and corners.png; return the records."""
    if args.report is not None:
        try:
            results = json.loads(args.report.read_text())
        except (OSError, ValueError) as err:
            raise ValueError(f'{args.report}: {err}') from None
        present = list(dict.fromkeys(r['variant'] for r in results))
        variants = [v for v in (args.estimator or present) if v in present]
        _write_report(results, variants, args)
        return results
    variants = args.estimator or list(_variants())
    nominal = () if args.no_nominal else tuple(args.scenario or PAPER_SCENARIOS)
    corners = () if args.no_corners else tuple(args.corner_scenario or CORNER_SCENARIOS)
    if args.compensation_error and not args.inverter:
        raise ValueError('--compensation-error needs --inverter')
    todo = cases(variants, args.seed or [0], nominal, corners,
                 _plants(args.plant, corners) if args.plant else None, known=_variants(),
                 inverter=args.inverter or '', compensation_error=args.compensation_error)
    for name in {c.scenario for c in todo}:
        _scenario(name)                                  # a bad name fails before any run
    weights = [_scenario(c.scenario).duration_s for c in todo]
    prog = Progress(int(sum(weights) * 10), f'imdrive-robustness ({len(todo)} runs)')
    slots: list[dict | None] = [None] * len(todo)
    done = 0.0
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        futures = {pool.submit(_run, c): n for n, c in enumerate(todo)}
        for f in as_completed(futures):
            n = futures[f]
            slots[n] = f.result()
            done += weights[n]
            prog.update(int(done * 10))
    prog.close()
    results = [r for r in slots if r is not None]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'results.json').write_text(json.dumps(results, indent=1) + '\n')
    _write_report(results, variants, args)
    return results


@interruptible('imdrive-robustness')
def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    args = _parser().parse_args(argv)
    try:
        results = run(args)
    except ValueError as err:
        print(f'imdrive-robustness: error: {err}', file=sys.stderr)
        return 2
    print((args.out / 'table.md').read_text(), end='')
    what = 'table.md' if args.report else 'results.json, table.md'
    print(f'{len(results)} runs; wrote {args.out}/{what}'
          + ('' if args.no_plot else ', corners.png'))
    return 0


if __name__ == '__main__':
    sys.exit(main())
