"""
The records of a decompressed MCAP chunk, walked by a compiled kernel.

``mcap``'s reader parses a chunk record by record in Python (about 12 us per message here:
the bound on reading a bag). :func:`scan_chunk` walks the same bytes compiled and returns,
per record, its opcode, where its content starts and how long it is, and for a message its
channel id and log time (MCAP spec: a message is ``channel_id u16, sequence u32, log_time
u64, publish_time u64, data``, little-endian). The caller slices the payloads and hands the
rare schema and channel records to ``mcap``'s own parsers.
"""

from __future__ import annotations

from mcap.opcode import Opcode
import numpy as np

from ..core.jit import kernel

__all__ = ['scan_chunk', 'MESSAGE', 'SCHEMA', 'CHANNEL', 'MESSAGE_HEADER']

SCHEMA, CHANNEL, MESSAGE = int(Opcode.SCHEMA), int(Opcode.CHANNEL), int(Opcode.MESSAGE)
MESSAGE_HEADER = 22                     # channel_id, sequence, log_time, publish_time


@kernel
def _u64(buf, at):
    """Return the little-endian unsigned 64-bit integer at ``at`` (as int64: lengths, times)."""
    v = np.int64(0)
    for j in range(7, -1, -1):
        v = (v << 8) | np.int64(buf[at + j])
    return v


@kernel
def scan_chunk(buf):
    """
    Walk the records of ``buf`` (uint8), a decompressed chunk.

    Returns ``(opcode, start, length, channel, log_time, stop)``: ``start``/``length`` locate
    each record's content; ``channel`` and ``log_time`` are set for messages (-1 otherwise).
    ``stop`` is where the walk ended: ``len(buf)`` for a whole chunk, else the offset of the
    first record that runs past the end (or a message too short for its header), which makes
    the chunk damaged.
    """
    n = buf.shape[0]
    cap = n // 9 + 1
    op = np.empty(cap, np.uint8)
    start = np.empty(cap, np.int64)
    length = np.empty(cap, np.int64)
    channel = np.empty(cap, np.int64)
    log_time = np.empty(cap, np.int64)
    at = 0
    m = 0
    while at < n:
        if at + 9 > n:
            break
        size = _u64(buf, at + 1)
        if size < 0 or size > n - at - 9:
            break
        code = buf[at]
        s = at + 9
        if code == MESSAGE:
            if size < MESSAGE_HEADER:
                break
            channel[m] = np.int64(buf[s]) | (np.int64(buf[s + 1]) << 8)
            log_time[m] = _u64(buf, s + 6)
        else:
            channel[m] = -1
            log_time[m] = -1
        op[m], start[m], length[m] = code, s, size
        m += 1
        at = s + size
    return op[:m], start[:m], length[:m], channel[:m], log_time[:m], at
