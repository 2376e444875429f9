"""
``imdrive-fw-check``: the field-weakening steady states beside motulator's machine, open loop.

    pip install 'imdrive_sensorless[crosscheck]'      # motulator; it needs Python >= 3.12
    imdrive-fw-check --out fw_check

This package's drive (sensored, the average inverter, field weakening on, no sensor noise)
holds 1.5 and 2 times base speed (225 and 300 rad/s) under the 2.5 N m brake of
``field-weakening-2x``; at the end of each hold it reads its steady state over 0.1 s: the
speed, the applied voltage's amplitude and angular frequency, the stator current, the rotor
flux and the torque. motulator's Γ-model ``InductionMachine`` (the same machine through its
inverse-Γ parameters), held at that speed, is fed that voltage, a rotating vector of that
amplitude and frequency, open loop from rest for 1 s (ten rotor time constants), integrated by
``solve_ivp`` (DOP853, tolerance 1e-10); its current, rotor flux (T-model) and torque at the end
are set against this package's. The command prints both and their relative differences;
``OUT/fw_check.json`` keeps them. It fails (status 1) beyond the bound (``--bound``, default
1 %).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Any

import numpy as np

from . import interruptible
from ._crosscheck import check_parser, gamma_machine, run_check
from ..config import load_scenario
from ..core.control.reference import SpeedProfile
from ..core.drive.sensors import CurrentSensorConfig
from ..core.params import SUBSTITUTE_750W
from ..core.sim.closed_loop import simulate

DEFAULT_BOUND = 0.01
SPEEDS = (225.0, 300.0)            # 1.5 and 2 times base speed (rad/s)
HOLD_S = 2.0
WINDOW_S = 0.1


def our_steady_states() -> list[dict[str, float]]:
    """Run the drive through both holds; return the steady state at the end of each."""
    sc = load_scenario('field-weakening-2x')
    points, t = [[0.0, 0.0], [0.5, 0.0]], 0.5
    ends = []
    for w in SPEEDS:
        t += 1.5
        points.append([t, w])
        t += HOLD_S
        points.append([t, w])
        ends.append(t)
    sc = dataclasses.replace(sc, name='field-weakening-holds', duration_s=t, windows={},
                             speed_reference=SpeedProfile.from_data(points, where='holds'),
                             sensors=CurrentSensorConfig())
    r = simulate(sc, 'rdkf', 'sensored')
    out = []
    for w, end in zip(SPEEDS, ends):
        m = (r.t_s > end - WINDOW_S) & (r.t_s <= end)
        angle = np.unwrap(np.angle(r.u_applied[m]))
        w_s = float(np.polyfit(r.t_s[m], angle, 1)[0])
        out.append({'speed_reference_rad_s': w, 'w_mech_rad_s': float(np.mean(r.w_mech[m])),
                    'u_v': float(np.mean(np.abs(r.u_applied[m]))), 'w_s_el_rad_s': w_s,
                    'i_s_a': float(np.mean(np.abs(r.i_true[m]))),
                    'psi_r_wb': float(np.mean(np.abs(r.psi_r[m]))),
                    'torque_n_m': float(np.mean(r.T_e[m]))})
    return out


def motulator_steady_state(motulator: dict, point: dict[str, float]) -> dict[str, float]:
    """Drive motulator's machine open loop with the point's voltage; return its steady state."""
    from scipy.integrate import solve_ivp
    p = SUBSTITUTE_750W
    machine = gamma_machine(motulator, p)
    u, w_s, w_m = point['u_v'], point['w_s_el_rad_s'], point['w_mech_rad_s']

    def rhs(t, y):
        machine.state.psi_s_ab = complex(y[0], y[1])
        machine.state.psi_r_ab = complex(y[2], y[3])
        machine.inp.u_s_ab = u * np.exp(1j * w_s * t)
        machine.inp.w_M = w_m
        machine.set_outputs(t)
        ds, dr = machine.rhs(t)
        return [ds.real, ds.imag, dr.real, dr.imag]
    sol = solve_ivp(rhs, (0.0, 1.0), [0.0, 0.0, 0.0, 0.0], method='DOP853', rtol=1e-10,
                    atol=1e-10, dense_output=True)
    ts = np.linspace(1.0 - WINDOW_S, 1.0, 200)
    i_s, psi_r, tau = [], [], []
    for y in sol.sol(ts).T:
        machine.state.psi_s_ab = complex(y[0], y[1])
        machine.state.psi_r_ab = complex(y[2], y[3])
        machine.set_outputs(0.0)
        i_s.append(abs(machine.out.i_s_ab))
        # the T model's rotor flux from the Γ model's: psi_r = (L_m / L_s) psi_R (gamma)
        psi_r.append(abs(machine.state.psi_r_ab) * p.L_m / p.L_s)
        tau.append(float(machine.out.tau_M))
    return {'i_s_a': float(np.mean(i_s)), 'psi_r_wb': float(np.mean(psi_r)),
            'torque_n_m': float(np.mean(tau))}


def compare(motulator: dict) -> dict[str, Any]:
    """Return both steady states at 1.5 and 2 times base speed and their differences."""
    rows = []
    for point in our_steady_states():
        theirs = motulator_steady_state(motulator, point)
        diff = {k: abs(point[k] / theirs[k] - 1.0) for k in theirs}
        rows.append({'imdrive': point, 'motulator': theirs, 'relative_difference': diff})
    return {'points': rows}


def _parser() -> argparse.ArgumentParser:
    return check_parser('imdrive-fw-check', __doc__, DEFAULT_BOUND, plot=False)


def _report(doc: dict) -> float:
    worst = 0.0
    for row in doc['points']:
        a, b, d = row['imdrive'], row['motulator'], row['relative_difference']
        print(f'{a["w_mech_rad_s"]:.1f} rad/s: {a["u_v"]:.1f} V at {a["w_s_el_rad_s"]:.1f} '
              f'el. rad/s')
        for k, label, unit in (('i_s_a', '|i_s|', 'A'), ('psi_r_wb', '|psi_r|', 'Wb'),
                               ('torque_n_m', 'torque', 'N m')):
            print(f'  {label}: imdrive {a[k]:.4f} {unit}, motulator {b[k]:.4f} {unit}, '
                  f'differ by {100 * d[k]:.3f} %')
            worst = max(worst, d[k])
    return worst


@interruptible('imdrive-fw-check')
def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    return run_check('imdrive-fw-check', _parser().parse_args(argv), compare, _report)


if __name__ == '__main__':
    sys.exit(main())
