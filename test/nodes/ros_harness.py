"""Helpers for the node tests: start installed executables, probe topics over real DDS."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import time
from typing import Sequence

from geometry_msgs.msg import Vector3Stamped
from imdrive_sensorless.cli.executables import executable
from imdrive_sensorless.nodes.messaging import sample_of
import rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

T_S = 1.0 / 12000.0
# a loop that runs for longer than a node test takes (40 rad/s from 0.5 s, no load)
LOOP_SCENARIO = """
name: ros-bad-input
description: 40 rad/s from 0.5 s, no load, for the node tests that need a running loop
duration_s: 60.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 40.0], [60.0, 40.0]]
estimator:
  overrides: {q_flux: 2.0e-2}
"""


KEEP_ALL = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL)


def start(exe: str, *ros_args: str, log: Path | None = None,
          args: Sequence[str] = ()) -> subprocess.Popen:
    """Start an installed console script (as a user would): ``args``, then ``--ros-args``."""
    cmd = [str(executable(exe)), *args]
    if ros_args:
        cmd += ['--ros-args', *ros_args]
    out = open(log, 'w') if log else subprocess.DEVNULL
    return subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ))


def stop(*procs: subprocess.Popen, timeout: float = 15.0) -> list[int]:
    """SIGINT each process, wait, kill what does not end; return the exit codes."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    codes = []
    for p in procs:
        try:
            codes.append(p.wait(timeout=timeout))
        except subprocess.TimeoutExpired:
            p.kill()
            codes.append(p.wait())
    return codes


class Probe:
    """A node in the test process that records the loop's topics by sample index."""

    def __init__(self, name: str = 'probe', topics: tuple = ('speed', 'flux', 'truth'),
                 namespace: str | None = None) -> None:
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = Node(name, context=self.ctx, namespace=namespace)
        self.speed: dict[int, float] = {}
        self.flux: dict[int, complex] = {}
        self.truth: dict[int, float] = {}
        self.voltage: dict[int, complex] = {}
        self.currents: dict[int, tuple] = {}
        self.diagnostics: list = []
        n = self.node
        table = {'speed': (JointState, 'estimator/speed', self._speed),
                 'flux': (Vector3Stamped, 'estimator/rotor_flux', self._flux),
                 'truth': (JointState, 'plant/truth/rotor', self._truth),
                 'voltage': (Vector3Stamped, 'plant/applied_voltage', self._volt),
                 'currents': (Vector3Stamped, 'plant/phase_currents', self._cur)}
        for t in topics:
            typ, topic, cb = table[t]
            n.create_subscription(typ, topic, cb, KEEP_ALL)
        from diagnostic_msgs.msg import DiagnosticArray
        n.create_subscription(DiagnosticArray, '/diagnostics',
                              lambda m: self.diagnostics.append(m), 100)
        from rclpy.experimental import EventsExecutor
        self.ex = EventsExecutor(context=self.ctx)
        self.ex.add_node(n)
        from rclpy.task import Future
        self._never = Future()

    def _speed(self, m):
        self.speed[sample_of(m.header.stamp, T_S)] = m.velocity[0]

    def _flux(self, m):
        self.flux[sample_of(m.header.stamp, T_S)] = complex(m.vector.x, m.vector.y)

    def _truth(self, m):
        self.truth[sample_of(m.header.stamp, T_S)] = m.velocity[0]

    def _volt(self, m):
        self.voltage[sample_of(m.header.stamp, T_S)] = complex(m.vector.x, m.vector.y)

    def _cur(self, m):
        self.currents[sample_of(m.header.stamp, T_S)] = (m.vector.x, m.vector.y, m.vector.z)

    def spin_until(self, cond, timeout: float) -> bool:
        """Spin until ``cond()`` or the timeout (s); return whether it held."""
        # cond() is checked between 20 ms slices of spinning, not after every message: an
        # O(n) check per message fell behind the loop, and a reader that falls behind loses
        # samples from the writers' keep-last history
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.ex.spin_until_future_complete(self._never, timeout_sec=0.02)
            if cond():
                return True
        return cond()

    def wait_for_publishers(self, topics: dict[str, int], timeout: float) -> bool:
        """Spin until every topic has its number of publishers on the graph (+ 0.5 s)."""
        ok = self.spin_until(lambda: all(self.node.count_publishers(t) >= n
                                         for t, n in topics.items()), timeout)
        if ok:
            self.spin_until(lambda: False, 0.5)
        return ok

    def gate_when_matched(self, timeout: float) -> bool:
        """
        Add one more reader on ``plant/phase_currents`` once every reader has matched.

        DDS matches each side of a writer-reader pair on its own, and a volatile reader whose
        side matches after the writer's loses what was sent in between: a plant started with
        ``wait_for_subscribers`` counting this gate sends sample 0 only once the probe's own
        readers matched their writers. Return whether they did within ``timeout`` (s).
        """
        subs = [s for s in self.node.subscriptions if s.topic_name != '/diagnostics']
        ok = self.spin_until(lambda: all(s.get_publisher_count() >= 1 for s in subs), timeout)
        self.node.create_subscription(Vector3Stamped, 'plant/phase_currents', lambda m: None,
                                      KEEP_ALL)
        return ok

    def diag_values(self, name: str) -> list[dict]:
        """Key-value dicts of every received status named ``name``."""
        out = []
        for arr in self.diagnostics:
            for st in arr.status:
                if st.name == name:
                    out.append({'message': st.message, **{kv.key: kv.value for kv in st.values}})
        return out

    def close(self) -> None:
        """Destroy the node and shut the private context down."""
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


def call(probe: Probe, future, timeout: float = 60.0):
    """
    Spin ``probe`` until ``future`` is done; return its result (fail if it is not).

    A node's services are on the graph before its autostart configure ends, and they answer
    only after it: on a cold kernel cache and a loaded machine that took more than 10 s.
    """
    probe.ex.spin_until_future_complete(future, timeout_sec=timeout)
    assert future.done(), 'service did not answer'
    return future.result()


def answered(probe: Probe, request, timeout: float = 60.0, resend_s: float = 5.0):
    """
    Send ``request()`` (a service call's future) until one is answered; return the result.

    A client sees a server's request reader before the server's response writer has matched
    the client's response reader, and a response sent in between is lost: on a loaded machine
    a first call right after ``service_is_ready`` went unanswered for 60 s. The first call is
    therefore sent again every ``resend_s`` until one is answered (a discovery wait, as a
    ``ros2`` CLI user would retry); the calls after it go once.
    """
    end = time.monotonic() + timeout
    while True:
        future = request()
        left = end - time.monotonic()
        probe.ex.spin_until_future_complete(future, timeout_sec=max(min(resend_s, left), 0.0))
        if future.done():
            return future.result()
        assert time.monotonic() < end, 'service did not answer'


def params_ready(probe: Probe, client, timeout: float = 60.0) -> None:
    """Wait until a node's parameter services are on the graph and answer."""
    assert probe.spin_until(client.services_are_ready, timeout)
    answered(probe, client.list_parameters, timeout)


class Lifecycle:
    """``ros2 lifecycle get/set`` on one node, through its services."""

    def __init__(self, probe: Probe, node: str) -> None:
        from lifecycle_msgs.srv import ChangeState, GetState
        self.probe = probe
        self.get = probe.node.create_client(GetState, f'{node}/get_state')
        self.change = probe.node.create_client(ChangeState, f'{node}/change_state')
        assert probe.spin_until(lambda: self.get.service_is_ready()
                                and self.change.service_is_ready(), 30.0), node
        answered(probe, lambda: self.get.call_async(GetState.Request()))

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState
        return call(self.probe, self.get.call_async(GetState.Request())).current_state.label

    def go(self, label: str = '', tid: int = 0) -> bool:
        """Request the transition ``label`` (or, without a label, ``tid``); return success."""
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState
        req = ChangeState.Request(transition=Transition(id=tid, label=label))
        return call(self.probe, self.change.call_async(req)).success
