"""
Test-run isolation for DDS: a private ROS domain on the loopback interface.

Set at import, before any test (or child process it starts) initialises rclpy, so every node of
this run, in this process or in a child, shares one domain that no other user of the machine is on.
"""

import os
import random

from imdrive_sensorless.nodes.domain import free_domain_id
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(free_domain_id(
    rng=random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), 'little')))))
os.environ.setdefault('MPLBACKEND', 'Agg')

# A test of an optional library's feature skips where the library is absent (a ROS user's
# `colcon test` after `rosdep install`, which cannot install the pip extras). `make test`
# installs every extra and sets IMDRIVE_REQUIRE_EXTRAS=1: there a missing library is an error,
# not a skip, so no test can be skipped away unnoticed.
if os.environ.get('IMDRIVE_REQUIRE_EXTRAS') == '1':
    def _import_or_fail(modname, minversion=None, reason=None, **kwargs):
        import importlib
        return importlib.import_module(modname)
    pytest.importorskip = _import_or_fail

# The short step both the node tests and the bag tests run: 0.5 s pre-flux, 40 rad/s, 1 N m.
SHORT_STEP = """
name: ros-short
description: 40 rad/s step at 0.5 s, for the node and bag tests
duration_s: 0.7
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 40.0], [0.7, 40.0]]
load: {steps: [[0.6, 1.0]], mode: brake}
estimator:
  overrides: {q_flux: 2.0e-2}
"""


@pytest.fixture(scope='session')
def short_step_yaml():
    """Return the text of the short step scenario."""
    return SHORT_STEP
