"""
``imdrive-sim --foxglove``: a WebSocket client subscribes and gets the run, decoded, live.

The client speaks the Foxglove WebSocket protocol (``foxglove.sdk.v1``) with the ``websockets``
package: it reads the server's channel advertisements, subscribes to every channel, and decodes
the binary message frames (opcode 1, subscription id, log time in ns, JSON payload).
"""

import json
from pathlib import Path
import re
import struct
import subprocess
import sys
import time

from imdrive_sensorless.config import load_scenario, resolve_estimator
from imdrive_sensorless.core.param_specs import DEFAULT_ESTIMATOR
from imdrive_sensorless.core.sim.closed_loop import simulate
import numpy as np
import pytest

websockets = pytest.importorskip('websockets')
pytest.importorskip('foxglove')
from websockets.sync.client import connect  # noqa: E402  (after the skip)

SCENARIO = """
name: live-short
duration_s: 0.6
speed_reference: [[0.0, 0.0], [0.1, 0.0], [0.1, 30.0], [0.6, 30.0]]
estimator: {overrides: {q_flux: 2.0e-2}}
"""


def _receive(url: str) -> tuple[dict, dict]:
    """Subscribe to every advertised channel; return the channels and messages by topic."""
    channels, messages = {}, {}
    with connect(url, subprotocols=['foxglove.sdk.v1'], open_timeout=30) as ws:
        assert json.loads(ws.recv(timeout=30))['op'] == 'serverInfo'
        while len(channels) < 4:
            msg = json.loads(ws.recv(timeout=30))
            if msg['op'] == 'advertise':
                channels.update({c['id']: c for c in msg['channels']})
        subs = dict(enumerate(channels))
        ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': sid, 'channelId': cid} for sid, cid in subs.items()]}))
        try:
            while True:
                frame = ws.recv(timeout=120)          # a cold kernel cache compiles first
                if isinstance(frame, bytes) and frame[0] == 1:
                    sid, log_time = struct.unpack_from('<IQ', frame, 1)
                    topic = channels[subs[sid]]['topic']
                    messages.setdefault(topic, []).append((log_time, json.loads(frame[13:])))
        except websockets.ConnectionClosed:
            pass                                      # the run ended, the server stopped
    return channels, messages


def _serve_and_receive(cmd: list[str]) -> tuple[dict, dict]:
    """Run ``cmd`` (it prints the server's URL first), receive until it ends; exit 0."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline()
        url = re.search(r'ws://[\d.]+:\d+', line)
        assert url, line
        channels, messages = _receive(url.group(0))
        rest = proc.communicate(timeout=120)[0]
    finally:
        proc.kill()
    assert proc.returncode == 0, rest
    return channels, messages


def test_a_client_receives_the_run_live(tmp_path):
    path = tmp_path / 'live.yaml'
    path.write_text(SCENARIO)
    exe = Path(sys.executable).with_name('imdrive-sim')
    channels, messages = _serve_and_receive(
        [str(exe), '--scenario', str(path), '--foxglove', '0', '--foxglove-wait', '60',
         '--foxglove-rtf', '0.5', '--no-plot', '--out', str(tmp_path / 'out')])
    assert {c['topic'] for c in channels.values()} == {
        '/imdrive/speed', '/imdrive/flux', '/imdrive/current', '/imdrive/status'}
    assert all(c['encoding'] == 'json' and c['schemaEncoding'] == 'jsonschema'
               for c in channels.values())
    n = int(round(0.6 * 12000))
    speed = messages['/imdrive/speed']
    # (paced at half real time, 2000 messages/s in all, which this Python client takes in while
    # the other test worker loads the machine; at twice real time, 8000/s, a loaded run got 306
    # of 600: foxglove-sdk drops what does not fit in a slow client's queue)
    # one message every 12 samples (1 kHz of simulated time, the view's >= 100 Hz), in order
    assert len(speed) == n // 12 and all(len(messages[t]) == n // 12 for t in messages)
    times = np.array([t for t, _ in speed]) * 1e-9
    assert np.allclose(np.diff(times), 12 / 12000, atol=1e-9)
    # the values are the run's: imdrive-sim's own loop, sample by sample
    kind, overrides = resolve_estimator(DEFAULT_ESTIMATOR)          # imdrive-sim's default
    ref = simulate(load_scenario(path), kind, 'sensorless', estimator_overrides=overrides)
    rows = np.round(times * 12000).astype(int) - 1
    for key, signal in (('reference_rad_s', ref.w_ref), ('true_rad_s', ref.w_mech),
                        ('estimated_rad_s', ref.w_est)):
        assert np.array_equal([m[key] for _, m in speed], signal[rows]), key
    flux = [m['estimated_wb'] for _, m in messages['/imdrive/flux']]
    # (|psi| by Python's abs against numpy's: the last bit may differ)
    assert np.allclose(flux, np.abs(ref.psi_est[rows]), rtol=1e-14, atol=0.0)


@pytest.mark.ros
def test_a_client_receives_the_composed_stack_live(tmp_path, monkeypatch, new_domain):
    monkeypatch.setenv('ROS_DOMAIN_ID', str(new_domain()))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    path = tmp_path / 'live.yaml'
    path.write_text(SCENARIO)
    params = tmp_path / 'stack.yaml'
    params.write_text(f'/**:\n  ros__parameters:\n    scenario: {path}\n'
                      f'plant:\n  ros__parameters:\n    exit_when_done: true\n')
    exe = Path(sys.executable).with_name('imdrive-stack')
    channels, messages = _serve_and_receive(
        [str(exe), '--foxglove', '0', '--foxglove-wait', '60', '--ros-args', '--params-file',
         str(params)])
    assert {c['topic'] for c in channels.values()} == set(messages)
    n = int(round(0.6 * 12000))
    speed = messages['/imdrive/speed']
    # (paced at half real time, 2000 messages/s in all, which this Python client takes in while
    # the other test worker loads the machine; at twice real time, 8000/s, a loaded run got 306
    # of 600: foxglove-sdk drops what does not fit in a slow client's queue)
    # sample k = 0, 12, ..., n: the client subscribed before the loop started (--foxglove-wait)
    times = np.array([t for t, _ in speed]) * 1e-9
    assert len(speed) == n // 12 + 1 and np.allclose(np.diff(times), 12 / 12000, atol=1e-9)
    # the composed stack's loop is imdrive-sim's: sample k is its row k - 1
    kind, overrides = resolve_estimator(DEFAULT_ESTIMATOR)          # imdrive-sim's default
    ref = simulate(load_scenario(path), kind, 'sensorless', estimator_overrides=overrides)
    rows = np.round(times[1:] * 12000).astype(int) - 1
    for key, signal in (('reference_rad_s', ref.w_ref), ('true_rad_s', ref.w_mech),
                        ('estimated_rad_s', ref.w_est), ('encoder_rad_s', ref.w_encoder)):
        assert np.array_equal([m[key] for _, m in speed[1:]], signal[rows]), key
    current = messages['/imdrive/current'][1:]
    for key, signal in (('i_d_ref_a', ref.i_d_ref), ('i_q_ref_a', ref.i_q_ref)):
        assert np.array_equal([m[key] for _, m in current], signal[rows]), key
    assert np.allclose([m['estimated_wb'] for _, m in messages['/imdrive/flux'][1:]],
                       np.abs(ref.psi_est[rows]), rtol=1e-14, atol=0.0)


def _start_sim(tmp_path, *extra: str) -> tuple[subprocess.Popen, str]:
    """Start ``imdrive-sim --foxglove`` on the short scenario; return it and its URL."""
    path = tmp_path / 'live.yaml'
    path.write_text(SCENARIO)
    exe = Path(sys.executable).with_name('imdrive-sim')
    proc = subprocess.Popen([str(exe), '--scenario', str(path), '--foxglove', '0',
                             '--foxglove-rtf', '0.5', '--no-plot', '--out',
                             str(tmp_path / 'out'), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    line = proc.stdout.readline()
    url = re.search(r'ws://([\d.]+):(\d+)', line)
    assert url, line
    return proc, url


def _line_with(proc, words: str, timeout_s: float) -> str:
    """Read ``proc``'s output until a line holds ``words``; return what was read."""
    import select
    seen, deadline = '', time.monotonic() + timeout_s
    while words not in seen:
        left = deadline - time.monotonic()
        assert left > 0 and select.select([proc.stdout], [], [], left)[0], seen
        line = proc.stdout.readline()
        assert line, seen                                  # the process ended first
        seen += line
    return seen


def test_an_idle_connection_neither_hangs_the_run_nor_keeps_its_results(tmp_path):
    # a TCP connection to the port that never sends a byte (no WebSocket handshake): the
    # server's stop waited for it as long as it stayed open, and metrics.json came after
    import socket
    proc, url = _start_sim(tmp_path)
    try:
        with socket.create_connection((url.group(1), int(url.group(2)))):
            out = proc.communicate(timeout=120)[0]          # ends while the socket is open
            assert proc.returncode == 0, out
            assert (tmp_path / 'out' / 'metrics.json').is_file()
            assert 'did not close in 2 s; exiting anyway' in out, out
    finally:
        proc.kill()


def test_a_client_that_stops_reading_does_not_hold_the_run(tmp_path):
    # subscribed to everything, then it never reads again while the test holds it open: its
    # queue fills and the run goes on. The results are on disk before the server stops, and the
    # process exits within the stop's 2 s bound of that (a hang detector with a wide margin);
    # the SDK's stop alone held the exit for 37 s, and the results came after it
    proc, url = _start_sim(tmp_path, '--foxglove-wait', '60')
    metrics = tmp_path / 'out' / 'metrics.json'
    try:
        with connect(url.group(0), subprotocols=['foxglove.sdk.v1'], open_timeout=30,
                     max_queue=1) as ws:
            assert json.loads(ws.recv(timeout=30))['op'] == 'serverInfo'
            channels = {}
            while len(channels) < 4:
                msg = json.loads(ws.recv(timeout=30))
                if msg['op'] == 'advertise':
                    channels.update({c['id']: c for c in msg['channels']})
            ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': sid, 'channelId': cid} for sid, cid in enumerate(channels)]}))
            line = _line_with(proc, 'stopping the server', 180)   # a cold cache compiles
            assert metrics.is_file(), 'the server stops before the results are written'
            out = proc.communicate(timeout=20)[0]           # ends while the client stalls
            assert proc.returncode == 0, line + out
    finally:
        proc.kill()
