"""
``imdrive-sweep``: a short sweep end to end, resume, report, bad input, and a real Dask cluster.

The Dask test starts a ``distributed.LocalCluster`` (a scheduler and two worker processes on
this machine, talking TCP) and checks that every run's row equals the local backend's.
"""

from pathlib import Path
import signal
import socket
import statistics
import subprocess
import sys
import time

from imdrive_sensorless.cli import sweep
import pytest

pacsv = pytest.importorskip('pyarrow.csv')
pq = pytest.importorskip('pyarrow.parquet')

SHORT = """
name: sweep-short
duration_s: 0.6
speed_reference: [[0.0, 0.0], [0.1, 0.0], [0.1, 30.0], [0.6, 30.0]]
load: {steps: [[0.4, 2.0]], mode: brake}
estimator: {overrides: {q_flux: 2.0e-2}}
windows: {after: [0.4, 0.6]}
"""

SPEC = """
name: cli-test
scenarios: [{scenario}]
estimators:
  rdkf: rdkf
  mras: mras
parameters:
  plant.R_s: [-0.2, 0.2]
  plant.R_r: {{uniform: [-0.3, 0.3]}}
draws: 2
seeds: [0]
batch_size: 2
"""


def _write(tmp_path, spec=SPEC):
    scen = tmp_path / 'short.yaml'
    scen.write_text(SHORT)
    path = tmp_path / 'spec.yaml'
    path.write_text(spec.format(scenario=scen))
    return path


def _rows(out):
    table = pq.read_table(out / 'runs.parquet').drop_columns(['batch_wall_s'])
    return table.to_pylist()


def test_sweep_runs_resumes_and_reports(tmp_path, capsys):
    spec = _write(tmp_path)
    full, part = tmp_path / 'full', tmp_path / 'part'
    assert sweep.main([str(spec), '--out', str(full), '--csv']) == 0
    out = capsys.readouterr().out
    assert 'cli-test: 8 runs in 4 batches' in out and '8 runs in' in out
    rows = _rows(full)
    assert [r['run_id'] for r in rows] == list(range(8))
    assert {r['estimator'] for r in rows} == {'rdkf', 'mras'}
    assert all(isinstance(r['after:speed_error_rms_rad_s'], float) for r in rows)
    assert pacsv.read_csv(full / 'runs.csv').num_rows == 8
    # killed after one batch (--limit), then resumed: the same rows
    assert sweep.main([str(spec), '--out', str(part), '--limit', '1']) == 0
    assert '3 batches left' in capsys.readouterr().out
    assert not (part / 'runs.parquet').exists()
    assert sweep.main([str(spec), '--out', str(part), '--resume']) == 0
    assert '2 done before; running 6' in capsys.readouterr().out
    assert _rows(part) == rows
    # the same directory again without --resume: refused, nothing lost
    with pytest.raises(SystemExit) as err:
        sweep.main([str(spec), '--out', str(full)])
    assert err.value.code == 2
    assert 'already holds a sweep' in capsys.readouterr().err
    assert sweep.main(['report', str(full)]) == 0
    report = capsys.readouterr().out
    assert '| sweep-short | after | rdkf | 4 |' in report
    # the slip bound's line: its sign follows the drawn R_r, and the report gives its |value|
    for r in rows:
        assert (r['after:slip_bound_rad_s'] > 0) == (r['p:plant.R_r'] > 0)
    bounds = sorted(abs(r['after:slip_bound_rad_s']) for r in rows)
    line, = [ln for ln in report.splitlines() if '| slip bound |' in ln]
    assert line.startswith('| sweep-short | after | slip bound | 8 | - |')
    assert f'{statistics.median(bounds):.3g}' in line
    assert (full / 'maps.png').stat().st_size > 10_000
    assert (full / 'error_distribution.png').stat().st_size > 10_000


@pytest.mark.parametrize('edit, message', [
    (('plant.R_s: [-0.2, 0.2]', 'plant.R_q: [-0.2, 0.2]'), 'sweep.parameters.plant.R_q: not a'),
    (('plant.R_s: [-0.2, 0.2]', 'plant.R_s: []'), 'sweep.parameters.plant.R_s'),
    (('{{uniform: [-0.3, 0.3]}}', '{{normal: {{mean: 0, std: 0.1}}}}'), 'low'),
    (('mras: mras', 'mras: kalman'), 'sweep.estimators.mras.kind'),
])
def test_bad_specs_fail_in_one_line_before_any_run(tmp_path, capsys, edit, message):
    spec = _write(tmp_path, SPEC.replace(*edit))
    with pytest.raises(SystemExit) as err:
        sweep.main([str(spec), '--out', str(tmp_path / 'o')])
    assert err.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert not (tmp_path / 'o').exists()


def test_a_scheduler_that_does_not_answer(tmp_path, capsys):
    with socket.socket() as s:                     # a port nobody listens on
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    spec = _write(tmp_path)
    with pytest.raises(SystemExit) as err:
        sweep.main([str(spec), '--out', str(tmp_path / 'o'), '--backend', 'dask',
                    '--scheduler', f'tcp://127.0.0.1:{port}'])
    assert err.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and 'does not answer' in lines[0]
    assert not (tmp_path / 'o').exists()


def test_dask_local_cluster_gives_the_local_rows(tmp_path, capsys):
    distributed = pytest.importorskip('distributed')
    spec = _write(tmp_path)
    assert sweep.main([str(spec), '--out', str(tmp_path / 'local')]) == 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None, host='127.0.0.1') as cluster:
        assert sweep.main([str(spec), '--out', str(tmp_path / 'dask'), '--backend', 'dask',
                           '--scheduler', cluster.scheduler_address]) == 0
    assert '(2 workers)' in capsys.readouterr().out
    assert _rows(tmp_path / 'dask') == _rows(tmp_path / 'local')


def test_local_worker_processes_give_the_same_rows(tmp_path):
    spec = _write(tmp_path)
    assert sweep.main([str(spec), '--out', str(tmp_path / 'one')]) == 0
    assert sweep.main([str(spec), '--out', str(tmp_path / 'two'), '--workers', '2']) == 0
    assert _rows(tmp_path / 'two') == _rows(tmp_path / 'one')


def test_a_killed_sweep_resumes_to_the_same_table(tmp_path):
    spec = _write(tmp_path, SPEC.replace('draws: 2', 'draws: 12'))      # 48 runs, 24 batches
    assert sweep.main([str(spec), '--out', str(tmp_path / 'whole')]) == 0
    out = tmp_path / 'killed'
    exe = Path(sys.executable).with_name('imdrive-sweep')
    proc = subprocess.Popen([str(exe), str(spec), '--out', str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while len(list((out / 'parts').glob('batch-*.parquet'))) < 3:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    written = len(list((out / 'parts').glob('batch-*.parquet')))
    assert 3 <= written < 24 and not (out / 'runs.parquet').exists()
    assert sweep.main([str(spec), '--out', str(out), '--resume']) == 0
    assert _rows(out) == _rows(tmp_path / 'whole')
