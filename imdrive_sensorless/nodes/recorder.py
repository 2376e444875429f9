"""
The ``recorder`` node of ``imdrive-record``: raw subscriptions written to a rosbag2 MCAP bag.

Subscriptions are raw (the serialized CDR goes to the file untouched). A drive's sample topics
are taken in blocks (``<topic>/block``, ``wire.blocks``: off the loop's critical path) and each
row is written back as the topic's own message, stamped as it was: the bag holds the same
per-sample topics as a recording of every message would. Every flush period the
node writes what the executor has not yet delivered, flushes a chunk, and at the end (SIGINT,
SIGTERM, ``--duration``) takes every message still queued in its readers before it closes the
file: a message the middleware has acknowledged is in the bag. Messages the middleware reports
lost and gaps in the sample stamps are counted and stored in the bag's ``custom_data``.

What it records: the topics given; else the drive of its own namespace, the drives of
``drives`` (namespaces), or every drive on the graph (``all_drives``: each namespace holding
a ``plant``, ``estimator`` or ``controller`` node, found at start and while it records);
``/clock`` and ``/diagnostics`` once.
"""

from __future__ import annotations

from dataclasses import dataclass
import importlib
import sys
import time
from typing import Callable

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray, String


from .messaging import codec_of, qos_profile
from ..bag.writer import BagWriter
from ..core.params import CONTROL_PERIOD_S
from ..wire import topics as T
from ..wire.blocks import BLOCK_QOS, decode_block, values_of
from ..wire.codec import CdrError, message_stamp_ns
from ..wire.stamps import sample_of_ns
from ..wire.topics import NODE_TOPICS, QosSpec, RECORDED, SAMPLE_TOPICS, STAMPED_TYPES

_QOS = {t.name: t.qos for t in RECORDED}      # by the name wire.topics gives (relative or not)
_SAMPLE_TOPICS = {t.name: t for t in SAMPLE_TOPICS}     # recorded from their blocks
_STATUS_EVERY_S = 5.0
_DRIVE_NODES = frozenset({'plant', 'estimator', 'controller'})
_DISCOVER_EVERY_S = 0.2


@dataclass(frozen=True)
class RecordSettings:
    """What to record, where, and how often to flush (``imdrive-record``'s options)."""

    out: str
    topics: tuple[str, ...] = ()          # NAME[:TYPE]; empty: everything the nodes publish
    duration: float = 0.0                 # wall seconds; 0: until SIGINT/SIGTERM
    flush_s: float = 0.5
    sample_period: float = CONTROL_PERIOD_S
    quiet: bool = False
    drives: tuple[str, ...] = ()          # namespaces of the drives to record (with topics=())
    all_drives: bool = False              # every drive on the graph, as it appears

    def __post_init__(self) -> None:
        if self.topics and (self.drives or self.all_drives):
            raise ValueError('give topics, drives or all drives, not several of them')
        if self.drives and self.all_drives:
            raise ValueError('give drives or all drives, not both')
        for ns in self.drives:
            if not ns.startswith('/'):
                raise ValueError(f'drive namespace {ns!r}: start it with / (e.g. /drive1)')


def _msg_class(msgtype: str):
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


class Recorder(Node):
    """Record topics to a bag; ``done`` turns true after ``settings.duration``."""

    def __init__(self, settings: RecordSettings, **node_options) -> None:
        super().__init__('recorder', **node_options)
        self.settings = settings
        self.writer = BagWriter(settings.out)
        self.lost: dict[str, int] = {}
        self.gaps: dict[str, int] = {}
        self.late = 0                      # messages taken by a drain, not by the executor
        self._last_k: dict[str, int] = {}
        self._step: dict[str, int] = {}    # a topic's own period in samples (the smallest seen)
        self._subs: dict = {}
        self._writes: dict[str, Callable[[bytes], None]] = {}
        self._takes: dict[str, Callable[[bytes], None]] = {}   # by subscription topic
        self._recorded_as: dict[str, str] = {}      # subscription topic -> topic in the bag
        self.bad_blocks = 0
        self._matched: tuple = ()
        self.done = False
        self.t0 = time.monotonic()
        self._last_status = self.t0
        self.drives: list[str] = []
        if settings.topics:
            for item in settings.topics:
                self._subscribe(item)
            what = f'{len(settings.topics)} topics'
        elif settings.drives or settings.all_drives:
            for name in NODE_TOPICS:
                if name.startswith('/'):                       # /clock, /diagnostics: once
                    self._subscribe(name)
            for ns in settings.drives:
                self._add_drive(ns)
            if settings.all_drives:
                self.create_timer(_DISCOVER_EVERY_S, self._discover)
            what = ('every drive on the graph' if settings.all_drives
                    else 'drives ' + ' '.join(settings.drives))
        else:
            for item in NODE_TOPICS:
                self._subscribe_drive_topic(item)
            what = f'{len(NODE_TOPICS)} topics'
        self._matched_pub = self.create_publisher(String, T.RECORDER_MATCHED.name,
                                                  qos_profile(T.RECORDER_MATCHED.qos))
        self.create_timer(settings.flush_s, self._flush)
        self.create_timer(0.1, self._report_matches)
        self.get_logger().info(f'recording {what} to {settings.out}')

    def _add_drive(self, ns: str) -> None:
        """Record the drive in namespace ``ns`` (its nodes' topics)."""
        ns = ns.rstrip('/')
        if ns in self.drives:
            return
        self.drives.append(ns)
        n = 0
        for name, typ in NODE_TOPICS.items():
            if not name.startswith('/'):
                self._subscribe_drive_topic(name, ns)
                n += 1
        self.get_logger().info(f'recording the drive {ns or "/"} ({n} topics)')

    def _discover(self) -> None:
        for name, ns in self.get_node_names_and_namespaces():
            if name in _DRIVE_NODES:
                self._add_drive(ns)

    def _subscribe_drive_topic(self, name: str, ns: str = '') -> None:
        """Record one of the drive's topics: a sample topic in blocks, the others as they are."""
        topic = _SAMPLE_TOPICS.get(name)
        if topic is None:
            self._subscribe(f'{ns}/{name}:{NODE_TOPICS[name]}' if ns else name,
                            _QOS[name] if ns else None)
            return
        full = self.resolve_topic_name(f'{ns}/{name}' if ns else name)
        write = self._add_topic(full, topic.msgtype, topic.qos)
        encode = codec_of(topic).encode

        def take(data: bytes) -> None:
            try:
                rows = decode_block(topic, data)
            except CdrError as err:
                self.bad_blocks += 1
                self.get_logger().error(f'{full}/block: undecodable block dropped: {err}')
                return
            for row in rows:
                write(encode(*values_of(topic, row)))
        self._add_subscription(f'{full}/block', Float64MultiArray, BLOCK_QOS, take, full)

    def _add_subscription(self, name: str, msg, spec: QosSpec, take: Callable[[bytes], None],
                          recorded_as: str) -> None:
        self._takes[name] = take
        self._recorded_as[name] = recorded_as
        ev = SubscriptionEventCallbacks(
            message_lost=lambda info, t=recorded_as: self._on_lost(t, info))
        qos = qos_profile(spec)
        try:
            sub = self.create_subscription(msg, name, take, qos, raw=True, event_callbacks=ev)
        except Exception:  # noqa: B902 - message-lost events unsupported: plain
            sub = self.create_subscription(msg, name, take, qos, raw=True)
        self._subs[name] = sub

    def _subscribe(self, item: str, spec: QosSpec | None = None) -> None:
        name, _, typ = item.partition(':')
        typ = typ or NODE_TOPICS.get(name) or NODE_TOPICS.get(name.lstrip('/'))
        if not typ:
            raise ValueError(f'topic {name}: give its type as NAME:pkg/msg/Type')
        full = self.resolve_topic_name(name)
        if spec is None:
            spec = _QOS.get(name, _QOS.get(name.lstrip('/'), QosSpec()))
        write = self._add_topic(full, typ, spec)
        self._add_subscription(full, _msg_class(typ), spec, write, full)

    def _add_topic(self, full: str, typ: str, spec: QosSpec) -> Callable[[bytes], None]:
        """Add ``full`` to the bag and its counts; return the writer of its messages."""
        self.writer.add_topic(full, typ, spec)
        self.lost[full] = 0
        self.gaps[full] = 0
        write = self._writes[full] = self._make_write(full, typ in STAMPED_TYPES)
        return write

    def _make_write(self, topic: str, stamped: bool) -> Callable[[bytes], None]:
        w = self.writer
        T_s = self.settings.sample_period

        def write(data: bytes) -> None:
            w.write(topic, data, time.time_ns())
            t_ns = message_stamp_ns(data) if stamped else None
            if t_ns is not None:
                k = sample_of_ns(t_ns, T_s)
                # gaps count the messages missing against the topic's own period (a truth
                # topic decimated by 120 steps 120 samples a message); a late start is none
                last = self._last_k.get(topic)
                if last is not None and k > last:
                    d = k - last
                    step = self._step.get(topic)
                    if step is None or d < step:
                        self._step[topic] = step = d
                    if d > step:
                        self.gaps[topic] += round(d / step) - 1
                self._last_k[topic] = k
        return write

    def drain(self) -> int:
        """
        Write every message waiting in the readers that the executor has not delivered.

        It runs on the executor's thread (the flush timer) or after the spin, so the order of
        each topic is kept. A reliable writer counts a message as delivered once it is in the
        reader's queue; without this, the messages still queued when the spin ends (a slow or
        missed executor event) would be acknowledged but never written.
        """
        n = 0
        for topic, sub in self._subs.items():
            write = self._takes[topic]
            while True:
                with sub.handle:
                    got = sub.handle.take_message(sub.msg_type, True)
                if got is None:
                    break
                write(got[0])
                n += 1
        self.late += n
        return n

    def _report_matches(self) -> None:
        # publish (and log) the topics whose every publisher on the graph this recorder has
        # matched: DDS matches each writer-reader pair on its own, and a launcher that starts
        # the loop once its topics are there loses no first samples (imdrive-demo)
        matched = tuple(sorted(
            self._recorded_as[t] for t, sub in self._subs.items()
            if 0 < self.count_publishers(t) <= sub.get_publisher_count()))
        if matched != self._matched:
            self._matched = matched
            self._matched_pub.publish(String(data=' '.join(matched)))
            self.get_logger().info(f'matched every publisher of: {" ".join(matched)}')

    def _on_lost(self, topic: str, info) -> None:
        self.lost[topic] += int(getattr(info, 'total_count_change', 1) or 1)

    def _flush(self) -> None:
        self.drain()
        self.writer.flush()
        now = time.monotonic()
        if self.settings.duration and now - self.t0 >= self.settings.duration:
            self.done = True
        if not self.settings.quiet and now - self._last_status >= _STATUS_EVERY_S:
            self._last_status = now
            n = self.writer.message_count
            print(f'imdrive-record: {n} messages, {n / (now - self.t0):.0f}/s, lost '
                  f'{sum(self.lost.values())}, stamp gaps {sum(self.gaps.values())}',
                  file=sys.stderr, flush=True)

    def _close(self) -> None:
        try:
            self.drain()
        except Exception as err:  # noqa: B902 - the file must be finished whatever the reader
            print(f'imdrive-record: could not take the last queued messages: {err}',
                  file=sys.stderr, flush=True)
        w = self.writer
        w.custom_data['lost_messages'] = str(sum(self.lost.values()))
        w.custom_data['stamp_gaps'] = str(sum(self.gaps.values()))
        if self.bad_blocks:
            w.custom_data['undecodable_blocks'] = str(self.bad_blocks)
        w.close()

    def destroy_node(self) -> None:
        """Take what is still queued, finish the bag, print the counts, destroy the node."""
        self._close()
        w = self.writer
        wall = time.monotonic() - self.t0
        late = (f"; {self.late} taken from the readers' queues (not delivered by the "
                'executor)' if self.late else '')
        print(f'imdrive-record: wrote {self.settings.out}: {w.message_count} messages in '
              f'{wall:.1f} s; lost {sum(self.lost.values())}, stamp gaps '
              f'{sum(self.gaps.values())}{late}', flush=True)
        for t in w.topics.values():
            extra = (f', LOST {self.lost[t.name]}' if self.lost[t.name] else '') + (
                f', stamp gaps {self.gaps[t.name]}' if self.gaps[t.name] else '')
            print(f'  {t.name}: {t.count}{extra}', flush=True)
        super().destroy_node()
