"""The node tests: the short step scenario as a file, and a fresh DDS domain per test."""

from pathlib import Path
import sys

import pytest

# The tests import their helpers as `ros_harness` (a plain module beside them): relative
# imports under --import-mode=importlib need pytest 8, and Ubuntu Noble (colcon test on a Jazzy
# install) has pytest 7.4, whose importlib mode finds the standard library's `test` package.
sys.path.insert(0, str(Path(__file__).resolve().parent))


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
