"""``imdrive-robustness``: the cases, a short study's table, records and plot, bad input."""

import json

from imdrive_sensorless.cli import robustness
from imdrive_sensorless.core.sim.robustness import (Case, cases, cube_corners, MISMATCH_CUBE,
                                                    PAPER_SCENARIOS, VARIANTS, versus)
import pytest
import yaml

SHORT = """
name: short-step
description: a short step for the CLI test
duration_s: 1.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 20.0], [1.0, 20.0]]
load: {steps: [[0.7, 2.0]], mode: brake}
estimator:
  overrides: {q_flux: 2.0e-2}
windows:
  after_step: [0.6, 1.0]
"""


def test_cube_corners_and_cases():
    corners = cube_corners()
    assert len({tuple(sorted(c.items())) for c in corners}) == 8
    for c in corners:
        assert {k: abs(v) for k, v in c.items()} == MISMATCH_CUBE
    todo = cases(['rdkf', 'dkf'], [0, 1])
    assert len(todo) == 2 * 2 * (len(PAPER_SCENARIOS) + 16)   # 2 corner scenarios x 8 plants
    assert len(PAPER_SCENARIOS) == 13 and PAPER_SCENARIOS[-1] == 'field-weakening-2x'
    with pytest.raises(ValueError, match='variant'):
        cases(['rdkf-best'], [0])


def test_short_study_writes_table_records_and_plot(tmp_path, capsys):
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    out = tmp_path / 'out'
    assert robustness.main(['--scenario', str(path), '--corner-scenario', str(path),
                            '--estimator', 'rdkf', '--estimator', 'dkf', '--workers', '2',
                            '--out', str(out)]) == 0
    records = json.loads((out / 'results.json').read_text())
    assert len(records) == 2 * (1 + 8)
    assert {r['variant'] for r in records} == {'rdkf', 'dkf'}
    for r in records:
        w = r['windows']['after_step']
        assert abs(w['speed_error_mean_rad_s']) < 5.0 and isinstance(r['stable'], bool)
    table = (out / 'table.md').read_text()
    assert '| case | rdkf | dkf |' in table and 'R_s-20% R_r+30%' not in table.split('corner')[0]
    assert table.count('short-step') == 1 + 1 + 8 + 1      # stability, the paper's table: nominal
    assert '| scenario, window | paper | rdkf | dkf |' in table
    bad = {v: sum(not r['stable'] for r in records if r['variant'] == v and r['plant'])
           for v in ('rdkf', 'dkf')}
    assert f"| `short-step`, deviated plants | {bad['rdkf']}/8 | {bad['dkf']}/8 |" in table
    assert '| case | rdkf | dkf | slip bound |' in table
    for r in records:                       # under load, the sign of the plant's R_r error
        bound = r['windows']['after_step']['slip_bound_rad_s']
        assert bound == 0.0 if not r['plant'] else (bound > 0) == (r['plant']['R_r'] > 0)
    again = tmp_path / 'again'
    assert robustness.main(['--report', str(out / 'results.json'), '--out', str(again)]) == 0
    assert (again / 'table.md').read_text() == table                # re-rendered, not re-run
    assert robustness.main(['--report', str(out / 'results.json'), '--out', str(again),
                            '--versus', 'rdkf', 'dkf', '--versus', 'dkf', 'rdkf']) == 0
    table = (again / 'table.md').read_text()
    assert '`rdkf` against `dkf`' in table and '`dkf` against `rdkf`' in table
    assert table.count('| `short-step` ') == 1 + 8 + 1 + 9 + 9
    assert (out / 'corners.png').stat().st_size > 10000
    assert 'runs; wrote' in capsys.readouterr().out


def test_bad_scenario_is_one_line_and_exit_2(tmp_path, capsys):
    assert robustness.main(['--scenario', 'no-such-scenario', '--no-corners',
                            '--out', str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('imdrive-robustness: error: unknown scenario') and err.count('\n') == 1


def _short_study(tmp_path, *args: str):
    """Run the study of the DKF on the short scenario with ``args``; return its directory."""
    path = tmp_path / 'short.yaml'
    path.write_text(SHORT)
    out = tmp_path / 'out'
    argv = [a.replace('SHORT', str(path)) for a in args]
    assert robustness.main([*argv, '--estimator', 'dkf', '--workers', '1', '--no-plot',
                            '--out', str(out)]) == 0
    return out


def test_plant_deviations_replace_the_cube(tmp_path):
    out = _short_study(tmp_path, '--no-nominal', '--corner-scenario', 'SHORT', '--plant',
                       'R_s=+20%', '--plant', 'R_s=-20%,R_r=+30%')
    records = json.loads((out / 'results.json').read_text())
    assert [r['plant'] for r in records] == [{'R_s': 0.2}, {'R_r': 0.3, 'R_s': -0.2}]
    table = (out / 'table.md').read_text()
    assert '`short-step` R_s+20% |' in table and '`short-step` R_r+30% R_s-20% |' in table


def test_the_inverter_of_every_run_is_chosen_and_said(tmp_path, capsys):
    out = _short_study(tmp_path, '--no-corners', '--scenario', 'SHORT', '--inverter',
                       'realistic', '--compensation-error', '-0.2')
    (rec,) = json.loads((out / 'results.json').read_text())
    assert rec['inverter'] == 'realistic' and rec['compensation_error'] == -0.2
    assert "The plant's inverter: realistic, compensation error -20 %." in \
        (out / 'table.md').read_text()
    assert robustness.main(['--compensation-error', '0.1', '--out', str(out)]) == 2
    assert '--compensation-error needs --inverter' in capsys.readouterr().err


def test_a_deviated_plant_runs_on_the_chosen_inverter(monkeypatch):
    import imdrive_sensorless.core.sim.robustness as study
    from imdrive_sensorless.core.sim.scenario import Scenario
    seen = []

    class Stop(Exception):
        pass

    def capture(sc, *args, **kwargs):
        seen.append(sc)
        raise Stop

    monkeypatch.setattr(study, 'simulate', capture)
    sc = Scenario.from_mapping(yaml.safe_load(SHORT), where='short')
    with pytest.raises(Stop):
        study.run_case(Case('short', (('R_s', 0.2),), 'dkf', 0, 'realistic', -0.2), sc)
    (ran,) = seen
    assert ran.plant_deviations['R_s'] == 0.2 and ran.inverter == study.INVERTERS['realistic']
    assert ran.voltage_input().error_voltage == pytest.approx(0.8 * ran.inverter.error_voltage)


@pytest.mark.parametrize('bad, says', [('R_x=+20%', 'not a motor parameter'),
                                       ('L_s=+20%', 'the cube varies R_s, R_r, L_m, not L_s'),
                                       ('R_s', 'expects KEY=VALUE'),
                                       ('R_s=-150%', 'above -100%'),
                                       ('R_s=abc', 'an absolute value > 0 or a change'),
                                       ('R_s=-3.0', 'an absolute value > 0 or a change')])
def test_bad_plant_deviation_is_one_line(tmp_path, capsys, bad, says):
    assert robustness.main(['--no-nominal', '--plant', bad, '--out', str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('imdrive-robustness: error: --plant') and says in err, err
    assert err.count('\n') == 1


def test_an_absolute_plant_value_is_the_same_run_as_its_percentage(tmp_path):
    from imdrive_sensorless.core.params import SUBSTITUTE_750W
    r_s = SUBSTITUTE_750W.R_s * 1.2
    plants = [robustness._plants([item], ('paper-load',))[0]
              for item in ('R_s=+20%', f'R_s={r_s!r}')]
    assert plants[0] == {'R_s': 0.2} and plants[1] == pytest.approx(plants[0], rel=1e-12)


def test_variants_are_valid_configs():
    from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
    for kind, overrides in VARIANTS.values():
        EstimatorConfig(kind=kind, **overrides)


def _record(variant, seed, stable, rms, window='w', scenario='s'):
    return {'scenario': scenario, 'corner': 'nominal', 'variant': variant, 'seed': seed,
            'stable': stable, 'windows': {window: {'speed_error_rms_rad_s': rms}}}


@pytest.mark.parametrize('a, b, verdict', [
    ((True, 0.10), (True, 0.30), 'beats'), ((True, 0.30), (True, 0.31), 'ties'),
    ((True, 0.50), (True, 0.20), 'loses'), ((True, 5.0), (False, 0.1), 'beats'),
    ((False, 0.1), (True, 5.0), 'loses'), ((False, 0.1), (False, 9.0), 'both unstable')])
def test_versus_says_beats_ties_or_loses(a, b, verdict):
    results = [_record('x', 0, True, 0.01), _record('y', 0, True, 0.01),
               _record('x', 1, *a), _record('y', 1, *b), _record('z', 0, False, 0.0)]
    row, = versus(results, 'x', 'y')
    assert row['verdict'] == verdict and row['runs'] == 2
    assert row['x'] == max(0.01, a[1]) and row['y_stable'] == 1 + b[0]
