"""Sensorless estimators on plant-core data, run/step/batch identities, bad samples, health."""

from imdrive_sensorless.core.estimation.batch import BatchEstimator
from imdrive_sensorless.core.estimation.estimator import SensorlessEstimator
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
from imdrive_sensorless.core.estimation.factory import make_estimator
from imdrive_sensorless.core.params import detune, SUBSTITUTE_750W
import numpy as np
import pytest

# Bound on the speed error for t >= 1.5 s (the last 0.5 s of the ramp to 40 Hz, then a
# 3 N m load step at 2.5 s): RMS 1 rad/s and peak 5 rad/s mechanical. The paper reports
# |error| < 1 rad/s at no load with a 1024-ppr encoder as reference; the peak allows the
# tracking lag of the ramp (about 170 rad/s^2) and the load-step transient.
RMS_BOUND, MAX_BOUND, MEAN_BOUND = 1.0, 5.0, 0.3


def _errors(run, series, t_from=1.5):
    m = run.t_s >= t_from
    e = series.w_mech[m] - run.w_mech[m]
    return np.sqrt(np.mean(e ** 2)), np.max(np.abs(e)), np.mean(e)


@pytest.mark.parametrize('kind,law', [('dkf', 'tls'), ('rdkf', 'tls'), ('dkf', 'rls'),
                                      ('rdkf', 'rls')])
def test_sensorless_speed_tracks_within_the_bound(vf_data, kind, law):
    est = SensorlessEstimator(EstimatorConfig(kind=kind, speed_law=law))
    series = est.run(vf_data.u_s_ab, vf_data.i_s_ab_meas, i0=0j)
    rms, peak, mean = _errors(vf_data, series)
    assert rms < RMS_BOUND and peak < MAX_BOUND and abs(mean) < MEAN_BOUND, (rms, peak, mean)
    assert not series.diverged[-1] and series.rejected_count[-1] == 0
    assert not np.any(np.isnan(series.w_el))


@pytest.mark.parametrize('kind', ['ekf', 'mras'])
def test_baselines_track(vf_data, kind):
    series = make_estimator(EstimatorConfig(kind=kind)).run(vf_data.u_s_ab,
                                                            vf_data.i_s_ab_meas, i0=0j)
    rms, peak, _ = _errors(vf_data, series)
    assert rms < 2.0 and peak < 5.0, (rms, peak)


def _flux_with_true_speed(data, cfg):
    est = SensorlessEstimator(cfg.replace(adapt_after_s=1e9))         # no adaptation
    est.reset(0j)
    psi = []
    for k, (u, i) in enumerate(zip(data.u_s_ab, data.i_s_ab_meas)):
        est.w_el = 2.0 * (data.w_mech[k - 1] if k else 0.0)          # speed at sample k
        psi.append(est.step(u, i).psi_r_ab)
    return np.array(psi)


RDKF_PAPER_DATA = {'kind': 'rdkf', 'data_uncertainty': True, 'lambda_factor': 1.5}
RDKF_ELEMENTWISE = {**RDKF_PAPER_DATA, 'uncertainty_form': 'elementwise'}


@pytest.mark.parametrize('settings', [{'kind': 'dkf'}, {'kind': 'rdkf'}, RDKF_PAPER_DATA,
                                      RDKF_ELEMENTWISE],
                         ids=['dkf', 'rdkf', 'rdkf-paper-data', 'rdkf-elementwise'])
def test_flux_with_the_true_speed_fed_in(vf_data, settings):
    psi = _flux_with_true_speed(vf_data, EstimatorConfig(**settings))
    m = vf_data.t_s >= 1.5
    err = np.abs(psi[m] - vf_data.psi_r_ab[m])
    # Wb, against about 0.6 Wb; the DKF itself reads ~3.5 % high at 125 rad/s (the Euler
    # model against the plant's exact discretisation)
    assert np.max(err) < 0.04, np.max(err)
    assert np.max(np.abs(np.angle(psi[m] / vf_data.psi_r_ab[m]))) < 0.02
    # at standstill (end of the DC pre-flux) the flux is weakly observable: the DKF and the
    # exact-data RDKF are exact; with the data uncertainty of eq. (32) the min-max pulls the
    # estimate toward the states the uncertain parameters cannot act on (zero flux): a few %
    # low with the structured bound, ~30 % low with the element-wise one
    k = int(0.5 / (vf_data.t_s[1] - vf_data.t_s[0])) - 1
    ratio = abs(psi[k]) / abs(vf_data.psi_r_ab[k])
    if settings is RDKF_ELEMENTWISE:
        assert 0.6 < ratio < 0.85, ratio
    elif settings is RDKF_PAPER_DATA:
        assert 0.95 < ratio < 0.99, ratio
    else:
        assert ratio == pytest.approx(1.0, abs=0.01), ratio


def test_rs_adaptation_finds_the_plant_resistance(vf_data):
    """
    An RDKF designed on R_s +-20 % adapts to the plant's R_s (Kubota et al. 1993 law).

    The DC pre-flux (0.2-0.5 s, 6 time constants of 0.05 s) identifies it to 2 %. Through the
    V/f ramp (the default 0.5 s) the speed estimate's lag in acceleration leaks into it (it
    drifts ~5 % low below ``rs_adaptation_speed_max_rad_s``; frozen above).
    """
    k_pre = int(0.5 / (vf_data.t_s[1] - vf_data.t_s[0]))
    for dev in (0.2, -0.2):
        cfg = EstimatorConfig(kind='rdkf', motor=detune(SUBSTITUTE_750W, R_s=dev),
                              rs_adaptation=True, rs_adaptation_time_s=0.05)
        est = SensorlessEstimator(cfg)
        est.run(vf_data.u_s_ab[:k_pre], vf_data.i_s_ab_meas[:k_pre], i0=0j)
        assert est.R_s_hat == pytest.approx(SUBSTITUTE_750W.R_s, rel=0.02), (dev, est.R_s_hat)
        est.reconfigure(cfg.replace(rs_adaptation_time_s=0.5))     # keeps R_s^
        series = est.run(vf_data.u_s_ab[k_pre:], vf_data.i_s_ab_meas[k_pre:])
        assert est.R_s_hat == pytest.approx(SUBSTITUTE_750W.R_s, rel=0.06), (dev, est.R_s_hat)
        m = vf_data.t_s[k_pre:] >= 1.5
        e = series.w_mech[m] - vf_data.w_mech[k_pre:][m]
        assert np.sqrt(np.mean(e ** 2)) < RMS_BOUND and abs(np.mean(e)) < MEAN_BOUND
        off = SensorlessEstimator(cfg.replace(rs_adaptation=False))
        off.run(vf_data.u_s_ab[:k_pre], vf_data.i_s_ab_meas[:k_pre], i0=0j)
        assert off.R_s_hat == cfg.motor.R_s                         # off: the design value
    est.reset(0j)
    assert est.R_s_hat == cfg.motor.R_s                             # a reset restarts it


def test_run_equals_repeated_step(vf_data):
    cfg = EstimatorConfig(kind='rdkf')
    n = 9000
    series = SensorlessEstimator(cfg).run(vf_data.u_s_ab[:n], vf_data.i_s_ab_meas[:n], i0=0j)
    est = SensorlessEstimator(cfg)
    est.reset(0j)
    steps = [est.step(u, i) for u, i in zip(vf_data.u_s_ab[:n].tolist(),
                                            vf_data.i_s_ab_meas[:n].tolist())]
    w = np.array([s.w_el for s in steps])
    psi = np.array([s.psi_r_ab for s in steps])
    assert np.max(np.abs(w - series.w_el)) <= 1e-12 * max(1.0, np.max(np.abs(w)))
    assert np.max(np.abs(psi - series.psi_r_ab)) <= 1e-12


def test_batched_equals_single(vf_data):
    n = 9000
    cfgs = [EstimatorConfig(kind=k, speed_law=s, motor=detune(SUBSTITUTE_750W, R_s=d),
                            q_flux=q)
            for k in ('dkf', 'rdkf') for s in ('tls', 'rls') for d, q in ((0.0, 2e-3),
                                                                          (0.3, 5e-3))]
    batch = BatchEstimator(cfgs).run(vf_data.u_s_ab[:n], vf_data.i_s_ab_meas[:n], i0=0j)
    for j, c in enumerate(cfgs):
        single = SensorlessEstimator(c).run(vf_data.u_s_ab[:n], vf_data.i_s_ab_meas[:n], i0=0j)
        scale = max(1.0, np.max(np.abs(single.w_el)))
        assert np.max(np.abs(single.w_el - batch.w_el[:, j])) < 1e-9 * scale, c
        assert np.max(np.abs(single.psi_r_ab - batch.psi_r_ab[:, j])) < 1e-9
    # different data per stream
    u2 = np.stack([vf_data.u_s_ab[:200]] * 2, 1)
    i2 = np.stack([vf_data.i_s_ab_meas[:200], 0.5 * vf_data.i_s_ab_meas[:200]], 1)
    both = BatchEstimator(cfgs[:2]).run(u2, i2, i0=0j)
    one = SensorlessEstimator(cfgs[1]).run(u2[:, 1], i2[:, 1], i0=0j)
    assert np.allclose(both.psi_r_ab[:, 1], one.psi_r_ab, atol=1e-12)


def test_nan_and_absurd_samples_are_rejected(vf_data):
    u = vf_data.u_s_ab[:12000].copy()
    i = vf_data.i_s_ab_meas[:12000].copy()
    bad = {7000: complex(np.nan, 0.0), 7001: complex(np.inf, 1.0), 7002: 1e6 + 0j}
    for k, v in bad.items():
        i[k] = v
    u[8000] = complex(np.nan, np.nan)
    for kind in ('rdkf', 'dkf', 'ekf', 'mras'):
        s = make_estimator(EstimatorConfig(kind=kind)).run(u, i, i0=0j)
        assert s.rejected[7000] and s.rejected[7001] and s.rejected[7002] and s.rejected[8000]
        assert s.rejected_count[-1] == 4 and not s.rejected[6999]
        for arr in (s.psi_r_ab, s.i_s_ab, s.w_el):
            assert np.all(np.isfinite(arr)), kind
        ref = make_estimator(EstimatorConfig(kind=kind)).run(vf_data.u_s_ab[:12000],
                                                             vf_data.i_s_ab_meas[:12000], i0=0j)
        assert abs(s.w_mech[-1] - ref.w_mech[-1]) < 1.0, kind     # a few lost samples: no harm


def test_reconfigure_keeps_the_state(vf_data):
    est = SensorlessEstimator(EstimatorConfig(kind='rdkf'))
    est.run(vf_data.u_s_ab[:10000], vf_data.i_s_ab_meas[:10000], i0=0j)
    before = (est.xi, est.xp, est.p11, est.p12, est.p22, est.w_el, est.k)
    est.reconfigure(est.config.replace(q_flux=4e-3, tls_mu=0.03))
    assert (est.xi, est.xp, est.p11, est.p12, est.p22, est.w_el, est.k) == before
    assert est.config.q_flux == 4e-3
    other = SensorlessEstimator(EstimatorConfig(kind='rdkf'))
    other.run(vf_data.u_s_ab[:10000], vf_data.i_s_ab_meas[:10000], i0=0j)
    a = est.step(vf_data.u_s_ab[10000], vf_data.i_s_ab_meas[10000])
    b = other.step(vf_data.u_s_ab[10000], vf_data.i_s_ab_meas[10000])
    assert a.psi_r_ab != b.psi_r_ab                           # the new Q acts from here on
    with pytest.raises(ValueError, match='kind'):
        est.reconfigure(est.config.replace(kind='dkf'))


def test_divergence_is_flagged(vf_data_low_preflux):
    # With an 8 V pre-flux the element-wise RDKF's pull toward zero flux leaves the flux 30 %
    # low at standstill; its speed starts the wrong way and locks onto the spurious solution
    # (flux -> 0). The health checks must say so.
    series = SensorlessEstimator(EstimatorConfig(**RDKF_ELEMENTWISE)).run(
        vf_data_low_preflux.u_s_ab, vf_data_low_preflux.i_s_ab_meas, i0=0j)
    assert series.diverged[-1]
    k = int(np.argmax(series.diverged))
    assert 0.5 < vf_data_low_preflux.t_s[k] < 1.0
    # the DKF and the default RDKF on the same data are fine
    for kind in ('dkf', 'rdkf'):
        ok = SensorlessEstimator(EstimatorConfig(kind=kind)).run(
            vf_data_low_preflux.u_s_ab, vf_data_low_preflux.i_s_ab_meas, i0=0j)
        assert not ok.diverged[-1], kind


def test_speed_beyond_bound_and_auto_reset(vf_data):
    cfg = EstimatorConfig(kind='dkf', w_max_el_rad_s=100.0, auto_reset=True)
    est = SensorlessEstimator(cfg)
    series = est.run(vf_data.u_s_ab[:16000], vf_data.i_s_ab_meas[:16000], i0=0j)
    assert series.diverged.any()
    assert est.health.reset_count >= 1
    assert np.all(np.abs(series.w_el) <= 100.0)


@pytest.mark.parametrize('field,value', [
    ('kind', 'ukf'), ('speed_law', 'lms'), ('q_flux', 0.0), ('r', float('nan')),
    ('lambda_factor', 1.0), ('rls_forgetting', 1.5), ('nis_window', 0), ('tls_mu', 2.0),
    ('adapt_after_s', -1.0), ('auto_reset', 'yes'), ('data_uncertainty', 1),
    ('rs_adaptation', 'on'), ('rs_adaptation_time_s', 0.0), ('rs_adaptation_after_s', -1.0),
    ('uncertainty_form', 'paper')])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        EstimatorConfig(**{field: value})


def test_config_from_mapping():
    cfg = EstimatorConfig.from_mapping({'kind': 'dkf', 'uncertainty': {'R_s': 0.3},
                                        'motor': SUBSTITUTE_750W.to_mapping()})
    assert cfg.kind == 'dkf' and cfg.uncertainty.R_s == 0.3
    with pytest.raises(ValueError, match='q_fluxx'):
        EstimatorConfig.from_mapping({'q_fluxx': 1.0})
    with pytest.raises(ValueError, match='estimator: .*r must be'):
        EstimatorConfig.from_mapping({'r': -1.0})


def test_optimal_lambda_innovation_is_of_the_prior_state(vf_data):
    """``lambda_rule='optimal'``: the innovation is ``z - H E^-1 (F x^_k|k + B u)``."""
    from imdrive_sensorless.core.estimation.descriptor import DescriptorModel
    est = SensorlessEstimator(EstimatorConfig(kind='rdkf', lambda_rule='optimal'))
    est.run(vf_data.u_s_ab[:3], vf_data.i_s_ab_meas[:3], i0=0j)
    model = DescriptorModel(est.config.motor, est.config.T_s)
    x = np.array([est.xi.real, est.xi.imag, est.xp.real, est.xp.imag])
    u, z = vf_data.u_s_ab[3], vf_data.i_s_ab_meas[3]
    pred = np.linalg.solve(model.E, model.F(est.w_el) @ x + model.B @ np.array([u.real, u.imag]))
    e = est.step(u, z)
    assert e.innovation == pytest.approx(complex(z.real - pred[0], z.imag - pred[1]), abs=1e-12)
    assert e.i_s_ab != pytest.approx(complex(*pred[:2]), abs=1e-9)   # the state did move on
