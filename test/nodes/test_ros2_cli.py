"""
The real ``ros2`` CLI on this package, as a ROS 2 user drives it.

The package is built with colcon into a temporary workspace and sourced over a real ``ros2``:
the one on PATH, else the one the shared kit builds on this venv (``$IMDRIVE_ROS2_TOOLS``, or
``shared/ros2-tools`` beside this tree or beside the repository it was cloned from; built
into the venv's ``ros2-tools-build``, a second build takes under a second). Without either
the module is skipped, saying so. Then: ``ros2 launch`` of the drive in its three forms (to
the end, and stopped by Ctrl-C as a terminal sends it), and on a running namespaced drive
``ros2 node list``, ``ros2 param get/set/describe/dump`` (the dump then loaded by a new
node), ``ros2 topic hz``, ``ros2 service call`` and ``ros2 lifecycle``.
"""

import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import threading
import time

import pytest

from ros_harness import LOOP_SCENARIO

PKG = 'imdrive_sensorless'


SHORT = """
name: launch-short
description: a short step for the launch tests
duration_s: 0.5
speed_reference: [[0.0, 0.0], [0.2, 0.0], [0.2, 20.0], [0.5, 20.0]]
estimator:
  overrides: {q_flux: 2.0e-2}
"""
# what a clean stop never prints
BAD = ('process has died', 'terminate called', '[FATAL]', 'Traceback', 'KeyboardInterrupt')

pytestmark = [pytest.mark.ros, pytest.mark.xdist_group('colcon')]


def _sourced(env: dict, *scripts: Path) -> dict:
    """Return ``env`` after sourcing colcon setup scripts (``set +u``: they fail under -u)."""
    for script in scripts:
        assert script.is_file(), f'no {script}'
    line = '; '.join(f'. "{s}"' for s in scripts)
    out = subprocess.run(['bash', '-c', f'set +u; {line}; env -0'], env=env,
                         capture_output=True, check=True).stdout
    return dict(item.split('=', 1) for item in out.decode().split('\0') if '=' in item)


def _ros2_env(kit: Path) -> dict:
    env = dict(os.environ, AMENT_PREFIX_PATH=os.environ.get('AMENT_PREFIX_PATH', sys.prefix),
               VIRTUAL_ENV=sys.prefix)
    if shutil.which('ros2'):
        return env
    if not (kit / 'build.sh').is_file():
        pytest.skip(f'no ros2 on PATH and no ros2-tools kit at {kit} (set IMDRIVE_ROS2_TOOLS)')
    prefix = Path(sys.prefix) / 'ros2-tools-build'
    res = subprocess.run(['bash', str(kit / 'build.sh'), str(prefix)], env=env,
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return _sourced(env, Path(res.stdout.strip().splitlines()[-1]))


@pytest.fixture(scope='module')
def ros(colcon_workspace, shared_tool):
    """
    Return ``(env, workspace)``: a real ros2 and this package built and sourced.

    A ``ros2 daemon`` runs for the module, as it does for a ROS user: the CLI calls ask it for
    the graph it has been discovering all along, instead of each discovering it anew in a
    spin time of its own (and missing a node when the drive takes both cores).
    """
    kit = Path(os.environ.get('IMDRIVE_ROS2_TOOLS') or shared_tool('ros2-tools'))
    # setup.bash comes from colcon-bash, which the kit installs: a workspace built before the
    # kit (this run's first colcon build, in a fresh venv) has the POSIX setup.sh only
    install = colcon_workspace / 'install'
    setup = install / 'setup.bash' if (install / 'setup.bash').is_file() else install / 'setup.sh'
    env = _sourced(_ros2_env(kit), setup)
    (colcon_workspace / 'short.yaml').write_text(SHORT)
    (colcon_workspace / 'long.yaml').write_text(LOOP_SCENARIO)
    ros = env, colcon_workspace
    _run(ros, 'daemon', 'start')
    try:
        yield ros
    finally:
        _run(ros, 'daemon', 'stop', check=False)


def _run(ros, *args, timeout=60.0, check=True):
    env, ws = ros
    res = subprocess.run(['ros2', *args], cwd=ws, env=env, capture_output=True, text=True,
                         timeout=timeout)
    if check:
        assert res.returncode == 0, f'ros2 {" ".join(args)}:\n{res.stdout}\n{res.stderr}'
    return res.stdout + res.stderr


class _Launch:
    """``ros2 launch`` in a session of its own (a terminal's process group), output collected."""

    def __init__(self, ros, *args):
        env, ws = ros
        self.proc = subprocess.Popen(['ros2', 'launch', PKG, *args], cwd=ws, env=env,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line)

    @property
    def text(self) -> str:
        return ''.join(self.lines)

    def wait_for(self, needle: str, timeout: float = 90.0) -> None:
        end = time.monotonic() + timeout
        while needle not in self.text:
            assert self.proc.poll() is None and time.monotonic() < end, \
                f'no {needle!r} in:\n{self.text[-4000:]}'
            time.sleep(0.05)

    def ctrl_c(self) -> int:
        """SIGINT to the whole process group, as a terminal's Ctrl-C; the exit status."""
        os.killpg(self.proc.pid, signal.SIGINT)
        return self.wait()

    def wait(self, timeout: float = 120.0) -> int:
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'ros2 launch still running after {timeout} s:\n'
                                 f'{self.text[-4000:]}') from None
        self._reader.join(timeout=10)
        return rc

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def _clean(text: str, processes: int) -> None:
    assert text.count('process has finished cleanly') == processes, text[-4000:]
    for bad in BAD:
        assert bad not in text, f'{bad!r} in:\n{text[-4000:]}'


@pytest.mark.parametrize('launch_file, processes, extra', [
    ('drive.launch.py', 3, ()), ('drive.launch.xml', 3, ()), ('drive.launch.yaml', 3, ()),
    ('drive_composed.launch.py', 1, ()), ('drive_composed.launch.py', 1, ('mode:=realtime',))])
def test_launch_runs_the_scenario_to_its_end(ros, launch_file, processes, extra):
    run = _Launch(ros, launch_file, f'scenario:={ros[1] / "short.yaml"}', 'estimator:=dkf',
                  *extra)
    try:
        assert run.wait() == 0, run.text[-4000:]
    finally:
        run.kill()
    assert 'scenario complete at sample 6000' in run.text
    assert 'estimator configured: dkf + tls' in run.text
    if extra:                                     # paced to the wall clock, misses counted
        assert 'real time at 1x:' in run.text and 'deadline misses in 6000 samples' in run.text
    _clean(run.text, processes)


@pytest.mark.parametrize('launch_file, processes', [('drive.launch.py', 3),
                                                    ('drive_composed.launch.py', 1)])
def test_ctrl_c_stops_every_node_cleanly(ros, launch_file, processes):
    run = _Launch(ros, launch_file)                       # the demo scenario: 4 s, ~45 s here
    try:
        run.wait_for('starting')
        time.sleep(1.0)
        assert run.ctrl_c() == 0, run.text[-4000:]
    finally:
        run.kill()
    _clean(run.text, processes)


@pytest.fixture(scope='module')
def drive(ros):
    """Run a namespaced drive, recorded, for longer than the CLI calls below take."""
    bag = ros[1] / 'cli_bag'
    run = _Launch(ros, 'drive.launch.py', 'namespace:=/drive1', 'record:=true', f'bag:={bag}',
                  f'scenario:={ros[1] / "long.yaml"}', 'publish_clock:=false')
    try:
        run.wait_for('starting')
        _wait_for_nodes(ros, {'/drive1/plant', '/drive1/estimator', '/drive1/controller'})
        yield run
    finally:
        if run.proc.poll() is None:
            run.ctrl_c()
        run.kill()
    _clean(run.text, 4)
    assert (bag / 'metadata.yaml').is_file()             # the recorder finished its bag


def _wait_for_nodes(ros, names: set, timeout_s: float = 30.0) -> None:
    """Wait until the daemon has discovered ``names`` (DDS discovery, not the drive)."""
    end = time.monotonic() + timeout_s
    while True:
        seen = set(_run(ros, 'node', 'list').split())
        if names <= seen or time.monotonic() > end:
            break
        time.sleep(0.5)
    assert names <= seen, seen


def test_node_list_shows_the_namespaced_drive(ros, drive):
    names = _run(ros, 'node', 'list').split()
    assert {'/drive1/plant', '/drive1/estimator', '/drive1/controller'} <= set(names), names


def test_param_get_set_describe(ros, drive):
    node = '/drive1/estimator'

    def param(*args):
        return _run(ros, 'param', *args[:1], node, *args[1:])

    assert 'Double value is: 0.02' in param('get', 'q_flux')
    assert 'Set parameter successful' in param('set', 'q_flux', '0.03')
    assert 'Double value is: 0.03' in param('get', 'q_flux')
    refused = param('set', 'q_flux', '-1.0')
    assert 'Setting parameter failed' in refused and 'q_flux' in refused
    assert 'Double value is: 0.03' in param('get', 'q_flux')
    described = param('describe', 'kind')
    assert 'Read only: true' not in described and 'structural' in described, described
    refused = param('set', 'kind', 'ekf')
    assert 'Setting parameter failed' in refused and 'unconfigured' in refused, refused
    clock = _run(ros, 'param', 'get', '/drive1/plant', 'publish_clock')
    assert 'Boolean value is: False' in clock, clock


def test_param_dump_loads_into_a_new_node(ros, drive):
    env, ws = ros
    dump = _run(ros, 'param', 'dump', '/drive1/estimator')
    assert re.search(r'q_flux: 0\.0[23]', dump), dump
    path = ws / 'estimator_dump.yaml'
    # a second estimator, in another namespace, from the dump (re-keyed to its name)
    path.write_text(dump.replace('/drive1/estimator:', '/reloaded/estimator:'))
    proc = subprocess.Popen(['ros2', 'run', PKG, 'estimator_node', '--ros-args', '-r',
                             '__ns:=/reloaded', '--params-file', str(path)],
                            cwd=ws, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out = ''
        end = time.monotonic() + 60
        while ': active' not in out and time.monotonic() < end and proc.poll() is None:
            out += proc.stdout.readline()
        assert ': active' in out, out
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        rest = proc.communicate(timeout=30)[0]
    assert proc.returncode == 0, out + rest


def test_topic_hz_of_the_currents(ros, drive):
    env, ws = ros
    res = subprocess.run(['timeout', '-s', 'INT', '20', 'ros2', 'topic', 'hz',
                          '/drive1/plant/phase_currents', '--window', '200'],
                         cwd=ws, env=env, capture_output=True, text=True, timeout=60)
    rates = [float(r) for r in re.findall(r'average rate: ([0-9.]+)', res.stdout)]
    assert rates and all(r > 50.0 for r in rates), res.stdout + res.stderr


def test_service_call_reset_fault(ros, drive):
    out = _run(ros, 'service', 'call', '/drive1/plant/reset_fault', 'std_srvs/srv/Trigger',
               timeout=60)
    assert 'success=False' in out and 'no fault latched' in out, out


def test_lifecycle_transitions(ros, drive):
    # last in the module: it takes the drive's controller and estimator through their states
    def lifecycle(verb, *args):
        return _run(ros, 'lifecycle', verb, *args)

    assert {'/drive1/plant', '/drive1/estimator', '/drive1/controller'} <= set(
        lifecycle('nodes').split())
    assert 'active [3]' in lifecycle('get', '/drive1/controller')
    assert 'deactivate' in lifecycle('list', '/drive1/controller')
    assert 'Transitioning successful' in lifecycle('set', '/drive1/controller', 'deactivate')
    assert 'inactive [2]' in lifecycle('get', '/drive1/controller')
    drive.wait_for('the controller left the active state (deactivating)', 30.0)
    assert 'Transitioning successful' in lifecycle('set', '/drive1/controller', 'activate')
    drive.wait_for('commands are back', 60.0)
    # the estimator's kind, changed without restarting the process
    for transition in ('deactivate', 'cleanup'):
        assert 'Transitioning successful' in lifecycle('set', '/drive1/estimator', transition)
    assert 'Set parameter successful' in _run(ros, 'param', 'set', '/drive1/estimator', 'kind',
                                              'ekf')
    for transition in ('configure', 'activate'):
        assert 'Transitioning successful' in lifecycle('set', '/drive1/estimator', transition)
    drive.wait_for('estimator configured: ekf + tls', 30.0)
    assert 'active [3]' in lifecycle('get', '/drive1/estimator')
