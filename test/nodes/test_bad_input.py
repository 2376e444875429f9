"""
The live loop over real DDS through a hostile participant's input: stamps, NaNs, bursts, faults.

Each test runs the three installed executables on the default RDKF at 40 rad/s (the three
cases that only inject into a running loop share one), injects from a probe what a broken or
hostile participant would send, and checks that the loop went on (the plant never timed out),
that each rejection was logged once with its reason, and that every node stops cleanly (exit
0, nothing fatal in its log).
"""

import math
import os
import re

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Vector3Stamped
from imdrive_sensorless.nodes.messaging import LOOP_QOS, stamp_of, vector3
import pytest
from ros_harness import LOOP_SCENARIO, Probe, start, stop, T_S
from std_msgs.msg import Float64

pytestmark = pytest.mark.ros

TRIP_SCENARIO = """
name: ros-trip
description: 40 rad/s; a 20 N m load from 0.8 s to 1.0 s trips a 13 A inverter
duration_s: 60.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 40.0], [60.0, 40.0]]
load: {steps: [[0.8, 20.0], [1.0, 0.0]], mode: brake}
plant:
  inverter: {trip_current_a: 13.0}      # pre-fluxing peaks at 11.4 A, the load asks 15 A
controller: {i_max_a: 15.0}
estimator:
  overrides: {q_flux: 2.0e-2}
"""


def _loop(tmp_path, text):
    path = tmp_path / 'scenario.yaml'
    path.write_text(text)
    probe = Probe('bad_input_probe', topics=('speed', 'truth', 'currents'))
    sc = f'scenario:={path}'
    est = start('estimator_node', '-p', sc, log=tmp_path / 'estimator.log')
    ctl = start('controller_node', '-p', sc, log=tmp_path / 'controller.log')
    assert probe.wait_for_publishers({'estimator/speed': 1}, 30.0)
    plant = start('plant_node', '-p', sc, '-p', 'command_timeout_s:=1.0', '-p',
                  'wait_for_subscribers:=3', log=tmp_path / 'plant.log')
    return probe, [est, ctl, plant]


def _latest(d):
    return max(d) if d else -1


def _last_diag(probe, name):
    d = probe.diag_values(name)
    return d[-1] if d else {}


def _stop_clean(tmp_path, procs):
    codes = stop(*procs)
    assert codes == [0, 0, 0], codes
    for name in ('estimator', 'controller', 'plant'):
        text = (tmp_path / f'{name}.log').read_text()
        assert 'FATAL' not in text and 'Traceback' not in text, (name, text[-2000:])


def _log(tmp_path, name):
    return (tmp_path / f'{name}.log').read_text()


def _tracks(probe, w=40.0):
    k = max(set(probe.speed) & set(probe.truth))
    return abs(probe.truth[k] - w) < 3.0 and abs(probe.speed[k] - probe.truth[k]) < 3.0


def _went_on_without_a_timeout(probe, k: int) -> None:
    """Check that the loop ran 1 s past sample ``k``, no command timeout, at 40 rad/s."""
    assert probe.spin_until(lambda: _latest(probe.truth) > k + 12000, 180.0)
    assert probe.spin_until(lambda: int(_last_diag(probe, 'plant').get('sample', 0))
                            > k + 12000, 10.0)
    assert _last_diag(probe, 'plant')['timeouts'] == '0'
    assert _tracks(probe)


@pytest.fixture(scope='module')
def running_loop(tmp_path_factory, new_domain):
    """
    Return ``(log directory, probe)`` of one loop at 40 rad/s, past sample 9000.

    The three cases that inject into a running loop and check that it went on share it, one
    after the other (one xdist group): each case's rejections are logged with their own
    samples and reasons, and the loop's exit codes and logs are checked once, at the end.
    """
    tmp = tmp_path_factory.mktemp('bad_input_loop')
    saved = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = str(new_domain(exclude=int(saved or 0)))
    try:
        probe, procs = _loop(tmp, LOOP_SCENARIO)
        try:
            assert probe.spin_until(lambda: _latest(probe.truth) > 9000, 120.0)
            yield tmp, probe
        finally:
            _stop_clean(tmp, procs)
            probe.close()
    finally:
        if saved is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = saved


@pytest.mark.xdist_group('bad_input_loop')
def test_future_stamp_and_bad_references_do_not_lose_the_loop(running_loop):
    tmp_path, probe = running_loop
    cur = probe.node.create_publisher(Vector3Stamped, 'plant/phase_currents', LOOP_QOS)
    ref = probe.node.create_publisher(Float64, 'controller/speed_reference', 10)
    try:
        assert probe.spin_until(lambda: cur.get_subscription_count() >= 3, 10.0)
        # case 1: one sample stamped 2e9 s ahead
        msg = vector3(Time(sec=2_000_000_000, nanosec=0), 'stator_abc', 1.0, -0.5, -0.5)
        cur.publish(msg)
        # case 2: NaN, inf and out-of-range references; case 8: a burst of 100 000 valid ones
        for bad in (math.nan, math.inf, 1e9):     # (the reader keeps the newest only)
            ref.publish(Float64(data=bad))
            probe.spin_until(lambda: False, 0.5)
        _went_on_without_a_timeout(probe, _latest(probe.truth))
        ctl, est = _log(tmp_path, 'controller'), _log(tmp_path, 'estimator')
        assert re.search(r'rejected i at sample 24000000000000 \(future\)', ctl)
        assert re.search(r'rejected i at sample 24000000000000 \(future\)', est)
        assert ctl.count('rejected speed reference nan') == 1        # once per episode
        assert 'not finite rejections stopped: 2 in the episode' in ctl    # nan, inf
        assert 'rejected speed reference 1000000000.0' in ctl and 'outside +-500' in ctl
        stamps = [arr.header.stamp.sec * 10**9 + arr.header.stamp.nanosec
                  for arr in probe.diagnostics for st in arr.status if st.name == 'controller']
        assert stamps and stamps[-1] > 0             # the controller's diagnostics: its sample
    finally:
        # the probe heard its own forged sample on plant/phase_currents: it is not the loop's
        probe.currents.pop(24_000_000_000_000, None)
        probe.node.destroy_publisher(cur)
        probe.node.destroy_publisher(ref)


@pytest.mark.xdist_group('bad_input_loop')
def test_a_burst_of_references_does_not_starve_the_loop(running_loop):
    tmp_path, probe = running_loop
    ref = probe.node.create_publisher(Float64, 'controller/speed_reference', 10)
    try:
        for _ in range(100_000):
            ref.publish(Float64(data=40.0))
        _went_on_without_a_timeout(probe, _latest(probe.truth))
    finally:
        probe.node.destroy_publisher(ref)


@pytest.mark.xdist_group('bad_input_loop')
def test_nan_commands_and_nan_samples_ride_through(running_loop):
    tmp_path, probe = running_loop
    cmd = probe.node.create_publisher(Vector3Stamped, 'controller/voltage_command', LOOP_QOS)
    cur = probe.node.create_publisher(Vector3Stamped, 'plant/phase_currents', LOOP_QOS)
    vol = probe.node.create_publisher(Vector3Stamped, 'plant/applied_voltage', LOOP_QOS)
    nan = math.nan
    try:
        assert probe.spin_until(lambda: cmd.get_subscription_count() >= 1
                                and vol.get_subscription_count() >= 2, 10.0)
        # case 3: 2000 NaN commands, stamped with the samples the plant is at or reaches next
        k0 = _latest(probe.currents)
        for j in range(2000):
            cmd.publish(vector3(stamp_of(k0 + j // 4, T_S), 'stator_ab', nan, nan, 0.0))
        # case 4: 200 NaN current + voltage pairs stamped ahead of the loop, so they come first
        # (the probe first takes in what arrived while it published, so its view is fresh)
        probe.spin_until(lambda: False, 0.5)
        k1 = _latest(probe.currents) + 50
        for k in range(k1, k1 + 200):
            st = stamp_of(k, T_S)
            cur.publish(vector3(st, 'stator_abc', nan, nan, nan))
            vol.publish(vector3(st, 'stator_ab', nan, nan, 0.0))
        _went_on_without_a_timeout(probe, k1)
        plant, ctl = _log(tmp_path, 'plant'), _log(tmp_path, 'controller')
        assert 'rejected command at sample' in plant and '(nonfinite)' in plant
        assert 'nonfinite' in _last_diag(probe, 'plant')['rejected_commands']
        # the NaN pairs waited for their samples and were taken as non-finite, came more than
        # the gate's 24 samples ahead and were rejected as future, or (on a loaded machine the
        # loop can overtake the probe's view) arrived late and were rejected as past. Which one
        # is a race over DDS; the gate's own cases are in test/core/test_loop.py. Each way the
        # controller logs one of these samples with its reason.
        logged = [int(k) for k in re.findall(
            r'rejected \S+ at sample (\d+) \((?:nonfinite|future|past)\)', ctl)]
        assert any(k1 <= k < k1 + 200 for k in logged), (k1, ctl[-2000:])
        assert all(math.isfinite(w) for w in probe.speed.values())
    finally:
        for pub in (cmd, cur, vol):
            probe.node.destroy_publisher(pub)


@pytest.mark.xdist_group('bad_input_loop')
def test_forged_past_currents_do_not_move_the_time_line(running_loop):
    # another participant sends 300 currents stamped 5000 samples back, as one burst: they
    # re-anchored the estimator and the controller, and the plant turned the inverter off
    # for 0.35 s before the loop came back
    tmp_path, probe = running_loop
    cur = probe.node.create_publisher(Vector3Stamped, 'plant/phase_currents', LOOP_QOS)
    try:
        assert probe.spin_until(lambda: cur.get_subscription_count() >= 3, 10.0)
        k0 = _latest(probe.currents) - 5000
        for k in range(k0, k0 + 300):
            cur.publish(vector3(stamp_of(k, T_S), 'stator_abc', 1.0, -0.5, -0.5))
        _went_on_without_a_timeout(probe, _latest(probe.truth))
        for name in ('estimator', 'controller'):
            log = _log(tmp_path, name)
            assert 're-anchored' not in log, log[-2000:]
            assert f'rejected i at sample {k0} (past)' in log, log[-2000:]
        assert 'inverter off' not in _log(tmp_path, 'plant')
    finally:
        for k in range(k0, k0 + 300):          # the probe heard its own forged samples
            probe.currents.pop(k, None)
        probe.node.destroy_publisher(cur)


def test_reset_fault_restarts_the_sensorless_drive(tmp_path):
    from std_srvs.srv import Trigger
    probe, procs = _loop(tmp_path, TRIP_SCENARIO)
    client = probe.node.create_client(Trigger, 'plant/reset_fault')
    try:
        assert probe.spin_until(lambda: _last_diag(probe, 'plant').get('tripped') == 'True',
                                180.0)
        # the load is gone at 1.0 s and the machine has coasted: reset there
        assert probe.spin_until(lambda: _latest(probe.truth) > int(1.3 / T_S), 120.0)
        fut = client.call_async(Trigger.Request())
        assert probe.spin_until(fut.done, 10.0) and fut.result().success
        k_reset = _latest(probe.truth)
        assert probe.spin_until(lambda: _latest(probe.truth) > k_reset + 24000, 240.0)
        assert _last_diag(probe, 'plant')['tripped'] == 'False'
        assert _tracks(probe)
        assert 'drive reset at sample' in _log(tmp_path, 'estimator')
        assert 'integrators zeroed' in _log(tmp_path, 'controller')
        assert 'over-current trip at sample' in _log(tmp_path, 'plant')
    finally:
        _stop_clean(tmp_path, procs)
        probe.close()


RESTART_SCENARIO = """
name: ros-restart
description: -100 rad/s from 0.5 s under a 3 N m brake, for the restart test
duration_s: 60.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.8, -100.0], [60.0, -100.0]]
load: {steps: [[0.0, 3.0]], mode: brake}
estimator:
  overrides: {q_flux: 2.0e-2}
"""


def test_estimator_killed_under_load_recovers_with_a_flying_start(tmp_path):
    import signal
    probe, procs = _loop(tmp_path, RESTART_SCENARIO)
    try:
        assert probe.spin_until(lambda: _latest(probe.truth) > 14000, 120.0)
        procs[0].send_signal(signal.SIGKILL)
        procs[0].wait(timeout=10)
        k_kill = _latest(probe.truth)
        procs[0] = start('estimator_node', '-p', f'scenario:={tmp_path / "scenario.yaml"}',
                         log=tmp_path / 'estimator.log')
        assert probe.spin_until(lambda: _latest(probe.speed) > k_kill + 100, 120.0)
        k0 = min(k for k in probe.speed if k > k_kill)
        assert probe.spin_until(lambda: _latest(probe.speed) > k0 + 18000, 300.0)
        assert _tracks(probe, -100.0)
        log = _log(tmp_path, 'estimator')
        done = re.search(r'flying start done at sample \d+: (-?[0-9.]+) rad/s \((\w+)\)', log)
        assert done and abs(float(done.group(1))) <= 150.0 and done.group(2) == 'conclusive'
        assert probe.spin_until(lambda: int(_last_diag(probe, 'estimator').get('sample', 0))
                                > k0 + 12000, 10.0)
        d = _last_diag(probe, 'estimator')
        assert d['diverged'] == 'False' and d['message'] == 'running'
    finally:
        _stop_clean(tmp_path, procs)
        probe.close()
