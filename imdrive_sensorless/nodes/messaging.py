"""
The nodes' side of the message contract: QoS profiles, stamps, codecs, publishers, readers.

Topic names, types, frames and QoS are ``wire.topics``'s; stamps are ``wire.stamps``'s. The
loop topics are published and taken as serialized CDR (``wire.codec``), and a message the
fast decoder does not take (another CDR encapsulation) is deserialized by rclpy instead.
Callbacks are ``guarded``: a stop never ends in a traceback.
"""

from __future__ import annotations

import threading
from typing import Any, Callable, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
import rclpy
from rclpy._rclpy_pybind11 import InvalidHandle
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header

from . import local_bus
from ..wire import blocks, codec, topics as T
from ..wire.stamps import join_ns, sample_of_ns, split_ns, stamp_ns
from ..wire.topics import JOINT_STATE, QosSpec, Topic, VECTOR3_STAMPED

__all__ = ['qos_profile', 'LOOP_QOS', 'DRIVE_RESET_QOS', 'BLOCK_SAMPLES', 'stamp_of',
           'sample_of', 'codec_of', 'vector3', 'joint', 'diagnostic',
           'subscribe_values', 'SamplePublisher', 'flush_blocks', 'refresh_readers', 'guarded',
           'log_events',
           'subscribe_drive_reset', 'wall_timer', 'NewestValue']


def qos_profile(spec: QosSpec) -> QoSProfile:
    """Return the rclpy profile of a topic's QoS (``wire.topics``)."""
    return QoSProfile(
        reliability=(ReliabilityPolicy.BEST_EFFORT if spec.reliability == 'best_effort'
                     else ReliabilityPolicy.RELIABLE),
        history=(HistoryPolicy.KEEP_ALL if spec.history == 'keep_all'
                 else HistoryPolicy.KEEP_LAST), depth=spec.depth,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == 'transient_local'
                    else DurabilityPolicy.VOLATILE))


# every sample-carrying topic (reliable, volatile, keep-last 12000: ``wire.topics``)
LOOP_QOS = qos_profile(T.PHASE_CURRENTS.qos)
# plant/drive_reset: the sample a fault reset restarts the drive at, as a std_msgs/Header whose
# stamp is that sample's time; transient-local so a node that (re)joins later still hears it
DRIVE_RESET_QOS = qos_profile(T.DRIVE_RESET.qos)
# samples per block of a sample topic (``wire.blocks``): 10 ms at 12 kHz; a refresh (every
# 10 ms of wall time) sends a shorter one
BLOCK_SAMPLES = 120


def stamp_of(k: int, T_s: float) -> Time:
    """Header stamp of sample ``k`` (simulation time ``k T_s``, integer nanoseconds)."""
    sec, ns = split_ns(stamp_ns(k, T_s))
    return Time(sec=sec, nanosec=ns)


def sample_of(stamp: Time, T_s: float) -> int:
    """Sample index of a header stamp."""
    return sample_of_ns(join_ns(stamp.sec, stamp.nanosec), T_s)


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


def diagnostic(node, stamp: Time, level: bytes, message: str,
               values: dict[str, Any]) -> DiagnosticArray:
    """
    Build a one-status DiagnosticArray of ``node``.

    The status is named after the node with its namespace (``plant``, ``drive1/plant``: the
    drives of one graph share ``/diagnostics``).
    """
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    st = DiagnosticStatus(level=level, name=node.get_fully_qualified_name().lstrip('/'),
                          message=message, hardware_id=f'imdrive_sensorless/{node.get_name()}')
    st.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    arr.status = [st]
    return arr


# -- the loop path: serialized messages ------------------------------------------------------
# The loop topics are published and taken as serialized CDR (``wire.codec``):
# rclpy's conversion between Python message objects and C structs costs about twice the DDS
# hop itself for these small messages (docs/benchmarks.md). Every reader still sees standard
# messages of the declared type; a message the fast decoder does not take (another CDR
# encapsulation) is deserialized by rclpy instead.
def codec_of(topic: Topic):
    """Return the one-message encoder of a loop topic (its frame id, its joint names)."""
    if topic.msgtype == JOINT_STATE:
        return codec.JointStateCodec(topic.frame_id, topic.joints)
    return codec.Vector3StampedCodec(topic.frame_id)


_MSG_TYPES = {VECTOR3_STAMPED: Vector3Stamped, JOINT_STATE: JointState}


def _ns(header) -> int:
    return join_ns(header.stamp.sec, header.stamp.nanosec)


_DECODERS: dict[type, tuple[Callable, Callable]] = {
    Vector3Stamped: (codec.vector3_stamped_values,
                     lambda m: (_ns(m.header), m.vector.x, m.vector.y, m.vector.z)),
    JointState: (codec.joint_state_values,
                 lambda m: (_ns(m.header), tuple(m.position), tuple(m.velocity),
                            tuple(m.effort))),
}


def subscribe_values(node: Node, topic: Topic, callback: Callable):
    """
    Subscribe to a loop topic (its ``wire.topics`` row) serialized; ``callback(t_ns, *values)``.

    A Vector3Stamped gives ``(t_ns, x, y, z)``, a JointState ``(t_ns, position, velocity,
    effort)`` (tuples). A message that decodes neither way is logged and dropped. In a process
    that delivers its loop topics in-process (``local_bus``) the callback is the bus's and
    there is no DDS subscription (``None`` is returned).
    """
    bus = local_bus.bus_of(node.context)
    if bus is not None:
        bus.subscribe(node, node.resolve_topic_name(topic.name), guarded(node, callback))
        return None
    msg_type = _MSG_TYPES[topic.msgtype]
    fast, slow = _DECODERS[msg_type]

    def on_bytes(data: bytes) -> None:
        try:
            values = fast(data)
        except codec.CdrError:
            try:
                values = slow(deserialize_message(data, msg_type))
            except Exception as err:  # noqa: B902 - a foreign message must not stop the node
                node.get_logger().error(f'{topic.name}: undecodable message dropped: {err}')
                return
        callback(*values)

    return node.create_subscription(msg_type, topic.name, guarded(node, on_bytes),
                                    qos_profile(topic.qos), raw=True)


class SamplePublisher:
    """
    The publisher of one sample topic (``wire.topics`` row: name, type, QoS, frame or joints).

    ``send(t_ns, *values)`` hands the sample to the subscribers of this process (``local``:
    the in-process bus's, ``local_bus``); when a subscriber outside the process matched
    (``dds``) it encodes it with the topic's codec and publishes it over DDS; and when a
    subscriber of the topic's block topic matched (``blocked``: ``wire.blocks``, a recorder
    or a monitor) it adds the sample to the pending block, which goes out every
    ``BLOCK_SAMPLES`` samples and at every refresh. ``read`` (anybody reads it), ``dds`` and
    ``blocked`` are refreshed by :func:`refresh_readers` (every 10 ms on a node timer, and at
    the start of a run); a node skips computing a sample nobody would receive (``if p.read:
    p.send(...)``). A reader that matches later gets samples within 10 ms; with volatile QoS
    it never gets the ones published before it matched anyway. ``always``: over DDS even
    before a reader matched (the controller's command, which a plant may match at any time),
    unless delivered in-process.
    """

    __slots__ = ('topic', 'pub', 'read', 'dds', 'encode', 'local', 'bus', 'always', 'block',
                 'blocked', 'rows')

    def __init__(self, node: Node, topic: Topic, always: bool = False) -> None:
        self.topic = topic
        self.pub = node.create_publisher(_MSG_TYPES[topic.msgtype], topic.name,
                                         qos_profile(topic.qos))
        self.block = node.create_publisher(Float64MultiArray, blocks.block_topic(topic).name,
                                           qos_profile(blocks.BLOCK_QOS))
        self.encode = codec_of(topic).encode
        self.read = self.dds = True
        self.always = always
        self.blocked = False
        self.rows: list = []
        self.bus = local_bus.bus_of(node.context)
        self.local: list = []
        if self.bus is not None:
            self.local = self.bus.callbacks_of(self.pub.topic_name)

    def send(self, t_ns: int, *values) -> None:
        """Deliver one sample stamped ``t_ns`` in-process, over DDS, into its block."""
        if self.local:
            self.bus.post(self.local, (t_ns, *values))
        if self.dds:
            self.pub.publish(self.encode(t_ns, *values))
        if self.blocked:
            self.rows.append(blocks.flatten(self.topic, t_ns, values))
            if len(self.rows) >= BLOCK_SAMPLES:
                self.flush()

    def flush(self) -> None:
        """Publish the pending block (if any sample is pending)."""
        if self.rows:
            rows, self.rows = self.rows, []
            self.block.publish(blocks.encode_block(self.topic, rows))

    def readers(self) -> int:
        """Return the subscribers it reaches: this process's, the DDS ones, its blocks'."""
        return (len(self.local) + self.pub.get_subscription_count()
                + self.block.get_subscription_count())

    def refresh(self) -> None:
        """Send the pending block; update ``dds``, ``blocked`` and ``read``."""
        self.flush()
        self.dds = self.pub.get_subscription_count() > 0 or (self.always and not self.local)
        self.blocked = self.block.get_subscription_count() > 0
        self.read = self.dds or self.blocked or bool(self.local)


def flush_blocks(holder: Any) -> None:
    """Send the pending blocks of every :class:`SamplePublisher` attribute of ``holder``."""
    for value in vars(holder).values():
        if isinstance(value, SamplePublisher):
            try:
                value.flush()
            except Exception:  # noqa: B902 - ending: the context may be gone already
                value.rows = []


def refresh_readers(node: Node, pubs: Sequence[SamplePublisher],
                    period_s: float = 0.01) -> Callable[[], None]:
    """Refresh ``pubs``' ``read`` flags now and every ``period_s``; return the refresh."""
    def refresh() -> None:
        for p in pubs:
            p.refresh()
    refresh()
    wall_timer(node, period_s, refresh)
    return refresh


def guarded(node: Node, fn: Callable) -> Callable:
    """
    Wrap a callback so that a stop never ends in a traceback.

    A publish racing the shutdown (context gone) is ignored; a SIGINT that lands inside the
    callback (Python raises ``KeyboardInterrupt`` there, and the executor's C++ loop would print
    it as ``[FATAL] Exception in 'subscriptions' callback``) ends the callback quietly: rclpy's
    signal handler has already shut the context down, so the spin ends. A callback that meets
    an entity its node destroyed (``InvalidHandle``: a lifecycle ``cleanup`` destroys the
    publishers while a timer event of theirs is already queued; it ended the estimator in the
    ``ChangeState`` sweep of a loaded run) ends quietly too.
    """
    def call(*args):
        try:
            return fn(*args)
        except (KeyboardInterrupt, ExternalShutdownException, InvalidHandle):
            return None
        except Exception as err:  # noqa: B902 - re-raised unless the context is shutting down
            if node.context.ok() and 'context is invalid' not in str(err):
                raise
    return call


def log_events(node: Node, log) -> None:
    """Log the pending state changes of a :class:`~imdrive_sensorless.core.protocol.EventLog`."""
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


def subscribe_drive_reset(node: Node, T_s: float, request: Callable[[int], None]):
    """Subscribe to ``plant/drive_reset``; call ``request(k)`` with the announced sample."""
    seen: list[int] = []

    def on_reset(msg: Header) -> None:
        k = sample_of(msg.stamp, T_s)
        if msg.frame_id == T.DRIVE_RESET.frame_id and (not seen or seen[-1] != k):
            seen[:] = [k]
            node.get_logger().warn(f'plant announced a drive reset at sample {k}')
            request(k)

    return node.create_subscription(Header, T.DRIVE_RESET.name, guarded(node, on_reset),
                                    DRIVE_RESET_QOS)


def wall_timer(node: Node, period_s: float, callback: Callable):
    """
    Create a timer on the steady (wall) clock, whatever ``use_sim_time`` says.

    The nodes' watchdogs, reader refreshes and diagnostics are about the processes, not the
    simulation: on sim time they would wait for ``/clock`` (the plant publishes it, so its
    own timers would never start) and report once per simulated second.
    """
    return node.create_timer(period_s, guarded(node, callback),
                             clock=Clock(clock_type=ClockType.STEADY_TIME))


class NewestValue:
    """
    The newest message of a topic that is not the loop's, read in a DDS participant of its own.

    A node of its own (``OWNER_NAME_TOPIC``, ``TOPIC`` the topic's last name, in the owner's
    namespace and domain, no global arguments, no parameter services) in an rclpy context of
    its own, spun in a thread: a burst on this topic overflows only its own participant's
    transport queue, never the one the loop's reliable samples share (a sample lost there
    waits for the writer's next heartbeat). ``topic`` (a ``wire.topics`` row: name and QoS) is
    resolved by the owner (its remaps apply); ``take()`` returns the newest converted value
    once, or ``None``.
    """

    def __init__(self, owner: Node, topic: Topic, msg_type: type,
                 convert: Callable[[Any], Any]) -> None:
        self._owner = owner
        self._value: Any = None
        self._convert = convert
        self.context = Context()
        rclpy.init(context=self.context, args=[], domain_id=owner.context.get_domain_id())
        suffix = topic.name.rsplit('/', 1)[-1]
        self.node = Node(f'{owner.get_name()}_{suffix}', namespace=owner.get_namespace(),
                         context=self.context, use_global_arguments=False,
                         start_parameter_services=False)
        self.node.create_subscription(msg_type, owner.resolve_topic_name(topic.name),
                                      guarded(owner, self._on_message), qos_profile(topic.qos))
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True, name=suffix)
        self._thread.start()

    def _on_message(self, msg) -> None:
        self._value = self._convert(msg)            # one assignment: safe across threads

    def take(self) -> Any:
        """Return the newest value once (``None`` when nothing new arrived)."""
        value, self._value = self._value, None
        return value

    def _spin(self) -> None:
        try:
            while self._owner.context.ok() and self.context.ok():
                self._executor.spin_once(timeout_sec=0.1)
        except (ExternalShutdownException, KeyboardInterrupt):
            pass
        except Exception:  # noqa: B902 - shutting down: the context went away mid-spin
            if self._owner.context.ok() and self.context.ok():
                raise

    def close(self) -> None:
        """Stop the thread, destroy the node, shut its context down."""
        self._executor.shutdown(timeout_sec=1.0)
        self._thread.join(timeout=2.0)
        self.node.destroy_node()
        self.context.try_shutdown()
