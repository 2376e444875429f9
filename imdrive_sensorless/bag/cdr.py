"""
Bulk CDR (XCDR1, little endian) encoding and decoding of the loop's message types with numpy.

The loop's messages have a fixed layout per topic: ``geometry_msgs/msg/Vector3Stamped`` (stamp,
frame id, x, y, z) and ``sensor_msgs/msg/JointState`` (stamp, frame id, joint names, position,
velocity, effort arrays). Messages of one topic with the same byte length and the same string
and array lengths share every field offset, so a whole topic decodes as column views of one
``(n, length)`` byte matrix instead of one Python call per message. A message of a different
shape is decoded on its own (same result, slower). Offsets count from the end of the 4-byte
encapsulation header; alignment is relative to that point (XCDR1).

Encoding writes zero padding; Fast DDS leaves padding bytes uninitialised, so compare decoded
values, never bytes.
"""

from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ['CdrError', 'Stamped', 'decode_vector3_stamped', 'decode_joint_state',
           'encode_vector3_stamped', 'encode_joint_state', 'decode_float64', 'encode_float64',
           'VECTOR3_STAMPED', 'JOINT_STATE', 'FLOAT64']

VECTOR3_STAMPED = 'geometry_msgs/msg/Vector3Stamped'
JOINT_STATE = 'sensor_msgs/msg/JointState'
FLOAT64 = 'std_msgs/msg/Float64'
_HEADER_LE = b'\x00\x01\x00\x00'


class CdrError(ValueError):
    """A message whose bytes do not decode as the type (truncated, wrong type, big endian)."""


class Stamped(NamedTuple):
    """Decoded messages of one topic: stamps (s) and the value columns (one row each)."""

    t: NDArray             # header stamp as float seconds
    sec: NDArray           # int64
    nanosec: NDArray       # int64
    values: NDArray        # (n, m) float64: x, y, z  or  position, velocity, effort columns
    frame_id: str
    names: tuple


def _align(off: int, n: int) -> int:
    return (off + n - 1) // n * n


class _Cursor:
    """Scalar parser of one message (the shape of a group, and the odd message)."""

    def __init__(self, data: bytes) -> None:
        if len(data) < 4:
            raise CdrError(f'message of {len(data)} bytes: shorter than the CDR header')
        if data[:2] not in (b'\x00\x01', b'\x00\x03'):
            raise CdrError(f'unsupported CDR encapsulation {data[:2].hex()} (want little '
                           f'endian XCDR1, 0001)')
        self.b = memoryview(data)[4:]
        self.off = 0

    def _take(self, fmt: str, size: int, align: int):
        self.off = _align(self.off, align)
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


def _shape_v3(data: bytes):
    c = _Cursor(data)
    sec, ns = c.i32(), c.u32()
    frame = c.string()
    c.off = _align(c.off, 8)
    off = c.off
    xyz = c.f64s(3)
    return (sec, ns, frame, (), xyz), [off, off + 8, off + 16], [8 + 4 + 0]


def _shape_js(data: bytes):
    c = _Cursor(data)
    sec, ns = c.i32(), c.u32()
    frame = c.string()
    names = tuple(c.string() for _ in range(c.u32()))
    cols, offs, counts_at = [], [], []
    for _ in range(3):
        c.off = _align(c.off, 4)
        counts_at.append(c.off)
        n = c.u32()
        c.off = _align(c.off, 8) if n else c.off
        offs.append(c.off)
        cols.append(c.f64s(n))
    return (sec, ns, frame, names, cols), offs, counts_at


def _stack(payloads: Sequence[bytes], n_out: int, shape_fn, kind: str) -> Stamped:
    n = len(payloads)
    t_sec = np.empty(n, np.int64)
    t_ns = np.empty(n, np.int64)
    vals = np.full((n, n_out), np.nan)
    if n == 0:
        return Stamped(np.empty(0), t_sec, t_ns, vals, '', ())
    lengths = np.fromiter((len(p) for p in payloads), np.int64, n)
    frame, names = None, ()
    for length in np.unique(lengths):
        idx = np.flatnonzero(lengths == length)
        first = payloads[idx[0]]
        (_, _, fr, nm, first_vals), offs, marks = shape_fn(first)
        if frame is None:
            frame, names = fr, nm
        mat = np.frombuffer(b''.join(payloads[i] for i in idx), np.uint8).reshape(len(idx), -1)
        body = mat[:, 4:]
        same = np.all(mat[:, :4] == mat[0, :4], axis=1)
        # the string and array length fields must match the first message's for the offsets
        # to hold; a message that differs is decoded on its own
        for m in ([8] + list(marks) if kind == 'js' else [8]):
            col = body[:, m:m + 4].copy().view('<u4')[:, 0]
            same &= col == col[0]
        t_sec[idx] = body[:, 0:4].copy().view('<i4')[:, 0]
        t_ns[idx] = body[:, 4:8].copy().view('<u4')[:, 0]
        if kind == 'v3':
            for j, off in enumerate(offs):
                vals[idx, j] = body[:, off:off + 8].copy().view('<f8')[:, 0]
        else:
            for j, (off, col) in enumerate(zip(offs, first_vals)):
                if len(col):
                    vals[idx, j] = body[:, off:off + 8].copy().view('<f8')[:, 0]
        for i in idx[~same]:
            (s, ns, _, _, v), _, _ = shape_fn(payloads[i])
            t_sec[i], t_ns[i] = s, ns
            vals[i] = v if kind == 'v3' else [c[0] if len(c) else np.nan for c in v]
    return Stamped(t_sec + 1e-9 * t_ns, t_sec, t_ns, vals, frame or '', names)


def decode_vector3_stamped(payloads: Sequence[bytes]) -> Stamped:
    """Decode ``Vector3Stamped`` messages; ``values`` columns are x, y, z."""
    return _stack(payloads, 3, _shape_v3, 'v3')


def decode_joint_state(payloads: Sequence[bytes]) -> Stamped:
    """
    Decode single-joint ``JointState`` messages.

    ``values`` columns are the first joint's position, velocity and effort (NaN when the
    array is empty). The truth message's second joint (load) is not needed by the replay.
    """
    return _stack(payloads, 3, _shape_js, 'js')


def decode_float64(payloads: Sequence[bytes]) -> NDArray:
    """Decode ``std_msgs/msg/Float64`` messages."""
    out = np.empty(len(payloads))
    for i, p in enumerate(payloads):
        c = _Cursor(p)
        out[i] = c.f64s(1)[0]
    return out


def _string_bytes(s: str) -> bytes:
    b = s.encode() + b'\x00'
    return struct.pack('<I', len(b)) + b


def _pad_to(buf: bytearray, n: int) -> None:
    buf.extend(b'\x00' * (_align(len(buf), n) - len(buf)))


def _template(parts) -> tuple[bytes, list[int]]:
    """Build one message; return the bytes after the header and the offsets of the f64s."""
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


def _fill(template: bytes, offs: list[int], t_ns: NDArray, cols: NDArray) -> list[bytes]:
    n = len(t_ns)
    mat = np.zeros((n, 4 + len(template)), np.uint8)
    mat[:, :4] = np.frombuffer(_HEADER_LE, np.uint8)
    mat[:, 4:] = np.frombuffer(template, np.uint8)
    t_ns = np.asarray(t_ns, np.int64)
    mat[:, 4:8] = (t_ns // 1_000_000_000).astype('<i4').view(np.uint8).reshape(n, 4)
    mat[:, 8:12] = (t_ns % 1_000_000_000).astype('<u4').view(np.uint8).reshape(n, 4)
    cols = np.asarray(cols, '<f8').reshape(n, len(offs))
    for j, off in enumerate(offs):
        mat[:, 4 + off:12 + off] = cols[:, j:j + 1].copy().view(np.uint8).reshape(n, 8)
    raw = mat.tobytes()
    w = mat.shape[1]
    return [raw[i * w:(i + 1) * w] for i in range(n)]


def encode_vector3_stamped(t_ns: NDArray, frame_id: str, xyz: NDArray) -> list[bytes]:
    """Encode ``Vector3Stamped`` messages: stamps (int ns) and an ``(n, 3)`` array."""
    tpl, offs = _template([('stamp', None), ('str', frame_id), ('f64', None), ('f64', None),
                           ('f64', None)])
    return _fill(tpl, offs, t_ns, xyz)


def encode_joint_state(t_ns: NDArray, frame_id: str, names: Sequence[str],
                       position: NDArray, velocity: NDArray, effort: NDArray) -> list[bytes]:
    """Encode ``JointState`` messages, each ``(n, len(names))`` array one field."""
    m = len(names)
    tpl, offs = _template([('stamp', None), ('str', frame_id), ('strs', list(names)),
                           ('f64s', m), ('f64s', m), ('f64s', m)])
    n = len(t_ns)
    cols = np.hstack([np.asarray(a, float).reshape(n, m) for a in (position, velocity, effort)])
    return _fill(tpl, offs, t_ns, cols)


def encode_float64(values: NDArray) -> list[bytes]:
    """Encode ``std_msgs/msg/Float64`` messages."""
    return [_HEADER_LE + struct.pack('<d', float(v)) for v in values]


# -- one message at a time (the nodes' loop path) ---------------------------------------------
# rclpy converts every message between Python objects and C structs on publish and on take; for
# the loop's small messages that conversion costs more than the DDS hop itself, so the nodes
# publish and subscribe serialized bytes and use these codecs (same XCDR1 layout as above).

_U32 = struct.Struct('<I')
_V3_DECODERS: dict[int, struct.Struct] = {}


def _split_ns(t_ns: int) -> tuple[int, int]:
    return t_ns // 1_000_000_000, t_ns % 1_000_000_000


def _v3_pad(n: int) -> int:
    """Pad bytes after a ``Vector3Stamped`` frame id of ``n`` bytes (NUL included)."""
    return _align(12 + n, 8) - (12 + n)             # stamp 8 + length 4 + n, doubles align 8


def _check_header(data: bytes) -> None:
    if len(data) < 16:
        raise CdrError(f'message of {len(data)} bytes: too short for a stamped message')
    if data[0] != 0 or data[1] != 1:
        raise CdrError(f'unsupported CDR encapsulation {bytes(data[:2]).hex()} (want little '
                       f'endian XCDR1, 0001)')


class Vector3StampedCodec:
    """Encode one ``Vector3Stamped`` with a fixed frame id: ``encode(t_ns, x, y, z)``."""

    def __init__(self, frame_id: str) -> None:
        self.frame = frame_id.encode() + b'\x00'
        n = len(self.frame)
        self._s = struct.Struct(f'<4siII{n}s{_v3_pad(n)}x3d')

    def encode(self, t_ns: int, x: float, y: float, z: float) -> bytes:
        """Serialize one message (stamp in integer nanoseconds)."""
        sec, ns = _split_ns(t_ns)
        return self._s.pack(_HEADER_LE, sec, ns, len(self.frame), self.frame, x, y, z)


def vector3_stamped_values(data: bytes) -> tuple[int, float, float, float]:
    """Decode one ``Vector3Stamped`` (any frame id): ``(t_ns, x, y, z)``."""
    _check_header(data)
    n = _U32.unpack_from(data, 12)[0]                  # frame id length, NUL included
    s = _V3_DECODERS.get(n)
    if s is None:
        if n > len(data):
            raise CdrError(f'bad string length {n} at offset 12')
        s = _V3_DECODERS.setdefault(n, struct.Struct(f'<4xiI4x{n}x{_v3_pad(n)}x3d'))
    if len(data) < s.size:
        raise CdrError(f'message truncated: needs {s.size} bytes, has {len(data)}')
    sec, ns, x, y, z = s.unpack_from(data)
    return sec * 1_000_000_000 + ns, x, y, z


class JointStateCodec:
    """Encode one ``JointState`` with fixed frame id and names: ``encode(t_ns, pos, vel, eff)``."""

    def __init__(self, frame_id: str, names: Sequence[str]) -> None:
        m = len(names)
        if m == 0:
            raise ValueError('a JointState codec needs at least one joint name')
        tpl, offs = _template([('stamp', None), ('str', frame_id), ('strs', list(names)),
                               ('f64s', m), ('f64s', m), ('f64s', m)])
        # the constant bytes between the stamp and each array of doubles
        starts = [offs[0], offs[m], offs[2 * m]]
        ends = [8] + [offs[m - 1] + 8, offs[2 * m - 1] + 8]
        self._segs = [tpl[a:b] for a, b in zip(ends, starts)]
        self._s = struct.Struct('<4siI' + ''.join(f'{len(g)}s{m}d' for g in self._segs))

    def encode(self, t_ns: int, position: Sequence[float], velocity: Sequence[float],
               effort: Sequence[float]) -> bytes:
        """Serialize one message; each sequence has one value per joint name."""
        sec, ns = _split_ns(t_ns)
        a, b, c = self._segs
        return self._s.pack(_HEADER_LE, sec, ns, a, *position, b, *velocity, c, *effort)


_JS_LAYOUTS: dict[int, tuple] = {}


def _joint_state_layout(data: bytes) -> tuple:
    """Parse one message; return its layout (fixed bytes to compare, and the unpacker)."""
    c = _Cursor(data)
    c.i32(), c.u32()
    c.string()
    for _ in range(c.u32()):
        c.string()
    fmt, checks, counts, pos = '<4xiI', [], [], 12
    for _ in range(3):
        c.off = _align(c.off, 4)
        at = c.off + 4                                  # absolute offset of the count
        n = c.u32()
        c.f64s(n)                                       # bounds-checked (CdrError if short)
        start = c.off + 4 - 8 * n
        checks.append((at, bytes(data[at:at + 4])))
        fmt += f'{start - pos}x{n}d'
        counts.append(n)
        pos = start + 8 * n
    prefix = bytes(data[12:checks[0][0] + 4])           # frame id, names, first count
    return prefix, checks[1:], struct.Struct(fmt), counts


def joint_state_values(data: bytes) -> tuple[int, tuple, tuple, tuple]:
    """Decode one ``JointState`` (any names): ``(t_ns, position, velocity, effort)``."""
    _check_header(data)
    lay = _JS_LAYOUTS.get(len(data))
    # same length, same frame id, names and array counts: same offsets (checked, not assumed)
    if lay is None or data[12:12 + len(lay[0])] != lay[0] or any(
            data[at:at + 4] != b for at, b in lay[1]):
        lay = _joint_state_layout(data)
        _JS_LAYOUTS[len(data)] = lay
    v = lay[2].unpack_from(data)
    a, b, _ = lay[3]
    return (v[0] * 1_000_000_000 + v[1], v[2:2 + a], v[2 + a:2 + a + b], v[2 + a + b:])
