"""
Test-run isolation for DDS: a private ROS domain on the loopback interface.

Set at import, before any test (or child process it starts) initialises rclpy, so every node of
this run, in this process or in a child, shares one domain that no other user of the machine is on.
"""

import os
import random

from imdrive_sensorless.nodes.domain import free_domain_id

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(free_domain_id(
    rng=random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), 'little')))))
os.environ.setdefault('MPLBACKEND', 'Agg')
