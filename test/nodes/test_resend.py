"""
A message of the loop lost on the way, over real DDS: the plant re-sends, the readers answer.

A reliable sample lost in the transport is repaired only at the writer's next heartbeat (up to
3 s with Fast DDS), after the plant's 1 s command timeout. The plant re-sends its present
sample when the command has not come for 0.1 s, and the estimator and controller answer a
re-sent sample with their output again. Here the probe plays the side that "loses" a message.
"""

from collections import Counter

from geometry_msgs.msg import Vector3Stamped
from imdrive_sensorless.nodes._common import LOOP_QOS, sample_of, stamp_of, vector3
import pytest
from sensor_msgs.msg import JointState

from .ros_harness import Probe, start, stop, T_S

pytestmark = pytest.mark.ros


def test_the_plant_resends_a_sample_whose_command_was_lost(tmp_path):
    probe = Probe('resend_controller', topics=('voltage',))
    seen: Counter = Counter()
    cmd = probe.node.create_publisher(Vector3Stamped, 'controller/voltage_command', LOOP_QOS)

    def on_currents(m):
        k = sample_of(m.header.stamp, T_S)
        seen[k] += 1
        if k == 5 and seen[k] == 1:
            return                                   # the command of sample 5 is "lost"
        cmd.publish(vector3(stamp_of(k, T_S), 'stator_ab', 0.0, 0.0, 0.0))

    probe.node.create_subscription(Vector3Stamped, 'plant/phase_currents', on_currents, LOOP_QOS)
    log = tmp_path / 'plant.log'
    plant = start('plant_node', '-p', 'wait_for_subscribers:=1', '-p', 'command_timeout_s:=1.0',
                  log=log)
    try:
        assert probe.spin_until(lambda: max(seen, default=-1) >= 50, 60.0), dict(seen)
    finally:
        codes = stop(plant)
        probe.close()
    text = log.read_text()
    assert codes == [0], text
    assert seen[5] == 2 and all(seen[k] == 1 for k in range(50) if k != 5), dict(seen)
    assert 'no command for sample 5 in 0.1 s: sample re-sent' in text
    assert 'inverter off' not in text


def test_estimator_and_controller_answer_a_resent_sample_again(tmp_path):
    probe = Probe('resend_plant', topics=())
    commands: Counter = Counter()
    estimates: Counter = Counter()
    cur = probe.node.create_publisher(Vector3Stamped, 'plant/phase_currents', LOOP_QOS)
    vol = probe.node.create_publisher(Vector3Stamped, 'plant/applied_voltage', LOOP_QOS)

    def send(k):
        st = stamp_of(k, T_S)
        cur.publish(vector3(st, 'stator_abc', 0.1 * k, -0.05 * k, -0.05 * k))
        vol.publish(vector3(st, 'stator_ab', 1.0, 0.5, 0.0))

    def on_command(m):
        k = sample_of(m.header.stamp, T_S)
        commands[k] += 1
        if k == 5 and commands[k] == 1:
            send(5)                                  # "lost": sample 5 re-sent
        elif k < 30 and (commands[k] == 1 or k == 5):
            send(k + 1)

    probe.node.create_subscription(Vector3Stamped, 'controller/voltage_command', on_command,
                                   LOOP_QOS)
    probe.node.create_subscription(
        JointState, 'estimator/speed',
        lambda m: estimates.update([sample_of(m.header.stamp, T_S)]), LOOP_QOS)
    est = start('estimator_node', log=tmp_path / 'estimator.log')
    ctl = start('controller_node', '-p', 'speed_reference_rad_s:=20.0',
                log=tmp_path / 'controller.log')
    try:
        assert probe.spin_until(lambda: cur.get_subscription_count() >= 2
                                and vol.get_subscription_count() >= 2
                                and probe.node.count_publishers('controller/voltage_command')
                                and probe.node.count_publishers('estimator/speed'), 30.0)
        probe.spin_until(lambda: False, 0.5)
        send(0)
        assert probe.spin_until(lambda: max(commands, default=-1) >= 30, 30.0), dict(commands)
        probe.spin_until(lambda: False, 0.2)
    finally:
        codes = stop(est, ctl)
        probe.close()
    assert codes == [0, 0]
    assert commands[5] == 2 and estimates[5] == 2, (dict(commands), dict(estimates))
    assert all(commands[k] == 1 and estimates[k] == 1 for k in range(31) if k != 5)
    for name in ('estimator', 'controller'):
        assert 'at sample 5 (duplicate)' in (tmp_path / f'{name}.log').read_text(), name
