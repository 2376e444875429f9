"""``imdrive-tune``: the search spaces, a small study, its resume, bad input."""

import json

from imdrive_sensorless.cli import tune
from imdrive_sensorless.config import load_scenario
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
from imdrive_sensorless.core.tune import (held_out_runs, space, SPACES, to_overrides, to_unit,
                                          training_runs, TRAINING_SCENARIOS)
import pytest
import yaml


@pytest.mark.parametrize('kind', sorted(SPACES))
def test_every_space_holds_the_defaults_and_maps_back(kind):
    params = space(kind)
    cfg = EstimatorConfig(kind=kind)
    values = {p.field: getattr(cfg, p.field) for p in params}
    for p in params:
        assert 0 < p.low < values[p.field] < p.high, (p, values[p.field])
    assert to_overrides(params, to_unit(params, values)) == pytest.approx(values)
    cfg.replace(**to_overrides(params, [0.0] * len(params)))         # both ends are valid
    cfg.replace(**to_overrides(params, [1.0] * len(params)))


def test_the_r_s_time_constant_is_tuned_only_where_there_is_an_r_s_law():
    assert space('rfo', True)[-1].field == 'rs_adaptation_time_s'
    with pytest.raises(ValueError, match='no R_s adaptation'):
        space('ekf', True)
    with pytest.raises(ValueError, match='no search space'):
        space('ukf')


def test_training_and_held_out_sets_do_not_share_a_run():
    train = training_runs(load_scenario, draws=3)
    held = held_out_runs(load_scenario)
    assert len(train) == 20 and {s.duration_s for s in train} == {3.0}
    assert len(held) == 16 and 'paper-step-detuned' in TRAINING_SCENARIOS
    assert {s.name for s in train} == set(TRAINING_SCENARIOS)
    assert not {s.name for s in train} & {s.name for s in held}
    devs = {tuple(sorted(s.plant_deviations.items())) for s in train}
    assert len(devs) == 4 and () in devs


def test_a_small_study_writes_its_preset_and_resumes(tmp_path, capsys):
    argv = ['rfo', '--trials', '3', '--draws', '0', '--out', str(tmp_path), '--no-held-out']
    assert tune.main(argv) == 0
    out = capsys.readouterr().out
    assert 'rfo: 3 trials of 5 runs' in out and 'wrote' in out
    trials = (tmp_path / 'trials.jsonl').read_text().splitlines()
    assert len(trials) == 3
    first = [json.loads(t) for t in trials]
    assert first[0]['overrides']['rfo_zeta'] == pytest.approx(0.2)      # the defaults first
    text = (tmp_path / 'preset.yaml').read_text()
    assert text.startswith('# rfo tuned by imdrive-tune (docs/findings.md): imdrive-tune rfo')
    preset = yaml.safe_load(text)
    assert preset['kind'] == 'rfo' and preset['made_by'].startswith('imdrive-tune')
    assert preset['training_cost_rad_s'] == min(t['cost'] for t in first)
    assert tune.main(argv) == 2                                     # not over a study
    assert '--resume' in capsys.readouterr().err
    assert tune.main(argv + ['--resume']) == 0                      # read back, not re-run
    assert (tmp_path / 'trials.jsonl').read_text().splitlines() == trials


@pytest.mark.parametrize('argv, says', [
    (['rfo', '--trials', '0'], '--trials'), (['mras', '--duration', '0.1'], '--duration'),
    (['ukf'], 'no search space'), (['ekf', '--rs-adaptation'], 'no R_s adaptation')])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, says):
    assert tune.main(argv + ['--out', str(tmp_path / 'o')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0]


def test_the_shipped_presets_are_valid_and_resolve_by_name():
    from imdrive_sensorless.config import estimator_presets, resolve_estimator
    presets = estimator_presets()
    assert 'ekf-tuned' in presets
    kind, overrides = resolve_estimator('ekf-tuned')
    assert kind == 'ekf' and set(overrides) == {p.field for p in space('ekf')}
    assert resolve_estimator('rfo') == ('rfo', {})
    with pytest.raises(ValueError, match='neither a kind'):
        resolve_estimator('ekf-best')
    from imdrive_sensorless.cli.robustness import _variants
    assert _variants()['ekf-tuned'] == presets['ekf-tuned']


def test_a_study_on_a_dask_cluster_costs_its_trials_as_here(tmp_path, capsys):
    distributed = pytest.importorskip('distributed')
    from imdrive_sensorless.core.tune import cost
    argv = ['rfo', '--trials', '6', '--draws', '0', '--duration', '1', '--no-held-out',
            '--backend', 'dask']
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host='127.0.0.1') as cluster:
        assert tune.main(argv + ['--scheduler', cluster.scheduler_address,
                                 '--out', str(tmp_path / 'd')]) == 0
    assert '(2 workers)' in capsys.readouterr().out
    trials = [json.loads(t) for t in (tmp_path / 'd' / 'trials.jsonl').read_text().splitlines()]
    assert len(trials) == 6 and trials[0]['overrides']['rfo_zeta'] == pytest.approx(0.2)
    runs = training_runs(load_scenario, draws=0, duration_s=1.0)
    for t in (trials[0], trials[-1]):                       # each one what this process gets
        assert cost('rfo', t['overrides'], runs)['cost'] == t['cost']


def test_dask_needs_a_scheduler_that_answers(tmp_path, capsys):
    assert tune.main(['rfo', '--backend', 'dask', '--out', str(tmp_path / 'o')]) == 2
    assert '--scheduler' in capsys.readouterr().err
    assert tune.main(['rfo', '--backend', 'dask', '--scheduler', 'tcp://127.0.0.1:9',
                      '--out', str(tmp_path / 'o')]) == 2
    assert 'does not answer' in capsys.readouterr().err
    assert not (tmp_path / 'o').exists()
