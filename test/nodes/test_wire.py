"""The nodes' serialized loop path (rclpy fallback, reader flags) and the DDS domain check."""

import math
import struct
import time

from geometry_msgs.msg import Vector3Stamped
from imdrive_sensorless.nodes.messaging import (codec_of, LOOP_QOS, SamplePublisher,
                                                subscribe_values)
from imdrive_sensorless.wire import topics as T
import pytest
import rclpy
from rclpy.serialization import deserialize_message


@pytest.fixture
def node():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    n = rclpy.create_node('wire_test', context=ctx)
    yield n
    n.destroy_node()
    rclpy.shutdown(context=ctx)


def _big_endian_vector3(sec: int, nanosec: int, frame: str, xyz) -> bytes:
    f = frame.encode() + b'\x00'
    body = struct.pack('>iII', sec, nanosec, len(f)) + f
    body += b'\x00' * (-len(body) % 8)
    return b'\x00\x00\x00\x00' + body + struct.pack('>3d', *xyz)


def test_a_message_in_another_encoding_goes_through_rclpy(node):
    got = []
    sub = subscribe_values(node, T.PHASE_CURRENTS, lambda *v: got.append(v))
    data = _big_endian_vector3(2, 500, 'stator_abc', (1.0, -2.0, math.pi))
    assert deserialize_message(data, Vector3Stamped).vector.z == math.pi   # valid CDR (BE)
    sub.callback(data)
    assert got == [(2_000_000_500, 1.0, -2.0, math.pi)]
    sub.callback(codec_of(T.PHASE_CURRENTS).encode(7, 4.0, 5.0, 6.0))     # the fast path
    assert got[-1] == (7, 4.0, 5.0, 6.0)


def test_an_undecodable_message_is_logged_and_dropped(node):
    got = []
    sub = subscribe_values(node, T.VOLTAGE_COMMAND, lambda *v: got.append(v))
    sub.callback(b'\x00\x00\x00\x00\x01')           # neither decoder takes it: no exception
    assert got == []


def test_read_flag_follows_the_matched_subscriptions(node):
    pub = SamplePublisher(node, T.TRUTH_ROTOR_FLUX)
    pub.refresh()
    assert pub.read is False
    node.create_subscription(Vector3Stamped, 'plant/truth/rotor_flux', lambda m: None,
                             LOOP_QOS)
    end = time.monotonic() + 10.0
    while not pub.read and time.monotonic() < end:
        time.sleep(0.05)
        pub.refresh()
    assert pub.read is True


def test_a_domain_with_a_localhost_participant_is_not_free(node):
    # the fixture's participant runs with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (no multicast
    # port): its unicast discovery port must mark the domain taken
    import os
    from imdrive_sensorless.nodes.domain import domain_is_free, free_domain_id
    assert os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST'
    mine = node.context.get_domain_id()
    assert not domain_is_free(mine)
    assert free_domain_id() != mine
