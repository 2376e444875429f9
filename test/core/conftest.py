"""Shared data for the estimator tests: open-loop V/f runs of the plant core with sensor noise."""

from imdrive_sensorless.core.drive.load import LoadProfile
from imdrive_sensorless.core.drive.openloop import vf_run, VfProfile
from imdrive_sensorless.core.drive.plant import PlantConfig
from imdrive_sensorless.core.drive.sensors import CurrentSensorConfig
import numpy as np
import pytest

NOISY = CurrentSensorConfig(noise_std_a=0.02, adc_bits=12)


@pytest.fixture(scope='session')
def vf_data():
    """3.5 s: 12 V DC pre-flux 0.5 s, V/f ramp to 40 Hz in 1.5 s, 3 N m load at 2.5 s."""
    cfg = PlantConfig(sensors=NOISY, load=LoadProfile(steps=((2.5, 3.0),)))
    return vf_run(cfg, VfProfile(), np.random.default_rng(0))


@pytest.fixture(scope='session')
def vf_data_low_preflux():
    """Return the same run with an 8 V pre-flux (0.49 Wb): where the RDKF start-up fails."""
    cfg = PlantConfig(sensors=NOISY, load=LoadProfile(steps=((2.5, 3.0),)))
    return vf_run(cfg, VfProfile(preflux_v=8.0), np.random.default_rng(0))
