"""metrics.stable(): a run is under control only when the machine was fluxed as commanded."""

from imdrive_sensorless.core.sim.closed_loop import SimResult
from imdrive_sensorless.core.sim.metrics import FLUX_BAND, run_metrics, stable
from imdrive_sensorless.core.sim.robustness import preflux_flux_error
import numpy as np
import pytest


def _run(psi_abs, n=24000, T_s=1 / 12000, w_ref=30.0, w_err=0.0):
    """Return a synthetic run that tracks its reference perfectly, with the given true |psi_r|."""
    t = np.arange(1, n + 1) * T_s
    ref = np.where(t >= 0.5, w_ref, 0.0)
    psi = np.broadcast_to(np.asarray(psi_abs, float), (n,)) * np.exp(1j * 2 * t)
    z = np.zeros(n)
    f = np.zeros(n, bool)
    return SimResult(t_s=t, w_ref=ref, w_mech=ref, w_encoder=ref, w_est=ref + w_err,
                     psi_r=psi, psi_est=psi, i_meas=psi * 0, i_est=psi * 0, i_true=psi * 0,
                     u_cmd=psi * 0, T_e=z, T_L=z, i_d_ref=z, i_q_ref=z, psi_ref=z + 0.5,
                     limited=f, diverged=f,
                     tripped=f, wall_s=1.0, flux_reference_wb=0.5)


def test_a_fluxed_run_that_tracks_is_stable():
    assert stable(_run(0.5))
    assert run_metrics(_run(0.5))['stable']


def test_a_machine_that_never_fluxed_is_not_stable():
    # the audit's case: |psi| 0.003 Wb throughout while the estimate tracked
    assert not stable(_run(0.003))


@pytest.mark.parametrize('factor', [0.9 * FLUX_BAND[0], 1.1 * FLUX_BAND[1]])
def test_true_flux_leaving_the_band_is_not_stable(factor):
    n = 24000
    psi = np.full(n, 0.5)
    psi[15000:15100] = 0.5 * factor                     # 8 ms outside the band is enough
    assert not stable(_run(psi))
    psi[15000:15100] = 0.5 * (FLUX_BAND[0] + FLUX_BAND[1]) / 2
    assert stable(_run(psi))


def test_flux_build_up_before_the_band_starts_is_allowed():
    n = 24000
    psi = np.minimum(np.arange(n) / 3600, 1.0) * 0.5        # builds over 0.3 s
    assert stable(_run(psi))


def test_preflux_error_is_read_just_before_the_start():
    r = _run(0.5)
    psi_est = r.psi_r.copy()
    k = int(np.nonzero(r.w_ref)[0][0]) - 1
    psi_est[k] *= 0.97
    assert preflux_flux_error(r._replace(psi_est=psi_est)) == pytest.approx(-0.03)
