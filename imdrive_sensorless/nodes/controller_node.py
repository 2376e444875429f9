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

from dataclasses import dataclass, field
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from std_msgs.msg import Float64

from .lifecycle import DriveNode
from .messaging import (diagnostic, log_events, NewestValue, qos_profile, refresh_readers,
                        SamplePublisher, stamp_of, subscribe_drive_reset, subscribe_values,
                        wall_timer)
from .params import node_usage
from .spin import spin_nodes
from ..config import load_scenario
from ..core.control.controller import ControllerConfig
from ..core.drive.sensors import phase_currents_to_ab
from ..core.param_specs import apply_values, CONTROLLER, documented
from ..core.protocol import ControllerLoop
from ..core.sim.scenario import Scenario
from ..wire import topics as T
from ..wire.stamps import sample_of_ns, stamp_ns


def controller_config(base: ControllerConfig, values: dict) -> ControllerConfig:
    """Core configuration of the parameter values (raises ``ValueError`` naming the field)."""
    return apply_values(base, CONTROLLER, values)


@dataclass
class ControllerRun:
    """What ``configure`` made of the structural parameters (dropped at ``cleanup``)."""

    T_s: float = 0.0
    scenario: Scenario | None = None
    base: ControllerConfig | None = None    # the design the live values change
    config: ControllerConfig | None = None
    values: dict = field(default_factory=dict)
    sensored: bool = False
    bus: bool = False                       # the plant has a DC link: pair its measured bus
    reference_limit: float = 0.0
    loop: ControllerLoop | None = None
    period_samples: int = 0                 # samples since the last diagnostics
    pub_u: SamplePublisher | None = None
    pub_diag: Any = None
    reference: NewestValue | None = None    # the speed-reference reader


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

    def check_structural(self, v: dict) -> None:
        """Refuse an unknown feedback or scenario."""
        if v['feedback'] not in ('sensorless', 'sensored'):
            raise ValueError(f"parameter feedback must be 'sensorless' or 'sensored', got "
                             f"{v['feedback']!r}")
        if v['scenario']:
            load_scenario(v['scenario'])

    def live_config(self, values: dict) -> tuple[ControllerConfig, dict]:
        """Return the cascade's configuration of the live values (``ValueError`` naming it)."""
        return controller_config(self.run.base, values), values

    def build(self, v: dict) -> None:
        """Build the cascade's design, parameters, topics, reference reader, timers (configure)."""
        run = self.run = ControllerRun()
        run.T_s = v['sample_period_s']
        run.scenario = load_scenario(v['scenario']) if v['scenario'] else None
        if run.scenario:
            base = run.scenario.controller_config(v['feedback'])
        else:
            base = ControllerConfig(feedback=v['feedback'])
        run.base = base.replace(T_s=run.T_s)
        run.config, run.values = self.declare_live(run.base)
        run.sensored = v['feedback'] == 'sensored'
        run.bus = run.scenario is not None and run.scenario.dc_link is not None
        run.reference_limit = next(s.hi for s in CONTROLLER
                                   if s.name == 'speed_reference_rad_s')
        run.loop = self._new_loop()
        # sent whoever reads it (a plant may match at any time), unless in-process
        run.pub_u = SamplePublisher(self, T.VOLTAGE_COMMAND, always=True)
        refresh_readers(self, (run.pub_u,))
        run.pub_diag = self.create_publisher(DiagnosticArray, T.DIAGNOSTICS.name,
                                             qos_profile(T.DIAGNOSTICS.qos))
        subscribe_values(self, T.PHASE_CURRENTS, self._on_current)
        subscribe_values(self, T.APPLIED_VOLTAGE, self._on_applied)
        if run.bus:
            subscribe_values(self, T.DC_BUS, self._on_bus)
        if run.sensored:
            subscribe_values(self, T.ENCODER, self._on_encoder)
        else:
            subscribe_values(self, T.ESTIMATED_SPEED, self._on_speed)
            subscribe_values(self, T.ESTIMATED_FLUX, self._on_flux)
        # the reference is not part of the loop: read in a DDS participant of its own (a
        # burst of references must not share the loop's transport queue; docs/nodes.md, "the
        # speed reference"), the newest handed to the loop at the next sample
        run.reference = NewestValue(self, T.SPEED_REFERENCE, Float64,
                                    lambda msg: float(msg.data))
        subscribe_drive_reset(self, run.T_s, lambda k: run.loop.request_reset(k))
        wall_timer(self, 1.0, self._diagnostics)
        self.get_logger().info(f'controller configured: {v["feedback"]}, scenario '
                               f'{v["scenario"] or "(none)"}')

    def _new_loop(self) -> ControllerLoop:
        self.run.period_samples = 0
        return ControllerLoop(self.run.config, self.run.sensored, self._profile,
                              reference_limit=self.run.reference_limit, bus=self.run.bus)

    def activate(self) -> None:
        """Start a fresh cascade (integrators at zero) from the next complete sample."""
        if self.run.loop.last_k >= 0:
            reference = self.run.loop.topic_reference
            self.run.loop = self._new_loop()
            self.run.loop.topic_reference = reference            # a reference sent stays in force

    def release(self) -> None:
        """Stop the reference reader."""
        if self.run is not None and self.run.reference is not None:
            self.run.reference.close()
            self.run.reference = None

    def _profile(self, t: float) -> float:
        if self.run.scenario is not None:
            return self.run.scenario.speed_reference(t)
        return self.run.values['speed_reference_rad_s']

    def _on_current(self, t_ns: int, i_a: float, i_b: float, _i_c: float) -> None:
        self._put(t_ns, 'i', phase_currents_to_ab(i_a, i_b))

    def _on_applied(self, t_ns: int, u_a: float, u_b: float, _z: float) -> None:
        self._put(t_ns, 'ua', complex(u_a, u_b))

    def _on_bus(self, t_ns: int, u_dc: float, _y: float, _z: float) -> None:
        self._put(t_ns, 'dc', u_dc)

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
        loop = self.run.loop
        if key == 'i':
            staged = self.params.take()
            if staged is not None:
                self.run.config, self.run.values = staged
                loop.reconfigure(self.run.config)
            ref = self.run.reference.take()
            if ref is not None:
                loop.set_reference(ref)
        out = loop.put(sample_of_ns(t_ns, self.run.T_s), key, value)
        if loop.log.events:
            log_events(self, loop.log)
        if out is not None:
            k, u = out
            self.run.pub_u.send(stamp_ns(k, self.run.T_s), u.real, u.imag, 0.0)

    def destroy_node(self) -> None:
        """Stop the reference reader, then this node."""
        self.release()
        super().destroy_node()

    def _diagnostics(self) -> None:
        loop = self.run.loop
        loop.log.period()
        log_events(self, loop.log)
        n = loop.samples - self.run.period_samples
        self.run.period_samples = loop.samples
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
        self.run.pub_diag.publish(diagnostic(
            self, stamp_of(max(loop.last_k, 0), self.run.T_s), level, msg,
            {'sample': loop.last_k, 'samples': n, 'current_limited_fraction': f'{frac:.4f}',
             'skipped_stale_samples': loop.skipped, 'unapplied_commands': loop.unapplied,
             'held_inputs': loop.held_inputs, 'nonfinite_commands': loop.bad_commands,
             'rejected': ' '.join(f'{r}={c}' for r, c in sorted(loop.log.counts.items()))
             or 'none',
             'speed_reference_rad_s': f'{loop.reference(max(loop.last_k, 0) * self.run.T_s):.4f}',
             'i_d_ref_a': f'{loop.core.i_d_ref:.3f}', 'i_q_ref_a': f'{loop.core.i_q_ref:.3f}'}))


def main(args=None) -> None:
    """Entry point of ``ros2 run imdrive_sensorless controller_node``."""
    raise SystemExit(spin_nodes([ControllerNode], args, usage=usage()))


def usage() -> str:
    """``controller_node --help``."""
    return node_usage('controller_node', __doc__, documented('controller'))


if __name__ == '__main__':
    main()
