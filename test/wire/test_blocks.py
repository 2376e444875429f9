"""Blocks of samples (``wire.blocks``) against rclpy's Float64MultiArray; bad blocks refused."""

import struct

from imdrive_sensorless.nodes.messaging import codec_of
from imdrive_sensorless.wire import blocks as B, topics as T
from imdrive_sensorless.wire.codec import CdrError
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray


def _values(topic, k):
    """Return the values a node sends for sample ``k`` of ``topic`` (made up, distinct)."""
    if topic.msgtype == T.JOINT_STATE:
        n = len(topic.joints)
        return tuple(tuple(float(100 * k + 10 * f + j) for j in range(n)) for f in range(3))
    return (0.5 * k, -0.25 * k, float(k % 7))


@pytest.mark.parametrize('topic', T.SAMPLE_TOPICS, ids=lambda t: t.name)
@pytest.mark.parametrize('n', [0, 1, 5, 120])
def test_a_block_both_ways_against_rclpy_and_back_to_the_messages(topic, n):
    t_ns = [83333 * k + (k % 3) for k in range(n)]
    rows = [B.flatten(topic, t, _values(topic, k)) for k, t in enumerate(t_ns)]
    data = B.encode_block(topic, rows)
    msg = deserialize_message(data, Float64MultiArray)
    c = len(B.columns(topic))
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [
        ('samples', n, n * c), (' '.join(B.columns(topic)), c, c)]
    assert msg.layout.data_offset == 0
    assert np.array_equal(np.array(msg.data, float).reshape(n, c), np.array(rows).reshape(n, c))
    back = B.decode_block(topic, serialize_message(msg))      # rclpy's bytes, decoded here
    assert back.shape == (n, c)
    # each row is the topic's own message again, as the node would have encoded it
    encode = codec_of(topic).encode
    for k, row in enumerate(back):
        assert encode(*B.values_of(topic, row)) == encode(t_ns[k], *_values(topic, k))


def test_bad_blocks_are_refused_naming_what_is_wrong():
    top = T.PHASE_CURRENTS
    good = B.encode_block(top, [B.flatten(top, 0, (1.0, 2.0, 3.0))] * 3)
    with pytest.raises(CdrError, match='values need'):
        B.decode_block(top, good[:-8])                        # truncated data
    with pytest.raises(CdrError, match='truncated layout'):
        B.decode_block(top, good[:20])
    with pytest.raises(CdrError, match='encapsulation'):
        B.decode_block(top, b'\x01\x00' + good[2:])          # big endian
    with pytest.raises(CdrError, match='is not rows of'):
        B.decode_block(T.TRUTH_ROTOR, good)                    # another topic's columns
    other = Float64MultiArray(data=[1.0, 2.0])              # no layout at all
    with pytest.raises(CdrError, match='is not rows of'):
        B.decode_block(top, serialize_message(other))
    lying = bytearray(good)                                  # a row count that does not add up
    at = good.index(b'samples') + 8
    lying[at:at + 4] = struct.pack('<I', 4)
    with pytest.raises(CdrError, match='is not rows of'):
        B.decode_block(top, bytes(lying))
    with pytest.raises(ValueError, match='rows of 4 values'):
        B.encode_block(top, [(1.0, 2.0)])


def test_every_sample_topic_has_a_block_topic_beside_it():
    for topic in T.SAMPLE_TOPICS:
        block = B.block_topic(topic)
        assert block.name == topic.name + '/block' and block.msgtype == B.FLOAT64_MULTI_ARRAY
    assert set(T.SAMPLE_TOPICS) == {t for t in T.RECORDED if t.msgtype in T.STAMPED_TYPES}
