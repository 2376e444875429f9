"""Motor parameters: validation, the identifiable set (eqs. 45-48), the uncertainty box."""

import math

from imdrive_sensorless.config import motor_from_yaml, package_config_dir
from imdrive_sensorless.core.estimation.uncertainty import UncertaintyBox
from imdrive_sensorless.core.params import detune, MotorParams, SUBSTITUTE_750W
import numpy as np
import pytest


def test_substitute_motor_matches_reading_notes_table():
    p = SUBSTITUTE_750W
    assert 'SUBSTITUTE' in p.label
    # docs/paper.md section 3 (rounded there to 3-4 digits)
    assert p.sigma == pytest.approx(0.0863, abs=1e-4)
    assert p.L_m == pytest.approx(0.2304, abs=1e-4)
    assert p.L_r == pytest.approx(0.2446, abs=1e-4)
    assert p.R_r == pytest.approx(2.311, abs=2e-3)
    assert p.L_sigma_s == pytest.approx(7.11e-3, abs=1e-5)
    assert p.L_sigma_r == pytest.approx(14.22e-3, abs=2e-5)
    assert p.k_t == pytest.approx(2.826, abs=1e-3)
    assert p.L_m / p.L_r == pytest.approx(0.94187, abs=1e-4)


def test_sigma_s_rule_is_the_positive_root_of_the_leakage_relation():
    p = SUBSTITUTE_750W
    sigma_s = p.L_sigma_s / p.L_m
    sigma_r = p.L_sigma_r / p.L_m
    assert sigma_r == pytest.approx(2.0 * sigma_s, rel=1e-12)
    assert sigma_s == pytest.approx(0.0309, abs=1e-4)
    # (1 + sigma_s)(1 + sigma_r) = 1/(1 - sigma)
    assert (1 + sigma_s) * (1 + sigma_r) == pytest.approx(1.0 / (1.0 - p.sigma), rel=1e-12)


def test_identified_round_trip():
    p = SUBSTITUTE_750W
    q = MotorParams.from_identified(**p.identified(), n_p=p.n_p, J=p.J, f_v=p.f_v)
    for name in ('R_s', 'R_r', 'L_s', 'L_r', 'L_m'):
        assert getattr(q, name) == pytest.approx(getattr(p, name), rel=1e-12)


def test_without_square_root_the_rule_gives_other_numbers():
    # the extraction lost the square root in (45); the literal reading is not a leakage factor
    p = SUBSTITUTE_750W
    literal = 9 / 16 + p.sigma / (2 * (1 - p.sigma)) - 3 / 4
    assert literal < 0 < p.L_sigma_s / p.L_m


@pytest.mark.parametrize('field,value', [
    ('R_s', -1.0), ('R_r', 0.0), ('L_s', float('nan')), ('J', float('inf')), ('f_v', -0.1),
    ('L_m', 0.3), ('n_p', 0), ('n_p', 1.5)])
def test_bad_parameters_name_the_field(field, value):
    kwargs = SUBSTITUTE_750W.to_mapping()
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        MotorParams(**kwargs)


def test_L_m_above_L_r_is_rejected():
    kwargs = SUBSTITUTE_750W.to_mapping()
    kwargs['L_r'] = kwargs['L_m'] * 0.99
    with pytest.raises(ValueError, match='L_r'):
        MotorParams(**kwargs)


def test_mapping_forms_and_errors():
    p = SUBSTITUTE_750W
    assert MotorParams.from_mapping(p.to_mapping()) == p
    data = {**p.identified(), 'n_p': 2, 'J': p.J, 'f_v': p.f_v}
    assert MotorParams.from_mapping(data).L_m == pytest.approx(p.L_m, rel=1e-12)
    with pytest.raises(ValueError, match='R_x'):
        MotorParams.from_mapping({**data, 'R_x': 1.0})
    with pytest.raises(ValueError, match='not a mix'):
        MotorParams.from_mapping({**data, 'L_m': 0.2})
    with pytest.raises(ValueError, match='n_p'):
        MotorParams.from_mapping({k: v for k, v in data.items() if k != 'n_p'})
    with pytest.raises(ValueError, match='R_s'):
        MotorParams.from_mapping({**data, 'R_s': 'three'})


def test_shipped_yaml_is_the_substitute_motor():
    assert motor_from_yaml(package_config_dir() / 'motor_substitute_750w.yaml') \
        == SUBSTITUTE_750W


def test_yaml_errors_name_the_file(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('motor: {R_s: [1, 2\n')
    with pytest.raises(ValueError, match='bad.yaml'):
        motor_from_yaml(bad)
    with pytest.raises(ValueError, match='missing.yaml'):
        motor_from_yaml(tmp_path / 'missing.yaml')


def test_detune_holds_leakage_inductances():
    p = SUBSTITUTE_750W
    q = detune(p, R_s=0.3, R_r=0.3, L_m=-0.2)
    assert q.R_s == pytest.approx(1.3 * p.R_s)
    assert q.R_r == pytest.approx(1.3 * p.R_r)
    assert q.L_m == pytest.approx(0.8 * p.L_m)
    assert q.L_sigma_s == pytest.approx(p.L_sigma_s, rel=1e-12)
    assert q.L_sigma_r == pytest.approx(p.L_sigma_r, rel=1e-12)
    with pytest.raises(ValueError, match='L_m'):
        detune(p, L_m=-1.5)


def test_uncertainty_box_helpers():
    box = UncertaintyBox()
    corners = list(box.corners())
    assert len(corners) == 8
    assert {(c['R_s'], c['R_r'], c['L_m']) for c in corners} == {
        (a, b, c) for a in (-0.5, 0.5) for b in (-0.5, 0.5) for c in (-0.3, 0.3)}
    oat = list(box.one_at_a_time())
    assert len(oat) == 6 and all(sum(v != 0 for v in d.values()) == 1 for d in oat)
    draws = box.random_draws(np.random.default_rng(1), 200)
    arr = np.array([[d['R_s'], d['R_r'], d['L_m']] for d in draws])
    assert np.all(np.abs(arr) <= [0.5, 0.5, 0.3]) and arr.std(axis=0).min() > 0.05
    assert box.random_draws(np.random.default_rng(1), 3) == \
        box.random_draws(np.random.default_rng(1), 3)
    with pytest.raises(ValueError, match='L_m'):
        UncertaintyBox(L_m=1.2)
    assert math.isclose(detune(SUBSTITUTE_750W, **corners[0]).R_s, 0.5 * SUBSTITUTE_750W.R_s)


def test_yaml_numbers_follow_yaml_1_2():
    from imdrive_sensorless.config import parse_yaml
    assert parse_yaml('[2e-3, 1.0e12, 1e9, -3E+2, .5, 1., .inf, 12, 0x10]') == \
        [0.002, 1e12, 1e9, -300.0, 0.5, 1.0, float('inf'), 12, 16]
    assert parse_yaml('2e') == '2e' and parse_yaml('e5') == 'e5' and parse_yaml('.') == '.'
    with pytest.raises(ValueError, match='not valid YAML'):
        parse_yaml('a: [1, 2')


def test_a_scenario_of_1e12_s_is_refused():
    from imdrive_sensorless.core.sim.scenario import Scenario
    with pytest.raises(ValueError, match='duration_s must be in'):
        Scenario.from_mapping({'name': 'x', 'duration_s': 1.0e12,
                               'speed_reference': [[0.0, 0.0]]}, where='x')
