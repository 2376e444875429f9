"""Damaged and odd bags through the reader and the three bag CLIs: a line, never a traceback."""

import json
from pathlib import Path
import shutil
import struct
import subprocess

from imdrive_sensorless.bag.reader import BagError, read_bag
from imdrive_sensorless.bag.replay import EstimatorSpec, load_replay, replay
from imdrive_sensorless.bag.writer import BagWriter
from imdrive_sensorless.cli.executables import executable
from imdrive_sensorless.config import load_scenario
import numpy as np
import pytest
import yaml

CURRENTS = '/plant/phase_currents'


def _copy(bag: Path, dst: Path) -> Path:
    shutil.copytree(bag, dst)
    return dst


def _meta(d: Path, edit) -> None:
    p = d / 'metadata.yaml'
    data = yaml.safe_load(p.read_text())
    p.write_text(yaml.safe_dump(edit(data)))


def _info(data):
    return data['rosbag2_bagfile_information']


def _rewrite(src: Path, dst: Path, edit, drop=()) -> Path:
    """Write the bag again, ``edit(topic, index, log_time, payload) -> [(log_time, payload)]``."""
    bag = read_bag(src)
    with BagWriter(dst) as w:
        for name, td in bag.topics.items():
            if name in drop:
                continue
            w.add_topic(name, td.msgtype)
            for j, (t, p) in enumerate(zip(td.log_times, td.payloads)):
                for t2, p2 in edit(name, j, t, p):
                    w.write(name, p2, t2)
    return dst


def _stamp(payload: bytes, ns: int) -> bytes:
    b = bytearray(payload)
    b[4:12] = struct.pack('<iI', ns // 10**9, ns % 10**9)
    return bytes(b)


def _cli(*args, timeout=300):
    exe, *rest = args
    r = subprocess.run([str(executable(exe)), *map(str, rest)], capture_output=True, text=True,
                       timeout=timeout)
    out = r.stdout + r.stderr
    assert 'Traceback' not in out, out[-3000:]
    return r.returncode, out


@pytest.mark.parametrize('edit, word', [
    (lambda m: {'rosbag2_bagfile_information': [1, 2]}, 'is list, not a mapping'),
    (lambda m: {'rosbag2_bagfile_information': 'x'}, 'is str, not a mapping'),
    (lambda m: (_info(m).update(topics_with_message_count='x'), m)[1], 'not a list'),
    (lambda m: (_info(m).update(relative_file_paths='bag_0.mcap'), m)[1],
     'not a list of file names'),
])
def test_odd_metadata_is_a_warning_and_the_files_are_read(sim_bag, tmp_path, edit, word):
    _, bag, _ = sim_bag
    d = _copy(bag, tmp_path / 'b')
    _meta(d, edit)
    r = read_bag(d)
    assert any(word in w for w in r.warnings), r.warnings
    assert r.topics[CURRENTS].count == read_bag(bag).topics[CURRENTS].count
    code, out = _cli('imdrive-bag', 'info', d)
    assert code == 0 and word in out


def test_a_file_path_outside_the_bag_is_refused(sim_bag, tmp_path):
    _, bag, _ = sim_bag
    d = _copy(bag, tmp_path / 'b')
    _meta(d, lambda m: (_info(m).update(relative_file_paths=['../../etc/x.mcap']), m)[1])
    with pytest.raises(BagError, match='outside the bag directory'):
        read_bag(d)
    code, out = _cli('imdrive-replay', d, '--out', tmp_path / 'o', '--no-plot')
    assert code == 2 and 'outside the bag directory' in out


def test_a_flipped_bit_loses_one_chunk_only_and_repair_keeps_the_rest(sim_bag, tmp_path):
    _, bag, _ = sim_bag
    small = _rewrite(bag, tmp_path / 'chunks', lambda n, j, t, p: [(t, p)])
    # several chunks: rewrite with a small chunk size
    shutil.rmtree(small)
    src = read_bag(bag)
    with BagWriter(small, chunk_size=64 * 1024) as w:
        for name, td in src.topics.items():
            w.add_topic(name, td.msgtype)
        for name, td in src.topics.items():
            for t, p in zip(td.log_times, td.payloads):
                w.write(name, p, t)
    total = sum(t.count for t in read_bag(small).topics.values())
    f = next(small.glob('*.mcap'))
    from mcap.reader import make_reader
    with open(f, 'rb') as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert len(chunks) > 4
    mid = chunks[len(chunks) // 2]                   # a bit in the middle chunk's records
    data = bytearray(f.read_bytes())
    data[mid.chunk_start_offset + mid.chunk_length // 2] ^= 0x40
    f.write_bytes(bytes(data))
    r = read_bag(small)
    kept = sum(t.count for t in r.topics.values())
    assert not r.complete and 0.8 * total < kept < total
    msg = next(w for w in r.warnings if 'damaged chunk' in w)
    lost = int(msg.split(' messages lost')[0].split('; ')[-1])
    assert kept + lost == total                                   # every loss is counted
    code, out = _cli('imdrive-bag', 'repair', small, tmp_path / 'clean')
    assert code == 0, out
    clean = read_bag(tmp_path / 'clean')
    assert clean.complete and sum(t.count for t in clean.topics.values()) == kept


def test_a_cut_bag_and_an_empty_encoder_give_lines_not_tracebacks(sim_bag, tmp_path):
    _, bag, _ = sim_bag
    d = _copy(bag, tmp_path / 'cut')
    f = next(d.glob('*.mcap'))
    f.write_bytes(f.read_bytes()[:f.stat().st_size // 10])
    for args in (('imdrive-bag', 'info', d),
                 ('imdrive-replay', d, '--out', tmp_path / 'o', '--no-plot'),
                 ('imdrive-identify', d, '--out', tmp_path / 'id.yaml', '--no-plot')):
        code, out = _cli(*args)
        assert code in (0, 1, 2), out
    noenc = _rewrite(bag, tmp_path / 'noenc', lambda n, j, t, p: [] if n == '/plant/encoder'
                     else [(t, p)])
    code, out = _cli('imdrive-replay', noenc, '--out', tmp_path / 'o2', '--no-plot')
    assert code == 0, out
    code, out = _cli('imdrive-identify', noenc, '--out', tmp_path / 'id.yaml', '--no-plot')
    assert code == 2 and 'encoder' in out and not (tmp_path / 'id.yaml').exists()


def test_stamps_far_away_duplicated_or_reversed_are_reported(sim_bag, tmp_path):
    sc_path, bag, _ = sim_bag

    def edit(name, j, t, p):
        if name != CURRENTS:
            return [(t, p)]
        if j == 5000:                             # logged at 2^62 ns, stamped 68 years ahead
            return [(2**62, _stamp(p, (2**31 - 1) * 10**9))]
        if j == 6000:                                            # a duplicate, another value
            q = bytearray(p)
            q[-24:-16] = struct.pack('<d', 3.0)
            return [(t, p), (t, bytes(q))]
        if j == 7000:                                            # two samples swapped
            return []
        if j == 7001:
            return [(t, p), (t, cur[7000])]
        return [(t, p)]
    cur = read_bag(bag).topics[CURRENTS].payloads
    odd = _rewrite(bag, tmp_path / 'odd', edit)
    d = load_replay(odd)
    text = ' | '.join(d.warnings)
    assert 'stamped far outside the recording' in text
    assert 'duplicated sample stamp(s), 1 with different values' in text
    assert 'currents: 1 stamp(s) go backwards' in text
    assert len(d.k) > 8000
    code, out = _cli('imdrive-replay', odd, '--out', tmp_path / 'o', '--no-plot')
    assert code == 0 and 'far outside' in out
    code, out = _cli('imdrive-replay', bag, '--sample-period', '1e-12', '--out',
                     tmp_path / 'o', '--no-plot')
    assert code == 2 and 'sample period' in out


def test_a_bag_that_joined_a_running_loop_replays_with_a_flying_start(sim_bag, tmp_path):
    sc_path, bag, res = sim_bag
    n_cut = 7000                                                 # 40 rad/s by then
    late = _rewrite(bag, tmp_path / 'late', lambda n, j, t, p: [] if j < n_cut else [(t, p)])
    d = load_replay(late)
    assert d.k[0] == n_cut and any('flying start' in w for w in d.warnings)
    sc = load_scenario(sc_path)
    r = replay(d, sc.estimator_config, [EstimatorSpec('dkf', 'dkf', {})])['dkf']
    tail = slice(-300, None)                      # the last 25 ms (the search took ~700)
    assert np.max(np.abs(r.w_mech[tail] - d.w_true[tail])) < 3.0


def test_identify_refuses_bad_pole_pairs_and_a_failed_fit(sim_bag, tmp_path):
    _, bag, _ = sim_bag
    for n_p in ('0', '-3', '100'):
        code, out = _cli('imdrive-identify', bag, '--pole-pairs', n_p, '--out',
                         tmp_path / 'id.yaml', '--no-plot')
        assert code == 2 and '--pole-pairs' in out
    code, out = _cli('imdrive-identify', bag, '--pole-pairs', '1', '--out',
                     tmp_path / 'id.yaml', '--report', tmp_path / 'id.json', '--no-plot')
    assert code == 1 and 'fit failed' in out and not (tmp_path / 'id.yaml').exists()
    assert json.loads((tmp_path / 'id.json').read_text())['failed']


def test_reversed_stamps_and_a_wrong_sample_period_are_refused_at_once(sim_bag, tmp_path):
    # every current stamped in reverse order: refused before the fit, which would take minutes
    _, bag, _ = sim_bag
    cur = read_bag(bag).topics[CURRENTS]
    stamps = [struct.unpack_from('<iI', p, 4) for p in cur.payloads]
    n = len(stamps)

    def edit(name, j, t, p):
        if name != CURRENTS:
            return [(t, p)]
        sec, nsec = stamps[n - 1 - j]
        return [(t, _stamp(p, sec * 10**9 + nsec))]
    rev = _rewrite(bag, tmp_path / 'reversed', edit)
    for exe in ('imdrive-identify', 'imdrive-replay'):
        code, out = _cli(exe, rev, '--out', tmp_path / ('x.yaml' if 'identify' in exe else 'o'),
                         '--no-plot')
        assert code == 2 and 'stamps go backwards: not a recording in time order' in out, out
        assert 'RuntimeWarning' not in out, out
    # 12 kHz stamps read at 1 kHz: eleven of twelve samples clash with another
    code, out = _cli('imdrive-identify', bag, '--sample-period', '0.001', '--out',
                     tmp_path / 'p.yaml', '--no-plot')
    assert code == 2 and 'the period does not match the stamps' in out, out
    assert 'their spacing: 8.333e-05 s' in out and not (tmp_path / 'p.yaml').exists()
