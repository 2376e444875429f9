"""
The CPU a lockstep sample costs each process: the drive's three nodes against the bare rings.

``python bench/cpu.py --what lockstep|ring|loop-ring [--seconds S]``: starts estimator and
controller (the node processes, or ``bench/ring.py``'s roles, one message per hop or the
loop's own contract), waits for them to settle, then runs the plant to the end of ``S``
simulated seconds (the bench's scenario, 12 kHz) and prints each process's CPU time (user +
system, its DDS threads included) over the plant's run, in us a sample, and the wall time a
sample. The estimator's and controller's CPU before the plant starts is not counted; the
plant's is its whole process (its start included).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from imdrive_sensorless.core.params import CONTROL_PERIOD_S  # noqa: E402
from run import private_domain, ros_scenario, three_processes  # noqa: E402


def _cpu_s(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _commands(what: str, seconds: float) -> list[list[str]]:
    if what == 'lockstep':
        sc = Path(tempfile.mkdtemp()) / 'ros-bench.yaml'
        sc.write_text(ros_scenario(seconds))
        return three_processes(f'scenario:={sc}')
    ring = [sys.executable, str(Path(__file__).with_name('ring.py')), '--samples',
            str(round(seconds / CONTROL_PERIOD_S)), '--contract',
            'loop' if what == 'loop-ring' else 'ring']
    return [[*ring, '--role', r] for r in ('estimator', 'controller', 'plant')]


def main(argv: list[str] | None = None) -> int:
    """Run the three processes; print their CPU a sample."""
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--what', choices=['lockstep', 'ring', 'loop-ring'], default='lockstep')
    ap.add_argument('--seconds', type=float, default=4.0, help='simulated seconds')
    args = ap.parse_args(argv)
    env = dict(os.environ, **private_domain())
    est_cmd, ctl_cmd, plant_cmd = _commands(args.what, args.seconds)
    quiet = {'env': env, 'stdout': subprocess.DEVNULL, 'stderr': subprocess.DEVNULL}
    others = [subprocess.Popen(est_cmd, **quiet), subprocess.Popen(ctl_cmd, **quiet)]
    time.sleep(3.0)
    before = [_cpu_s(p.pid) for p in others]
    t0 = time.monotonic()
    plant = subprocess.Popen(plant_cmd, **quiet)
    _, status, usage = os.wait4(plant.pid, 0)
    wall = time.monotonic() - t0
    after = [_cpu_s(p.pid) for p in others]
    for p in others:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=30)
    n = round(args.seconds / CONTROL_PERIOD_S)
    cpu = {'plant': usage.ru_utime + usage.ru_stime,
           'estimator': after[0] - before[0], 'controller': after[1] - before[1]}
    print(f'{args.what}: ' + ', '.join(f'{k} {1e6 * v / n:.0f}' for k, v in cpu.items())
          + f' us of CPU a sample; wall {1e6 * wall / n:.0f} us a sample (plant process)')
    return 0 if status == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
