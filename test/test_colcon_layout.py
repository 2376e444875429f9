"""
``colcon build`` of this package into a temporary workspace: the ament install layout.

Also starts one installed executable, as ``ros2 run`` would after ``source install/setup.bash``,
and sees its node on the ROS graph.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = 'imdrive_sensorless'
pytestmark = pytest.mark.xdist_group('colcon')


@pytest.fixture
def workspace(colcon_workspace):
    return colcon_workspace


def test_installed_layout(workspace):
    prefix = workspace / 'install' / PKG
    for exe in ('plant_node', 'estimator_node', 'controller_node', 'imdrive-stack',
                'imdrive-sim', 'imdrive-demo', 'imdrive-plant', 'imdrive-tune',
                'imdrive-observer-check', 'imdrive-pwm-check', 'imdrive-fw-check'):
        path = prefix / 'lib' / PKG / exe
        assert path.is_file() and os.access(path, os.X_OK), exe
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PKG).is_file()
    assert (prefix / 'share' / PKG / 'package.xml').is_file()
    for sub in ('', 'scenarios', 'faults', 'sweeps', 'presets'):
        shipped = sorted(p.name for p in (ROOT / 'config' / sub).glob('*.yaml'))
        installed = sorted(p.name for p in (prefix / 'share' / PKG / 'config' / sub)
                           .glob('*.yaml'))
        assert shipped and installed == shipped, sub
    assert (prefix / 'share' / PKG / 'config' / 'fastdds_loop.xml').is_file()
    launch = sorted(p.name for p in (prefix / 'share' / PKG / 'launch').iterdir())
    assert launch == sorted(p.name for p in (ROOT / 'launch').glob('*.launch.*')) and launch


def _installed_env(workspace):
    prefix = workspace / 'install' / PKG
    site = next(prefix.glob('lib/python3*/site-packages'))
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(site), env.get('PYTHONPATH', '')]).rstrip(os.pathsep)
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(prefix), env.get('AMENT_PREFIX_PATH', '')])
    return env, site


@pytest.mark.ros
def test_installed_executable_joins_the_graph(workspace):
    import rclpy
    env, site = _installed_env(workspace)
    where = subprocess.run([sys.executable, '-c', 'import imdrive_sensorless as m; '
                            'print(m.__file__)'], env=env, cwd=workspace, capture_output=True,
                           text=True)
    assert where.stdout.strip().startswith(str(site)), where.stdout + where.stderr
    exe = workspace / 'install' / PKG / 'lib' / PKG / 'plant_node'
    proc = subprocess.Popen([str(exe)], env=env, cwd=workspace, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node('layout_probe', context=ctx)
        deadline = time.monotonic() + 30.0
        seen = False
        while time.monotonic() < deadline and not seen:
            seen = 'plant' in node.get_node_names()
            if proc.poll() is not None:
                break
            time.sleep(0.1)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    assert seen, out
    assert proc.returncode == 0, out


def test_installed_kernels_cache_outside_the_package(workspace, tmp_path):
    # an installed package's directory may be read-only: the compiled kernels are cached under
    # the user's cache directory, never beside the sources, and a second process loads them
    env, site = _installed_env(workspace)
    env.pop('NUMBA_CACHE_DIR', None)
    env['XDG_CACHE_HOME'] = str(tmp_path / 'cache')
    env['PYTHONDONTWRITEBYTECODE'] = '1'             # (Python's own .pyc files aside)
    installed = sorted(str(p) for p in (site / PKG).rglob('*'))
    code = ('from imdrive_sensorless.core import jit; '
            'from imdrive_sensorless.core.drive.sensors import phase_currents_to_ab as f; '
            'f(1.0, 2.0); s = f.stats; '
            'print(jit.cache_dir, sum(s.cache_hits.values()), sum(s.cache_misses.values()))')
    out = []
    for _ in range(2):
        r = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                           text=True, timeout=300)
        assert r.returncode == 0, r.stdout + r.stderr
        out.append(r.stdout.split())
    assert out[0][0] == out[1][0] and out[0][0].startswith(str(tmp_path / 'cache'))
    assert out[0][1:] == ['0', '1'] and out[1][1:] == ['1', '0']   # compiled, then loaded
    assert sorted(str(p) for p in (site / PKG).rglob('*')) == installed   # nothing written


def test_package_xml_is_an_ament_python_package():
    # colcon takes a package.xml catkin_pkg cannot parse (e.g. '--' inside an XML comment) for
    # a plain Python package: no ament hooks, and `ros2 launch` does not find the package
    from catkin_pkg.package import parse_package
    pkg = parse_package(str(ROOT / 'package.xml'))
    assert pkg.name == PKG and pkg.get_build_type() == 'ament_python'
