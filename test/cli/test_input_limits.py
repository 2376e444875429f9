"""
Inputs that crashed or hung a tool: each is one line on stderr (or the node's log) and exit 2.

A scenario name longer than a file name, sweep specs of a billion runs, 50 MB files, a binary
spec, a Ctrl-C while a command works: no traceback, no MemoryError, nothing hangs.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from imdrive_sensorless.config import MAX_CONFIG_BYTES
import pytest

BIN = Path(sys.executable).parent
SHORT = """
name: limits-short
duration_s: 0.3
speed_reference: [[0.0, 0.0], [0.1, 0.0], [0.1, 30.0], [0.3, 30.0]]
"""


def _run(*cmd, timeout=120, **kw):
    res = subprocess.run([str(BIN / cmd[0]), *map(str, cmd[1:])], capture_output=True,
                         text=True, timeout=timeout, env=dict(os.environ), **kw)
    out = res.stdout + res.stderr
    assert 'Traceback' not in out and 'MemoryError' not in out, out
    return res.returncode, out


LONG_NAME = 'x' * 300


@pytest.mark.parametrize('cmd', [
    ('imdrive-sim', '--scenario', LONG_NAME, '--no-plot', '--out', 'OUT'),
    ('plant_node', '--ros-args', '-p', f'scenario:={LONG_NAME}'),
    ('estimator_node', '--ros-args', '-p', f'scenario:={LONG_NAME}'),
    ('controller_node', '--ros-args', '-p', f'scenario:={LONG_NAME}'),
])
def test_a_scenario_name_longer_than_a_file_name_is_one_line(cmd, tmp_path):
    cmd = [str(tmp_path / 'out') if c == 'OUT' else c for c in cmd]
    code, out = _run(*cmd)
    assert code == 2 and 'longer than a file name can be (255)' in out, out


def _spec(tmp_path, body: str) -> Path:
    (tmp_path / 'short.yaml').write_text(SHORT)
    path = tmp_path / 'spec.yaml'
    path.write_text(f'name: big\nscenarios: [{tmp_path / "short.yaml"}]\n'
                    f'estimators: {{rdkf: rdkf}}\n{body}')
    return path


GRIDS = 'parameters:\n' + ''.join(
    f'  {p}: [{", ".join(str(0.01 * j) for j in range(10))}]\n'
    for p in ('plant.R_s', 'plant.R_r', 'plant.L_m', 'design.R_s', 'design.R_r', 'design.L_m',
              'estimator.q_flux', 'estimator.tls_mu', 'load.max_n_m'))


@pytest.mark.parametrize('body, words', [
    ('parameters: {plant.R_s: {uniform: [-0.1, 0.1]}}\ndraws: 1000000000\n', 'draws'),
    ('seeds: {count: 1000000000}\n', 'seeds'),
    (GRIDS, '1000000000 runs'),
])
def test_a_sweep_of_a_billion_runs_is_refused_before_it_is_expanded(tmp_path, body, words):
    spec = _spec(tmp_path, body)
    code, out = _run('imdrive-sweep', spec, '--out', tmp_path / 'out', timeout=60)
    assert code == 2 and words in out and '--max-runs' in out, out
    assert not (tmp_path / 'out').exists()


def test_max_runs_raises_the_limit_and_names_the_count(tmp_path):
    spec = _spec(tmp_path, 'parameters: {plant.R_s: [0.0, 0.1]}\nseeds: {count: 10}\n')
    code, out = _run('imdrive-sweep', spec, '--out', tmp_path / 'out', '--max-runs', '10')
    assert code == 2 and '20 runs (1 scenarios x 1 estimators x grids 2 x 1 draws x 10 seeds)' \
        in out and 'more than 10' in out, out


def _big_profile(path: Path) -> None:
    """Write a scenario whose speed profile makes the file 50 MB."""
    with open(path, 'w') as fh:
        fh.write('name: big\nduration_s: 1.0\nspeed_reference:\n')
        row = '  - [0.5, 10.0]\n'
        fh.write(row * (50 * 2**20 // len(row)))


def test_files_over_the_size_limit_are_refused_by_name(tmp_path):
    big = tmp_path / 'big.yaml'
    _big_profile(big)
    code, out = _run('imdrive-sim', '--scenario', big, '--no-plot', '--out', tmp_path / 'o')
    assert code == 2 and f'{big}: 50.0 MiB is over the 1 MiB' in out, out
    params = tmp_path / 'params.yaml'
    with open(params, 'w') as fh:
        fh.write('estimator:\n  ros__parameters:\n    q_flux: 0.02\n')
        fh.write('#' * 50 * 2**20 + '\n')
    code, out = _run('estimator_node', '--ros-args', '--params-file', params)
    assert code == 2 and 'params file' in out and 'MiB is over the 1 MiB' in out, out
    assert MAX_CONFIG_BYTES == 2**20


def test_a_long_description_is_refused_and_not_echoed(tmp_path):
    path = tmp_path / 'desc.yaml'
    path.write_text(SHORT + 'description: "' + 'y' * 50000 + '"\n')
    code, out = _run('imdrive-sim', '--scenario', path, '--no-plot', '--out', tmp_path / 'o')
    assert code == 2 and 'description: a text of at most 2000 characters' in out, out
    assert len(out) < 1000


def test_a_binary_sweep_spec_is_named(tmp_path):
    png = tmp_path / 'plot.png'
    png.write_bytes(b'\x89PNG\r\n\x1a\n' + bytes(range(256)) * 4)
    code, out = _run('imdrive-sweep', png, '--out', tmp_path / 'out')
    assert code == 2 and f'{png}: not UTF-8 text' in out, out


def test_ctrl_c_during_a_long_load_is_one_line_and_130(tmp_path):
    # a scenario just under the size limit: its speed profile takes seconds to parse
    path = tmp_path / 'long.yaml'
    with open(path, 'w') as fh:
        fh.write('name: long\nduration_s: 1.0\nspeed_reference:\n')
        row = '  - [0.5, 10.0]\n'
        fh.write(row * ((MAX_CONFIG_BYTES - 100) // len(row)))
    # SIGINT as a terminal has it: a pytest-xdist worker ignores it, and a child inherits that
    proc = subprocess.Popen([str(BIN / 'imdrive-sim'), '--scenario', str(path), '--no-plot',
                             '--out', str(tmp_path / 'out')], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    time.sleep(5.0)                       # imported (about 1 s), parsing (8 s or more)
    proc.send_signal(signal.SIGINT)
    out = proc.communicate(timeout=120)[0]
    assert proc.returncode == 130 and 'imdrive-sim: interrupted' in out, out
    assert 'Traceback' not in out and 'KeyboardInterrupt' not in out, out


def test_a_sweep_spec_name_longer_than_a_file_name_is_one_line(tmp_path):
    code, out = _run('imdrive-sweep', LONG_NAME, '--out', tmp_path / 'out')
    assert code == 2 and 'File name too long' in out, out
