"""
The optional libraries (no rosdep key): absent, each feature names its extra.

Every other command still works without them.

Each case runs in a child interpreter where the libraries are blocked (``sys.modules[name] =
None`` makes ``import name`` raise ImportError), as on a Jazzy install that ran ``rosdep
install`` and no pip extra.
"""

import importlib.metadata
import re
import subprocess
import sys

from imdrive_sensorless.optional import EXTRAS
import pytest

BLOCKED = sorted(EXTRAS)

SCENARIO = """
name: optional-short
duration_s: 0.3
speed_reference: [[0.0, 0.0], [0.1, 0.0], [0.1, 20.0], [0.3, 20.0]]
"""

SPEC = """
name: optional-spec
scenarios: [{path}]
estimators: {{dkf: dkf}}
seeds: [0]
"""


def _run_blocked(code: str, blocked=BLOCKED, cwd=None) -> subprocess.CompletedProcess:
    prelude = 'import sys\n' + ''.join(f'sys.modules[{m!r}] = None\n' for m in blocked)
    return subprocess.run([sys.executable, '-c', prelude + code], capture_output=True,
                          text=True, timeout=300, cwd=cwd)


def _main(module: str, argv: list[str]) -> str:
    return (f'from imdrive_sensorless.{module} import main\n'
            f'try:\n    rc = main({argv!r})\nexcept SystemExit as e:\n    rc = e.code\n'
            'sys.exit(rc or 0)\n')


def test_setup_declares_the_extras_the_code_names():
    dist = importlib.metadata.distribution('imdrive_sensorless')
    extras = set(dist.metadata.get_all('Provides-Extra'))
    requires = dist.requires or []
    for module, (extra, package, _) in EXTRAS.items():
        assert extra in extras, extra
        marker = re.compile(r'^' + re.escape(package) + r'\b.*extra == .' + extra + '.')
        assert any(marker.match(r) for r in requires), (package, extra, requires)
        base = [r for r in requires if r.startswith(package) and 'extra ==' not in r]
        assert not base, f'{package} is an extra, not an install requirement: {base}'


@pytest.mark.parametrize('case', ['run', 'report'])
def test_the_sweep_without_pyarrow_names_the_parquet_extra(tmp_path, case):
    scen = tmp_path / 'short.yaml'
    scen.write_text(SCENARIO)
    spec = tmp_path / 'spec.yaml'
    spec.write_text(SPEC.format(path=scen))
    argv = [str(spec), '--out', str(tmp_path / 'out')] if case == 'run' else \
        ['report', str(tmp_path)]
    res = _run_blocked(_main('cli.sweep', argv), blocked=['pyarrow'])
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "needs the 'pyarrow' package" in lines[0]
    assert "pip install 'imdrive_sensorless[parquet]'" in lines[0]


def test_the_dask_backend_without_distributed_names_the_dask_extra(tmp_path):
    scen = tmp_path / 'short.yaml'
    scen.write_text(SCENARIO)
    spec = tmp_path / 'spec.yaml'
    spec.write_text(SPEC.format(path=scen))
    res = _run_blocked(_main('cli.sweep', [str(spec), '--out', str(tmp_path / 'out'),
                                           '--backend', 'dask', '--scheduler',
                                           'tcp://127.0.0.1:1']), blocked=['distributed'])
    assert res.returncode == 2, res.stderr
    line, = res.stderr.strip().splitlines()
    assert "needs the 'distributed' package" in line
    assert "pip install 'imdrive_sensorless[dask]'" in line


def test_the_live_view_without_foxglove_names_the_live_extra(tmp_path):
    scen = tmp_path / 'short.yaml'
    scen.write_text(SCENARIO)
    res = _run_blocked(_main('cli.sim', ['--scenario', str(scen), '--foxglove', '0',
                                         '--out', str(tmp_path / 'out')]),
                       blocked=['foxglove'])
    assert res.returncode == 2, res.stderr
    line, = res.stderr.strip().splitlines()
    assert "needs the 'foxglove-sdk' package" in line
    assert "pip install 'imdrive_sensorless[live]'" in line
    assert not (tmp_path / 'out' / 'metrics.json').exists()


def test_the_observer_check_without_motulator_names_the_crosscheck_extra(tmp_path):
    res = _run_blocked(_main('cli.observer_check', ['--out', str(tmp_path / 'out')]),
                       blocked=['motulator'])
    assert res.returncode == 2, res.stderr
    line, = res.stderr.strip().splitlines()
    assert ('imdrive-observer-check, imdrive-pwm-check and imdrive-fw-check (Python >= 3.12) '
            "needs the 'motulator' package") in line
    assert "pip install 'imdrive_sensorless[crosscheck]'" in line
    assert not (tmp_path / 'out').exists()


@pytest.mark.parametrize('module', ['cli.pwm_check', 'cli.fw_check'])
def test_the_motulator_checks_without_motulator_name_the_crosscheck_extra(tmp_path, module):
    res = _run_blocked(_main(module, ['--out', str(tmp_path / 'out')]), blocked=['motulator'])
    assert res.returncode == 2, res.stderr
    line, = res.stderr.strip().splitlines()
    assert "(Python >= 3.12) needs the 'motulator' package" in line
    assert "pip install 'imdrive_sensorless[crosscheck]'" in line
    assert not (tmp_path / 'out').exists()


def test_every_other_command_works_without_the_optional_libraries(tmp_path):
    scripts = [ep for ep in importlib.metadata.entry_points(group='console_scripts')
               if ep.value.startswith('imdrive_sensorless.')]
    assert len(scripts) >= 10
    for ep in scripts:
        module, func = ep.value.split(':')
        argv = ['prog', '--help'] if '.nodes.' in module else ['--help']
        code = (f'import {module} as m\ntry:\n    rc = m.{func}({argv!r})\n'
                'except SystemExit as e:\n    rc = e.code\nsys.exit(rc or 0)\n')
        res = _run_blocked(code)
        assert res.returncode == 0, (ep.name, res.stderr[-2000:])
        assert 'Traceback' not in res.stderr, (ep.name, res.stderr[-2000:])
    scen = tmp_path / 'short.yaml'
    scen.write_text(SCENARIO)
    res = _run_blocked(_main('cli.sim', ['--scenario', str(scen), '--estimator', 'dkf',
                                         '--out', str(tmp_path / 'sim'), '--bag',
                                         str(tmp_path / 'bag')]))
    assert res.returncode == 0, res.stderr[-2000:]
    assert (tmp_path / 'sim' / 'metrics.json').exists()
    res = _run_blocked(_main('cli.replay', [str(tmp_path / 'bag'), '--estimator', 'dkf',
                                            '--out', str(tmp_path / 'replay')]))
    assert res.returncode == 0, res.stderr[-2000:]
