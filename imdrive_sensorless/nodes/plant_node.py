"""
The ``plant`` node (executable ``plant_node``): motor, inverter, sensors and load.

Lockstep (default): publish sample k, wait for ``controller/voltage_command`` stamped k, step to
k+1, publish. Free-running: step on a wall-clock timer at ``realtime_factor``, holding the last
command when one is late (counted). No command for ``command_timeout_s``: the inverter's gates
are turned off (the stator is open and the machine coasts), the plant keeps stepping slowly (one
sample per 10 ms) and reports it; as soon as a controller answers again (even an older sample) it
holds the pending sample, and it resumes lockstep when the command for that sample arrives.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from lifecycle_msgs.msg import State, TransitionEvent
import numpy as np
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from .lifecycle import DriveNode
from .messaging import (diagnostic, DRIVE_RESET_QOS, flush_blocks, guarded, log_events,
                        qos_profile, refresh_readers, SamplePublisher, stamp_of,
                        subscribe_values, wall_timer)
from .params import node_usage
from .spin import spin_nodes
from ..config import load_scenario
from ..core.drive.inverter import inverse_clarke
from ..core.drive.plant import DrivePlant, PlantConfig
from ..core.drive.sensors import phase_currents_to_ab
from ..core.param_specs import documented, PLANT
from ..core.protocol import PlantLoop
from ..core.sim.scenario import Scenario
from ..wire import topics as T
from ..wire.stamps import sample_of_ns, stamp_ns

START_SETTLE_S = 0.2       # how long the start conditions hold before sample 0 (wall s)


def wait_until(t: float) -> None:
    """Return at monotonic time ``t``: sleep to 1 ms before it, then poll the clock."""
    # a timer wakes the executor up to a few hundred us late, more than the period at 12 kHz;
    # the last millisecond is spent polling (the process's one loop thread has nothing else to
    # do before this sample goes out)
    left = t - time.monotonic()
    if left > 0.002:
        time.sleep(left - 0.001)
    while time.monotonic() < t:
        pass


@dataclass
class PlantRun:
    """What ``configure`` made of the structural parameters (dropped at ``cleanup``)."""

    T_s: float = 0.0
    scenario: Scenario | None = None
    config: PlantConfig | None = None
    plant: DrivePlant | None = None
    n_end: int | None = None                # the last sample, or no end
    mode: str = 'lockstep'
    loop: PlantLoop | None = None
    pub_i: SamplePublisher | None = None     # the loop's samples and the truth
    pub_u: SamplePublisher | None = None
    pub_term: SamplePublisher | None = None
    pub_enc: SamplePublisher | None = None
    pub_rotor: SamplePublisher | None = None
    pub_is: SamplePublisher | None = None
    pub_psi: SamplePublisher | None = None
    pub_bus: SamplePublisher | None = None   # with a DC link: the measured bus, its truth
    pub_bus_truth: SamplePublisher | None = None
    pub_clock: Any = None                   # /clock, on one plant of a graph
    pub_diag: Any = None
    pub_reset: Any = None
    sample_pubs: tuple = ()
    refresh_readers: Any = None
    reported_done: bool = False
    ready_since: float | None = None        # since when the start conditions hold (wall s)
    paused_cmd: tuple[int, complex] | None = None   # a command that came while paused
    linger: Any = None                      # the timer that ends the process after the run


class PlantNode(DriveNode):
    """
    Adapter: messages <-> :class:`~imdrive_sensorless.core.protocol.PlantLoop`; a managed node.

    Inactive, the simulation pauses (a command that arrives meanwhile is applied at
    ``activate``); active, it runs. A controller that leaves the active state (its
    ``controller/transition_event``) turns the inverter off at once.
    """

    TABLE = PLANT

    def __init__(self) -> None:
        inverse_clarke(0j)        # a kernel: compiled (or loaded) now, not in the loop
        super().__init__('plant')
        if self.get_parameter('use_sim_time').value:
            raise ValueError('plant_node publishes /clock itself and runs on the wall clock: '
                             'use_sim_time:=true would make it wait for its own clock; set '
                             'use_sim_time only on the nodes that consume /clock')

    def check_structural(self, values: dict) -> None:
        """Refuse an unknown mode or scenario."""
        if values['mode'] not in PlantLoop.MODES:
            raise ValueError(f"parameter mode must be one of {', '.join(PlantLoop.MODES)}, "
                             f"got {values['mode']!r}")
        if values['scenario']:
            load_scenario(values['scenario'])

    def build(self, v: dict) -> None:
        """Build the plant of the scenario, its loop, topics, service and timers (configure)."""
        run = self.run = PlantRun()
        run.scenario = load_scenario(v['scenario']) if v['scenario'] else None
        base = run.scenario.plant_config() if run.scenario else PlantConfig()
        live_values = self.declare_live(base)
        run.T_s = v['sample_period_s']
        run.config = PlantConfig(motor=base.motor, T_s=run.T_s, inverter=base.inverter,
                                 sensors=base.sensors, encoder=base.encoder, load=base.load,
                                 dc_link=base.dc_link)
        seed = v['seed'] if v['seed'] >= 0 else (run.scenario.seed if run.scenario else 0)
        run.plant = DrivePlant(run.config, np.random.default_rng(seed))
        dur = v['duration_s']
        if dur < 0:
            dur = run.scenario.duration_s if run.scenario else 0.0
        run.n_end = int(round(dur / run.T_s)) if dur > 0 else None
        run.mode = v['mode']
        run.loop = PlantLoop(run.plant, run.mode, n_end=run.n_end,
                             before_step=self._take_params)
        self._apply_live(live_values)
        run.pub_i = SamplePublisher(self, T.PHASE_CURRENTS)
        run.pub_u = SamplePublisher(self, T.APPLIED_VOLTAGE)
        run.pub_term = SamplePublisher(self, T.TERMINAL_VOLTAGE)
        run.pub_enc = SamplePublisher(self, T.ENCODER)
        run.pub_rotor = SamplePublisher(self, T.TRUTH_ROTOR)
        run.pub_is = SamplePublisher(self, T.TRUTH_STATOR_CURRENT)
        run.pub_psi = SamplePublisher(self, T.TRUTH_ROTOR_FLUX)
        # one plant of a graph publishes /clock (several drives: publish_clock:=false on the
        # others, docs/nodes.md)
        run.pub_clock = self.create_publisher(Clock, T.CLOCK.name, qos_profile(T.CLOCK.qos)) \
            if v['publish_clock'] else None
        run.pub_diag = self.create_publisher(DiagnosticArray, T.DIAGNOSTICS.name,
                                             qos_profile(T.DIAGNOSTICS.qos))
        run.pub_reset = self.create_publisher(Header, T.DRIVE_RESET.name, DRIVE_RESET_QOS)
        subscribe_values(self, T.VOLTAGE_COMMAND, self._on_command)
        self.create_subscription(TransitionEvent, T.CONTROLLER_TRANSITIONS.name,
                                 guarded(self, self._on_controller_transition),
                                 qos_profile(T.CONTROLLER_TRANSITIONS.qos))
        self.create_service(Trigger, T.RESET_FAULT, guarded(self, self._on_reset_fault))
        run.sample_pubs = (run.pub_i, run.pub_u, run.pub_term, run.pub_enc,
                           run.pub_rotor, run.pub_is, run.pub_psi)
        if run.config.dc_link is not None:
            run.pub_bus = SamplePublisher(self, T.DC_BUS)
            run.pub_bus_truth = SamplePublisher(self, T.TRUTH_DC_BUS)
            run.sample_pubs += (run.pub_bus, run.pub_bus_truth)
        run.refresh_readers = refresh_readers(self, run.sample_pubs)
        wall_timer(self, 0.01, self._watchdog)
        wall_timer(self, 1.0, self._diagnostics)
        if run.mode == 'free_run':
            wall_timer(self, 0.001, self._free_tick)
        self.get_logger().info(
            f'plant configured: {run.mode}, scenario {v["scenario"] or "(none)"}, '
            f'T_s {run.T_s:.3g} s, ' + (f'{run.n_end} samples' if run.n_end else 'no end'))

    def activate(self) -> None:
        """Run (again): a paused run goes on from the sample it stopped at."""
        if self.run.loop.started:
            self.run.loop.resume(time.monotonic())
            self.get_logger().info(f'resuming at sample {self.run.plant.k}')
            if self.run.paused_cmd is not None:
                k, u = self.run.paused_cmd
                self.run.paused_cmd = None
                self._stepped(self.run.loop.command(k, u, time.monotonic()))

    def deactivate(self) -> None:
        """Pause the simulation (the sample in flight stays pending)."""
        if self.run.loop.started:
            self.get_logger().info(f'paused at sample {self.run.plant.k}')

    def _on_controller_transition(self, msg: TransitionEvent) -> None:
        if self.active and msg.start_state.id == State.PRIMARY_STATE_ACTIVE:
            self.run.loop.commands_stopped(f'the controller left the active state '
                                           f'({msg.goal_state.label})')
            self._log()

    # -- parameters -------------------------------------------------------------------------
    def _take_params(self) -> None:
        staged = self.params.take()
        if staged is not None:
            self._apply_live(staged)

    def _apply_live(self, values: dict) -> None:
        self.run.plant.load_scale = values['load_torque_scale']
        self.run.plant.load_offset = values['load_torque_offset_n_m']
        self.run.plant.set_resistance_scales(values['stator_resistance_scale'],
                                             values['rotor_resistance_scale'])
        self.run.plant.set_sensor_noise(values['current_noise_std_a'])
        self.run.loop.realtime_factor = values['realtime_factor']
        self.run.loop.timeout_s = values['command_timeout_s']

    def _on_reset_fault(self, request: Trigger.Request, response: Trigger.Response):
        # a service callback runs between samples on this node's executor, never mid-step
        k = self.run.plant.k
        if self.run.loop.reset_fault():
            response.success = True
            response.message = (f'over-current trip cleared at sample {k}; estimator and '
                                f'controller restart from it (plant/drive_reset)')
            self.run.pub_reset.publish(Header(stamp=stamp_of(k, self.run.T_s),
                                              frame_id=T.DRIVE_RESET.frame_id))
            self._log()
            self._diagnostics()
        else:
            response.success = False
            response.message = f'no fault latched at sample {k}'
        return response

    # -- loop -------------------------------------------------------------------------------
    def _ready(self) -> bool:
        # also the voltage's readers (estimator and controller; an estimator told the drive
        # senses its voltage reads the terminal voltage instead): sample 0 is published
        # only to readers matched by then, and an estimator that misses it joins "a running
        # loop" (flying start) instead of starting at sample 0; and every reader the graph
        # shows on a sample topic matched (DDS matches each writer-reader pair on its own: a
        # recorder matched on the currents need not be on the encoder yet)
        need = self.structural['wait_for_subscribers']
        return (self.run.pub_i.readers() >= need
                and self.run.pub_u.readers() + self.run.pub_term.readers() >= min(need, 2)
                and (need == 0 or self.count_publishers(T.VOLTAGE_COMMAND.name) >= 1)
                and all(self.count_subscribers(q.topic_name) <= q.get_subscription_count()
                        for p in self.run.sample_pubs for q in (p.pub, p.block)))

    def _publish_sample(self) -> None:
        s = self.run.plant.sample
        k = s.k
        t = stamp_ns(k, self.run.T_s)
        i_a, i_b, u = float(s.i_a_meas), float(s.i_b_meas), self.run.loop.u_applied
        # (a topic nobody subscribes to is skipped: SamplePublisher.read)
        if self.run.pub_i.read:
            self.run.pub_i.send(t, i_a, i_b, -i_a - i_b)
        if self.run.pub_u.read:
            self.run.pub_u.send(t, u.real, u.imag, 0.0)
        if self.run.pub_term.read:
            self.run.pub_term.send(t, s.u_applied.real, s.u_applied.imag, 0.0)
        if self.run.pub_enc.read:
            self.run.pub_enc.send(t, (s.encoder_angle,), (s.encoder_speed,), (math.nan,))
        if self.run.pub_bus is not None and self.run.pub_bus.read:
            self.run.pub_bus.send(t, s.u_dc_meas, 0.0, 0.0)
        if k % self.structural['truth_every_n'] == 0:
            if self.run.pub_rotor.read:
                th, w = s.theta_mech, s.w_mech
                self.run.pub_rotor.send(t, (th, th), (w, w), (s.T_e, s.T_L))
            if self.run.pub_is.read:
                self.run.pub_is.send(t, s.i_s.real, s.i_s.imag, 0.0)
            if self.run.pub_psi.read:
                self.run.pub_psi.send(t, s.psi_r.real, s.psi_r.imag, abs(s.psi_r))
            if self.run.pub_bus_truth is not None and self.run.pub_bus_truth.read:
                self.run.pub_bus_truth.send(t, s.u_dc, s.i_choke, s.i_dc)
        if self.tap is not None:
            self.tap.plant(k, self.run.T_s, s, phase_currents_to_ab(i_a, i_b))
        if self.run.pub_clock is not None and k % self.structural['clock_every_n'] == 0:
            self.run.pub_clock.publish(Clock(clock=stamp_of(k, self.run.T_s)))
        if self.run.loop.finished and not self.run.reported_done:
            self._finish()

    def _stepped(self, n: int) -> None:
        if n:
            if self.run.mode == 'realtime':
                wait_until(self.run.loop.due)
            self._publish_sample()
        if self.run.loop.log.events:
            self._log()

    def _log(self) -> None:
        log_events(self, self.run.loop.log)

    def _finish(self) -> None:
        self.run.reported_done = True
        flush_blocks(self.run)
        self._diagnostics()
        self.get_logger().info(f'scenario complete at sample {self.run.plant.k} '
                               f'({self.run.plant.k * self.run.T_s:.3f} s)')
        loop = self.run.loop
        if self.run.mode == 'realtime':
            self.get_logger().info(
                f'real time at {loop.realtime_factor:g}x: {loop.deadline_misses} deadline '
                f'misses in {self.run.plant.k} samples (worst '
                f'{1e3 * loop.worst_lateness_s:.3f} ms late)')
        if self.structural['exit_when_done']:
            # linger a moment so the reliable writers deliver the last samples before exit
            self.run.linger = wall_timer(self, 1.0, self._end)

    def _end(self) -> None:
        self.done = True

    def _on_command(self, t_ns: int, x: float, y: float, _z: float) -> None:
        if not self.active:
            self.run.paused_cmd = (sample_of_ns(t_ns, self.run.T_s), complex(x, y))
            return
        self._stepped(self.run.loop.command(sample_of_ns(t_ns, self.run.T_s), complex(x, y),
                                            time.monotonic()))

    def _watchdog(self) -> None:
        if not self.context.ok() or not self.active or self.run.loop.finished:
            return
        if not self.run.loop.started:
            now = time.monotonic()
            if not self._ready():
                self.run.ready_since = None
                return
            if self.run.ready_since is None:
                self.run.ready_since = now
            # the readers of one participant are discovered one by one: the conditions must
            # hold for START_SETTLE_S before sample 0 goes out
            if now - self.run.ready_since >= START_SETTLE_S:
                self.run.loop.start(now)
                self.run.refresh_readers()
                self.get_logger().info('subscribers and controller present: starting')
                self._publish_sample()
            return
        if self.run.mode != 'free_run':
            self._stepped(self.run.loop.tick(time.monotonic()))

    def _free_tick(self) -> None:
        if self.context.ok() and self.active and self.run.loop.started:
            now = time.monotonic()
            for _ in range(100):                 # each sample is published
                n = self.run.loop.tick(now)
                self._stepped(n)
                if not n:
                    break

    def _diagnostics(self) -> None:
        if not self.context.ok():
            return
        loop = self.run.loop
        loop.log.period()
        self._log()
        s = self.run.plant.sample
        level = {'error': DiagnosticStatus.ERROR, 'warn': DiagnosticStatus.WARN,
                 'info': DiagnosticStatus.OK}[loop.level]
        if level == DiagnosticStatus.OK and loop.log.rejecting:
            level = DiagnosticStatus.WARN
        state = loop.state if self.active else f'paused (inactive) at sample {s.k}'
        self.run.pub_diag.publish(diagnostic(
            self, stamp_of(s.k, self.run.T_s), level, state,
            {'sample': s.k, 'sim_time_s': f'{s.t_s:.6f}', 'mode': self.run.mode,
             'tripped': s.tripped, 'timeouts': loop.timeouts, 'late_commands': loop.late,
             'stale_commands': loop.log.counts.get('stale', 0),
             'rejected_commands': ' '.join(f'{r}={n}' for r, n in
                                           sorted(loop.log.counts.items())) or 'none',
             'inverter_off': loop.inverter_off,
             'deadline_misses': loop.deadline_misses,
             'worst_lateness_ms': f'{1e3 * loop.worst_lateness_s:.3f}',
             'phase_currents_a': ' '.join(f'{x:.3f}' for x in inverse_clarke(s.i_s))}))


def main(args=None) -> None:
    """Entry point of ``ros2 run imdrive_sensorless plant_node``."""
    raise SystemExit(spin_nodes([PlantNode], args, usage=usage()))


def usage() -> str:
    """``plant_node --help``."""
    return node_usage('plant_node', __doc__, documented('plant'))


if __name__ == '__main__':
    main()
