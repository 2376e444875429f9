"""
``imdrive-observer-check``: the reduced-order observer (kind 'rfo') beside motulator's.

    pip install 'imdrive_sensorless[crosscheck]'      # motulator; it needs Python >= 3.12
    imdrive-observer-check --out observer_check

One open-loop V/f run of the substitute motor (:func:`~..core.drive.openloop.vf_run`: pre-flux,
a ramp to 40 Hz, a 3 N m load step at 2.5 s, the sensors' noise) gives the sampled voltages and
currents. motulator's ``SpeedFluxObserver`` (its defaults: ``k_o = (alpha/2 + 0.2 |w_m|) /
(alpha - j w_m)``, speed pole 2 pi 60 rad/s, no mechanical model), built on the same machine's
inverse-Gamma parameters, and this package's observer get the same samples. The command prints
the largest difference of their rotor flux (relative to its magnitude) and speed, and how far
each is from the simulated machine; ``OUT/observer_check.json`` keeps the figures,
``OUT/observer_check.png`` the traces. It fails (status 1) when the two differ by more than the
bound of docs/findings.md (``--bound``, relative).

Both discretise the observer the same way (:mod:`~..core.estimation.reduced_observer`), so what
separates them is floating-point rounding: each step adds a few units in the last place, which
the observer's stable error dynamics forget at their slowest pole.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

from . import interruptible
from ._crosscheck import check_parser, version
from ._documents import write_json
from ..core.drive.load import LoadProfile
from ..core.drive.openloop import vf_run, VfProfile
from ..core.drive.plant import PlantConfig
from ..core.estimation.estimator_config import EstimatorConfig
from ..core.estimation.reduced_observer import inverse_gamma, ReducedOrderObserver
from ..core.params import SUBSTITUTE_750W
from ..optional import MissingExtra, require

DEFAULT_BOUND = 1e-9


def _run_motulator(motulator_im, config: EstimatorConfig, u: np.ndarray, i_inst: np.ndarray,
                   i_next: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Run motulator's observer on the samples: rotor flux (T-model, stationary), speed."""
    p = config.motor
    R_R, L_sgm, L_M = inverse_gamma(p.R_s, p.R_r, p.L_s, p.L_r, p.L_m)
    par = motulator_im.InductionMachineInvGammaPars(n_p=p.n_p, R_s=p.R_s, R_R=R_R,
                                                    L_sgm=L_sgm, L_M=L_M)
    obs = motulator_im.SpeedFluxObserver(
        par, 2.0 * math.pi * config.rfo_speed_bandwidth_hz, config.T_s,
        lambda w_m: (0.5 * par.alpha + config.rfo_zeta * abs(w_m)) / (par.alpha - 1j * w_m))
    psi = np.empty(len(u), complex)
    w = np.empty(len(u))
    for k in range(len(u)):
        out = obs.compute_output(complex(u[k]), complex(i_inst[k]))
        obs.update(config.T_s, out)
        fo = obs.flux_observer
        psi[k] = (p.L_r / p.L_m) * (fo.psi_s * np.exp(1j * fo.theta_c) - L_sgm * i_next[k])
        w[k] = obs.w_M
    return psi, w


def compare(motulator_im, seed: int = 0) -> dict[str, Any]:
    """Run both observers on one open-loop record; return the figures and the traces."""
    plant = PlantConfig(load=LoadProfile(steps=((2.5, 3.0),)))
    run = vf_run(plant, VfProfile(duration_s=3.5), np.random.default_rng(seed))
    # motulator adapts from the first sample on; so does this observer here
    config = EstimatorConfig(kind='rfo', motor=SUBSTITUTE_750W, adapt_after_s=0.0,
                             psi_min_wb=1e-300)
    u, i_next = run.u_applied, run.i_s_ab_meas
    i_inst = np.concatenate([[0j], i_next[:-1]])       # the current at the period's start
    ours = ReducedOrderObserver(config).run(u, i_next, i0=0j)
    psi_m, w_m = _run_motulator(motulator_im, config, u, i_inst, i_next)
    scale = np.maximum(np.abs(psi_m), 1e-3)
    after = run.t_s >= 0.5                              # the pre-flux built the flux

    def rms(x):
        return float(np.sqrt(np.mean(np.abs(x[after]) ** 2)))
    return {
        'samples': int(len(u)), 'seed': seed,
        'flux_difference_max_relative': float(np.max(np.abs(ours.psi_r_ab - psi_m) / scale)),
        'speed_difference_max_rad_s': float(np.max(np.abs(ours.w_mech - w_m))),
        'speed_error_rms_rad_s': {'imdrive_rfo': rms(ours.w_mech - run.w_mech),
                                  'motulator': rms(w_m - run.w_mech)},
        'flux_error_rms_wb': {'imdrive_rfo': rms(ours.psi_r_ab - run.psi_r_ab),
                              'motulator': rms(psi_m - run.psi_r_ab)},
        'traces': (run, ours, psi_m, w_m),
    }


def _plot(result: dict[str, Any], path: Path) -> None:
    from .plots import _pyplot
    plt = _pyplot()
    run, ours, psi_m, w_m = result['traces']
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    ax[0].plot(run.t_s, run.w_mech, 'k', lw=2, label='machine')
    ax[0].plot(run.t_s, ours.w_mech, label='imdrive rfo')
    ax[0].plot(run.t_s, w_m, '--', label='motulator')
    ax[0].set_ylabel('speed (rad/s)')
    ax[0].legend()
    ax[1].plot(run.t_s, np.abs(run.psi_r_ab), 'k', lw=2, label='machine')
    ax[1].plot(run.t_s, np.abs(ours.psi_r_ab), label='imdrive rfo')
    ax[1].plot(run.t_s, np.abs(psi_m), '--', label='motulator')
    ax[1].set_ylabel('|psi_r| (Wb)')
    floor = 1e-17                                   # exact agreement drawn at the floor
    ax[2].semilogy(run.t_s, np.maximum(np.abs(ours.psi_r_ab - psi_m)
                                       / np.maximum(np.abs(psi_m), 1e-3), floor),
                   label='flux (relative)')
    ax[2].semilogy(run.t_s, np.maximum(np.abs(ours.w_mech - w_m), floor), label='speed (rad/s)')
    ax[2].axhline(result['bound'], color='r', lw=1, label='bound (relative)')
    ax[2].set_ylim(floor / 2, 1e-6)
    ax[2].set_ylabel('|imdrive - motulator|')
    ax[2].set_xlabel('t (s)')
    ax[2].legend()
    fig.suptitle('imdrive-observer-check: the reduced-order observer beside motulator')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _parser() -> argparse.ArgumentParser:
    ap = check_parser('imdrive-observer-check', __doc__, DEFAULT_BOUND)
    ap.add_argument('--seed', type=int, default=0, help='sensor-noise seed (default 0)')
    return ap


@interruptible('imdrive-observer-check')
def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    args = _parser().parse_args(argv)
    try:
        motulator_im = _motulator_im()
    except MissingExtra as err:
        print(f'imdrive-observer-check: {err}', file=sys.stderr)
        return 2
    result = compare(motulator_im, args.seed)
    result['bound'] = args.bound
    args.out.mkdir(parents=True, exist_ok=True)
    figures = {k: v for k, v in result.items() if k not in ('traces', 'bound')}
    figures['bound_relative'] = args.bound
    figures['motulator_version'] = version('motulator')
    write_json(args.out / 'observer_check.json', figures)
    if not args.no_plot:
        _plot(result, args.out / 'observer_check.png')
    f = figures
    d_psi, d_w = f['flux_difference_max_relative'], f['speed_difference_max_rad_s']
    print(f'{f["samples"]} samples, motulator {f["motulator_version"]}: flux differs by at '
          f'most {d_psi:.2e} (relative), speed by {d_w:.2e} rad/s')
    for who in ('imdrive_rfo', 'motulator'):
        print(f'  {who:12s} against the machine after the pre-flux: speed rms '
              f'{f["speed_error_rms_rad_s"][who]:.4f} rad/s, flux rms '
              f'{f["flux_error_rms_wb"][who]:.5f} Wb')
    print(f'wrote {args.out}/observer_check.json' + ('' if args.no_plot else ', .png'))
    w_scale = max(float(np.max(np.abs(result['traces'][3]))), 1.0)
    if d_psi > args.bound or d_w > args.bound * w_scale:
        print(f'imdrive-observer-check: the observers differ beyond the bound {args.bound:g}',
              file=sys.stderr)
        return 1
    return 0


def _motulator_im():
    require('motulator')
    import importlib
    return importlib.import_module('motulator.drive.control.im')


if __name__ == '__main__':
    sys.exit(main())
