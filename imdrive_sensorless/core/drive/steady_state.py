"""
Steady state of the induction machine from its T-equivalent circuit (phasor analysis).

An analytic reference independent of the time-domain model: at stator angular frequency
``w_s`` (el. rad/s) and slip ``s`` the per-phase circuit gives the stator current, rotor current
and torque. Phasors are peak values (amplitude-invariant space vectors), so the air-gap power is
``(3/2) |I_r|^2 R_r / s`` and the torque ``T = (3/2) n_p |I_r|^2 R_r / (s w_s)``.

**The slip bound** (:func:`slip_speed_error`). The rotor branch enters the circuit only as
``R_r / s + j w_s L_sigma_r``, that is through ``R_r / w_slip`` (``w_slip = s w_s``). A machine
with ``R_r`` at slip frequency ``w_slip`` and a model with ``R_r^`` at ``w_slip R_r^ / R_r``
draw the same stator current from the same stator voltage: in steady state no stator-side
measurement tells them apart. An estimator built on ``R_r^`` (the rest of the design exact)
therefore places the rotor at ``(w_s - w_slip R_r^ / R_r) / n_p``, an error of ``w_slip (1 -
R_r^ / R_r) / n_p`` in the speed, where ``w_slip = R_r T / ((3/2) n_p |psi_r|^2)`` at the
operating torque and rotor flux (rotor-flux coordinates: ``T = (3/2) n_p (L_m / L_r) |psi_r|
i_q``, ``w_slip = (L_m / L_r) R_r i_q / |psi_r|``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..params import MotorParams

__all__ = ['SteadyState', 'steady_state', 'slip_frequency', 'slip_speed_error']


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


def slip_frequency(R_r: float, n_p: int, torque: float, psi_r: float) -> float:
    """Return the slip frequency ``R_r T / ((3/2) n_p psi_r^2)`` (el. rad/s)."""
    return R_r * torque / (1.5 * n_p * psi_r * psi_r)


def slip_speed_error(R_r_design: float, R_r_true: float, n_p: int, torque: float,
                     psi_r: float) -> float:
    """
    Return the steady-state speed error (estimated - true, rad/s) of the design ``R_r``.

    What an estimator on ``R_r_design`` must read when the machine's rotor resistance is
    ``R_r_true``, at electromagnetic torque ``torque`` (N m) and rotor flux ``psi_r`` (Wb, its
    magnitude), all else as designed (the module docstring). Zero at no load or without error.
    """
    if psi_r <= 0.0:
        raise ValueError(f'slip_speed_error: the rotor flux must be positive, got {psi_r!r}')
    w_slip = slip_frequency(R_r_true, n_p, torque, psi_r)
    return w_slip * (1.0 - R_r_design / R_r_true) / n_p
