"""Three node processes in lockstep over real DDS give the numbers of imdrive-sim."""

from imdrive_sensorless.config import load_scenario, resolve_estimator
from imdrive_sensorless.core.param_specs import DEFAULT_ESTIMATOR
from imdrive_sensorless.core.sim.closed_loop import simulate
import numpy as np
import pytest

from ros_harness import Probe, start, stop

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


@pytest.mark.parametrize('args', [(), ('--dds-loop',), ('--realtime',), ('--realtime', '10'),
                                  ('switching',)],
                         ids=['in-process', 'dds-loop', 'realtime', 'realtime-10x',
                              'switching-inverter'])
def test_composed_stack_gives_the_same_numbers(tmp_path, short_scenario, args):
    if args == ('switching',):
        short_scenario.write_text(short_scenario.read_text() + SWITCHING)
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
