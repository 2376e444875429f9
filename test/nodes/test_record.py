"""imdrive-record over real DDS: clean stop writes the counts; after SIGKILL the data is there."""

import signal

from geometry_msgs.msg import Vector3Stamped
from imdrive_sensorless.bag.cdr import decode_vector3_stamped
from imdrive_sensorless.bag.reader import read_bag
from imdrive_sensorless.nodes.messaging import LOOP_QOS, stamp_of, vector3
import numpy as np
import pytest
from rclpy.duration import Duration
from ros_harness import executable, Probe, T_S
import yaml

pytestmark = pytest.mark.ros


def _flushed(out) -> int:
    try:
        meta = yaml.safe_load((out / 'metadata.yaml').read_text())
        return meta['rosbag2_bagfile_information']['message_count']
    except (OSError, TypeError, KeyError, yaml.YAMLError):
        return 0


def _record(tmp_path, name, n, stop_signal, k0=0, samples=None):
    import subprocess
    probe = Probe(f'rec_probe_{name}', topics=())
    pub = probe.node.create_publisher(Vector3Stamped, 'plant/phase_currents', LOOP_QOS)
    out = tmp_path / name
    log = open(tmp_path / f'{name}.log', 'w')
    proc = subprocess.Popen([str(executable('imdrive-record')), '--out', str(out), '--quiet',
                             '--topic', 'plant/phase_currents', '--flush-s', '0.2'],
                            stdout=log, stderr=subprocess.STDOUT)
    try:
        assert probe.spin_until(lambda: pub.get_subscription_count() >= 1, 30.0)
        probe.spin_until(lambda: False, 0.5)
        for k in (range(k0, k0 + n) if samples is None else samples):
            pub.publish(vector3(stamp_of(k, T_S), 'stator_abc', float(k), -float(k), 0.0))
            if k % 200 == 0:
                probe.ex.spin_once(timeout_sec=0.0)
        # every sample acknowledged by the recorder (reliable QoS: a lost one is repaired at
        # Fast DDS's heartbeat, up to 3 s later; a fixed wait raced that once), then flushed
        assert pub.wait_for_all_acked(Duration(seconds=60))
        if stop_signal == signal.SIGKILL:
            # killed once the provisional metadata counts every sample: the claim is that what
            # was flushed survives the kill (under suite load the recorder's first flush with
            # the samples came more than 1 s after the last acknowledgement once)
            assert probe.spin_until(lambda: _flushed(out) >= n, 60.0), _flushed(out)
        else:
            probe.spin_until(lambda: False, 1.0)
        proc.send_signal(stop_signal)
        code = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        probe.close()
        log.close()
    return out, code, (tmp_path / f'{name}.log').read_text()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_sigint_or_sigterm_finishes_the_bag_with_true_counts(tmp_path, sig):
    out, code, log = _record(tmp_path, 'clean', 3000, sig)
    assert code == 0, log
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['message_count'] == 3000
    assert meta['custom_data']['lost_messages'] == '0'
    bag = read_bag(out)
    assert bag.complete and not bag.warnings
    d = decode_vector3_stamped(bag.topics['/plant/phase_currents'].payloads)
    assert np.array_equal(d.values[:, 0], np.arange(3000.0))
    from rosbags.highlevel import AnyReader
    with AnyReader([out]) as r:
        assert sum(c.msgcount for c in r.connections) == 3000


def test_after_sigkill_the_flushed_data_opens_everywhere(tmp_path):
    out, code, log = _record(tmp_path, 'killed', 2000, signal.SIGKILL)
    assert code == -signal.SIGKILL
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())   # provisional, at a flush
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['rosbag2_bagfile_information']['topics_with_message_count']}
    assert counts['/plant/phase_currents'] == 2000
    bag = read_bag(out)                                          # ends in a valid tail
    assert bag.topics['/plant/phase_currents'].count == 2000     # flushed before the kill
    from rosbags.highlevel import AnyReader                      # opens the killed bag too
    with AnyReader([out]) as r:
        assert {c.topic: c.msgcount for c in r.connections}['/plant/phase_currents'] == 2000
    # and imdrive-bag repair rewrites it as a clean bag with true counts
    import subprocess
    p = subprocess.run([str(executable('imdrive-bag')), 'repair', str(out),
                        str(tmp_path / 'clean')], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    clean = read_bag(tmp_path / 'clean')
    assert clean.complete and not clean.warnings
    meta = yaml.safe_load((tmp_path / 'clean' / 'metadata.yaml').read_text())
    assert meta['rosbag2_bagfile_information']['message_count'] == 2000


def test_a_late_start_is_no_stamp_gap_but_a_gap_is(tmp_path):
    out, code, log = _record(tmp_path, 'late', 1000, signal.SIGINT, k0=50_000)
    assert code == 0, log
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['custom_data']['stamp_gaps'] == '0'


def test_gaps_are_counted_against_the_topics_own_period(tmp_path):
    # a topic decimated by 120 (as plant/truth/* with truth_every_n=120) with two messages
    # missing: 2 gaps, not the 119 samples between every two messages
    ks = [120 * j for j in range(200) if j not in (50, 120)]
    out, code, log = _record(tmp_path, 'decimated', len(ks), signal.SIGINT, samples=ks)
    assert code == 0, log
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['custom_data']['stamp_gaps'] == '2', meta['custom_data']


def test_what_the_readers_acknowledged_is_written_even_if_never_delivered(tmp_path):
    # the recorder is never spun: every sample is acknowledged into its reader's queue and
    # none reaches a callback (an executor that is slow or missed an event, at the end of the
    # run); finishing the bag takes them from the queue, in order, also after the context has
    # been shut down (SIGINT/SIGTERM do that before the node is destroyed)
    import rclpy
    from imdrive_sensorless.nodes.recorder import Recorder, RecordSettings
    probe = Probe('rec_probe_queued', topics=())
    pub = probe.node.create_publisher(Vector3Stamped, 'plant/phase_currents', LOOP_QOS)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    out = tmp_path / 'queued'
    try:
        rec = Recorder(RecordSettings(out=str(out), topics=('plant/phase_currents',),
                                      quiet=True), context=ctx)
        # both sides matched: a volatile reader loses what came before its own side did
        sub = next(s for s in rec.subscriptions if s.topic_name == '/plant/phase_currents')
        assert probe.spin_until(lambda: pub.get_subscription_count() >= 1
                                and sub.get_publisher_count() >= 1, 30.0)
        for k in range(500):
            pub.publish(vector3(stamp_of(k, T_S), 'stator_abc', float(k), -float(k), 0.0))
        assert pub.wait_for_all_acked(Duration(seconds=60))
        ctx.shutdown()
        rec.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
        probe.close()
    assert rec.late == 500
    bag = read_bag(out)
    assert bag.complete and not bag.warnings
    d = decode_vector3_stamped(bag.topics['/plant/phase_currents'].payloads)
    assert np.array_equal(d.values[:, 0], np.arange(500.0))


@pytest.mark.parametrize('args, msg', [(('--drive', 'drive1'), 'start it with /'),
                                       (('--drive', '/d1', '--all-drives'), 'not both'),
                                       (('--topic', 'x', '--all-drives'), 'not several')])
def test_what_to_record_is_checked(tmp_path, capsys, args, msg):
    from imdrive_sensorless.cli.record import main
    assert main(['--out', str(tmp_path / 'bag'), *args]) == 2
    assert msg in capsys.readouterr().err
    assert not (tmp_path / 'bag').exists()
