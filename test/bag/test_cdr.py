"""Bulk CDR codecs against rclpy's own serialization (decoded values, not bytes)."""

import math

from geometry_msgs.msg import Vector3Stamped
from imdrive_sensorless.bag import cdr
from imdrive_sensorless.core.params import CONTROL_PERIOD_S
from imdrive_sensorless.nodes.messaging import joint, stamp_of, vector3
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

T = CONTROL_PERIOD_S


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
