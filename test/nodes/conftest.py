"""A short scenario file for the node tests."""

from imdrive_sensorless.nodes.domain import free_domain_id
import pytest

SHORT = """
name: ros-short
description: 40 rad/s step at 0.5 s, for the node tests
duration_s: 0.7
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 40.0], [0.7, 40.0]]
load: {steps: [[0.6, 1.0]], mode: brake}
estimator:
  overrides: {q_flux: 2.0e-2}
"""


@pytest.fixture
def short_scenario(tmp_path):
    path = tmp_path / 'ros-short.yaml'
    path.write_text(SHORT)
    return path


@pytest.fixture(autouse=True)
def private_domain(monkeypatch):
    """
    Give every node test a fresh DDS domain.

    A process killed with SIGKILL (the fault tests do that) leaves its participant and Fast DDS
    shared-memory ports behind until their lease expires; writers that still match them stall.
    A fresh domain per test keeps one test's ghosts out of the next.
    """
    import os
    current = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(free_domain_id(exclude=current)))
    yield
