"""
``imdrive-record --out DIR``: record topics to a rosbag2 MCAP bag (no ``ros2 bag`` needed).

    imdrive-record --out run1 [--topic NAME[:TYPE] ... | --drive NS ... | --all-drives]
                   [--duration S] [--ros-args ...]

Default topics: everything the three nodes of the recorder's namespace publish plus ``/clock``
and ``/diagnostics``. ``--drive /drive1 --drive /drive2`` records those drives,
``--all-drives`` every drive on the graph (a namespace with a plant, estimator or controller
node), also those that appear while it records; ``imdrive-replay --drive /drive2`` replays one
of them. Subscriptions are
raw (the serialized CDR goes to the file untouched). The file is flushed chunk by chunk every
``--flush-s``: after a SIGKILL the bag is readable up to the last flush (``imdrive-replay``
recovers it and warns). SIGINT/SIGTERM write what the readers still hold, finish the file and
write ``metadata.yaml``. Messages the middleware reports lost and gaps in the sample stamps of
the loop topics are counted, printed and stored in the bag's ``custom_data`` - never silent.
The node itself is ``nodes/recorder.py``.
"""

from __future__ import annotations

import argparse
import sys

from ..core.params import CONTROL_PERIOD_S


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-record', description=__doc__.split('\n')[1])
    ap.add_argument('--out', required=True, help='bag directory to create')
    ap.add_argument('--topic', action='append', metavar='NAME[:TYPE]',
                    help='topic to record (repeat); default: all the nodes publish')
    ap.add_argument('--drive', action='append', metavar='NS',
                    help='record the drive in namespace NS (repeat)')
    ap.add_argument('--all-drives', action='store_true',
                    help='record every drive on the graph, as they appear')
    ap.add_argument('--duration', type=float, default=0.0,
                    help='stop after this many wall seconds (0: until SIGINT/SIGTERM)')
    ap.add_argument('--flush-s', type=float, default=0.5, help='flush a chunk this often (s)')
    ap.add_argument('--sample-period', type=float, default=CONTROL_PERIOD_S,
                    help='T_s of the stamps, for the gap count (s)')
    ap.add_argument('--quiet', action='store_true', help='no periodic status line')
    return ap


def main(argv: list[str] | None = None) -> int:
    """Console entry point (``--ros-args`` are passed to rclpy)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        argv, ros_args = argv[:i], argv[i:]
    args = _parser().parse_args(argv)
    from ..nodes.spin import spin_nodes
    from ..nodes.recorder import Recorder, RecordSettings
    try:
        settings = RecordSettings(out=args.out, topics=tuple(args.topic or ()),
                                  duration=args.duration, flush_s=args.flush_s,
                                  sample_period=args.sample_period, quiet=args.quiet,
                                  drives=tuple(args.drive or ()), all_drives=args.all_drives)
        return spin_nodes([lambda: Recorder(settings)], ['imdrive-record', *ros_args])
    except ValueError as err:
        print(f'imdrive-record: error: {err}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
