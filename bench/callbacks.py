"""
Where a composed sample's time goes: each in-process callback of ``imdrive-stack``, timed.

``python bench/callbacks.py [--duration S]`` runs the composed stack (in-process delivery, the
bench's scenario, lockstep RDKF + TLS) in this process with every callback the bus delivers to
wrapped in a timer, and prints per callback (node, topic) its calls, its mean time and its
time per sample, then the total a sample spends in callbacks and the loop's wall time a sample
(first callback to last). The difference is the rest: the executor's turns, the bus's
wake-ups, the timers.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from imdrive_sensorless.core.params import CONTROL_PERIOD_S  # noqa: E402
from imdrive_sensorless.nodes import local_bus, stack  # noqa: E402
from run import ros_scenario  # noqa: E402

_spent: dict = defaultdict(float)
_calls: dict = defaultdict(int)
_span = [float('inf'), 0.0]          # the first callback's start, the last one's end


def _timed_subscribe(subscribe):
    def wrapped(bus, node, name, callback):
        label = f'{node.get_name()} <- {name}'
        clock = time.perf_counter

        def timed(*values):
            t = clock()
            try:
                return callback(*values)
            finally:
                end = clock()
                _spent[label] += end - t
                _calls[label] += 1
                _span[0], _span[1] = min(_span[0], t), end
        return subscribe(bus, node, name, timed)
    return wrapped


def main(argv: list[str] | None = None) -> int:
    """Run the timed stack; print the table."""
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--duration', type=float, default=4.0, help='simulated seconds')
    args = ap.parse_args(argv)
    sc = Path(tempfile.mkdtemp()) / 'ros-bench.yaml'
    sc.write_text(ros_scenario(args.duration))
    local_bus.LocalBus.subscribe = _timed_subscribe(local_bus.LocalBus.subscribe)
    s = f'scenario:={sc}'
    try:
        stack.main(['imdrive-stack', '--ros-args', '-p', f'plant:{s}', '-p', f'estimator:{s}',
                    '-p', f'controller:{s}', '-p', 'plant:exit_when_done:=true'])
        code = 0
    except SystemExit as done:
        code = done.code
    n = round(args.duration / CONTROL_PERIOD_S)
    print(f'{"callback":48s} {"calls":>7s} {"us/call":>8s} {"us/sample":>9s}')
    for label, spent in sorted(_spent.items(), key=lambda kv: -kv[1]):
        print(f'{label:48s} {_calls[label]:7d} {1e6 * spent / _calls[label]:8.2f} '
              f'{1e6 * spent / n:9.2f}')
    loop = _span[1] - _span[0]
    print(f'in callbacks: {1e6 * sum(_spent.values()) / n:.2f} us a sample; the loop (first '
          f'callback to last): {1e6 * loop / n:.2f} us a sample, RTF {args.duration / loop:.3f}')
    return code or 0


if __name__ == '__main__':
    sys.exit(main())
