"""``imdrive-identify`` on a bag that ``imdrive-record`` took from the three node processes."""

import json
import subprocess

from imdrive_sensorless.config import load_yaml, package_config_dir
from imdrive_sensorless.core.params import SUBSTITUTE_750W
import pytest
from ros_harness import executable
import yaml

pytestmark = pytest.mark.ros


def test_identify_a_recorded_bag(tmp_path):
    # the hot-rotor identification cut to its first speed steps, so the lockstep run is short
    data = load_yaml(package_config_dir() / 'scenarios' / 'identification-hot-rotor.yaml')
    data.update(name='identification-short', duration_s=1.0, windows={})
    sc = tmp_path / 'identification-short.yaml'
    sc.write_text(yaml.safe_dump(data))
    demo = subprocess.run([str(executable('imdrive-demo')), '--scenario', str(sc), '--out',
                           str(tmp_path / 'demo'), '--replay', 'rdkf'],
                          capture_output=True, text=True, timeout=600)
    assert demo.returncode == 0, demo.stdout + demo.stderr
    bag = tmp_path / 'demo' / 'bag'
    assert (bag / 'metadata.yaml').is_file()                 # recorded by imdrive-record
    rep = tmp_path / 'id.json'
    p = subprocess.run([str(executable('imdrive-identify')), str(bag), '--out',
                        str(tmp_path / 'id.yaml'), '--report', str(rep), '--no-plot'],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    doc = json.loads(rep.read_text())
    assert doc['n_samples'] >= 12000
    r_r = doc['derived']['R_r']['value']
    assert abs(r_r / (1.4 * SUBSTITUTE_750W.R_r) - 1) < 0.02, r_r     # the plant's R_r
    for k in ('R_s', 'L_s', 'T_r'):
        want = SUBSTITUTE_750W.R_s if k == 'R_s' else (
            SUBSTITUTE_750W.L_s if k == 'L_s' else SUBSTITUTE_750W.T_r / 1.4)
        assert abs(doc['identified'][k]['value'] / want - 1) < 0.02, k
