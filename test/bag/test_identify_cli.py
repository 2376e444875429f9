"""``imdrive-identify`` on a bag: identify -> parameter YAML -> estimator config / replay."""

import json
import subprocess
import sys

from imdrive_sensorless.bag.sim_bag import write_sim_bag
from imdrive_sensorless.config import estimator_values_from_yaml, load_scenario
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
from imdrive_sensorless.core.estimator_params import config_from_values
from imdrive_sensorless.core.params import SUBSTITUTE_750W
from imdrive_sensorless.core.sim.closed_loop import simulate
import pytest
import yaml

EXE = [sys.executable, '-m', 'imdrive_sensorless.cli.identify']


def _bag(d, name):
    sc = load_scenario(name)
    res = simulate(sc, 'rdkf', 'sensorless')
    return write_sim_bag(d / name, res, sc.plant_config().T_s,
                         sc.controller_config('sensorless').motor.k_t), sc.plant_config().motor


@pytest.fixture(scope='module')
def detuned_bag(tmp_path_factory):
    """Simulate the identification on the hot-rotor plant (R_r 40 % above nominal) to a bag."""
    return _bag(tmp_path_factory.mktemp('idbag'), 'identification-hot-rotor')


def _run(*args, timeout=300):
    return subprocess.run(EXE + [str(a) for a in args], capture_output=True, text=True,
                          timeout=timeout)


def test_identify_writes_a_yaml_the_estimator_loads(detuned_bag, tmp_path):
    bag, plant = detuned_bag
    out, rep = tmp_path / 'id.yaml', tmp_path / 'id.json'
    p = _run(bag, '--out', out, '--report', rep)
    assert p.returncode == 0, p.stderr
    assert 'R_r' in p.stdout and 'warning' not in p.stderr
    doc = json.loads(rep.read_text())
    for k in ('R_s', 'L_s', 'sigma_L_s', 'T_r'):
        v = doc['identified'][k]
        assert abs(v['value'] / getattr(plant, k) - 1) < 0.02, k
        assert v['std'] > 0 and v['ci95'][0] < v['value'] < v['ci95'][1]
    for k in ('L_m', 'L_r', 'R_r'):
        assert abs(doc['derived'][k]['value'] / getattr(plant, k) - 1) < 0.02, k
    assert doc['residual_rms_a'] < 1.2 * doc['noise_floor_a'] and doc['warnings'] == []
    assert (tmp_path / 'id.png').stat().st_size > 10000
    # the file is a ROS 2 parameter file of the estimator node ...
    raw = yaml.safe_load(out.read_text())
    assert set(raw) == {'/**/estimator'} and 'ros__parameters' in raw['/**/estimator']
    # ... and round-trips into the estimator configuration
    motor = config_from_values(EstimatorConfig(), estimator_values_from_yaml(out)).motor
    assert abs(motor.R_r / plant.R_r - 1) < 0.02
    assert abs(motor.R_r / SUBSTITUTE_750W.R_r - 1) > 0.35
    assert motor.n_p == SUBSTITUTE_750W.n_p and motor.J == SUBSTITUTE_750W.J
    for k, v in doc['estimator_parameters'].items():
        assert raw['/**/estimator']['ros__parameters'][k] == pytest.approx(v, rel=1e-12)


def test_replay_with_identified_parameters(detuned_bag, tmp_path):
    bag, plant = detuned_bag
    out = tmp_path / 'id.yaml'
    assert _run(bag, '--out', out, '--no-plot').returncode == 0
    run_bag, run_plant = _bag(tmp_path, 'hot-rotor-load')      # another run, same plant
    assert run_plant == plant
    rp = subprocess.run([sys.executable, '-m', 'imdrive_sensorless.cli.replay', str(run_bag),
                         '--scenario', 'hot-rotor-load', '--estimator', 'rdkf=nominal',
                         '--estimator', 'rdkf=identified', '--params', f'identified:{out}',
                         '--out', str(tmp_path / 'rp'), '--no-plot'],
                        capture_output=True, text=True, timeout=300)
    assert rp.returncode == 0, rp.stderr
    doc = json.loads((tmp_path / 'rp' / 'metrics.json').read_text())
    est = doc['estimators']
    assert est['identified']['params']['rotor_resistance_ohm'] == pytest.approx(plant.R_r,
                                                                                rel=0.02)
    assert est['nominal']['params'] == {}
    e_id = est['identified']['metrics']['speed_error_rms_rad_s']
    e_nom = est['nominal']['metrics']['speed_error_rms_rad_s']
    # on the identified motor the estimator sees the hot rotor's slip (measured: 0.83 vs 2.26)
    assert e_id < 0.6 * e_nom, (e_id, e_nom)


def test_poor_excitation_warns_and_bad_input_is_named(detuned_bag, tmp_path):
    bag, _ = detuned_bag
    out, rep = tmp_path / 'w.yaml', tmp_path / 'w.json'
    p = _run(bag, '--start', 0.75, '--end', 0.9, '--out', out, '--report', rep, '--no-plot')
    assert p.returncode == 0, p.stderr
    assert 'imdrive-identify: warning:' in p.stderr
    assert json.loads(rep.read_text())['warnings']
    assert '# WARNING:' in out.read_text()
    for args, msg in (((bag, '--start', 1.0, '--end', 1.05), 'at least 0.1 s'),
                      ((bag, '--remap', '/plant/encoder=/nope'), 'missing topic'),
                      ((bag, '--drive', '/drive9'), '/drive9/plant/phase_currents'),
                      ((tmp_path / 'absent',), 'no such bag'),
                      ((bag, '--start', 9.0), 'outside the bag'),
                      ((bag, '--initial', tmp_path / 'none.yaml'), 'cannot read')):
        p = _run(*args, '--out', tmp_path / 'x.yaml', '--no-plot')
        assert p.returncode == 2 and msg in p.stderr, (args, p.stderr)
        assert 'Traceback' not in p.stderr


def test_parameter_file_errors_are_named(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('estimator:\n  ros__parameters:\n    stator_resistance_ohm: 3.0\n'
                 '    kind: dkf\n')
    assert estimator_values_from_yaml(f) == {'stator_resistance_ohm': 3.0}
    f.write_text('estimator:\n  ros__parameters:\n    stator_resistence_ohm: 3.0\n')
    with pytest.raises(ValueError, match='unknown estimator parameter.*stator_resistence_ohm'):
        estimator_values_from_yaml(f)
    f.write_text('controller:\n  ros__parameters: {}\n')
    with pytest.raises(ValueError, match='no "estimator: ros__parameters:"'):
        estimator_values_from_yaml(f)
