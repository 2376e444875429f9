"""
The ``plant`` node (executable ``plant_node``): motor, inverter, sensors and load.

Lockstep (default): publish sample k, wait for ``controller/voltage_command`` stamped k, step to
k+1, publish. Free-running: step on a wall-clock timer at ``realtime_factor``, holding the last
command when one is late (counted). No command for ``command_timeout_s``: the inverter is turned
off (zero voltage), the plant keeps stepping slowly (one sample per 10 ms) and reports it; as
soon as a controller answers again (even an older sample) it holds the pending sample, and it
resumes lockstep when the command for that sample arrives.
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ._common import (declare_params, diagnostic, guarded, LOOP_QOS, ParamSpec,
                      ParamValidator, RECORD_QOS, refresh_readers, sample_of_ns, SamplePublisher,
                      spin_nodes, stamp_ns, stamp_of, subscribe_values, V3_AB, V3_ABC)
from ..bag.cdr import JointStateCodec
from ..config import load_scenario
from ..core.inverter import inverse_clarke
from ..core.plant import DrivePlant, PlantConfig

SPECS_STRUCTURAL = [
    ParamSpec('scenario', '', 'Scenario name or path (load profile, plant deviations, '
              'duration); empty: nominal plant, no load, runs until stopped', read_only=True),
    ParamSpec('mode', 'lockstep', "'lockstep' (wait for each command) or 'free_run' (paced "
              'to the wall clock)', read_only=True),
    ParamSpec('seed', 0, "Seed of the sensor noise (-1: the scenario's)", -1, 2**31 - 1,
              read_only=True),
    ParamSpec('sample_period_s', 1.0 / 12000.0, 'Control and simulation period (s)',
              1e-5, 1e-2, read_only=True),
    ParamSpec('duration_s', -1.0, "Simulated time to run (s); -1: the scenario's, 0: forever",
              -1.0, 1e6, read_only=True),
    ParamSpec('wait_for_subscribers', 2, 'Start once this many nodes subscribe to '
              'plant/phase_currents (and a controller publishes commands)', 0, 100,
              read_only=True),
    ParamSpec('exit_when_done', False, 'Shut the node down at the end of the scenario',
              read_only=True),
    ParamSpec('truth_every_n', 1, 'Publish the simulation truth every n samples', 1, 12000,
              read_only=True),
    ParamSpec('clock_every_n', 12, 'Publish /clock every n samples', 1, 12000, read_only=True),
]
SPECS_LIVE = [
    ParamSpec('realtime_factor', 0.1, 'Free-running pace: simulated s per wall s', 1e-4, 10.0),
    ParamSpec('command_timeout_s', 1.0, 'Wall time without a command before the inverter is '
              'turned off (s)', 0.01, 600.0),
    ParamSpec('load_torque_scale', 1.0, 'Multiplier on the scenario load profile (-)', 0.0, 5.0),
    ParamSpec('load_torque_offset_n_m', 0.0, 'Extra load torque (N m); negative drives',
              -20.0, 20.0),
    ParamSpec('stator_resistance_scale', 1.0, 'Plant R_s drift factor (-)', 0.5, 2.0),
    ParamSpec('rotor_resistance_scale', 1.0, 'Plant R_r drift factor (-)', 0.5, 2.0),
    ParamSpec('current_noise_std_a', 0.02, 'Current-sensor noise std (A)', 0.0, 1.0),
]


class PlantNode(Node):
    """Adapter: messages <-> :class:`~imdrive_sensorless.core.plant.DrivePlant`."""

    def __init__(self) -> None:
        super().__init__('plant')
        v = declare_params(self, SPECS_STRUCTURAL)
        if v['mode'] not in ('lockstep', 'free_run'):
            raise ValueError(f"parameter mode must be 'lockstep' or 'free_run', got "
                             f"{v['mode']!r}")
        self.scenario = load_scenario(v['scenario']) if v['scenario'] else None
        base = self.scenario.plant_config() if self.scenario else PlantConfig()
        live = declare_params(self, [ParamSpec(s.name, base.sensors.noise_std_a, s.description,
                                               s.lo, s.hi) if s.name == 'current_noise_std_a'
                                     else s for s in SPECS_LIVE])
        self.T_s = v['sample_period_s']
        self.config = PlantConfig(motor=base.motor, T_s=self.T_s, inverter=base.inverter,
                                  sensors=base.sensors, encoder=base.encoder, load=base.load)
        seed = v['seed'] if v['seed'] >= 0 else (self.scenario.seed if self.scenario else 0)
        self.plant = DrivePlant(self.config, np.random.default_rng(seed))
        dur = v['duration_s']
        if dur < 0:
            dur = self.scenario.duration_s if self.scenario else 0.0
        self.n_end = int(round(dur / self.T_s)) if dur > 0 else None
        self.mode = v['mode']
        self.structural = v
        self.params = ParamValidator(self, SPECS_LIVE, live, self._build_live)
        self._apply_live(live)
        self.done = False
        self.timeouts = 0
        self.late = 0
        self.stale = 0
        self.inverter_off = False
        self._cmd: tuple[int, complex] | None = None
        self._u_applied = 0j
        self._started = False
        self.pub_i = SamplePublisher(self, Vector3Stamped, 'plant/phase_currents', LOOP_QOS)
        self.pub_u = SamplePublisher(self, Vector3Stamped, 'plant/applied_voltage', LOOP_QOS)
        self.pub_enc = SamplePublisher(self, JointState, 'plant/encoder', LOOP_QOS)
        self.pub_rotor = SamplePublisher(self, JointState, 'plant/truth/rotor', RECORD_QOS)
        self.pub_is = SamplePublisher(self, Vector3Stamped, 'plant/truth/stator_current',
                                      RECORD_QOS)
        self.pub_psi = SamplePublisher(self, Vector3Stamped, 'plant/truth/rotor_flux',
                                       RECORD_QOS)
        self.pub_clock = self.create_publisher(Clock, '/clock', 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._enc = JointStateCodec('', ['rotor'])
        self._rotor = JointStateCodec('', ['rotor', 'load'])
        subscribe_values(self, Vector3Stamped, 'controller/voltage_command', self._on_command,
                         LOOP_QOS)
        self.create_service(Trigger, 'plant/reset_fault', guarded(self, self._on_reset_fault))
        self._last_pub = time.monotonic()
        self._alive_at = -1e9
        self._cmd_wall = -1e9
        self._refresh_readers = refresh_readers(
            self, (self.pub_i, self.pub_u, self.pub_enc, self.pub_rotor, self.pub_is,
                   self.pub_psi))
        self.create_timer(0.01, guarded(self, self._watchdog))
        self.create_timer(1.0, guarded(self, self._diagnostics))
        if self.mode == 'free_run':
            self._free_next = time.monotonic()
            self.create_timer(0.001, guarded(self, self._free_tick))
        self.get_logger().info(
            f'plant up: {self.mode}, scenario {v["scenario"] or "(none)"}, '
            f'T_s {self.T_s:.3g} s, ' + (f'{self.n_end} samples' if self.n_end else 'no end'))

    # -- parameters -------------------------------------------------------------------------
    def _build_live(self, values: dict) -> dict:
        # validated by ranges; the plant takes them as they are (between samples)
        return dict(values)

    def _apply_live(self, values: dict) -> None:
        self.plant.load_scale = values['load_torque_scale']
        self.plant.load_offset = values['load_torque_offset_n_m']
        self.plant.set_resistance_scales(values['stator_resistance_scale'],
                                         values['rotor_resistance_scale'])
        self.plant.set_sensor_noise(values['current_noise_std_a'])
        self.realtime_factor = values['realtime_factor']
        self.command_timeout_s = values['command_timeout_s']

    def _on_reset_fault(self, request: Trigger.Request, response: Trigger.Response):
        # a service callback runs between samples on this node's executor, never mid-step
        k = self.plant.k
        if self.plant.inverter.clear_trip():
            response.success = True
            response.message = (f'over-current trip cleared at sample {k}; the inverter follows '
                                f'the commands again')
            self.get_logger().warn(response.message)
            self._diagnostics()
        else:
            response.success = False
            response.message = f'no fault latched at sample {k}'
        return response

    # -- loop -------------------------------------------------------------------------------
    def _ready(self) -> bool:
        need = self.structural['wait_for_subscribers']
        return self.pub_i.pub.get_subscription_count() >= need and (
            need == 0 or self.count_publishers('controller/voltage_command') >= 1)

    def _publish_sample(self) -> None:
        s = self.plant.sample
        k = s.k
        t = stamp_ns(k, self.T_s)
        i_a, i_b, u = float(s.i_a_meas), float(s.i_b_meas), self._u_applied
        # (a topic nobody subscribes to is skipped: SamplePublisher.read)
        if self.pub_i.read:
            self.pub_i.publish(V3_ABC.encode(t, i_a, i_b, -i_a - i_b))
        if self.pub_u.read:
            self.pub_u.publish(V3_AB.encode(t, u.real, u.imag, 0.0))
        if self.pub_enc.read:
            self.pub_enc.publish(self._enc.encode(t, (s.encoder_angle,), (s.encoder_speed,),
                                                  (math.nan,)))
        if k % self.structural['truth_every_n'] == 0:
            if self.pub_rotor.read:
                th, w = s.theta_mech, s.w_mech
                self.pub_rotor.publish(self._rotor.encode(t, (th, th), (w, w), (s.T_e, s.T_L)))
            if self.pub_is.read:
                self.pub_is.publish(V3_AB.encode(t, s.i_s.real, s.i_s.imag, 0.0))
            if self.pub_psi.read:
                self.pub_psi.publish(V3_AB.encode(t, s.psi_r.real, s.psi_r.imag,
                                                  abs(s.psi_r)))
        if k % self.structural['clock_every_n'] == 0:
            self.pub_clock.publish(Clock(clock=stamp_of(k, self.T_s)))
        self._last_pub = time.monotonic()

    def _advance(self, u: complex) -> None:
        staged = self.params.take()
        if staged is not None:
            self._apply_live(staged)
        self._u_applied = u
        self.plant.step(u)
        if self.n_end is not None and self.plant.k >= self.n_end:
            self._publish_sample()
            self._finish()
            return
        self._publish_sample()

    def _finish(self) -> None:
        self._diagnostics()
        self.get_logger().info(f'scenario complete at sample {self.plant.k} '
                               f'({self.plant.k * self.T_s:.3f} s)')
        self.n_end = -1
        if self.structural['exit_when_done']:
            # linger a moment so the reliable writers deliver the last samples before exit
            self._linger = self.create_timer(1.0, self._end)

    def _end(self) -> None:
        self.done = True

    def _finished(self) -> bool:
        return self.n_end == -1

    def _on_command(self, t_ns: int, x: float, y: float, _z: float) -> None:
        if self._finished() or not self.context.ok():
            return
        k = sample_of_ns(t_ns, self.T_s)
        u = complex(x, y)
        if self.mode == 'free_run':
            self._cmd = (k, u)
            self._cmd_wall = time.monotonic()
            return
        if not self._started:
            return
        if k != self.plant.k:
            self.stale += 1
            if k < self.plant.k:
                self._alive_at = time.monotonic()   # a controller answers: wait for it
            return
        if self.inverter_off:
            self.inverter_off = False
            self.get_logger().info(f'commands are back at sample {k}: inverter on')
        self._advance(u)

    def _watchdog(self) -> None:
        if not self.context.ok():
            return
        if self._finished():
            return
        if not self._started:
            if self._ready():
                self._started = True
                self._refresh_readers()
                self.get_logger().info('subscribers and controller present: starting')
                self._publish_sample()
            return
        if self.mode != 'lockstep':
            return
        now = time.monotonic()
        if self.inverter_off and now - self._alive_at < 0.2:
            return                # a controller is back and catching up: hold the sample
        if now - self._last_pub > self.command_timeout_s:
            if not self.inverter_off:
                self.inverter_off = True
                self.timeouts += 1
                self.get_logger().warn(f'no command for sample {self.plant.k} in '
                                       f'{self.command_timeout_s} s: inverter off')
                self._diagnostics()
            # keep the simulation going slowly with the inverter off (the motor coasts): one
            # sample per 10 ms tick, so a returning controller has a tick to answer it
            self._advance(0j)
            self._last_pub = time.monotonic() - self.command_timeout_s

    def _free_tick(self) -> None:
        if not self.context.ok():
            return
        if not self._started or self._finished():
            return
        now = time.monotonic()
        period = self.T_s / self.realtime_factor
        steps = 0
        while now >= self._free_next and steps < 100 and not self._finished():
            u = 0j
            if self._cmd is not None and now - self._cmd_wall <= self.command_timeout_s:
                k_cmd, u = self._cmd
                if k_cmd != self.plant.k:
                    self.late += 1                      # held: the last command, counted
                if self.inverter_off:
                    self.inverter_off = False
            elif not self.inverter_off:
                self.inverter_off = True
                self.timeouts += 1
            self._advance(u)
            self._free_next += period
            steps += 1
        if now - self._free_next > 1.0:
            self._free_next = now                        # do not try to catch up forever

    def _diagnostics(self) -> None:
        if not self.context.ok():
            return
        s = self.plant.sample
        level = DiagnosticStatus.ERROR if s.tripped else (
            DiagnosticStatus.WARN if self.inverter_off else DiagnosticStatus.OK)
        msg = ('over-current trip' if s.tripped else 'inverter off: command timeout'
               if self.inverter_off else 'running' if not self._finished() else 'done')
        self.pub_diag.publish(diagnostic(
            stamp_of(s.k, self.T_s), 'plant', 'imdrive_sensorless/plant', level, msg,
            {'sample': s.k, 'sim_time_s': f'{s.t_s:.6f}', 'mode': self.mode,
             'tripped': s.tripped, 'timeouts': self.timeouts, 'late_commands': self.late,
             'stale_commands': self.stale, 'inverter_off': self.inverter_off,
             'phase_currents_a': ' '.join(f'{x:.3f}' for x in inverse_clarke(s.i_s))}))


def main(args=None) -> None:
    """Entry point of ``ros2 run imdrive_sensorless plant_node``."""
    raise SystemExit(spin_nodes([PlantNode], args))


if __name__ == '__main__':
    main()
