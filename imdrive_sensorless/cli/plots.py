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
    true and estimated rotor-flux magnitude; measured current magnitude and q-current
    reference.
    ``runs`` maps a label to an object with the fields of ``SimResult``.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(4, 1, figsize=(10, 11), sharex=True)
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
        ax[3].plot(t, np.abs(r.i_meas[::decimate]), color=c, lw=0.6, label=f'{label} |i_s|')
        ax[3].plot(t, r.i_q_ref[::decimate], color=c, lw=0.6, ls=':', label=f'{label} i_q*')
    ax[0].set_ylabel('speed (rad/s)')
    ax[1].set_ylabel('estimated - true (rad/s)')
    ax[2].set_ylabel('|psi_r| (Wb)')
    ax[3].set_ylabel('current (A)')
    ax[3].set_xlabel('time (s)')
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc='best')
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
