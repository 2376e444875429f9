"""
The live view of ``imdrive-stack --foxglove``: the composed stack's loop, streamed to Foxglove.

The three nodes share the process, so the view reads them in process instead of subscribing
(one more reader of each sample topic would cost every sample a delivery more): the plant
hands it sample ``k`` as it publishes it, the estimator its estimate of ``k``, and the row
goes out once both are there, every ``decimate``-th sample, on the channels of
:class:`~.foxglove_view.LiveView` (the layout ``docs/foxglove/live-layout.json`` serves both).
The rows are those of ``imdrive-sim``: its row ``j`` is sample ``k = j + 1``, with the
controller's reference and current references of the command it sent for sample ``k - 1``.
"""

from __future__ import annotations

from typing import Any

__all__ = ['StackView']


class StackView:
    """
    Rows of the running stack to a :class:`~.foxglove_view.LiveView`.

    The plant node calls :meth:`plant` with each sample it publishes, the estimator node
    :meth:`estimate` with each estimate; ``controller`` is the controller node (its loop's
    reference and current references are read when the plant's sample comes).
    """

    def __init__(self, view, controller=None) -> None:
        self.view = view
        self.controller = controller
        self.sent = 0
        self._pending: dict[int, dict[str, Any]] = {}

    def plant(self, k: int, T_s: float, sample, i_meas: complex) -> None:
        """Take the plant's sample ``k`` (a ``PlantSample``) and its measured current."""
        if k % self.view.decimate:
            return
        row = {'t': k * T_s, 'true': float(sample.w_mech), 'encoder': float(sample.encoder_speed),
               'psi_true': abs(complex(sample.psi_r)), 'i': i_meas,
               'tripped': bool(sample.tripped)}
        c = self.controller
        if c is not None and c.run is not None and c.run.loop is not None:
            loop = c.run.loop
            row.update(reference=float(loop.reference(max(k - 1, 0) * T_s)),
                       i_d_ref=float(loop.core.i_d_ref), i_q_ref=float(loop.core.i_q_ref),
                       limited=bool(loop.core.limited))
        else:
            row.update(reference=float('nan'), i_d_ref=float('nan'), i_q_ref=float('nan'),
                       limited=False)
        self._pending[k] = row
        if len(self._pending) > 64:               # an estimator that never answers: forget
            del self._pending[min(self._pending)]

    def estimate(self, k: int, w_mech: float, psi: complex, diverged: bool) -> None:
        """Take the estimate of sample ``k``; send the row when the plant's part is there."""
        row = self._pending.pop(k, None)
        if row is None:
            return
        t = row.pop('t')
        self.view.send(t, estimated=float(w_mech), psi_est=abs(psi), diverged=diverged, **row)
        self.sent += 1
