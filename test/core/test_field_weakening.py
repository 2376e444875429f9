"""Field weakening: the 1/w feed-forward, the voltage integrator, the 2x base-speed scenario."""

import dataclasses
import math
import sys

from imdrive_sensorless.config import load_scenario
from imdrive_sensorless.core.control.controller import (C, cascade_step, ControllerConfig,
                                                        ControllerGains, N_CTRL_STATE)
from imdrive_sensorless.core.sim.closed_loop import simulate
from imdrive_sensorless.core.sim.metrics import run_metrics
import numpy as np
import pytest

ON = ControllerConfig(field_weakening=True)
OFF = ControllerConfig()


def _state() -> np.ndarray:
    s = np.zeros(N_CTRL_STATE)
    s[C.E_RE] = 1.0
    return s


def _steps(cfg, inputs):
    g, s = ControllerGains.design(cfg).pack(), _state()
    return [cascade_step(g, s, s, *x) for x in inputs], s


BELOW_BASE = """
name: below-base
duration_s: 1.5
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.9, 100.0], [1.5, 100.0]]
load: {steps: [[1.1, 3.0]], mode: brake}
estimator:
  overrides: {q_flux: 2.0e-2}
"""


def test_below_base_speed_it_is_the_fixed_flux_cascade(tmp_path):
    # a start to 100 rad/s under 3 N m: the voltage stays under the margin, so the run with
    # field weakening is the run without it, sample for sample
    path = tmp_path / 'below-base.yaml'
    path.write_text(BELOW_BASE)
    plain = load_scenario(path)
    weakening = dataclasses.replace(plain, controller_overrides={'field_weakening': True})
    a, b = simulate(plain, 'rdkf', 'sensorless'), simulate(weakening, 'rdkf', 'sensorless')
    assert np.max(np.abs(a.u_cmd)) < ControllerGains.design(ON).fw_u
    for name in ('w_mech', 'w_est', 'i_true', 'psi_r', 'u_cmd', 'psi_ref'):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.all(b.psi_ref == ON.flux_reference_wb)


def test_the_feed_forward_is_the_one_over_w_law():
    # at twice base speed the reference is half the rated flux: a machine at exactly that flux
    # gets no flux error (i_d* is the integrator's, zero here), the fixed-flux cascade does
    # (its proportional part and the integrator's first step)
    gains = ControllerGains.design(ON)
    w = 2.0 * gains.fw_w_base / gains.n_p
    psi = complex(0.5 * ON.flux_reference_wb, 0.0)
    error = 0.5 * ON.flux_reference_wb
    for cfg, want in ((ON, 0.0), (OFF, (gains.kp_psi + gains.ki_psi * ON.T_s) * error)):
        g, s = ControllerGains.design(cfg).pack(), _state()
        _, i_d_ref, _, _ = cascade_step(g, s, _state(), w, w, psi, 0j)
        assert i_d_ref == pytest.approx(want, abs=1e-12)
    # the base speed is where the no-load voltage w_s psi_ref L_s / L_m reaches the margin
    m = ON.motor
    assert gains.fw_w_base * ON.flux_reference_wb * m.L_s / m.L_m == pytest.approx(gains.fw_u)
    assert gains.fw_u == pytest.approx(0.95 * 325.0 / math.sqrt(3.0))


def test_the_voltage_integrator_lowers_the_flux_within_its_bounds():
    # a current error the loops cannot follow: |u_dq| stays above the margin, the integrator
    # runs down at its gain and stops at -psi_ref; the reference never goes below flux_min_wb
    gains = ControllerGains.design(ON)
    g, s = gains.pack(), _state()
    s[C.I_PSI] = 2.0
    w = 0.5 * gains.fw_w_base / gains.n_p
    last = 0.0
    for k in range(4000):
        cascade_step(g, s, s, 300.0, w, complex(0.5, 0.0), complex(0.0, -8.0))
        assert -ON.flux_reference_wb <= s[C.I_FW] <= last
        last = s[C.I_FW]
    assert s[C.I_FW] == -ON.flux_reference_wb
    # the flux error then is flux_min - |psi|: with |psi| at the floor no flux current is asked
    g2, s2 = gains.pack(), s.copy()
    s2[C.I_PSI] = 0.0
    _, i_d_ref, _, _ = cascade_step(g2, s2, s2.copy(), 0.0, w, complex(ON.flux_min_wb, 0.0),
                                    0j)
    assert i_d_ref == pytest.approx(0.0, abs=1e-12)


def test_a_field_weakening_margin_is_refused_outside_its_range():
    with pytest.raises(ValueError, match='field_weakening_margin must be in'):
        ControllerConfig(field_weakening_margin=1.2)
    with pytest.raises(ValueError, match='flux_min_wb=0.6 must be below'):
        ControllerConfig(field_weakening=True, flux_min_wb=0.6)
    assert ControllerConfig(flux_reference_wb=0.05).flux_min_wb == 0.1   # off: no floor


@pytest.mark.slow
@pytest.mark.parametrize('feedback', ['sensorless', 'sensored'])
def test_twice_base_speed_under_half_rated_load(feedback):
    # the 2x scenario: the drive reaches 300 rad/s under the 2.5 N m brake and comes back, its
    # command at the inverter's limit for at most 0.1 % of the samples (sensored: 51 of 108 000,
    # as the ramp crosses base speed), its current under the limit, no trip
    sc = load_scenario('field-weakening-2x')
    r = simulate(sc, 'rdkf', feedback)
    m = run_metrics(r, sc.windows)
    u_max = 325.0 / math.sqrt(3.0)
    assert m['stable'] and not np.any(r.tripped)
    u = np.abs(r.u_cmd)
    assert np.max(u) <= u_max * (1 + 1e-12) and np.mean(u > u_max * (1 - 1e-9)) < 1e-3
    assert np.max(np.abs(r.i_true)) < 1.05 * 10.0
    hs = m['windows']['high_speed']
    assert hs['tracking_error_rms_rad_s'] < 3.0, hs
    assert abs(hs['speed_error_mean_rad_s']) < 3.0, hs
    at = slice(int(4.0 / sc.plant_config().T_s), int(5.0 / sc.plant_config().T_s))
    assert np.mean(np.abs(r.psi_r[at])) < 0.6 * sc.controller_config(feedback).flux_reference_wb


@pytest.mark.slow
def test_without_field_weakening_the_drive_does_not_reach_twice_base_speed():
    # at the rated flux the voltage limit holds the machine near 189 rad/s
    sc = load_scenario('field-weakening-2x')
    fixed = dataclasses.replace(sc, controller_overrides={})
    r = simulate(fixed, 'rdkf', 'sensored')
    assert np.max(r.w_mech) < 200.0


@pytest.mark.skipif(sys.version_info < (3, 12), reason='motulator needs Python >= 3.12')
def test_the_steady_states_agree_with_motulators_machine():
    """imdrive-fw-check's comparison: 1.5 and 2 times base speed, open loop in motulator."""
    pytest.importorskip('motulator')
    from imdrive_sensorless.cli._crosscheck import motulator_parts
    from imdrive_sensorless.cli.fw_check import compare, DEFAULT_BOUND
    rows = compare(motulator_parts())['points']
    assert [round(r['imdrive']['speed_reference_rad_s']) for r in rows] == [225, 300]
    for r in rows:
        assert max(r['relative_difference'].values()) < DEFAULT_BOUND / 5, r
    assert rows[1]['imdrive']['psi_r_wb'] < rows[0]['imdrive']['psi_r_wb'] < 0.4
