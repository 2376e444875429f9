"""
Shared pieces of the three nodes: stamps, QoS, messages, parameters, spinning.

Sample time: the header stamp of every sample-carrying message is the simulation time
``k T_s`` of its sample; ``sample_of`` recovers ``k`` (rounding to the nearest sample).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
import re
import signal
import sys
from typing import Any, Callable, Iterable, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
import yaml

from ..bag import cdr

__all__ = ['LOOP_QOS', 'RECORD_QOS', 'REFERENCE_QOS', 'stamp_of', 'stamp_ns', 'sample_of',
           'sample_of_ns',
           'vector3', 'joint', 'V3_ABC', 'V3_AB', 'subscribe_values', 'SamplePublisher',
           'refresh_readers', 'ParamSpec',
           'declare_params', 'ParamValidator', 'spin_nodes', 'diagnostic', 'guarded',
           'log_events', 'DRIVE_RESET_QOS', 'subscribe_drive_reset', 'wall_timer',
           'node_usage', 'check_overrides', 'check_params_files']

# Every sample-carrying topic: reliable, volatile, keep-last with a deep history (12000 samples,
# 1 s at 12 kHz), so a reader that falls behind (a recorder, a plot) is served from the
# writer's history instead of losing samples; lockstep has one sample in flight anyway.
LOOP_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=12000, durability=DurabilityPolicy.VOLATILE)
RECORD_QOS = LOOP_QOS
# Inputs that are not the loop's (a speed reference): best effort, the newest only, so a burst
# of them is dropped by the reader instead of competing with the loop's samples (no repairs)
REFERENCE_QOS = QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT,
                           history=HistoryPolicy.KEEP_LAST, depth=1,
                           durability=DurabilityPolicy.VOLATILE)


def stamp_ns(k: int, T_s: float) -> int:
    """Return the simulation time of sample ``k`` in integer nanoseconds (``k T_s``)."""
    return int(round(k * T_s * 1e9))


def stamp_of(k: int, T_s: float) -> Time:
    """Header stamp of sample ``k`` (simulation time ``k T_s``, integer nanoseconds)."""
    ns = stamp_ns(k, T_s)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def sample_of_ns(t_ns: int, T_s: float) -> int:
    """Sample index of a stamp in integer nanoseconds."""
    return int(round(t_ns / (T_s * 1e9)))


def sample_of(stamp: Time, T_s: float) -> int:
    """Sample index of a header stamp."""
    return sample_of_ns(stamp.sec * 1_000_000_000 + stamp.nanosec, T_s)


def vector3(stamp: Time, frame: str, x: float, y: float, z: float) -> Vector3Stamped:
    """Build a stamped 3-vector."""
    msg = Vector3Stamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame
    msg.vector.x, msg.vector.y, msg.vector.z = float(x), float(y), float(z)
    return msg


def joint(stamp: Time, names: Sequence[str], position: Sequence[float],
          velocity: Sequence[float], effort: Sequence[float]) -> JointState:
    """Build a JointState with every array filled (no empty trailing array: rosbags)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def diagnostic(stamp: Time, name: str, hardware_id: str, level: bytes, message: str,
               values: dict[str, Any]) -> DiagnosticArray:
    """Build a one-status DiagnosticArray."""
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    st = DiagnosticStatus(level=level, name=name, message=message,
                          hardware_id=hardware_id)
    st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    arr.status = [st]
    return arr


# -- the loop path: serialized messages ------------------------------------------------------
# The loop topics are published and taken as serialized CDR (``bag.cdr``'s one-message codecs):
# rclpy's conversion between Python message objects and C structs costs about twice the DDS
# hop itself for these small messages (docs/benchmarks.md). Every reader still sees standard
# messages of the declared type; a message the fast decoder does not take (another CDR
# encapsulation) is deserialized by rclpy instead.
V3_ABC = cdr.Vector3StampedCodec('stator_abc')
V3_AB = cdr.Vector3StampedCodec('stator_ab')


def _ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


_DECODERS: dict[type, tuple[Callable, Callable]] = {
    Vector3Stamped: (cdr.vector3_stamped_values,
                     lambda m: (_ns(m.header), m.vector.x, m.vector.y, m.vector.z)),
    JointState: (cdr.joint_state_values,
                 lambda m: (_ns(m.header), tuple(m.position), tuple(m.velocity),
                            tuple(m.effort))),
}


def subscribe_values(node: Node, msg_type: type, topic: str, callback: Callable,
                     qos: QoSProfile):
    """
    Subscribe to serialized messages; call ``callback(t_ns, *values)`` for each.

    ``Vector3Stamped`` gives ``(t_ns, x, y, z)``, ``JointState`` gives ``(t_ns, position,
    velocity, effort)`` (tuples). A message that decodes neither way is logged and dropped.
    """
    fast, slow = _DECODERS[msg_type]

    def on_bytes(data: bytes) -> None:
        try:
            values = fast(data)
        except cdr.CdrError:
            try:
                values = slow(deserialize_message(data, msg_type))
            except Exception as err:  # noqa: B902 - a foreign message must not stop the node
                node.get_logger().error(f'{topic}: undecodable message dropped: {err}')
                return
        callback(*values)

    return node.create_subscription(msg_type, topic, guarded(node, on_bytes), qos, raw=True)


class SamplePublisher:
    """
    A publisher of serialized samples that knows whether anybody reads its topic.

    ``read`` is refreshed by :func:`refresh_readers` (every 10 ms on a node timer, and at the
    start of a run); a node skips encoding and publishing a sample nobody would receive
    (``if p.read: p.publish(...)``). A reader that matches later gets samples within 10 ms;
    with volatile QoS it never gets the ones published before it matched anyway.
    """

    __slots__ = ('pub', 'read')

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile) -> None:
        self.pub = node.create_publisher(msg_type, topic, qos)
        self.read = True

    def publish(self, data: bytes) -> None:
        """Publish one serialized message."""
        self.pub.publish(data)

    def refresh(self) -> None:
        """Update ``read`` from the matched subscription count."""
        self.read = self.pub.get_subscription_count() > 0


def refresh_readers(node: Node, pubs: Sequence[SamplePublisher],
                    period_s: float = 0.01) -> Callable[[], None]:
    """Refresh ``pubs``' ``read`` flags now and every ``period_s``; return the refresh."""
    def refresh() -> None:
        for p in pubs:
            p.refresh()
    refresh()
    wall_timer(node, period_s, refresh)
    return refresh


@dataclass(frozen=True)
class ParamSpec:
    """
    One ROS parameter: name, default, description with units, bounds, read-only flag.

    Bounds become a ``FloatingPointRange`` / ``IntegerRange`` (shown by ``ros2 param
    describe``); ``read_only`` marks structural settings.
    """

    name: str
    default: Any
    description: str
    lo: float | None = None
    hi: float | None = None
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        """Return the ``ParameterDescriptor`` to declare with."""
        d = ParameterDescriptor(name=self.name, description=self.description,
                                read_only=self.read_only)
        if self.lo is not None and self.hi is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                d.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi),
                                                step=1)]
            elif isinstance(self.default, float):
                d.floating_point_range = [FloatingPointRange(from_value=float(self.lo),
                                                             to_value=float(self.hi))]
        return d


def declare_params(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare every spec; return ``{name: value}`` (a bad value in a params file raises)."""
    values = {}
    for spec in specs:
        param = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        values[spec.name] = param.value
    return values


class ParamValidator:
    """
    The on-set stage: validate owned parameters through the core's own config.

    ``build(values)`` must return the new core configuration or raise ``ValueError``; names the
    node does not own are accepted untouched. On success the configuration is staged for
    ``take()``, which the node calls between samples (never mid-step).
    """

    def __init__(self, node: Node, specs: Sequence[ParamSpec], values: dict[str, Any],
                 build: Callable[[dict[str, Any]], Any]) -> None:
        self._owned = {s.name: s for s in specs}
        self.values = dict(values)
        self._build = build
        self._staged: Any = None
        node.add_on_set_parameters_callback(self._validate)

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in self._owned}
        if not changes:
            return SetParametersResult(successful=True)
        for name, value in changes.items():
            spec = self._owned[name]
            if isinstance(value, float) and not math.isfinite(value):
                return SetParametersResult(successful=False,
                                           reason=f'{name} must be finite, got {value!r}')
            if spec.read_only:
                return SetParametersResult(successful=False, reason=f'{name} is read-only')
        merged = {**self.values, **changes}
        try:
            staged = self._build(merged)
        except (ValueError, TypeError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self.values = merged
        self._staged = staged
        return SetParametersResult(successful=True)

    def take(self) -> Any:
        """Return the staged configuration once (``None`` when nothing changed)."""
        staged, self._staged = self._staged, None
        return staged


def guarded(node: Node, fn: Callable) -> Callable:
    """
    Wrap a callback so that a stop never ends in a traceback.

    A publish racing the shutdown (context gone) is ignored; a SIGINT that lands inside the
    callback (Python raises ``KeyboardInterrupt`` there, and the executor's C++ loop would print
    it as ``[FATAL] Exception in 'subscriptions' callback``) ends the callback quietly: rclpy's
    signal handler has already shut the context down, so the spin ends.
    """
    def call(*args):
        try:
            return fn(*args)
        except (KeyboardInterrupt, ExternalShutdownException):
            return None
        except Exception as err:  # noqa: B902 - re-raised unless the context is shutting down
            if node.context.ok() and 'context is invalid' not in str(err):
                raise
    return call


def log_events(node: Node, log) -> None:
    """Log the pending state changes of a :class:`~imdrive_sensorless.core.loop.EventLog`."""
    # one call site per severity: rclpy refuses a call site whose severity changes; nothing
    # is logged once the context is shut down (the rosout publisher is gone, and rclpy turns
    # that into an exception the executor reports as fatal)
    events = log.drain()
    if not node.context.ok():
        return
    logger = node.get_logger()
    for event in events:
        if event.level == 'error':
            logger.error(event.text)
        elif event.level == 'warn':
            logger.warning(event.text)
        else:
            logger.info(event.text)


# plant/drive_reset: the sample a fault reset restarts the drive at, as a std_msgs/Header whose
# stamp is that sample's time; transient-local so a node that (re)joins later still hears it
DRIVE_RESET_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                             history=HistoryPolicy.KEEP_LAST, depth=1,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)


def subscribe_drive_reset(node: Node, T_s: float, request: Callable[[int], None]):
    """Subscribe to ``plant/drive_reset``; call ``request(k)`` with the announced sample."""
    seen: list[int] = []

    def on_reset(msg: Header) -> None:
        k = sample_of(msg.stamp, T_s)
        if msg.frame_id == 'reset_fault' and (not seen or seen[-1] != k):
            seen[:] = [k]
            node.get_logger().warn(f'plant announced a drive reset at sample {k}')
            request(k)

    return node.create_subscription(Header, 'plant/drive_reset', guarded(node, on_reset),
                                    DRIVE_RESET_QOS)


def make_executor(kind: str = 'events'):
    """Return an executor: 'events' (rclpy.experimental.EventsExecutor) or 'single'."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def wall_timer(node: Node, period_s: float, callback: Callable):
    """
    Create a timer on the steady (wall) clock, whatever ``use_sim_time`` says.

    The nodes' watchdogs, reader refreshes and diagnostics are about the processes, not the
    simulation: on sim time they would wait for ``/clock`` (the plant publishes it, so its
    own timers would never start) and report once per simulated second.
    """
    return node.create_timer(period_s, guarded(node, callback),
                             clock=Clock(clock_type=ClockType.STEADY_TIME))


def _argv(args: Sequence[str] | None) -> list[str]:
    return list(sys.argv if args is None else args)


def _user_args(argv: list[str]) -> list[str]:
    """Return the arguments before ``--ros-args`` (the program's own)."""
    return argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]


def _params_files(argv: list[str]) -> list[str]:
    out = []
    for i, a in enumerate(argv[:-1]):
        if a == '--params-file':
            out.append(argv[i + 1])
    return out


def _section_matches(key: str, name: str, namespace: str) -> bool:
    fqn = (namespace.rstrip('/') + '/' + name) if namespace != '/' else '/' + name
    if key in (name, fqn, '/**', '/' + name):
        return True
    pattern = re.escape(key if key.startswith('/') else '/' + key)
    pattern = pattern.replace(r'/\*\*', '(/[^/]+)*').replace(r'\*', '[^/]+')
    return re.fullmatch(pattern, fqn) is not None


def check_params_files(argv: list[str], nodes: Sequence[Node]) -> None:
    """
    Refuse a params file that configures none of ``nodes`` (keyed for another node).

    rcl applies the sections whose key matches a node (``plant``, ``/plant``, ``/**``,
    ``/**/plant``, ...) and ignores the rest silently; a file with no section for this process
    is a mistake worth one line.
    """
    for path in _params_files(argv):
        try:
            with open(path, encoding='utf-8') as f:
                data = yaml.safe_load(f)
        except (OSError, yaml.YAMLError) as err:
            raise ValueError(f'params file {path}: cannot read it: {err}') from None
        if not isinstance(data, dict):
            raise ValueError(f'params file {path}: expected a mapping of node names')
        keys = [str(k) for k in data]
        if not any(_section_matches(k, n.get_name(), n.get_namespace())
                   for k in keys for n in nodes):
            names = ', '.join(n.get_fully_qualified_name() for n in nodes)
            raise ValueError(f'params file {path}: no section for {names} (its sections: '
                             f'{", ".join(keys) or "none"}; key them by node name, e.g. '
                             f'/**/{nodes[0].get_name()}:)')


def check_overrides(node: Node) -> None:
    """Refuse parameter overrides (params files, ``-p``) this node does not declare."""
    unknown = sorted(set(node._parameter_overrides) - set(node._parameters))
    if unknown:
        raise ValueError(f'node {node.get_fully_qualified_name()}: unknown parameter(s) '
                         f'{", ".join(unknown)} (ros2 param list shows the known ones)')


def node_usage(executable: str, doc: str, specs: Iterable[ParamSpec]) -> str:
    """``--help`` text of a node executable: what it is, how to run it, its parameters."""
    lines = [f'usage: {executable} [--ros-args [-p NAME:=VALUE] [--params-file FILE] '
             f'[-r __ns:=/NS] ...]', '', doc.strip().split('\n\n')[0], '',
             'parameters (ros2 param describe shows ranges; read-only ones are set at start):']
    for sp in specs:
        ro = ' (read-only)' if sp.read_only else ''
        rng = f' [{sp.lo:g}, {sp.hi:g}]' if sp.lo is not None and sp.hi is not None \
            and not isinstance(sp.default, (bool, str)) else ''
        lines.append(f'  {sp.name} = {sp.default!r}{rng}{ro}: {sp.description}')
    return '\n'.join(lines)


FASTDDS_PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def use_loop_profile(environ: dict | None = None) -> str | None:
    """
    Point Fast DDS at the shipped ``config/fastdds_loop.xml`` unless a profile file is set.

    Its writers send a heartbeat every 50 ms instead of Fast DDS's 3 s: a reliable sample
    lost in the transport (a queue overflowed under a burst of messages) is otherwise
    repaired only at the next heartbeat, after the plant's 1 s command timeout. Called
    before ``rclpy.init`` (the profiles load with the first participant); with another RMW or
    a user's own profile file nothing changes. Return the file set, or ``None``.
    """
    env = os.environ if environ is None else environ
    if any(env.get(v) for v in FASTDDS_PROFILE_VARS):
        return None
    if env.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') not in (
            'rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp', ''):
        return None
    from ..config import package_config_dir
    path = package_config_dir() / 'fastdds_loop.xml'
    if not path.is_file():
        return None
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)
    return str(path)


def spin_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
               executor: str = 'events', usage: str | None = None) -> int:
    """
    Initialise rclpy, build the nodes, spin them on one executor until shutdown.

    A node may set ``node.done = True`` to end the spin (e.g. the plant at the end of its
    scenario). ``-h``/``--help`` before ``--ros-args`` prints ``usage`` and returns 0. A bad
    parameter, an unknown one, a params file for another node or an unparsable one is one
    line and exit status 2; SIGINT/SIGTERM end cleanly with 0.
    """
    argv = _argv(args)
    if usage is not None and any(a in ('-h', '--help') for a in _user_args(argv)):
        print(usage)
        return 0
    # A Python-level SIGINT handler that does not raise, installed before rclpy's: rclpy's
    # handler chains to it after shutting the context down (the spin ends), and no
    # KeyboardInterrupt lands inside a callback, where the executor's C++ loop reports it
    # as "[FATAL] Exception in 'subscriptions' callback"
    previous = signal.signal(signal.SIGINT, lambda *_: None)
    profile = use_loop_profile()
    try:
        rclpy.init(args=argv)
    except RCLError as err:
        signal.signal(signal.SIGINT, previous)
        first = str(err).strip().splitlines()[0] if str(err).strip() else repr(err)
        print(f'[imdrive_sensorless] error: cannot start: {first}', flush=True)
        return 2
    nodes: list[Node] = []
    status = 0
    try:
        for f in factories:
            nodes.append(f())
            check_overrides(nodes[-1])
        if profile is not None and nodes:
            nodes[0].get_logger().info(f'Fast DDS writers: 50 ms heartbeats ({profile})')
        check_params_files(argv, nodes)
        ex = make_executor(executor)
        for n in nodes:
            ex.add_node(n)
        # EventsExecutor.spin() did not deliver in an early trial here; spinning on a future
        # that never completes, 0.1 s at a time, stays in the executor's own C++ loop between
        # the checks for the end. One spin_once per event instead cost ~30 us per sample in
        # the composed stack (measured: RTF 0.47 with spin_once, 0.61 with this)
        glitches = 0
        never = Future()
        while rclpy.ok() and not any(getattr(n, 'done', False) for n in nodes):
            try:
                ex.spin_until_future_complete(never, timeout_sec=0.1)
            except RuntimeError as err:
                # rclpy 7.1.6's EventsExecutor once raised "Unable to convert call argument
                # '0' to Python object" here while a peer process was killed and restarted;
                # one lost executor event must not take the node down: log, count, go on
                if 'Unable to convert' not in str(err) or glitches >= 100:
                    raise
                glitches += 1
                nodes[0].get_logger().warn(f'executor event dropped ({glitches}): {err}')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as err:
        print(f'[imdrive_sensorless] error: {err}', flush=True)
        status = 2
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGINT, previous)
    return status
