"""Parameters through the services ros2 param uses (AsyncParameterClient), params files."""

from pathlib import Path
import time

from imdrive_sensorless.core.param_specs import DEFAULT_ESTIMATOR
import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from ros_harness import call, params_ready, Probe, start, stop

pytestmark = pytest.mark.ros
CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.fixture
def estimator(tmp_path):
    probe = Probe('param_probe', topics=())
    proc = start('estimator_node', log=tmp_path / 'estimator.log')
    client = AsyncParameterClient(probe.node, 'estimator')
    params_ready(probe, client)
    yield probe, client, proc
    stop(proc)
    probe.close()


def test_list_get_describe(estimator):
    probe, client, _ = estimator
    names = call(probe, client.list_parameters()).result.names
    for n in ('kind', 'q_flux', 'tls_mu', 'mutual_inductance_h', 'uncertainty_rotor_resistance'):
        assert n in names
    got = call(probe, client.get_parameters(['q_flux', 'kind'])).values
    assert got[0].double_value == pytest.approx(2e-3)            # the paper's default
    assert got[1].string_value == DEFAULT_ESTIMATOR == 'rdkf+rs'     # the RDKF + its R_s law
    desc = call(probe, client.describe_parameters(['tls_mu', 'kind'])).descriptors
    assert desc[0].floating_point_range[0].to_value == pytest.approx(0.99)
    assert 'step' in desc[0].description
    assert not desc[1].read_only and 'structural' in desc[1].description   # set unconfigured


def _set(probe, client, name, value):
    res = call(probe, client.set_parameters([Parameter(name, value=value)])).results[0]
    return res.successful, res.reason


def test_set_valid_and_invalid(estimator):
    probe, client, proc = estimator
    assert _set(probe, client, 'q_flux', 0.01) == (True, '')
    ok, reason = _set(probe, client, 'tls_mu', 5.0)                 # out of range
    assert not ok and reason
    ok, reason = _set(probe, client, 'q_flux', 'high')              # wrong type
    assert not ok and reason
    ok, reason = _set(probe, client, 'mutual_inductance_h', 1.0)    # L_m > L_s: physics
    assert not ok and 'L_m' in reason
    ok, reason = _set(probe, client, 'kind', 'ekf')                 # structural, configured
    assert not ok and 'unconfigured' in reason and 'cleanup' in reason, reason
    assert proc.poll() is None                                      # still alive
    got = call(probe, client.get_parameters(['q_flux', 'mutual_inductance_h'])).values
    assert got[0].double_value == pytest.approx(0.01)
    assert got[1].double_value == pytest.approx(0.2304, abs=1e-4)
    assert got[1].type == ParameterType.PARAMETER_DOUBLE


def test_params_file_loads_and_bad_file_fails(tmp_path):
    probe = Probe('file_probe', topics=())
    proc = start('estimator_node', '--params-file', str(CONFIG / 'estimator.yaml'),
                 log=tmp_path / 'ok.log')
    try:
        client = AsyncParameterClient(probe.node, 'estimator')
        params_ready(probe, client)
        got = call(probe, client.get_parameters(['q_flux', 'scenario'])).values
        assert got[0].double_value == pytest.approx(0.02)
        assert got[1].string_value == 'paper-step-detuned'
    finally:
        stop(proc)
        probe.close()
    for body, key in (('q_flux: -1.0', 'q_flux'), ('mutual_inductance_h: 1.0', 'L_m'),
                      ('kind: ukf', 'kind'), ('voltage_input: sensed', 'voltage_input')):
        bad = tmp_path / 'bad.yaml'
        bad.write_text(f'estimator:\n  ros__parameters:\n    {body}\n')
        log = tmp_path / 'bad.log'
        p = start('estimator_node', '--params-file', str(bad), log=log)
        assert p.wait(timeout=30) != 0
        assert key in log.read_text(), log.read_text()


def test_live_change_reaches_the_topics(tmp_path):
    # a free-running plant with nobody else: the load offset shows in plant/truth/rotor
    probe = Probe('live_probe', topics=('truth',))
    loads = []
    from sensor_msgs.msg import JointState
    from ros_harness import KEEP_ALL
    probe.node.create_subscription(JointState, 'plant/truth/rotor',
                                   lambda m: loads.append(m.effort[1]), KEEP_ALL)
    proc = start('plant_node', '-p', 'mode:=free_run', '-p', 'wait_for_subscribers:=0',
                 '-p', 'realtime_factor:=0.05', '-p', 'truth_every_n:=12',
                 log=tmp_path / 'plant.log')
    try:
        client = AsyncParameterClient(probe.node, 'plant')
        assert probe.spin_until(lambda: client.services_are_ready() and len(loads) > 5, 30.0)
        params_ready(probe, client)
        assert all(v == 0.0 for v in loads)
        assert _set(probe, client, 'load_torque_offset_n_m', 2.5) == (True, '')
        n = len(loads)
        assert probe.spin_until(lambda: len(loads) > n + 20, 30.0)
        assert loads[-1] == pytest.approx(2.5)
        ok, _ = _set(probe, client, 'load_torque_offset_n_m', 50.0)
        assert not ok and proc.poll() is None
        time.sleep(0.2)
    finally:
        stop(proc)
        probe.close()


def test_identified_parameter_file_loads_into_the_node(tmp_path):
    """An ``imdrive-identify --out`` file, layered over config/estimator.yaml, sets the motor."""
    from imdrive_sensorless.cli.identify import yaml_text
    from imdrive_sensorless.config import load_yaml, package_config_dir
    from imdrive_sensorless.core.sim.closed_loop import simulate
    from imdrive_sensorless.core.estimator_params import motor_values
    from imdrive_sensorless.core.identify import identify, speed_from_angle
    from imdrive_sensorless.core.params import SUBSTITUTE_750W
    from imdrive_sensorless.core.sim.scenario import Scenario
    import numpy as np

    data = load_yaml(package_config_dir() / 'scenarios' / 'identification-hot-rotor.yaml')
    data['duration_s'] = 0.8
    data['windows'] = {}
    sc = Scenario.from_mapping(data, where='short identification')
    res = simulate(sc, 'rdkf', 'sensorless')
    i0, a0, _ = res.sample0[:3]
    T_s = sc.plant_config().T_s
    r = identify(np.concatenate([[0j], res.u_cmd]), np.concatenate([[i0], res.i_meas]),
                 speed_from_angle(np.concatenate([[a0], res.encoder_angle]), T_s), T_s, 2,
                 SUBSTITUTE_750W)
    motor = r.motor(SUBSTITUTE_750W)
    f = tmp_path / 'identified.yaml'
    f.write_text(yaml_text(r, motor, 'test'))
    probe = Probe('id_probe', topics=())
    proc = start('estimator_node', '--params-file', str(CONFIG / 'estimator.yaml'),
                 '--params-file', str(f), log=tmp_path / 'id.log')
    try:
        client = AsyncParameterClient(probe.node, 'estimator')
        params_ready(probe, client)
        want = motor_values(motor)
        got = call(probe, client.get_parameters(list(want))).values
        for (name, v), g in zip(want.items(), got):
            assert g.double_value == pytest.approx(v, rel=1e-12), name
        assert abs(want['rotor_resistance_ohm'] / (1.4 * SUBSTITUTE_750W.R_r) - 1) < 0.02
        q = call(probe, client.get_parameters(['q_flux'])).values[0]
        assert q.double_value == pytest.approx(0.02)               # the first file still holds
    finally:
        stop(proc)
        probe.close()


def test_coupled_motor_change_applies_atomically(estimator):
    """A consistent new motor is refused one parameter at a time but taken atomically."""
    probe, client, proc = estimator
    new = [Parameter('mutual_inductance_h', value=0.30),
           Parameter('stator_inductance_h', value=0.32),
           Parameter('rotor_inductance_h', value=0.32)]
    # one at a time (as ros2 param load does), in file order: L_m = 0.30 > the present L_s
    res = call(probe, client.set_parameters(new)).results
    assert not res[0].successful and 'L_m' in res[0].reason
    res = call(probe, client.set_parameters_atomically(new)).result
    assert res.successful, res.reason
    got = call(probe, client.get_parameters(['mutual_inductance_h', 'stator_inductance_h',
                                             'rotor_inductance_h'])).values
    assert [g.double_value for g in got] == pytest.approx([0.30, 0.32, 0.32])
    assert proc.poll() is None
