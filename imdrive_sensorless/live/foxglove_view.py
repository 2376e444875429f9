"""
A live view of a run in Foxglove: a WebSocket server (foxglove-sdk) streaming the loop's signals.

``imdrive-sim --foxglove [PORT]`` and ``imdrive-stack --foxglove [PORT]`` (``live.stack_view``)
start it: open Foxglove, *Open connection*, *Foxglove WebSocket*, ``ws://127.0.0.1:PORT``, and
the layout ``docs/foxglove/live-layout.json``. The channels carry JSON (a JSON schema each),
one message every ``decimate`` samples (12: 1 kHz of simulated time), stamped with the
simulated time (a value that is not finite is ``null``):

- ``/imdrive/speed``: reference, true, estimated and encoder speed, and the estimation error
  (estimated - true), mechanical rad/s;
- ``/imdrive/flux``: true and estimated rotor-flux magnitude (Wb);
- ``/imdrive/current``: measured stator current (alpha, beta, magnitude) and the d/q current
  references (A);
- ``/imdrive/status``: diverged, tripped, current-limited flags.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np

from ..optional import require

__all__ = ['LiveView', 'CHANNELS']


def _schema(**fields: str) -> dict[str, Any]:
    return {'type': 'object', 'properties': {
        name: {'type': [kind, 'null'] if kind == 'number' else kind, 'description': text}
        for name, (kind, text) in {'t_s': ('number', 'simulated time (s)'),
                                   **{k: tuple(v.split('|')) for k, v in fields.items()}}.items()}}


CHANNELS = {
    '/imdrive/speed': _schema(reference_rad_s='number|speed reference (mechanical rad/s)',
                              true_rad_s='number|true speed', estimated_rad_s='number|estimate',
                              encoder_rad_s='number|encoder PLL speed',
                              error_rad_s='number|estimated - true'),
    '/imdrive/flux': _schema(true_wb='number|true rotor-flux magnitude (Wb)',
                             estimated_wb='number|estimated rotor-flux magnitude (Wb)'),
    '/imdrive/current': _schema(i_alpha_a='number|measured stator current, alpha (A)',
                                i_beta_a='number|measured stator current, beta (A)',
                                magnitude_a='number|measured stator-current magnitude (A)',
                                i_d_ref_a='number|d-current reference (A)',
                                i_q_ref_a='number|q-current reference (A)'),
    '/imdrive/status': _schema(diverged='boolean|the estimator flagged a divergence',
                               tripped='boolean|the inverter tripped on over-current',
                               current_limited='boolean|the speed loop is at its current limit'),
}


def _json(x: float) -> float | None:
    return x if math.isfinite(x) else None


class LiveView:
    """The server and its channels; :meth:`log` sends rows of a run (a ``SimResult``)."""

    def __init__(self, port: int = 8765, host: str = '127.0.0.1', decimate: int = 12) -> None:
        foxglove = require('foxglove')
        if decimate < 1:
            raise ValueError(f'decimate: at least 1, got {decimate}')
        self.decimate = decimate
        self.subscribed = threading.Event()
        view = self

        class _Listener(foxglove.ServerListener):
            def on_subscribe(self, client, channel) -> None:      # noqa: D102 (SDK callback)
                view.subscribed.set()

        self.context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name='imdrive_sensorless', host=host, port=port,
                                                context=self.context,
                                                server_listener=_Listener())
        except Exception as err:             # the SDK raises its own error types
            raise ValueError(f'--foxglove: cannot serve on {host}:{port} ({err})') from None
        self.url = f'ws://{host}:{self.server.port}'
        self.channels = {topic: foxglove.Channel(topic, schema=schema, context=self.context)
                         for topic, schema in CHANNELS.items()}

    def wait_for_client(self, timeout_s: float) -> bool:
        """Wait until a client subscribes to a channel (at most ``timeout_s``)."""
        return self.subscribed.wait(timeout_s)

    def log(self, r, k0: int, k1: int) -> int:
        """Send rows ``k0 .. k1 - 1`` of run ``r``, every ``decimate``-th; return how many."""
        rows = np.arange(k0 + (-k0) % self.decimate, k1, self.decimate)
        for j in rows.tolist():
            self.send(float(r.t_s[j]), reference=float(r.w_ref[j]), true=float(r.w_mech[j]),
                      estimated=float(r.w_est[j]), encoder=float(r.w_encoder[j]),
                      psi_true=abs(complex(r.psi_r[j])), psi_est=abs(complex(r.psi_est[j])),
                      i=complex(r.i_meas[j]), i_d_ref=float(r.i_d_ref[j]),
                      i_q_ref=float(r.i_q_ref[j]), diverged=bool(r.diverged[j]),
                      tripped=bool(r.tripped[j]), limited=bool(r.limited[j]))
        return len(rows)

    def send(self, t: float, *, reference: float, true: float, estimated: float,
             encoder: float, psi_true: float, psi_est: float, i: complex, i_d_ref: float,
             i_q_ref: float, diverged: bool, tripped: bool, limited: bool) -> None:
        """
        Send one row at simulated time ``t`` (s) on the four channels.

        A value that is not finite goes as ``null``: JSON has no NaN, and the Foxglove app
        refuses a message that carries one.
        """
        stamp = int(round(t * 1e9))
        ch = self.channels
        ch['/imdrive/speed'].log(
            {'t_s': t, 'reference_rad_s': _json(reference), 'true_rad_s': _json(true),
             'estimated_rad_s': _json(estimated), 'encoder_rad_s': _json(encoder),
             'error_rad_s': _json(estimated - true)}, log_time=stamp)
        ch['/imdrive/flux'].log({'t_s': t, 'true_wb': _json(psi_true),
                                 'estimated_wb': _json(psi_est)}, log_time=stamp)
        ch['/imdrive/current'].log(
            {'t_s': t, 'i_alpha_a': _json(i.real), 'i_beta_a': _json(i.imag),
             'magnitude_a': _json(abs(i)), 'i_d_ref_a': _json(i_d_ref),
             'i_q_ref_a': _json(i_q_ref)}, log_time=stamp)
        ch['/imdrive/status'].log({'t_s': t, 'diverged': diverged, 'tripped': tripped,
                                   'current_limited': limited}, log_time=stamp)

    def close(self, timeout_s: float = 2.0) -> bool:
        """
        Stop the server, waiting at most ``timeout_s`` for it; return whether it stopped.

        The SDK's ``stop`` waits for every connection to close: an idle TCP connection to the
        port (nothing sent, no WebSocket handshake) held it for as long as it stayed open, and
        a subscribed client that stopped reading for 37 s. It runs on a thread here; one that
        does not return in time is left to the process's exit.
        """
        stopper = threading.Thread(target=self.server.stop, daemon=True,
                                   name='foxglove-stop')
        stopper.start()
        stopper.join(timeout_s)
        return not stopper.is_alive()
