"""
The composed stack (``imdrive-stack``'s three nodes in one process) on each rclpy executor.

``.venv/bin/python bench/executors.py [--repeats N]`` runs the bench scenario of
``bench/run.py`` (1 s, 40 rad/s step) composed, alternating ``rclpy.experimental.
EventsExecutor`` (what the nodes use, ``nodes/spin.py``) and ``SingleThreadedExecutor``, and
prints each run's real-time factor from the plant's log and the medians.
"""

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile

sys.path.insert(0, str(Path(__file__).resolve().parent))
import run as R  # noqa: E402

_CODE = ('import sys; from imdrive_sensorless.nodes.stack import ControllerNode, EstimatorNode, '
         'PlantNode; from imdrive_sensorless.nodes.spin import spin_nodes; raise SystemExit('
         'spin_nodes([PlantNode, EstimatorNode, ControllerNode], sys.argv, executor=sys.argv[1]))')


def composed_rtf(executor: str, tmp: Path) -> float:
    """Return one composed run's real-time factor on ``executor`` ('events' or 'single')."""
    sc = tmp / 'ros-bench.yaml'
    sc.write_text(R.ROS_SCENARIO)
    s = f'scenario:={sc}'
    env = dict(os.environ, **R.private_domain())
    log = tmp / f'{executor}.log'
    with open(log, 'w') as fh:
        subprocess.run([sys.executable, '-c', _CODE, executor, '--ros-args', '-p', f'plant:{s}',
                        '-p', f'estimator:{s}', '-p', f'controller:{s}', '-p',
                        'plant:exit_when_done:=true'],
                       env=env, stdout=fh, stderr=subprocess.STDOUT, timeout=600)
    text = log.read_text()
    return 1.0 / (R._log_time(text, 'scenario complete') - R._log_time(text, 'starting'))


def main() -> int:
    """Alternate the executors ``--repeats`` times; print every run and the medians."""
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--repeats', type=int, default=3)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    runs: dict[str, list[float]] = {'events': [], 'single': []}
    for _ in range(args.repeats):
        for kind in runs:
            runs[kind].append(round(composed_rtf(kind, tmp), 3))
    for kind, values in runs.items():
        print(f'{kind}: {values}, median {statistics.median(values):.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
