"""The node tests: the short step scenario as a file, and a fresh DDS domain per test."""

from imdrive_sensorless.nodes.domain import free_domain_id
import pytest


@pytest.fixture
def short_scenario(tmp_path, short_step_yaml):
    path = tmp_path / 'ros-short.yaml'
    path.write_text(short_step_yaml)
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
