"""
``imdrive-pwm-check``: the switching inverter's current ripple beside motulator's.

    pip install 'imdrive_sensorless[crosscheck]'      # motulator; it needs Python >= 3.12
    imdrive-pwm-check --out pwm_check

One operating point of the substitute motor in steady state (the T-circuit's phasors,
:func:`~..core.drive.steady_state.steady_state`: 120 V at 35 Hz, 4 % slip, about 2.5 N m), one
carrier period at 12 kHz from the carrier's peak with the reference held. This package: the
duty ratios of :func:`~..core.drive.pwm.duty_ratios` (min-max injection, 4096 counter steps),
the segments of :func:`~..core.drive.pwm.carrier_period`, the motor integrated exactly across
them (:func:`~..core.drive.pwm.integrate_segments`). motulator: its space-vector PWM's duty
ratios (``PWM.duty_ratios``), its ``CarrierComparison`` (two calls: the falling and the rising
half), its Γ-model ``InductionMachine`` (the same machine through its inverse-Γ parameters)
integrated across its intervals by ``scipy.integrate.solve_ivp`` (DOP853, tolerance 1e-11), as
its ``Simulation`` does. The ripple of each is its current minus the current under the period's
mean voltage, on 400 points of the period. The command prints the phase-a ripple peak to peak
and the ripple vector's RMS of both and their relative differences; ``OUT/pwm_check.json`` keeps
them, ``OUT/pwm_check.png`` the traces. It fails (status 1) when a difference exceeds the bound
(``--bound``, default 5 %, the issue's).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
from typing import Any

import numpy as np

from . import interruptible
from ._crosscheck import check_parser, gamma_machine, run_check
from ..core.drive.inverter import inverse_clarke
from ..core.drive.motor import ElectricalCoefficients
from ..core.drive.pwm import (carrier_period, duty_ratios, integrate_segments, mean_voltage,
                              segment_voltages)
from ..core.drive.steady_state import steady_state
from ..core.params import SUBSTITUTE_750W

DEFAULT_BOUND = 0.05
V_DC = 325.0
F_SW = 12000.0
POINTS = 400
LEVELS = 4096


def operating_point(V_peak: float = 120.0, f_hz: float = 35.0, slip: float = 0.04) -> dict:
    """Return the steady state at the start of the period: current, flux, speed, voltage."""
    p = SUBSTITUTE_750W
    w_s = 2 * math.pi * f_hz
    ss = steady_state(p, V_peak, w_s, slip)
    return {'i_s': complex(ss.I_s), 'psi_r': complex(ss.psi_r), 'w_mech': ss.w_mech,
            'u_ref': complex(V_peak), 'torque_n_m': ss.torque}


def _grid(edges: np.ndarray) -> np.ndarray:
    """Return the evaluation times: ``POINTS`` over the period, and every edge."""
    return np.unique(np.concatenate((np.linspace(0.0, edges[-1], POINTS + 1), edges)))


def ours(op: dict) -> tuple[np.ndarray, np.ndarray]:
    """Return this package's evaluation times and ripple (A, alpha-beta) over one period."""
    p = SUBSTITUTE_750W
    coef = ElectricalCoefficients.from_params(p.R_s, p.L_s, p.L_r, p.L_m, p.R_r)
    t, s = carrier_period(duty_ratios(op['u_ref'], V_DC, LEVELS), 1.0 / F_SW)
    v = segment_voltages(s, V_DC)
    u_mean = mean_voltage(t, v)
    edges = np.concatenate(([0.0], np.cumsum(t)))
    grid = _grid(edges)
    i_sw = i_av = op['i_s']
    psi_sw = psi_av = op['psi_r']
    ripple = [0j]
    for a, b in zip(grid[:-1], grid[1:]):
        cuts = np.clip(edges, a, b)
        i_sw, psi_sw = integrate_segments(coef, p.n_p, i_sw, psi_sw, op['w_mech'],
                                          np.diff(cuts), v)
        i_av, psi_av = integrate_segments(coef, p.n_p, i_av, psi_av, op['w_mech'], [b - a],
                                          [u_mean])
        ripple.append(i_sw - i_av)
    return grid, np.array(ripple)


def theirs(motulator: dict, op: dict) -> tuple[np.ndarray, np.ndarray]:
    """Return motulator's evaluation times and ripple (A, alpha-beta) over one period."""
    from scipy.integrate import solve_ivp
    p = SUBSTITUTE_750W
    machine = gamma_machine(motulator, p)
    par = machine.par
    d = motulator['PWM']().duty_ratios(op['u_ref'], V_DC)
    cmp = motulator['CarrierComparison'](N=LEVELS)
    T_half = 0.5 / F_SW
    steps, states = [], []
    for _ in range(2):                         # the falling half, then the rising one
        t_steps, q_abc, _ = cmp(T_half, d)
        steps.extend(t_steps)
        states.extend(q_abc)
    volts = [V_DC * complex(motulator['abc2complex'](np.asarray(q, float))) for q in states]
    edges = np.concatenate(([0.0], np.cumsum(steps)))
    u_mean = mean_voltage(steps, volts)
    grid = _grid(edges)
    # the Γ model's states of the same machine: stator flux, and the Γ rotor flux from
    # i_s = psi_s / L_s - (psi_R - psi_s) / L_ell
    i_s = op['i_s']
    psi_s = p.sigma_L_s * i_s + (p.L_m / p.L_r) * op['psi_r']
    psi_R = psi_s + par.L_ell * (psi_s / par.L_s - i_s)

    def current(segment_volts: list) -> np.ndarray:
        def rhs(t, y, u):
            machine.state.psi_s_ab = complex(y[0], y[1])
            machine.state.psi_r_ab = complex(y[2], y[3])
            machine.inp.u_s_ab = u
            machine.inp.w_M = op['w_mech']
            machine.set_outputs(t)
            ds, dr = machine.rhs(t)
            return [ds.real, ds.imag, dr.real, dr.imag]
        y = [psi_s.real, psi_s.imag, psi_R.real, psi_R.imag]
        out = []
        for a, b, u in zip(edges[:-1], edges[1:], segment_volts):
            if b <= a:
                continue
            inside = grid[(grid >= a) & (grid <= b)]
            sol = solve_ivp(rhs, (a, b), y, method='DOP853', t_eval=inside, rtol=1e-11,
                            atol=1e-11, args=(u,))
            for col in range(sol.y.shape[1]):
                machine.state.psi_s_ab = complex(sol.y[0, col], sol.y[1, col])
                machine.state.psi_r_ab = complex(sol.y[2, col], sol.y[3, col])
                machine.set_outputs(0.0)
                if not out or sol.t[col] > out[-1][0]:
                    out.append((sol.t[col], complex(machine.out.i_s_ab)))
            y = sol.y[:, -1]
        return np.array([c for _, c in out])

    return grid, current(volts) - current([u_mean] * len(volts))


def figures(grid_a, ripple_a, grid_b, ripple_b) -> dict[str, Any]:
    """Return the ripple figures of both and their relative differences."""
    def of(ripple):
        phase_a = np.array([inverse_clarke(r)[0] for r in ripple])
        return {'phase_a_peak_to_peak_a': float(np.ptp(phase_a)),
                'ripple_rms_a': float(np.sqrt(np.mean(np.abs(ripple) ** 2)))}
    a, b = of(ripple_a), of(ripple_b)
    diff = {k: abs(a[k] / b[k] - 1.0) for k in a}
    return {'imdrive': a, 'motulator': b, 'relative_difference': diff,
            'points': [int(len(grid_a)), int(len(grid_b))]}


def compare(motulator: dict) -> dict[str, Any]:
    """Run both over one carrier period at the operating point; return figures and traces."""
    op = operating_point()
    a = ours(op)
    b = theirs(motulator, op)
    out = figures(*a, *b)
    out['operating_point'] = {'u_ref_v': abs(op['u_ref']), 'i_s_a': abs(op['i_s']),
                              'psi_r_wb': abs(op['psi_r']), 'w_mech_rad_s': op['w_mech'],
                              'torque_n_m': op['torque_n_m'], 'V_dc_v': V_DC,
                              'switching_frequency_hz': F_SW, 'pwm_levels': LEVELS}
    out['traces'] = (a, b)
    return out


def _plot(result: dict[str, Any], path: Path) -> None:
    from .plots import _pyplot
    plt = _pyplot()
    (ta, ra), (tb, rb) = result['traces']
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for t, r, label, ls in ((ta, ra, 'imdrive', '-'), (tb, rb, 'motulator', '--')):
        ax[0].plot(1e6 * t, [inverse_clarke(x)[0] for x in r], ls, label=label)
        ax[1].plot(1e6 * t, np.abs(r), ls, label=label)
    ax[0].set_ylabel('phase-a ripple (A)')
    ax[1].set_ylabel('|ripple| (A)')
    ax[1].set_xlabel('time in the carrier period from its peak (us)')
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend()
    fig.suptitle('imdrive-pwm-check: the current ripple of one 12 kHz carrier period')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _parser() -> argparse.ArgumentParser:
    return check_parser('imdrive-pwm-check', __doc__, DEFAULT_BOUND)


def _report(doc: dict) -> float:
    op = doc['operating_point']
    print(f'operating point: {op["u_ref_v"]:.0f} V, {op["w_mech_rad_s"]:.1f} rad/s, '
          f'{op["torque_n_m"]:.2f} N m; one {F_SW / 1e3:g} kHz carrier period')
    for name, label in (('phase_a_peak_to_peak_a', 'phase-a ripple peak to peak'),
                        ('ripple_rms_a', 'ripple rms')):
        print(f'  {label}: imdrive {doc["imdrive"][name]:.5f} A, motulator '
              f'{doc["motulator"][name]:.5f} A, differ by '
              f'{doc["relative_difference"][name]:.1e} (relative)')
    return max(doc['relative_difference'].values())


@interruptible('imdrive-pwm-check')
def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    return run_check('imdrive-pwm-check', _parser().parse_args(argv), compare, _report, _plot)


if __name__ == '__main__':
    sys.exit(main())
