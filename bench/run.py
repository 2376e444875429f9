"""
Benchmarks: ``make bench`` prints one JSON object and writes it to ``bench/results.json``.

Each figure is the median of repeated runs, with its unit in the key name. Timings on a shared
2-core machine are noisy: compare figures of one run with each other, never assert on them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import statistics
import sys
import time
from typing import Callable

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from imdrive_sensorless.core.batch_plant import BatchPlant  # noqa: E402
from imdrive_sensorless.core.plant import DrivePlant, PlantConfig  # noqa: E402
from imdrive_sensorless.core.sensors import CurrentSensorConfig  # noqa: E402
import numpy as np  # noqa: E402


def median_of(fn: Callable[[], float], repeats: int) -> float:
    """Median of ``repeats`` calls of ``fn`` (each returns one measurement)."""
    return statistics.median(fn() for _ in range(repeats))


def _plant_config() -> PlantConfig:
    return PlantConfig(sensors=CurrentSensorConfig(noise_std_a=0.02))


def plant_step_us(n: int = 12000) -> float:
    """One 12 kHz plant step, inverter and sensors included, single plant (us)."""
    plant = DrivePlant(_plant_config(), np.random.default_rng(0))
    u = [complex(200 * np.cos(0.026 * k), 200 * np.sin(0.026 * k)) for k in range(n)]
    t0 = time.perf_counter()
    for x in u:
        plant.step(x)
    return (time.perf_counter() - t0) / n * 1e6


def plant_batch_us_per_plant_step(B: int = 1024, n: int = 600) -> float:
    """Batched plants (B at once): wall time per plant and step (us)."""
    bp = BatchPlant([_plant_config()] * B, [np.random.default_rng(i) for i in range(B)])
    u = np.full(B, 200 + 0j)
    bp.step(u)
    t0 = time.perf_counter()
    for k in range(n):
        bp.step(u * np.exp(0.026j * k))
    return (time.perf_counter() - t0) / (n * B) * 1e6


FIGURES: dict[str, Callable[[], float]] = {
    'plant_step_us': plant_step_us,
    'plant_batch1024_us_per_plant_step': plant_batch_us_per_plant_step,
}


def main(argv: list[str] | None = None) -> int:
    """Run every figure ``--repeats`` times; print and write the medians."""
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--out', type=Path, default=Path(__file__).with_name('results.json'))
    ap.add_argument('--repeats', type=int, default=5)
    ap.add_argument('--only', nargs='*', help='figure names to run (default: all)')
    args = ap.parse_args(argv)
    results = {}
    for name, fn in FIGURES.items():
        if args.only and name not in args.only:
            continue
        results[name] = round(median_of(fn, args.repeats), 4)
        print(f'{name}: {results[name]}', file=sys.stderr)
    text = json.dumps(results, indent=2, sort_keys=True)
    args.out.write_text(text + '\n')
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
