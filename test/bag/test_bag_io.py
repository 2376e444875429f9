"""Bags written here are read by rosbags; rosbags' bags replay here; bad files are reported."""

import subprocess
import sys

from imdrive_sensorless.bag.reader import BagError, read_bag
from imdrive_sensorless.bag.replay import EstimatorSpec, load_replay, replay
from imdrive_sensorless.config import load_scenario
import numpy as np
import pytest
import yaml


def _replay_dkf(bag, sc_path):
    sc = load_scenario(sc_path)
    d = load_replay(bag)
    return d, replay(d, sc.estimator_config, [EstimatorSpec('dkf', 'dkf', {})])['dkf']


def test_replay_reproduces_the_in_process_run(sim_bag):
    sc_path, bag, res = sim_bag
    d, r = _replay_dkf(bag, sc_path)
    assert len(d.k) == len(res.t_s) + 1 and not d.warnings
    assert np.max(np.abs(r.w_mech[1:] - res.w_est)) < 1e-9
    # the bag stores phase currents: the abc <-> alpha-beta round trip costs a few ulp
    assert np.max(np.abs(r.psi[1:] - res.psi_est)) < 1e-10
    assert r.metrics['truth_in_bag'] and r.metrics['speed_error_rms_rad_s'] < 5.0


def test_the_compiled_chunk_scan_reads_what_mcaps_reader_reads(sim_bag, tmp_path):
    # record by record against mcap's own reader (which parses the chunks in Python), on the
    # sim bag and on a rewrite of it in 4 kB chunks (many chunks, messages cut at their edges)
    from mcap.reader import make_reader
    from imdrive_sensorless.bag.chunk_scan import scan_chunk
    from imdrive_sensorless.bag.writer import BagWriter
    _, bag, _ = sim_bag
    small = tmp_path / 'small'
    src = read_bag(bag)
    with BagWriter(small, chunk_size=4096) as w:
        for name, td in src.topics.items():
            w.add_topic(name, td.msgtype)
        for name, td in src.topics.items():
            for t, p in zip(td.log_times[:500], td.payloads[:500]):
                w.write(name, p, t)
    for b in (bag, small):
        ours = read_bag(b)
        theirs: dict = {}
        for f in sorted(b.glob('*.mcap')):
            with open(f, 'rb') as fh:
                for _, channel, message in make_reader(fh).iter_messages(log_time_order=False):
                    got = theirs.setdefault(channel.topic, ([], []))
                    got[0].append(message.data)
                    got[1].append(message.log_time)
        assert set(theirs) == set(ours.topics) and ours.complete
        for name, (payloads, times) in theirs.items():
            assert ours.topics[name].payloads == payloads, name
            assert ours.topics[name].log_times == times, name
    # a record running past the end of the buffer stops the walk at its start
    data = np.frombuffer(b'\x05' + (30).to_bytes(8, 'little') + bytes(30), np.uint8)
    assert scan_chunk(data)[5] == len(data)
    assert scan_chunk(data[:-1])[5] == 0 and len(scan_chunk(data[:-1])[0]) == 0


def test_rosbags_reads_every_message_with_equal_values(sim_bag):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    _, bag, res = sim_bag
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    ours = read_bag(bag)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        assert counts == {t.name: t.count for t in ours.topics.values()}
        assert sum(counts.values()) == meta['message_count']
        conns = [c for c in r.connections if c.topic == '/estimator/speed']
        w = np.array([r.deserialize(raw, c.msgtype).velocity[0]
                      for c, _, raw in r.messages(connections=conns)])
    assert np.array_equal(w[1:], res.w_est)


def test_a_bag_written_by_rosbags_replays(sim_bag, tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    sc_path, bag, _ = sim_bag
    src = read_bag(bag)
    out = tmp_path / 'by_rosbags'
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        from rosbags.typesys import get_typestore, Stores
        ts = get_typestore(Stores.ROS2_JAZZY)
        for name in ('/plant/phase_currents', '/plant/applied_voltage', '/plant/encoder'):
            td = src.topics[name]
            c = w.add_connection(name, td.msgtype, typestore=ts)
            for raw, t in zip(td.payloads, td.log_times):
                w.write(c, t, raw)
    _, r0 = _replay_dkf(bag, sc_path)
    d, r = _replay_dkf(out, sc_path)
    assert d.w_true is None and not r.metrics['truth_in_bag']
    assert np.max(np.abs(r.w_mech - r0.w_mech)) < 1e-12


def _copy_mcap(bag, tmp_path, name='x'):
    dst = tmp_path / name
    dst.mkdir()
    src = next(bag.glob('*.mcap'))
    return dst, src.read_bytes()


def test_missing_and_mistyped_topics_are_named(sim_bag, tmp_path):
    _, bag, _ = sim_bag
    with pytest.raises(BagError, match=r'missing topic\(s\): /nope(.|\n)*/plant/encoder'):
        load_replay(bag, remap={'/plant/phase_currents': '/nope'})
    with pytest.raises(BagError, match='wrong type: /plant/truth/rotor is sensor_msgs/msg/'
                                       'JointState, expected geometry_msgs'):
        load_replay(bag, remap={'/plant/phase_currents': '/plant/truth/rotor'})


def test_damaged_files_give_errors_or_partial_reads_with_warnings(sim_bag, tmp_path):
    _, bag, _ = sim_bag
    whole = read_bag(bag)
    n_all = sum(t.count for t in whole.topics.values())
    # no metadata.yaml: read the .mcap, warn
    d, data = _copy_mcap(bag, tmp_path, 'nometa')
    (d / 'x_0.mcap').write_bytes(data)
    r = read_bag(d)
    assert any('no metadata.yaml' in w for w in r.warnings) and r.complete
    assert sum(t.count for t in r.topics.values()) == n_all
    # truncated at 60 %: the chunks before the cut, a warning saying where it stopped
    d, data = _copy_mcap(bag, tmp_path, 'cut')
    (d / 'x_0.mcap').write_bytes(data[:int(0.6 * len(data))])
    r = read_bag(d)
    kept = sum(t.count for t in r.topics.values())
    assert not r.complete and 0 < kept < n_all
    assert any('read stopped at byte' in w for w in r.warnings)
    # corrupt bytes in the middle: the CRC catches them
    d, data = _copy_mcap(bag, tmp_path, 'corrupt')
    bad = bytearray(data)
    for frac in (0.3, 0.5, 0.7):
        at = int(frac * len(bad))
        bad[at:at + 16] = bytes(16)
    (d / 'x_0.mcap').write_bytes(bytes(bad))
    r = read_bag(d)
    assert not r.complete and sum(t.count for t in r.topics.values()) < n_all
    assert any('damaged chunk(s) skipped' in w or 'read stopped at byte' in w
               for w in r.warnings)
    # empty file, not an MCAP file, missing path, empty directory
    d = tmp_path / 'empty'
    d.mkdir()
    (d / 'e.mcap').write_bytes(b'')
    with pytest.raises(BagError, match='empty file'):
        read_bag(d)
    (d / 'e.mcap').write_bytes(b'hello world, not a bag')
    with pytest.raises(BagError, match='not an MCAP file'):
        read_bag(d)
    with pytest.raises(BagError, match='no such bag'):
        read_bag(tmp_path / 'absent')
    from imdrive_sensorless.bag.writer import BagWriter
    with BagWriter(tmp_path / 'nomsgs') as w:                    # a valid bag, no messages
        w.add_topic('/plant/phase_currents', 'geometry_msgs/msg/Vector3Stamped')
    with pytest.raises(BagError, match=r'missing topic\(s\): /plant/applied_voltage'):
        load_replay(tmp_path / 'nomsgs')
    with BagWriter(tmp_path / 'empty3') as w:
        for name, typ in (('/plant/phase_currents', 'geometry_msgs/msg/Vector3Stamped'),
                          ('/plant/applied_voltage', 'geometry_msgs/msg/Vector3Stamped'),
                          ('/plant/encoder', 'sensor_msgs/msg/JointState')):
            w.add_topic(name, typ)
    with pytest.raises(BagError, match='has 0 message'):
        load_replay(tmp_path / 'empty3')
    (tmp_path / 'nothing').mkdir()
    with pytest.raises(BagError, match='no .mcap file'):
        read_bag(tmp_path / 'nothing')


def test_metadata_count_mismatch_is_reported(sim_bag, tmp_path):
    _, bag, _ = sim_bag
    d, data = _copy_mcap(bag, tmp_path, 'meta')
    (d / 'x_0.mcap').write_bytes(data)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    info['relative_file_paths'] = ['x_0.mcap']
    info['topics_with_message_count'][0]['message_count'] += 5
    (d / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    r = read_bag(d)
    assert any('metadata.yaml says' in w for w in r.warnings)


def test_replay_cli_outputs_and_errors(sim_bag, tmp_path):
    sc_path, bag, _ = sim_bag
    exe = [sys.executable, '-m', 'imdrive_sensorless.cli.replay']
    out = tmp_path / 'out'
    p = subprocess.run(exe + [str(bag), '--estimator', 'dkf', '--estimator', 'dkf=dkf-rs30',
                              '--set', 'dkf-rs30:R_s=+30%', '--scenario', str(sc_path),
                              '--out', str(out), '--bag-out', str(tmp_path / 'withest')],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert 'dkf-rs30' in p.stdout
    import json
    doc = json.loads((out / 'metrics.json').read_text())
    assert doc['estimators']['dkf-rs30']['settings'] == {'R_s': '+30%'}
    assert (out / 'replay.png').stat().st_size > 10000 and (out / 'estimates.csv').is_file()
    added = read_bag(tmp_path / 'withest')
    assert added.topics['/replay/dkf/speed'].count == doc['samples']
    p = subprocess.run(exe + [str(tmp_path / 'absent'), '--out', str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and 'no such bag' in p.stderr and 'Traceback' not in p.stderr
    p = subprocess.run(exe + [str(bag), '--set', 'zz:R_s=1', '--out', str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "no estimator labelled 'zz'" in p.stderr


def test_replay_runs_a_preset_beside_its_kind(sim_bag, tmp_path):
    from imdrive_sensorless.config import resolve_estimator
    _, bag, _ = sim_bag
    out = tmp_path / 'out'
    p = subprocess.run([sys.executable, '-m', 'imdrive_sensorless.cli.replay', str(bag),
                        '--estimator', 'ekf', '--estimator', 'ekf-tuned', '--out', str(out),
                        '--no-plot'], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    import json
    est = json.loads((out / 'metrics.json').read_text())['estimators']
    assert est['ekf-tuned']['kind'] == 'ekf' and est['ekf']['settings'] == {}
    assert est['ekf-tuned']['settings'] == resolve_estimator('ekf-tuned')[1]
    assert 'ekf-tuned' in p.stdout


def test_the_replay_cache_is_used_only_for_the_unchanged_bag(sim_bag, tmp_path):
    import os
    import shutil
    from imdrive_sensorless.bag.replay_cache import cache_path
    _, src, _ = sim_bag
    bag = tmp_path / 'bag'
    shutil.copytree(src, bag, ignore=shutil.ignore_patterns('*.npz'))
    first = load_replay(bag)
    assert not first.cached and cache_path(bag).is_file()
    again = load_replay(bag)
    assert again.cached and again.warnings == first.warnings
    for n in ('k', 't', 'u', 'i', 'w_encoder', 'theta_encoder', 'w_true', 'psi_true'):
        assert np.array_equal(getattr(first, n), getattr(again, n), equal_nan=True), n
    assert not load_replay(bag, T_s=first.T_s).cached            # other options, other key
    # a changed file is read again: the same size, one byte flipped, a new modification time
    f = next(bag.glob('*.mcap'))
    data = bytearray(f.read_bytes())
    data[-100] ^= 0x01                                            # in the summary section
    f.write_bytes(bytes(data))
    os.utime(f, ns=(f.stat().st_atime_ns, f.stat().st_mtime_ns + 1))
    assert not load_replay(bag).cached
    # a cache that cannot be written (here: a directory in its place, which even root cannot
    # replace) leaves the bag read each time, without an error and without a stray file
    cache_path(bag).unlink()
    cache_path(bag).mkdir()
    assert not load_replay(bag).cached and not load_replay(bag).cached
    assert sorted(p.name for p in bag.iterdir() if 'cache' in p.name) == [cache_path(bag).name]
