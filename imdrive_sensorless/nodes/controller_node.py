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
from std_msgs.msg import Float64

from .lifecycle import DriveNode
from .messaging import (diagnostic, log_events, NewestValue, qos_profile, SamplePublisher,
                        stamp_of, subscribe_drive_reset, subscribe_values, wall_timer)
from .params import node_usage
from .spin import spin_nodes
from ..config import load_scenario
from ..core.control.controller import ControllerConfig
from ..core.drive.sensors import phase_currents_to_ab
from ..core.param_specs import apply_values, CONTROLLER, documented
from ..core.protocol import ControllerLoop
from ..wire import topics as T
from ..wire.stamps import sample_of_ns, stamp_ns


def controller_config(base: ControllerConfig, values: dict) -> ControllerConfig:
    """Core configuration of the parameter values (raises ``ValueError`` naming the field)."""
    return apply_values(base, CONTROLLER, values)


class ControllerNode(DriveNode):
    """
    Adapter: messages <-> :class:`~..core.protocol.ControllerLoop`; a managed node.

    Inactive, it sends no command (its ``transition_event`` tells the plant, which turns the
    inverter off); ``activate`` starts a fresh cascade that joins the loop as a restarted
    process would.
    """

    TABLE = CONTROLLER

    def __init__(self) -> None:
        phase_currents_to_ab(0.0, 0.0)        # a kernel: compiled (or loaded) now, not in the loop
        super().__init__('controller')
        self._reference: NewestValue | None = None

    def check_structural(self, v: dict) -> None:
        """Refuse an unknown feedback or scenario."""
        if v['feedback'] not in ('sensorless', 'sensored'):
            raise ValueError(f"parameter feedback must be 'sensorless' or 'sensored', got "
                             f"{v['feedback']!r}")
        if v['scenario']:
            load_scenario(v['scenario'])

    def live_config(self, values: dict) -> tuple[ControllerConfig, dict]:
        """Return the cascade's configuration of the live values (``ValueError`` naming it)."""
        return controller_config(self._base, values), values

    def build(self, v: dict) -> None:
        """Build the cascade's design, parameters, topics, reference reader, timers (configure)."""
        self.T_s = v['sample_period_s']
        self.scenario = load_scenario(v['scenario']) if v['scenario'] else None
        if self.scenario:
            base = self.scenario.controller_config(v['feedback'])
        else:
            base = ControllerConfig(feedback=v['feedback'])
        self._base = base.replace(T_s=self.T_s)
        self.config, self.values = self.declare_live(self._base)
        self._sensored = v['feedback'] == 'sensored'
        self._reference_limit = next(s.hi for s in CONTROLLER
                                     if s.name == 'speed_reference_rad_s')
        self.loop = self._new_loop()
        self.pub_u = SamplePublisher(self, T.VOLTAGE_COMMAND)      # sent whoever reads it
        self.pub_diag = self.create_publisher(DiagnosticArray, T.DIAGNOSTICS.name,
                                              qos_profile(T.DIAGNOSTICS.qos))
        subscribe_values(self, T.PHASE_CURRENTS, self._on_current)
        subscribe_values(self, T.APPLIED_VOLTAGE, self._on_applied)
        if self._sensored:
            subscribe_values(self, T.ENCODER, self._on_encoder)
        else:
            subscribe_values(self, T.ESTIMATED_SPEED, self._on_speed)
            subscribe_values(self, T.ESTIMATED_FLUX, self._on_flux)
        # the reference is not part of the loop: read in a DDS participant of its own (a
        # burst of references must not share the loop's transport queue; docs/nodes.md, "the
        # speed reference"), the newest handed to the loop at the next sample
        self._reference = NewestValue(self, T.SPEED_REFERENCE, Float64,
                                      lambda msg: float(msg.data))
        subscribe_drive_reset(self, self.T_s, lambda k: self.loop.request_reset(k))
        wall_timer(self, 1.0, self._diagnostics)
        self.get_logger().info(f'controller configured: {v["feedback"]}, scenario '
                               f'{v["scenario"] or "(none)"}')

    def _new_loop(self) -> ControllerLoop:
        self._period_samples = 0
        return ControllerLoop(self.config, self._sensored, self._profile,
                              reference_limit=self._reference_limit)

    def activate(self) -> None:
        """Start a fresh cascade (integrators at zero) from the next complete sample."""
        if self.loop.last_k >= 0:
            reference = self.loop.topic_reference
            self.loop = self._new_loop()
            self.loop.topic_reference = reference            # a reference sent stays in force

    def release(self) -> None:
        """Stop the reference reader."""
        if self._reference is not None:
            self._reference.close()
            self._reference = None

    def _profile(self, t: float) -> float:
        if self.scenario is not None:
            return self.scenario.speed_reference(t)
        return self.values['speed_reference_rad_s']

    def _on_current(self, t_ns: int, i_a: float, i_b: float, _i_c: float) -> None:
        self._put(t_ns, 'i', phase_currents_to_ab(i_a, i_b))

    def _on_applied(self, t_ns: int, u_a: float, u_b: float, _z: float) -> None:
        self._put(t_ns, 'ua', complex(u_a, u_b))

    def _on_speed(self, t_ns: int, position, velocity, _effort) -> None:
        # the second joint, flying_start, says the estimator's speed search runs
        searching = len(position) > 1 and position[1] > 0.5
        self._put(t_ns, 'w', (velocity[0], searching) if velocity else float('nan'))

    def _on_flux(self, t_ns: int, x: float, y: float, _z: float) -> None:
        self._put(t_ns, 'psi', complex(x, y))

    def _on_encoder(self, t_ns: int, _position, velocity, _effort) -> None:
        self._put(t_ns, 'enc', velocity[0] if velocity else float('nan'))

    def _put(self, t_ns: int, key: str, value) -> None:
        if not self.active:
            return
        loop = self.loop
        if key == 'i':
            staged = self.params.take()
            if staged is not None:
                self.config, self.values = staged
                loop.reconfigure(self.config)
            ref = self._reference.take()
            if ref is not None:
                loop.set_reference(ref)
        out = loop.put(sample_of_ns(t_ns, self.T_s), key, value)
        if loop.log.events:
            log_events(self, loop.log)
        if out is not None:
            k, u = out
            self.pub_u.send(stamp_ns(k, self.T_s), u.real, u.imag, 0.0)

    def destroy_node(self) -> None:
        """Stop the reference reader, then this node."""
        self.release()
        super().destroy_node()

    def _diagnostics(self) -> None:
        loop = self.loop
        loop.log.period()
        log_events(self, loop.log)
        n = loop.samples - self._period_samples
        self._period_samples = loop.samples
        frac = loop.limited_count / max(n, 1)
        loop.limited_count = 0
        if not self.active:
            level, msg = DiagnosticStatus.OK, 'inactive: not commanding'
        elif loop.bad_commands:
            level, msg = DiagnosticStatus.ERROR, 'non-finite commands replaced by 0 V'
        elif n == 0 and loop.last_k >= 0:
            level, msg = DiagnosticStatus.WARN, 'no complete sample in the last period'
        elif frac > 0.5:
            level, msg = DiagnosticStatus.WARN, 'current limit most of the time'
        else:
            level, msg = DiagnosticStatus.OK, 'running' if loop.last_k >= 0 else 'waiting'
        self.pub_diag.publish(diagnostic(
            self, stamp_of(max(loop.last_k, 0), self.T_s), level, msg,
            {'sample': loop.last_k, 'samples': n, 'current_limited_fraction': f'{frac:.4f}',
             'skipped_stale_samples': loop.skipped, 'unapplied_commands': loop.unapplied,
             'held_inputs': loop.held_inputs, 'nonfinite_commands': loop.bad_commands,
             'rejected': ' '.join(f'{r}={c}' for r, c in sorted(loop.log.counts.items()))
             or 'none',
             'speed_reference_rad_s': f'{loop.reference(max(loop.last_k, 0) * self.T_s):.4f}',
             'i_d_ref_a': f'{loop.core.i_d_ref:.3f}', 'i_q_ref_a': f'{loop.core.i_q_ref:.3f}'}))


def main(args=None) -> None:
    """Entry point of ``ros2 run imdrive_sensorless controller_node``."""
    raise SystemExit(spin_nodes([ControllerNode], args, usage=usage()))


def usage() -> str:
    """``controller_node --help``."""
    return node_usage('controller_node', __doc__, documented('controller'))


if __name__ == '__main__':
    main()
