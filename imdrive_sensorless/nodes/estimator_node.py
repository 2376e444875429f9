"""
The ``estimator`` node (executable ``estimator_node``): RDKF + TLS by default.

Takes ``plant/phase_currents`` and ``plant/applied_voltage`` of the same sample, runs the core
estimator (``step(u_k, i_{k+1})``) and publishes ``estimator/speed``, ``estimator/rotor_flux``
and ``estimator/stator_current`` stamped with that sample. The first sample it sees (at start or
after a restart mid-run) initialises it (eq. (19)); joining a loop already running (first sample
k > 0) it starts with a flying start (``core.flying_start``: a speed search over a bank of
estimators) because a machine turning at speed is outside the basin of a start from rest. Live
parameter changes are validated through the core configuration and applied between samples.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ._common import (declare_params, diagnostic, guarded, LOOP_QOS, ParamSpec,
                      ParamValidator, refresh_readers, sample_of_ns, SamplePublisher, SampleSync,
                      spin_nodes, stamp_ns, stamp_of, subscribe_values, V3_AB)
from ..bag.cdr import JointStateCodec
from ..config import load_scenario
from ..core.estimator_config import EstimatorConfig
from ..core.estimator_params import config_from_values, LIVE, live_default
from ..core.estimators import make_estimator
from ..core.flying_start import candidate_speeds, FlyingStart
from ..core.params import UncertaintyBox
from ..core.sensors import phase_currents_to_ab

STRUCTURAL = [
    ParamSpec('kind', 'rdkf', "Estimator: 'rdkf', 'dkf', 'ekf' or 'mras'", read_only=True),
    ParamSpec('speed_law', 'tls', "Speed law of rdkf/dkf: 'tls' or 'rls'", read_only=True),
    ParamSpec('scenario', '', 'Scenario whose estimator design (deviations, overrides) to use',
              read_only=True),
    ParamSpec('sample_period_s', 1.0 / 12000.0, 'Estimation period (s)', 1e-5, 1e-2,
              read_only=True),
    ParamSpec('flying_start', True, 'Joining a running loop (first sample > 0): search the '
              'speed before estimating (not for mras)', read_only=True),
    ParamSpec('flying_start_window', 600, 'Flying start: samples the search lasts', 1, 120000,
              read_only=True),
    ParamSpec('flying_start_speed_max', 150.0, 'Flying start: candidates span +- this '
              'mechanical speed (rad/s)', 1.0, 1e4, read_only=True),
    ParamSpec('flying_start_speed_step', 15.0, 'Flying start: candidate spacing (rad/s)', 0.1,
              1e4, read_only=True),
]


def base_config(kind: str, speed_law: str, scenario: str, T_s: float) -> EstimatorConfig:
    """Estimator design of the scenario (or the defaults) for this kind."""
    if scenario:
        cfg = load_scenario(scenario).estimator_config(kind)
    else:
        cfg = EstimatorConfig(kind=kind)
    return cfg.replace(speed_law=speed_law, T_s=T_s)


class EstimatorNode(Node):
    """Adapter: messages <-> the core estimator (``make_estimator``)."""

    def __init__(self) -> None:
        super().__init__('estimator')
        v = declare_params(self, STRUCTURAL)
        self.T_s = v['sample_period_s']
        self.structural = v
        base = base_config(v['kind'], v['speed_law'], v['scenario'], self.T_s)
        specs = [ParamSpec(name, live_default(base, path), desc, lo, hi)
                 for name, path, desc, lo, hi in LIVE]
        values = declare_params(self, specs)
        self.config = config_from_values(base, values)      # a bad file value fails here
        self._base = base
        self.params = ParamValidator(self, specs, values,
                                     lambda vals: config_from_values(self._base, vals))
        self.core = make_estimator(self.config)
        self.search: FlyingStart | None = None
        self.k = None
        self.sync = SampleSync(('i', 'u'))
        self.last = None
        self.pub_speed = SamplePublisher(self, JointState, 'estimator/speed', LOOP_QOS)
        self.pub_flux = SamplePublisher(self, Vector3Stamped, 'estimator/rotor_flux', LOOP_QOS)
        self.pub_cur = SamplePublisher(self, Vector3Stamped, 'estimator/stator_current',
                                       LOOP_QOS)
        refresh_readers(self, (self.pub_speed, self.pub_flux, self.pub_cur))
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._speed = JointStateCodec('', ['rotor'])
        subscribe_values(self, Vector3Stamped, 'plant/phase_currents', self._on_current,
                         LOOP_QOS)
        subscribe_values(self, Vector3Stamped, 'plant/applied_voltage', self._on_voltage,
                         LOOP_QOS)
        self.create_timer(1.0, guarded(self, self._diagnostics))
        self.get_logger().info(f'estimator up: {self.config.kind} + {self.config.speed_law}')

    def _on_current(self, t_ns: int, i_a: float, i_b: float, _i_c: float) -> None:
        k = sample_of_ns(t_ns, self.T_s)
        slot = self.sync.put(k, 'i', phase_currents_to_ab(i_a, i_b))
        if slot is not None:
            self._estimate(k, slot)

    def _on_voltage(self, t_ns: int, u_a: float, u_b: float, _z: float) -> None:
        k = sample_of_ns(t_ns, self.T_s)
        slot = self.sync.put(k, 'u', complex(u_a, u_b))
        if slot is not None:
            self._estimate(k, slot)

    def _estimate(self, k: int, slot: dict) -> None:
        i, u = slot['i'], slot['u']
        staged = self.params.take() if self.search is None else None   # after a search
        if staged is not None:
            self.core.reconfigure(staged)
            self.config = staged
        if self.k is None:                                  # first sample: initialise
            self.core.reset(i)
            self._maybe_fly(k, i)
            est = None
        elif self.search is not None:
            est = self.search.step(u, i)
            if self.search.done:
                self.core, self.search = self.search.chosen, None
                self.get_logger().info(f'flying start done at sample {k}: '
                                       f'{est.w_mech:.2f} rad/s')
        else:
            est = self.core.step(u, i)
        self.k = k
        self._publish(k, est, i)

    def _maybe_fly(self, k: int, i: complex) -> None:
        v = self.structural
        if k == 0 or not v['flying_start'] or self.config.kind == 'mras':
            return
        speeds = candidate_speeds(v['flying_start_speed_max'], v['flying_start_speed_step'])
        self.search = FlyingStart(self.config, i, speeds, v['flying_start_window'])
        self.get_logger().info(f'joined a running loop at sample {k}: flying start over '
                               f'{len(speeds)} candidate speeds')

    def _publish(self, k: int, est, i: complex) -> None:
        t = stamp_ns(k, self.T_s)
        if est is None:                                     # the initial state, eq. (19)
            core = self.core
            psi = getattr(core, 'xp', 0j)
            i_hat = getattr(core, 'xi', i)
            w_mech, theta, torque = 0.0, 0.0, 0.0
        else:
            psi, i_hat, w_mech, theta = est.psi_r_ab, est.i_s_ab, est.w_mech, est.theta_psi
            torque = self.config.motor.k_t * (psi.real * i_hat.imag - psi.imag * i_hat.real)
            self.last = est
        if self.pub_speed.read:
            self.pub_speed.publish(self._speed.encode(t, (theta,), (w_mech,), (torque,)))
        if self.pub_flux.read:
            self.pub_flux.publish(V3_AB.encode(t, psi.real, psi.imag, abs(psi)))
        if self.pub_cur.read:
            self.pub_cur.publish(V3_AB.encode(t, i_hat.real, i_hat.imag, 0.0))

    def _diagnostics(self) -> None:
        e = self.last
        h = self.core.health
        level = DiagnosticStatus.ERROR if h.diverged else DiagnosticStatus.OK
        self.pub_diag.publish(diagnostic(
            stamp_of(self.k or 0, self.T_s), 'estimator', 'imdrive_sensorless/estimator', level,
            'diverged' if h.diverged else ('running' if e is not None else 'waiting for data'),
            {'kind': self.config.kind, 'sample': self.k, 'nis_window_mean': f'{h.nis_mean:.4g}',
             'rejected_samples': h.rejected_count, 'diverged': h.diverged,
             'resets': h.reset_count, 'adapting': e.adapting if e is not None else False,
             'speed_mech_rad_s': f'{e.w_mech:.4f}' if e is not None else 'n/a'}))


def main(args=None) -> None:
    """Entry point of ``ros2 run imdrive_sensorless estimator_node``."""
    raise SystemExit(spin_nodes([EstimatorNode], args))


if __name__ == '__main__':
    main()


__all__ = ['EstimatorNode', 'config_from_values', 'base_config', 'UncertaintyBox']
