"""
In-process delivery of the loop topics between the nodes of one process (``imdrive-stack``).

As rclcpp's intra-process communication does, a sample published by one node of the process
reaches the subscribers of the same process as its values, with no serialization, no DDS and
no executor event; DDS carries it only to subscribers outside the process (a recorder, ``ros2
topic echo``, a Foxglove bridge), which still see every loop topic on the graph through its
publisher. A process turns it on with :func:`enable` before it builds its nodes; every
``subscribe_values`` and ``SamplePublisher`` of a node in that context then goes through the
bus for the topic's resolved name (namespaces and remaps apply). A loop topic delivered in the
process is not subscribed over DDS: a publisher outside the process is not heard on it.

Delivery is in order, one sample at a time, never nested: a publishing callback runs to its
end before anyone receives, as over DDS, and its sample queues behind the ones pending. The
queue is run from the executor's own event queue (an empty message to itself on a hidden topic
wakes it), for at most ``SLICE_S`` of wall time per turn, so timers, services and parameter
changes run between slices as they run between DDS messages.
"""

from __future__ import annotations

from collections import deque
import os
import time
from typing import Any, Callable

from rclpy._rclpy_pybind11 import InvalidHandle
from rclpy.executors import ExternalShutdownException
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from std_msgs.msg import Empty

__all__ = ['LocalBus', 'enable', 'bus_of', 'SLICE_S']

SLICE_S = 0.002         # wall time the bus delivers for before it yields to the executor (s)

_BUSES: dict[int, 'LocalBus'] = {}
_WAKE_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                       depth=10)
_EMPTY = serialize_message(Empty())


class LocalBus:
    """The in-process subscribers of each resolved loop topic, and the queue of samples."""

    def __init__(self) -> None:
        self.subscribers: dict[str, list[tuple[Any, Callable]]] = {}
        self.callbacks: dict[str, list[Callable]] = {}
        self.queue: deque = deque()
        self.draining = False
        self.scheduled = False              # a wake-up is on its way
        self.resume = None                  # the wake-up's publisher (with its subscription)
        self.resume_owner = None            # the node they belong to (its cleanup destroys them)

    def callbacks_of(self, name: str) -> list[Callable]:
        """Return the (live) list of the callbacks subscribed to ``name``."""
        return self.callbacks.setdefault(name, [])

    def subscribe(self, node, name: str, callback: Callable) -> None:
        """Deliver ``name``'s samples to ``callback(t_ns, *values)`` of ``node``."""
        if self.resume is None:
            self._make_resume(node)
        self.subscribers.setdefault(name, []).append((node, callback))
        self.callbacks_of(name).append(callback)

    def _make_resume(self, node) -> None:
        # the queue is run from a callback of the executor's own event queue: an empty message
        # to itself on a hidden topic of this process (the EventsExecutor takes no guard
        # conditions, and a zero-period timer re-armed from its own callback starved the
        # service requests: the timers run before the queue, 16-33 s per lifecycle request in
        # test_change_state)
        name = f'/_imdrive_local_bus/p{os.getpid()}_{id(self) % 1000000}'
        self.resume = node.create_publisher(Empty, name, _WAKE_QOS)
        node.create_subscription(Empty, name, self._resumed, _WAKE_QOS, raw=True)
        self.resume_owner = node

    def _schedule(self) -> None:
        self.scheduled = True
        try:
            self.resume.publish(_EMPTY)
        except Exception:  # noqa: B902 - re-raised unless the process is shutting down
            # a SIGINT shut the context down while the queue ran (rclpy then refuses every
            # publish): the spin is ending, nothing is left to wake
            if self.resume_owner.context.ok():
                raise

    def forget(self, node) -> None:
        """Drop ``node``'s subscriptions (its ``cleanup``, its destruction)."""
        for name, subs in self.subscribers.items():
            subs[:] = [(n, cb) for n, cb in subs if n is not node]
            self.callbacks_of(name)[:] = [cb for _, cb in subs]
        if node is self.resume_owner:
            self.resume = self.resume_owner = None
            left = [n for subs in self.subscribers.values() for n, _ in subs]
            if left:
                self._make_resume(left[0])
                if self.scheduled:
                    self._schedule()

    def post(self, callbacks: list[Callable], values: tuple) -> None:
        """Queue one sample for ``callbacks``; it is delivered after the present callback."""
        self.queue.append((tuple(callbacks), values))
        if not self.draining and not self.scheduled:
            # as over DDS, the publishing callback runs to its end before anyone receives
            self._schedule()

    def _resumed(self, _data: bytes) -> None:
        self.scheduled = False
        try:
            self.drain()
        except (InvalidHandle, ExternalShutdownException):   # the process is ending
            pass

    def drain(self) -> None:
        """Deliver the queued samples in order for at most ``SLICE_S``; resume later if more."""
        if self.draining:
            return
        self.draining = True
        q = self.queue
        clock = time.perf_counter
        end = clock() + SLICE_S
        try:
            while q:
                callbacks, values = q.popleft()
                for cb in callbacks:
                    cb(*values)
                if q and clock() > end:
                    self._schedule()
                    return
        finally:
            self.draining = False


def enable(context) -> LocalBus:
    """Deliver the loop topics in-process among the nodes of ``context`` (before building)."""
    return _BUSES.setdefault(id(context), LocalBus())


def bus_of(context) -> LocalBus | None:
    """Return ``context``'s bus, or ``None`` when its loop topics go over DDS."""
    return _BUSES.get(id(context))


def disable(context) -> None:
    """Forget ``context``'s bus (the process's nodes are gone)."""
    _BUSES.pop(id(context), None)
