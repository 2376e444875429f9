r"""
``imdrive-replay BAG``: compare estimators offline on a recorded (or simulated) bag.

    imdrive-replay demo_out/bag --estimator rdkf --estimator dkf --estimator ekf \\
        --set rdkf:R_s=+30% --out replay_out

``--estimator KIND[=LABEL]`` may repeat (the same kind twice under two labels, e.g.
``--estimator rdkf=rdkf-detuned --set rdkf-detuned:R_r=+40%``). ``--scenario`` takes the
estimator design of a scenario (what ``estimator_node -p scenario:=...`` uses), and with it the
inverter the voltage compensation is designed on. ``--voltage applied`` feeds the estimators the
recorded terminal voltage (a drive with voltage sensing) instead of the compensated command.
``--drive /drive2`` reads that drive of a bag that holds several (``imdrive-record
--all-drives``); ``--remap /plant/phase_currents=/my/currents`` reads bags recorded by
others. Writes
``metrics.json``, ``estimates.csv``, ``replay.png`` and with ``--bag-out DIR`` a copy of the
inputs with each estimator's estimates added under ``/replay/<label>/...``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
from typing import Sequence

import numpy as np

from . import interruptible
from ._documents import write_json
from ._progress import Progress
from ..bag.replay import (drive_remap, EstimatorSpec, load_replay, replay, ReplayData,
                          ReplayRun)
from ..config import parse_assignments, resolve_estimator, voltage_input
from ..core.estimation.estimator_config import ESTIMATOR_KINDS, EstimatorConfig
from ..core.protocol.estimator_side import VOLTAGE_INPUTS

KINDS = ESTIMATOR_KINDS
TABLE = [('speed_error_vs_encoder_rms_rad_s', 'rms vs enc'),
         ('speed_error_vs_encoder_max_abs_rad_s', 'max vs enc'),
         ('speed_error_rms_rad_s', 'rms vs true'),
         ('flux_magnitude_error_rms_wb', 'flux rms Wb'),
         ('flux_angle_error_rms_rad', 'angle rms'),
         ('rejected_samples', 'rejected'),
         ('diverged', 'diverged'),
         ('realtime_factor', 'RTF')]


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-replay', description=__doc__.split('\n')[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bag', type=Path, help='bag directory (metadata.yaml + .mcap) or .mcap')
    ap.add_argument('--estimator', action='append', metavar='KIND[=LABEL]',
                    help=f'estimator to run ({", ".join(KINDS)}, or a shipped preset such as '
                         f'ekf-tuned); repeat (default rdkf)')
    ap.add_argument('--set', action='append', default=[], metavar='[LABEL:]KEY=VALUE',
                    help='setting of one estimator (or all): R_s=+30%%, q_flux=2e-3, ...')
    ap.add_argument('--params', action='append', default=[], metavar='[LABEL:]FILE',
                    help="estimator_node parameter file (e.g. imdrive-identify's --out) for one "
                         'estimator (or all); applied before --set')
    ap.add_argument('--scenario', help='take the estimator design of this scenario')
    ap.add_argument('--voltage', choices=VOLTAGE_INPUTS,
                    help="what the estimators are fed: 'command' (plant/applied_voltage through "
                         "the compensation) or 'applied' (plant/terminal_voltage); default: "
                         "the scenario's, else 'command'")
    add_input_arguments(ap)
    ap.add_argument('--out', type=Path, default=Path('replay_out'), help='output directory')
    ap.add_argument('--bag-out', type=Path, metavar='DIR',
                    help='write the inputs plus the estimates as a new bag')
    ap.add_argument('--no-plot', action='store_true', help='skip the PNG')
    return ap


def _specs(items: list[str] | None) -> list[EstimatorSpec]:
    specs = []
    for item in items or ['rdkf']:
        name, _, label = item.partition('=')
        try:
            kind, overrides = resolve_estimator(name)   # a kind, or a preset's kind and values
        except ValueError as err:
            raise ValueError(f'--estimator {item!r}: {err}') from None
        specs.append(EstimatorSpec(label or name, kind, dict(overrides)))
    labels = [s.label for s in specs]
    if len(set(labels)) != len(labels):
        raise ValueError('--estimator: labels repeat; name them KIND=LABEL')
    return specs


def _base(scenario: str | None):
    if scenario:
        from ..config import load_scenario
        sc = load_scenario(scenario)
        return lambda kind: sc.estimator_config(kind)
    return lambda kind: EstimatorConfig(kind=kind)


def _fmt(v) -> str:
    if isinstance(v, bool) or v is None:
        return f'{str(v):>12}'
    if isinstance(v, (int, np.integer)):
        return f'{int(v):>12d}'
    return f'{v:12.4f}' if math.isfinite(v) else f'{"n/a":>12}'


def results_table(runs) -> str:
    """Return the comparison table of replay runs (one row per estimator), as printed."""
    rows = [f'{"estimator":<16}' + ''.join(f'{h:>12}' for _, h in TABLE)]
    for label, r in runs.items():
        rows.append(f'{label:<16}' + ''.join(_fmt(r.metrics.get(k, float('nan')))
                                             for k, _ in TABLE))
    return '\n'.join(rows)


def _write_csv(path: Path, d, runs) -> None:
    cols = [d.k.astype(float), d.t, d.w_encoder]
    head = ['k', 't_s', 'w_encoder_rad_s']
    if d.w_true is not None:
        cols.append(d.w_true)
        head.append('w_true_rad_s')
    for label, r in runs.items():
        cols += [r.w_mech, r.psi.real, r.psi.imag]
        head += [f'{label}_w_rad_s', f'{label}_psi_alpha_wb', f'{label}_psi_beta_wb']
    np.savetxt(path, np.column_stack(cols), delimiter=',', header=','.join(head),
               comments='', fmt='%.9g')


def _plot(path: Path, title: str, d, runs, decimate: int = 12) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    s = slice(None, None, decimate)
    fig, ax = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    ref = d.w_true if d.w_true is not None else d.w_encoder
    ax[0].plot(d.t[s], d.w_encoder[s], 'k', lw=0.8, label='encoder')
    if d.w_true is not None:
        ax[0].plot(d.t[s], d.w_true[s], 'k--', lw=0.8, label='true')
    for label, r in runs.items():
        ax[0].plot(d.t[s], r.w_mech[s], lw=0.8, label=label)
        ax[1].plot(d.t[s], (r.w_mech - ref)[s], lw=0.8, label=label)
        ax[2].plot(d.t[s], np.abs(r.psi)[s], lw=0.8, label=label)
    if d.psi_true is not None:
        ax[2].plot(d.t[s], np.abs(d.psi_true)[s], 'k--', lw=0.8, label='true')
    ax[0].set_ylabel('speed (rad/s)')
    ax[1].set_ylabel('speed error vs ' + ('true' if d.w_true is not None else 'encoder'))
    ax[2].set_ylabel('|rotor flux| (Wb)')
    ax[2].set_xlabel('time (s)')
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(loc='best', fontsize=8)
    ax[1].set_ylim(-10, 10)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _bag_out(path: Path, d, runs) -> None:
    from ..bag.cdr import encode_joint_state, encode_vector3_stamped
    from ..bag.writer import BagWriter
    from ..wire import topics as T
    from ..wire.stamps import stamp_ns
    t_ns = stamp_ns(d.k, d.T_s)
    with BagWriter(path) as w:
        for name, td in d.bag.topics.items():
            w.add_topic(name, td.msgtype)
            w.write_many(name, td.payloads, td.log_times)
        for label, r in runs.items():
            # each estimator's output as the estimator node publishes it, under /replay/LABEL
            sp, fl = T.ESTIMATED_SPEED, T.ESTIMATED_FLUX
            n = len(t_ns)
            w.add_topic(f'/replay/{label}/speed', sp.msgtype)
            w.add_topic(f'/replay/{label}/rotor_flux', fl.msgtype)
            w.write_many(f'/replay/{label}/speed', encode_joint_state(
                t_ns, sp.frame_id, sp.joints[:1], r.theta.reshape(n, 1), r.w_mech.reshape(n, 1),
                np.full((n, 1), np.nan)), t_ns)
            w.write_many(f'/replay/{label}/rotor_flux', encode_vector3_stamped(
                t_ns, fl.frame_id, np.column_stack([r.psi.real, r.psi.imag, np.abs(r.psi)])),
                t_ns)


def add_input_arguments(ap: argparse.ArgumentParser) -> None:
    """Add the options that say where a bag's inputs are (``--drive``, ``--remap``, ...)."""
    ap.add_argument('--drive', metavar='NS',
                    help='read the drive of this namespace (/drive1) of a multi-drive bag')
    ap.add_argument('--remap', action='append', default=[], metavar='DEFAULT=TOPIC',
                    help='read a default topic from another name')
    ap.add_argument('--sample-period', type=float, help='T_s (s); default: from the stamps')


def load_inputs(bag: Path, remap_items: list[str], sample_period: float | None,
                cache: bool = True, drive: str | None = None,
                sensed: bool = False) -> ReplayData:
    """
    Read a bag's replay inputs with a progress bar.

    ``drive``: the namespace of the drive to read; ``remap_items``: ``DEFAULT=TOPIC`` items
    (over the drive's names); ``sensed``: the voltage is the terminal voltage.
    """
    remap = drive_remap(drive) if drive else {}
    for item in remap_items:
        a, sep, b = item.partition('=')
        if not sep or not a or not b:
            raise ValueError(f'--remap expects DEFAULT=TOPIC, got {item!r}')
        remap[a] = b
    files = [bag] if bag.is_file() else list(bag.glob('*.mcap'))
    size = sum(f.stat().st_size for f in files) if bag.exists() else 0
    prog = Progress(max(size, 1), f'read {bag}')
    d = load_replay(bag, remap, sample_period, progress=lambda k, _n: prog.update(k),
                    cache=cache, sensed=sensed)
    prog.close()
    return d


def _apply_params(specs: list[EstimatorSpec], items: list[str]) -> None:
    from ..config import estimator_values_from_yaml
    by_label = {s.label: s for s in specs}
    for item in items:
        label, sep, path = item.partition(':')
        if not sep or label not in by_label:
            label, path = '', item
        values = estimator_values_from_yaml(path)
        for s in ([by_label[label]] if label else specs):
            s.values.update(values)


def replay_bag(bag: Path, out: Path, estimators: list[str] | None = None, *,
               settings: Sequence[str] = (), params: Sequence[str] = (),
               scenario: str | None = None, remap: Sequence[str] = (),
               sample_period: float | None = None, bag_out: Path | None = None,
               plot: bool = True, drive: str | None = None,
               voltage: str | None = None) -> tuple[dict, dict[str, ReplayRun]]:
    """
    Replay ``bag`` through the estimators; write the outputs to ``out``; print only warnings.

    The arguments are the command line's (``--estimator KIND[=LABEL]``, ``--set``,
    ``--params``, ...). Return the metrics document (``metrics.json``) and the runs by label.
    """
    specs = _specs(estimators)
    by_label = parse_assignments(list(settings), '--set', [s.label for s in specs])
    for s in specs:
        s.settings = {**s.settings, **by_label[s.label]}     # a preset, then --set
    _apply_params(specs, list(params))
    fed = voltage_input(voltage or '', scenario or '')
    # --bag-out copies the bag's messages: read them (the cache holds the aligned arrays only)
    d = load_inputs(bag, list(remap), sample_period, cache=bag_out is None, drive=drive,
                    sensed=fed.sensed)
    for w in d.warnings:
        print(f'imdrive-replay: warning: {w}', file=sys.stderr)
    ep = Progress(len(specs), 'estimators')
    runs = replay(d, _base(scenario), specs, progress=lambda k, _n: ep.update(k),
                  voltage=fed)
    ep.close()
    out.mkdir(parents=True, exist_ok=True)
    doc = {'bag': str(bag), 'samples': int(len(d.k)), 'sample_period_s': d.T_s,
           'duration_s': float(d.t[-1] - d.t[0]), 'truth_in_bag': d.w_true is not None,
           'complete': d.bag.complete, 'warnings': d.warnings,
           'estimators': {label: {'kind': s.kind, 'settings': s.settings, 'params': s.values,
                                  'metrics': runs[label].metrics}
                          for label, s in zip(runs, specs)}}
    write_json(out / 'metrics.json', doc)
    _write_csv(out / 'estimates.csv', d, runs)
    if plot:
        _plot(out / 'replay.png', f'replay of {bag}', d, runs)
    if bag_out:
        _bag_out(bag_out, d, runs)
    return doc, runs


def run(args: argparse.Namespace) -> tuple[dict, dict[str, ReplayRun]]:
    """Replay as the parsed command line says (:func:`replay_bag`)."""
    return replay_bag(args.bag, args.out, args.estimator, settings=args.set,
                      params=args.params, scenario=args.scenario, remap=args.remap,
                      sample_period=args.sample_period, bag_out=args.bag_out, drive=args.drive,
                      plot=not args.no_plot, voltage=args.voltage)


@interruptible('imdrive-replay')
def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    args = _parser().parse_args(argv)
    try:
        doc, runs = run(args)
    except (ValueError, OSError) as err:
        print(f'imdrive-replay: error: {err}', file=sys.stderr)
        return 2
    print(results_table(runs))
    print(f'{doc["samples"]} samples ({doc["duration_s"]:.3f} s), truth in bag: '
          f'{doc["truth_in_bag"]}; wrote {args.out}/metrics.json, estimates.csv'
          + ('' if args.no_plot else ', replay.png')
          + (f' and bag {args.bag_out}' if args.bag_out else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
