"""A simulated bag of a short scenario, shared by the bag tests."""

from imdrive_sensorless.bag.topics import write_sim_bag
from imdrive_sensorless.config import load_scenario
from imdrive_sensorless.core.closed_loop import simulate
import pytest

SHORT = """
name: bag-short
description: 40 rad/s step at 0.5 s, for the bag tests
duration_s: 0.7
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 40.0], [0.7, 40.0]]
load: {steps: [[0.6, 1.0]], mode: brake}
estimator:
  overrides: {q_flux: 2.0e-2}
"""


@pytest.fixture(scope='session')
def sim_bag(tmp_path_factory):
    """Return (scenario path, bag dir, SimResult) of a DKF run written with write_sim_bag."""
    d = tmp_path_factory.mktemp('simbag')
    sc_path = d / 'bag-short.yaml'
    sc_path.write_text(SHORT)
    sc = load_scenario(sc_path)
    res = simulate(sc, 'dkf', 'sensorless')
    bag = write_sim_bag(d / 'bag', res, sc.plant_config().T_s,
                        sc.controller_config('sensorless').motor.k_t)
    return sc_path, bag, res
