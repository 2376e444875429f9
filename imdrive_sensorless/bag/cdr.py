"""
Bulk CDR decoding and encoding of the loop's messages: a whole topic at once, with numpy.

The layouts are ``wire.codec``'s. Messages of one topic with the same length and the same
fixed bytes as the first of them (string and array lengths) share every offset, so the topic
decodes as column views of one ``(n, length)`` byte matrix instead of one Python call per
message; a message of another shape is parsed on its own (same result, slower).
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

import numpy as np
from numpy.typing import NDArray

from ..wire.codec import (CdrError, HEADER_LE, joint_state_layout, joint_state_template, Layout,
                          vector3_layout, vector3_template)
from ..wire.stamps import join_ns, split_ns

__all__ = ['CdrError', 'Stamped', 'decode_vector3_stamped', 'decode_joint_state',
           'encode_vector3_stamped', 'encode_joint_state']


class Stamped(NamedTuple):
    """Decoded messages of one topic: stamps (s) and the value columns (one row each)."""

    t: NDArray             # header stamp as float seconds
    sec: NDArray           # int64
    nanosec: NDArray       # int64
    values: NDArray        # (n, 3) float64: x, y, z  or  the first joint's position, velocity,
    frame_id: str          # effort (NaN where the array is empty)
    names: tuple

    @property
    def t_ns(self) -> NDArray:
        """Header stamps in integer nanoseconds."""
        return join_ns(self.sec, self.nanosec)


def _f64_column(body: NDArray, off: int) -> NDArray:
    return body[:, off:off + 8].copy().view('<f8')[:, 0]


def _same_layout(mat: NDArray, lay: Layout) -> NDArray:
    """Rows of ``mat`` (messages of ``lay``'s length) that share its header and offsets."""
    same = np.all(mat[:, :4] == mat[0, :4], axis=1)
    for a, b, v in lay.fixed:
        same &= np.all(mat[:, 4 + a:4 + b] == np.frombuffer(v, np.uint8), axis=1)
    return same


def _stack(payloads: Sequence[bytes], parse: Callable[[bytes], Layout]) -> Stamped:
    n = len(payloads)
    t_sec = np.empty(n, np.int64)
    t_ns = np.empty(n, np.int64)
    vals = np.full((n, 3), np.nan)
    if n == 0:
        return Stamped(np.empty(0), t_sec, t_ns, vals, '', ())
    lengths = np.fromiter((len(p) for p in payloads), np.int64, n)
    frame, names = None, ()
    for length in np.unique(lengths):
        idx = np.flatnonzero(lengths == length)
        lay = parse(payloads[idx[0]])
        if frame is None:
            frame, names = lay.frame_id, lay.names
        mat = np.frombuffer(b''.join(payloads[i] for i in idx), np.uint8).reshape(len(idx), -1)
        body = mat[:, 4:]
        t_sec[idx] = body[:, 0:4].copy().view('<i4')[:, 0]
        t_ns[idx] = body[:, 4:8].copy().view('<u4')[:, 0]
        for j, (off, col) in enumerate(zip(lay.offsets, lay.columns)):
            if len(col):
                vals[idx, j] = _f64_column(body, off)
        for i in idx[~_same_layout(mat, lay)]:
            odd = parse(payloads[i])
            t_sec[i], t_ns[i] = odd.sec, odd.nanosec
            vals[i] = [c[0] if len(c) else np.nan for c in odd.columns]
    return Stamped(t_sec + 1e-9 * t_ns, t_sec, t_ns, vals, frame or '', names)


def decode_vector3_stamped(payloads: Sequence[bytes]) -> Stamped:
    """Decode ``Vector3Stamped`` messages; ``values`` columns are x, y, z."""
    return _stack(payloads, vector3_layout)


def decode_joint_state(payloads: Sequence[bytes]) -> Stamped:
    """
    Decode ``JointState`` messages.

    ``values`` columns are the first joint's position, velocity and effort (NaN when the
    array is empty). The truth message's second joint (load) is not needed by the replay.
    """
    return _stack(payloads, joint_state_layout)


def _fill(template: bytes, offs: list[int], t_ns: NDArray, cols: NDArray) -> list[bytes]:
    n = len(t_ns)
    mat = np.zeros((n, 4 + len(template)), np.uint8)
    mat[:, :4] = np.frombuffer(HEADER_LE, np.uint8)
    mat[:, 4:] = np.frombuffer(template, np.uint8)
    sec, ns = split_ns(np.asarray(t_ns, np.int64))
    mat[:, 4:8] = sec.astype('<i4').view(np.uint8).reshape(n, 4)
    mat[:, 8:12] = ns.astype('<u4').view(np.uint8).reshape(n, 4)
    cols = np.asarray(cols, '<f8').reshape(n, len(offs))
    for j, off in enumerate(offs):
        mat[:, 4 + off:12 + off] = cols[:, j:j + 1].copy().view(np.uint8).reshape(n, 8)
    raw = mat.tobytes()
    w = mat.shape[1]
    return [raw[i * w:(i + 1) * w] for i in range(n)]


def encode_vector3_stamped(t_ns: NDArray, frame_id: str, xyz: NDArray) -> list[bytes]:
    """Encode ``Vector3Stamped`` messages: stamps (int ns) and an ``(n, 3)`` array."""
    return _fill(*vector3_template(frame_id), t_ns, xyz)


def encode_joint_state(t_ns: NDArray, frame_id: str, names: Sequence[str],
                       position: NDArray, velocity: NDArray, effort: NDArray) -> list[bytes]:
    """Encode ``JointState`` messages, each ``(n, len(names))`` array one field."""
    m = len(names)
    n = len(t_ns)
    cols = np.hstack([np.asarray(a, float).reshape(n, m) for a in (position, velocity, effort)])
    return _fill(*joint_state_template(frame_id, names), t_ns, cols)
