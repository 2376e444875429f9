"""Closed loop in one process: paper scenarios, anti-windup, limits, determinism, batch."""

import dataclasses

from imdrive_sensorless.config import load_scenario
from imdrive_sensorless.core.control.reference import SpeedProfile
from imdrive_sensorless.core.drive.sensors import CurrentSensorConfig
from imdrive_sensorless.core.sim.closed_loop import Run, simulate, simulate_batch
from imdrive_sensorless.core.sim.metrics import run_metrics, settling_time
from imdrive_sensorless.core.sim.robustness import preflux_flux_error, VARIANTS
from imdrive_sensorless.core.sim.scenario import Scenario
import numba
import numpy as np
import pytest

# Stated bounds (mechanical rad/s), after the 0.5 s pre-flux: estimate vs truth and truth vs
# reference. High-speed trapezoids: RMS 1.5 and peak 8 (the peak is the start from standstill
# and the reversal through zero); 3 rad/s runs: RMS 0.6 and peak 4; the detuned 70 rad/s step:
# RMS 1 in the steady window, peak 25 in the step transient (the paper's Figs. 15-16 show
# transients of that order).
BOUNDS = {
    'paper-trapezoid': {'rms': 1.5, 'peak': 8.0, 'track': 2.0},
    'paper-load': {'rms': 1.5, 'peak': 8.0, 'track': 2.0},
    'paper-low-speed': {'rms': 0.6, 'peak': 4.0, 'track': 1.0},
    'paper-low-speed-load': {'rms': 0.6, 'peak': 4.0, 'track': 1.0},
    'paper-step-detuned': {'rms': 2.0, 'peak': 25.0, 'track': 5.0},
}


def _check(name, r, sensorless=True):
    b = BOUNDS[name]
    m = run_metrics(r, load_scenario(name).windows)
    assert m['stable'], m
    assert m['tracking_error_rms_rad_s'] < b['track'], m['tracking_error_rms_rad_s']
    if sensorless:
        assert m['speed_error_rms_rad_s'] < b['rms'], m['speed_error_rms_rad_s']
        assert m['speed_error_max_abs_rad_s'] < b['peak'], m['speed_error_max_abs_rad_s']
    return m


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(BOUNDS))
def test_paper_scenario_sensored(name):
    r = simulate(load_scenario(name), 'rdkf', 'sensored')
    m = _check(name, r, sensorless=False)
    assert m['max_current_a'] < 1.1 * 10.0


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(BOUNDS))
def test_paper_scenario_sensorless_dkf(name):
    _check(name, simulate(load_scenario(name), 'dkf', 'sensorless'))


LOW_SPEED = ('paper-low-speed', 'paper-low-speed-load')


@pytest.mark.slow
@pytest.mark.parametrize('name', sorted(set(BOUNDS) - set(LOW_SPEED)))
def test_paper_scenario_sensorless_rdkf(name):
    _check(name, simulate(load_scenario(name), 'rdkf', 'sensorless'))


@pytest.mark.slow
@pytest.mark.parametrize('name', LOW_SPEED + ('stress-zero-crossing', 'stress-low-speed-regen'))
def test_rdkf_holds_low_speed_load_and_regeneration(name):
    # where the paper shows the RDKF best: stable; in every window |mean| <= 0.5 and
    # max <= 2 rad/s (the paper's band is [-2, 2]); the flux read to 2 % at the end of
    # pre-fluxing
    sc = load_scenario(name)
    r = simulate(sc, 'rdkf', 'sensorless')
    m = run_metrics(r, sc.windows)
    assert m['stable']
    for window, w in m['windows'].items():
        assert abs(w['speed_error_mean_rad_s']) <= 0.5, (window, w)
        assert w['speed_error_max_abs_rad_s'] <= 2.0, (window, w)
    assert abs(preflux_flux_error(r)) <= 0.02, preflux_flux_error(r)


@pytest.mark.slow
def test_detuned_step_transient_of_the_rdkf_is_no_worse_than_the_dkf():
    sc = load_scenario('paper-step-detuned')
    peak = {k: run_metrics(simulate(sc, k), sc.windows)['windows']['transient'][
        'speed_error_max_abs_rad_s'] for k in ('rdkf', 'dkf')}
    assert peak['rdkf'] <= peak['dkf'], peak


@pytest.mark.slow
def test_elementwise_bound_loses_the_loop_at_3_rad_s():
    # Finding (README): the element-wise reading of eq. (12) is no valid bound and pulls the
    # flux estimate toward zero; the flux loop then over-fluxes the machine and the loop is
    # lost at 3 rad/s. The metrics must say so.
    r = simulate(load_scenario('paper-low-speed'), 'rdkf', 'sensorless',
                 estimator_overrides=VARIANTS['rdkf-elementwise'][1])
    assert not run_metrics(r)['stable']
    assert np.max(np.abs(r.psi_r)) > 1.0                     # Wb: over-fluxed (ref 0.5)


def _short(**kw):
    base = {'name': 'short', 'description': 'test', 'duration_s': 1.2,
            'speed_reference': SpeedProfile(((0, 0), (0.5, 0), (0.5, 60), (1.2, 60))),
            'estimator_overrides': {'q_flux': 2e-2}}
    base.update(kw)
    return Scenario(**base)


def test_determinism_for_a_seed():
    sc = _short(duration_s=0.8)
    a = simulate(sc, 'rdkf', seed=3)
    b = simulate(sc, 'rdkf', seed=3)
    c = simulate(sc, 'rdkf', seed=4)
    assert np.array_equal(a.w_est, b.w_est) and np.array_equal(a.i_meas, b.i_meas)
    assert not np.array_equal(a.i_meas, c.i_meas)


def test_batched_equals_single():
    # one kernel per period for both (core/sim/closed_loop.py): equal to the last bit, ADC on
    sc = _short(duration_s=0.8, sensors=CurrentSensorConfig(noise_std_a=0.02))
    other = _short(duration_s=0.8, name='other', sensors=CurrentSensorConfig(noise_std_a=0.02),
                   speed_reference=SpeedProfile(((0, 0), (0.5, 0), (0.8, -30))))
    runs = [Run(sc, 'rdkf', 'sensorless', 1), Run(sc, 'dkf', 'sensorless', 2),
            Run(other, 'rdkf', 'sensored', 3)]
    batch = simulate_batch(runs)
    for run, rb in zip(runs, batch):
        rs = simulate(run.scenario, run.estimator, run.feedback, seed=run.seed)
        for field in ('w_mech', 'w_est', 'i_q_ref', 'psi_est', 'i_meas', 'u_cmd', 'tripped'):
            assert np.array_equal(getattr(rs, field), getattr(rb, field)), field


def test_compiled_loop_equals_the_period_stepped_from_python(monkeypatch):
    # the compiled loop runs in chunks (noise refills, progress); the Python loop steps the
    # same kernels one period at a time through the classes the nodes use
    if numba.config.DISABLE_JIT:
        pytest.skip('as plain Python the two paths mix numpy and Python scalars, whose complex '
                    'division differs in the last bit (the ADC then amplifies it)')
    sc = _short(duration_s=0.8, sensors=CurrentSensorConfig(noise_std_a=0.02))
    seen = []
    compiled = [simulate(sc, 'rdkf', fb, seed=5, progress=lambda k, n: seen.append(k))
                for fb in ('sensorless', 'sensored')]
    assert seen == [0, 6000, 9600, 0, 6000, 9600]
    from imdrive_sensorless.core.estimation.estimator import SensorlessEstimator
    monkeypatch.setattr(SensorlessEstimator, 'kernel_arrays', None)
    for fb, a in zip(('sensorless', 'sensored'), compiled):
        b = simulate(sc, 'rdkf', fb, seed=5)
        for field in ('w_mech', 'w_est', 'i_q_ref', 'psi_est', 'i_meas', 'u_cmd', 'T_L',
                      'encoder_angle', 'limited'):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (fb, field)


def test_anti_windup_prevents_overshoot_after_saturated_acceleration():
    # an 80 rad/s step with the current limited to 5 A: ~80 ms at the limit, well inside the
    # voltage range (the current loops have no anti-windup, as in the paper)
    step = SpeedProfile(((0, 0), (0.5, 0), (0.5, 80), (1.6, 80)))
    limits = {'i_max_a': 5.0}
    with_aw = simulate(_short(speed_reference=step, duration_s=1.6,
                              controller_overrides=limits), 'dkf', 'sensored')
    without = simulate(_short(speed_reference=step, duration_s=1.6,
                              controller_overrides={**limits, 'anti_windup': False}),
                       'dkf', 'sensored')
    assert with_aw.limited.mean() > 0.05                     # the acceleration saturates
    over_aw = np.max(with_aw.w_mech) - 80.0
    over_no = np.max(without.w_mech) - 80.0
    assert over_aw < 5.0, over_aw
    assert over_no > 3 * max(over_aw, 1.0), (over_aw, over_no)
    assert settling_time(with_aw.t_s, with_aw.w_mech, with_aw.w_ref, 0.5) < \
        settling_time(without.t_s, without.w_mech, without.w_ref, 0.5)


def test_current_limit_is_respected():
    sc = _short(speed_reference=SpeedProfile(((0, 0), (0.5, 0), (0.5, 150), (1.2, 150))),
                controller_overrides={'i_max_a': 6.0})
    r = simulate(sc, 'dkf', 'sensored')
    i_ref = np.hypot(r.i_d_ref, r.i_q_ref)
    assert np.max(i_ref) <= 6.0 + 1e-9
    assert np.max(np.abs(r.i_true[r.t_s > 0.1])) < 6.0 * 1.15     # PI transients only
    assert r.limited.any()


def test_the_estimator_is_fed_the_command_through_the_dead_time_compensation():
    # at 3 rad/s under 4 N m a 2 us dead time at 12 kHz on 325 V (7.8 V) and a 1.5 V device
    # drop are most of the stator voltage: the estimator must be told what was applied
    import dataclasses
    from imdrive_sensorless.core.drive.inverter import InverterConfig
    from imdrive_sensorless.core.sim.metrics import stable
    base = load_scenario('paper-low-speed-load')
    real = InverterConfig(dead_time_s=2e-6, device_drop_v=1.5)
    cases = [dataclasses.replace(base, inverter=real),                      # compensated
             dataclasses.replace(base, inverter=real, compensation=InverterConfig()),
             dataclasses.replace(base, inverter=real, estimator_voltage='applied')]
    comp, raw, applied = simulate_batch([Run(sc, 'rdkf', 'sensorless', 0) for sc in cases])
    late = comp.t_s > 1.0
    assert np.all(raw.u_est == raw.u_cmd) and np.all(applied.u_est == applied.u_applied)
    error = real.error_voltage                                   # 9.3 V a phase
    assert np.mean(np.abs(raw.u_est - raw.u_applied)[late]) > error
    assert np.mean(np.abs(comp.u_est - comp.u_applied)[late]) < 0.05 * error
    assert stable(comp) and stable(applied) and not stable(raw)
    with pytest.raises(ValueError, match='estimator.voltage must be one of'):
        dataclasses.replace(base, estimator_voltage='sensed')


def test_a_scenario_names_its_voltage_input_and_compensation():
    data = {'name': 'v', 'duration_s': 1.0, 'speed_reference': [[0.0, 0.0]],
            'estimator': {'voltage': 'applied',
                          'compensation': {'dead_time_s': 2e-6, 'device_drop_v': 1.5}}}
    sc = Scenario.from_mapping(data)
    assert sc.estimator_voltage == 'applied' and sc.voltage_compensation().dead_time_s == 2e-6
    assert Scenario.from_mapping({**data, 'estimator': {}}).voltage_compensation() == sc.inverter
    data['estimator']['compensation'] = {'deadtime': 1e-6}
    with pytest.raises(ValueError, match=r'estimator.compensation: unknown key.*deadtime'):
        Scenario.from_mapping(data)


def _high_speed_bias(overrides, noise_std_a):
    """Mean estimated - true speed and flux-magnitude error at 150 rad/s under 5 N m."""
    sc = load_scenario('corner-high-speed-load')
    sc = dataclasses.replace(sc, sensors=CurrentSensorConfig(noise_std_a=noise_std_a, adc_bits=0))
    r = simulate(sc, 'rdkf', 'sensorless', seed=0,
                 estimator_overrides={**sc.estimator_overrides, **overrides})
    m = (r.t_s >= 3.5) & (r.t_s < 6.0)
    flux = np.abs(r.psi_est[m]).mean() / np.abs(r.psi_r[m]).mean() - 1.0
    return float((r.w_est - r.w_mech)[m].mean()), float(flux)


def test_eulers_model_error_biases_flux_and_speed_at_speed_and_the_second_order_one_does_not():
    """
    The nominal plant, no noise: Euler's local error makes a steady-state error (descriptor).

    At 150 rad/s (300 el. rad/s, w T_s = 0.025) Euler's flux comes out about 1.5 % high and
    the speed 0.1 rad/s high; the second-order model leaves neither.
    """
    w_euler, flux_euler = _high_speed_bias({}, 0.0)
    w_second, flux_second = _high_speed_bias({'discretisation': 'second-order'}, 0.0)
    assert flux_euler > 0.01 and w_euler > 0.08
    assert abs(flux_second) < 1e-3 and abs(w_second) < 0.03


def test_the_tls_scale_sets_the_noise_bias_of_the_speed_law():
    """
    With sensor noise the TLS at 300 el. rad/s over-corrects: the speed comes out high.

    On the second-order model (no discretisation bias) the bias is the speed law's own; at a
    scale of 3000 the TLS is nearly the normalised LS on the filter's smooth flux.
    """
    w_300, _ = _high_speed_bias({'discretisation': 'second-order'}, 0.02)
    w_3000, _ = _high_speed_bias({'discretisation': 'second-order',
                                  'tls_scale_rad_s': 3000.0}, 0.02)
    assert w_300 > 0.1
    assert abs(w_3000) < 0.05


def test_on_a_sagging_bus_the_current_loops_need_their_anti_windup():
    # dc-link-load: 150 rad/s under 5 N m sags the bus to ~308 V and puts the cascade on its
    # limit; the paper's cascade (no current-loop anti-windup) winds its current integrators up
    # there and holds the machine near 150 rad/s while the reference ramps down from 6 s
    sc = load_scenario('dc-link-load')
    sc = dataclasses.replace(sc, duration_s=7.0, windows={})
    with_aw = simulate(sc, 'rdkf', 'sensorless')
    off = dict(sc.controller_overrides, current_anti_windup=False)
    without = simulate(dataclasses.replace(sc, controller_overrides=off), 'rdkf', 'sensorless')
    w = (with_aw.t_s > 6.5) & (with_aw.t_s < 7.0)
    assert np.max(np.abs(with_aw.w_mech[w] - with_aw.w_ref[w])) < 2.0
    assert np.min(without.w_mech[w] - without.w_ref[w]) > 30.0
    assert not with_aw.tripped.any()
    # the bus: sagging under the load, with the bridge's ripple, measured
    hs = (with_aw.t_s > 3.5) & (with_aw.t_s < 5.5)
    assert 300.0 < with_aw.u_dc[hs].min() < with_aw.u_dc[hs].max() < 330.0
    assert np.std(with_aw.u_dc_meas[hs] - with_aw.u_dc[hs]) == pytest.approx(0.5, rel=0.05)
