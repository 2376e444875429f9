"""
The ``controller`` node (executable ``controller_node``): the PI cascade.

For sample k it needs ``plant/phase_currents`` and the feedback of the same sample: the
estimator's ``estimator/speed`` and ``estimator/rotor_flux`` (sensorless), or ``plant/encoder``
(sensored, with a current-model flux); then it publishes ``controller/voltage_command``
stamped k. The speed reference is the scenario's profile, or ``speed_reference_rad_s``; the
latest ``controller/speed_reference`` message, when one came, overrides both. It also reads
``plant/applied_voltage``: when sample k reports a voltage other than the command sent for k-1,
the plant did not apply that command and its PI step is undone (counted).
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from ._common import (declare_params, diagnostic, guarded, LOOP_QOS, ParamSpec,
                      ParamValidator, sample_of_ns, SampleSync, spin_nodes, stamp_ns, stamp_of,
                      subscribe_values, V3_AB)
from ..config import load_scenario
from ..core.controller import ControllerConfig, CurrentModelFlux, PICascade
from ..core.sensors import phase_currents_to_ab

STRUCTURAL = [
    ParamSpec('scenario', '', 'Scenario: speed profile, controller overrides, nominal motor',
              read_only=True),
    ParamSpec('feedback', 'sensorless', "'sensorless' (estimator) or 'sensored' (encoder)",
              read_only=True),
    ParamSpec('sample_period_s', 1.0 / 12000.0, 'Control period (s)', 1e-5, 1e-2,
              read_only=True),
]
_LIVE = [
    ('speed_reference_rad_s', None, 'Speed reference without a scenario (mechanical rad/s)',
     -500.0, 500.0),
    ('current_bandwidth_hz', 'current_bandwidth_hz', 'Current-loop bandwidth (Hz)', 1.0, 2000.0),
    ('flux_bandwidth_hz', 'flux_bandwidth_hz', 'Flux-loop bandwidth (Hz)', 0.1, 500.0),
    ('speed_bandwidth_hz', 'speed_bandwidth_hz', 'Speed-loop bandwidth (Hz)', 0.1, 500.0),
    ('flux_reference_wb', 'flux_reference_wb', 'Rotor-flux reference (Wb)', 0.01, 2.0),
    ('current_limit_a', 'i_max_a', 'Stator current vector limit (A, peak)', 0.1, 100.0),
    ('anti_windup', 'anti_windup', 'Back-calculation anti-windup on the speed loop', None, None),
    ('decoupling', 'decoupling', 'Decoupling feed-forward of the current loops', None, None),
]


def controller_config(base: ControllerConfig, values: dict) -> ControllerConfig:
    """Core configuration of the parameter values (raises ``ValueError`` naming the field)."""
    return base.replace(**{field: values[name] for name, field, *_ in _LIVE
                           if field is not None and name in values})


class ControllerNode(Node):
    """Adapter: messages <-> :class:`~imdrive_sensorless.core.controller.PICascade`."""

    def __init__(self) -> None:
        super().__init__('controller')
        v = declare_params(self, STRUCTURAL)
        if v['feedback'] not in ('sensorless', 'sensored'):
            raise ValueError(f"parameter feedback must be 'sensorless' or 'sensored', got "
                             f"{v['feedback']!r}")
        self.T_s = v['sample_period_s']
        self.scenario = load_scenario(v['scenario']) if v['scenario'] else None
        if self.scenario:
            base = self.scenario.controller_config(v['feedback'])
        else:
            base = ControllerConfig(feedback=v['feedback'])
        base = base.replace(T_s=self.T_s)
        specs = [ParamSpec(name, 0.0 if field is None else getattr(base, field), desc, lo, hi)
                 for name, field, desc, lo, hi in _LIVE]
        values = declare_params(self, specs)
        self.config = controller_config(base, values)
        self._base = base
        self.params = ParamValidator(self, specs, values,
                                     lambda vals: (controller_config(self._base, vals), vals))
        self.values = values
        self.core = PICascade(self.config)
        self.sensored = v['feedback'] == 'sensored'
        self.flux_model = CurrentModelFlux(self.config.motor, self.T_s)
        self.topic_reference: float | None = None
        self.sync = SampleSync(('i', 'ua', 'enc') if v['feedback'] == 'sensored'
                               else ('i', 'ua', 'w', 'psi'))
        self.limited_count = 0
        self.samples = 0
        self.latest_current = -1      # newest sample whose currents arrived
        self.skipped = 0              # samples the plant had already left when complete
        self.unapplied = 0            # commands the plant did not apply (PI step undone)
        self._sent: tuple[int, complex, list] | None = None   # (k, command, PI state before)
        self.pub_u = self.create_publisher(Vector3Stamped, 'controller/voltage_command',
                                           LOOP_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        subscribe_values(self, Vector3Stamped, 'plant/phase_currents', self._on_current,
                         LOOP_QOS)
        subscribe_values(self, Vector3Stamped, 'plant/applied_voltage', self._on_applied,
                         LOOP_QOS)
        if self.sensored:
            subscribe_values(self, JointState, 'plant/encoder', self._on_encoder, LOOP_QOS)
        else:
            subscribe_values(self, JointState, 'estimator/speed', self._on_speed, LOOP_QOS)
            subscribe_values(self, Vector3Stamped, 'estimator/rotor_flux', self._on_flux,
                             LOOP_QOS)
        self.create_subscription(Float64, 'controller/speed_reference',
                                 guarded(self, self._on_reference), 10)
        self.create_timer(1.0, guarded(self, self._diagnostics))
        self.get_logger().info(f'controller up: {v["feedback"]}, scenario '
                               f'{v["scenario"] or "(none)"}')

    def _on_current(self, t_ns: int, i_a: float, i_b: float, _i_c: float) -> None:
        self._put(t_ns, 'i', phase_currents_to_ab(i_a, i_b))

    def _on_applied(self, t_ns: int, u_a: float, u_b: float, _z: float) -> None:
        self._put(t_ns, 'ua', complex(u_a, u_b))

    def _on_speed(self, t_ns: int, _position, velocity, _effort) -> None:
        self._put(t_ns, 'w', velocity[0])

    def _on_flux(self, t_ns: int, x: float, y: float, _z: float) -> None:
        self._put(t_ns, 'psi', complex(x, y))

    def _on_encoder(self, t_ns: int, _position, velocity, _effort) -> None:
        self._put(t_ns, 'enc', velocity[0])

    def _put(self, t_ns: int, key: str, value) -> None:
        k = sample_of_ns(t_ns, self.T_s)
        if key == 'i':
            self.latest_current = max(self.latest_current, k)
        slot = self.sync.put(k, key, value)
        if slot is not None:
            self._control(k, slot)

    def _on_reference(self, msg: Float64) -> None:
        self.topic_reference = float(msg.data)

    def _reference(self, t: float) -> float:
        if self.topic_reference is not None:
            return self.topic_reference
        if self.scenario is not None:
            return self.scenario.speed_reference(t)
        return self.values['speed_reference_rad_s']

    def _undo_unapplied(self, k: int, u_applied: complex) -> None:
        # sample k reports the voltage applied over (k-1, k]: if that is not the command sent
        # for k-1, the plant did not take it (its watchdog stepped on with the inverter off
        # while the command was in flight, or before the plant subscribed to a restarted
        # controller); the PI step of k-1 then acted on nothing, and it is undone, so the
        # integrators do not wind up against an undriven plant
        sent = self._sent
        if sent is not None and sent[0] == k - 1 and u_applied != sent[1]:
            self.core.state = sent[2]
            self.unapplied += 1
        self._sent = None

    def _control(self, k: int, slot: dict) -> None:
        self._undo_unapplied(k, slot['ua'])
        if k < self.latest_current:
            # the plant has moved on (its watchdog stepped with the inverter off while this
            # sample waited for its estimate, e.g. after a restart): a command for it would be
            # ignored, and running the PI on it would wind the loops up against a plant that
            # was not driven. Only the newest sample is controlled. (In lockstep the next
            # currents come only after this command, so this never skips there.)
            self.skipped += 1
            return
        staged = self.params.take()
        if staged is not None:
            self.config, self.values = staged
            self.core.reconfigure(self.config)
        i = slot['i']
        if self.sensored:
            w_fb, psi_fb = slot['enc'], self.flux_model.psi
        else:
            w_fb, psi_fb = slot['w'], slot['psi']
        before = list(self.core.state)
        u = self.core.step(self._reference(k * self.T_s), w_fb, psi_fb, i)
        self._sent = (k, u, before)
        if self.sensored:
            self.flux_model.step(i, slot['enc'])
        self.samples += 1
        self.limited_count += bool(self.core.limited)
        self.pub_u.publish(V3_AB.encode(stamp_ns(k, self.T_s), u.real, u.imag, 0.0))

    def _diagnostics(self) -> None:
        frac = self.limited_count / max(self.samples, 1)
        level = DiagnosticStatus.WARN if frac > 0.5 else DiagnosticStatus.OK
        self.pub_diag.publish(diagnostic(
            stamp_of(0, self.T_s), 'controller', 'imdrive_sensorless/controller', level,
            'current limit most of the time' if frac > 0.5 else 'running',
            {'samples': self.samples, 'current_limited_fraction': f'{frac:.4f}',
             'skipped_stale_samples': self.skipped, 'unapplied_commands': self.unapplied,
             'i_d_ref_a': f'{self.core.i_d_ref:.3f}', 'i_q_ref_a': f'{self.core.i_q_ref:.3f}'}))
        self.limited_count = self.samples = 0


def main(args=None) -> None:
    """Entry point of ``ros2 run imdrive_sensorless controller_node``."""
    raise SystemExit(spin_nodes([ControllerNode], args))


if __name__ == '__main__':
    main()
