"""
Test-run isolation for DDS: a private ROS domain on the loopback interface.

Set at import, before any test (or child process it starts) initialises rclpy, so every node of
this run, in this process or in a child, shares one domain that no other user of the machine is on.
"""

import os
import random
import socket

_FAST_DDS_PB, _FAST_DDS_DG = 7400, 250  # RTPS port base and domain gain (DDSI-RTPS 9.6.1.1)


def _domain_is_free(domain_id: int) -> bool:
    """Return True when no participant holds the discovery multicast port of the domain."""
    port = _FAST_DDS_PB + _FAST_DDS_DG * domain_id
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.bind(('0.0.0.0', port))
        except OSError:
            return False
    return True


def _pick_domain() -> int:
    rng = random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), 'little'))
    candidates = list(range(1, 101))
    rng.shuffle(candidates)
    for domain_id in candidates:
        if _domain_is_free(domain_id):
            return domain_id
    return candidates[0]


os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(_pick_domain()))
os.environ.setdefault('MPLBACKEND', 'Agg')
