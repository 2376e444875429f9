"""
Blocks: many samples of one sample topic in one ``std_msgs/msg/Float64MultiArray``.

What only a recorder, a monitor or a person reads goes off the loop's critical path in blocks
(``<topic>/block``): one message per block of samples instead of one per sample. A block is
a matrix, one row per sample: the stamp in nanoseconds, then the sample's values in the order
of the topic's message (x, y, z of a Vector3Stamped; the positions, velocities and efforts of
a JointState's joints). ``layout.dim`` says so: ``dim[0]`` is ``samples`` (rows), ``dim[1]``
names the columns (``stamp_ns x y z``, ``stamp_ns position/rotor velocity/rotor ...``);
``data_offset`` is 0. A stamp is a float64: exact up to 2**53 ns (104 days of simulated
time). ``imdrive-record`` writes each row back as the topic's own message, so a bag holds the
same per-sample topics however it was fed.
"""

from __future__ import annotations

import struct
from typing import Sequence

import numpy as np

from .codec import CdrError, check_header, HEADER_LE
from .topics import JOINT_STATE, QosSpec, Topic

__all__ = ['FLOAT64_MULTI_ARRAY', 'BLOCK_QOS', 'block_topic', 'columns', 'flatten', 'values_of',
           'encode_block', 'decode_block']

FLOAT64_MULTI_ARRAY = 'std_msgs/msg/Float64MultiArray'
# reliable, volatile; 1000 blocks of history (seconds of samples) for a reader that falls behind
BLOCK_QOS = QosSpec(depth=1000)


def block_topic(topic: Topic) -> Topic:
    """Return the block topic of a sample topic (``<name>/block``, Float64MultiArray)."""
    return Topic(f'{topic.name}/block', FLOAT64_MULTI_ARRAY, qos=BLOCK_QOS)


def columns(topic: Topic) -> tuple[str, ...]:
    """Return the column names of ``topic``'s blocks (the stamp first)."""
    if topic.msgtype == JOINT_STATE:
        return ('stamp_ns', *(f'{field}/{j}' for field in ('position', 'velocity', 'effort')
                              for j in topic.joints))
    return ('stamp_ns', 'x', 'y', 'z')


def flatten(topic: Topic, t_ns: int, values: Sequence) -> tuple[float, ...]:
    """Return one block row of a sample (``values`` as the topic's publisher sends them)."""
    if topic.msgtype == JOINT_STATE:
        position, velocity, effort = values
        return (float(t_ns), *position, *velocity, *effort)
    return (float(t_ns), *values)


def values_of(topic: Topic, row: Sequence[float]) -> tuple:
    """Return ``(t_ns, *values)`` of one block row, as the topic's codec encodes a message."""
    t_ns = int(row[0])
    if topic.msgtype == JOINT_STATE:
        n = len(topic.joints)
        return (t_ns, tuple(row[1:1 + n]), tuple(row[1 + n:1 + 2 * n]),
                tuple(row[1 + 2 * n:1 + 3 * n]))
    return (t_ns, row[1], row[2], row[3])


def _string(s: str) -> bytes:
    b = s.encode() + b'\x00'
    return struct.pack('<I', len(b)) + b + b'\x00' * (-len(b) % 4)


def _head(topic: Topic, n: int) -> bytes:
    """Return the body up to the data's count: the layout of an ``n``-row block."""
    c = len(columns(topic))
    return (struct.pack('<I', 2) + _string('samples') + struct.pack('<II', n, n * c)
            + _string(' '.join(columns(topic))) + struct.pack('<IIII', c, c, 0, n * c))


def encode_block(topic: Topic, rows: Sequence[Sequence[float]]) -> bytes:
    """Serialize rows of ``topic`` (each :func:`flatten`'s) as one Float64MultiArray (CDR)."""
    data = np.asarray(rows, dtype='<f8')
    c = len(columns(topic))
    if data.size == 0:
        data = data.reshape(0, c)
    if data.ndim != 2 or data.shape[1] != c:
        raise ValueError(f'{topic.name}: a block needs rows of {c} values, got shape '
                         f'{data.shape}')
    body = _head(topic, len(data))
    return HEADER_LE + body + b'\x00' * (-len(body) % 8) + data.tobytes()


def decode_block(topic: Topic, data: bytes) -> np.ndarray:
    """
    Return the rows of one block of ``topic`` (n x columns, float64).

    Raises :class:`~.codec.CdrError` naming what is wrong: not little-endian CDR, truncated, or
    a layout that is not this topic's block (other columns, sizes that do not add up).
    """
    check_header(data, 8)
    body = memoryview(data)[4:]
    try:
        (ndim,) = struct.unpack_from('<I', body, 0)
        off, dims = 4, []
        for _ in range(ndim):
            (n,) = struct.unpack_from('<I', body, off)
            label = bytes(body[off + 4:off + 3 + n]).decode('utf-8', 'replace')
            off = (off + 4 + n + 3) // 4 * 4
            size, stride = struct.unpack_from('<II', body, off)
            dims.append((label, size, stride))
            off += 8
        data_offset, count = struct.unpack_from('<II', body, off)
    except struct.error:
        raise CdrError(f'{topic.name} block: truncated layout') from None
    off = (off + 8 + 7) // 8 * 8
    want = ' '.join(columns(topic))
    if (ndim != 2 or dims[0][0] != 'samples' or dims[1][0] != want or data_offset != 0
            or dims[1][1] != len(columns(topic)) or count != dims[0][1] * dims[1][1]):
        raise CdrError(f'{topic.name} block: layout {dims} (offset {data_offset}, {count} '
                       f'values) is not rows of {want!r}')
    if off + 8 * count > len(body):
        raise CdrError(f'{topic.name} block: {count} values need {off + 8 * count + 4} '
                       f'bytes, the message has {len(data)}')
    return np.frombuffer(body, '<f8', count, off).reshape(dims[0][1], dims[1][1]).copy()
