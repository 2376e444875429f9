"""The loop's rules (core.protocol), offline: stamps, pairing, commands, references, NaN inputs."""

import math

from imdrive_sensorless.core.control.controller import ControllerConfig
from imdrive_sensorless.core.drive.plant import DrivePlant, PlantConfig
from imdrive_sensorless.core.protocol import (CommandGate, ControllerLoop, EventLog, PlantLoop,
                                              SamplePairing, StampGate)
import numpy as np
import pytest

NAN = float('nan')


def test_pairing_pairs_by_sample_and_drops_the_stale():
    sync = SamplePairing(('i', 'u'), EventLog('t'), limit=3)
    assert sync.put(5, 'i', 1.0) is None
    assert sync.put(6, 'u', 2.0) is None                 # another sample: kept apart
    assert sync.put(5, 'u', 3.0) == {'i': 1.0, 'u': 3.0}
    assert sync.put(4, 'i', 0.0) is None and sync.log.counts['past'] == 1
    assert sync.put(7, 'i', 4.0) is None
    assert sync.put(7, 'u', 5.0) == {'i': 4.0, 'u': 5.0}
    assert sync.dropped == 1 and not sync.slots          # 6 never completed: dropped at 7
    for k in range(10, 15):
        sync.put(k, 'i', float(k))
    assert sorted(sync.slots) == [12, 13, 14] and sync.dropped == 3
    with pytest.raises(KeyError, match='psi'):
        sync.put(20, 'psi', 1.0)


def test_a_stamp_far_ahead_is_rejected_and_does_not_move_now():
    log = EventLog('t')
    sync = SamplePairing(('i', 'u'), log)
    for k in range(100):
        assert sync.put(k, 'i', 1.0) is None
        if k == 50:                                     # one message from 2e9 s ahead
            assert sync.put(k + 24_000_000_000_000, 'i', 9.0) is None
        assert sync.put(k, 'u', 2.0) == {'i': 1.0, 'u': 2.0}
    assert log.counts == {'future': 1}
    assert sync.last == 99
    assert [e.level for e in log.drain()] == ['warn']    # logged once, with its sample


def test_duplicates_conflicts_and_a_nan_replaced_by_the_real_value():
    log = EventLog('t')
    sync = SamplePairing(('i', 'u', 'w'), log)
    sync.put(1, 'i', 1.0)
    sync.put(1, 'i', 1.0)                                # duplicate
    sync.put(1, 'i', 3.0)                                # duplicate with another value
    sync.put(1, 'u', NAN)                                # a NaN first ...
    sync.put(1, 'u', 2.0)                                # ... replaced by the real one
    slot = sync.put(1, 'w', 5.0)
    assert slot == {'i': 1.0, 'u': 2.0, 'w': 5.0}
    assert log.counts == {'duplicate': 1, 'conflict': 1, 'nonfinite': 1}


def test_nan_samples_stamped_far_ahead_never_reanchor():
    log = EventLog('t')
    sync = SamplePairing(('i', 'u'), log)
    for k in range(100):
        sync.put(k, 'i', 1.0)
        assert sync.put(k, 'u', 2.0) is not None
    for k in range(150, 350):                           # 200 NaN pairs, 50 samples ahead
        assert sync.put(k, 'i', NAN) is None and sync.put(k, 'u', NAN) is None
    assert sync.gate.reanchored == 0 and log.counts == {'future': 400}
    sync.put(100, 'i', 1.0)
    assert sync.put(100, 'u', 2.0) == {'i': 1.0, 'u': 2.0}   # the real loop goes on


def test_a_consistent_new_time_line_reanchors():
    # a plant restarted from 0: its samples are "past" until `confirm` successive ones came
    log = EventLog('t')
    sync = SamplePairing(('i',), log, confirm=24)
    for k in range(5000, 5100):
        assert sync.put(k, 'i', 1.0) is not None
    taken = [k for k in range(0, 40) if sync.put(k, 'i', 1.0) is not None]
    assert taken == list(range(23, 40))
    assert any('re-anchored' in e.text for e in log.drain())


def test_forged_samples_of_one_stream_never_reanchor_a_reader_of_two():
    # a burst of 500 consecutive currents stamped 5000 samples back, between two real samples:
    # without a voltage for any of them, and with the real line going on, no new time line
    log = EventLog('t')
    sync = SamplePairing(('i', 'u'), log)
    for k in range(6000, 6100):
        sync.put(k, 'i', 1.0)
        assert sync.put(k, 'u', 2.0) is not None
    for k in range(1000, 1500):
        assert sync.put(k, 'i', 9.0) is None
    sync.put(6100, 'i', 1.0)
    assert sync.put(6100, 'u', 2.0) == {'i': 1.0, 'u': 2.0}
    assert sync.gate.reanchored == 0 and log.counts == {'past': 500}
    # both streams forged, interleaved with the real line: each real sample starts the count
    # again, so a forger has to outrun the loop's own samples by `confirm` complete samples
    for j in range(200):
        sync.put(1500 + j, 'i', 9.0)
        sync.put(1500 + j, 'u', 9.0)
        if j % 10 == 9:
            k = 6101 + j // 10
            sync.put(k, 'i', 1.0)
            assert sync.put(k, 'u', 2.0) is not None
    assert sync.gate.reanchored == 0
    # a real new line (a plant restarted from 0, the old line gone) still re-anchors
    taken = [k for k in range(0, 40) if sync.put(k, 'i', 1.0) is None
             and sync.put(k, 'u', 2.0) is not None]
    assert sync.gate.reanchored == 1 and taken == list(range(24, 40))   # 23 re-anchors it


def test_stamp_gate_rejects_bad_settings():
    with pytest.raises(ValueError, match='max_gap'):
        StampGate(max_gap=0)


def test_command_gate_reasons():
    g = CommandGate(325.0)
    assert g.check(10, 10, 1 + 1j) is None
    assert g.check(9, 10, 1 + 1j) == 'stale'
    assert g.check(11, 10, 1 + 1j) == 'future'
    assert g.check(10, 10, complex(NAN, 0.0)) == 'nonfinite'
    assert g.check(10, 10, 400.0 + 0j) == 'out of range'


def test_plant_treats_a_rejected_command_as_missing():
    loop = PlantLoop(DrivePlant(PlantConfig(), np.random.default_rng(0)), timeout_s=1.0)
    loop.start(0.0)
    assert loop.command(0, 10.0 + 0j, 0.0) == 1 and loop.k == 1
    for j in range(2000):                                # NaN commands: never applied
        assert loop.command(1, complex(NAN, NAN), 0.1) == 0
    assert loop.k == 1 and loop.log.counts['nonfinite'] == 2000
    assert loop.tick(0.5) == 0                           # not yet timed out
    assert loop.tick(1.2) == 1 and loop.inverter_off     # missing: inverter off, one step
    assert loop.u_applied == 0j
    assert loop.command(2, 5.0 + 0j, 1.25) == 1 and not loop.inverter_off
    texts = [e.text for e in loop.log.drain()]
    assert any('nonfinite' in t for t in texts) and any('inverter off' in t for t in texts)


def test_realtime_plant_paces_each_sample_and_counts_the_commands_past_their_deadline():
    T = PlantConfig().T_s
    loop = PlantLoop(DrivePlant(PlantConfig(), np.random.default_rng(0)), mode='realtime',
                     realtime_factor=1.0)
    ref = DrivePlant(PlantConfig(), np.random.default_rng(0))
    loop.start(100.0)
    assert loop.due == 100.0                             # sample 0 goes out at the start
    # the command for k comes 0.5 T after sample k went out: in time, the next one is due
    # one period after the last
    for k in range(5):
        assert loop.command(k, 5.0 + 0j, loop.due + 0.5 * T) == 1
        assert loop.due == pytest.approx(100.0 + (k + 1) * T, abs=1e-12)
    assert loop.deadline_misses == 0
    # the command for 5 comes 3 periods after sample 5 went out: a miss, 2 T late; applied
    # all the same, and the schedule restarts from it
    late_at = loop.due + 3 * T
    assert loop.command(5, 5.0 + 0j, late_at) == 1 and loop.k == 6
    assert loop.deadline_misses == 1
    assert loop.worst_lateness_s == pytest.approx(2 * T, rel=1e-9)
    assert loop.due == late_at
    assert loop.command(6, 5.0 + 0j, late_at + 0.9 * T) == 1 and loop.deadline_misses == 1
    assert loop.log.counts['deadline missed'] == 1
    # the numbers are lockstep's: the same commands give the same plant
    for _ in range(7):
        ref.step(5.0 + 0j)
    assert loop.plant.sample.i_s == ref.sample.i_s
    # at half real time a period is 2 T of wall time
    slow = PlantLoop(DrivePlant(PlantConfig(), np.random.default_rng(0)), mode='realtime',
                     realtime_factor=0.5)
    slow.start(0.0)
    slow.command(0, 5.0 + 0j, 1.5 * T)
    assert slow.deadline_misses == 0 and slow.due == pytest.approx(2 * T)
    # a pause does not count as misses: resuming restarts the schedule
    slow.resume(50.0)
    slow.command(1, 5.0 + 0j, 50.0 + T)
    assert slow.deadline_misses == 0 and slow.due == pytest.approx(50.0 + 2 * T)
    with pytest.raises(ValueError, match='realtime'):
        PlantLoop(ref, mode='real time')


def _controller():
    cfg = ControllerConfig()
    return ControllerLoop(cfg, False, lambda t: 50.0)


def test_speed_reference_obeys_the_parameter_range():
    c = _controller()
    for bad in (NAN, math.inf, -math.inf, 1e9, -500.1):
        assert c.set_reference(bad) is not None
    assert c.topic_reference is None and c.reference(0.0) == 50.0
    assert c.set_reference(-120.0) is None and c.reference(0.0) == -120.0
    assert sum(c.log.counts.values()) == 5


def test_controller_never_sends_a_nan_and_holds_the_voltage_through_bad_inputs():
    c = _controller()
    psi = 0.5 + 0j
    out = []
    for k in range(200):
        bad = 100 <= k < 110
        psi = psi * complex(math.cos(0.01), math.sin(0.01))
        c.put(k, 'ua', out[-1] if out else 0j)
        c.put(k, 'w', 50.0)
        c.put(k, 'psi', psi)
        r = c.put(k, 'i', complex(NAN, NAN) if bad else 0.2 * psi / abs(psi))
        assert r is not None and r[0] == k
        out.append(r[1])
    u = np.array(out)
    assert np.all(np.isfinite(u))
    assert c.held_inputs == 10
    # the held vectors keep turning by the last rotation and keep their magnitude
    rot = u[99] / u[98]
    rot /= abs(rot)
    assert np.allclose(u[100:110], u[99] * rot ** np.arange(1, 11))


def test_while_a_flying_start_searches_the_command_is_held_at_the_synchronous_speed():
    # a steady flux turning at 50 rad/s mechanical (n_p = 2); from sample 100 the estimator
    # searches, its interim speed wildly off (0 rad/s) and its flux angle frozen
    c = _controller()
    n_p = c.core.gains.n_p
    T_s = c.config.T_s
    psi, out = 0.8 + 0j, []
    for k in range(160):
        searching = k >= 100
        if not searching:
            psi = 0.8 * complex(math.cos(n_p * 50.0 * T_s * k), math.sin(n_p * 50.0 * T_s * k))
        c.put(k, 'ua', out[-1] if out else 0j)
        c.put(k, 'w', (0.0, True) if searching else 50.0)
        c.put(k, 'psi', psi)
        r = c.put(k, 'i', 2.0 * psi / abs(psi))
        assert r is not None and r[0] == k
        out.append(r[1])
    state = c.core.state
    assert c.held_for_search == 60 and c.samples == 100        # the cascade did not step
    u = np.array(out)
    assert np.allclose(np.abs(u[100:]), abs(u[99]))
    # the held vector turns on at sample 99's synchronous speed: n_p w + the slip
    g = c.core.gains
    w_sync = n_p * 50.0 + g.slip_gain * c.core.i_q_ref / 0.8
    assert np.allclose(u[100:], u[99] * np.exp(1j * w_sync * T_s * np.arange(1, 61)))
    assert c.put(160, 'ua', u[-1]) is None and state == c.core.state


def test_a_command_the_plant_did_not_apply_has_its_pi_step_undone():
    def run(applied: bool) -> tuple[list, list, ControllerLoop]:
        c = _controller()
        u_prev = 0j
        for k in range(3):
            # sample 2 reports the voltage applied over (1, 2]: the command of sample 1, or
            # (not applied) 0 V, as from a plant whose inverter was off
            ua = u_prev if (applied or k != 2) else 0j
            for key, v in (('ua', ua), ('w', 0.0), ('psi', 0.5 + 0j)):
                c.put(k, key, v)
            _, u_prev = c.put(k, 'i', 0.3 + 0.1j)
            if k == 1:
                before = list(c.core.state)             # the integrators step 1 started from
                after = list(c.core.pending)            # and the ones it implies
        return before, after, c
    before, after, c = run(applied=False)
    assert after != before
    assert c.core.state == before                       # step 2 ran on the undone state
    assert c.unapplied == 1
    assert c.log.counts['not applied by the plant: PI step undone'] == 1
    before2, after2, c2 = run(applied=True)
    assert (before2, after2) == (before, after)
    assert c2.core.state == after2 and c2.unapplied == 0   # step 1 stood


def test_controller_skips_a_sample_the_plant_has_left():
    c = _controller()
    for key, v in (('i', 0j), ('ua', 0j), ('w', 0.0)):
        c.put(0, key, v)
    c.put(1, 'i', 0j)                                    # the plant stepped on to 1
    assert c.put(0, 'psi', 0j) is None and c.skipped == 1


def test_nan_samples_stamped_ahead_wait_for_the_real_ones():
    # a hostile participant sends NaN currents and voltages for later samples before the
    # plant does: they wait in their slots, and the real values replace them
    log = EventLog('t')
    sync = SamplePairing(('i', 'u'), log)
    assert sync.put(0, 'i', 0.5) is None and sync.put(0, 'u', 1.0) is not None
    for k in range(2, 11):
        assert sync.put(k, 'i', NAN) is None and sync.put(k, 'u', NAN) is None
    for k in range(1, 11):                                  # the real samples
        assert sync.put(k, 'i', 0.5) is None
        assert sync.put(k, 'u', 1.0) == {'i': 0.5, 'u': 1.0}
    # the next sample with a NaN is taken as it is (a sensor's NaN): the estimator predicts
    slot = sync.put(11, 'i', NAN) or sync.put(11, 'u', 1.0)
    assert slot['u'] == 1.0 and math.isnan(slot['i']) and sync.last == 11
    assert log.counts['nonfinite'] == 19


def test_a_burst_of_nan_pairs_at_the_next_samples_does_not_run_the_reader_ahead():
    # NaN currents and voltages for the very next samples, all before the plant's: a slot of
    # NaNs alone is never taken, so the reader stays with the loop instead of taking them one
    # after the other as "the next sample", running ahead and re-anchoring on them
    log = EventLog('t')
    sync = SamplePairing(('i', 'u'), log)
    for k in range(10):
        sync.put(k, 'i', 0.5)
        assert sync.put(k, 'u', 1.0) is not None
    for k in range(10, 210):
        assert sync.put(k, 'i', NAN) is None and sync.put(k, 'u', NAN) is None
    assert sync.last == 9 and sync.gate.newest == 9
    for k in range(10, 40):                                 # the plant's samples
        assert sync.put(k, 'i', 0.5) is None
        assert sync.put(k, 'u', 1.0) == {'i': 0.5, 'u': 1.0}
    assert sync.gate.reanchored == 0 and sync.last == 39


def test_the_first_sample_a_reader_takes_is_not_anchored_by_a_nan():
    sync = SamplePairing(('i', 'u'), EventLog('t'))
    assert sync.put(10**9, 'i', NAN) is None and sync.put(10**9, 'u', NAN) is None
    assert sync.gate.newest is None and sync.last == -1
    sync.put(0, 'i', 0.5)
    assert sync.put(0, 'u', 1.0) == {'i': 0.5, 'u': 1.0}


def test_controller_after_a_skipped_sample_takes_a_sensor_nan_of_the_next():
    # the plant left sample 0 without its command (watchdog); sample 1 comes with a NaN
    # current (a sensor's) beside its finite applied voltage: it is the next sample, taken
    c = _controller()
    for key, v in (('i', 0j), ('ua', 0j), ('w', 0.0)):
        c.put(0, key, v)
    c.put(1, 'i', complex(NAN, NAN))
    c.put(1, 'ua', 0j)
    assert c.put(0, 'psi', 0j) is None and c.skipped == 1
    c.put(1, 'w', 0.0)
    r = c.put(1, 'psi', 0.1 + 0j)
    assert r is not None and r[0] == 1 and c.held_inputs == 1


def test_controller_waits_for_the_real_values_of_nan_samples_stamped_ahead():
    c = _controller()
    for key, v in (('i', 0.1 + 0j), ('ua', 0j), ('w', 0.0), ('psi', 0.1 + 0j)):
        r = c.put(0, key, v)
    assert r is not None and c.last_k == 0
    for key in ('i', 'ua'):                  # NaNs for sample 2 before the plant is at 1
        c.put(2, key, complex(NAN, NAN))
    for k in (1, 2):                         # the estimator has estimated 1 and 2 already
        c.put(k, 'w', 0.0)
        c.put(k, 'psi', 0.1 + 0j)
    assert c.last_k == 0                     # sample 2 was not taken ahead of the loop
    assert c.put(1, 'i', 0.1 + 0j) is None and c.put(1, 'ua', 0j)[0] == 1
    assert c.put(2, 'i', 0.1 + 0j) is None and c.put(2, 'ua', 0j)[0] == 2
    assert c.held_inputs == 0
