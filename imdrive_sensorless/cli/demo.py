"""
``imdrive-demo``: the three nodes as separate processes in closed loop, then the result.

Starts ``estimator_node``, ``controller_node``, ``imdrive-record`` and ``plant_node`` (lockstep)
on a private DDS domain (localhost only), follows the run from a monitor node (estimated and
true speed, flux), stops everything cleanly at the end of the scenario, prints the comparison
with the same scenario simulated in one process (``imdrive-sim``, same seed), then replays the
recorded bag with RDKF, DKF and EKF (``imdrive-replay``) and prints that comparison too.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np

from ._progress import Progress
from .executables import executable
from ..config import load_scenario
from ..nodes.domain import free_domain_id

T_S = 1.0 / 12000.0


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='imdrive-demo',
                                 description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--scenario', default='paper-step-detuned')
    ap.add_argument('--estimator', default='rdkf', choices=('rdkf', 'dkf', 'ekf', 'mras'))
    ap.add_argument('--out', type=Path, default=Path('demo_out'))
    ap.add_argument('--timeout', type=float, default=600.0, help='wall-time limit (s)')
    ap.add_argument('--replay', action='append', default=None, metavar='KIND',
                    help='estimators of the replay (default rdkf, dkf, ekf)')
    return ap


def run(args: argparse.Namespace) -> dict:
    """Run the loop; return the summary written to ``OUT/ros_demo.json``."""
    scenario = load_scenario(args.scenario)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.setdefault('ROS_DOMAIN_ID', str(free_domain_id()))
    from geometry_msgs.msg import Vector3Stamped
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from ..nodes._common import sample_of
    args.out.mkdir(parents=True, exist_ok=True)
    keep_all = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_ALL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('demo_monitor', context=ctx)
    est: dict[int, float] = {}
    truth: dict[int, float] = {}
    flux: dict[int, complex] = {}
    node.create_subscription(JointState, 'estimator/speed',
                             lambda m: est.__setitem__(sample_of(m.header.stamp, T_S),
                                                       m.velocity[0]), keep_all)
    latest = [0]                                         # newest truth sample (progress)

    def on_truth(m: JointState) -> None:
        k = sample_of(m.header.stamp, T_S)
        truth[k] = m.velocity[0]
        latest[0] = max(latest[0], k)

    node.create_subscription(JointState, 'plant/truth/rotor', on_truth, keep_all)
    node.create_subscription(Vector3Stamped, 'estimator/rotor_flux',
                             lambda m: flux.__setitem__(sample_of(m.header.stamp, T_S),
                                                        complex(m.vector.x, m.vector.y)),
                             keep_all)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    from rclpy.task import Future
    never = Future()                                     # spun on in slices, never completes
    sc = f'scenario:={args.scenario}'
    logs = {name: open(args.out / f'{name}.log', 'w') for name in
            ('estimator', 'controller', 'plant', 'recorder')}
    bag = args.out / 'bag'
    if bag.exists():
        import shutil
        shutil.rmtree(bag)                               # this demo's own previous bag
    procs: dict[str, subprocess.Popen] = {}

    def spin_until(cond, timeout: float) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end and not cond():
            ex.spin_until_future_complete(never, timeout_sec=0.05)

    def launch(name: str, *extra: str) -> None:
        procs[name] = subprocess.Popen(
            [str(executable(f'{name}_node')), '--ros-args', '-p', sc, *extra],
            stdout=logs[name], stderr=subprocess.STDOUT)

    n = int(round(scenario.duration_s / T_S))
    t0 = time.monotonic()
    try:
        launch('estimator', '-p', f'kind:={args.estimator}')
        launch('controller')
        spin_until(lambda: node.count_publishers('estimator/speed')
                   and node.count_publishers('estimator/rotor_flux'), 60.0)
        procs['recorder'] = subprocess.Popen(
            [str(executable('imdrive-record')), '--out', str(bag), '--quiet'],
            stdout=logs['recorder'], stderr=subprocess.STDOUT)
        # the recorder must be matched on every topic before the loop starts (volatile QoS):
        # on the graph, and then pair by pair with the estimator's and controller's writers,
        # which the recorder reports (without that wait it once missed the first 903 commands)
        spin_until(lambda: node.count_subscribers('controller/voltage_command') >= 1
                   and node.count_subscribers('estimator/speed') >= 3, 60.0)
        spin_until(lambda: _recorder_matched(args.out / 'recorder.log'), 60.0)
        spin_until(lambda: False, 0.5)                   # the monitor's own matching
        # the plant starts once estimator, controller and recorder subscribe to its currents
        launch('plant', '-p', 'exit_when_done:=true', '-p', 'wait_for_subscribers:=3')
        prog = Progress(n, f'imdrive-demo {args.scenario} (3 processes, lockstep)')
        deadline = time.monotonic() + args.timeout
        started = done_at = None
        while time.monotonic() < deadline:
            # the checks run between 50 ms slices of spinning, not after every message: the
            # monitor must keep up with the loop (a reader that falls behind loses samples)
            ex.spin_until_future_complete(never, timeout_sec=0.05)
            if started is None and truth:
                started = time.monotonic()
            prog.update(latest[0])
            if n in est and n in truth:
                break
            if any(p.poll() not in (None, 0) for p in procs.values()):
                break
            if procs['plant'].poll() == 0:
                # the scenario is complete; the monitor, not being in the loop, may still be
                # owed (or have lost) the last samples: a short grace, then go on with what
                # it saw (the recorder has the run)
                done_at = time.monotonic()
                spin_until(lambda: n in est and n in truth, 5.0)
                break
        prog.close()
        wall = (done_at or time.monotonic()) - (started or t0)
    finally:
        for name in ('plant', 'controller', 'estimator', 'recorder'):
            p = procs.get(name)
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = {}
        for name, p in procs.items():
            try:
                codes[name] = p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                codes[name] = p.wait()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        for fh in logs.values():
            fh.close()
    seen = len(set(est) & set(truth))
    if codes.get('plant') != 0 or seen < 0.9 * n:
        raise RuntimeError(f'the loop did not finish: plant exit code {codes.get("plant")}, '
                           f'{seen} of {n + 1} samples seen; exit codes {codes}; logs in '
                           f'{args.out}')
    from ..core.closed_loop import simulate
    ref = simulate(scenario, args.estimator, 'sensorless')
    # the monitor is not in the loop: it may miss the first samples while DDS matches it
    ks = np.array(sorted(set(range(1, n + 1)) & set(est) & set(truth)))
    w_est = np.array([est[k] for k in ks])
    w_true = np.array([truth[k] for k in ks])
    m = ref.t_s[ks - 1] >= 0.5
    err = w_est[m] - w_true[m]
    summary = {
        'scenario': args.scenario, 'estimator': args.estimator, 'samples': n,
        'wall_s': wall, 'realtime_factor': scenario.duration_s / wall,
        'exit_codes': codes,
        'speed_error_rms_rad_s': float(np.sqrt(np.mean(err ** 2))),
        'speed_error_max_abs_rad_s': float(np.max(np.abs(err))),
        'speed_error_mean_rad_s': float(np.mean(err)),
        'final_speed_rad_s': float(w_true[-1]),
        'max_abs_difference_to_imdrive_sim_rad_s':
            float(np.max(np.abs(w_est - ref.w_est[ks - 1]))),
        'samples_seen_by_the_monitor': int(len(ks)),
        'samples_missed_by_the_monitor': _ranges(sorted(set(range(1, n + 1)) - set(ks))),
    }
    from . import replay as replay_cli
    rargs = replay_cli._parser().parse_args(
        [str(bag), '--scenario', args.scenario, '--out', str(args.out / 'replay')]
        + [f'--estimator={k}' for k in (args.replay or ['rdkf', 'dkf', 'ekf'])])
    rdoc = replay_cli.run(rargs)
    summary['replay_table'] = rdoc.pop('_table')
    summary['bag'] = str(bag)
    summary['replay'] = rdoc
    (args.out / 'ros_demo.json').write_text(json.dumps(summary, indent=2, default=float) + '\n')
    _plot(ref.t_s[ks - 1], ref.w_ref[ks - 1], w_true, w_est, args.out / 'ros_demo.png',
          args.scenario)
    return summary


_RECORDER_NEEDS = ('/controller/voltage_command', '/estimator/speed', '/estimator/rotor_flux',
                   '/estimator/stator_current')


def _recorder_matched(log: Path) -> bool:
    """Whether the recorder's log reports every estimator and controller topic matched."""
    for line in reversed(log.read_text().splitlines()):
        if 'matched every publisher of:' in line:
            topics = line.split('matched every publisher of:')[1].split()
            return all(t in topics for t in _RECORDER_NEEDS)
    return False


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
