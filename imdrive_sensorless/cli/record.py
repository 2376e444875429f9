"""
``imdrive-record --out DIR``: record topics to a rosbag2 MCAP bag (no ``ros2 bag`` needed).

    imdrive-record --out run1 [--topic NAME[:TYPE] ...] [--duration S] [--ros-args ...]

Default topics: everything the three nodes publish plus ``/diagnostics``. Subscriptions are
raw (the serialized CDR goes to the file untouched). The file is flushed chunk by chunk every
``--flush-s``: after a SIGKILL the bag is readable up to the last flush (``imdrive-replay``
recovers it and warns). SIGINT/SIGTERM finish the file and write ``metadata.yaml``. Messages
the middleware reports lost and gaps in the sample stamps of the loop topics are counted,
printed and stored in the bag's ``custom_data`` - never silent.
"""

from __future__ import annotations

import argparse
import struct
import sys
import time

from ..bag.cdr import JOINT_STATE, VECTOR3_STAMPED
from ..bag.topics import NODE_TOPICS, QOS
from ..bag.writer import BagWriter, QosSpec

_STAMPED = {VECTOR3_STAMPED, JOINT_STATE}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-record', description=__doc__.split('\n')[1])
    ap.add_argument('--out', required=True, help='bag directory to create')
    ap.add_argument('--topic', action='append', metavar='NAME[:TYPE]',
                    help='topic to record (repeat); default: all the nodes publish')
    ap.add_argument('--duration', type=float, default=0.0,
                    help='stop after this many wall seconds (0: until SIGINT/SIGTERM)')
    ap.add_argument('--flush-s', type=float, default=0.5, help='flush a chunk this often (s)')
    ap.add_argument('--sample-period', type=float, default=1.0 / 12000.0,
                    help='T_s of the stamps, for the gap count (s)')
    ap.add_argument('--quiet', action='store_true', help='no periodic status line')
    return ap


def _msg_class(msgtype: str):
    import importlib
    pkg, _, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def make_recorder(args: argparse.Namespace):
    """Return a factory of the recorder node (for ``nodes._common.spin_nodes``)."""
    from rclpy.node import Node
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
    from rclpy.event_handler import SubscriptionEventCallbacks

    class Recorder(Node):
        def __init__(self) -> None:
            super().__init__('recorder')
            self.writer = BagWriter(args.out)
            self.lost: dict[str, int] = {}
            self.gaps: dict[str, int] = {}
            self._last_k: dict[str, int] = {}
            self._subs: dict = {}
            self._matched: tuple = ()
            self.done = False
            self.t0 = time.monotonic()
            self._last_status = self.t0
            topics = args.topic or list(NODE_TOPICS)
            for item in topics:
                name, _, typ = item.partition(':')
                typ = typ or NODE_TOPICS.get(name) or NODE_TOPICS.get(name.lstrip('/'))
                if not typ:
                    raise ValueError(f'topic {name}: give its type as NAME:pkg/msg/Type')
                full = self.resolve_topic_name(name)
                spec = QOS.get(full, QosSpec())
                qos = QoSProfile(
                    reliability=(ReliabilityPolicy.BEST_EFFORT if spec.reliability ==
                                 'best_effort' else ReliabilityPolicy.RELIABLE),
                    history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                    durability=DurabilityPolicy.VOLATILE)
                self.writer.add_topic(full, typ, spec)
                self.lost[full] = 0
                self.gaps[full] = 0
                cb = self._make_cb(full, typ in _STAMPED)
                ev = SubscriptionEventCallbacks(
                    message_lost=lambda info, t=full: self._on_lost(t, info))
                try:
                    sub = self.create_subscription(_msg_class(typ), full, cb, qos, raw=True,
                                                   event_callbacks=ev)
                except Exception:  # noqa: B902 - message-lost events unsupported: plain
                    sub = self.create_subscription(_msg_class(typ), full, cb, qos, raw=True)
                self._subs[full] = sub
            self.create_timer(args.flush_s, self._flush)
            self.create_timer(0.1, self._report_matches)
            self.get_logger().info(f'recording {len(topics)} topics to {args.out}')

        def _make_cb(self, topic: str, stamped: bool):
            w = self.writer
            T_s = args.sample_period

            def cb(data: bytes) -> None:
                w.write(topic, data, time.time_ns())
                if stamped and len(data) >= 12:
                    sec, ns = struct.unpack_from('<iI', data, 4)
                    k = round((sec + 1e-9 * ns) / T_s)
                    last = self._last_k.get(topic)
                    if last is not None and k > last + 1:     # a gap in the stamps (a late
                        self.gaps[topic] += k - last - 1      # start is not one)
                    self._last_k[topic] = k
            return cb

        def _report_matches(self) -> None:
            # log the topics whose every publisher on the graph this recorder has matched
            # (DDS matches each writer-reader pair on its own; a launcher that starts the
            # loop only after this line loses no first samples, e.g. imdrive-demo)
            matched = tuple(sorted(
                t for t, sub in self._subs.items()
                if 0 < self.count_publishers(t) <= sub.get_publisher_count()))
            if matched != self._matched:
                self._matched = matched
                self.get_logger().info(f'matched every publisher of: {" ".join(matched)}')

        def _on_lost(self, topic: str, info) -> None:
            self.lost[topic] += int(getattr(info, 'total_count_change', 1) or 1)

        def _flush(self) -> None:
            self.writer.flush()
            now = time.monotonic()
            if args.duration and now - self.t0 >= args.duration:
                self.done = True
            if not args.quiet and now - self._last_status >= 5.0:
                self._last_status = now
                n = self.writer.message_count
                print(f'imdrive-record: {n} messages, {n / (now - self.t0):.0f}/s, lost '
                      f'{sum(self.lost.values())}, stamp gaps {sum(self.gaps.values())}',
                      file=sys.stderr, flush=True)

        def destroy_node(self) -> None:
            w = self.writer
            w.custom_data['lost_messages'] = str(sum(self.lost.values()))
            w.custom_data['stamp_gaps'] = str(sum(self.gaps.values()))
            w.close()
            wall = time.monotonic() - self.t0
            print(f'imdrive-record: wrote {args.out}: {w.message_count} messages in '
                  f'{wall:.1f} s; lost {sum(self.lost.values())}, stamp gaps '
                  f'{sum(self.gaps.values())}', flush=True)
            for t in w.topics.values():
                extra = (f', LOST {self.lost[t.name]}' if self.lost[t.name] else '') + (
                    f', stamp gaps {self.gaps[t.name]}' if self.gaps[t.name] else '')
                print(f'  {t.name}: {t.count}{extra}', flush=True)
            super().destroy_node()

    return Recorder


def main(argv: list[str] | None = None) -> int:
    """Console entry point (``--ros-args`` are passed to rclpy)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        argv, ros_args = argv[:i], argv[i:]
    args = _parser().parse_args(argv)
    from ..nodes._common import spin_nodes
    try:
        return spin_nodes([make_recorder(args)], ['imdrive-record', *ros_args])
    except ValueError as err:
        print(f'imdrive-record: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
