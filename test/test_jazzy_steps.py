"""
The README's "With a real ROS 2 Jazzy install" steps, as far as this machine allows.

1. ``rosdep install --from-paths src --ignore-src``: the real ``rosdep`` (pip ``rosdep``, a
   test extra) against the rosdistro snapshot of ``shared/rosdep-check``, simulated, for
   Ubuntu Noble and Debian Bookworm: every key of ``package.xml`` must resolve.
2. ``colcon build``: the session's workspace (``colcon_workspace``).
3. ``colcon test --return-code-on-test-failure`` in that workspace, on a selection of tests
   (``make test`` runs the whole suite itself): the ones that start the workspace's installed
   executables.
4. ``ros2 launch`` of the drive to its end: ``test/nodes/test_ros2_cli.py``, on the same
   workspace and the real ``ros2`` the shared kit builds.

The test reads the steps from the README, so the README cannot drift from what is run.
"""

import os
from pathlib import Path
import re
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.xdist_group('colcon')


def _readme_steps() -> list[str]:
    text = (ROOT / 'README.md').read_text()
    section = text.split('## With a real ROS 2 Jazzy install', 1)[1].split('\n## ', 1)[0]
    block = re.search(r'```sh\n(.*?)```', section, re.S)[1]
    return [line.strip() for line in block.splitlines() if line.strip()]


def test_the_readme_names_the_steps_this_test_runs():
    steps = _readme_steps()
    assert any(re.search(r'rosdep install --from-paths src -y --ignore-src$', s) for s in steps)
    assert 'colcon build && source install/setup.bash' in steps
    assert any(s.startswith('colcon test ') and '--return-code-on-test-failure' in s
               for s in steps)
    assert 'ros2 launch imdrive_sensorless drive.launch.py' in steps


def test_rosdep_resolves_every_key_for_noble_and_bookworm(shared_tool):
    check = shared_tool('rosdep-check') / 'check.sh'
    if not check.is_file():
        pytest.skip(f'no rosdep-check at {check.parent}')
    rosdep = shutil.which('rosdep', path=os.pathsep.join([str(Path(sys.executable).parent),
                                                          os.environ.get('PATH', '')]))
    assert rosdep, "rosdep is not installed: it is a test extra (pip install '.[test]')"
    env = dict(os.environ, PATH=os.pathsep.join([str(Path(rosdep).parent),
                                                 os.environ.get('PATH', '')]))
    # a machine before `colcon build`: with --ignore-src, rosdep takes a package found on these
    # paths as there (the venv's rclpy would be), and would not show its key resolved
    for var in ('AMENT_PREFIX_PATH', 'ROS_PACKAGE_PATH', 'COLCON_PREFIX_PATH'):
        env.pop(var, None)
    res = subprocess.run(['bash', str(check), str(ROOT), 'ubuntu:noble', 'debian:bookworm'],
                         env=env, capture_output=True, text=True, timeout=300)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out
    assert 'Cannot locate rosdep definition' not in out
    for os_name in ('ubuntu:noble', 'debian:bookworm'):
        assert f'== rosdep install --simulate, {os_name}' in out
    # the ROS packages come from the ROS apt repository, mcap through its pip key
    assert 'apt-get install -y ros-jazzy-rclpy' in out
    assert re.search(r'pip3? install -U mcap-ros2-support', out) or \
        _installed('mcap_ros2'), out


def _installed(module: str) -> bool:
    import importlib.util
    return importlib.util.find_spec(module) is not None


@pytest.mark.ros
@pytest.mark.slow
def test_colcon_test_passes_in_the_workspace(colcon_workspace):
    """``colcon test`` runs node tests against the workspace's executables (lib/<pkg>/)."""
    colcon = Path(sys.executable).with_name('colcon')
    selection = 'test_help_prints_usage or test_bad_params_files'
    res = subprocess.run([str(colcon), 'test', '--return-code-on-test-failure',
                          '--event-handlers', 'console_direct+', '--pytest-args', '-k',
                          selection, 'test/nodes/test_node_cli.py'], cwd=colcon_workspace,
                         capture_output=True, text=True, timeout=900)
    out = res.stdout + res.stderr
    assert res.returncode == 0, out[-4000:]
    assert re.search(r'(\d+) passed', out) and int(re.search(r'(\d+) passed', out)[1]) >= 5
    assert ' failed' not in out and 'FileNotFoundError' not in out
