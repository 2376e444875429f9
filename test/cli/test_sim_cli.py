"""``imdrive-sim``: listing, a short run's outputs, and bad scenario files."""

import json

from imdrive_sensorless.cli import sim
from imdrive_sensorless.config import list_scenarios, load_scenario, scenario_from_yaml
import pytest

SHORT = """
name: short-step
description: a short step for the CLI test
duration_s: 1.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 40.0], [1.0, 40.0]]
load: {steps: [[0.8, 2.0]], mode: brake}
estimator:
  overrides: {q_flux: 2.0e-2}
windows:
  after_step: [0.6, 1.0]
"""


def test_list_names_every_scenario(capsys):
    assert sim.main(['--list']) == 0
    out = capsys.readouterr().out
    names = [s.name for s in list_scenarios()]
    assert {'paper-trapezoid', 'paper-load', 'paper-low-speed', 'paper-low-speed-load',
            'paper-step-detuned', 'stress-zero-crossing', 'stress-low-speed-regen'} <= set(names)
    for n in names:
        assert n in out


def test_short_run_writes_metrics_and_plot(tmp_path, capsys):
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    out = tmp_path / 'out'
    assert sim.main(['--scenario', str(path), '--estimator', 'rdkf', '--estimator', 'dkf',
                     '--estimator', 'mras', '--out', str(out), '--seed', '1']) == 0
    doc = json.loads((out / 'metrics.json').read_text())
    assert set(doc['runs']) == {'rdkf', 'dkf', 'mras'}
    for m in doc['runs'].values():
        for key in ('speed_error_rms_rad_s', 'speed_error_max_abs_rad_s',
                    'speed_error_mean_rad_s', 'stable'):
            assert key in m
        assert 'after_step' in m['windows']
        assert m['windows']['after_step']['speed_error_rms_rad_s'] >= 0.0
    assert (out / 'short-step.png').stat().st_size > 10000
    text = capsys.readouterr().out
    assert 'rdkf' in text and 'window after_step' in text


def test_a_percentage_under_set_is_taken_of_the_scenarios_value(tmp_path):
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT.replace('{q_flux: 2.0e-2}', '{q_flux: 2.0e-2, R_s: +30%}'))
    out = tmp_path / 'out'
    assert sim.main(['--scenario', str(path), '--estimator', 'dkf', '--out', str(out),
                     '--no-plot', '--set', 'q_flux=+50%', '--set', 'R_s=+10%']) == 0
    doc = json.loads((out / 'metrics.json').read_text())
    assert doc['estimator_overrides']['q_flux'] == pytest.approx(3.0e-2)      # not 3e-3
    assert doc['estimator_design_deviations']['R_s'] == pytest.approx(1.3 * 1.1 - 1.0)


def test_a_preset_runs_under_its_name_and_differs_from_its_kind(tmp_path):
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    out = tmp_path / 'out'
    assert sim.main(['--scenario', str(path), '--estimator', 'ekf', '--estimator', 'ekf-tuned',
                     '--out', str(out), '--no-plot']) == 0
    runs = json.loads((out / 'metrics.json').read_text())['runs']
    assert set(runs) == {'ekf', 'ekf-tuned'}
    assert runs['ekf']['speed_error_rms_rad_s'] != runs['ekf-tuned']['speed_error_rms_rad_s']


@pytest.mark.parametrize('patch,key', [
    ('duration_s: 1.0', 'duration_s'), ('load: {steps: [[0.8, 2.0]], mode: brake}', 'load'),
    ('windows:', 'windows'), ('estimator:', 'estimator')])
def test_invalid_scenario_files_name_the_key(tmp_path, capsys, patch, key):
    bad = {
        'duration_s': 'duration_s: soon',
        'load': 'load: {steps: [[0.8, 2.0]], mode: sideways}',
        'windows': 'windows:\n  late: [0.5, 9.0]\nwindowz:',
        'estimator': 'estimator:\n  overrides: {q_fluxx: 1.0}\nestimatorx:',
    }[key]
    path = tmp_path / 'bad.yaml'
    path.write_text(SHORT.replace(patch, bad, 1))
    with pytest.raises(ValueError, match=key):
        scenario_from_yaml(path)
    assert sim.main(['--scenario', str(path), '--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err
    assert 'bad.yaml' in err and key in err and 'Traceback' not in err


def test_unknown_scenario_lists_the_available_ones(capsys):
    assert sim.main(['--scenario', 'no-such-thing']) == 2
    assert 'paper-load' in capsys.readouterr().err
    with pytest.raises(ValueError, match='unknown scenario'):
        load_scenario('no-such-thing')


def test_detuning_grid_runs_every_corner(tmp_path):
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT.replace('duration_s: 1.0', 'duration_s: 0.7').replace(
        'after_step: [0.6, 1.0]', 'after_step: [0.6, 0.7]').replace(
        'load: {steps: [[0.8, 2.0]], mode: brake}', 'load: {steps: [], mode: brake}'))
    out = tmp_path / 'grid'
    assert sim.main(['--scenario', str(path), '--detuning-grid', '--out', str(out),
                     '--no-plot']) == 0
    runs = json.loads((out / 'metrics.json').read_text())['runs']
    assert len(runs) == 9 and 'rdkf@nominal' in runs
    assert 'rdkf@R_s+50%,R_r+50%,L_m+30%' in runs
    assert sim.main(['--scenario', str(path), '--detuning-grid', '--estimator', 'ekf',
                     '--out', str(out)]) == 2


def test_bag_option_writes_the_nodes_topics(tmp_path, capsys):
    from imdrive_sensorless.bag.reader import read_bag
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    bag = tmp_path / 'bag'
    assert sim.main(['--scenario', str(path), '--estimator', 'dkf', '--out', str(tmp_path / 'o'),
                     '--no-plot', '--bag', str(bag)]) == 0
    assert f'wrote bag {bag} (dkf)' in capsys.readouterr().out
    data = read_bag(bag)
    assert data.complete and not data.warnings
    assert {t: d.count for t, d in data.topics.items()} == dict.fromkeys(
        ('/plant/phase_currents', '/plant/applied_voltage', '/plant/terminal_voltage',
         '/plant/encoder',
         '/plant/truth/rotor', '/plant/truth/stator_current', '/plant/truth/rotor_flux',
         '/estimator/speed', '/estimator/rotor_flux', '/estimator/stator_current',
         '/controller/voltage_command'), 12001)
    # an existing non-empty bag directory is refused, not overwritten
    assert sim.main(['--scenario', str(path), '--estimator', 'dkf', '--out', str(tmp_path / 'o'),
                     '--no-plot', '--bag', str(bag)]) == 2
    assert 'exists and is not empty' in capsys.readouterr().err


FAULTS = """
faults:
  - {kind: forge, topic: currents, at_s: 0.3, offset: 24000000000000}
  - {kind: nan, topic: voltage, at_s: 0.3, samples: 20}
  - {kind: reference, at_s: 0.3, value: .nan}
"""


def test_faults_option_reports_each_fault(tmp_path, capsys):
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT.replace('duration_s: 1.0', 'duration_s: 1.2'))
    faults = tmp_path / 'faults.yaml'
    faults.write_text(FAULTS)
    out = tmp_path / 'out'
    assert sim.main(['--scenario', str(path), '--faults', str(faults), '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'the loop held through every fault' in text
    assert '(future)' in text and 'speed reference nan' in text
    doc = json.loads((out / 'faults.json').read_text())
    assert doc['held_all'] and len(doc['faults']) == 3
    assert (out / 'short-step-faults.png').stat().st_size > 10000
    faults.write_text('faults:\n  - {kind: nan, topic: torque, at_s: 0.3}\n')
    assert sim.main(['--scenario', str(path), '--faults', str(faults), '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert 'faults[0]' in err and 'topic must be' in err and 'Traceback' not in err


@pytest.mark.parametrize('text,key,line,first', [
    ('name: a\nduration_s: 1.0\nname: b\n', 'name', 3, 1),
    ('estimator:\n  overrides: {q_flux: 2.0e-2, q_flux: 1.0e-2}\n', 'q_flux', 2, 2),
    ('load:\n  steps: []\n  mode: brake\n  steps: [[0.1, 1.0]]\n', 'steps', 4, 2),
])
def test_a_key_given_twice_is_refused_with_its_lines(tmp_path, capsys, text, key, line, first):
    path = tmp_path / 'dup.yaml'
    path.write_text(text)
    assert sim.main(['--scenario', str(path), '--out', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f'imdrive-sim: error: {path}: not valid YAML: duplicate key {key!r} at '
                   f'line {line} (first at line {first})')


def test_a_yaml_merge_may_override_what_it_merges():
    from imdrive_sensorless.config import parse_yaml
    assert parse_yaml('b: &b {x: 1, y: 2}\nd: {<<: *b, x: 3}\n')['d'] == {'x': 3, 'y': 2}
