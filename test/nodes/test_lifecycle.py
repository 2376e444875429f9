"""Managed nodes over real DDS: autostart, pause, the controller stopping, a kind changed live."""

import re

import pytest
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from ros_harness import call, Lifecycle, LOOP_SCENARIO, params_ready, Probe, start, stop

pytestmark = pytest.mark.ros


def _set(probe, client, name, value):
    res = call(probe, client.set_parameters([Parameter(name, value=value)])).results[0]
    return res.successful, res.reason


def _latest(d):
    return max(d) if d else -1


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / 'ros-lifecycle.yaml'           # 40 rad/s from 0.5 s, for 60 s
    path.write_text(LOOP_SCENARIO)
    return path


def _loop(tmp_path, scenario, probe, timeout_s):
    sc = f'scenario:={scenario}'
    est = start('estimator_node', '-p', sc, '-p', 'kind:=dkf', log=tmp_path / 'estimator.log')
    ctl = start('controller_node', '-p', sc, log=tmp_path / 'controller.log')
    assert probe.wait_for_publishers({'estimator/speed': 1}, 30.0)
    plant = start('plant_node', '-p', sc, '-p', 'duration_s:=0.0', '-p',
                  f'command_timeout_s:={timeout_s}', '-p', 'wait_for_subscribers:=3',
                  log=tmp_path / 'plant.log')
    return [est, ctl, plant]


def _plant_says(probe, prefix, after_k, timeout):
    return probe.spin_until(lambda: any(
        d['message'].startswith(prefix) and int(d['sample']) >= after_k
        for d in probe.diag_values('plant')), timeout)


def test_pause_and_controller_deactivate(tmp_path, scenario):
    # the command timeout is longer than the test: an inverter turned off comes from the
    # controller's transition event, not from the watchdog
    probe = Probe('lifecycle_probe', topics=('truth', 'voltage', 'currents'))
    procs = _loop(tmp_path, scenario, probe, 600.0)     # the probe reads the currents: 3
    try:
        plant, controller = Lifecycle(probe, 'plant'), Lifecycle(probe, 'controller')
        assert plant.state() == 'active' and controller.state() == 'active'
        assert probe.spin_until(lambda: _latest(probe.truth) > 7000, 120.0)
        # the plant paused: no sample for 2 s, then it goes on from where it stopped
        assert plant.go('deactivate') and plant.state() == 'inactive'
        k_pause = _latest(probe.truth)
        probe.spin_until(lambda: False, 2.0)
        assert _latest(probe.truth) - k_pause <= 1, (k_pause, _latest(probe.truth))
        assert _plant_says(probe, 'paused (inactive)', k_pause - 1, 5.0)
        assert plant.go('activate')
        assert probe.spin_until(lambda: _latest(probe.truth) > k_pause + 1200, 60.0)
        assert all(abs(probe.voltage[k]) > 0 for k in range(k_pause + 100, k_pause + 1200))
        assert not any(d['inverter_off'] == 'True' for d in probe.diag_values('plant'))
        # the controller deactivated: the plant turns the inverter off at once, and says so
        assert controller.go('deactivate') and controller.state() == 'inactive'
        k_off = _latest(probe.truth)
        assert _plant_says(probe, 'inverter off: the controller left the active state '
                           '(deactivating)', k_off, 10.0)
        assert probe.spin_until(lambda: _latest(probe.voltage) > k_off + 60, 20.0)
        assert all(probe.voltage[k] == 0 for k in range(k_off + 5, k_off + 60))
        # activated again: commands are back, and the drive returns to the reference
        assert controller.go('activate') and controller.state() == 'active'
        assert probe.spin_until(lambda: any(
            d['inverter_off'] == 'False' and int(d['sample']) > k_off + 60
            for d in probe.diag_values('plant')), 60.0)
        k_back = _latest(probe.truth)
        assert probe.spin_until(lambda: _latest(probe.truth) > k_back + 6000, 120.0)
        w = probe.truth[_latest(probe.truth)]
        assert abs(w - 40.0) < 3.0, (w, k_off, k_back)
        assert all(p.poll() is None for p in procs)
    finally:
        codes = stop(*procs)
        probe.close()
    assert codes == [0, 0, 0], codes


def test_estimator_kind_changed_without_a_restart(tmp_path, scenario):
    probe = Probe('kind_probe', topics=('speed', 'truth', 'currents'))
    procs = _loop(tmp_path, scenario, probe, 2.0)
    try:
        est = Lifecycle(probe, 'estimator')
        params = AsyncParameterClient(probe.node, 'estimator')
        params_ready(probe, params)
        assert probe.spin_until(lambda: _latest(probe.speed) > 12000, 180.0)
        settled = _latest(probe.truth)
        # re-activations: each joins the running loop with a flying start, during which the
        # controller holds its command (ten of them took the machine from 70 to 106.6 rad/s)
        for _ in range(5):
            assert est.go('deactivate')
            probe.spin_until(lambda: False, 0.3)
            assert est.go('activate')
            k0 = _latest(probe.speed)
            assert probe.spin_until(lambda: _latest(probe.speed) > k0 + 2400, 120.0)
        cycled = _latest(probe.truth)
        ok, reason = _set(probe, params, 'kind', 'ekf')
        assert not ok and 'unconfigured' in reason, reason          # refused while configured
        assert est.go('deactivate') and est.go('cleanup')
        assert est.state() == 'unconfigured'
        names = call(probe, params.list_parameters()).result.names
        assert 'kind' in names and 'q_flux' not in names            # live ones come at configure
        ok, reason = _set(probe, params, 'kind', 'ukf')
        assert not ok and 'ukf' in reason, reason                   # checked on set
        assert _set(probe, params, 'kind', 'ekf-tuned') == (True, '')       # a shipped preset
        assert est.go('configure') and est.go('activate') and est.state() == 'active'
        assert probe.spin_until(lambda: any(d['kind'] == 'ekf'
                                            for d in probe.diag_values('estimator')), 10.0)
        k0 = _latest(probe.speed)
        assert probe.spin_until(lambda: _latest(probe.speed) > k0 + 12000, 300.0)
        k = max(set(probe.speed) & set(probe.truth))
        assert abs(probe.speed[k] - probe.truth[k]) < 2.0, (probe.speed[k], probe.truth[k])
        assert abs(probe.truth[k] - 40.0) < 3.0
        assert all(p.poll() is None for p in procs)
    finally:
        stop(*procs)
        probe.close()
    # through the five re-activations the machine stayed within 10 % + 5 rad/s of its 40 rad/s
    # (the kind change is left out: a configure that outlasts the plant's 2 s watchdog, as one
    # compiling kernels on a loaded machine does, leaves the machine to its 0 V steps)
    after = [w for k, w in probe.truth.items() if settled <= k <= cycled]
    assert max(abs(w - 40.0) for w in after) <= 9.0, (min(after), max(after))
    # and every search picked the machine's speed within half a spacing (7.5 rad/s)
    log = (tmp_path / 'estimator.log').read_text()
    assert 'estimator configured: ekf + tls (preset ekf-tuned)' in log
    picks = re.findall(r'flying start done at sample (\d+): (-?[0-9.]+) rad/s', log)
    assert len(picks) == 6, picks
    for k, w in picks:
        near = min(probe.truth, key=lambda j: abs(j - int(k)))
        assert abs(float(w) - probe.truth[near]) <= 7.5, (k, w, probe.truth[near])


def test_autostart_false_waits_unconfigured(tmp_path):
    probe = Probe('autostart_probe', topics=())
    proc = start('estimator_node', '-p', 'autostart:=false', '-p', 'q_flux:=0.03',
                 log=tmp_path / 'estimator.log')
    try:
        est = Lifecycle(probe, 'estimator')
        params = AsyncParameterClient(probe.node, 'estimator')
        params_ready(probe, params)
        assert est.state() == 'unconfigured'
        assert not probe.node.count_publishers('estimator/speed')
        assert not est.go('activate')                              # not from unconfigured
        ok, reason = _set(probe, params, 'scenario', 'no-such-scenario')
        assert not ok and 'no-such-scenario' in reason, reason
        assert est.go('configure') and est.state() == 'inactive'
        got = call(probe, params.get_parameters(['q_flux'])).values
        assert got[0].double_value == pytest.approx(0.03)           # the -p override applies
        assert probe.spin_until(lambda: probe.node.count_publishers('estimator/speed') == 1,
                                10.0)
        assert est.go('activate') and est.state() == 'active'
        assert est.go('shutdown')
        assert proc.wait(timeout=20) == 0                           # finalized: the process ends
    finally:
        stop(proc)
        probe.close()
