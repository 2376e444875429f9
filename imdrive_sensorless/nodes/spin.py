"""Running node executables: rclpy with the loop's Fast DDS profile, one executor, a clean end."""

from __future__ import annotations

import os
import signal
import sys
from typing import Callable, Sequence

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from rclpy.utilities import get_default_context

from . import local_bus
from .params import check_overrides, check_params_files, params_files, user_args
from ..config import read_config_text

__all__ = ['make_executor', 'use_loop_profile', 'spin_nodes', 'FASTDDS_PROFILE_VARS']


def make_executor(kind: str = 'events'):
    """Return an executor: 'events' (rclpy.experimental.EventsExecutor) or 'single'."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def _argv(args: Sequence[str] | None) -> list[str]:
    return list(sys.argv if args is None else args)


FASTDDS_PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def use_loop_profile(environ: dict | None = None) -> str | None:
    """
    Point Fast DDS at the shipped ``config/fastdds_loop.xml`` unless a profile file is set.

    Its writers send heartbeats far more often than Fast DDS's default 3 s (the file's
    ``heartbeatPeriod``, ``heartbeat_ms``): a reliable sample lost in the transport (a queue
    overflowed under a burst of messages) is otherwise repaired only at the next heartbeat,
    after the plant's 1 s command timeout. Called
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


def heartbeat_ms(path: str) -> float:
    """Return the writers' heartbeat period a Fast DDS profile file sets (ms)."""
    import xml.etree.ElementTree as ET
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    hb = ET.parse(path).getroot().find('p:data_writer/p:times/p:heartbeatPeriod', ns)
    return 1e3 * int(hb.find('p:sec', ns).text) + 1e-6 * int(hb.find('p:nanosec', ns).text)


def _init(argv: list[str]) -> tuple[bool, str | None]:
    """``rclpy.init`` with the loop's profile; ``(False, _)`` after printing why it failed."""
    profile = use_loop_profile()
    try:
        rclpy.init(args=argv)
    except RCLError as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else repr(err)
        print(f'[imdrive_sensorless] error: cannot start: {first}', flush=True)
        return False, None
    return True, profile


def _build(factories: Sequence[Callable[[], Node]], argv: list[str], profile: str | None,
           nodes: list[Node]) -> None:
    """
    Build the nodes into ``nodes``, refusing unknown overrides and foreign params files.

    A managed node then configures and activates itself (its ``autostart``).
    """
    for f in factories:
        nodes.append(f())
        check_overrides(nodes[-1])
    if profile is not None and nodes:
        nodes[0].get_logger().info(f'Fast DDS writers: {heartbeat_ms(profile):g} ms '
                                   f'heartbeats ({profile})')
    check_params_files(argv, nodes)
    for n in nodes:
        if hasattr(n, 'autostart'):
            n.autostart()


def _spin(ex, nodes: list[Node]) -> None:
    """Spin until shutdown or a node's ``done``."""
    # spinning on a future that never completes, 0.1 s at a time, stays in the executor's
    # own C++ loop between the checks for the end (a spin_once per event leaves it for
    # every message: slower in the composed stack, docs/benchmarks.md)
    glitches = 0
    never = Future()
    while rclpy.ok() and not any(getattr(n, 'done', False) for n in nodes):
        try:
            ex.spin_until_future_complete(never, timeout_sec=0.1)
        except RuntimeError as err:
            # rclpy 7.1.6's EventsExecutor can raise "Unable to convert call argument '0'
            # to Python object" here while a peer process is killed and restarted; one
            # lost executor event must not take the node down: log, count, go on
            if 'Unable to convert' not in str(err) or glitches >= 100:
                raise
            glitches += 1
            nodes[0].get_logger().warn(f'executor event dropped ({glitches}): {err}')


def spin_nodes(factories: Sequence[Callable[[], Node]], args: Sequence[str] | None = None,
               executor: str = 'events', usage: str | None = None,
               before_spin: Callable[[list[Node]], None] | None = None,
               in_process: bool = False) -> int:
    """
    Initialise rclpy, build the nodes, spin them on one executor until shutdown.

    ``before_spin(nodes)`` runs once the nodes are built (and active), before the spin.
    ``in_process``: the nodes hand each other the loop topics directly (``local_bus``).

    A node may set ``node.done = True`` to end the spin (e.g. the plant at the end of its
    scenario). ``-h``/``--help`` before ``--ros-args`` prints ``usage`` and returns 0. A bad
    parameter, an unknown one, a params file for another node or an unparsable one is one
    line and exit status 2; SIGINT/SIGTERM end cleanly with 0.
    """
    argv = _argv(args)
    if usage is not None and any(a in ('-h', '--help') for a in user_args(argv)):
        print(usage)
        return 0
    # A Python-level SIGINT handler that does not raise, installed before rclpy's: rclpy's
    # handler chains to it after shutting the context down (the spin ends), and no
    # KeyboardInterrupt lands inside a callback, where the executor's C++ loop reports it
    # as "[FATAL] Exception in 'subscriptions' callback". After a SIGINT the process ignores
    # the next ones: a terminal signals the whole process group and `ros2 launch` then
    # signals each node once more, and the interpreter's exit (which restores the default
    # action of the handlers it set) plus Fast DDS's teardown take longer than the gap
    # between the two: the second one killed the node (exit -2)
    try:                # rcl parses the params files at init: their size is checked first
        for path in params_files(argv):
            read_config_text(path, 'params file')
    except ValueError as err:
        print(f'[imdrive_sensorless] error: params file {err}', flush=True)
        return 2
    interrupted: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.append(1))
    started, profile = _init(argv)
    if not started:
        signal.signal(signal.SIGINT, previous)
        return 2
    try:
        return _run(factories, argv, profile, executor, before_spin, in_process)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN if interrupted else previous)


def _run(factories: Sequence[Callable[[], Node]], argv: list[str], profile: str | None,
         executor: str, before_spin: Callable[[list[Node]], None] | None,
         in_process: bool) -> int:
    """Build, spin and destroy the nodes of an initialised rclpy; return the exit status."""
    nodes: list[Node] = []
    status = 0
    ex = None
    stuck = False
    if in_process:
        local_bus.enable(get_default_context())
    try:
        _build(factories, argv, profile, nodes)
        if before_spin is not None:
            before_spin(nodes)
        ex = make_executor(executor)
        for n in nodes:
            ex.add_node(n)
        _spin(ex, nodes)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        if rclpy.ok():
            raise
        # a signal shut the context down while the nodes were being built (the kernels
        # compile there on a cold cache) or the executor's first spin set up: the end the
        # user asked for, not a failure
        print('[imdrive_sensorless] stopped during start-up', flush=True)
        stuck = ex is not None
    except (ValueError, ParameterException) as err:
        print(f'[imdrive_sensorless] error: {err}', flush=True)
        status = 2
    finally:
        for n in nodes:
            n.destroy_node()
        local_bus.disable(get_default_context())
        rclpy.try_shutdown()
    if stuck:
        # a SIGINT that shut the context down as the EventsExecutor's first spin set up (its
        # wait set: 'the given context is not valid') leaves the executor holding its
        # entities' callbacks, and its destructor then aborts the process ('Destroying
        # callback manager with callbacks remaining', exit -6, for a SIGINT a few ms after
        # 'active'; its shutdown() and remove_node do not clear them); nothing is left to do
        # but the exit the user asked for
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status
