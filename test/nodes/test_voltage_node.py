"""``estimator_node``'s voltage input over real DDS: the compensated command or the sensed one."""

import math

from geometry_msgs.msg import Vector3Stamped
from imdrive_sensorless.core.estimation.factory import make_estimator
from imdrive_sensorless.core.sim.closed_loop import simulate
from imdrive_sensorless.core.sim.scenario import Scenario
from imdrive_sensorless.nodes.messaging import LOOP_QOS, stamp_of, vector3
import numpy as np
import pytest
from ros_harness import Probe, start, stop, T_S
import yaml

N = 3000
REAL = """
plant:
  inverter: {dead_time_s: 2.0e-6, device_drop_v: 1.5}
estimator:
  overrides: {q_flux: 2.0e-2}
  compensation: {dead_time_s: 1.6e-6, device_drop_v: 1.2}
"""


@pytest.mark.parametrize('voltage', ['command', 'applied'])
def test_the_node_estimates_from_the_voltage_it_is_told(tmp_path, short_step_yaml, voltage):
    data = {**yaml.safe_load(short_step_yaml), **yaml.safe_load(REAL)}
    path = tmp_path / 'real.yaml'
    path.write_text(yaml.safe_dump(data))
    sc = Scenario.from_mapping(data, where='real')
    res = simulate(sc, 'rdkf', 'sensorless')
    i0 = res.sample0[0]
    i = np.concatenate([[i0], res.i_meas[:N - 1]])          # the current of sample k
    took = np.concatenate([[0j], res.u_cmd[:N - 1]])        # plant/applied_voltage of k
    term = np.concatenate([[0j], res.u_applied[:N - 1]])    # plant/terminal_voltage of k
    # what the node must feed its estimator, and what it must not read
    fed = sc.voltage_input() if voltage == 'command' else \
        sc.voltage_input()._replace(sensed=True)
    u_e = fed.estimate_series((took if voltage == 'command' else term)[1:], i[:-1])
    ref = make_estimator(sc.estimator_config('rdkf')).run(u_e, i[1:], i0=i0)
    probe = Probe('voltage_probe', topics=('speed',))
    pubs = {name: probe.node.create_publisher(Vector3Stamped, f'plant/{name}', LOOP_QOS)
            for name in ('phase_currents', 'applied_voltage', 'terminal_voltage')}
    proc = start('estimator_node', '-p', f'scenario:={path}', '-p', 'kind:=rdkf', '-p',
                 f'voltage_input:={voltage}', log=tmp_path / 'estimator.log')
    try:
        assert probe.spin_until(lambda: pubs['phase_currents'].get_subscription_count() >= 1
                                and probe.node.count_publishers('estimator/speed') >= 1, 30.0)
        probe.spin_until(lambda: False, 0.5)
        for k in range(N):
            st = stamp_of(k, T_S)
            i_a, i_b = i[k].real, -0.5 * i[k].real + math.sqrt(3) / 2 * i[k].imag
            pubs['phase_currents'].publish(vector3(st, 'stator_abc', i_a, i_b, -i_a - i_b))
            for name, u in (('applied_voltage', took[k]), ('terminal_voltage', term[k])):
                pubs[name].publish(vector3(st, 'stator_ab', u.real, u.imag, 0.0))
            if k % 500 == 0:
                probe.ex.spin_once(timeout_sec=0.0)
        assert probe.spin_until(lambda: N - 1 in probe.speed, 60.0)
    finally:
        stop(proc)
        probe.close()
    assert f'voltage: {"command, compensated on 7.44 V" if voltage == "command" else "sensed"}' \
        in (tmp_path / 'estimator.log').read_text()
    ks = np.array(sorted(k for k in probe.speed if 0 < k < N))
    assert len(ks) > 0.5 * N
    w = np.array([probe.speed[k] for k in ks])
    assert np.max(np.abs(w - ref.w_mech[ks - 1])) < 1e-9
