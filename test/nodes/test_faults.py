"""Fault cases over real DDS: a controller killed and restarted, NaN samples, estimator restart."""

import math
import signal

from geometry_msgs.msg import Vector3Stamped
from imdrive_sensorless.core.drive.openloop import vf_run, VfProfile
from imdrive_sensorless.core.drive.plant import PlantConfig
from imdrive_sensorless.core.drive.sensors import CurrentSensorConfig
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
from imdrive_sensorless.core.estimation.factory import make_estimator
from imdrive_sensorless.nodes.messaging import LOOP_QOS, stamp_of, vector3
import numpy as np
import pytest

from ros_harness import Probe, start, stop, T_S

pytestmark = pytest.mark.ros


# The restarts happen at 40 rad/s and the machine coasts while the inverter is off; the DKF is
# used because the RDKF does not recover from the low speeds a long coast can reach (README).
FAULT_SCENARIO = """
name: ros-faults
description: 40 rad/s from 0.5 s, no load, for the fault tests
duration_s: 0.7
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 40.0], [0.7, 40.0]]
estimator:
  overrides: {q_flux: 2.0e-2}
"""


@pytest.fixture
def fault_scenario(tmp_path):
    path = tmp_path / 'ros-faults.yaml'
    path.write_text(FAULT_SCENARIO)
    return path


def _loop(tmp_path, scenario, probe):
    sc = f'scenario:={scenario}'
    est = start('estimator_node', '-p', sc, '-p', 'kind:=dkf', log=tmp_path / 'estimator.log')
    ctl = start('controller_node', '-p', sc, log=tmp_path / 'controller.log')
    assert probe.wait_for_publishers({'estimator/speed': 1}, 30.0)
    plant = start('plant_node', '-p', sc, '-p', 'duration_s:=0.0', '-p',
                  'command_timeout_s:=2.0', '-p', 'wait_for_subscribers:=3',
                  log=tmp_path / 'plant.log')
    return est, ctl, plant


def _latest(d):
    return max(d) if d else -1


def test_controller_killed_and_restarted(tmp_path, fault_scenario):
    probe = Probe('fault_probe', topics=('speed', 'truth', 'voltage', 'currents'))
    est, ctl, plant = _loop(tmp_path, fault_scenario, probe)
    procs = [est, ctl, plant]
    try:
        assert probe.spin_until(lambda: _latest(probe.truth) > 7000, 120.0)
        ctl.send_signal(signal.SIGKILL)
        ctl.wait(timeout=10)
        k_kill = _latest(probe.truth)
        assert probe.spin_until(lambda: any(
            d['message'].startswith('inverter off') for d in probe.diag_values('plant')), 20.0)
        assert probe.spin_until(lambda: _latest(probe.voltage) > k_kill + 200, 20.0)
        off = [probe.voltage[k] for k in range(k_kill + 50, k_kill + 200)]
        assert all(u == 0 for u in off)                         # inverter off: zero voltage
        assert plant.poll() is None and est.poll() is None
        ctl = start('controller_node', '-p', f'scenario:={fault_scenario}',
                    log=tmp_path / 'controller2.log')
        procs[1] = ctl
        # resumed once the plant reports the inverter on again (DDS discovery of the new
        # process takes a few seconds); recovery is measured from there
        assert probe.spin_until(lambda: any(
            d['inverter_off'] == 'False' and int(d['sample']) > k_kill + 200
            for d in probe.diag_values('plant')), 120.0)
        k_back = _latest(probe.truth)
        assert probe.spin_until(lambda: _latest(probe.truth) > k_back + 18000, 240.0)
        recent = [probe.voltage[k] for k in range(k_back + 17000, k_back + 17100)
                  if k in probe.voltage]
        assert recent and all(abs(u) > 0 for u in recent)      # driven again
        w = probe.truth[_latest(probe.truth)]
        trace = [(k, round(probe.truth.get(k, math.nan), 2),
                  round(probe.speed.get(k, math.nan), 2))
                 for k in range(k_back - 600, k_back + 18000, 600)]   # (k, true, estimated)
        diags = {n: probe.diag_values(n)[-1:] for n in ('plant', 'controller', 'estimator')}
        assert abs(w - 40.0) < 3.0, (w, k_kill, k_back, trace, diags)  # back at the reference
        assert any(d['message'] == 'running' for d in probe.diag_values('plant')[-3:])
    finally:
        stop(*procs)
        probe.close()


def test_estimator_restarted_mid_run_reconverges(tmp_path, fault_scenario):
    probe = Probe('restart_probe', topics=('speed', 'truth', 'currents'))
    est, ctl, plant = _loop(tmp_path, fault_scenario, probe)
    procs = [est, ctl, plant]
    try:
        assert probe.spin_until(lambda: _latest(probe.truth) > 8000, 120.0)
        est.send_signal(signal.SIGKILL)
        est.wait(timeout=10)
        est = start('estimator_node', '-p', f'scenario:={fault_scenario}', '-p', 'kind:=dkf',
                    log=tmp_path / 'estimator2.log')
        procs[0] = est
        assert probe.spin_until(lambda: _latest(probe.speed) > 8000, 120.0)
        k0 = min(k for k in probe.speed if k > 8000)
        assert probe.spin_until(lambda: _latest(probe.speed) > k0 + 24000, 300.0)
        k = max(set(probe.speed) & set(probe.truth))
        assert abs(probe.speed[k] - probe.truth[k]) < 2.0, (probe.speed[k], probe.truth[k])
        assert abs(probe.truth[k] - 40.0) < 3.0
    finally:
        stop(*procs)
        probe.close()


def test_nan_current_is_rejected(tmp_path):
    run = vf_run(PlantConfig(sensors=CurrentSensorConfig(noise_std_a=0.02)),
                 VfProfile(duration_s=0.7), np.random.default_rng(0))
    probe = Probe('nan_probe', topics=('speed', 'flux'))
    pub_i = probe.node.create_publisher(Vector3Stamped, 'plant/phase_currents', LOOP_QOS)
    pub_u = probe.node.create_publisher(Vector3Stamped, 'plant/applied_voltage', LOOP_QOS)
    proc = start('estimator_node', '-p', 'kind:=rdkf', log=tmp_path / 'estimator.log')
    n = 7000
    try:
        assert probe.spin_until(lambda: pub_i.get_subscription_count() >= 1
                                and probe.node.count_publishers('estimator/speed') >= 1, 30.0)
        probe.spin_until(lambda: False, 0.5)
        u_prev = 0j
        for k in range(n):
            st = stamp_of(k, T_S)
            i_ab = run.i_s_ab_meas[k - 1] if k else 0j
            i_a = i_ab.real
            i_b = -0.5 * i_ab.real + math.sqrt(3) / 2 * i_ab.imag
            if k == 6000:
                i_a = float('nan')
            pub_i.publish(vector3(st, 'stator_abc', i_a, i_b, -i_a - i_b))
            pub_u.publish(vector3(st, 'stator_ab', u_prev.real, u_prev.imag, 0.0))
            u_prev = run.u_s_ab[k]
            if k % 500 == 0:
                probe.ex.spin_once(timeout_sec=0.0)
        # the probe may miss the first outputs while DDS matches it: wait for the last one
        assert probe.spin_until(lambda: n - 1 in probe.speed and n - 1 in probe.flux, 60.0)
        assert len(probe.speed) > 0.5 * n
        assert probe.spin_until(lambda: any(int(d.get('rejected_samples', 0)) >= 1
                                            for d in probe.diag_values('estimator')), 5.0)
        ks = np.array(sorted(set(probe.speed) & set(probe.flux) & set(range(1, n))))
        w = np.array([probe.speed[k] for k in ks])
        psi = np.array([probe.flux[k] for k in ks])
        assert np.all(np.isfinite(w)) and np.all(np.isfinite(psi)) and proc.poll() is None
        assert (ks > 6000).any()                               # outputs after the NaN
        # the node is a thin adapter: the core estimator on the same samples, NaN included,
        # initialised like the node on the first sample it received (k0)
        k0 = min(probe.speed)
        i = run.i_s_ab_meas[:n - 1].copy()
        i[5999] = complex(float('nan'), i[5999].imag)
        core = make_estimator(EstimatorConfig()).run(run.u_s_ab[k0:n - 1], i[k0:n - 1],
                                                     i0=i[k0 - 1] if k0 else 0j)
        assert core.rejected_count[-1] == 1
        sel = ks[ks > k0]
        assert np.max(np.abs(np.array([probe.speed[k] for k in sel])
                             - core.w_mech[sel - k0 - 1])) < 1e-9
    finally:
        stop(proc)
        probe.close()


def test_over_current_trip_latches_until_reset(tmp_path):
    """A trip holds the inverter off until ``plant/reset_fault`` (std_srvs/Trigger) clears it."""
    from std_srvs.srv import Trigger
    probe = Probe('trip_probe', topics=('currents', 'voltage'))
    pub = probe.node.create_publisher(Vector3Stamped, 'controller/voltage_command', LOOP_QOS)
    client = probe.node.create_client(Trigger, 'plant/reset_fault')
    plant = start('plant_node', '-p', 'duration_s:=0.0', '-p', 'wait_for_subscribers:=1',
                  '-p', 'command_timeout_s:=30.0', log=tmp_path / 'plant.log')
    answered = set()

    def drive(volts: float, until) -> bool:
        # act as the controller: answer every new sample with a constant voltage vector
        def step():
            for k in sorted(set(probe.currents) - answered):
                pub.publish(vector3(stamp_of(k, T_S), 'stator_ab', volts, 0.0, 0.0))
                answered.add(k)
            return until()
        return probe.spin_until(step, 60.0)

    def tripped():
        d = probe.diag_values('plant')
        return d[-1]['tripped'] if d else None

    def call():
        fut = client.call_async(Trigger.Request())
        assert probe.spin_until(fut.done, 10.0)
        return fut.result()

    try:
        assert probe.spin_until(lambda: client.service_is_ready(), 30.0)
        # 150 V on a machine at rest: the current passes the 20 A trip level within ms
        assert drive(150.0, lambda: tripped() == 'True')
        k_trip = max(probe.currents)
        assert drive(0.0, lambda: max(probe.currents) > k_trip + 300)
        assert tripped() == 'True' and plant.poll() is None          # latched
        r = call()
        assert r.success and 'cleared' in r.message, r.message
        assert drive(0.0, lambda: tripped() == 'False')
        r = call()
        assert not r.success and 'no fault latched' in r.message
        assert plant.poll() is None
    finally:
        stop(plant)
        probe.close()
