"""The nodes' loop rules offline (core.loop.fault_sim): fault-free is imdrive-sim, faults held."""

import re

from imdrive_sensorless.core.loop.closed_loop import simulate
from imdrive_sensorless.core.loop.fault_sim import Fault, faults_from_data, run_faults
from imdrive_sensorless.core.loop.scenario import Scenario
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


@pytest.mark.slow
@pytest.mark.parametrize('load', [False, True])
def test_twenty_restarts_recover_over_the_speed_range(load):
    """Issue 15, case 5: 10 restarts without and 10 with a 3 N m brake, all recovered."""
    sc, restarts = _restart_scenario(load)
    r = run_faults(sc, [Fault('restart', at, node='estimator', down_s=2.0) for at in restarts])
    for at in restarts:
        m = (r.t_s >= at + 0.4) & (r.t_s < at + 0.9)
        assert np.max(np.abs(r.w_est[m] - r.w_mech[m])) < 3.0, at
        assert np.max(np.abs(r.w_mech[m] - r.w_ref[m])) < 5.0, at
    done = [e.text for _, e in r.events if 'flying start done' in e.text]
    assert len(done) == len(restarts)
    for text in done:                                 # the chosen speed lies in the range
        w = float(re.search(r': (-?[0-9.]+) rad/s', text).group(1))
        assert abs(w) <= 150.0 and '(conclusive)' in text
    assert r.counters['estimator_failed_searches'] == 0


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
