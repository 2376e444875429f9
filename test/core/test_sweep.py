"""The sweep as data (core.sweep): spec errors, the fixed run order, batches equal to simulate."""

import dataclasses

from imdrive_sensorless.config import parse_yaml
from imdrive_sensorless.core.sim.closed_loop import simulate
from imdrive_sensorless.core.sim.scenario import Scenario
from imdrive_sensorless.core.sweep.batch import run_batch
from imdrive_sensorless.core.sweep.spec import apply_parameters, SweepSpec
import numpy as np
import pytest

SHORT = Scenario.from_mapping(parse_yaml("""
name: short
duration_s: 0.6
speed_reference: [[0.0, 0.0], [0.1, 0.0], [0.1, 30.0], [0.6, 30.0]]
load: {steps: [[0.4, 2.0]], mode: brake}
estimator: {overrides: {q_flux: 2.0e-2}}
windows: {after: [0.4, 0.6]}
"""))
SCEN = {'short': SHORT}


def _spec(**changes):
    data = {'name': 't', 'scenarios': ['short'], 'estimators': {'rdkf': 'rdkf', 'ekf': 'ekf'},
            'parameters': {'plant.R_s': [-0.2, 0.2], 'plant.R_r': {'uniform': [-0.3, 0.3]}},
            'draws': 2, 'seeds': [0, 1], 'batch_size': 3}
    data.update(changes)
    return SweepSpec.from_mapping(data)


@pytest.mark.parametrize('changes, key', [
    ({'parameters': {'plant.R_x': [0.1]}}, 'sweep.parameters.plant.R_x'),
    ({'parameters': {'R_s': [0.1]}}, "did you mean 'plant.R_s'"),
    ({'parameters': {'plant.R_s': {'grid': []}}}, 'sweep.parameters.plant.R_s.grid'),
    ({'parameters': {'plant.R_s': {'normal': {'mean': 0, 'std': 0.1}}}, 'draws': 3},
     "missing ['high', 'low']"),
    ({'parameters': {'plant.R_s': {'uniform': [0.2, -0.2]}}, 'draws': 3}, 'low < high'),
    ({'parameters': {'plant.R_s': {'uniform': [-0.2, 0.2]}}, 'draws': 0}, 'sweep.draws'),
    ({'estimators': {'x': 'kalman'}}, 'sweep.estimators.x.kind'),
    ({'seeds': []}, 'sweep.seeds'),
    ({'batch_size': 0}, 'sweep.batch_size'),
    ({'speed': 3}, "unknown key(s) ['speed']"),
])
def test_bad_specs_name_the_key(changes, key):
    with pytest.raises(ValueError) as err:
        _spec(**changes)
    assert key in str(err.value)


def test_validate_names_a_bad_value_and_a_bad_window():
    spec = _spec(parameters={'sensors.noise_std_a': [0.01, -1.0]}, draws=0)
    with pytest.raises(ValueError, match=r'sweep.parameters.sensors.noise_std_a: -1.0'):
        spec.validate(SCEN)
    with pytest.raises(ValueError, match='sweep.windows.late'):
        _spec(windows={'late': [0.5, 2.0]}).validate(SCEN)
    with pytest.raises(ValueError, match='sweep.estimators.rdkf.overrides'):
        _spec(estimators={'rdkf': {'kind': 'rdkf', 'overrides': {'q_flx': 1.0}}}
              ).validate(SCEN)
    _spec().validate(SCEN)


def test_an_estimator_may_name_a_preset_with_its_own_overrides_over_it():
    presets = {'ekf-tuned': ('ekf', {'ekf_q_speed': 4.9, 'ekf_r': 0.4})}
    data = {'name': 't', 'scenarios': ['short'], 'estimators': {
        'tuned': 'ekf-tuned', 'tuned-r': {'kind': 'ekf-tuned', 'overrides': {'ekf_r': 0.1}}}}
    spec = SweepSpec.from_mapping(data, presets=presets)
    assert spec.estimators == {'tuned': ('ekf', {'ekf_q_speed': 4.9, 'ekf_r': 0.4}),
                               'tuned-r': ('ekf', {'ekf_q_speed': 4.9, 'ekf_r': 0.1})}
    spec.validate(SCEN)
    with pytest.raises(ValueError, match=r'sweep.estimators.x.kind: one of .* or a preset '
                                         r"\['ekf-tuned'\], got 'ekf-tunde'"):
        SweepSpec.from_mapping({**data, 'estimators': {'x': 'ekf-tunde'}}, presets=presets)


def test_runs_are_numbered_in_a_fixed_order_with_seeded_draws():
    spec = _spec()
    runs = spec.runs()
    assert len(runs) == spec.n_runs == 2 * 2 * 2 * 2      # estimators x grid x draws x seeds
    assert [r.run_id for r in runs] == list(range(len(runs)))
    assert runs == _spec().runs()                                # the same draws every time
    assert runs != _spec(draw_seed=1).runs()
    drawn = {dict(r.params)['plant.R_r'] for r in runs}
    assert len(drawn) == 2 and all(-0.3 <= v <= 0.3 for v in drawn)
    batches = spec.batches({'short': 0.6})
    assert sorted(r.run_id for b in batches for r in b.runs) == list(range(len(runs)))
    for b in batches:
        assert len(b.runs) <= 3 and len({spec.estimators[r.estimator][0] for r in b.runs}) == 1


def test_parameters_change_the_scenario_as_documented():
    sc, est = apply_parameters(SHORT, {'plant.R_s': 0.2, 'design.R_r': -0.1,
                                       'estimator.q_flux': 3e-2, 'sensors.noise_std_a': 0.05,
                                       'speed.max_rad_s': 90.0, 'load.max_n_m': 4.0})
    assert sc.plant_config().motor.R_s == pytest.approx(1.2 * SHORT.motor.R_s)
    assert sc.design_motor().R_r == pytest.approx(0.9 * SHORT.motor.R_r)
    assert est == {'q_flux': 3e-2}
    assert sc.sensors.noise_std_a == 0.05
    assert max(w for _, w in sc.speed_reference.points) == 90.0
    assert sc.load.steps == ((0.4, 4.0),)


def test_the_compensation_error_scales_the_plant_inverter_it_is_designed_on():
    sc, _ = apply_parameters(SHORT, {'inverter.dead_time_s': 2e-6, 'inverter.device_drop_v': 1.5,
                                     'compensation.error': -0.2})
    assert sc.inverter.dead_time_s == 2e-6 and sc.inverter.device_drop_v == 1.5
    v = sc.voltage_input()
    assert not v.sensed and v.error_voltage == pytest.approx(0.8 * sc.inverter.error_voltage)
    with pytest.raises(ValueError, match=r'compensation error must be within \[-1, 1\]'):
        apply_parameters(SHORT, {'compensation.error': 1.5})


def test_a_batch_row_is_the_run_simulated_alone():
    spec = _spec(estimators={'rdkf': 'rdkf', 'ekf': 'ekf',
                             'rdkf-q': {'kind': 'rdkf', 'overrides': {'q_flux': 5e-2}}})
    batches = spec.batches({'short': 0.6})
    picked = {}
    for b in batches:
        picked.setdefault(spec.estimators[b.runs[0].estimator][0], b)
    for b in picked.values():
        rows = run_batch(spec, b, SCEN)
        for sr, row in zip(b.runs, rows):
            kind, overrides = spec.estimators[sr.estimator]
            devs = {k.split('.')[1]: v for k, v in sr.params}
            sc = dataclasses.replace(SHORT, plant_deviations=devs)
            r = simulate(sc, kind, seed=sr.seed, estimator_overrides=overrides)
            m = (r.t_s >= 0.4) & (r.t_s < 0.6)
            e = r.w_est[m] - r.w_mech[m]
            assert row['run_id'] == sr.run_id and row['kind'] == kind
            assert row['after:speed_error_mean_rad_s'] == np.mean(e)
            assert row['after:speed_error_max_abs_rad_s'] == np.max(np.abs(e))
            assert row['p:plant.R_s'] == dict(sr.params)['plant.R_s']
