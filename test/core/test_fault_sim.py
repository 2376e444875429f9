"""The nodes' loop rules offline (core.sim.fault_sim): fault-free is imdrive-sim, faults held."""

import re

from imdrive_sensorless.core.sim.closed_loop import simulate
from imdrive_sensorless.core.sim.fault_sim import Fault, faults_from_data, run_faults
from imdrive_sensorless.core.sim.scenario import Scenario
import numpy as np
import pytest

# ten speeds over -150..150 rad/s, 2.1 s each; the estimator process is killed 0.6 s after
# each level is reached and started again 2 s (virtual wall time) later
LEVELS = [150.0, -110.0, 70.0, -40.0, 15.0, -150.0, 110.0, -70.0, 40.0, -15.0]


def _restart_scenario(load: bool):
    pts, t, restarts = [[0.0, 0.0], [0.5, 0.0]], 0.5, []
    for w in LEVELS:
        pts += [[t + 0.6, w], [t + 2.1, w]]
        restarts.append(t + 1.2)
        t += 2.1
    data = {'name': 'restarts', 'duration_s': t, 'speed_reference': pts,
            'estimator': {'overrides': {'q_flux': 2.0e-2}}}
    if load:
        data['load'] = {'steps': [[0.0, 3.0]], 'mode': 'brake'}
    return Scenario.from_mapping(data, where='restarts'), restarts


def test_fault_free_run_equals_imdrive_sim(short_step_yaml):
    import yaml
    sc = Scenario.from_mapping(yaml.safe_load(short_step_yaml), where='short')
    r = run_faults(sc, [])
    ref = simulate(sc)
    assert len(r.w_mech) == len(ref.w_mech) + 1                   # the loop's k = 0..N
    assert np.array_equal(r.w_mech[1:], ref.w_mech)
    assert np.array_equal(r.w_est[1:], ref.w_est)               # the same estimates
    assert r.events == [] and r.counters['plant_timeouts'] == 0


def _picks(r):
    """``(sample, chosen speed, conclusive)`` of every flying start that ended."""
    out = []
    for _, e in r.events:
        m = re.search(r'flying start done at sample (\d+): (-?[0-9.]+) rad/s', e.text)
        if m:
            out.append((int(m.group(1)), float(m.group(2)), '(conclusive)' in e.text))
    return out


def _check_picks(r, restarts):
    """Each search ended conclusively within half a spacing (7.5 rad/s) of the machine."""
    picks = _picks(r)
    assert len(picks) == len(restarts)
    T_s = r.t_s[1] - r.t_s[0]
    for k, w, conclusive in picks:
        w_true = r.w_mech[np.searchsorted(r.t_s, k * T_s - 1e-9)]
        assert conclusive and abs(w - w_true) <= 7.5, (k, w, w_true)
    assert r.counters['estimator_failed_searches'] == 0


def _bound(w_ref):
    return 0.1 * np.abs(w_ref) + 5.0


@pytest.mark.slow
@pytest.mark.parametrize('down_s', [0.05, 2.0], ids=['re-activation', 'restart'])
@pytest.mark.parametrize('load', [False, True], ids=['no-load', 'brake'])
def test_a_restarted_estimator_never_drives_the_machine_off_its_reference(load, down_s):
    """
    Issues 15 and 28: 20 re-activations and 20 restarts over -150..150 rad/s hold the speed.

    With and without a 3 N m brake, the true speed stays within 10 % + 5 rad/s of its
    reference all through the search, every pick is within half a spacing, and the loop is
    back on the reference.

    A re-activation (down 0.05 s) waits for the plant's 1 s watchdog to step a sample; a
    respawned process (down 2 s) leaves the inverter off for 50-80 samples, through which the
    open stator lets the machine coast (a brake takes 3 N m / J = 500 rad/s^2 off it). Closing
    the loop on the search's interim estimates drove the machine 30-45 rad/s past the
    reference; a plant that shorted the stator while off braked it 21 rad/s below.
    """
    sc, restarts = _restart_scenario(load)
    r = run_faults(sc, [Fault('restart', at, node='estimator', down_s=down_s)
                        for at in restarts])
    for at in restarts:
        m = (r.t_s >= at) & (r.t_s < at + 0.9)
        assert np.all(np.abs(r.w_mech[m] - r.w_ref[m]) <= _bound(r.w_ref[m])), at
        m = (r.t_s >= at + 0.4) & (r.t_s < at + 0.9)
        assert np.max(np.abs(r.w_est[m] - r.w_mech[m])) < 3.0, at
        assert np.max(np.abs(r.w_mech[m] - r.w_ref[m])) < 5.0, at
    assert r.counters['plant_timeouts'] == len(restarts)
    _check_picks(r, restarts)


def test_fault_files_are_validated():
    ok = faults_from_data({'faults': [{'kind': 'nan', 'topic': 'currents', 'at_s': 1,
                                       'samples': 3}]})
    assert ok[0].samples == 3 and ok[0].label == 'nan currents @ 1 s'
    for data, words in [
        ({'faults': []}, 'non-empty list'),
        ({'fault': []}, "the one key 'faults'"),
        ({'faults': [{'kind': 'melt', 'at_s': 1}]}, 'fault kind must be one of'),
        ({'faults': [{'kind': 'nan', 'at_s': 1, 'topic': 'speed', 'every': 2}]},
         "unknown key(s) ['every']"),
        ({'faults': [{'kind': 'nan', 'at_s': -1, 'topic': 'speed'}]}, 'at_s'),
        ({'faults': [{'kind': 'drop', 'at_s': 1, 'topic': 'torque'}]}, 'topic must be'),
        ({'faults': [{'kind': 'restart', 'at_s': 1, 'node': 'plant', 'down_s': 1}]},
         'node must be'),
        ({'faults': [{'kind': 'restart', 'at_s': 1, 'node': 'estimator'}]}, 'down_s'),
        ({'faults': [{'kind': 'stamp', 'at_s': 1, 'topic': 'speed', 'offset': 0}]}, 'offset'),
        ({'faults': [{'kind': 'delay', 'at_s': 'soon', 'topic': 'speed'}]}, 'number'),
    ]:
        with pytest.raises(ValueError, match=words.replace('(', r'\(').replace(')', r'\)')
                           .replace('[', r'\[').replace(']', r'\]')):
            faults_from_data(data)
