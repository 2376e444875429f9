"""
``imdrive-demo``: the three nodes as separate processes in closed loop, then the result.

Starts ``estimator_node``, ``controller_node``, ``imdrive-record`` and ``plant_node`` (lockstep)
on a private DDS domain (localhost only), follows the run from a monitor node (estimated and
true speed), stops everything cleanly at the end of the scenario, prints the comparison
with the same scenario simulated in one process (``imdrive-sim``, same seed), then replays the
recorded bag with RDKF, DKF and EKF (``imdrive-replay``) and prints that comparison too.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np

from ._documents import write_json
from ._progress import Progress
from .executables import executable
from .replay import replay_bag, results_table
from ..config import estimator_presets, load_scenario, resolve_estimator
from ..core.estimation.estimator_config import ESTIMATOR_KINDS
from ..core.param_specs import DEFAULT_ESTIMATOR
from ..core.params import CONTROL_PERIOD_S
from ..core.sim.metrics import error_stats, PRE_FLUX_S
from ..nodes.domain import free_domain_id
from ..wire import topics as T
from ..wire.blocks import block_topic, decode_block
from ..wire.stamps import sample_of_ns


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-demo',
                                 description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--scenario', default='paper-step-detuned')
    ap.add_argument('--estimator', default=DEFAULT_ESTIMATOR,
                    choices=list(ESTIMATOR_KINDS) + sorted(estimator_presets()),
                    help=f'estimator kind or shipped preset (config/presets/; default '
                         f'{DEFAULT_ESTIMATOR})')
    ap.add_argument('--out', type=Path, default=Path('demo_out'))
    ap.add_argument('--timeout', type=float, default=600.0, help='wall-time limit (s)')
    ap.add_argument('--replay', action='append', default=None, metavar='KIND',
                    help='estimators of the replay (default: the live one, rdkf, dkf, ekf)')
    return ap


class _Monitor:
    """The demo's own node: estimated and true speed, the recorder's matches."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.task import Future
        from std_msgs.msg import Float64MultiArray, String
        from ..nodes.messaging import qos_profile
        self.est: dict[int, float] = {}
        self.truth: dict[int, float] = {}
        self.latest = 0                                  # newest truth sample (progress)
        self.recorded: set[str] = set()                  # topics the recorder has matched
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('demo_monitor', context=self.ctx)
        keep_all = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                              history=HistoryPolicy.KEEP_ALL)
        sub = self.node.create_subscription
        # the estimated and the true speed in blocks (wire.blocks: off the loop's path; the
        # estimator's writer exists before the plant starts)
        self.estimates = sub(Float64MultiArray, block_topic(T.ESTIMATED_SPEED).name,
                             self._on_estimates, keep_all, raw=True)
        sub(Float64MultiArray, block_topic(T.TRUTH_ROTOR).name, self._on_truth, keep_all,
            raw=True)
        # read only to be counted: the plant starts once the monitor is among the readers of
        # its currents (wait_for_subscribers), so its truth reader, discovered with it, is
        # matched before sample 0 (a plant that started first sent the first ~1000 samples'
        # truth blocks before the monitor matched them)
        sub(Float64MultiArray, block_topic(T.PHASE_CURRENTS).name, lambda _: None, 10,
            raw=True)
        sub(String, T.RECORDER_MATCHED.name,
            lambda m: setattr(self, 'recorded', set(m.data.split())),
            qos_profile(T.RECORDER_MATCHED.qos))
        self.ex = EventsExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self._never = Future()                           # spun on in slices, never completes

    def _speeds(self, topic, data: bytes) -> dict[int, float]:
        # rows: stamp, positions, velocities (the first joint's speed), efforts
        rows = decode_block(topic, data)
        ks = sample_of_ns(rows[:, 0].astype(np.int64), CONTROL_PERIOD_S)
        return dict(zip(ks.tolist(), rows[:, 1 + len(topic.joints)].tolist()))

    def _on_estimates(self, data: bytes) -> None:
        self.est.update(self._speeds(T.ESTIMATED_SPEED, data))

    def _on_truth(self, data: bytes) -> None:
        got = self._speeds(T.TRUTH_ROTOR, data)
        self.truth.update(got)
        if got:
            self.latest = max(self.latest, max(got))

    def spin(self, seconds: float = 0.05) -> None:
        """Deliver what arrived, for up to ``seconds``."""
        self.ex.spin_until_future_complete(self._never, timeout_sec=seconds)

    def spin_until(self, cond, timeout: float) -> bool:
        """Spin in 50 ms slices until ``cond()`` or the timeout; return ``cond()``."""
        end = time.monotonic() + timeout
        while time.monotonic() < end and not cond():
            self.spin()
        return bool(cond())

    def close(self) -> None:
        """Destroy the node and its context."""
        import rclpy
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


class _Processes:
    """The demo's child processes, each with its log in the output directory."""

    NAMES = ('estimator', 'controller', 'plant', 'recorder')

    def __init__(self, out: Path, scenario: str) -> None:
        self.scenario = scenario
        self.logs = {name: open(out / f'{name}.log', 'w') for name in self.NAMES}
        self.procs: dict[str, subprocess.Popen] = {}

    def node(self, name: str, *extra: str) -> None:
        """Start ``NAME_node`` with the scenario and ``extra`` ROS arguments."""
        self.procs[name] = subprocess.Popen(
            [str(executable(f'{name}_node')), '--ros-args', '-p', f'scenario:={self.scenario}',
             *extra], stdout=self.logs[name], stderr=subprocess.STDOUT)

    def recorder(self, bag: Path) -> None:
        """Start ``imdrive-record`` into ``bag``."""
        self.procs['recorder'] = subprocess.Popen(
            [str(executable('imdrive-record')), '--out', str(bag), '--quiet'],
            stdout=self.logs['recorder'], stderr=subprocess.STDOUT)

    def failed(self) -> bool:
        """Whether a process has ended with an error."""
        return any(p.poll() not in (None, 0) for p in self.procs.values())

    def stop(self) -> dict[str, int]:
        """SIGINT what still runs (the plant first), wait, kill what hangs; the exit codes."""
        for name in ('plant', 'controller', 'estimator', 'recorder'):
            p = self.procs.get(name)
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {}
        for name, p in self.procs.items():
            try:
                codes[name] = p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = p.wait()
        for fh in self.logs.values():
            fh.close()
        return codes


_RECORDER_NEEDS = {'/' + t.name for t in (T.VOLTAGE_COMMAND, T.ESTIMATED_SPEED, T.ESTIMATED_FLUX,
                                          T.ESTIMATED_CURRENT)}


def _launch(mon: _Monitor, procs: _Processes, estimator: str, bag: Path) -> None:
    """Start estimator, controller and recorder, then the plant once all are matched."""
    procs.node('estimator', '-p', f'kind:={estimator}')
    procs.node('controller')
    mon.spin_until(lambda: mon.node.count_publishers(T.ESTIMATED_SPEED.name)
                   and mon.node.count_publishers(T.ESTIMATED_FLUX.name), 60.0)
    procs.recorder(bag)
    # the recorder must be matched on every topic before the loop starts (volatile QoS: a
    # writer sends nothing to a reader it has not matched): on the graph, and then pair by
    # pair with the estimator's and controller's writers, which it publishes
    mon.spin_until(lambda: mon.node.count_subscribers(block_topic(T.VOLTAGE_COMMAND).name) >= 1
                   and mon.node.count_subscribers(block_topic(T.ESTIMATED_SPEED).name) >= 2,
                   60.0)
    mon.spin_until(lambda: _RECORDER_NEEDS <= mon.recorded, 60.0)
    mon.spin_until(lambda: mon.estimates.get_publisher_count() > 0, 60.0)
    # the plant starts once estimator, controller, recorder and monitor read its currents
    procs.node('plant', '-p', 'exit_when_done:=true', '-p', 'wait_for_subscribers:=4')


def _follow(mon: _Monitor, procs: _Processes, n: int, label: str, timeout: float) -> float:
    """Follow the run to its end (or a failure, or the timeout); return its wall time (s)."""
    prog = Progress(n, f'imdrive-demo {label} (3 processes, lockstep)')
    t0 = time.monotonic()
    deadline = t0 + timeout
    started = done_at = None
    while time.monotonic() < deadline:
        # the checks run between 50 ms slices of spinning, not after every message: the
        # monitor must keep up with the loop (a reader that falls behind loses samples)
        mon.spin()
        if started is None and mon.truth:
            started = time.monotonic()
        prog.update(mon.latest)
        if (n in mon.est and n in mon.truth) or procs.failed():
            break
        if procs.procs['plant'].poll() == 0:
            # the scenario is complete; the monitor, not being in the loop, may still be owed
            # (or have lost) the last samples: a short grace, then go on with what it saw
            # (the recorder has the run)
            done_at = time.monotonic()
            mon.spin_until(lambda: n in mon.est and n in mon.truth, 5.0)
            break
    prog.close()
    return (done_at or time.monotonic()) - (started or t0)


def _compare(mon: _Monitor, scenario, estimator: str, n: int) -> tuple[dict, tuple]:
    """Compare the run with ``imdrive-sim`` of the same scenario; the figures, the plot data."""
    from ..core.sim.closed_loop import simulate
    kind, overrides = resolve_estimator(estimator)
    ref = simulate(scenario, kind, 'sensorless', estimator_overrides=overrides)
    # the monitor is not in the loop: it may miss the first samples while DDS matches it
    ks = np.array(sorted(set(range(1, n + 1)) & set(mon.est) & set(mon.truth)))
    w_est = np.array([mon.est[k] for k in ks])
    w_true = np.array([mon.truth[k] for k in ks])
    m = ref.t_s[ks - 1] >= PRE_FLUX_S
    err = w_est[m] - w_true[m]
    figures = {
        **error_stats('speed_error', err),
        'final_speed_rad_s': float(w_true[-1]),
        'max_abs_difference_to_imdrive_sim_rad_s':
            float(np.max(np.abs(w_est - ref.w_est[ks - 1]))),
        'samples_seen_by_the_monitor': int(len(ks)),
        'samples_missed_by_the_monitor': _ranges(sorted(set(range(1, n + 1)) - set(ks))),
    }
    return figures, (ref.t_s[ks - 1], ref.w_ref[ks - 1], w_true, w_est)


def run(args: argparse.Namespace) -> dict:
    """Run the loop; return the summary written to ``OUT/ros_demo.json``."""
    scenario = load_scenario(args.scenario)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_DOMAIN_ID', str(free_domain_id()))
    args.out.mkdir(parents=True, exist_ok=True)
    bag = args.out / 'bag'
    if bag.exists():
        import shutil
        shutil.rmtree(bag)                               # this demo's own previous bag
    n = int(round(scenario.duration_s / CONTROL_PERIOD_S))
    mon = _Monitor()
    procs = _Processes(args.out, args.scenario)
    try:
        _launch(mon, procs, args.estimator, bag)
        wall = _follow(mon, procs, n, args.scenario, args.timeout)
    finally:
        codes = procs.stop()
        mon.close()
    seen = len(set(mon.est) & set(mon.truth))
    if codes.get('plant') != 0 or seen < 0.9 * n:
        raise RuntimeError(f'the loop did not finish: plant exit code {codes.get("plant")}, '
                           f'{seen} of {n + 1} samples seen; exit codes {codes}; logs in '
                           f'{args.out}')
    figures, curves = _compare(mon, scenario, args.estimator, n)
    summary = {'scenario': args.scenario, 'estimator': args.estimator, 'samples': n,
               'wall_s': wall, 'realtime_factor': scenario.duration_s / wall,
               'exit_codes': codes, **figures}
    # the live estimator first, then the paper's filter and the baselines
    names = args.replay or list(dict.fromkeys([args.estimator, 'rdkf', 'dkf', 'ekf']))
    rdoc, runs = replay_bag(bag, args.out / 'replay', names, scenario=args.scenario)
    summary.update(replay_table=results_table(runs), bag=str(bag), replay=rdoc)
    write_json(args.out / 'ros_demo.json', summary)
    _plot(*curves, args.out / 'ros_demo.png', args.scenario)
    return summary


def _ranges(ks: list[int]) -> list[list[int]]:
    """Compress sorted sample indices into ``[first, last]`` runs."""
    runs: list[list[int]] = []
    for k in ks:
        if runs and k == runs[-1][1] + 1:
            runs[-1][1] = k
        else:
            runs.append([k, k])
    return runs


def _plot(t, w_ref, w_true, w_est, path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax[0].plot(t, w_ref, 'k--', lw=1, label='reference')
    ax[0].plot(t, w_true, lw=1.2, label='true (plant/truth/rotor)')
    ax[0].plot(t, w_est, lw=0.8, label='estimated (estimator/speed)')
    ax[0].set_ylabel('speed (rad/s)')
    ax[0].legend(fontsize=8)
    ax[1].plot(t, w_est - w_true, lw=0.6)
    ax[1].set_ylabel('estimated - true (rad/s)')
    ax[1].set_xlabel('time (s)')
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.suptitle(f'{title}: three ROS 2 processes in lockstep')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    args = _parser().parse_args(argv)
    try:
        s = run(args)
    except (ValueError, RuntimeError) as err:
        print(f'imdrive-demo: error: {err}', file=sys.stderr)
        return 2
    print(f'scenario {s["scenario"]}, estimator {s["estimator"]}: {s["samples"]} samples through '
          f'plant_node, estimator_node, controller_node (separate processes, lockstep)')
    print(f'  wall {s["wall_s"]:.1f} s, real-time factor {s["realtime_factor"]:.3f}; exit codes '
          f'{s["exit_codes"]}')
    print(f'  speed error (estimated - true) after 0.5 s: rms {s["speed_error_rms_rad_s"]:.3f}, '
          f'max {s["speed_error_max_abs_rad_s"]:.3f}, mean {s["speed_error_mean_rad_s"]:.3f} '
          f'rad/s; final speed {s["final_speed_rad_s"]:.2f} rad/s')
    print(f'  largest difference to imdrive-sim (same scenario, same seed): '
          f'{s["max_abs_difference_to_imdrive_sim_rad_s"]:.2e} rad/s (over the '
          f'{s["samples_seen_by_the_monitor"]} samples the monitor saw)')
    print(f'replay of the recorded bag {s["bag"]} '
          f'({s["replay"]["samples"]} samples, truth in bag: {s["replay"]["truth_in_bag"]}):')
    print(s['replay_table'])
    print(f'wrote {args.out}/ros_demo.json, ros_demo.png, the node logs; bag {s["bag"]}; '
          f'replay figures and plot in {args.out}/replay/')
    return 0


if __name__ == '__main__':
    sys.exit(main())
