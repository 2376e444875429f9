"""
Every topic of the drive: name, message type, frame id or joint names, and offered QoS.

Names are relative to the node's namespace except ``/clock`` and ``/diagnostics``. The loop's
topics are reliable, volatile, keep-last 12000 (1 s at 12 kHz): a reader that falls behind (a
recorder, a plot) is served from the writer's history instead of losing samples; lockstep has
one sample in flight anyway.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ['VECTOR3_STAMPED', 'JOINT_STATE', 'CLOCK_TYPE', 'DIAGNOSTICS_TYPE', 'QosSpec',
           'Topic', 'PHASE_CURRENTS', 'APPLIED_VOLTAGE', 'TERMINAL_VOLTAGE', 'ENCODER',
           'TRUTH_ROTOR', 'TRUTH_STATOR_CURRENT', 'TRUTH_ROTOR_FLUX', 'ESTIMATED_SPEED',
           'ESTIMATED_FLUX', 'ESTIMATED_CURRENT', 'VOLTAGE_COMMAND', 'DC_BUS', 'TRUTH_DC_BUS',
           'CLOCK', 'DIAGNOSTICS',
           'SPEED_REFERENCE', 'DRIVE_RESET', 'RESET_FAULT', 'CONTROLLER_TRANSITIONS',
           'RECORDER_MATCHED', 'SAMPLE_TOPICS',
           'RECORDED', 'NODE_TOPICS', 'REPLAY_INPUTS', 'REPLAY_TRUTH',
           'REPLAY_SENSED', 'REPLAY_BUS', 'STAMPED_TYPES']

VECTOR3_STAMPED = 'geometry_msgs/msg/Vector3Stamped'
JOINT_STATE = 'sensor_msgs/msg/JointState'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
STAMPED_TYPES = frozenset({VECTOR3_STAMPED, JOINT_STATE})    # header stamp = sample time


@dataclass(frozen=True)
class QosSpec:
    """The offered QoS of a topic, as rosbag2 metadata version 9 records it."""

    reliability: str = 'reliable'
    durability: str = 'volatile'
    history: str = 'keep_last'
    depth: int = 12000

    def as_dict(self) -> dict:
        """Return the rosbag2 v9 mapping (``offered_qos_profiles`` list item)."""
        inf = {'sec': 2147483647, 'nsec': 4294967295}
        return {'history': self.history, 'depth': self.depth, 'reliability': self.reliability,
                'durability': self.durability, 'deadline': dict(inf), 'lifespan': dict(inf),
                'liveliness': 'automatic', 'liveliness_lease_duration': dict(inf),
                'avoid_ros_namespace_conventions': False}


@dataclass(frozen=True)
class Topic:
    """One topic: ``frame_id`` of a Vector3Stamped, ``joints`` of a JointState."""

    name: str
    msgtype: str
    frame_id: str = ''
    joints: tuple[str, ...] = ()
    qos: QosSpec = QosSpec()


def _v3(name: str, frame_id: str) -> Topic:
    return Topic(name, VECTOR3_STAMPED, frame_id=frame_id)


def _joints(name: str, *joints: str) -> Topic:
    return Topic(name, JOINT_STATE, joints=joints)


PHASE_CURRENTS = _v3('plant/phase_currents', 'stator_abc')         # i_a, i_b, i_c (A)
# the voltage reference the inverter applied over (k-1, k]: the command it took, zero with its
# gates off (what the drive's modulator knows; the controller checks its commands against it)
APPLIED_VOLTAGE = _v3('plant/applied_voltage', 'stator_ab')        # u_alpha, u_beta, 0 (V)
# the voltage the inverter put on the motor's terminals over (k-1, k]: the reference through
# its limit, dead time and device drop (what a drive with voltage sensing measures)
TERMINAL_VOLTAGE = _v3('plant/terminal_voltage', 'stator_ab')      # u_alpha, u_beta, 0 (V)
ENCODER = _joints('plant/encoder', 'rotor')                        # angle (rad), speed (rad/s)
TRUTH_ROTOR = _joints('plant/truth/rotor', 'rotor', 'load')        # angle, speed, torque
TRUTH_STATOR_CURRENT = _v3('plant/truth/stator_current', 'stator_ab')
TRUTH_ROTOR_FLUX = _v3('plant/truth/rotor_flux', 'stator_ab')
# rotor: flux angle, speed, torque; flying_start: position 1 while the estimator's speed search
# runs (the speed is its best candidate so far: the controller holds its command), else 0
ESTIMATED_SPEED = _joints('estimator/speed', 'rotor', 'flying_start')
ESTIMATED_FLUX = _v3('estimator/rotor_flux', 'stator_ab')          # psi_alpha, psi_beta, |psi|
ESTIMATED_CURRENT = _v3('estimator/stator_current', 'stator_ab')
VOLTAGE_COMMAND = _v3('controller/voltage_command', 'stator_ab')   # u_alpha, u_beta, 0 (V)
# a plant with a DC link (plant.dc_link): the bus voltage its sensor measured at the sample (the
# controller's limit, the estimator's compensation), and the link's truth
DC_BUS = _v3('plant/dc_bus', 'dc_bus')                             # u_dc measured, 0, 0 (V)
TRUTH_DC_BUS = _v3('plant/truth/dc_bus', 'dc_bus')                 # u_dc (V), i_choke, i_dc (A)
CLOCK = Topic('/clock', CLOCK_TYPE, qos=QosSpec(depth=100))
DIAGNOSTICS = Topic('/diagnostics', DIAGNOSTICS_TYPE, qos=QosSpec(depth=10))
# not recorded by default: inputs of the loop and its fault protocol. The speed reference is
# best effort, the newest only: a burst of them is dropped by the reader instead of competing
# with the loop's samples (no repairs)
SPEED_REFERENCE = Topic('controller/speed_reference', 'std_msgs/msg/Float64',
                        qos=QosSpec(reliability='best_effort', depth=1))
DRIVE_RESET = Topic('plant/drive_reset', 'std_msgs/msg/Header', frame_id='reset_fault',
                    qos=QosSpec(durability='transient_local', depth=1))   # a late node sees it
RESET_FAULT = 'plant/reset_fault'                                  # std_srvs/srv/Trigger
# the controller's lifecycle transitions (rcl_lifecycle publishes them on ~/transition_event,
# reliable, keep-last 10): the plant turns the inverter off when the controller leaves active
CONTROLLER_TRANSITIONS = Topic('controller/transition_event',
                               'lifecycle_msgs/msg/TransitionEvent', qos=QosSpec(depth=10))
# imdrive-record: the recorded topics whose every publisher it has matched (space-separated);
# a launcher starts the loop once its topics are there (no first sample lost)
RECORDER_MATCHED = Topic('recorder/matched', 'std_msgs/msg/String',
                         qos=QosSpec(durability='transient_local', depth=1))

# one message per sample; each has a block twin, ``wire.blocks`` (what imdrive-record takes)
SAMPLE_TOPICS = (PHASE_CURRENTS, APPLIED_VOLTAGE, TERMINAL_VOLTAGE, ENCODER, TRUTH_ROTOR,
                 TRUTH_STATOR_CURRENT, TRUTH_ROTOR_FLUX, ESTIMATED_SPEED, ESTIMATED_FLUX,
                 ESTIMATED_CURRENT, VOLTAGE_COMMAND, DC_BUS, TRUTH_DC_BUS)
# everything the three nodes publish (what imdrive-record records by default)
RECORDED = (PHASE_CURRENTS, APPLIED_VOLTAGE, TERMINAL_VOLTAGE, ENCODER, TRUTH_ROTOR,
            TRUTH_STATOR_CURRENT, TRUTH_ROTOR_FLUX, ESTIMATED_SPEED, ESTIMATED_FLUX,
            ESTIMATED_CURRENT, VOLTAGE_COMMAND, DC_BUS, TRUTH_DC_BUS, CLOCK, DIAGNOSTICS)
NODE_TOPICS = {t.name: t.msgtype for t in RECORDED}
# what the replay needs (role -> topic as recorded); truth is optional
REPLAY_INPUTS = {'currents': '/' + PHASE_CURRENTS.name, 'voltage': '/' + APPLIED_VOLTAGE.name,
                 'encoder': '/' + ENCODER.name}
REPLAY_TRUTH = {'rotor': '/' + TRUTH_ROTOR.name, 'flux': '/' + TRUTH_ROTOR_FLUX.name}
# what the replay reads when told the drive senses its voltage (--voltage applied)
REPLAY_SENSED = {'terminal': '/' + TERMINAL_VOLTAGE.name}
# what it reads when the bag has it: the measured bus (a drive with a DC link)
REPLAY_BUS = {'bus': '/' + DC_BUS.name}
