"""
The DC link: a capacitor fed through a DC choke by a six-pulse diode bridge or an ideal rectifier.

Without it (``PlantConfig.dc_link`` None) the bus is ideal, ``InverterConfig.V_dc``. With it the
bus has two states, the capacitor voltage ``u_dc`` and the choke current ``i_L >= 0``::

    L di_L/dt = u_s - u_dc - R i_L  (while the bridge conducts: i_L > 0 or u_s > u_dc)
    C du_dc/dt = i_L - i_dc - i_ch

as motulator's ``DiodeBridgeDCBus`` (stiff grid, diode bridge with a DC inductor), plus the
choke's, bridge's and grid's resistance ``R`` (motulator's is 0: its LC rings undamped at
``1/(2 pi sqrt(L C))``, 232 Hz here, near the bridge's 300 Hz ripple). ``u_s`` is the
bridge's output, the six-pulse envelope ``max(u_abc) - min(u_abc)`` of a grid of line-line RMS
voltage ``U_g`` (peak ``sqrt(2) U_g``, mean ``3 sqrt(2) U_g / pi``), or for the ideal rectifier
the ripple-free ``InverterConfig.V_dc``. ``i_dc`` is the inverter's DC current, from its power
balance ``(3/2) Re(u_s i_s*) / u_dc`` (lossless inverter, amplitude-invariant frame) over the
period. A brake chopper (``i_ch = u_dc / R_ch`` while the bus is above ``chopper_on_v``) takes the
energy a braking machine returns, which the diodes cannot.

**The step** (:func:`dc_link_step`) is exact for a period with the source at its mid-period value
and the period's DC current: conducting, the deviations from the steady state decay as the
damped oscillation ``exp(A t)``, in closed form; the choke current reaching zero inside the
period blocks the bridge there (the crossing found on the closed form); blocked, the capacitor
discharges linearly, or
exponentially into the chopper. The inverter takes the bus voltage at the period's start: in
``dc-link-load`` the bus moves by at most 1.7 V in a period (0.5 %; median 0.6 V).

**The sensor.** The bus voltage is measured with the currents, with its own noise
(``noise_std_v``, from its own column of the plant's noise block). The drive's modulator scales
its duty ratios by the measured voltage (bus-voltage compensation), the controller limits its
command to ``measured / sqrt(3)``, and the estimator's dead-time compensation scales with it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ..jit import kernel
from ..validation import require_nonnegative, require_positive

__all__ = ['DCLinkConfig', 'SUPPLIES', 'bridge_voltage', 'dc_link_step', 'inverter_dc_current']

SUPPLIES = ('diode_bridge', 'ideal_rectifier')
_SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class DCLinkConfig:
    """
    A finite DC link (see the module).

    Parameters
    ----------
    supply : str
        ``'diode_bridge'`` (six-pulse, from the grid) or ``'ideal_rectifier'`` (a ripple-free
        source at ``InverterConfig.V_dc``), each through the choke.
    capacitance_f : float
        DC-link capacitance (F).
    inductance_h : float
        DC choke (H).
    resistance_ohm : float
        The DC side's series resistance: choke, bridge and grid (ohm); below ``2 sqrt(L/C)``.
    grid_voltage_v : float
        Grid line-line RMS voltage (V): the bridge's peak ``sqrt(2) U_g``, 325 V at 230 V.
    grid_frequency_hz : float
        Grid frequency (Hz).
    noise_std_v : float
        Bus-voltage sensor noise, standard deviation (V).
    chopper_on_v : float
        Bus voltage above which the brake chopper conducts (V).
    chopper_resistance_ohm : float
        Brake resistor (ohm).

    """

    supply: str = 'diode_bridge'
    capacitance_f: float = 235e-6
    inductance_h: float = 2e-3
    resistance_ohm: float = 0.5
    grid_voltage_v: float = 230.0
    grid_frequency_hz: float = 50.0
    noise_std_v: float = 0.5
    chopper_on_v: float = 390.0
    chopper_resistance_ohm: float = 100.0

    def __post_init__(self) -> None:
        if self.supply not in SUPPLIES:
            raise ValueError(f'DCLinkConfig.supply must be one of {list(SUPPLIES)}, got '
                             f'{self.supply!r}')
        require_positive('DCLinkConfig', capacitance_f=self.capacitance_f,
                         inductance_h=self.inductance_h, grid_voltage_v=self.grid_voltage_v,
                         grid_frequency_hz=self.grid_frequency_hz,
                         chopper_on_v=self.chopper_on_v,
                         chopper_resistance_ohm=self.chopper_resistance_ohm)
        r, r_max = self.resistance_ohm, 2.0 * math.sqrt(self.inductance_h / self.capacitance_f)
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0.0 <= r < r_max:
            raise ValueError(f'DCLinkConfig.resistance_ohm must be in [0, 2 sqrt(L/C) = '
                             f'{r_max:.4g}) (an underdamped link), got {r!r}')
        require_nonnegative('DCLinkConfig', noise_std_v=self.noise_std_v)

    def initial_voltage(self, V_dc: float) -> float:
        """Return the bus voltage at rest (V): the bridge's peak, or the ideal source."""
        return _SQRT2 * self.grid_voltage_v if self.supply == 'diode_bridge' else V_dc

    def chopper_check(self, V_dc: float) -> None:
        """Raise ``ValueError`` if the chopper would conduct at the bus voltage at rest."""
        u0 = self.initial_voltage(V_dc)
        if self.chopper_on_v <= u0:
            raise ValueError(f'DCLinkConfig.chopper_on_v={self.chopper_on_v!r} V must be above '
                             f'the bus voltage at rest, {u0:.4g} V')


@kernel
def bridge_voltage(theta_g, u_peak):
    """Six-pulse bridge output ``max(u_abc) - min(u_abc)`` (V) at grid angle ``theta_g``."""
    a = u_peak * math.cos(theta_g)
    b = u_peak * math.cos(theta_g - 2.0 * math.pi / 3.0)
    c = u_peak * math.cos(theta_g + 2.0 * math.pi / 3.0)
    return max(a, b, c) - min(a, b, c)


@kernel
def inverter_dc_current(u_ab, i0, i1, u_dc):
    """
    Return the DC current (A) of the inverter over a period.

    ``(3/2) Re(u conj(i0 + i1) / 2) / u_dc``: the power balance of a lossless inverter.
    """
    i_mid = 0.5 * (i0 + i1)
    return 1.5 * (u_ab.real * i_mid.real + u_ab.imag * i_mid.imag) / u_dc


@kernel
def _blocked(u_dc, i_dc, t, C, chopper_on, R_ch):
    """Return the bus after ``t`` with the bridge blocked: linear, or into the chopper (exp)."""
    if u_dc > chopper_on:
        tau = R_ch * C
        return -i_dc * R_ch + (u_dc + i_dc * R_ch) * math.exp(-t / tau)
    return u_dc - i_dc * t / C


@kernel
def _conducting(di, du, t, R, L, C):
    """Return the deviations ``(di, du)`` from the steady state after ``t`` (``exp(A t)``)."""
    a = -0.5 * R / L
    b = math.sqrt(1.0 / (L * C) - a * a)
    e, cb, sb = math.exp(a * t), math.cos(b * t), math.sin(b * t) / b
    return e * (cb * di + sb * (a * di - du / L)), e * (cb * du + sb * (di / C - a * du))


@kernel
def dc_link_step(u_dc, i_L, u_s, i_dc, h, C, L, R, chopper_on, R_ch):
    """
    Return ``(u_dc, i_L)`` after ``h`` seconds with source ``u_s`` and DC current ``i_dc``.

    Exact for the constant ``u_s`` and ``i_dc`` (see the module): conducting, the deviations from
    the steady state ``(i_dc, u_s - R i_dc)`` decay as ``exp(A t)`` (underdamped: ``R < 2
    sqrt(L/C)``); a choke current that falls to zero inside the period blocks the bridge there
    (the crossing found by bisection on the closed form). The chopper is set by the bus at the
    period's start and only conducts with the bridge blocked (it is on above the bridge's peak).
    """
    # blocked: the choke empty and the source below the bus (or at it with nothing drawn)
    if u_dc > chopper_on or (i_L <= 0.0 and (u_s < u_dc or (u_s == u_dc and i_dc <= 0.0))):
        u1 = _blocked(u_dc, i_dc, h, C, chopper_on, R_ch)
        if u_dc > chopper_on or u1 >= u_s:
            return u1, 0.0
        # the load discharges the bus to the source inside the period: the bridge conducts
        # from there
        t_on = (u_dc - u_s) * C / i_dc
        u_dc, i_L, h = u_s, 0.0, h - t_on
    u_ss = u_s - R * i_dc
    di0, du0 = i_L - i_dc, u_dc - u_ss
    di, du = _conducting(di0, du0, h, R, L, C)
    if i_dc + di >= 0.0:
        return u_ss + du, i_dc + di
    lo, hi = 0.0, h                     # the choke current falls through zero in (lo, hi]
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        di, du = _conducting(di0, du0, mid, R, L, C)
        if i_dc + di > 0.0:
            lo = mid
        else:
            hi = mid
    di, du = _conducting(di0, du0, hi, R, L, C)
    return _blocked(u_ss + du, i_dc, h - hi, C, chopper_on, R_ch), 0.0
