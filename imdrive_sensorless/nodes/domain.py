"""
Picking a DDS domain nobody else on this machine uses (no ROS import: safe before rclpy.init).

A domain is taken as free when its discovery multicast port (RTPS port base 7400, domain gain
250, DDSI-RTPS 9.6.1.1) can be bound, i.e. no participant holds it.
"""

from __future__ import annotations

import random
import socket

__all__ = ['domain_is_free', 'free_domain_id']

_PB, _DG = 7400, 250


def domain_is_free(domain_id: int) -> bool:
    """Return True when no participant holds the discovery port of ``domain_id``."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(('0.0.0.0', _PB + _DG * domain_id))
        except OSError:
            return False
    return True


def free_domain_id(exclude: int | None = None, rng: random.Random | None = None) -> int:
    """Return a free domain in 1..100 (not ``exclude``), tried in random order."""
    ids = [d for d in range(1, 101) if d != exclude]
    (rng or random.Random()).shuffle(ids)
    for d in ids:
        if domain_is_free(d):
            return d
    return ids[0]
