"""
Property-based fuzzing (hypothesis) of what reads untrusted input.

The CDR decoders, the bag reader on mutated MCAP files, the YAML loaders (scenarios, fault
files, params files) and the loop's pairing: thousands of generated cases, and the only
exception that may come out is the documented one (``CdrError``, ``BagError``, ``ValueError``).
"""

import math
from pathlib import Path
import tempfile

from hypothesis import given, HealthCheck, settings, strategies as st
from imdrive_sensorless.bag import cdr
from imdrive_sensorless.bag.reader import BagError, read_bag
from imdrive_sensorless.bag.writer import BagWriter
from imdrive_sensorless.config import load_yaml, parse_yaml
from imdrive_sensorless.core.protocol import EventLog, SamplePairing
from imdrive_sensorless.core.sim.fault_sim import faults_from_data
from imdrive_sensorless.core.sim.scenario import Scenario
from imdrive_sensorless.wire import codec
from imdrive_sensorless.wire.topics import JOINT_STATE, VECTOR3_STAMPED
import pytest

V3 = codec.Vector3StampedCodec('stator_abc')
JS = codec.JointStateCodec('', ['rotor'])
GOOD_V3 = V3.encode(123_456_789, 1.0, -0.5, -0.5)
GOOD_JS = JS.encode(987_654_321, (0.1,), (40.0,), (1.5,))
FAST = settings(max_examples=2000, deadline=None)


def _mutate(data: bytes, edits) -> bytes:
    b = bytearray(data)
    for kind, pos, val in edits:
        if not b:
            break
        p = pos % len(b)
        if kind == 0:
            b[p] ^= val or 1
        elif kind == 1:
            del b[p:]
        else:
            b[p:p] = bytes([val])
    return bytes(b)


EDITS = st.lists(st.tuples(st.integers(0, 2), st.integers(0, 10**7), st.integers(0, 255)),
                 min_size=1, max_size=6)


@FAST
@given(st.one_of(st.binary(max_size=200), EDITS.map(lambda e: _mutate(GOOD_V3, e))))
def test_vector3_decoders_raise_only_cdr_errors(data):
    for fn in (codec.vector3_stamped_values, lambda d: cdr.decode_vector3_stamped([d])):
        try:
            fn(data)
        except codec.CdrError:
            pass


@FAST
@given(st.one_of(st.binary(max_size=300), EDITS.map(lambda e: _mutate(GOOD_JS, e))))
def test_joint_state_decoders_raise_only_cdr_errors(data):
    for fn in (codec.joint_state_values, lambda d: cdr.decode_joint_state([d])):
        try:
            fn(data)
        except codec.CdrError:
            pass


@pytest.fixture(scope='module')
def small_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp('fuzzbag') / 'bag'
    with BagWriter(d, chunk_size=2048) as w:
        w.add_topic('/plant/phase_currents', VECTOR3_STAMPED)
        w.add_topic('/plant/encoder', JOINT_STATE)
        for k in range(300):
            t = k * 83_333
            w.write('/plant/phase_currents', V3.encode(t, 0.1 * k, 0.0, -0.1 * k), t)
            w.write('/plant/encoder', JS.encode(t, (0.0,), (1.0,), (0.0,)), t)
    return d


@settings(max_examples=400, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(EDITS)
def test_bag_reader_on_mutated_files_raises_only_bag_errors(small_bag, edits):
    mcap = next(small_bag.glob('*.mcap')).read_bytes()
    meta = (small_bag / 'metadata.yaml').read_bytes()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / 'bag'
        d.mkdir()
        (d / 'bag_0.mcap').write_bytes(_mutate(mcap, edits))
        (d / 'metadata.yaml').write_bytes(_mutate(meta, edits[:1]) if edits[0][0] == 2
                                          else meta)
        try:
            r = read_bag(d)
        except BagError:
            return
        total = sum(t.count for t in r.topics.values())
        assert total <= 600
        if total < 600:                                 # a loss is never silent
            assert r.warnings


YAMLISH = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6),
              st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.sampled_from(
                                ['name', 'duration_s', 'speed_reference', 'load', 'plant',
                                 'estimator', 'controller', 'windows', 'seed', 'faults',
                                 'kind', 'at_s', 'topic', 'samples', 'steps', 'mode',
                                 'overrides', 'deviations', 'R_s', 'value', 'offset']),
                                inner, max_size=5)),
    max_leaves=20)


@FAST
@given(YAMLISH)
def test_scenario_and_fault_loaders_raise_only_value_errors(data):
    for fn in (lambda d: Scenario.from_mapping(d, where='fuzz'), faults_from_data):
        try:
            fn(data)
        except ValueError:
            pass


@FAST
@given(st.text(max_size=200))
def test_yaml_text_parses_or_raises_value_error(text):
    try:
        parse_yaml(text)
    except ValueError:
        pass


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_yaml_files_load_or_raise_value_error(raw):
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / 'x.yaml'
        p.write_bytes(raw)
        try:
            load_yaml(p)
        except ValueError:
            pass


@FAST
@given(st.lists(st.tuples(st.integers(-50, 10**13), st.sampled_from(['i', 'u']),
                          st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                    st.just(1.0))), max_size=60))
def test_pairing_never_goes_back_and_never_raises(messages):
    sync = SamplePairing(('i', 'u'), EventLog('fuzz'))
    last = -1
    for k, key, v in messages:
        slot = sync.put(k, key, v)
        if slot is not None:
            assert set(slot) == {'i', 'u'}
            assert sync.last > last or sync.gate.reanchored
            last = sync.last
    assert all(isinstance(n, int) and n > 0 for n in sync.log.counts.values())
    assert not math.isnan(sync.last)


def test_a_sample_stamped_before_the_loop_starts_is_rejected():
    # the property above's case: a NaN and a value at sample -1 must not make a sample before 0
    sync = SamplePairing(('i', 'u'), EventLog('fuzz'))
    assert sync.put(-1, 'u', math.inf) is None and sync.put(-1, 'i', 0.0) is None
    assert sync.log.counts and sync.last == -1
    assert sync.put(0, 'u', 1.0) is None and sync.put(0, 'i', 0.0) == {'i': 0.0, 'u': 1.0}
