"""What the motulator cross-checks share: loading motulator, its machine, the run of a check."""

from __future__ import annotations

import argparse
import importlib
from pathlib import Path
import sys
from typing import Any, Callable

from ._documents import write_json
from ..core.estimation.reduced_observer import inverse_gamma
from ..core.params import MotorParams
from ..optional import MissingExtra, require


def version(module: str) -> str:
    """Return the installed version of ``module`` ('unknown' when it has no metadata)."""
    from importlib.metadata import PackageNotFoundError, version as installed
    try:
        return installed(module)
    except PackageNotFoundError:
        return 'unknown'


def motulator_parts() -> dict:
    """Import what the checks use of motulator (:class:`MissingExtra` without it)."""
    require('motulator')
    model = importlib.import_module('motulator.drive.model')
    return {'InductionMachine': model.InductionMachine,
            'InductionMachinePars': model.InductionMachinePars,
            'InductionMachineInvGammaPars': model.InductionMachineInvGammaPars,
            'CarrierComparison': importlib.import_module(
                'motulator.common.model').CarrierComparison,
            'PWM': importlib.import_module('motulator.common.control').PWM,
            'abc2complex': importlib.import_module('motulator.common.utils').abc2complex}


def gamma_machine(motulator: dict, p: MotorParams):
    """Return motulator's Γ-model machine of ``p`` (built through its inverse-Γ parameters)."""
    R_R, L_sgm, L_M = inverse_gamma(p.R_s, p.R_r, p.L_s, p.L_r, p.L_m)
    par = motulator['InductionMachinePars'].from_inv_gamma_pars(
        motulator['InductionMachineInvGammaPars'](n_p=p.n_p, R_s=p.R_s, R_R=R_R, L_sgm=L_sgm,
                                                  L_M=L_M))
    return motulator['InductionMachine'](par)


def output_name(prog: str) -> str:
    """Return a check's file and directory stem: ``imdrive-pwm-check`` -> ``pwm_check``."""
    return prog.removeprefix('imdrive-').replace('-', '_')


def check_parser(prog: str, doc: str, bound: float, plot: bool = True
                 ) -> argparse.ArgumentParser:
    """Return a check's options: ``--out``, ``--bound`` and (with ``plot``) ``--no-plot``."""
    name = output_name(prog)
    ap = argparse.ArgumentParser(prog=prog, description=doc.split('\n\n')[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', type=Path, default=Path(name),
                    help=f'output directory (default {name})')
    ap.add_argument('--bound', type=float, default=bound,
                    help=f'largest relative difference accepted (default {bound:g})')
    if plot:
        ap.add_argument('--no-plot', action='store_true', help='skip the PNG')
    return ap


def run_check(prog: str, args: argparse.Namespace, compare: Callable[[dict], dict],
              report: Callable[[dict], float], plot: Callable | None = None) -> int:
    """
    Run one cross-check: motulator, ``compare``, ``OUT/<name>.json``, the report, the status.

    ``report(doc)`` prints the figures and returns the largest relative difference; the
    status is 1 beyond ``args.bound``, 2 without motulator (the extra named), else 0.
    """
    try:
        motulator = motulator_parts()
    except MissingExtra as err:
        print(f'{prog}: {err}', file=sys.stderr)
        return 2
    result = compare(motulator)
    name = output_name(prog)
    doc: dict[str, Any] = {k: v for k, v in result.items() if k != 'traces'}
    doc['bound_relative'] = args.bound
    doc['motulator_version'] = version('motulator')
    args.out.mkdir(parents=True, exist_ok=True)
    write_json(Path(args.out) / f'{name}.json', doc)
    if plot is not None and not getattr(args, 'no_plot', False):
        plot(result, Path(args.out) / f'{name}.png')
    worst = report(doc)
    print(f'wrote {args.out}/{name}.json' + ('' if plot is None or args.no_plot else ', .png')
          + f' (motulator {doc["motulator_version"]})')
    if worst > args.bound:
        print(f'{prog}: the results differ beyond the bound {args.bound:g}', file=sys.stderr)
        return 1
    return 0
