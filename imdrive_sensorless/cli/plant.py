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
import json
import math
from pathlib import Path
import sys
import time

import numpy as np

from ._progress import Progress
from ..config import plant_from_yaml
from ..core.load import LoadProfile
from ..core.plant import DrivePlant, PlantConfig
from ..core.sensors import CurrentSensorConfig
from ..core.steady_state import steady_state


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-plant',
                                 description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=3.0, help='simulated time (s)')
    ap.add_argument('--frequency', type=float, default=50.0, help='final supply frequency (Hz)')
    ap.add_argument('--ramp', type=float, default=1.0, help='V/f ramp time (s)')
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
    cfg = PlantConfig(motor=base.motor, T_s=base.T_s, inverter=base.inverter,
                      sensors=CurrentSensorConfig(noise_std_a=args.noise),
                      encoder=base.encoder,
                      load=LoadProfile(steps=((args.load_at, args.load),)))
    plant = DrivePlant(cfg, np.random.default_rng(args.seed))
    p = cfg.motor
    V_n = 230.0 * math.sqrt(2.0 / 3.0)                 # rated phase peak of the 230 V motor
    n = int(round(args.duration / cfg.T_s))
    boost = p.R_s * 2.0                                 # I*R boost: ~2 A of magnetising current
    rec = np.empty((n, 9))
    phase = 0.0
    prog = Progress(n, 'imdrive-plant')
    t0 = time.perf_counter()
    for k in range(n):
        t = k * cfg.T_s
        f = args.frequency * min(t / args.ramp, 1.0)
        V = boost + (V_n - boost) * f / 50.0
        phase += 2.0 * math.pi * f * cfg.T_s
        s = plant.step(V * complex(math.cos(phase), math.sin(phase)))
        rec[k] = (s.t_s, s.w_mech, s.encoder_speed, s.T_e, abs(s.psi_r), s.i_a_meas,
                  s.i_s.real, s.T_L, abs(s.i_s))
        if k % 2000 == 0:
            prog.update(k)
    prog.close()
    wall = time.perf_counter() - t0
    w_s = 2.0 * math.pi * args.frequency
    V_end = boost + (V_n - boost) * args.frequency / 50.0
    last = rec[-int(0.2 / cfg.T_s):]                    # last 0.2 s: steady state
    w_mech = float(np.mean(last[:, 1]))
    slip = 1.0 - p.n_p * w_mech / w_s
    ss = steady_state(p, V_end, w_s, slip)
    summary = {
        'simulated_s': args.duration, 'wall_s': wall, 'realtime_factor': args.duration / wall,
        'final_speed_rad_s': w_mech, 'slip': slip,
        'encoder_speed_error_rms_rad_s': float(np.sqrt(np.mean((last[:, 2] - last[:, 1]) ** 2))),
        'torque_n_m': float(np.mean(last[:, 3])), 'circuit_torque_n_m': ss.torque,
        'current_rms_a': float(np.sqrt(np.mean(last[:, 8] ** 2) / 2.0)),
        'circuit_current_rms_a': abs(ss.I_s) / math.sqrt(2.0),
        'rotor_flux_wb': float(np.mean(last[:, 4])), 'circuit_rotor_flux_wb': abs(ss.psi_r),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / 'plant.csv', 'w', newline='') as fh:
        w = csv.writer(fh)
        w.writerow(['t_s', 'w_mech_rad_s', 'encoder_speed_rad_s', 'torque_n_m',
                    'rotor_flux_wb', 'i_a_meas_a', 'i_a_true_a', 'load_torque_n_m'])
        w.writerows(rec[::12, :8].tolist())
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
