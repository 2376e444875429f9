"""
Test-run isolation for DDS: a private ROS domain on the loopback interface.

Set at import, before any test (or child process it starts) initialises rclpy, so every node of
this run, in this process or in a child, shares one domain that no other user of the machine is on.
"""

import os
from pathlib import Path
import random
import shutil
import subprocess
import sys

from imdrive_sensorless.nodes.domain import free_domain_id
import pytest


def domain_share() -> tuple[int, int]:
    """Return this pytest-xdist worker's share of the domains (all of them without xdist)."""
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')
    if not worker.startswith('gw'):
        return 0, 1
    return int(worker[2:]), int(os.environ.get('PYTEST_XDIST_WORKER_COUNT', '1'))


os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('ROS_DOMAIN_ID', str(free_domain_id(
    rng=random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), 'little')),
    share=domain_share())))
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


ROOT = Path(__file__).resolve().parents[1]
# what a copy of this tree into a workspace leaves out
WORKSPACE_IGNORE = shutil.ignore_patterns('.venv*', '.git', 'build', 'install', 'log',
                                          '__pycache__', '*.egg-info', 'demo_out',
                                          '.pytest_cache', 'results.json')


@pytest.fixture(scope='session')
def colcon_workspace(tmp_path_factory):
    """
    Return a colcon workspace with this package built in it (``colcon build``), once a run.

    The modules that use it (the colcon layout, the README's Jazzy steps, the real ``ros2``
    CLI) are one xdist group, so one worker builds it once.
    """
    colcon = Path(sys.executable).with_name('colcon')
    if not colcon.is_file() and os.environ.get('IMDRIVE_REQUIRE_EXTRAS') != '1':
        pytest.skip(f'no colcon beside {sys.executable} (make test-noble installs none)')
    ws = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(ROOT, ws / 'src' / 'imdrive_sensorless', ignore=WORKSPACE_IGNORE)
    res = subprocess.run([str(colcon), 'build'], cwd=ws, capture_output=True, text=True,
                         timeout=600)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return ws


def _shared_tool(name: str) -> Path:
    places = [ROOT.parent]
    origin = subprocess.run(['git', '-C', str(ROOT), 'config', '--get', 'remote.origin.url'],
                            capture_output=True, text=True).stdout.strip()
    if origin and Path(origin).is_dir():
        places.append(Path(origin).resolve().parent)
    for place in places:
        if (place / 'shared' / name).is_dir():
            return place / 'shared' / name
    return ROOT.parent / 'shared' / name


@pytest.fixture(scope='session')
def shared_tool():
    """
    Return the function ``NAME -> shared/NAME``, beside this tree or beside its origin.

    (A clean clone in a temporary directory finds ``shared/`` beside the repository it was
    cloned from. ``ros2-tools`` builds the real ``ros2`` CLI; ``rosdep-check`` runs the real
    ``rosdep`` against a rosdistro snapshot.)
    """
    return _shared_tool


@pytest.fixture(scope='session')
def new_domain():
    """Return the function that picks a free DDS domain of this worker's share."""
    def pick(exclude=None):
        return free_domain_id(exclude=exclude, share=domain_share())
    return pick
