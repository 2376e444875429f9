"""One syntax for changes (core.settings): absolute or relative, motor keys, config fields."""

import math

from imdrive_sensorless.config import parse_assignments, scenario_from_yaml
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
from imdrive_sensorless.core.params import detune, SUBSTITUTE_750W
from imdrive_sensorless.core.settings import (apply_settings, as_setting, deviate,
                                              motor_deviations, Relative)
from imdrive_sensorless.core.sim.scenario import Scenario
import pytest

M = SUBSTITUTE_750W


def test_a_percentage_is_relative_and_anything_else_is_as_written():
    assert as_setting('+30%', 'x') == Relative(0.3) and as_setting(' -20% ', 'x') == Relative(-0.2)
    assert as_setting(0.3, 'x') == 0.3 and as_setting('dkf', 'x') == 'dkf'
    assert str(Relative(0.3)) == '+30%' and Relative(-0.2).of(10.0) == 8.0
    for bad in ('-100%', 'abc%', 'nan%'):
        with pytest.raises(ValueError, match='signed percentage above -100%'):
            as_setting(bad, 'where')


def test_motor_changes_absolute_and_relative_are_one_motor():
    rel = motor_deviations(M, {'R_s': Relative(0.3), 'L_m': Relative(-0.2)}, 'x')
    ab = motor_deviations(M, {'R_s': M.R_s * 1.3, 'L_m': M.L_m * 0.8}, 'x')
    assert rel == {'R_s': 0.3, 'L_m': -0.2} and ab == pytest.approx(rel, rel=1e-12)
    # R_s, R_r, L_m as detune (leakage held); L_s, L_r their own
    want = detune(M, R_s=0.3, R_r=0.3, L_m=-0.2)
    assert deviate(M, {'R_s': 0.3, 'R_r': 0.3, 'L_m': -0.2}) == want
    m = deviate(M, {'L_m': -0.2, 'L_s': 0.1})
    assert m.L_s == pytest.approx(M.L_s * 1.1) and m.L_m == pytest.approx(M.L_m * 0.8)
    assert m.L_r == pytest.approx(M.L_r - 0.2 * M.L_m)
    with pytest.raises(ValueError, match="'J' is not a motor parameter"):
        motor_deviations(M, {'J': 1.0}, 'x')
    with pytest.raises(ValueError, match=r'x\.R_s: an absolute value > 0'):
        motor_deviations(M, {'R_s': -1.0}, 'x')
    # a scenario built in code is checked too: a key that is no motor parameter deviates
    # nothing, and would be a silent no-op
    base = Scenario.from_mapping({'name': 's', 'duration_s': 0.1,
                                  'speed_reference': [[0.0, 0.0], [0.1, 0.0]]}, where='test')
    for bad, msg in (({'plant.R_s': 0.2}, "'plant.R_s' is not a motor parameter"),
                     ({'R_s': -1.0}, 'deviation R_s: a finite fraction above -1'),
                     ({'R_r': math.nan}, 'deviation R_r')):
        with pytest.raises(ValueError, match=msg):
            Scenario(**{**base.__dict__, 'plant_deviations': bad})
        with pytest.raises(ValueError, match=msg):
            Scenario(**{**base.__dict__, 'estimator_design_deviations': bad})


def test_config_fields_take_absolute_and_relative_values():
    base = EstimatorConfig(kind='dkf', motor=M)
    cfg = apply_settings(base, {'q_flux': Relative(0.5), 'tls_mu': 0.02}, 'w')
    assert cfg.q_flux == pytest.approx(base.q_flux * 1.5) and cfg.tls_mu == 0.02
    with pytest.raises(ValueError, match=r"w: unknown setting\(s\) \['q_fluxx'\]"):
        apply_settings(base, {'q_fluxx': 1.0}, 'w')
    with pytest.raises(ValueError, match=r'w\.kind: a relative change needs a number'):
        apply_settings(base, {'kind': Relative(0.1)}, 'w')


def test_command_line_items_parse_by_label():
    got = parse_assignments(['a:R_s=+30%', 'q_flux=2e-3'], '--set', ['a', 'b'])
    assert got == {'a': {'R_s': Relative(0.3), 'q_flux': 0.002}, 'b': {'q_flux': 0.002}}
    assert parse_assignments(['R_s=+20%,R_r=0.5'], '--plant', split=',') == {
        '': {'R_s': Relative(0.2), 'R_r': 0.5}}
    with pytest.raises(ValueError, match='--set expects KEY=VALUE'):
        parse_assignments(['q_flux'], '--set')
    with pytest.raises(ValueError, match="no estimator labelled 'c'"):
        parse_assignments(['c:R_s=1'], '--set', ['a'])


SCENARIO = """
name: s
duration_s: 1.0
speed_reference: [[0.0, 10.0], [1.0, 10.0]]
plant: {overrides: {R_r: +40%}}
estimator: {overrides: {q_flux: 2.0e-2, R_s: +30%, L_m: -20%}}
controller: {speed_bandwidth_hz: +100%}
"""


def test_a_scenario_takes_the_same_syntax(tmp_path):
    p = tmp_path / 's.yaml'
    p.write_text(SCENARIO)
    sc = scenario_from_yaml(p)
    assert sc.plant_deviations == {'R_r': 0.4}
    assert sc.estimator_design_deviations == {'R_s': 0.3, 'L_m': -0.2}
    assert sc.design_motor() == detune(M, R_s=0.3, L_m=-0.2)
    assert sc.estimator_config('rdkf').q_flux == 0.02
    from imdrive_sensorless.core.control.controller import ControllerConfig
    assert sc.controller_config('sensorless').speed_bandwidth_hz == pytest.approx(
        2 * ControllerConfig.speed_bandwidth_hz)
    # the command line's --set over the file: absolute values replace the file's, relative
    # changes are taken of the file's values
    again = sc.with_estimator_settings({'R_s': 4.0, 'q_flux': 1e-3})
    assert again.design_motor().R_s == pytest.approx(4.0)
    assert again.estimator_design_deviations['L_m'] == -0.2
    assert again.estimator_config('rdkf').q_flux == 1e-3 and math.isfinite(again.duration_s)
    rel = sc.with_estimator_settings({'R_s': Relative(0.5), 'L_m': Relative(0.1),
                                      'q_flux': Relative(0.5)})
    assert rel.design_motor().R_s == pytest.approx(M.R_s * 1.3 * 1.5)
    assert rel.design_motor().L_m == pytest.approx(M.L_m * 0.8 * 1.1)
    assert rel.estimator_config('rdkf').q_flux == pytest.approx(3e-2)


@pytest.mark.parametrize('old, new', [('plant: {deviations: {R_r: 0.4}}', 'plant.overrides'),
                                      ('estimator: {design_deviations: {R_s: 0.3}}',
                                       'estimator.overrides')])
def test_the_earlier_keys_say_where_the_changes_go_now(old, new):
    data = {'name': 's', 'duration_s': 1.0, 'speed_reference': [[0.0, 1.0], [1.0, 1.0]]}
    import yaml
    data.update(yaml.safe_load(old))
    with pytest.raises(ValueError, match=f'write these changes in {new}'):
        Scenario.from_mapping(data)
