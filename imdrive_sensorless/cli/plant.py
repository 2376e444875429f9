"""
``imdrive-plant``: open-loop run of the simulated drive, checked against the circuit.

A V/f start of the plant core (inverter, sensors, encoder, load) with no controller or
estimator: it shows the physics every estimator is judged on. The steady state reached under
load is compared with the T-equivalent circuit at the same supply and speed; the run is written
as CSV and PNG plots.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
from pathlib import Path
import sys
import time

import numpy as np

from . import interruptible
from ._progress import Progress
from ..config import plant_from_yaml
from ..core.drive.load import LoadProfile
from ..core.drive.openloop import vf_run, VfProfile
from ..core.drive.plant import PlantConfig
from ..core.drive.sensors import CurrentSensorConfig
from ..core.drive.steady_state import steady_state


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-plant',
                                 description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=3.0, help='simulated time (s)')
    ap.add_argument('--frequency', type=float, default=50.0, help='final supply frequency (Hz)')
    ap.add_argument('--ramp', type=float, default=1.0, help='V/f ramp time (s)')
    ap.add_argument('--preflux', type=float, default=0.0, help='DC pre-flux time (s)')
    ap.add_argument('--preflux-v', type=float, default=12.0, help='DC pre-flux voltage (V)')
    ap.add_argument('--load', type=float, default=3.0, help='load torque step (N m)')
    ap.add_argument('--load-at', type=float, default=2.0, help='load step time (s)')
    ap.add_argument('--noise', type=float, default=0.02, help='current-sensor noise std (A)')
    ap.add_argument('--plant', type=Path, help='plant YAML (key "plant"); default: substitute')
    ap.add_argument('--seed', type=int, default=0)
    ap.add_argument('--out', type=Path, default=Path('plant_out'), help='output directory')
    return ap


def run(args: argparse.Namespace) -> dict:
    """Run the V/f start; return the summary (also written to ``OUT/summary.json``)."""
    base = plant_from_yaml(args.plant) if args.plant else PlantConfig()
    cfg = dataclasses.replace(base, sensors=CurrentSensorConfig(noise_std_a=args.noise),
                              load=LoadProfile(steps=((args.load_at, args.load),)))
    profile = VfProfile(duration_s=args.duration, preflux_s=args.preflux,
                        preflux_v=args.preflux_v, ramp_s=args.ramp,
                        frequency_hz=args.frequency, boost_v=2.0 * cfg.motor.R_s)
    prog = Progress(int(round(args.duration / cfg.T_s)), 'imdrive-plant')
    t0 = time.perf_counter()
    r = vf_run(cfg, profile, np.random.default_rng(args.seed), progress=lambda k, _n:
               prog.update(k))
    prog.close()
    wall = time.perf_counter() - t0
    p = cfg.motor
    w_s = 2.0 * math.pi * args.frequency
    last = r.t_s > r.t_s[-1] - 0.2                      # last 0.2 s: steady state
    w_mech = float(np.mean(r.w_mech[last]))
    slip = 1.0 - p.n_p * w_mech / w_s
    V = float(np.mean(np.abs(r.u_applied[last])))         # after the inverter's limit
    ss = steady_state(p, V, w_s, slip)
    summary = {
        'simulated_s': args.duration, 'wall_s': wall, 'realtime_factor': args.duration / wall,
        'final_speed_rad_s': w_mech, 'slip': slip,
        'encoder_speed_error_rms_rad_s':
            float(np.sqrt(np.mean((r.encoder_speed[last] - r.w_mech[last]) ** 2))),
        'torque_n_m': float(np.mean(r.T_e[last])), 'circuit_torque_n_m': ss.torque,
        'current_rms_a': float(np.sqrt(np.mean(np.abs(r.i_s_ab[last]) ** 2) / 2.0)),
        'circuit_current_rms_a': abs(ss.I_s) / math.sqrt(2.0),
        'rotor_flux_wb': float(np.mean(np.abs(r.psi_r_ab[last]))),
        'circuit_rotor_flux_wb': abs(ss.psi_r),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / 'plant.csv', 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['t_s', 'w_mech_rad_s', 'encoder_speed_rad_s', 'torque_n_m',
                    'rotor_flux_wb', 'i_a_meas_a', 'i_a_true_a', 'load_torque_n_m'])
        rec = np.column_stack([r.t_s, r.w_mech, r.encoder_speed, r.T_e, np.abs(r.psi_r_ab),
                               r.i_a_meas, r.i_s_ab.real, r.T_L])
        w.writerows(rec[::12].tolist())
    (args.out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    _plot(rec, args.out / 'plant.png')
    return summary


def _plot(rec: np.ndarray, path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    t = rec[:, 0]
    fig, ax = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t, rec[:, 1], label='true')
    ax[0].plot(t, rec[:, 2], '--', label='encoder (PLL)')
    ax[0].set_ylabel('speed (rad/s)')
    ax[0].legend()
    ax[1].plot(t, rec[:, 3], label='electromagnetic')
    ax[1].plot(t, rec[:, 7], label='load')
    ax[1].set_ylabel('torque (N m)')
    ax[1].legend()
    ax[2].plot(t, rec[:, 4])
    ax[2].set_ylabel('|psi_r| (Wb)')
    ax[3].plot(t, rec[:, 5], lw=0.5, label='i_a measured')
    ax[3].plot(t, rec[:, 6], lw=0.5, label='i_a true')
    ax[3].set_ylabel('current (A)')
    ax[3].set_xlabel('time (s)')
    ax[3].legend()
    fig.suptitle('Open-loop V/f start of the simulated drive (substitute 750 W motor)')
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


@interruptible('imdrive-plant')
def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    args = _parser().parse_args(argv)
    try:
        summary = run(args)
    except ValueError as err:
        print(f'imdrive-plant: error: {err}', file=sys.stderr)
        return 2
    print(f'{"quantity":<28}{"simulated":>12}{"circuit":>12}')
    for key, ref in (('torque_n_m', 'circuit_torque_n_m'),
                     ('current_rms_a', 'circuit_current_rms_a'),
                     ('rotor_flux_wb', 'circuit_rotor_flux_wb')):
        print(f'{key:<28}{summary[key]:>12.4f}{summary[ref]:>12.4f}')
    print(f'final speed {summary["final_speed_rad_s"]:.2f} rad/s, slip {summary["slip"]:.4f}, '
          f'encoder speed error rms {summary["encoder_speed_error_rms_rad_s"]:.3f} rad/s')
    print(f'{summary["simulated_s"]:.1f} s simulated in {summary["wall_s"]:.2f} s '
          f'(real-time factor {summary["realtime_factor"]:.2f})')
    print(f'wrote {args.out}/plant.csv, plant.png, summary.json')
    return 0


if __name__ == '__main__':
    sys.exit(main())
