"""A simulated bag of a short scenario, shared by the bag tests."""

from imdrive_sensorless.bag.sim_bag import write_sim_bag
from imdrive_sensorless.config import load_scenario
from imdrive_sensorless.core.sim.closed_loop import simulate
import pytest


@pytest.fixture(scope='session')
def sim_bag(tmp_path_factory, short_step_yaml):
    """Return (scenario path, bag dir, SimResult) of a DKF run written with write_sim_bag."""
    d = tmp_path_factory.mktemp('simbag')
    sc_path = d / 'ros-short.yaml'
    sc_path.write_text(short_step_yaml)
    sc = load_scenario(sc_path)
    res = simulate(sc, 'dkf', 'sensorless')
    bag = write_sim_bag(d / 'bag', res, sc.plant_config().T_s,
                        sc.controller_config('sensorless').motor.k_t)
    return sc_path, bag, res
