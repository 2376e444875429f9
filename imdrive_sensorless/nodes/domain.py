"""
Picking a DDS domain nobody else on this machine uses (no ROS import: safe before rclpy.init).

A domain is taken as free when none of its RTPS discovery ports (port base 7400, domain gain
250, DDSI-RTPS 9.6.1.1) is held: the multicast one (``PB + DG d``) and the unicast metatraffic
port of every participant id (``PB + DG d + 10 + 2 id``). With
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` Fast DDS binds no multicast port at all, only the
unicast ones, so the multicast port alone would call every domain free.
"""

from __future__ import annotations

import random
import socket

__all__ = ['domain_is_free', 'free_domain_id']

_PB, _DG, _D1, _PG = 7400, 250, 10, 2
_IDS = range(120)             # participant ids whose ports stay inside the domain's 250


def _held(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(('0.0.0.0', port))
        except OSError:
            return True
    return False


def domain_is_free(domain_id: int) -> bool:
    """Return True when no participant on this machine holds a discovery port of the domain."""
    if not 0 <= domain_id <= 232:
        raise ValueError(f'ROS domain ids with Fast DDS are 0..232, got {domain_id}')
    base = _PB + _DG * domain_id
    ports = [base] + [base + _D1 + _PG * i for i in _IDS if base + _D1 + _PG * i <= 65535]
    return not any(_held(port) for port in ports)


def free_domain_id(exclude: int | None = None, rng: random.Random | None = None,
                   share: tuple[int, int] = (0, 1)) -> int:
    """
    Return a free domain in 1..100 (not ``exclude``), tried in random order.

    ``share=(i, n)`` takes only the domains ``d`` with ``d % n == i``: ``n`` callers that
    pick at the same moment (parallel test workers) then never pick the same one.
    """
    i, n = share
    if not (n >= 1 and 0 <= i < n):
        raise ValueError(f'share: (i, n) with 0 <= i < n, got {share}')
    ids = [d for d in range(1, 101) if d != exclude and d % n == i]
    (rng or random.Random()).shuffle(ids)
    for d in ids:
        if domain_is_free(d):
            return d
    return ids[0]
