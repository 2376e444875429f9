"""PNG plots of closed-loop runs and estimator comparisons (matplotlib, Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def plot_runs(title: str, runs: Mapping[str, object], path: Path, decimate: int = 12) -> Path:
    """
    Four panels a drive engineer expects, one line per run.

    Reference, true (solid) and estimated (dashed) speed; speed error (estimated - true);
    true and estimated rotor-flux magnitude and the cascade's flux reference (dotted; it falls
    above base speed with field weakening); measured current magnitude and q-current reference;
    and a fifth when a run had a DC link: the true and measured bus voltage. ``runs`` maps a
    label to an object with the fields of ``SimResult``.
    """
    plt = _pyplot()
    bus = any(getattr(r, 'dc_link', False) for r in runs.values())
    fig, ax = plt.subplots(5 if bus else 4, 1, figsize=(10, 13.5 if bus else 11), sharex=True)
    first = True
    for n, (label, r) in enumerate(runs.items()):
        t = r.t_s[::decimate]
        c = f'C{n}'
        if first:
            ax[0].plot(t, r.w_ref[::decimate], 'k--', lw=1.0, label='reference')
            first = False
        ax[0].plot(t, r.w_mech[::decimate], color=c, lw=1.2, alpha=0.5, label=f'{label} true')
        ax[0].plot(t, r.w_est[::decimate], color=c, lw=0.7, ls='--', label=f'{label} estimate')
        ax[1].plot(t, (r.w_est - r.w_mech)[::decimate], color=c, lw=0.6, label=label)
        ax[2].plot(t, np.abs(r.psi_r[::decimate]), color=c, lw=1.2, alpha=0.5,
                   label=f'{label} true')
        ax[2].plot(t, np.abs(r.psi_est[::decimate]), color=c, lw=0.7, ls='--',
                   label=f'{label} estimate')
        if getattr(r, 'psi_ref', None) is not None:
            ax[2].plot(t, r.psi_ref[::decimate], color=c, lw=0.6, ls=':',
                       label=f'{label} reference')
        ax[3].plot(t, np.abs(r.i_meas[::decimate]), color=c, lw=0.6, label=f'{label} |i_s|')
        ax[3].plot(t, r.i_q_ref[::decimate], color=c, lw=0.6, ls=':', label=f'{label} i_q*')
        if bus and getattr(r, 'dc_link', False):
            ax[4].plot(t, r.u_dc_meas[::decimate], color=c, lw=0.4, alpha=0.5,
                       label=f'{label} measured')
            ax[4].plot(t, r.u_dc[::decimate], color=c, lw=0.8, label=f'{label} true')
    ax[0].set_ylabel('speed (rad/s)')
    ax[1].set_ylabel('estimated - true (rad/s)')
    ax[2].set_ylabel('|psi_r| (Wb)')
    ax[3].set_ylabel('current (A)')
    if bus:
        ax[4].set_ylabel('DC bus (V)')
    ax[-1].set_xlabel('time (s)')
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc='best')
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_bag_panels(data, path: Path, decimate: int = 12) -> Path:
    """
    Draw the panels of ``docs/foxglove/bag-layout.json`` for a recorded bag, in matplotlib.

    Speed (true, estimated, encoder), speed error (estimated - true), rotor-flux magnitude
    (true, estimated), phase currents, and the diagnostics' level per node. ``data`` is a
    :class:`~..bag.reader.BagData`; a topic missing from the bag leaves its panel empty.
    """
    from ..bag.cdr import decode_joint_state, decode_vector3_stamped
    plt = _pyplot()

    def topic(name, decode):
        td = data.topics.get(name)
        return decode(td.payloads) if td is not None and td.count else None

    true = topic('/plant/truth/rotor', decode_joint_state)
    est = topic('/estimator/speed', decode_joint_state)
    enc = topic('/plant/encoder', decode_joint_state)
    psi, psi_est = (topic(n, decode_vector3_stamped) for n in ('/plant/truth/rotor_flux',
                                                               '/estimator/rotor_flux'))
    cur = topic('/plant/phase_currents', decode_vector3_stamped)
    fig, ax = plt.subplots(5, 1, figsize=(10, 12), sharex=True)
    for s, label, style in ((true, 'true', '-'), (est, 'estimated', '--'), (enc, 'encoder', ':')):
        if s is not None:
            ax[0].plot(s.t[::decimate], s.values[::decimate, 1], style, lw=0.9, label=label)
    if true is not None and est is not None:
        k_true = dict(zip(true.t_ns.tolist(), true.values[:, 1]))
        both = [(t, w - k_true[k]) for t, k, w in zip(est.t, est.t_ns.tolist(),
                                                      est.values[:, 1]) if k in k_true]
        if both:
            t, e = np.array(both).T
            ax[1].plot(t[::decimate], e[::decimate], lw=0.6)
    for s, label in ((psi, 'true'), (psi_est, 'estimated')):
        if s is not None:
            ax[2].plot(s.t[::decimate], s.values[::decimate, 2], lw=0.9, label=label)
    if cur is not None:
        for j, label in enumerate(('i_a', 'i_b', 'i_c')):
            ax[3].plot(cur.t[::decimate], cur.values[::decimate, j], lw=0.5, label=label)
    _diagnostics_panel(ax[4], data.topics.get('/diagnostics'))
    for a, title, unit in zip(ax, ('speed (mechanical)', 'speed error, estimated - true',
                                   'rotor-flux magnitude', 'phase currents',
                                   'diagnostics level'),
                              ('rad/s', 'rad/s', 'Wb', 'A', '0 OK, 1 WARN, 2 ERROR')):
        a.set_title(title, fontsize=10)
        a.set_ylabel(unit)
        a.grid(alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8, loc='upper right')
    ax[-1].set_xlabel("t (s, the samples' stamps)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _diagnostics_panel(ax, td) -> None:
    """Each node's diagnostics level over time (the DiagnosticArray messages of ``td``)."""
    if td is None or not td.count:
        return
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message
    levels: dict[str, list] = {}
    for payload in td.payloads:
        msg = deserialize_message(bytes(payload), DiagnosticArray)
        t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        for st in msg.status:
            levels.setdefault(st.name, []).append((t, st.level[0] if isinstance(
                st.level, bytes) else int(st.level)))
    for name, points in sorted(levels.items()):
        t, level = np.array(sorted(points)).T
        ax.step(t, level, where='post', lw=1.0, label=name)
    ax.set_ylim(-0.2, 3.2)
