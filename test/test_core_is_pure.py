"""``core`` and ``wire`` import with rclpy (and the bag libraries) unimportable."""

from pathlib import Path
import pkgutil
import subprocess
import sys

import imdrive_sensorless.core as core
import imdrive_sensorless.wire as wire

BLOCKER = r"""
import importlib.abc, sys
BLOCKED = {'rclpy', 'std_msgs', 'sensor_msgs', 'geometry_msgs', 'rosgraph_msgs',
           'diagnostic_msgs', 'rcl_interfaces', 'mcap', 'mcap_ros2', 'rosbags', 'yaml',
           'matplotlib'}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in BLOCKED:
            raise ImportError(f'blocked for this test: {name}')
sys.meta_path.insert(0, Block())
import importlib
for mod in MODULES:
    importlib.import_module(mod)
try:
    import rclpy
except ImportError:
    print('rclpy blocked; core and wire imported:', len(MODULES), 'modules')
else:
    raise SystemExit('the blocker did not work')
"""


def test_core_imports_without_ros():
    modules = [m.name for pkg in (core, wire)
               for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.')]
    modules = ['imdrive_sensorless.core', 'imdrive_sensorless.wire'] + modules
    assert len(modules) > 30 and 'imdrive_sensorless.wire.codec' in modules
    assert 'imdrive_sensorless.core.estimation.estimator' in modules
    code = f'MODULES = {modules!r}\n' + BLOCKER
    root = Path(core.__file__).resolve().parents[2]
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         cwd=root, timeout=60)
    assert res.returncode == 0, res.stderr
    assert 'rclpy blocked' in res.stdout
