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

``--contract loop`` passes the drive's own topics instead, with nothing computed: the plant
sends ``plant/phase_currents`` and ``plant/applied_voltage`` to estimator and controller, the
estimator answers a sample's two with ``estimator/speed`` and ``estimator/rotor_flux``, the
controller a sample's four with the command: the seven deliveries a lockstep sample makes,
where the ring makes three (the transport's limit of the loop's contract).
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

    def __init__(self, n: int, loop: bool = False) -> None:
        super().__init__('plant', namespace=NAMESPACE)
        self.n, self.t0, self.wall = n, 0.0, None
        self.pub = SamplePublisher(self, T.PHASE_CURRENTS)
        self.pub_u = SamplePublisher(self, T.APPLIED_VOLTAGE) if loop else None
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
            self._send(stamp_ns(0, CONTROL_PERIOD_S), 1.0, -0.5)

    def _send(self, t_ns: int, x: float, y: float) -> None:
        self.pub.send(t_ns, x, y, -x - y)
        if self.pub_u is not None:
            self.pub_u.send(t_ns, x, y, 0.0)

    def _on_command(self, t_ns: int, x: float, y: float, _z: float) -> None:
        k = sample_of_ns(t_ns, CONTROL_PERIOD_S)
        if k + 1 >= self.n:
            self.wall = time.perf_counter() - self.t0
            return
        self._send(stamp_ns(k + 1, CONTROL_PERIOD_S), x, y)


class _Pairs:
    """Count a sample's inputs; true on the last of ``need`` (the loop's pairing, no more)."""

    def __init__(self, need: int) -> None:
        self.need, self.got = need, {}

    def complete(self, t_ns: int) -> bool:
        n = self.got.get(t_ns, 0) + 1
        if n < self.need:
            self.got[t_ns] = n
            return False
        self.got.pop(t_ns, None)
        return True


class RingEstimator(Node):
    """Answer each current sample with a speed sample of the same stamp."""

    def __init__(self, loop: bool = False) -> None:
        super().__init__('estimator', namespace=NAMESPACE)
        self.pub = SamplePublisher(self, T.ESTIMATED_SPEED)
        subscribe_values(self, T.PHASE_CURRENTS, self._on_current)
        self.pairs = self.pub_psi = None
        if loop:
            self.pairs = _Pairs(2)
            self.pub_psi = SamplePublisher(self, T.ESTIMATED_FLUX)
            subscribe_values(self, T.APPLIED_VOLTAGE, self._on_current)

    def _on_current(self, t_ns: int, i_a: float, i_b: float, _i_c: float) -> None:
        if self.pairs is None:
            self.pub.send(t_ns, (i_a, 0.0), (i_b, 0.0), (0.0, 0.0))
        elif self.pairs.complete(t_ns):
            self.pub.send(t_ns, (i_a, 0.0), (i_b, 0.0), (0.0, 0.0))
            self.pub_psi.send(t_ns, i_a, i_b, 1.0)


class RingController(Node):
    """Answer each speed sample with a command of the same stamp."""

    def __init__(self, loop: bool = False) -> None:
        super().__init__('controller', namespace=NAMESPACE)
        self.pub = SamplePublisher(self, T.VOLTAGE_COMMAND)
        subscribe_values(self, T.ESTIMATED_SPEED, self._on_speed)
        self.pairs = None
        if loop:
            self.pairs = _Pairs(4)
            for topic in (T.PHASE_CURRENTS, T.APPLIED_VOLTAGE, T.ESTIMATED_FLUX):
                subscribe_values(self, topic, self._on_vector)

    def _on_vector(self, t_ns: int, x: float, y: float, _z: float) -> None:
        if self.pairs.complete(t_ns):
            self.pub.send(t_ns, x, y, 0.0)

    def _on_speed(self, t_ns: int, position, velocity, _effort) -> None:
        if self.pairs is None or self.pairs.complete(t_ns):
            self.pub.send(t_ns, position[0], velocity[0], 0.0)


ROLES = {'plant': RingPlant, 'estimator': RingEstimator, 'controller': RingController}


def main(argv: list[str] | None = None) -> int:
    """Run one role (or all three in one process) until the plant's last sample, or SIGINT."""
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--role', choices=['all', *ROLES], default='all')
    ap.add_argument('--samples', type=int, default=12000)
    ap.add_argument('--contract', choices=['ring', 'loop'], default='ring',
                    help="one message per hop, or the drive's seven deliveries a sample")
    args = ap.parse_args(argv)
    use_loop_profile()
    rclpy.init(args=[])
    roles = list(ROLES) if args.role == 'all' else [args.role]
    loop = args.contract == 'loop'
    nodes = [RingPlant(args.samples, loop) if r == 'plant' else ROLES[r](loop) for r in roles]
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
