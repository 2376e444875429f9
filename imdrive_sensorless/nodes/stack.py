"""
``imdrive-stack``: the plant, estimator and controller nodes in one process on one executor.

The same node classes as the three executables, for speed when nobody needs them apart. The
loop topics pass between them in-process (``local_bus``: no serialization, no DDS), and over DDS
to whoever subscribes from outside (a recorder, ``ros2 topic echo``, Foxglove);
``--dds-loop`` sends them over DDS between the three nodes too. ``--ros-args --params-file``
files keyed by node name configure each, as for the separate processes. Every way gives the
same numbers.
``--realtime [FACTOR]`` paces the loop to the wall clock (the plant's ``mode: realtime`` at
``realtime_factor`` FACTOR, default 1.0: real time) and counts the deadline misses (its log
at the end, its diagnostics). ``--foxglove [PORT]`` streams the loop to Foxglove while it runs
(``live.stack_view``); ``--foxglove-wait S`` holds the start until a client subscribes (at most
S s).
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from . import controller_node, estimator_node, plant_node
from .controller_node import ControllerNode
from .estimator_node import EstimatorNode
from .params import user_args
from .plant_node import PlantNode
from .spin import spin_nodes


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-stack', add_help=False)
    ap.add_argument('--foxglove', type=int, nargs='?', const=8765, metavar='PORT')
    ap.add_argument('--foxglove-wait', type=float, default=0.0, metavar='S')
    ap.add_argument('--dds-loop', action='store_true')
    ap.add_argument('--realtime', type=float, nargs='?', const=1.0, metavar='FACTOR')
    return ap


def realtime_args(argv: list[str], factor: float) -> list[str]:
    """Return ``argv`` with the plant in ``realtime`` mode at ``factor`` (its ROS arguments)."""
    ros = [] if '--ros-args' in argv else ['--ros-args']
    return [*argv, *ros, '-p', 'plant:mode:=realtime', '-p', f'plant:realtime_factor:={factor}']


def usage() -> str:
    """``imdrive-stack --help``: this, then each node's parameters (keyed by node name)."""
    head = (f'usage: imdrive-stack [--realtime [FACTOR]] [--dds-loop] [--foxglove [PORT] '
            f'[--foxglove-wait S]] '
            f'[--ros-args [--params-file FILE] ...]\n\n{__doc__.strip()}\n')
    parts = [plant_node.usage(), estimator_node.usage(), controller_node.usage()]
    return head + '\n' + '\n\n'.join(p.split('\n\n', 1)[1] for p in parts)


def _live(port: int, wait_s: float):
    """Return the ``before_spin`` that connects the nodes to a Foxglove view, and the view."""
    from ..live.foxglove_view import LiveView
    from ..live.stack_view import StackView
    view = LiveView(port=port)
    print(f'Foxglove live view: {view.url} (Foxglove: Open connection, Foxglove WebSocket)',
          flush=True)

    def connect(nodes) -> None:
        plant, estimator, controller = nodes
        plant.tap = estimator.tap = StackView(view, controller)
        if wait_s > 0 and not view.wait_for_client(wait_s):
            print(f'no Foxglove client within {wait_s:g} s: running anyway', flush=True)
    return connect, view


def main(args: Sequence[str] | None = None) -> None:
    """Entry point of ``imdrive-stack`` (``ros2 run imdrive_sensorless imdrive-stack``)."""
    argv = list(sys.argv if args is None else args)
    mine = user_args(argv)
    if any(a in ('-h', '--help') for a in mine):
        print(usage())
        raise SystemExit(0)
    opts, unknown = _parser().parse_known_args(mine)
    if unknown:
        print(f'imdrive-stack: error: unknown argument(s) {" ".join(unknown)} (--help)',
              file=sys.stderr)
        raise SystemExit(2)
    if opts.realtime is not None:
        argv = realtime_args(argv, opts.realtime)
    before, view = None, None
    if opts.foxglove is not None:
        try:
            before, view = _live(opts.foxglove, opts.foxglove_wait)
        except ValueError as err:
            print(f'imdrive-stack: error: {err}', file=sys.stderr)
            raise SystemExit(2)
    try:
        status = spin_nodes([PlantNode, EstimatorNode, ControllerNode], argv, usage=usage(),
                            before_spin=before, in_process=not opts.dds_loop)
    finally:
        if view is not None:
            view.close()
    raise SystemExit(status)


if __name__ == '__main__':
    main()
