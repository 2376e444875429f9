"""
The drive and the sweep across hosts: network namespaces joined by veth pairs (``netns.py``).

The plant runs on one host, the estimator, controller and recorder on another, over real DDS
(UDP, discovery over the subnet): the bag holds imdrive-sim's numbers. A Dask scheduler on one
host and a worker on each of two others run a sweep whose rows equal the local backend's.
Skipped, with the reason, where the machine does not permit network namespaces.
"""

from pathlib import Path
import subprocess
import time

from imdrive_sensorless.bag.reader import read_bag
from imdrive_sensorless.bag.replay import load_replay
from imdrive_sensorless.cli import sweep
from imdrive_sensorless.cli.executables import executable
from imdrive_sensorless.config import load_scenario
from imdrive_sensorless.core.sim.closed_loop import simulate
from imdrive_sensorless.wire import topics as T
from imdrive_sensorless.wire.codec import joint_state_values
from imdrive_sensorless.wire.stamps import sample_of_ns
from netns import Lan, Unavailable
import numpy as np
import pytest
from ros_harness import stop, T_S

pytestmark = pytest.mark.ros


def _lan(n: int) -> Lan:
    try:
        return Lan(n)
    except Unavailable as err:
        pytest.skip(f'no network namespaces on this machine: {err}')


def _log_s(text: str, marker: str) -> float:
    line = next(line for line in text.splitlines() if marker in line)
    return float(line.split('[')[2].split(']')[0])


# what the recorder must have matched before sample 0: the plant waits for its own readers,
# but the estimator's and controller's writers match the recorder pair by pair (a run that
# started without this lost the first 2272 samples of /estimator/speed over the link)
_RECORDER_NEEDS = {'/' + t.name for t in (T.VOLTAGE_COMMAND, T.ESTIMATED_SPEED, T.ESTIMATED_FLUX,
                                          T.ESTIMATED_CURRENT)}


def _recorder_matched(log: Path) -> set:
    """Return the topics the recorder's log last said it matched every publisher of."""
    said = 'matched every publisher of:'
    lines = [ln for ln in log.read_text().splitlines() if said in ln] if log.is_file() else []
    return set(lines[-1].split(said)[1].split()) if lines else set()


def split_drive(lan: Lan, scenario: Path, out: Path) -> dict:
    """
    Run the plant on host 0 and estimator, controller and recorder on host 1; return the logs.

    Lockstep, RDKF + TLS; the plant starts once the recorder has matched the estimator's and
    controller's writers, and waits for its three readers (and a long command timeout: a stall
    only delays the run). ``out / 'bag'`` is the recording.
    """
    sc = f'scenario:={scenario}'
    logs = {}

    def node(host: int, name: str, *cmd: str):
        logs[name] = out / f'{name}.log'
        return lan.run(host, [str(executable(cmd[0])), *cmd[1:]],
                       stdout=open(logs[name], 'w'), stderr=subprocess.STDOUT)

    others = [node(1, 'estimator', 'estimator_node', '--ros-args', '-p', sc, '-p', 'kind:=rdkf'),
              node(1, 'controller', 'controller_node', '--ros-args', '-p', sc),
              node(1, 'recorder', 'imdrive-record', '--out', str(out / 'bag'), '--quiet')]
    try:
        end = time.monotonic() + 120.0
        while time.monotonic() < end and not _RECORDER_NEEDS <= _recorder_matched(
                logs['recorder']):
            time.sleep(0.2)
        assert _RECORDER_NEEDS <= _recorder_matched(logs['recorder']), \
            logs['recorder'].read_text()
        plant = node(0, 'plant', 'plant_node', '--ros-args', '-p', sc,
                     '-p', 'wait_for_subscribers:=3', '-p', 'exit_when_done:=true',
                     '-p', 'command_timeout_s:=30.0')
        plant_code = plant.wait(timeout=600)
    finally:
        codes = stop(*others)
    text = {k: p.read_text() for k, p in logs.items()}
    assert plant_code == 0 and codes == [0, 0, 0], text
    return text


def test_a_drive_split_across_two_hosts_gives_the_numbers_of_imdrive_sim(tmp_path,
                                                                         short_scenario):
    with _lan(2) as lan:
        logs = split_drive(lan, short_scenario, tmp_path)
    n = int(round(load_scenario(short_scenario).duration_s * 12000))
    speeds = read_bag(tmp_path / 'bag').topics['/estimator/speed'].payloads
    w = {sample_of_ns(t, T_S): vel[0] for t, _, vel, _ in map(joint_state_values, speeds)}
    assert set(range(n + 1)) <= set(w)                   # every sample, across the link
    ref = simulate(load_scenario(short_scenario), 'rdkf', 'sensorless')
    ks = np.arange(1, n + 1)
    assert np.max(np.abs(np.array([w[k] for k in ks]) - ref.w_est[ks - 1])) < 1e-9
    d = load_replay(tmp_path / 'bag', cache=False)
    at = np.searchsorted(d.k, ks)
    assert np.max(np.abs(d.w_true[at] - ref.w_mech[ks - 1])) < 1e-9
    wall = _log_s(logs['plant'], 'scenario complete') - _log_s(logs['plant'], 'starting')
    assert wall > 0
    print(f'two hosts, lockstep: RTF {n * T_S / wall:.3f}')


SHORT = """
name: sweep-short
duration_s: 0.3
speed_reference: [[0.0, 0.0], [0.1, 0.0], [0.1, 30.0], [0.3, 30.0]]
estimator: {overrides: {q_flux: 2.0e-2}}
"""

SPEC = """
name: hosts-test
scenarios: [{scenario}]
estimators: {{rdkf: rdkf, mras: mras}}
parameters:
  plant.R_s: [-0.2, 0.2]
  plant.R_r: {{uniform: [-0.3, 0.3]}}
draws: 2
seeds: [0]
batch_size: 1
"""


def _wait_for(path: Path, text: str, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if path.is_file() and text in path.read_text():
            return True
        time.sleep(0.2)
    return False


def test_a_dask_sweep_across_three_hosts_gives_the_rows_of_the_local_backend(tmp_path):
    pq = pytest.importorskip('pyarrow.parquet')
    pytest.importorskip('distributed')
    (tmp_path / 'short.yaml').write_text(SHORT)
    spec = tmp_path / 'spec.yaml'
    spec.write_text(SPEC.format(scenario=tmp_path / 'short.yaml'))
    assert sweep.main([str(spec), '--out', str(tmp_path / 'local')]) == 0
    dask = str(executable('dask'))
    with _lan(3) as lan:
        address = f'tcp://{lan.addr(0)}:8786'
        logs = {name: tmp_path / f'{name}.log' for name in ('scheduler', 'w1', 'w2', 'sweep')}

        def run(host, name, *cmd):
            return lan.run(host, list(cmd), stdout=open(logs[name], 'w'), stderr=subprocess.STDOUT)

        run(0, 'scheduler', dask, 'scheduler', '--host', lan.addr(0), '--port', '8786',
            '--no-dashboard')
        assert _wait_for(logs['scheduler'], 'Scheduler at', 60.0), logs['scheduler'].read_text()
        for host in (1, 2):
            run(host, f'w{host}', dask, 'worker', address, '--host', lan.addr(host),
                '--nthreads', '1', '--nworkers', '1', '--no-dashboard')
        for host in (1, 2):
            assert _wait_for(logs[f'w{host}'], 'Registered to', 120.0), \
                logs[f'w{host}'].read_text()
        client = run(0, 'sweep', str(executable('imdrive-sweep')), str(spec), '--out',
                     str(tmp_path / 'dask'), '--backend', 'dask', '--scheduler', address)
        assert client.wait(timeout=600) == 0, logs['sweep'].read_text()
    assert '(2 workers)' in logs['sweep'].read_text()
    workers = {line.split('Start worker at:')[1].split()[0]
               for name in ('w1', 'w2') for line in logs[name].read_text().splitlines()
               if 'Start worker at:' in line}
    assert {w.split('//')[1].rsplit(':', 1)[0] for w in workers} == {lan.addr(1), lan.addr(2)}

    def rows(out):
        return pq.read_table(out / 'runs.parquet').drop_columns(['batch_wall_s']).to_pylist()
    assert rows(tmp_path / 'dask') == rows(tmp_path / 'local')
