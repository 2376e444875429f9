"""A flying start catches a turning machine that a plain restart loses."""

from imdrive_sensorless.core.control.controller import PICascade
from imdrive_sensorless.core.drive.plant import DrivePlant
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
from imdrive_sensorless.core.estimation.factory import make_estimator
from imdrive_sensorless.core.estimation.flying_start import candidate_speeds, FlyingStart
from imdrive_sensorless.core.sim.scenario import Scenario
import numpy as np
import pytest
import yaml

SCENARIO = """
name: flying
duration_s: 2.5
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, REF], [2.5, REF]]
estimator:
  overrides: {q_flux: 2.0e-2}
"""
K_RESTART = 8000            # 0.17 s after the 40 rad/s step: the machine turns at ~40 rad/s


def _run(restart: str, coast: int = 0, w_ref: float = 40.0):
    """
    Close the loop on a DKF; at K_RESTART the estimator is lost and restarts.

    For ``coast`` samples before the restart nothing drives the machine: the plant applies the
    zero voltage vector (a shorted stator, which brakes it; a plant node whose gates are off
    leaves the stator open and the machine coasts) and the controller, with no estimate to act
    on, does not step.
    """
    sc = Scenario.from_mapping(yaml.safe_load(SCENARIO.replace('REF', str(w_ref))),
                               where='flying')
    pc = sc.plant_config()
    plant = DrivePlant(pc, np.random.default_rng(0))
    cfg = sc.estimator_config('dkf')
    est = make_estimator(cfg)
    ctrl = PICascade(sc.controller_config('sensorless'))
    s = plant.sample
    est.reset(s.i_s_ab_meas)
    w_fb, psi_fb = 0.0, 0j
    n = int(round(sc.duration_s / pc.T_s))
    w_true, w_est = np.empty(n), np.empty(n)
    search = None
    for k in range(n):
        i_k = s.i_s_ab_meas
        if K_RESTART <= k < K_RESTART + coast:
            s = plant.step(0j)
            w_true[k], w_est[k] = s.w_mech, np.nan
            continue
        if k == K_RESTART + coast:
            if restart == 'flying':
                search = FlyingStart(cfg, i_k, candidate_speeds(150.0, 15.0), window=600)
            else:
                est = make_estimator(cfg)
                est.reset(i_k)
        u = ctrl.step(sc.speed_reference(k * pc.T_s), w_fb, psi_fb, i_k)
        s = plant.step(u)
        if search is not None:
            e = search.step(u, s.i_s_ab_meas)
            if search.done:
                est, search = search.chosen, None
        else:
            e = est.step(u, s.i_s_ab_meas)
        w_fb, psi_fb = e.w_mech, e.psi_r_ab
        w_true[k], w_est[k] = s.w_mech, e.w_mech
    return w_true, w_est


def test_flying_start_recovers_where_a_plain_restart_diverges():
    w, w_hat = _run('flying')
    last = slice(-6000, None)                      # the last 0.5 s (restart + 1.3 s on)
    assert np.max(np.abs(w_hat[last] - w[last])) < 2.0
    assert np.max(np.abs(w[last] - 40.0)) < 3.0
    w0, w0_hat = _run('plain')                     # the same restart without the search
    assert np.max(np.abs(w0_hat[last] - w0[last])) > 10.0


@pytest.mark.parametrize('w_ref, coast', [(40.0, 1000), (40.0, 6000), (100.0, 2000),
                                          (-60.0, 3000)])
def test_flying_start_recovers_after_the_machine_coasted(w_ref, coast):
    # the zero vector brakes the machine (40 rad/s -> ~5 rad/s in 1000 samples) and the flux
    # decays: the restart meets any speed between standstill and the reference. A flying start
    # whose candidates kept the start-up adaptation freeze (adapt_after_s) lost 2 of 5 such
    # coasts at 40 rad/s and tripped at 100 rad/s; preset_speed lifts the freeze
    w, w_hat = _run('flying', coast, w_ref)
    assert np.max(np.abs(w[K_RESTART:K_RESTART + coast][-1])) < 0.8 * abs(w_ref)   # it slowed
    last = slice(-3600, None)                      # the last 0.3 s
    assert np.max(np.abs(w_hat[last] - w[last])) < 2.0
    assert np.max(np.abs(w[last] - w_ref)) < 3.0


def test_flying_start_rejects_bad_settings():
    with pytest.raises(ValueError, match='window'):
        FlyingStart(EstimatorConfig(), 0j, [0.0], window=0)
    with pytest.raises(ValueError, match='innovation'):
        FlyingStart(EstimatorConfig(kind='mras'), 0j, [0.0])
    with pytest.raises(ValueError, match='positive'):
        candidate_speeds(0.0, 10.0)
    assert list(candidate_speeds(30.0, 15.0)) == [-30.0, -15.0, 0.0, 15.0, 30.0]
