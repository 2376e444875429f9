"""
The transport's limit: a bare rclpy ring with the loop's messages, executor and QoS.

``python bench/ring.py --role all|plant|estimator|controller [--samples N]``: three nodes pass
one message per hop around plant -> estimator -> controller -> plant, as the drive's lockstep
does, with nothing else: ``plant/phase_currents`` (Vector3Stamped), ``estimator/speed``
(JointState, the estimator's two joints), ``controller/voltage_command`` (Vector3Stamped), each
published and taken as serialized CDR through the nodes' own codecs (``nodes.messaging``),
reliable keep-last QoS, the loop's Fast DDS profile and ``rclpy.experimental.EventsExecutor``.
``--role all`` runs the three nodes in one process on one executor (DDS between them, as
``imdrive-stack --dds-loop``); the three roles in three processes are the lockstep's ring.
The plant prints ``ring rtf X``: simulated seconds (``N`` samples at 12 kHz) per wall second
from sample 0 out to the command for sample ``N - 1`` in. ``bench/run.py`` runs both rings
beside the ROS figures and reports each ROS figure also as a ratio to its ring.
"""

from __future__ import annotations

import argparse
import sys
import time

from imdrive_sensorless.core.params import CONTROL_PERIOD_S
from imdrive_sensorless.nodes.messaging import SamplePublisher, subscribe_values
from imdrive_sensorless.nodes.spin import make_executor, use_loop_profile
from imdrive_sensorless.wire import topics as T
from imdrive_sensorless.wire.stamps import sample_of_ns, stamp_ns
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future

NAMESPACE = 'ring'


class RingPlant(Node):
    """Publish sample 0 once everyone matched; sample k+1 when the command for k comes."""

    def __init__(self, n: int) -> None:
        super().__init__('plant', namespace=NAMESPACE)
        self.n, self.t0, self.wall = n, 0.0, None
        self.pub = SamplePublisher(self, T.PHASE_CURRENTS)
        subscribe_values(self, T.VOLTAGE_COMMAND, self._on_command)
        self.timer = self.create_timer(0.05, self._start)
        self.settled = 0

    def _start(self) -> None:
        matched = (self.pub.pub.get_subscription_count() >= 1
                   and self.count_publishers(T.VOLTAGE_COMMAND.name) >= 1
                   and self.count_subscribers(T.ESTIMATED_SPEED.name) >= 1)
        self.settled = self.settled + 1 if matched else 0
        if self.settled >= 10:                       # 0.5 s matched: every pair discovered
            self.timer.cancel()
            self.t0 = time.perf_counter()
            self.pub.send(stamp_ns(0, CONTROL_PERIOD_S), 1.0, -0.5, -0.5)

    def _on_command(self, t_ns: int, x: float, y: float, _z: float) -> None:
        k = sample_of_ns(t_ns, CONTROL_PERIOD_S)
        if k + 1 >= self.n:
            self.wall = time.perf_counter() - self.t0
            return
        self.pub.send(stamp_ns(k + 1, CONTROL_PERIOD_S), x, y, -x - y)


class RingEstimator(Node):
    """Answer each current sample with a speed sample of the same stamp."""

    def __init__(self) -> None:
        super().__init__('estimator', namespace=NAMESPACE)
        self.pub = SamplePublisher(self, T.ESTIMATED_SPEED)
        subscribe_values(self, T.PHASE_CURRENTS, self._on_current)

    def _on_current(self, t_ns: int, i_a: float, i_b: float, _i_c: float) -> None:
        self.pub.send(t_ns, (i_a, 0.0), (i_b, 0.0), (0.0, 0.0))


class RingController(Node):
    """Answer each speed sample with a command of the same stamp."""

    def __init__(self) -> None:
        super().__init__('controller', namespace=NAMESPACE)
        self.pub = SamplePublisher(self, T.VOLTAGE_COMMAND)
        subscribe_values(self, T.ESTIMATED_SPEED, self._on_speed)

    def _on_speed(self, t_ns: int, position, velocity, _effort) -> None:
        self.pub.send(t_ns, position[0], velocity[0], 0.0)


ROLES = {'plant': RingPlant, 'estimator': RingEstimator, 'controller': RingController}


def main(argv: list[str] | None = None) -> int:
    """Run one role (or all three in one process) until the plant's last sample, or SIGINT."""
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--role', choices=['all', *ROLES], default='all')
    ap.add_argument('--samples', type=int, default=12000)
    args = ap.parse_args(argv)
    use_loop_profile()
    rclpy.init(args=[])
    roles = list(ROLES) if args.role == 'all' else [args.role]
    nodes = [RingPlant(args.samples) if r == 'plant' else ROLES[r]() for r in roles]
    ex = make_executor('events')
    for n in nodes:
        ex.add_node(n)
    plant = nodes[0] if isinstance(nodes[0], RingPlant) else None
    never = Future()
    try:
        while rclpy.ok() and (plant is None or plant.wall is None):
            ex.spin_until_future_complete(never, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    if plant is not None and plant.wall is not None:
        print(f'ring rtf {args.samples * CONTROL_PERIOD_S / plant.wall:.4f}', flush=True)
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
