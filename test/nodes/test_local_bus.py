"""
In-process delivery (``nodes.local_bus``) keeps DDS's order and reaches outside readers.

A publisher's callback ends before anyone receives, samples come in order, the executor runs
its timers between slices, a cleaned-up node receives nothing, and DDS carries the samples only
to readers outside the process (every one of them).
"""

import os
import subprocess
import sys
import time

from imdrive_sensorless.nodes import local_bus
from imdrive_sensorless.nodes.messaging import SamplePublisher, subscribe_values
from imdrive_sensorless.wire import topics as T
import pytest
import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

pytestmark = pytest.mark.ros


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx, args=[], domain_id=int(os.environ['ROS_DOMAIN_ID']))
    bus = local_bus.enable(ctx)
    yield ctx, bus
    local_bus.disable(ctx)
    ctx.try_shutdown()


def _spin(ex, until, timeout=10.0):
    end = time.monotonic() + timeout
    while not until() and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
    return until()


def test_samples_arrive_in_order_after_the_publishing_callback_and_slices_yield(context):
    ctx, bus = context
    a = Node('a', context=ctx)
    b = Node('b', context=ctx)
    got, trace = [], []
    pub = SamplePublisher(a, T.PHASE_CURRENTS)
    back = SamplePublisher(b, T.VOLTAGE_COMMAND)

    def on_current(t_ns, x, y, z):            # b answers each sample, a publishes the next
        got.append((t_ns, x, y, z))
        trace.append('b')
        back.send(t_ns, x, 0.0, 0.0)

    def on_command(t_ns, x, _y, _z):
        trace.append('a')
        if t_ns < 20000:
            pub.send(t_ns + 1, x + 1.0, 2.0, -3.0)
            trace.append('a sent')

    assert subscribe_values(b, T.PHASE_CURRENTS, on_current) is None     # no DDS reader
    subscribe_values(a, T.VOLTAGE_COMMAND, on_command)
    ticks = []
    a.create_timer(0.001, lambda: ticks.append(len(got)))
    ex = EventsExecutor(context=ctx)
    ex.add_node(a)
    ex.add_node(b)
    pub.send(0, 0.0, 2.0, -3.0)
    assert got == []                                     # delivered on the executor's turn
    assert _spin(ex, lambda: len(got) == 20001)
    assert [g[0] for g in got] == list(range(20001))
    assert got[7] == (7, 7.0, 2.0, -3.0)
    # a's callback ends ("a sent") before b receives what it sent
    assert trace[:6] == ['b', 'a', 'a sent', 'b', 'a', 'a sent']
    # the 1 ms timer ran while the chain of 40001 deliveries went on, not only after it
    assert any(0 < n < 20001 for n in ticks), ticks[:5]
    assert pub.readers() == 1 and pub.local and pub.pub.get_subscription_count() == 0
    # the publisher sends over DDS only when read outside the process: nobody here
    pub.refresh()
    assert pub.read and not pub.dds
    # cleanup: b's subscriptions are gone, a publishes to nobody in the process
    bus.forget(b)
    assert pub.readers() == 0 and not pub.local
    a.destroy_node()
    b.destroy_node()


def test_a_reader_outside_the_process_gets_every_sample_over_dds(context, tmp_path):
    ctx, bus = context
    a = Node('a', context=ctx)
    b = Node('b', context=ctx)
    inside = []
    pub = SamplePublisher(a, T.PHASE_CURRENTS)
    subscribe_values(b, T.PHASE_CURRENTS, lambda t, x, y, z: inside.append(t))
    # a reader in another process: it prints the stamps it got
    code = ('import rclpy, sys, time\n'
            'from rclpy.node import Node\n'
            'from imdrive_sensorless.nodes.messaging import subscribe_values\n'
            'from imdrive_sensorless.wire import topics as T\n'
            'rclpy.init(); n = Node("outside"); got = []\n'
            'subscribe_values(n, T.PHASE_CURRENTS, lambda t, x, y, z: got.append(t))\n'
            'print("ready", flush=True); end = time.monotonic() + 60\n'
            'while len(got) < 500 and time.monotonic() < end:\n'
            '    rclpy.spin_once(n, timeout_sec=0.1)\n'
            'print(",".join(map(str, got)), flush=True)\n')
    proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True,
                            env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
    try:
        assert proc.stdout.readline().strip() == 'ready'
        ex = EventsExecutor(context=ctx)
        ex.add_node(a)
        ex.add_node(b)
        assert _spin(ex, lambda: pub.pub.get_subscription_count() == 1, timeout=30.0)
        time.sleep(0.5)                                  # the reader's side matches too
        pub.refresh()
        assert pub.dds and pub.readers() == 2
        for k in range(500):
            pub.send(k, float(k), 0.0, -float(k))
        assert _spin(ex, lambda: len(inside) == 500)
        out, _ = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert inside == list(range(500))
    assert [int(v) for v in out.strip().split(',')] == list(range(500))
    a.destroy_node()
    b.destroy_node()
