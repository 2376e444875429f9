"""The fast complex DKF/RDKF equals the general-matrix recursion (eqs. 21-22, 33-35)."""

from imdrive_sensorless.core.estimation.descriptor import (complex_to_real, DescriptorModel,
                                                           uncertainty_bound)
from imdrive_sensorless.core.estimation.flux_filter import (flux_filter_init, flux_filter_step,
                                                            FluxFilterConstants, lambda_fixed)
from imdrive_sensorless.core.estimation.kalman import DescriptorKF
from imdrive_sensorless.core.estimation.uncertainty import UncertaintyBox
from imdrive_sensorless.core.params import SUBSTITUTE_750W
import numpy as np
import pytest

TS = 1 / 12000
Q4 = np.diag([2e-2, 2e-2, 2e-3, 2e-3])


def _pair(form, data=True, discretisation='euler'):
    m = DescriptorModel(SUBSTITUTE_750W, TS, discretisation)
    box = UncertaintyBox(0.0, 0.0, 0.0) if form == 'dkf' else UncertaintyBox()
    bound = uncertainty_bound(SUBSTITUTE_750W, box, TS, 'structured' if form == 'dkf' else form)
    lam = lambda_fixed(bound, 2e-2, 2e-3)
    M_f, N_e, N_f = bound.real()
    ref = DescriptorKF(m.E, m.B, m.H, Q4, np.eye(2), 50 * np.eye(4), N_e, N_f, M_f=M_f,
                       data_uncertainty=data, lambda_factor=1.5)
    weights = None if data else np.zeros(len(bound.channels))
    return m, ref, FluxFilterConstants.build(m, 2e-2, 2e-3, 1.0, 50.0, bound, lam, weights)


@pytest.mark.parametrize('form,data,discretisation', [
    ('dkf', True, 'euler'), ('elementwise', True, 'euler'), ('structured', True, 'euler'),
    ('structured', False, 'euler'), ('dkf', True, 'second-order'),
    ('structured', True, 'second-order'), ('structured', False, 'second-order')])
def test_complex_form_equals_the_general_recursion(form, data, discretisation):
    m, ref, c = _pair(form, data, discretisation)
    # notes 4.3: lambda = 1.5 max(1/q) = 750 element-wise; structured 1.5 ||M_f' Q^-1 M_f||
    assert c.lam == pytest.approx({'dkf': 0.0, 'elementwise': 750.0, 'structured': 1500.0}[form])
    rng = np.random.default_rng(7)
    z0 = 0.3 + 0.1j
    ref.initialise(np.array([z0.real, z0.imag]))
    st = flux_filter_init(c, z0)
    worst = 0.0
    for k in range(400):
        w = 300.0 * np.sin(k / 60.0)
        u = complex(*rng.standard_normal(2)) * 100.0
        z = complex(*rng.standard_normal(2))
        ref.step(m.F(w), np.array([u.real, u.imag]), np.array([z.real, z.imag]))
        *st, _, _ = flux_filter_step(c, *st, u, z, w)
        x = np.array([st[0].real, st[0].imag, st[1].real, st[1].imag])
        P = complex_to_real(np.array([[st[2], st[3]], [np.conj(st[3]), st[4]]]))
        worst = max(worst, np.max(np.abs(x - ref.x)) / np.max(np.abs(ref.x)),
                    np.max(np.abs(P - ref.P)) / np.max(np.abs(ref.P)))
    assert worst < 1e-9


@pytest.mark.parametrize('form', ['elementwise', 'structured'])
def test_notes_numbers_of_the_robust_weights(form):
    _, _, c = _pair(form)
    assert 1 / c.d1 == pytest.approx(0.02 - 1 / c.lam, abs=1e-12)
    assert 1 / c.d2 == pytest.approx(0.000667, abs=1e-6)           # M_f M_f' = diag{1, 2}
    assert 1 / c.d1 == pytest.approx({'elementwise': 0.018667, 'structured': 0.019333}[form],
                                     abs=1e-6)
    assert c.r == 1.0                                              # M_h = 0: R^ = R


@pytest.mark.parametrize('discretisation', ['euler', 'second-order'])
def test_zero_measurement_weight_is_the_prediction(discretisation):
    m, _, c = _pair('dkf', discretisation=discretisation)
    xi, xp, p11, p12, p22 = 0.5 + 0.2j, 0.4 - 0.3j, 0.2, 0.01 + 0.02j, 0.3
    w, u = 150.0, 80 + 20j
    out = flux_filter_step(c, xi, xp, p11, p12, p22, u, 0j, w, zw=0.0)
    x = np.array([xi.real, xi.imag, xp.real, xp.imag])
    Ei = np.linalg.inv(m.E)
    pred = Ei @ (m.F(w) @ x + m.B @ np.array([u.real, u.imag]))
    P = complex_to_real(np.array([[p11, p12], [np.conj(p12), p22]]))
    Ppred = Ei @ (m.F(w) @ P @ m.F(w).T + Q4) @ Ei.T
    assert np.allclose([out[0].real, out[0].imag, out[1].real, out[1].imag], pred, atol=1e-12)
    assert np.allclose(complex_to_real(np.array([[out[2], out[3]], [np.conj(out[3]), out[4]]])),
                       Ppred, atol=1e-12)
    # the innovation variance is H Ppred H' + R
    assert out[6] == pytest.approx(Ppred[0, 0] + 1.0, rel=1e-12)


def test_impossible_lambda_is_rejected():
    m = DescriptorModel(SUBSTITUTE_750W, TS)
    with pytest.raises(ValueError, match='lambda'):
        FluxFilterConstants.build(m, 2e-2, 2e-3, 1.0, 50.0,
                                  uncertainty_bound(SUBSTITUTE_750W, UncertaintyBox(), TS), 100.0)


@pytest.mark.parametrize('settings', [{'kind': 'dkf'}, {'kind': 'rdkf'},
                                      {'kind': 'rdkf', 'discretisation': 'second-order'},
                                      {'kind': 'rdkf', 'data_uncertainty': True},
                                      {'kind': 'rdkf', 'uncertainty_form': 'elementwise'}])
def test_packed_constants_unpack_to_the_same_values(settings):
    """The kernels read their constants from one array: every field in its place."""
    from imdrive_sensorless.core.estimation import sensorless_step as kernels
    from imdrive_sensorless.core.estimation.estimator import filter_constants, packed_constants
    from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
    from imdrive_sensorless.core.estimation.flux_filter import unpack_constants
    from imdrive_sensorless.core.estimation.health import HealthConstants, unpack_limits
    cfg = EstimatorConfig(**settings)
    c = filter_constants(cfg)
    a = packed_constants(cfg)
    assert a.dtype == np.float64 and a.shape == (kernels.N_PACKED,)
    assert tuple(unpack_constants(a[:len(c)])) == tuple(c)
    n = len(c) + kernels.N_STEP
    assert tuple(kernels._step_constants(a[len(c):n])) == kernels.StepConstants.of(cfg)
    limits = unpack_limits(a[n:])
    assert limits.i_max == cfg.i_max_a and limits.nis_persist == cfg.nis_persist
    assert tuple(limits) == tuple(HealthConstants.packed(cfg))
