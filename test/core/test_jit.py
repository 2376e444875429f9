"""The compiled kernels: their cache, and the same numbers compiled and in Python."""

import os
from pathlib import Path
import subprocess
import sys

from imdrive_sensorless.core import jit
from imdrive_sensorless.core.control import controller
from imdrive_sensorless.core.control.controller import ControllerConfig, ControllerGains
from imdrive_sensorless.core.drive import plant_step
from imdrive_sensorless.core.drive.plant import PlantConfig
from imdrive_sensorless.core.estimation.batch import BatchEstimator
from imdrive_sensorless.core.estimation.estimator import SensorlessEstimator
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
from imdrive_sensorless.core.estimation.factory import make_estimator
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RUN = """
import numpy as np
from imdrive_sensorless.core import jit
from imdrive_sensorless.core.drive.openloop import vf_run, VfProfile
from imdrive_sensorless.core.drive.plant import PlantConfig
from imdrive_sensorless.core.drive.sensors import CurrentSensorConfig
from imdrive_sensorless.core.estimation.estimator import SensorlessEstimator
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
data = vf_run(PlantConfig(sensors=CurrentSensorConfig(noise_std_a=0.02)),
              VfProfile(duration_s=2.0), np.random.default_rng(0))
s = SensorlessEstimator(EstimatorConfig()).run(data.u_s_ab, data.i_s_ab_meas, i0=0j)
print(jit.cache_dir)
print(*(repr(float(x)) for x in (s.w_mech[-1], abs(s.psi_r_ab[-1]), s.w_mech[12000])))
"""


def _run(env_extra):
    env = {**os.environ, **env_extra}
    res = subprocess.run([sys.executable, '-c', RUN], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=300)
    assert res.returncode == 0, res.stderr
    return res.stdout.split('\n')


def test_the_cache_lives_in_the_directory_named_after_the_sources(tmp_path):
    out = _run({'NUMBA_CACHE_DIR': str(tmp_path)})
    where = Path(out[0])
    assert where.parent == tmp_path and where.name.startswith('kernels-')
    assert where.name == jit.cache_dir.name            # the same sources, the same directory
    assert any(p.suffix == '.nbi' for p in where.rglob('*sensorless_step*')), \
        sorted(where.rglob('*'))[:5]
    again = _run({'NUMBA_CACHE_DIR': str(tmp_path)})  # loaded from the cache: same numbers
    assert again[1] == out[1]


def test_the_python_code_gives_the_compiled_numbers(tmp_path):
    """NUMBA_DISABLE_JIT=1 runs the same code; libm and complex division differ in round-off."""
    compiled = [float(x) for x in _run({'NUMBA_CACHE_DIR': str(tmp_path)})[1].split()]
    python = [float(x) for x in _run({'NUMBA_DISABLE_JIT': '1'})[1].split()]
    assert compiled[0] > 50.0 and compiled[1] > 0.5       # the estimator tracks the machine
    assert np.allclose(compiled, python, rtol=1e-9, atol=0.0), (compiled, python)


def test_a_batch_stream_is_the_single_estimator_exactly(vf_data):
    cfgs = [EstimatorConfig(), EstimatorConfig(kind='dkf', speed_law='rls'),
            EstimatorConfig(q_flux=2e-2, auto_reset=True, w_max_el_rad_s=200.0)]
    u, i = vf_data.u_s_ab[:6000].copy(), vf_data.i_s_ab_meas[:6000].copy()
    u[3000:3010] = np.nan
    batch = BatchEstimator(cfgs).run(u, i, i0=0j)
    for b, cfg in enumerate(cfgs):
        one = SensorlessEstimator(cfg).run(u, i, i0=0j)
        for name, a, c in zip(one._fields, one, batch):
            assert np.array_equal(a, c[:, b], equal_nan=True), (b, name)


def test_a_layout_numbers_its_slots_in_order_blocks_by_their_width():
    slots, n = jit.layout('Demo', 'A B:3 C LIMITS:0 D')
    assert slots == (0, 1, 4, 5, 5) and n == 6
    assert slots.B == 1 and slots._fields == ('A', 'B', 'C', 'LIMITS', 'D')


def test_a_layout_refuses_a_negative_width():
    with pytest.raises(ValueError, match='B has a negative width'):
        jit.layout('Demo', 'A B:-1')


@pytest.mark.parametrize('kind', ['rdkf', 'ekf', 'mras', 'rfo'])
def test_each_kernel_packs_exactly_its_layout(kind):
    est = make_estimator(EstimatorConfig(kind=kind))
    step = type(est).kernel_step
    module = sys.modules[getattr(step, 'py_func', step).__module__]
    assert est._packed.shape == (module.N_PACKED,)


def test_the_plant_packs_exactly_its_layout():
    assert plant_step.pack(PlantConfig()).shape == (plant_step.N_CONSTANTS,)
    assert ControllerGains.design(ControllerConfig()).pack().shape == (len(controller.G),)


def test_an_estimate_series_holds_the_estimate_fields_in_their_order():
    from imdrive_sensorless.core.estimation.estimator import Estimate, EstimateSeries
    from imdrive_sensorless.core.estimation.sensorless_step import _series
    assert EstimateSeries._fields == Estimate._fields
    assert len(_series(3)) == len(Estimate._fields)
