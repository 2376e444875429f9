"""
``imdrive-sim --faults FILE``: the nodes' loop rules offline with injected faults.

Runs the scenario twice through :mod:`imdrive_sensorless.core.sim.fault_sim` (fault-free and with
the faults of FILE), prints one row per fault (the largest speed deviation from the
fault-free run in its window, and whether the loop held), the events the nodes would have
logged, and writes ``OUT/faults.json`` and ``OUT/<scenario>-faults.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ._documents import write_json
from ._progress import Progress
from ..config import load_yaml
from ..core.sim.fault_sim import fault_report, faults_from_data, run_faults
from ..core.sim.scenario import Scenario


def load_faults(path: Path):
    """Read and validate a fault file (``ValueError`` names the file and the key)."""
    return faults_from_data(load_yaml(path), where=str(path))


def run_fault_study(scenario: Scenario, path: Path, estimator: str, seed: int | None,
                    out: Path, plot: bool = True) -> dict[str, Any]:
    """Run fault-free and faulty; write faults.json (and the plot); return the document."""
    faults = load_faults(path)
    prog = Progress(2, f'imdrive-sim {scenario.name} --faults {path.name} (2 runs)')
    nominal = run_faults(scenario, [], estimator, seed)
    prog.update(1)
    faulty = run_faults(scenario, faults, estimator, seed)
    prog.update(2)
    prog.close()
    rows = fault_report(nominal, faulty, faults)
    doc = {'scenario': scenario.name, 'faults_file': str(path), 'estimator': estimator,
           'held_all': all(r['held'] for r in rows), 'faults': rows,
           'counters': faulty.counters,
           'events': [{'virtual_wall_s': round(t, 3), 'level': e.level, 'sample': e.sample,
                       'text': e.text} for t, e in faulty.events]}
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / 'faults.json', doc)
    if plot:
        _plot(scenario, nominal, faulty, faults, out / f'{scenario.name}-faults.png')
    return doc


def print_fault_table(doc: dict[str, Any]) -> None:
    """One row per fault, then the logged events at WARN and ERROR."""
    print(f'scenario {doc["scenario"]}, estimator {doc["estimator"]}, faults from '
          f'{doc["faults_file"]}')
    print('speed deviation from the fault-free run, mechanical rad/s, in each window')
    print(f'{"fault":<34}{"window (s)":>18}{"max dev":>10}  held')
    for r in doc['faults']:
        w = r['window_s']
        print(f'{r["fault"]:<34}{f"{w[0]:.2f}-{w[1]:.2f}":>18}'
              f'{r["max_speed_deviation_rad_s"]:>10.3f}  {"yes" if r["held"] else "NO"}')
    print('events the nodes log (WARN/ERROR):')
    for e in doc['events']:
        if e['level'] != 'info':
            print(f'  [{e["level"].upper()}] {e["text"]}')
    print('the loop held through every fault' if doc['held_all']
          else 'the loop did NOT hold through every fault')


def _plot(scenario, nominal, faulty, faults, path: Path) -> None:
    from .plots import _pyplot
    plt = _pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    d = 12
    ax[0].plot(faulty.t_s[::d], faulty.w_ref[::d], 'k--', lw=0.8, label='reference')
    ax[0].plot(nominal.t_s[::d], nominal.w_mech[::d], color='C0', lw=1.2, alpha=0.5,
               label='true, fault-free')
    ax[0].plot(faulty.t_s[::d], faulty.w_mech[::d], color='C3', lw=1.0, label='true, faults')
    ax[0].plot(faulty.t_s[::d], faulty.w_est[::d], color='C1', lw=0.6, ls='--',
               label='estimated, faults')
    n = min(len(nominal.w_mech), len(faulty.w_mech))
    ax[1].plot(faulty.t_s[:n:d], (faulty.w_mech[:n] - nominal.w_mech[:n])[::d], color='C3',
               lw=0.8)
    for f in faults:
        for a in ax:
            a.axvline(f.at_s, color='grey', lw=0.6, ls=':')
        ax[0].annotate(f.kind, (f.at_s, ax[0].get_ylim()[1]), fontsize=7, rotation=90,
                       va='top', ha='right')
    ax[0].set_ylabel('speed (rad/s)')
    ax[0].legend(fontsize=8, loc='lower left')
    ax[1].set_ylabel('true speed, faults - fault-free (rad/s)')
    ax[1].set_xlabel('time (s)')
    fig.suptitle(f'{scenario.name}: the loop through injected faults')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
