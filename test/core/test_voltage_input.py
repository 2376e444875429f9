"""The estimator's voltage: one compensated command in imdrive-sim, the nodes' rules, a replay."""

import dataclasses

from imdrive_sensorless.bag.replay import EstimatorSpec, load_replay, replay
from imdrive_sensorless.bag.sim_bag import write_sim_bag
from imdrive_sensorless.core.drive.inverter import InverterConfig
from imdrive_sensorless.core.protocol import VoltageInput
from imdrive_sensorless.core.sim.closed_loop import simulate
from imdrive_sensorless.core.sim.fault_sim import run_faults
from imdrive_sensorless.core.sim.scenario import Scenario
import numpy as np
import pytest
import yaml

REAL = InverterConfig(dead_time_s=2e-6, device_drop_v=1.5)


@pytest.fixture(scope='module')
def real_inverter(short_step_yaml):
    """Return the short step on a real inverter, the compensation designed 20 % low."""
    base = Scenario.from_mapping(yaml.safe_load(short_step_yaml), where='short')
    low = dataclasses.replace(REAL, device_drop_v=0.8 * REAL.device_drop_v,
                              dead_time_s=0.8 * REAL.dead_time_s)
    return dataclasses.replace(base, inverter=REAL, compensation=low)


def test_the_nodes_rules_feed_the_estimator_what_imdrive_sim_feeds_it(real_inverter):
    sc = real_inverter
    ref = simulate(sc, 'dkf')
    assert np.any(ref.u_est != ref.u_cmd) and np.any(ref.u_est != ref.u_applied)
    r = run_faults(sc, [], estimator='dkf')
    assert np.array_equal(r.w_est[1:], ref.w_est)           # the same estimates, bit for bit
    sensed = dataclasses.replace(sc, estimator_voltage='applied')
    assert np.array_equal(run_faults(sensed, [], estimator='dkf').w_est[1:],
                          simulate(sensed, 'dkf').w_est)


def test_a_replay_feeds_the_recorded_command_or_the_sensed_voltage(real_inverter, tmp_path):
    sc = real_inverter
    res = simulate(sc, 'dkf')
    bag = write_sim_bag(tmp_path / 'bag', res, sc.plant_config().T_s,
                        sc.controller_config('sensorless').motor.k_t)
    spec = [EstimatorSpec('dkf', 'dkf', {})]
    d = load_replay(bag, cache=False)
    assert np.array_equal(d.u[1:], res.u_cmd)                 # what the inverter took
    run = replay(d, sc.estimator_config, spec, voltage=sc.voltage_input())['dkf']
    assert np.max(np.abs(run.w_mech[1:] - res.w_est)) < 1e-9
    sensed = dataclasses.replace(sc, estimator_voltage='applied')
    ref = simulate(sensed, 'dkf')
    bag2 = write_sim_bag(tmp_path / 'bag2', ref, sc.plant_config().T_s,
                         sc.controller_config('sensorless').motor.k_t)
    d2 = load_replay(bag2, sensed=True, cache=False)
    assert np.array_equal(d2.u[1:], ref.u_applied)
    run2 = replay(d2, sc.estimator_config, spec, voltage=sensed.voltage_input())['dkf']
    assert np.max(np.abs(run2.w_mech[1:] - ref.w_est)) < 1e-9


def test_an_unknown_voltage_input_is_named():
    with pytest.raises(ValueError, match="must be one of \\['command', 'applied'\\], got 'x'"):
        VoltageInput.design('x', REAL)


def test_a_recording_is_compensated_as_the_loop_compensates_it():
    v = VoltageInput.design('command', REAL)
    nan = complex(float('nan'), 0.0)
    u, i_prev = [3.0 + 1.0j, -2.0j, 0j], [1.0 - 0.5j, nan, 0.2j]
    # a NaN current is the last finite one, as EstimatorLoop holds it; zero stays zero
    assert v.estimate_series(u, i_prev).tolist() == [v.estimate(u[0], i_prev[0]),
                                                     v.estimate(u[1], i_prev[0]), 0j]
    assert VoltageInput.design('applied', REAL).estimate_series(u, i_prev).tolist() == u
