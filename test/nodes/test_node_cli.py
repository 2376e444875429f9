"""The node executables as a user meets them: --help, bad params files, namespaces, sim time."""

from pathlib import Path
import re
import subprocess

import pytest
from rclpy.parameter_client import AsyncParameterClient

from ros_harness import call, executable, params_ready, Probe, start, stop

pytestmark = pytest.mark.ros
CONFIG = Path(__file__).resolve().parents[2] / 'config'
EXECUTABLES = ('plant_node', 'estimator_node', 'controller_node', 'imdrive-stack')


def _run(exe, *args, timeout=30):
    return subprocess.run([str(executable(exe)), *args], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize('exe', EXECUTABLES)
def test_help_prints_usage_and_exits(exe):
    r = _run(exe, '--help')
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith('usage:') and 'parameters' in r.stdout
    assert 'sample_period_s' in r.stdout


@pytest.mark.parametrize('body, words', [
    ('/**/estimator:\n  ros__parameters:\n    q_fluxx: 0.01\n', ['unknown parameter', 'q_fluxx']),
    ('controller:\n  ros__parameters:\n    feedback: sensored\n', ['no section', 'controller']),
    ('estimator: [1, 2\n', ['cannot']),
    ('\x00\x01garbage: : :\n', ['cannot']),
])
def test_bad_params_files_are_one_line_and_exit_2(tmp_path, body, words):
    f = tmp_path / 'bad.yaml'
    f.write_text(body)
    r = _run('estimator_node', '--ros-args', '--params-file', str(f))
    out = r.stdout + r.stderr
    assert r.returncode == 2, out
    assert 'Traceback' not in out
    for w in words:
        assert w in out, out


def test_plant_refuses_sim_time():
    r = _run('plant_node', '--ros-args', '-p', 'use_sim_time:=true')
    assert r.returncode == 2 and 'use_sim_time' in r.stdout and 'Traceback' not in r.stdout


def test_namespaced_loop_reads_its_params_files_and_runs_on_sim_time(tmp_path, short_scenario):
    ns = ['-r', '__ns:=/drive1']
    files = {n: ['--params-file', str(CONFIG / f'{n}.yaml')]
             for n in ('plant', 'estimator', 'controller')}
    sc = ['-p', f'scenario:={short_scenario}']
    sim = ['-p', 'use_sim_time:=true']
    # the probe also takes the currents, so that the plant (wait_for_subscribers:=3) starts
    # only once it has matched the probe: the probe then hears the run from its first samples
    probe = Probe('ns_probe', topics=('truth', 'speed', 'currents'), namespace='/drive1')
    est = start('estimator_node', *files['estimator'], *sc, *sim, *ns,
                log=tmp_path / 'estimator.log')
    ctl = start('controller_node', *files['controller'], *sc, *sim, *ns,
                log=tmp_path / 'controller.log')
    procs = [est, ctl]
    try:
        client = AsyncParameterClient(probe.node, '/drive1/estimator')
        params_ready(probe, client)
        q, st = call(probe, client.get_parameters(['q_flux', 'use_sim_time'])).values
        assert q.double_value == pytest.approx(0.02) and st.bool_value     # the file's value
        assert probe.wait_for_publishers({'estimator/speed': 1}, 30.0)
        plant = start('plant_node', *files['plant'], *sc, '-p', 'duration_s:=0.3', '-p',
                      'wait_for_subscribers:=3', *ns,
                      log=tmp_path / 'plant.log')
        procs.append(plant)
        assert probe.spin_until(lambda: len(probe.truth) > 3000 and len(probe.speed) > 3000,
                                120.0)
        # the diagnostics carry the namespace (drives share /diagnostics)
        assert probe.spin_until(lambda: len(probe.diag_values('drive1/estimator')) >= 2, 5.0)
        names = {st.name for arr in probe.diagnostics for st in arr.status}
        assert {'drive1/plant', 'drive1/estimator', 'drive1/controller'} <= names
    finally:
        codes = stop(*procs)
        probe.close()
    assert codes == [0] * len(codes)


def test_the_loop_profile_is_used_unless_the_user_set_one(tmp_path):
    import xml.etree.ElementTree as ET
    from imdrive_sensorless.nodes.spin import use_loop_profile
    env = {}
    path = use_loop_profile(env)
    assert env == {'FASTRTPS_DEFAULT_PROFILES_FILE': path}
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    writer = ET.parse(path).getroot().find('p:data_writer', ns)
    assert writer.get('is_default_profile') == 'true'
    hb = writer.find('p:times/p:heartbeatPeriod', ns)
    assert (hb.findtext('p:sec', None, ns), hb.findtext('p:nanosec', None, ns)) == (
        '0', '50000000')
    for own in ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/x.xml'},
                {'FASTDDS_DEFAULT_PROFILES_FILE': '/x.xml'},
                {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}):
        before = dict(own)
        assert use_loop_profile(own) is None and own == before
    # a node process says which profile it loaded
    log = tmp_path / 'plant.log'
    p = start('plant_node', log=log)
    try:
        probe = Probe('profile_probe', topics=())
        probe.spin_until(lambda: 'heartbeats' in log.read_text(), 20.0)
        probe.close()
    finally:
        assert stop(p) == [0]
    # (the source tree's file, or the installed copy under colcon test)
    used = re.search(r'Fast DDS writers: 50 ms heartbeats \((.+)\)', log.read_text())
    assert used and Path(used.group(1)).read_bytes() == Path(path).read_bytes()
