"""The node tests: the short step scenario as a file, and a fresh DDS domain per test."""

import pytest


@pytest.fixture
def short_scenario(tmp_path, short_step_yaml):
    path = tmp_path / 'ros-short.yaml'
    path.write_text(short_step_yaml)
    return path


@pytest.fixture(autouse=True)
def private_domain(monkeypatch, new_domain):
    """
    Give every node test a fresh DDS domain.

    A process killed with SIGKILL (the fault tests do that) leaves its participant and Fast DDS
    shared-memory ports behind until their lease expires; writers that still match them stall.
    A fresh domain per test keeps one test's ghosts out of the next.
    """
    import os
    current = int(os.environ.get('ROS_DOMAIN_ID', '0') or 0)
    monkeypatch.setenv('ROS_DOMAIN_ID', str(new_domain(exclude=current)))
    yield
