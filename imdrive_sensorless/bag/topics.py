"""
The topics the three nodes publish, their types, and a simulated run written as such a bag.

``write_sim_bag`` lays an in-process ``SimResult`` out exactly as the live nodes publish it
(one message per topic per sample ``k = 0..N``, header stamp = simulation time ``k T_s``, log
time = stamp), so ``imdrive-sim --bag`` and ``imdrive-record`` bags are interchangeable.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from .cdr import (encode_joint_state, encode_vector3_stamped, JOINT_STATE, VECTOR3_STAMPED)
from .writer import BagWriter, QosSpec

__all__ = ['NODE_TOPICS', 'REPLAY_INPUTS', 'write_sim_bag', 'DIAGNOSTICS', 'CLOCK']

DIAGNOSTICS = 'diagnostic_msgs/msg/DiagnosticArray'
CLOCK = 'rosgraph_msgs/msg/Clock'
# everything the three nodes publish (names relative to the recorder's namespace)
NODE_TOPICS = {
    'plant/phase_currents': VECTOR3_STAMPED,
    'plant/applied_voltage': VECTOR3_STAMPED,
    'plant/encoder': JOINT_STATE,
    'plant/truth/rotor': JOINT_STATE,
    'plant/truth/stator_current': VECTOR3_STAMPED,
    'plant/truth/rotor_flux': VECTOR3_STAMPED,
    'estimator/speed': JOINT_STATE,
    'estimator/rotor_flux': VECTOR3_STAMPED,
    'estimator/stator_current': VECTOR3_STAMPED,
    'controller/voltage_command': VECTOR3_STAMPED,
    '/clock': CLOCK,
    '/diagnostics': DIAGNOSTICS,
}
# what the replay needs (role -> default topic); truth is optional
REPLAY_INPUTS = {'currents': '/plant/phase_currents', 'voltage': '/plant/applied_voltage',
                 'encoder': '/plant/encoder'}
REPLAY_TRUTH = {'rotor': '/plant/truth/rotor', 'flux': '/plant/truth/rotor_flux'}
QOS = {'/clock': QosSpec(depth=100),
       '/diagnostics': QosSpec(depth=10)}
_SQRT3 = math.sqrt(3.0)


def _abc(i_ab: np.ndarray) -> np.ndarray:
    i_a = i_ab.real
    i_b = (_SQRT3 * i_ab.imag - i_a) / 2.0
    return np.column_stack([i_a, i_b, -i_a - i_b])


def _ab(z: np.ndarray, third: np.ndarray | None = None) -> np.ndarray:
    return np.column_stack([z.real, z.imag, np.zeros(len(z)) if third is None else third])


def write_sim_bag(path: str | Path, res, T_s: float, k_t: float,
                  progress: Callable[[int, int], None] | None = None) -> Path:
    """Write ``res`` (a ``SimResult`` with ``sample0``) as a bag of the nodes' topics."""
    if res.sample0 is None:
        raise ValueError('the result carries no sample 0 (run it with core.closed_loop.simulate)')
    n = len(res.t_s)
    k = np.arange(n + 1)
    t_ns = np.round(k * T_s * 1e9).astype(np.int64)
    i0, enc_a0, enc_w0 = res.sample0
    i_meas = np.concatenate([[i0], res.i_meas])
    u_app = np.concatenate([[0j], res.u_cmd])
    nan = np.full((n + 1, 1), np.nan)
    col = lambda a0, a: np.concatenate([[a0], a]).reshape(-1, 1)  # noqa: E731
    psi_e = np.concatenate([[0j], res.psi_est])
    i_e = np.concatenate([[i0], res.i_est])
    w_e = col(0.0, res.w_est)
    theta_e = np.angle(psi_e).reshape(-1, 1)
    theta_e[0] = 0.0
    torque_e = (k_t * (psi_e.real * i_e.imag - psi_e.imag * i_e.real)).reshape(-1, 1)
    psi = np.concatenate([[0j], res.psi_r])
    theta = col(0.0, res.theta_mech)
    w = col(0.0, res.w_mech)
    u_next = np.concatenate([res.u_cmd, [0j]])      # command of sample k, computed at k
    streams = {
        '/plant/phase_currents': lambda: encode_vector3_stamped(t_ns, 'stator_abc',
                                                                _abc(i_meas)),
        '/plant/applied_voltage': lambda: encode_vector3_stamped(t_ns, 'stator_ab', _ab(u_app)),
        '/plant/encoder': lambda: encode_joint_state(
            t_ns, '', ['rotor'], col(enc_a0, res.encoder_angle), col(enc_w0, res.w_encoder),
            nan),
        '/plant/truth/rotor': lambda: encode_joint_state(
            t_ns, '', ['rotor', 'load'], np.hstack([theta, theta]), np.hstack([w, w]),
            np.hstack([col(0.0, res.T_e), col(0.0, res.T_L)])),
        '/plant/truth/stator_current': lambda: encode_vector3_stamped(
            t_ns, 'stator_ab', _ab(np.concatenate([[0j], res.i_true]))),
        '/plant/truth/rotor_flux': lambda: encode_vector3_stamped(t_ns, 'stator_ab',
                                                                  _ab(psi, np.abs(psi))),
        '/estimator/speed': lambda: encode_joint_state(t_ns, '', ['rotor'], theta_e, w_e,
                                                       torque_e),
        '/estimator/rotor_flux': lambda: encode_vector3_stamped(t_ns, 'stator_ab',
                                                                _ab(psi_e, np.abs(psi_e))),
        '/estimator/stator_current': lambda: encode_vector3_stamped(t_ns, 'stator_ab',
                                                                    _ab(i_e)),
        '/controller/voltage_command': lambda: encode_vector3_stamped(t_ns, 'stator_ab',
                                                                      _ab(u_next)),
    }
    with BagWriter(path) as bag:
        bag.custom_data['source'] = 'imdrive-sim'
        for name in streams:
            bag.add_topic(name, NODE_TOPICS[name.lstrip('/')])
        # interleave per block of samples, in time order, as a recorder would store them
        block = 6000
        enc = {name: fn() for name, fn in streams.items()}
        for j0 in range(0, n + 1, block):
            for name, payloads in enc.items():
                bag.write_many(name, payloads[j0:j0 + block], t_ns[j0:j0 + block])
            if progress is not None:
                progress(min(j0 + block, n + 1), n + 1)
    return Path(path)
