"""The one-message codecs of the nodes' loop path against rclpy's own serialization."""

import math

from geometry_msgs.msg import Vector3Stamped
from imdrive_sensorless.core.params import CONTROL_PERIOD_S
from imdrive_sensorless.nodes.messaging import stamp_of, vector3
from imdrive_sensorless.wire import codec
from imdrive_sensorless.wire.stamps import join_ns, stamp_ns
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

T = CONTROL_PERIOD_S


def _ns(header) -> int:
    return join_ns(header.stamp.sec, header.stamp.nanosec)


@pytest.mark.parametrize('frame', ['', 'a', 'abc', 'stator_ab', 'stator_abc', 'x' * 8,
                                   'x' * 11, 'x' * 12])
def test_one_vector3_stamped_both_ways_against_rclpy(frame):
    # every frame-id length mod 8 moves the doubles' padding: each is checked
    k = 123457
    t = stamp_ns(k, T)
    values = (1.5, -2.25, math.pi)
    mine = codec.Vector3StampedCodec(frame).encode(t, *values)
    ref = serialize_message(vector3(stamp_of(k, T), frame, *values))
    assert len(mine) == len(ref)
    m = deserialize_message(mine, Vector3Stamped)
    assert m.header.frame_id == frame and _ns(m.header) == t
    assert (m.vector.x, m.vector.y, m.vector.z) == values
    assert codec.vector3_stamped_values(ref) == (t,) + values
    nan = codec.vector3_stamped_values(serialize_message(vector3(stamp_of(k, T), frame,
                                                                 math.nan, 0.0, math.inf)))
    assert math.isnan(nan[1]) and nan[3] == math.inf


@pytest.mark.parametrize('names', [['rotor'], ['rotor', 'load'], ['a', 'bb', 'ccc']])
def test_one_joint_state_both_ways_against_rclpy(names):
    n = len(names)
    p, v, e = [0.5 + j for j in range(n)], [2.0 * j - 1 for j in range(n)], [math.pi] * n
    t = 1_234_567_891
    mine = codec.JointStateCodec('', names).encode(t, p, v, e)
    m = deserialize_message(mine, JointState)
    assert list(m.name) == names and _ns(m.header) == t
    assert (list(m.position), list(m.velocity), list(m.effort)) == (p, v, e)
    ref = JointState(name=names, position=p, velocity=v, effort=e)
    ref.header.stamp.sec, ref.header.stamp.nanosec = 1, 234_567_891
    assert codec.joint_state_values(serialize_message(ref)) == (t, tuple(p), tuple(v), tuple(e))


def test_one_joint_state_decoder_never_reuses_a_layout_wrongly():
    # the decoder caches a layout per message length; messages of one length with other names
    # or array lengths must still decode right (the cached layout is checked, not assumed)
    rng = np.random.default_rng(3)
    for _ in range(2000):
        names = ['x' * int(rng.integers(0, 6)) for _ in range(int(rng.integers(0, 4)))]
        arrays = [list(rng.normal(size=int(rng.integers(0, 4)))) for _ in range(3)]
        msg = JointState(name=names, position=arrays[0], velocity=arrays[1], effort=arrays[2])
        msg.header.frame_id = 'f' * int(rng.integers(0, 9))
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(rng.integers(0, 99)), 7
        t, *got = codec.joint_state_values(serialize_message(msg))
        assert t == _ns(msg.header) and [list(g) for g in got] == arrays


def test_one_message_decoders_reject_bad_bytes():
    good = codec.Vector3StampedCodec('stator_ab').encode(5, 1.0, 2.0, 3.0)
    with pytest.raises(codec.CdrError, match='truncated'):
        codec.vector3_stamped_values(good[:-1])
    with pytest.raises(codec.CdrError, match='encapsulation'):
        codec.vector3_stamped_values(b'\x00\x00\x00\x00' + good[4:])      # big endian
    with pytest.raises(codec.CdrError, match='too short'):
        codec.vector3_stamped_values(good[:10])
    with pytest.raises(codec.CdrError, match='string length'):
        codec.vector3_stamped_values(good[:12] + b'\xff\xff\x00\x00' + good[16:])
    js = codec.JointStateCodec('', ['rotor']).encode(5, [1.0], [2.0], [3.0])
    codec.joint_state_values(js)                                          # caches its layout
    with pytest.raises(codec.CdrError, match='truncated'):
        codec.joint_state_values(js[:-8])
    with pytest.raises(ValueError, match='joint name'):
        codec.JointStateCodec('', [])


def test_the_stamp_of_either_type_without_decoding_it():
    t = 1_234_567_891
    assert codec.message_stamp_ns(codec.Vector3StampedCodec('stator_ab').encode(t, 1, 2, 3)) == t
    js = codec.JointStateCodec('', ['rotor']).encode(t, [1.0], [2.0], [3.0])
    assert codec.message_stamp_ns(js) == t
    assert codec.message_stamp_ns(b'\x00\x01\x00\x00\x01') is None
