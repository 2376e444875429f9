"""
The CDR (XCDR1, little endian) layouts of the loop's messages, one message at a time.

``geometry_msgs/msg/Vector3Stamped`` is stamp, frame id, x, y, z; ``sensor_msgs/msg/JointState``
is stamp, frame id, joint names, position, velocity and effort arrays. ``vector3_layout`` and
``joint_state_layout`` parse a message into a :class:`Layout`: its values and where they sit.
Messages of one length whose ``fixed`` bytes (string and array lengths, the strings) equal a
layout's share every offset, so the live decoders unpack a message with one cached
``struct`` and ``bag.cdr`` decodes a whole topic as columns of one byte matrix.

Offsets count from the end of the 4-byte encapsulation header, which is where XCDR1 alignment
is relative to. Encoding writes zero padding; Fast DDS leaves padding bytes uninitialised, so
compare decoded values, never bytes. rclpy's conversion between Python message objects and C
structs costs more than the DDS hop itself for these small messages, which is why the nodes
use these codecs on serialized messages (docs/benchmarks.md).
"""

from __future__ import annotations

import struct
from typing import Callable, NamedTuple, Sequence

from .stamps import join_ns, split_ns

__all__ = ['CdrError', 'HEADER_LE', 'Layout', 'vector3_layout', 'joint_state_layout',
           'template', 'message_stamp_ns', 'Vector3StampedCodec', 'JointStateCodec',
           'vector3_stamped_values', 'joint_state_values']

HEADER_LE = b'\x00\x01\x00\x00'


class CdrError(ValueError):
    """A message whose bytes do not decode as the type (truncated, wrong type, big endian)."""


def align(off: int, n: int) -> int:
    """Return ``off`` rounded up to a multiple of ``n``."""
    return (off + n - 1) // n * n


def check_header(data: bytes, min_len: int = 4) -> None:
    """Refuse a message shorter than ``min_len`` or not little-endian XCDR1 (0001)."""
    if len(data) < min_len:
        raise CdrError(f'message of {len(data)} bytes: shorter than the CDR header'
                       if min_len <= 4 else
                       f'message of {len(data)} bytes: too short for a stamped message')
    if data[0] != 0 or data[1] != 1:
        raise CdrError(f'unsupported CDR encapsulation {bytes(data[:2]).hex()} (want little '
                       f'endian XCDR1, 0001)')


class _Cursor:
    """Scalar parser of one message body."""

    def __init__(self, data: bytes) -> None:
        check_header(data)
        self.b = memoryview(data)[4:]
        self.off = 0

    def _take(self, fmt: str, size: int, n_align: int):
        self.off = align(self.off, n_align)
        end = self.off + size
        if end > len(self.b):
            raise CdrError(f'message truncated: needs {end + 4} bytes, has {len(self.b) + 4}')
        v = struct.unpack_from(fmt, self.b, self.off)
        self.off = end
        return v

    def u32(self) -> int:
        return self._take('<I', 4, 4)[0]

    def i32(self) -> int:
        return self._take('<i', 4, 4)[0]

    def f64s(self, n: int) -> tuple:
        if n == 0:
            return ()
        return self._take(f'<{n}d', 8 * n, 8)

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.off + n > len(self.b):
            raise CdrError(f'bad string length {n} at offset {self.off + 4}')
        s = bytes(self.b[self.off:self.off + n - 1]).decode('utf-8', 'replace')
        self.off += n
        return s


class Layout(NamedTuple):
    """One parsed message and the offsets its values sit at (body offsets)."""

    sec: int
    nanosec: int
    frame_id: str
    names: tuple[str, ...]
    columns: tuple[tuple[float, ...], ...]   # x, y, z (one value each) or the three arrays
    offsets: tuple[int, ...]                 # body offset of each column's first double
    fixed: tuple[tuple[int, int, bytes], ...]    # body ranges that must hold these bytes
    unpack: Callable                         # whole message -> sec, nanosec, every double

    def matches(self, data: bytes) -> bool:
        """Whether ``data`` (of this layout's length) has the same offsets."""
        return all(data[4 + a:4 + b] == v for a, b, v in self.fixed)


def _layout(c: _Cursor, sec: int, ns: int, frame: str, names: tuple, columns: list,
            offsets: list, fixed: list) -> Layout:
    fmt, pos = '<4xiI', 8
    for off, col in zip(offsets, columns):
        fmt += f'{off - pos}x{len(col)}d'
        pos = off + 8 * len(col)
    return Layout(sec, ns, frame, names, tuple(columns), tuple(offsets),
                  tuple((a, b, bytes(c.b[a:b])) for a, b in fixed),
                  struct.Struct(fmt).unpack_from)


def vector3_layout(data: bytes) -> Layout:
    """Parse one ``Vector3Stamped``; its offsets depend on the frame id's length only."""
    c = _Cursor(data)
    sec, ns = c.i32(), c.u32()
    frame = c.string()
    c.off = align(c.off, 8)
    off = c.off
    xyz = c.f64s(3)
    return _layout(c, sec, ns, frame, (), [xyz[0:1], xyz[1:2], xyz[2:3]],
                   [off, off + 8, off + 16], [(8, 12)])


def joint_state_layout(data: bytes) -> Layout:
    """Parse one ``JointState``; messages with its frame id, names and counts share offsets."""
    c = _Cursor(data)
    sec, ns = c.i32(), c.u32()
    frame = c.string()
    names = tuple(c.string() for _ in range(c.u32()))
    columns, offsets, counts = [], [], []
    for _ in range(3):
        c.off = align(c.off, 4)
        counts.append(c.off)
        n = c.u32()
        c.off = align(c.off, 8) if n else c.off
        offsets.append(c.off)
        columns.append(c.f64s(n))
    fixed = [(8, counts[0] + 4)] + [(a, a + 4) for a in counts[1:]]
    return _layout(c, sec, ns, frame, names, columns, offsets, fixed)


class _Layouts:
    """The layouts seen, by message length (a few per length at most)."""

    def __init__(self, parse: Callable[[bytes], Layout]) -> None:
        self.parse = parse
        self.by_length: dict[int, list[Layout]] = {}

    def get(self, data: bytes) -> Layout:
        seen = self.by_length.get(len(data), ())
        for lay in seen:
            if lay.matches(data):
                return lay
        lay = self.parse(data)                  # raises CdrError before anything is kept
        self.by_length[len(data)] = [lay, *seen[:3]]
        return lay


_STAMP = struct.Struct('<4xiI')              # header stamp: the first field of both types


def message_stamp_ns(data: bytes) -> int | None:
    """Return a stamped message's header stamp (ns), or ``None`` when the bytes are too short."""
    if len(data) < _STAMP.size:
        return None
    return join_ns(*_STAMP.unpack_from(data))


_V3 = _Layouts(vector3_layout)
_JS = _Layouts(joint_state_layout)


def vector3_stamped_values(data: bytes) -> tuple[int, float, float, float]:
    """Decode one ``Vector3Stamped`` (any frame id): ``(t_ns, x, y, z)``."""
    check_header(data, 16)
    sec, ns, x, y, z = _V3.get(data).unpack(data)
    return join_ns(sec, ns), x, y, z


def joint_state_values(data: bytes) -> tuple[int, tuple, tuple, tuple]:
    """Decode one ``JointState`` (any names): ``(t_ns, position, velocity, effort)``."""
    check_header(data, 16)
    lay = _JS.get(data)
    v = lay.unpack(data)
    a, b = len(lay.columns[0]), len(lay.columns[1])
    return join_ns(v[0], v[1]), v[2:2 + a], v[2 + a:2 + a + b], v[2 + a + b:]


# -- encoding -----------------------------------------------------------------------------------

def _string_bytes(s: str) -> bytes:
    b = s.encode() + b'\x00'
    return struct.pack('<I', len(b)) + b


def _pad_to(buf: bytearray, n: int) -> None:
    buf.extend(b'\x00' * (align(len(buf), n) - len(buf)))


def template(parts) -> tuple[bytes, list[int]]:
    """
    Build one message body (zero stamp and values); return it and the offsets of the f64s.

    ``parts``: ``('stamp', None)``, ``('str', s)``, ``('strs', [s, ...])``, ``('f64s', n)`` (a
    sequence of n doubles) or ``('f64', None)``, in the type's field order.
    """
    buf, offs = bytearray(), []
    for kind, v in parts:
        if kind == 'stamp':
            buf += b'\x00' * 8
        elif kind == 'str':
            _pad_to(buf, 4)
            buf += _string_bytes(v)
        elif kind == 'strs':
            _pad_to(buf, 4)
            buf += struct.pack('<I', len(v))
            for s in v:
                _pad_to(buf, 4)
                buf += _string_bytes(s)
        elif kind == 'f64s':
            _pad_to(buf, 4)
            buf += struct.pack('<I', v)
            if v:
                _pad_to(buf, 8)
                for _ in range(v):
                    offs.append(len(buf))
                    buf += b'\x00' * 8
        elif kind == 'f64':
            _pad_to(buf, 8)
            offs.append(len(buf))
            buf += b'\x00' * 8
    return bytes(buf), offs


def vector3_template(frame_id: str) -> tuple[bytes, list[int]]:
    """Return the body of a ``Vector3Stamped`` with this frame id and the offsets of x, y, z."""
    return template([('stamp', None), ('str', frame_id), ('f64', None), ('f64', None),
                     ('f64', None)])


def joint_state_template(frame_id: str, names: Sequence[str]) -> tuple[bytes, list[int]]:
    """Return a ``JointState`` body (one value per name in each array) and its f64 offsets."""
    m = len(names)
    return template([('stamp', None), ('str', frame_id), ('strs', list(names)),
                     ('f64s', m), ('f64s', m), ('f64s', m)])


def _packer(tpl: bytes, offs: list[int]) -> tuple[struct.Struct, list[bytes]]:
    """Return a struct packing header, stamp, constant segments and doubles of a template."""
    segs, fmt, pos = [], '<4siI', 8
    for off in offs:
        if off > pos:
            segs.append(tpl[pos:off])
            fmt += f'{off - pos}s'
        fmt += 'd'
        pos = off + 8
    return struct.Struct(fmt), segs


class Vector3StampedCodec:
    """Encode one ``Vector3Stamped`` with a fixed frame id: ``encode(t_ns, x, y, z)``."""

    def __init__(self, frame_id: str) -> None:
        self._s, (self._seg,) = _packer(*vector3_template(frame_id))

    def encode(self, t_ns: int, x: float, y: float, z: float) -> bytes:
        """Serialize one message (stamp in integer nanoseconds)."""
        sec, ns = split_ns(t_ns)
        return self._s.pack(HEADER_LE, sec, ns, self._seg, x, y, z)


class JointStateCodec:
    """Encode one ``JointState`` with fixed frame id and names: ``encode(t_ns, pos, vel, eff)``."""

    def __init__(self, frame_id: str, names: Sequence[str]) -> None:
        if len(names) == 0:
            raise ValueError('a JointState codec needs at least one joint name')
        self._s, self._segs = _packer(*joint_state_template(frame_id, names))

    def encode(self, t_ns: int, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> bytes:
        """Serialize one message; each sequence has one value per joint name."""
        sec, ns = split_ns(t_ns)
        a, b, c = self._segs
        return self._s.pack(HEADER_LE, sec, ns, a, *position, b, *velocity, c, *effort)
