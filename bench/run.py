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
import subprocess
import sys
import time
from typing import Callable

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from imdrive_sensorless.core.control.reference import SpeedProfile  # noqa: E402
from imdrive_sensorless.core.drive.batch_plant import BatchPlant  # noqa: E402
from imdrive_sensorless.core.drive.openloop import vf_run, VfProfile  # noqa: E402
from imdrive_sensorless.core.drive.plant import DrivePlant, PlantConfig  # noqa: E402
from imdrive_sensorless.core.drive.sensors import CurrentSensorConfig  # noqa: E402
from imdrive_sensorless.core.estimation.batch import BatchEstimator  # noqa: E402
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig  # noqa: E402
from imdrive_sensorless.core.estimation.factory import make_estimator  # noqa: E402
from imdrive_sensorless.core.params import CONTROL_PERIOD_S  # noqa: E402
from imdrive_sensorless.core.sim.closed_loop import Run, simulate, simulate_batch  # noqa: E402
from imdrive_sensorless.core.sim.scenario import Scenario  # noqa: E402
import numpy as np  # noqa: E402


def median_of(fn: Callable[[], float], repeats: int) -> float:
    """Median of ``repeats`` calls of ``fn`` (each returns one measurement)."""
    return statistics.median(fn() for _ in range(repeats))


def _plant_config() -> PlantConfig:
    return PlantConfig(sensors=CurrentSensorConfig(noise_std_a=0.02))


_DATA: dict[str, object] = {}


def _vf_data():
    """Return a 2 s open-loop V/f run of the plant (cached): the estimators' input."""
    if 'vf' not in _DATA:
        _DATA['vf'] = vf_run(_plant_config(), VfProfile(duration_s=2.0),
                             np.random.default_rng(0))
    return _DATA['vf']


def _commands(n: int) -> np.ndarray:
    """Return the first ``n`` voltages of the V/f run (a start the plant takes without a trip)."""
    return np.asarray(_vf_data().u_s_ab[:n], dtype=complex)


def plant_step_us(n: int = 12000) -> float:
    """One 12 kHz plant step, inverter and sensors included, single plant (us)."""
    plant = DrivePlant(_plant_config(), np.random.default_rng(0))
    u = _commands(n).tolist()
    t0 = time.perf_counter()
    for x in u:
        plant.step(x)
    return (time.perf_counter() - t0) / n * 1e6


def plant_kernel_ns(model: str = 'average', n: int = 12000) -> float:
    """
    One plant period inside the compiled kernel (ns): a compiled loop calls ``plant_step``.

    No Python between the periods (the noise block restarts each period: its draws do not
    matter here). ``model``: the inverter's, ``average`` or ``switching`` (12 kHz carrier).
    """
    import dataclasses
    from imdrive_sensorless.core.drive import plant_step as P
    from imdrive_sensorless.core.jit import kernel
    cfg = _plant_config()
    cfg = dataclasses.replace(cfg, inverter=dataclasses.replace(cfg.inverter, model=model))
    s, c, times, torques, noise = DrivePlant(cfg, np.random.default_rng(0)).kernel_arrays
    u = _commands(n)

    @kernel
    def run(s, c, times, torques, noise, u):
        for k in range(u.shape[0]):
            s[P.S.NOISE_K] = 0.0
            P.plant_step(s, c, times, torques, noise, u[k])

    run(s.copy(), c, times, torques, noise, u[:2])            # compiled before the clock
    t0 = time.perf_counter()
    run(s, c, times, torques, noise, u)
    wall = time.perf_counter() - t0
    assert s[P.S.TRIPPED] == 0.0, 'the benchmark tripped the plant'
    return wall / n * 1e9


def plant_batch_us_per_plant_step(B: int = 1024, n: int = 600) -> float:
    """Batched plants (B at once): wall time per plant and step (us)."""
    bp = BatchPlant([_plant_config()] * B, [np.random.default_rng(i) for i in range(B)])
    u = _commands(n + 1)
    bp.step(np.full(B, u[0]))
    t0 = time.perf_counter()
    for k in range(n):
        bp.step(np.full(B, u[k + 1]))
    return (time.perf_counter() - t0) / (n * B) * 1e6


def _estimator_us_per_step(kind: str, speed_law: str = 'tls', n: int = 12000) -> float:
    data = _vf_data()
    est = make_estimator(EstimatorConfig(kind=kind, speed_law=speed_law))
    est.step(0j, 0j)                  # compiled kernels: load (or compile) before timing
    est.reset(0j)
    u = data.u_s_ab[6000:6000 + n].tolist()
    i = data.i_s_ab_meas[6000:6000 + n].tolist()
    step = est.step
    t0 = time.perf_counter()
    for a, b in zip(u, i):
        step(a, b)
    return (time.perf_counter() - t0) / n * 1e6


def estimator_run_us_per_sample(kind: str = 'rdkf') -> float:
    """Run the estimator's compiled ``run`` over the 2 s record (us per sample)."""
    data = _vf_data()
    est = make_estimator(EstimatorConfig(kind=kind))
    est.run(data.u_s_ab[:10], data.i_s_ab_meas[:10], i0=0j)
    t0 = time.perf_counter()
    est.run(data.u_s_ab, data.i_s_ab_meas, i0=0j)
    return (time.perf_counter() - t0) / len(data.u_s_ab) * 1e6


def estimator_batch_us_per_stream_step(B: int = 1024, n: int = 600) -> float:
    """RDKF + TLS, B streams on the same data: wall time per stream and step (us)."""
    data = _vf_data()
    est = BatchEstimator([EstimatorConfig()] * B)
    est.step(0j, 0j)
    est.reset(0j)
    u, i = data.u_s_ab[6000:6000 + n], data.i_s_ab_meas[6000:6000 + n]
    t0 = time.perf_counter()
    for a, b in zip(u, i):
        est.step(a, b)
    return (time.perf_counter() - t0) / (n * B) * 1e6


def _bench_scenario(duration_s: float) -> Scenario:
    return Scenario(name='bench', description='70 rad/s step', duration_s=duration_s,
                    speed_reference=SpeedProfile(((0, 0), (0.05, 0), (0.05, 70),
                                                  (duration_s, 70))),
                    estimator_overrides={'q_flux': 2e-2})


def sim_realtime_factor(duration_s: float = 1.0) -> float:
    """Run the closed loop in one process (RDKF + TLS): simulated s per wall s."""
    r = simulate(_bench_scenario(duration_s), 'rdkf', 'sensorless')
    return duration_s / r.wall_s


def sim_batch_seconds_per_wall_second(B: int = 512, duration_s: float = 0.1) -> float:
    """Run B closed loops batched (RDKF/DKF, sensorless and sensored mixed)."""
    sc = _bench_scenario(duration_s)
    kinds = [('rdkf', 'sensorless'), ('dkf', 'sensorless'), ('rdkf', 'sensored')]
    runs = [Run(sc, *kinds[j % 3], j) for j in range(B)]
    wall = simulate_batch(runs, record=False)
    return B * duration_s / wall


ROS_SCENARIO = """
name: ros-bench
description: 40 rad/s step at 0.3 s
duration_s: 1.0
speed_reference: [[0.0, 0.0], [0.3, 0.0], [0.3, 40.0], [1.0, 40.0]]
estimator:
  overrides: {q_flux: 2.0e-2}
"""


def ros_scenario(duration_s: float = 1.0) -> str:
    """Return the ROS figures' scenario, run for ``duration_s`` (the step stays at 0.3 s)."""
    return ROS_SCENARIO.replace('duration_s: 1.0', f'duration_s: {duration_s}')


def private_domain() -> dict[str, str]:
    """Return the environment of a bench's DDS processes: localhost, a domain of its own."""
    import random
    return {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'ROS_DOMAIN_ID': str(random.randint(120, 200))}


def _log_time(text: str, marker: str) -> float:
    for line in text.splitlines():
        if marker in line:
            return float(line.split('[')[2].split(']')[0])
    raise RuntimeError(f'{marker!r} not in the plant log:\n{text}')


def _run_processes(cmds: list[list[str]], log: Path, start: Callable | None = None) -> str:
    """
    Start ``cmds``, wait for the last, SIGINT the others; return the log.

    ``start(i, cmd, **popen)`` starts command ``i`` (default: on a private localhost domain).
    """
    import os
    env = dict(os.environ, **private_domain())
    if start is None:
        def start(i, cmd, **popen):
            return subprocess.Popen(cmd, env=env, **popen)
    procs = []
    with open(log, 'w') as fh:
        for i, c in enumerate(cmds):
            procs.append(start(i, c, stdout=fh, stderr=subprocess.STDOUT))
        procs[-1].wait(timeout=600)
        for p in procs[:-1]:
            p.send_signal(2)
            p.wait(timeout=30)
    return log.read_text()


def _ros_realtime_factor(composed: bool, *stack_args: str) -> float:
    """Lockstep RDKF + TLS loop: simulated s per wall s (from the plant's log)."""
    import tempfile
    tmp = Path(tempfile.mkdtemp())
    sc = tmp / 'ros-bench.yaml'
    sc.write_text(ROS_SCENARIO)
    bindir = Path(sys.executable).parent
    s = f'scenario:={sc}'
    if composed:
        cmds = [[str(bindir / 'imdrive-stack'), *stack_args, '--ros-args', '-p', f'plant:{s}',
                 '-p', f'estimator:{s}', '-p', f'controller:{s}', '-p',
                 'plant:exit_when_done:=true']]
    else:
        cmds = three_processes(s)
    text = _run_processes(cmds, tmp / 'plant.log')
    return 1.0 / (_log_time(text, 'scenario complete') - _log_time(text, 'starting'))


def three_processes(s: str) -> list[list[str]]:
    """Return the lockstep's commands on scenario parameter ``s``: estimator, controller, plant."""
    bindir = Path(sys.executable).parent
    return [[str(bindir / 'estimator_node'), '--ros-args', '-p', s],
            [str(bindir / 'controller_node'), '--ros-args', '-p', s],
            [str(bindir / 'plant_node'), '--ros-args', '-p', s, '-p', 'exit_when_done:=true']]


def two_hosts_realtime_factor() -> float:
    """
    Return the lockstep's real-time factor with the plant on one host, the rest on another.

    The hosts are the tests' network namespaces (``test/nodes/netns.py``: a veth pair, DDS over
    UDP); NaN where the machine does not permit them.
    """
    import tempfile
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'test' / 'nodes'))
    from netns import Lan, Unavailable
    tmp = Path(tempfile.mkdtemp())
    sc = tmp / 'ros-bench.yaml'
    sc.write_text(ROS_SCENARIO)
    try:
        lan = Lan(2)
    except Unavailable as err:
        print(f'two hosts: {err}', file=sys.stderr)
        return float('nan')
    with lan:            # estimator and controller on host 1, the plant (the last) on host 0
        text = _run_processes(three_processes(f'scenario:={sc}'), tmp / 'plant.log',
                              lambda i, cmd, **popen: lan.run(1 if i < 2 else 0, cmd, **popen))
    return 1.0 / (_log_time(text, 'scenario complete') - _log_time(text, 'starting'))


def ring_realtime_factor(processes: int, contract: str = 'ring') -> float:
    """
    Return the bare ring's real-time factor (``bench/ring.py``) in one or three processes.

    ``contract='loop'``: the ring of the drive's own topics (seven deliveries a sample).
    """
    import tempfile
    ring = [sys.executable, str(Path(__file__).with_name('ring.py')), '--contract', contract]
    roles = ['all'] if processes == 1 else ['estimator', 'controller', 'plant']
    text = _run_processes([[*ring, '--role', r] for r in roles],
                          Path(tempfile.mkdtemp()) / 'ring.log')
    for line in text.splitlines():
        if line.startswith('ring rtf '):
            return float(line.split()[-1])
    raise RuntimeError(f'the ring printed no rtf:\n{text}')


def estimator_node_start_s() -> float:
    """Start ``estimator_node`` until it logs that it is active (s): rclpy, config, kernels."""
    import os
    import subprocess
    env = dict(os.environ, **private_domain(), PYTHONUNBUFFERED='1')
    t0 = time.perf_counter()
    proc = subprocess.Popen([str(Path(sys.executable).parent / 'estimator_node')], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in proc.stdout:
            if ': active' in line:
                return time.perf_counter() - t0
        raise RuntimeError('estimator_node ended before it was active')
    finally:
        proc.send_signal(2)
        proc.communicate(timeout=30)


_REPLAY_BAG: list[Path] = []


def _replay_bag(duration_s: float = 2.0) -> Path:
    """Return a simulated bag of the bench scenario (made once per bench run)."""
    if not _REPLAY_BAG:
        from imdrive_sensorless.bag.sim_bag import write_sim_bag
        import tempfile
        sc = _bench_scenario(duration_s)
        res = simulate(sc, 'rdkf', 'sensorless')
        _REPLAY_BAG.append(write_sim_bag(Path(tempfile.mkdtemp()) / 'bag', res,
                                         sc.plant_config().T_s,
                                         sc.controller_config('sensorless').motor.k_t))
    return _REPLAY_BAG[0]


def replay_realtime_factor(kinds: tuple[str, ...], cached: bool = False) -> float:
    """
    Return simulated s of a 12 kHz bag per wall s: read + decode + estimators + metrics.

    ``cached``: a second replay of the same bag (its decoded columns cached beside it);
    otherwise the bag is read and decoded (``cache=False``).
    """
    from imdrive_sensorless.bag.replay import EstimatorSpec, load_replay, replay
    from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
    bag = _replay_bag()
    if cached:
        load_replay(bag)                        # make sure the cache is there
    t0 = time.perf_counter()
    d = load_replay(bag, cache=cached)
    replay(d, lambda kind: EstimatorConfig(kind=kind).replace(q_flux=2e-2),
           [EstimatorSpec(k, k, {}) for k in kinds])
    return float(d.t[-1] - d.t[0]) / (time.perf_counter() - t0)


def record_messages_per_second(n: int = 24000) -> float:
    """Return messages/s imdrive-record (own process) takes in a burst; NaN if any is lost."""
    import os
    import subprocess
    import tempfile
    os.environ.update(private_domain())
    from geometry_msgs.msg import Vector3Stamped
    from imdrive_sensorless.bag.reader import read_bag
    from imdrive_sensorless.nodes.messaging import LOOP_QOS, stamp_of, vector3
    import rclpy
    out = Path(tempfile.mkdtemp()) / 'rec'
    proc = subprocess.Popen([str(Path(sys.executable).parent / 'imdrive-record'), '--out',
                             str(out), '--quiet', '--topic', 'plant/phase_currents'],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bench_pub', context=ctx)
    pub = node.create_publisher(Vector3Stamped, 'plant/phase_currents', LOOP_QOS)
    try:
        end = time.monotonic() + 30
        while pub.get_subscription_count() < 1 and time.monotonic() < end:
            time.sleep(0.05)
        time.sleep(0.5)
        msgs = [vector3(stamp_of(k, CONTROL_PERIOD_S), 'stator_abc', k, 0.0, 0.0)
                for k in range(n)]
        for m in msgs:
            pub.publish(m)
        time.sleep(3.0)
    finally:
        proc.send_signal(2)
        proc.wait(timeout=60)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    td = read_bag(out).topics['/plant/phase_currents']
    t = td.log_times_ns()
    if td.count < n:
        return float('nan')
    return td.count / ((t[-1] - t[0]) * 1e-9)


def _sweep(runs: int = 256, batch: int = 64):
    """Return ``(spec, batches, scenarios)``: RDKF + TLS over ``runs`` random R_s, 4 s each."""
    from imdrive_sensorless.core.sweep.spec import SweepSpec
    scenarios = {'bench-4s': _bench_scenario(4.0)}
    spec = SweepSpec.from_mapping({'name': 'bench', 'scenarios': ['bench-4s'],
                                   'estimators': {'rdkf': 'rdkf'},
                                   'parameters': {'plant.R_s': {'uniform': [-0.2, 0.2]}},
                                   'draws': runs, 'batch_size': batch})
    return spec, spec.batches({'bench-4s': 4.0}), scenarios


def _runs_per_second(stream) -> float:
    t0 = time.perf_counter()
    n = sum(len(rows) for _, rows in stream)
    return n / (time.perf_counter() - t0)


def sweep_local_runs_per_second() -> float:
    """``imdrive-sweep``'s local backend: 4 s RDKF + TLS runs per wall second (batches of 64)."""
    from imdrive_sensorless.sweep_runner.backends import run_local
    spec, batches, scenarios = _sweep()
    return _runs_per_second(run_local(spec, batches, scenarios))


def sweep_dask_localcluster_efficiency() -> float:
    """Runs/s on a 2-worker ``distributed.LocalCluster`` over runs/s of the local backend."""
    from distributed import LocalCluster
    from imdrive_sensorless.sweep_runner.backends import DaskBackend, run_local
    spec, batches, scenarios = _sweep()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, host='127.0.0.1', silence_logs=40) as cluster:
        dask = DaskBackend(cluster.scheduler_address)
        try:
            list(dask.run(spec, batches[:2], scenarios))        # the workers load the kernels
            remote = _runs_per_second(dask.run(spec, batches, scenarios))
        finally:
            dask.close()
    return remote / _runs_per_second(run_local(spec, batches, scenarios))


FIGURES: dict[str, Callable[[], float]] = {
    'plant_step_us': plant_step_us,
    'plant_kernel_average_ns': plant_kernel_ns,
    'plant_kernel_switching_ns': lambda: plant_kernel_ns('switching'),
    'plant_batch1024_us_per_plant_step': plant_batch_us_per_plant_step,
    'estimator_dkf_tls_us_per_step': lambda: _estimator_us_per_step('dkf'),
    'estimator_rdkf_tls_us_per_step': lambda: _estimator_us_per_step('rdkf'),
    'estimator_rdkf_tls_run_us_per_sample': estimator_run_us_per_sample,
    'estimator_ekf_us_per_step': lambda: _estimator_us_per_step('ekf', n=4000),
    'estimator_mras_us_per_step': lambda: _estimator_us_per_step('mras'),
    'estimator_batch1024_us_per_stream_step': estimator_batch_us_per_stream_step,
    'sim_inprocess_12khz_realtime_factor': sim_realtime_factor,
    'sim_batch_scenario_seconds_per_wall_second': sim_batch_seconds_per_wall_second,
    'ros_ring_three_process_12khz_realtime_factor': lambda: ring_realtime_factor(3),
    'ros_ring_loop_contract_three_process_12khz_realtime_factor':
        lambda: ring_realtime_factor(3, 'loop'),
    'ros_lockstep_12khz_realtime_factor': lambda: _ros_realtime_factor(composed=False),
    'ros_two_hosts_lockstep_12khz_realtime_factor': two_hosts_realtime_factor,
    'ros_ring_one_process_12khz_realtime_factor': lambda: ring_realtime_factor(1),
    'ros_composed_12khz_realtime_factor': lambda: _ros_realtime_factor(composed=True),
    'ros_composed_dds_loop_12khz_realtime_factor':
        lambda: _ros_realtime_factor(True, '--dds-loop'),
    'record_messages_per_second': record_messages_per_second,
    'estimator_node_start_warm_s': estimator_node_start_s,
    'replay_12khz_realtime_factor': lambda: replay_realtime_factor(('rdkf',)),
    'replay_cached_12khz_realtime_factor': lambda: replay_realtime_factor(('rdkf',), True),
    'replay3_12khz_realtime_factor': lambda: replay_realtime_factor(('rdkf', 'dkf', 'ekf')),
    'sweep_local_runs_per_second': sweep_local_runs_per_second,
    'sweep_dask_localcluster_efficiency': sweep_dask_localcluster_efficiency,
}


# ratios of figures of the same run: name -> (figure, reference); the ROS figures to their rings
_RING3, _RING1 = ('ros_ring_three_process_12khz_realtime_factor',
                  'ros_ring_one_process_12khz_realtime_factor')
RATIOS = {
    'plant_kernel_switching_to_average': ('plant_kernel_switching_ns', 'plant_kernel_average_ns'),
    'ros_lockstep_12khz_to_ring': ('ros_lockstep_12khz_realtime_factor', _RING3),
    'ros_lockstep_12khz_to_loop_contract_ring': (
        'ros_lockstep_12khz_realtime_factor',
        'ros_ring_loop_contract_three_process_12khz_realtime_factor'),
    'ros_ring_loop_contract_three_process_12khz_to_ring': (
        'ros_ring_loop_contract_three_process_12khz_realtime_factor', _RING3),
    'ros_composed_12khz_to_ring': ('ros_composed_12khz_realtime_factor', _RING1),
    'ros_composed_dds_loop_12khz_to_ring': ('ros_composed_dds_loop_12khz_realtime_factor',
                                            _RING1),
}

# figures whose first call in a process loads or compiles kernels: one untimed call first
WARM_UP = {name for name in FIGURES if not name.startswith(('ros_', 'record_'))}


def main(argv: list[str] | None = None) -> int:
    """Run every figure ``--repeats`` times; print and write the medians."""
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n\n')[0])
    ap.add_argument('--out', type=Path, default=Path(__file__).with_name('results.json'))
    ap.add_argument('--repeats', type=int, default=5)
    ap.add_argument('--ros-repeats', type=int, default=3, help='repeats of the ROS figures')
    ap.add_argument('--only', nargs='*', help='figure names to run (default: all)')
    args = ap.parse_args(argv)
    results = {}
    for name, fn in FIGURES.items():
        if args.only and name not in args.only:
            continue
        reps = args.ros_repeats if name.startswith(('ros_', 'sweep_')) else args.repeats
        if name in WARM_UP:
            fn()                # loads the kernels from the cache (or compiles them) first
        results[name] = round(median_of(fn, reps), 4)
        print(f'{name}: {results[name]}', file=sys.stderr)
    for ratio, (name, ring) in RATIOS.items():
        if name in results and ring in results:
            results[ratio] = round(results[name] / results[ring], 4)
    text = json.dumps(results, indent=2, sort_keys=True)
    args.out.write_text(text + '\n')
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
