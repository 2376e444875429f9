"""Bulk CDR codecs against rclpy's own serialization (decoded values, not bytes)."""

import math

from geometry_msgs.msg import Vector3Stamped
from imdrive_sensorless.bag import cdr
from imdrive_sensorless.nodes._common import joint, stamp_of, vector3
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

T = 1.0 / 12000.0


def test_decode_matches_rclpy_serialization():
    rng = np.random.default_rng(1)
    xyz = rng.normal(size=(50, 3))
    msgs = [serialize_message(vector3(stamp_of(k, T), 'stator_abc', *xyz[k])) for k in range(50)]
    d = cdr.decode_vector3_stamped(msgs)
    assert np.array_equal(d.values, xyz) and d.frame_id == 'stator_abc'
    assert np.array_equal(np.round(d.t / T), np.arange(50))
    js = [serialize_message(joint(stamp_of(k, T), ['rotor', 'load'], [k, 1.0], [0.5 * k, 2.0],
                                  [math.nan, 3.0])) for k in range(20)]
    d = cdr.decode_joint_state(js)
    assert np.array_equal(d.values[:, 0], np.arange(20.0))
    assert np.array_equal(d.values[:, 1], 0.5 * np.arange(20.0))
    assert np.all(np.isnan(d.values[:, 2])) and d.names == ('rotor', 'load')


def test_encode_is_read_by_rclpy_and_odd_shapes_decode_alone():
    t_ns = np.arange(5) * 83333
    enc = cdr.encode_joint_state(t_ns, 'f', ['rotor'], np.ones((5, 1)),
                                 np.arange(5.0).reshape(5, 1), np.full((5, 1), np.nan))
    m = deserialize_message(enc[3], JointState)
    assert m.velocity[0] == 3.0 and m.header.stamp.nanosec == 3 * 83333 and m.name == ['rotor']
    v = cdr.encode_vector3_stamped(t_ns, 'stator_ab', np.arange(15.0).reshape(5, 3))
    assert deserialize_message(v[4], Vector3Stamped).vector.z == 14.0
    # one message with another frame id (another length) among the rest
    odd = serialize_message(vector3(stamp_of(9, T), 'x', 1.0, 2.0, 3.0))
    d = cdr.decode_vector3_stamped(v[:2] + [odd])
    assert np.array_equal(d.values[2], [1.0, 2.0, 3.0]) and round(d.t[2] / T) == 9


def test_truncated_or_foreign_bytes_raise_cdr_error():
    msg = serialize_message(vector3(stamp_of(1, T), 'stator_abc', 1.0, 2.0, 3.0))
    with pytest.raises(cdr.CdrError, match='truncated'):
        cdr.decode_vector3_stamped([msg[:-8]])
    with pytest.raises(cdr.CdrError, match='encapsulation'):
        cdr.decode_vector3_stamped([b'\x00\x00\x00\x00' + msg[4:]])


# -- the one-message codecs of the nodes' loop path --------------------------------------------

def _ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


@pytest.mark.parametrize('frame', ['', 'a', 'abc', 'stator_ab', 'stator_abc', 'x' * 8,
                                   'x' * 11, 'x' * 12])
def test_one_vector3_stamped_both_ways_against_rclpy(frame):
    # every frame-id length mod 8 moves the doubles' padding: each is checked
    k = 123457
    t = int(round(k * T * 1e9))
    values = (1.5, -2.25, math.pi)
    mine = cdr.Vector3StampedCodec(frame).encode(t, *values)
    ref = serialize_message(vector3(stamp_of(k, T), frame, *values))
    assert len(mine) == len(ref)
    m = deserialize_message(mine, Vector3Stamped)
    assert m.header.frame_id == frame and _ns(m.header) == t
    assert (m.vector.x, m.vector.y, m.vector.z) == values
    assert cdr.vector3_stamped_values(ref) == (t,) + values
    nan = cdr.vector3_stamped_values(serialize_message(vector3(stamp_of(k, T), frame,
                                                               math.nan, 0.0, math.inf)))
    assert math.isnan(nan[1]) and nan[3] == math.inf


@pytest.mark.parametrize('names', [['rotor'], ['rotor', 'load'], ['a', 'bb', 'ccc']])
def test_one_joint_state_both_ways_against_rclpy(names):
    n = len(names)
    p, v, e = [0.5 + j for j in range(n)], [2.0 * j - 1 for j in range(n)], [math.pi] * n
    t = 1_234_567_891
    mine = cdr.JointStateCodec('', names).encode(t, p, v, e)
    m = deserialize_message(mine, JointState)
    assert list(m.name) == names and _ns(m.header) == t
    assert (list(m.position), list(m.velocity), list(m.effort)) == (p, v, e)
    ref = JointState(name=names, position=p, velocity=v, effort=e)
    ref.header.stamp.sec, ref.header.stamp.nanosec = 1, 234_567_891
    assert cdr.joint_state_values(serialize_message(ref)) == (t, tuple(p), tuple(v), tuple(e))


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
        t, *got = cdr.joint_state_values(serialize_message(msg))
        assert t == _ns(msg.header) and [list(g) for g in got] == arrays


def test_one_message_decoders_reject_bad_bytes():
    good = cdr.Vector3StampedCodec('stator_ab').encode(5, 1.0, 2.0, 3.0)
    with pytest.raises(cdr.CdrError, match='truncated'):
        cdr.vector3_stamped_values(good[:-1])
    with pytest.raises(cdr.CdrError, match='encapsulation'):
        cdr.vector3_stamped_values(b'\x00\x00\x00\x00' + good[4:])      # big endian
    with pytest.raises(cdr.CdrError, match='too short'):
        cdr.vector3_stamped_values(good[:10])
    with pytest.raises(cdr.CdrError, match='string length'):
        cdr.vector3_stamped_values(good[:12] + b'\xff\xff\x00\x00' + good[16:])
    js = cdr.JointStateCodec('', ['rotor']).encode(5, [1.0], [2.0], [3.0])
    cdr.joint_state_values(js)                                          # caches its layout
    with pytest.raises(cdr.CdrError, match='truncated'):
        cdr.joint_state_values(js[:-8])
    with pytest.raises(ValueError, match='joint name'):
        cdr.JointStateCodec('', [])
