"""Two namespaced drives on one graph: each its own loop, equal to its own imdrive-sim run."""

import subprocess
import time

from imdrive_sensorless.bag.reader import read_bag
from imdrive_sensorless.bag.replay import drive_remap, load_replay
from imdrive_sensorless.cli.executables import executable
from imdrive_sensorless.config import load_scenario
from imdrive_sensorless.core.sim.closed_loop import simulate
from imdrive_sensorless.wire.codec import vector3_stamped_values
from imdrive_sensorless.wire.stamps import sample_of_ns
import numpy as np
import pytest

from ros_harness import Probe, start, stop, T_S

pytestmark = pytest.mark.ros

DRIVES = {'drive1': ('rdkf', 'true'), 'drive2': ('dkf', 'false')}   # kind, publish_clock


def test_two_drives_in_one_domain(tmp_path, short_scenario):
    sc = f'scenario:={short_scenario}'
    probes = {ns: Probe(name=f'probe_{ns}', namespace=f'/{ns}',
                        topics=('speed', 'flux', 'truth', 'currents')) for ns in DRIVES}
    bag = tmp_path / 'drives_bag'
    # one recorder for both drives, started first: it finds each drive as its nodes appear
    recorder = subprocess.Popen([str(executable('imdrive-record')), '--out', str(bag),
                                 '--all-drives', '--quiet'], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True)
    procs = []
    n = int(round(load_scenario(short_scenario).duration_s * 12000))
    try:
        for ns, (kind, _) in DRIVES.items():
            remap = ('-r', f'__ns:=/{ns}')
            procs += [start('estimator_node', *remap, '-p', sc, '-p', f'kind:={kind}',
                            log=tmp_path / f'{ns}-estimator.log'),
                      start('controller_node', *remap, '-p', sc,
                            log=tmp_path / f'{ns}-controller.log')]
        for ns, probe in probes.items():
            assert probe.wait_for_publishers({'estimator/speed': 1, 'estimator/rotor_flux': 1},
                                             timeout=60.0), ns
        for ns, (_, clock) in DRIVES.items():
            # the currents' readers: estimator, controller, probe and the recorder
            procs.append(start('plant_node', '-r', f'__ns:=/{ns}', '-p', sc,
                               '-p', 'wait_for_subscribers:=4', '-p', 'exit_when_done:=true',
                               '-p', 'command_timeout_s:=30.0', '-p', f'publish_clock:={clock}',
                               log=tmp_path / f'{ns}-plant.log'))
        # both probes spun in turns, 20 ms each: a reader left alone while its drive runs
        # falls behind the writers' history and loses samples
        end = time.monotonic() + 300.0
        clock_writers = 0        # counted while the drives run: a plant leaves at its end
        while time.monotonic() < end and not all(
                n in p.speed and n in p.truth for p in probes.values()):
            for p in probes.values():
                p.ex.spin_until_future_complete(p._never, timeout_sec=0.02)
            clock_writers = max(clock_writers, probes['drive1'].node.count_publishers('/clock'))
        names = {st.name for p in probes.values() for arr in p.diagnostics for st in arr.status}
        plant_codes = [p.wait(timeout=60) for p in procs[4:]]
    finally:
        codes = stop(*procs, recorder)
        for p in probes.values():
            p.close()
    logs = {p.stem: p.read_text()[-2000:] for p in tmp_path.glob('*.log')}
    recorded = recorder.stdout.read()
    assert plant_codes == [0, 0] and codes == [0] * 7, (logs, recorded)
    assert 'recording the drive /drive1' in recorded and 'recording the drive /drive2' in recorded
    contents = read_bag(bag)
    for ns in DRIVES:                                  # each drive's samples, all of them
        payloads = contents.topics[f'/{ns}/plant/phase_currents'].payloads
        got = {sample_of_ns(t, T_S): i_a
               for t, i_a, _, _ in map(vector3_stamped_values, payloads)}
        assert set(range(n + 1)) <= set(got), (ns, len(got))
        assert all(got[k] == probes[ns].currents[k][0] for k in range(n + 1)), ns
    assert '/clock' in contents.topics and '/plant/phase_currents' not in contents.topics
    # what imdrive-replay --drive /drive2 reads: that drive's samples and truth
    drive2 = load_replay(bag, drive_remap('/drive2'), cache=False)
    ks = np.array(sorted(set(drive2.k.tolist()) & set(probes['drive2'].truth)))
    assert len(ks) >= n
    at = np.searchsorted(drive2.k, ks)
    assert np.array_equal(drive2.w_true[at], [probes['drive2'].truth[k] for k in ks])
    assert clock_writers == 1                          # only drive1's plant publishes /clock
    assert {'drive1/plant', 'drive2/plant', 'drive1/estimator', 'drive2/controller'} <= names
    scenario = load_scenario(short_scenario)
    for ns, (kind, _) in DRIVES.items():
        probe = probes[ns]
        ref = simulate(scenario, kind, 'sensorless')
        ks = np.array(sorted(set(range(1, n + 1)) & set(probe.speed) & set(probe.truth)))
        assert len(ks) > 0.9 * n, ns
        w_ros = np.array([probe.speed[k] for k in ks])
        w_true = np.array([probe.truth[k] for k in ks])
        assert np.max(np.abs(w_ros - ref.w_est[ks - 1])) < 1e-9, ns
        assert np.max(np.abs(w_true - ref.w_mech[ks - 1])) < 1e-9, ns
