"""
The ``estimator`` node (executable ``estimator_node``): RDKF + TLS with its R_s law by default.

Takes ``plant/phase_currents`` and the voltage of the same sample, runs the core estimator
(``step(u_k, i_{k+1})``) and publishes ``estimator/speed``, ``estimator/rotor_flux``
and ``estimator/stator_current`` stamped with that sample. The first sample it sees (at start or
after a restart mid-run) initialises it (eq. (19)); joining a loop already running (first sample
k > 0) it starts with a flying start (``core.estimation.flying_start``: a speed search over a
bank of estimators) because a machine turning at speed is outside the basin of a start from
rest. Live parameter changes are validated through the core configuration and applied between
samples. The voltage (``voltage_input``) is what a drive without voltage sensors knows: the
command the inverter took (``plant/applied_voltage``, zero with its gates off) through the
dead-time and device-drop compensation designed on the scenario's inverter, as the paper feeds
its filter "the supplied voltages computed by the controller"; or, for a drive that senses it,
the terminal voltage (``plant/terminal_voltage``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from .lifecycle import DriveNode
from .messaging import (diagnostic, log_events, qos_profile, refresh_readers, SamplePublisher,
                        stamp_of, subscribe_drive_reset, subscribe_values, wall_timer)
from .params import node_usage
from .spin import spin_nodes
from ..config import estimator_config_of, node_parameters, voltage_input
from ..core.drive.motor import electromagnetic_torque
from ..core.drive.sensors import phase_currents_to_ab
from ..core.estimation.estimator_config import EstimatorConfig
from ..core.estimation.flying_start import candidate_speeds
from ..core.estimator_params import config_from_values
from ..core.param_specs import ESTIMATOR
from ..core.protocol import EstimatorLoop, FlyingStartSettings, VoltageInput
from ..wire import topics as T
from ..wire.stamps import sample_of_ns, stamp_ns

__all__ = ['EstimatorNode', 'EstimatorRun', 'base_config', 'main', 'usage']


def base_config(name: str, speed_law: str, scenario: str, T_s: float) -> EstimatorConfig:
    """
    Estimator design of the scenario (or the defaults) for a kind or a shipped preset.

    A preset (``config/presets/NAME.yaml``, e.g. ``ekf-tuned``) is its kind with its values
    over the scenario's; the live parameters start from them.
    """
    return estimator_config_of(name, scenario).replace(speed_law=speed_law, T_s=T_s)


@dataclass
class EstimatorRun:
    """What ``configure`` made of the structural parameters (dropped at ``cleanup``)."""

    T_s: float = 0.0
    base: EstimatorConfig | None = None     # the design the live values change
    config: EstimatorConfig | None = None
    flying: FlyingStartSettings | None = None
    voltage: VoltageInput | None = None
    loop: EstimatorLoop | None = None
    k_t: float = 0.0
    pub_speed: SamplePublisher | None = None
    pub_flux: SamplePublisher | None = None
    pub_cur: SamplePublisher | None = None
    pub_diag: Any = None


class EstimatorNode(DriveNode):
    """
    Adapter: messages <-> :class:`~imdrive_sensorless.core.protocol.EstimatorLoop`; a managed node.

    Inactive, it neither estimates nor publishes; ``activate`` starts a fresh estimator that
    joins the loop as a restarted process would (a flying start mid-run).
    """

    TABLE = ESTIMATOR

    def __init__(self) -> None:
        phase_currents_to_ab(0.0, 0.0)        # a kernel: compiled (or loaded) now, not in the loop
        super().__init__('estimator')

    def check_structural(self, v: dict) -> None:
        """Refuse a kind, speed law, scenario or flying start that makes no estimator."""
        base_config(v['kind'], v['speed_law'], v['scenario'], v['sample_period_s'])
        voltage_input(v['voltage_input'], v['scenario'])
        candidate_speeds(v['flying_start_speed_max'], v['flying_start_speed_step'])

    def live_config(self, values: dict) -> EstimatorConfig:
        """Return the estimator configuration of the live values (``ValueError`` naming it)."""
        return config_from_values(self.run.base, values)

    def build(self, v: dict) -> None:
        """Build the estimator design, its parameters, topics and timers (configure)."""
        run = self.run = EstimatorRun()
        run.T_s = v['sample_period_s']
        run.base = base_config(v['kind'], v['speed_law'], v['scenario'], run.T_s)
        run.config = self.declare_live(run.base)
        run.flying = FlyingStartSettings(v['flying_start'], v['flying_start_window'],
                                         v['flying_start_speed_max'],
                                         v['flying_start_speed_step'])
        run.voltage = voltage_input(v['voltage_input'], v['scenario'])
        run.loop = EstimatorLoop(run.config, run.flying, voltage=run.voltage)
        run.k_t = run.config.motor.k_t
        run.pub_speed = SamplePublisher(self, T.ESTIMATED_SPEED)
        run.pub_flux = SamplePublisher(self, T.ESTIMATED_FLUX)
        run.pub_cur = SamplePublisher(self, T.ESTIMATED_CURRENT)
        refresh_readers(self, (run.pub_speed, run.pub_flux, run.pub_cur))
        run.pub_diag = self.create_publisher(DiagnosticArray, T.DIAGNOSTICS.name,
                                             qos_profile(T.DIAGNOSTICS.qos))
        subscribe_values(self, T.PHASE_CURRENTS, self._on_current)
        voltage_topic = T.TERMINAL_VOLTAGE if run.voltage.sensed else T.APPLIED_VOLTAGE
        subscribe_values(self, voltage_topic,
                         self._on_voltage)
        if run.voltage.needs_bus:
            subscribe_values(self, T.DC_BUS, self._on_bus)
        subscribe_drive_reset(self, run.T_s, lambda k: run.loop.request_reset(k))
        wall_timer(self, 1.0, self._diagnostics)
        preset = '' if v['kind'] == run.config.kind else f' (preset {v["kind"]})'
        fed = 'sensed terminal voltage' if run.voltage.sensed else \
            f'command, compensated on {run.voltage.error_voltage:g} V per phase' + \
            (' scaled by the measured bus' if run.voltage.needs_bus else '')
        self.get_logger().info(f'estimator configured: {run.config.kind} + '
                               f'{run.config.speed_law}{preset}; voltage: {fed}')

    def activate(self) -> None:
        """Start a fresh estimator: its first sample starts it (eq. (19) or a flying start)."""
        if self.run.loop.k is not None:
            run = self.run
            run.loop = EstimatorLoop(run.config, run.flying, voltage=run.voltage)

    def _on_current(self, t_ns: int, i_a: float, i_b: float, _i_c: float) -> None:
        self._take(sample_of_ns(t_ns, self.run.T_s), 'i', phase_currents_to_ab(i_a, i_b))

    def _on_voltage(self, t_ns: int, u_a: float, u_b: float, _z: float) -> None:
        self._take(sample_of_ns(t_ns, self.run.T_s), 'u', complex(u_a, u_b))

    def _on_bus(self, t_ns: int, u_dc: float, _y: float, _z: float) -> None:
        self._take(sample_of_ns(t_ns, self.run.T_s), 'dc', u_dc)

    def _take(self, k: int, key: str, value: complex) -> None:
        if not self.active:
            return
        staged = self.params.take()
        if staged is not None:
            self.run.loop.reconfigure(staged)
            self.run.config = staged
        out = self.run.loop.put(k, key, value)
        if self.run.loop.log.events:
            log_events(self, self.run.loop.log)
        if out is not None:
            self._publish(*out)

    def _publish(self, k: int, est) -> None:
        t = stamp_ns(k, self.run.T_s)
        if est is None:                                     # the initial state, eq. (19)
            psi, i_hat = self.run.loop.initial(0j)
            w_mech, theta, torque = 0.0, 0.0, 0.0
        else:
            psi, i_hat, w_mech, theta = est.psi_r_ab, est.i_s_ab, est.w_mech, est.theta_psi
            torque = electromagnetic_torque(self.run.k_t, i_hat, psi)
        if self.run.pub_speed.read:
            searching = 1.0 if self.run.loop.searching else 0.0
            self.run.pub_speed.send(t, (theta, searching), (w_mech, 0.0), (torque, 0.0))
        if self.run.pub_flux.read:
            self.run.pub_flux.send(t, psi.real, psi.imag, abs(psi))
        if self.run.pub_cur.read:
            self.run.pub_cur.send(t, i_hat.real, i_hat.imag, 0.0)
        if self.tap is not None:
            self.tap.estimate(k, w_mech, psi, self.run.loop.diverged)

    def _diagnostics(self) -> None:
        loop = self.run.loop
        loop.log.period()
        log_events(self, loop.log)
        e = loop.last
        h = loop.health
        if not self.active:
            level, msg = DiagnosticStatus.OK, 'inactive: not estimating'
        elif loop.diverged:
            level, msg = DiagnosticStatus.ERROR, 'diverged: recovering with a flying start'
        elif loop.search is not None:
            level, msg = DiagnosticStatus.WARN, 'flying start: searching the speed'
        elif loop.k is None:
            level, msg = DiagnosticStatus.OK, 'waiting for data'
        else:
            level, msg = DiagnosticStatus.OK, 'running'
        rejected = loop.log.counts
        self.run.pub_diag.publish(diagnostic(
            self, stamp_of(loop.k or 0, self.run.T_s), level, msg,
            {'kind': self.run.config.kind, 'sample': loop.k,
             'nis_window_mean': f'{h.nis_mean:.4g}',
             'rejected_samples': h.rejected_count, 'diverged': loop.diverged,
             'rejected_stamps': ' '.join(f'{r}={n}' for r, n in sorted(rejected.items()))
             or 'none',
             'flying_starts': loop.searches, 'failed_flying_starts': loop.failed_searches,
             'recoveries': loop.recoveries,
             'resets': h.reset_count, 'adapting': e.adapting if e is not None else False,
             'speed_mech_rad_s': f'{e.w_mech:.4f}' if e is not None else 'n/a'}))


def main(args=None) -> None:
    """Entry point of ``ros2 run imdrive_sensorless estimator_node``."""
    raise SystemExit(spin_nodes([EstimatorNode], args, usage=usage()))


def usage() -> str:
    """``estimator_node --help``."""
    return node_usage('estimator_node', __doc__, node_parameters('estimator'))


if __name__ == '__main__':
    main()
