"""Three node processes in lockstep over real DDS give the numbers of imdrive-sim."""

import dataclasses
import json
import subprocess

from imdrive_sensorless.bag.cdr import decode_vector3_stamped
from imdrive_sensorless.bag.reader import read_bag
from imdrive_sensorless.bag.replay import EstimatorSpec, load_replay, replay
from imdrive_sensorless.config import load_scenario, resolve_estimator
from imdrive_sensorless.core.param_specs import DEFAULT_ESTIMATOR
from imdrive_sensorless.core.sim.closed_loop import simulate
import numpy as np
import pytest

from ros_harness import executable, Probe, start, stop

pytestmark = pytest.mark.ros


# The equality tests check that lockstep numbers do not depend on transport timing. A loop stall
# longer than the default 1 s command timeout (a loaded 2-core machine makes one) would turn the
# inverter off and change the run, so they give the plant a long timeout: a stall then only
# delays the run. The timeout itself is tested in test_faults.py.
LONG_TIMEOUT = ('-p', 'command_timeout_s:=30.0')


def _run_three(tmp_path, scenario, feedback='sensorless', kind='rdkf', extra=LONG_TIMEOUT):
    probe = Probe(topics=('speed', 'flux', 'truth', 'currents'))
    sc = f'scenario:={scenario}'
    procs = [start('estimator_node', '-p', sc, '-p', f'kind:={kind}',
                   log=tmp_path / 'estimator.log'),
             start('controller_node', '-p', sc, '-p', f'feedback:={feedback}',
                   log=tmp_path / 'controller.log')]
    n = int(round(load_scenario(scenario).duration_s * 12000))
    try:
        # the probe must be matched with the estimator before the loop starts (volatile QoS)
        assert probe.wait_for_publishers({'estimator/speed': 1, 'estimator/rotor_flux': 1},
                                         timeout=30.0)
        procs.append(start('plant_node', '-p', sc, '-p', 'wait_for_subscribers:=3',
                           '-p', 'exit_when_done:=true', *extra, log=tmp_path / 'plant.log'))
        ok = probe.spin_until(lambda: all(n in d for d in (probe.speed, probe.truth,
                                                           probe.flux)), timeout=240.0)
        plant_code = procs[2].wait(timeout=30)
    finally:
        codes = stop(*procs)
        probe.close()
    logs = {p.stem: p.read_text() for p in tmp_path.glob('*.log')}
    assert ok, (len(probe.speed), len(probe.truth), logs)
    assert plant_code == 0 and codes[:2] == [0, 0], logs
    # the probe is not in the loop: a sample it missed while DDS was still matching its
    # readers is not a loop sample lost; compare what it saw, and it must see nearly all
    assert min(len(probe.speed), len(probe.truth), len(probe.flux)) > 0.9 * n
    return probe, n


def _common(probe, n, *dicts):
    keys = set(range(1, n + 1))
    for d in dicts:
        keys &= set(d)
    return np.array(sorted(keys))


def test_three_processes_match_imdrive_sim(tmp_path, short_scenario):
    probe, n = _run_three(tmp_path, short_scenario)
    ref = simulate(load_scenario(short_scenario), 'rdkf', 'sensorless')
    ks = _common(probe, n, probe.speed, probe.truth, probe.flux)
    w_ros = np.array([probe.speed[k] for k in ks])
    w_true = np.array([probe.truth[k] for k in ks])
    assert np.max(np.abs(w_ros - ref.w_est[ks - 1])) < 1e-9
    assert np.max(np.abs(w_true - ref.w_mech[ks - 1])) < 1e-9
    psi = np.array([probe.flux[k] for k in ks])
    assert np.max(np.abs(psi - ref.psi_est[ks - 1])) < 1e-12
    # and the speed tracks the step
    assert abs(probe.truth[n] - 40.0) < 2.0


def _log_s(text, marker):
    line = next(line for line in text.splitlines() if marker in line)
    return float(line.split('[')[2].split(']')[0])


# in-process delivery (the default), DDS between the three nodes, real time, and ten times
# real time: a pace no machine here keeps (a sample costs tens of us, the period is 8.3 us);
# and the switching inverter with dead time and drop (the scenario's plant.inverter)
SWITCHING = '\nplant:\n  inverter: {model: switching, dead_time_s: 2.0e-6, device_drop_v: 1.5}\n'

# a DC link on a low grid voltage (113 V at rest: the cascade's limit, 65 V, cuts the step)
# with dead time (the estimator's compensation scales with the measured bus)
DC_LINK = """
plant:
  inverter: {dead_time_s: 2.0e-6, device_drop_v: 1.5}
  dc_link: {supply: diode_bridge, grid_voltage_v: 80.0, noise_std_v: 0.5}
"""


@pytest.mark.parametrize('args', [(), ('--dds-loop',), ('--realtime',), ('--realtime', '10'),
                                  ('switching',), ('dc-link',)],
                         ids=['in-process', 'dds-loop', 'realtime', 'realtime-10x',
                              'switching-inverter', 'dc-link'])
def test_composed_stack_gives_the_same_numbers(tmp_path, short_scenario, args):
    if args in (('switching',), ('dc-link',)):
        extra = SWITCHING if args == ('switching',) else DC_LINK
        short_scenario.write_text(short_scenario.read_text() + extra)
        args = ()
    probe = Probe(topics=('speed', 'truth', 'currents'))
    sc = f'scenario:={short_scenario}'
    # four readers of the currents: estimator, controller, the probe's and its gate
    proc = start('imdrive-stack', '-p', f'plant:{sc}', '-p', f'estimator:{sc}',
                 '-p', f'controller:{sc}', '-p', 'plant:wait_for_subscribers:=4',
                 '-p', 'plant:exit_when_done:=true', '-p', 'plant:command_timeout_s:=30.0',
                 log=tmp_path / 'stack.log', args=args)
    duration = load_scenario(short_scenario).duration_s
    n = int(round(duration * 12000))
    try:
        assert probe.gate_when_matched(120.0)
        ok = probe.spin_until(lambda: n in probe.speed and n in probe.truth, 240.0)
        probe.spin_until(lambda: bool(probe.diag_values('plant')), 10.0)
        code = proc.wait(timeout=30)
    finally:
        stop(proc)
        probe.close()
    log = (tmp_path / 'stack.log').read_text()
    assert ok and code == 0, log
    kind, overrides = resolve_estimator(DEFAULT_ESTIMATOR)          # the stack's default
    ref = simulate(load_scenario(short_scenario), kind, 'sensorless',
                   estimator_overrides=overrides)
    ks = _common(probe, n, probe.speed)
    assert len(ks) > 0.9 * n
    w = np.array([probe.speed[k] for k in ks])
    assert np.max(np.abs(w - ref.w_est[ks - 1])) < 1e-9
    if args[:1] == ('--realtime',):
        factor = float(args[1]) if len(args) > 1 else 1.0
        wall = _log_s(log, 'scenario complete') - _log_s(log, 'starting')
        # paced: never faster than the wall clock at the factor
        assert wall >= 0.99 * duration / factor, log
        summary = next(line for line in log.splitlines() if 'deadline misses' in line)
        misses = int(summary.split('x: ')[1].split()[0])
        assert f'real time at {factor:g}x' in summary
        diag = probe.diag_values('plant')
        assert diag and 'deadline_misses' in diag[-1]
        if factor == 10:
            assert misses > 0 and 'rejected command' in log and '(deadline missed)' in log


def test_sensored_lockstep_matches_imdrive_sim(tmp_path, short_scenario):
    probe, n = _run_three(tmp_path, short_scenario, feedback='sensored')
    ref = simulate(load_scenario(short_scenario), 'rdkf', 'sensored')
    ks = _common(probe, n, probe.truth)
    w_true = np.array([probe.truth[k] for k in ks])
    assert np.max(np.abs(w_true - ref.w_mech[ks - 1])) < 1e-9


def test_free_running_holds_late_commands_and_counts_them(tmp_path, short_scenario):
    # the long command timeout as in the equality tests: a stall of the estimator or the
    # controller for over 1 s on a loaded machine (a CI run had one) turned the inverter off
    # and the machine coasted under its brake (22 rad/s at the end); the timeout is tested in
    # test_faults.py
    probe, n = _run_three(tmp_path, short_scenario,
                          extra=('-p', 'mode:=free_run', '-p', 'realtime_factor:=0.05',
                                 *LONG_TIMEOUT))
    diags = probe.diag_values('plant')
    assert diags and diags[-1]['mode'] == 'free_run'
    last = diags[-1]
    assert int(last['late_commands']) > 0, last               # counted, not hidden
    w_true = probe.truth[n]
    assert abs(w_true - 40.0) < 5.0, (w_true, last)          # still under control


def test_a_dc_link_drive_through_nodes_bag_and_replay(tmp_path, short_scenario):
    short_scenario.write_text(short_scenario.read_text() + DC_LINK)
    sc = load_scenario(short_scenario)
    ref = simulate(sc, 'rdkf', 'sensorless')
    n = len(ref.t_s)
    # the step runs into the limit of the measured bus
    assert np.max(np.abs(ref.u_cmd)) == pytest.approx(np.max(ref.u_dc_meas) / np.sqrt(3),
                                                      rel=0.05)
    demo = subprocess.run([str(executable('imdrive-demo')), '--scenario', str(short_scenario),
                           '--estimator', 'rdkf', '--out', str(tmp_path / 'demo'),
                           '--replay', 'rdkf'], capture_output=True, text=True, timeout=600)
    assert demo.returncode == 0, demo.stdout + demo.stderr
    doc = json.loads((tmp_path / 'demo' / 'ros_demo.json').read_text())
    assert doc['max_abs_difference_to_imdrive_sim_rad_s'] < 1e-9
    # the bag has the measured bus and the link's truth, every sample, as imdrive-sim has them
    bag_path = tmp_path / 'demo' / 'bag'
    bag = read_bag(bag_path)
    bus = decode_vector3_stamped(bag.topics['/plant/dc_bus'].payloads)
    truth = decode_vector3_stamped(bag.topics['/plant/truth/dc_bus'].payloads)
    assert len(bus.t) == n + 1
    assert np.max(np.abs(bus.values[1:, 0] - ref.u_dc_meas)) < 1e-9
    assert len(truth.t) > 0 and np.all(np.isfinite(truth.values))
    # the replay feeds the recorded bus to the compensation: the live estimate again; without
    # it, the compensation's dead-time part is that of 325 V and the estimate differs
    d = load_replay(bag_path, cache=False)
    voltage = sc.voltage_input()
    runs = replay(d, lambda kind: sc.estimator_config(kind), [EstimatorSpec('rdkf', 'rdkf', {})],
                  voltage=voltage)
    assert np.max(np.abs(runs['rdkf'].w_mech[1:] - ref.w_est)) < 1e-9
    blind = replay(dataclasses.replace(d, u_dc=None), lambda kind: sc.estimator_config(kind),
                   [EstimatorSpec('rdkf', 'rdkf', {})], voltage=voltage)
    assert np.max(np.abs(blind['rdkf'].w_mech[1:] - ref.w_est)) > 1e-3
