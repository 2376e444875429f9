"""
A simulated run written as a bag of the nodes' topics (``imdrive-sim --bag``).

``write_sim_bag`` lays an in-process ``SimResult`` out exactly as the live nodes publish it
(one message per topic per sample ``k = 0..N``, header stamp = simulation time ``k T_s``, log
time = stamp), so ``imdrive-sim --bag`` and ``imdrive-record`` bags are interchangeable.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from .cdr import encode_joint_state, encode_vector3_stamped
from .writer import BagWriter
from ..core.drive.inverter import inverse_clarke
from ..core.drive.motor import electromagnetic_torque
from ..wire import topics as T
from ..wire.stamps import stamp_ns

__all__ = ['write_sim_bag']


def _abc(i_ab: np.ndarray) -> np.ndarray:
    return np.column_stack(inverse_clarke(i_ab))


def _ab(z: np.ndarray, third: np.ndarray | None = None) -> np.ndarray:
    return np.column_stack([z.real, z.imag, np.zeros(len(z)) if third is None else third])


def write_sim_bag(path: str | Path, res, T_s: float, k_t: float,
                  progress: Callable[[int, int], None] | None = None) -> Path:
    """Write ``res`` (a ``SimResult`` with ``sample0``) as a bag of the nodes' topics."""
    if res.sample0 is None:
        raise ValueError('the result carries no sample 0 (run it with '
                         'core.sim.closed_loop.simulate)')
    n = len(res.t_s)
    k = np.arange(n + 1)
    t_ns = stamp_ns(k, T_s)
    i0, enc_a0, enc_w0, bus_m0, bus0 = res.sample0
    i_meas = np.concatenate([[i0], res.i_meas])
    # the command the inverter took over (k-1, k] (none with the gates off: a trip latched
    # before the period), and the voltage it put on the terminals
    off = np.concatenate([[False], res.tripped[:-1]])
    u_took = np.concatenate([[0j], np.where(off, 0j, res.u_cmd)])
    u_term = u_took if res.u_applied is None else np.concatenate([[0j], res.u_applied])
    nan = np.full((n + 1, 1), np.nan)
    col = lambda a0, a: np.concatenate([[a0], a]).reshape(-1, 1)  # noqa: E731
    psi_e = np.concatenate([[0j], res.psi_est])
    i_e = np.concatenate([[i0], res.i_est])
    w_e = col(0.0, res.w_est)
    theta_e = np.angle(psi_e).reshape(-1, 1)
    theta_e[0] = 0.0
    torque_e = electromagnetic_torque(k_t, i_e, psi_e).reshape(-1, 1)
    psi = np.concatenate([[0j], res.psi_r])
    theta = col(0.0, res.theta_mech)
    w = col(0.0, res.w_mech)
    u_next = np.concatenate([res.u_cmd, [0j]])      # command of sample k, computed at k
    v3 = lambda topic, xyz: encode_vector3_stamped(t_ns, topic.frame_id, xyz)  # noqa: E731
    js = lambda topic, *cols: encode_joint_state(  # noqa: E731
        t_ns, topic.frame_id, topic.joints, *cols)
    streams = {
        T.PHASE_CURRENTS: v3(T.PHASE_CURRENTS, _abc(i_meas)),
        T.APPLIED_VOLTAGE: v3(T.APPLIED_VOLTAGE, _ab(u_took)),
        T.TERMINAL_VOLTAGE: v3(T.TERMINAL_VOLTAGE, _ab(u_term)),
        T.ENCODER: js(T.ENCODER, col(enc_a0, res.encoder_angle), col(enc_w0, res.w_encoder),
                      nan),
        T.TRUTH_ROTOR: js(T.TRUTH_ROTOR, np.hstack([theta, theta]), np.hstack([w, w]),
                          np.hstack([col(0.0, res.T_e), col(0.0, res.T_L)])),
        T.TRUTH_STATOR_CURRENT: v3(T.TRUTH_STATOR_CURRENT,
                                   _ab(np.concatenate([[0j], res.i_true]))),
        T.TRUTH_ROTOR_FLUX: v3(T.TRUTH_ROTOR_FLUX, _ab(psi, np.abs(psi))),
        # imdrive-sim starts its estimator from rest: no flying start (second joint 0)
        T.ESTIMATED_SPEED: js(T.ESTIMATED_SPEED, np.hstack([theta_e, 0.0 * theta_e]),
                              np.hstack([w_e, 0.0 * w_e]), np.hstack([torque_e, 0.0 * torque_e])),
        T.ESTIMATED_FLUX: v3(T.ESTIMATED_FLUX, _ab(psi_e, np.abs(psi_e))),
        T.ESTIMATED_CURRENT: v3(T.ESTIMATED_CURRENT, _ab(i_e)),
        T.VOLTAGE_COMMAND: v3(T.VOLTAGE_COMMAND, _ab(u_next)),
    }
    if res.dc_link:                     # the plant node's two DC-link topics
        zero = np.zeros((n + 1, 1))
        streams[T.DC_BUS] = v3(T.DC_BUS, np.hstack([col(bus_m0, res.u_dc_meas), zero, zero]))
        streams[T.TRUTH_DC_BUS] = v3(T.TRUTH_DC_BUS, np.hstack(
            [col(bus0, res.u_dc), col(0.0, res.i_choke), col(0.0, res.i_dc)]))
    with BagWriter(path) as bag:
        bag.custom_data['source'] = 'imdrive-sim'
        for topic in streams:
            bag.add_topic('/' + topic.name, topic.msgtype, topic.qos)
        # interleave per block of samples, in time order, as a recorder would store them
        block = 6000
        for j0 in range(0, n + 1, block):
            for topic, payloads in streams.items():
                bag.write_many('/' + topic.name, payloads[j0:j0 + block], t_ns[j0:j0 + block])
            if progress is not None:
                progress(min(j0 + block, n + 1), n + 1)
    return Path(path)
