"""The reduced-order flux observer (kind 'rfo'): its discretisation, tracking, R_s, motulator."""

import cmath
import math
import sys

from imdrive_sensorless.core.drive.load import LoadProfile
from imdrive_sensorless.core.drive.openloop import vf_run, VfProfile
from imdrive_sensorless.core.drive.plant import PlantConfig
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
from imdrive_sensorless.core.estimation.factory import make_estimator
from imdrive_sensorless.core.estimation.reduced_observer import (hold_equivalent, inverse_gamma,
                                                                 ReducedOrderObserver)
from imdrive_sensorless.core.params import detune, SUBSTITUTE_750W
import numpy as np
import pytest
from scipy.integrate import solve_ivp


@pytest.fixture(scope='module')
def low_speed_run():
    """Open loop to 2 Hz, a 2 N m load from 1 s: where R_s matters most."""
    return vf_run(PlantConfig(load=LoadProfile(steps=((1.0, 2.0),))),
                  VfProfile(duration_s=4.0, frequency_hz=2.0, ramp_s=0.5),
                  np.random.default_rng(0))


@pytest.mark.parametrize('w', [0.0, 314.0, -2000.0])
def test_the_hold_equivalent_is_the_exact_solution(w):
    # dpsi/dt = u_stator(t) + v - j w psi in a frame turning at w: u held in stator
    # coordinates turns backwards in the frame, v is held in the frame
    T, psi0, u, v = 1 / 12000, 0.3 + 0.4j, 50 - 20j, -3 + 7j

    def rhs(t, x):
        psi = complex(x[0], x[1])
        d = u * cmath.exp(-1j * w * t) + v - 1j * w * psi
        return [d.real, d.imag]
    sol = solve_ivp(rhs, (0, T), [psi0.real, psi0.imag], rtol=1e-12, atol=1e-15)
    phi, gam = hold_equivalent(T, w)
    assert phi * (psi0 + T * u) + gam * v == pytest.approx(complex(*sol.y[:, -1]), abs=1e-12)


def test_the_inverse_gamma_model_is_the_same_machine():
    p = SUBSTITUTE_750W
    R_R, L_sgm, L_M = inverse_gamma(p.R_s, p.R_r, p.L_s, p.L_r, p.L_m)
    assert L_sgm == pytest.approx(p.sigma_L_s) and L_sgm + L_M == pytest.approx(p.L_s)
    assert R_R / L_M == pytest.approx(1 / p.T_r)


def test_the_observer_tracks_an_open_loop_run():
    run = vf_run(PlantConfig(load=LoadProfile(steps=((2.5, 3.0),))), VfProfile(),
                 np.random.default_rng(1))
    e = make_estimator(EstimatorConfig(kind='rfo')).run(run.u_applied, run.i_s_ab_meas, i0=0j)
    late = run.t_s > 1.0
    assert np.sqrt(np.mean((e.w_mech - run.w_mech)[late] ** 2)) < 0.5
    assert np.max(np.abs(e.psi_r_ab - run.psi_r_ab)[late]) < 0.01 * np.max(np.abs(run.psi_r_ab))


@pytest.mark.parametrize('adapt', [False, True])
def test_the_stator_resistance_adaptation_removes_an_r_s_error(low_speed_run, adapt):
    run = low_speed_run
    cfg = EstimatorConfig(kind='rfo', motor=detune(SUBSTITUTE_750W, R_s=0.3),
                          rs_adaptation=adapt, rs_adaptation_time_s=0.3)
    est = make_estimator(cfg)
    e = est.run(run.u_applied, run.i_s_ab_meas, i0=0j)
    late = run.t_s > 3.0
    bias = abs(np.mean((e.w_mech - run.w_mech)[late]))
    if adapt:              # 4.68 ohm -> the machine's 3.6 (measured 3.603), the bias gone
        assert est.R_s == pytest.approx(SUBSTITUTE_750W.R_s, rel=0.01) and bias < 0.05
    else:                  # a 30 % R_s error at 4 rad/s under load: 1.19 rad/s off
        assert est.R_s == pytest.approx(1.3 * SUBSTITUTE_750W.R_s) and bias > 0.5


def test_a_bad_sample_is_rejected_and_the_observer_goes_on(low_speed_run):
    run = low_speed_run
    u, i = run.u_applied.copy(), run.i_s_ab_meas.copy()
    i[30000], u[30001], i[30002] = complex(math.nan, 0), complex(math.inf, 0), 500.0
    ok = make_estimator(EstimatorConfig(kind='rfo')).run(run.u_applied, run.i_s_ab_meas, i0=0j)
    e = make_estimator(EstimatorConfig(kind='rfo')).run(u, i, i0=0j)
    assert list(np.flatnonzero(e.rejected)) == [30000, 30001, 30002]
    assert np.all(np.isfinite(e.w_mech)) and not e.diverged.any()
    assert abs(e.w_mech[-1] - ok.w_mech[-1]) < 0.05


def test_a_held_speed_stays_until_released():
    est = ReducedOrderObserver(EstimatorConfig(kind='rfo'))
    est.preset_speed(200.0, hold=True)
    run = vf_run(PlantConfig(), VfProfile(duration_s=1.0), np.random.default_rng(0))
    e = est.run(run.u_applied, run.i_s_ab_meas)
    assert np.all(e.w_el == 200.0) and not e.adapting.any()
    est.release_speed()
    assert est.step(run.u_applied[-1], run.i_s_ab_meas[-1]).w_el != 200.0


@pytest.mark.skipif(sys.version_info < (3, 12), reason='motulator needs Python >= 3.12')
def test_the_observer_agrees_with_motulator():
    """imdrive-observer-check's comparison: the same samples into both (docs/findings.md)."""
    motulator = pytest.importorskip('motulator.drive.control.im')
    from imdrive_sensorless.cli.observer_check import compare, DEFAULT_BOUND
    r = compare(motulator)
    assert r['flux_difference_max_relative'] < DEFAULT_BOUND
    assert r['speed_difference_max_rad_s'] < DEFAULT_BOUND * 1200.0
    assert r['speed_error_rms_rad_s']['imdrive_rfo'] < 0.5


def test_the_observer_holds_the_detuned_step_on_the_current_model_during_the_pre_flux():
    # the start-up freeze runs the current model alone (reduced_observer's docstring): with the
    # design 30 % off in R_s and R_r and 20 % in L_m, adapting from the first sample let the
    # estimate drift to 30 rad/s at standstill and over-flux the machine 4x (seeds 1, 2), and a
    # held speed with the correction on ran the machine to -64 rad/s
    from imdrive_sensorless.config import load_scenario
    from imdrive_sensorless.core.sim.closed_loop import Run, simulate_batch
    from imdrive_sensorless.core.sim.metrics import PRE_FLUX_S, stable
    runs = [Run(load_scenario('paper-step-detuned'), 'rfo', 'sensorless', seed)
            for seed in (0, 1, 2)]
    for r in simulate_batch(runs):
        pre = r.t_s < PRE_FLUX_S
        assert np.max(np.abs(r.w_mech[pre])) < 0.5 and np.all(r.w_est[pre] == 0.0)
        assert np.max(np.abs(r.psi_r[pre])) < 1.3 * r.flux_reference_wb
        assert stable(r)
