"""
Steady state of the induction machine from its T-equivalent circuit (phasor analysis).

An analytic reference independent of the time-domain model: at stator angular frequency
``w_s`` (el. rad/s) and slip ``s`` the per-phase circuit gives the stator current, rotor current
and torque. Phasors are peak values (amplitude-invariant space vectors), so the air-gap power is
``(3/2) |I_r|^2 R_r / s`` and the torque ``T = (3/2) n_p |I_r|^2 R_r / (s w_s)``.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..params import MotorParams

__all__ = ['SteadyState', 'steady_state']


@dataclass(frozen=True)
class SteadyState:
    """Phasors (peak, A / Wb) and torque (N m) of one operating point."""

    I_s: complex
    I_r: complex
    psi_r: complex
    torque: float
    w_mech: float


def steady_state(params: MotorParams, V_peak: float, w_s: float, slip: float) -> SteadyState:
    """
    Operating point at supply ``V_peak`` (V, phase peak), ``w_s`` (el. rad/s) and slip.

    ``slip = 1`` is the locked rotor; ``slip = 0`` is synchronous speed (no rotor current).
    """
    p = params
    Z_m = 1j * w_s * p.L_m
    if slip == 0.0:
        Z_par = Z_m
        I_s = V_peak / (p.R_s + 1j * w_s * p.L_sigma_s + Z_par)
        I_r = 0j
    else:
        Z_r = p.R_r / slip + 1j * w_s * p.L_sigma_r
        Z_par = Z_m * Z_r / (Z_m + Z_r)
        I_s = V_peak / (p.R_s + 1j * w_s * p.L_sigma_s + Z_par)
        I_r = -I_s * Z_m / (Z_m + Z_r)
    psi_r = p.L_m * I_s + p.L_r * I_r
    torque = 0.0 if slip == 0.0 else 1.5 * p.n_p * abs(I_r) ** 2 * p.R_r / (slip * w_s)
    return SteadyState(I_s=I_s, I_r=I_r, psi_r=psi_r, torque=torque,
                       w_mech=(1.0 - slip) * w_s / p.n_p)
