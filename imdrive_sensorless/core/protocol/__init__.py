"""
The loop protocol of the three nodes, as pure state machines the nodes call.

Messages (``docs/design.md``, "The loop"): the plant publishes sample ``k`` (currents, the
voltage applied over ``(k-1, k]``, encoder) stamped ``k T_s``; the estimator pairs currents and
voltage of ``k`` and publishes its estimate of ``k``; the controller pairs currents, applied
voltage and feedback of ``k`` and publishes the command stamped ``k``; the plant applies the
command of its present sample and steps. Everything that can go wrong between them -- a stamp
far ahead or behind, a duplicate, a NaN, a missing command, a process restarted, a fault reset
-- is decided here, so that ``imdrive-sim --faults`` (``core.sim.fault_sim``) runs the very
rules the nodes run, offline.

Rules
-----
* Stamps: a reader takes sample ``k`` of a stream when ``k`` is newer than its last completed
  sample and at most ``max_gap`` samples ahead of the newest it took; anything else is
  rejected and counted by reason (``future``, ``past``, ``duplicate``, ``conflict``). A rejected
  stamp, or a NaN, never moves the reader's notion of "now". A *consistent* new time line
  (``confirm`` successive samples with finite values, e.g. a plant restarted from 0)
  re-anchors the reader, logged; a NaN sample never counts towards a new time line. A
  reader of several streams counts a sample of the new line only once every stream has it,
  and a sample taken on the present line starts the count again: a participant forging one
  stream (old-stamped currents) cannot move the loop's time line, and a real new line is one
  the old line has left.
* Values: a non-finite value is counted (``nonfinite``); a finite value of the same sample
  and stream that arrives while the sample waits replaces it. A sample holding a NaN is taken
  only as the next sample and only with a finite value beside it (every sample of the loop
  has one: the plant's applied voltage); NaNs alone wait for the real values. The estimator
  treats a non-finite sample as missing (prediction only, then the speed law waits as many
  samples); the controller does not step its PI on it and sends its last voltage vector
  turned on by its last rotation per sample.
* Commands: the plant applies only a finite command within ``u_limit`` for its present sample;
  any other is rejected, counted, and treated as missing. No command for ``timeout_s``: the
  inverter is off and the plant steps on slowly (one sample per ``off_step_s``).
* The controller controls sample ``k`` unless sample ``k+1`` already came (the plant
  has left ``k``); a PI step whose command the plant did not apply is undone. A speed reference
  outside ``+-reference_limit`` or not finite is rejected. A non-finite command is never sent:
  the cascade is reset and 0 V is sent (counted, ERROR).
* The estimator's flying start (``core.estimation.flying_start``) is checked after the
  hand-over for ``verify`` samples: an estimate that leaves the searched range or diverges
  starts a new search. A divergence later on starts one too (at most once per ``verify``
  samples).
* A fault reset announced by the plant at sample ``k`` (``plant/drive_reset``) restarts the
  estimator (with a flying start) and the controller's integrators at ``k``.

Every state change is an :class:`Event` (level, sample, text) in ``events``, for the node to log
once; counters keep the totals for the diagnostics.
"""

from .controller_side import ControllerLoop
from .estimator_side import EstimatorLoop, FlyingStartSettings, VoltageInput
from .events import ERROR, Event, EventLog, INFO, WARN
from .pairing import finite, SamplePairing, StampGate
from .plant_side import CommandGate, PlantLoop

__all__ = ['Event', 'EventLog', 'StampGate', 'SamplePairing', 'CommandGate', 'PlantLoop',
           'EstimatorLoop', 'VoltageInput', 'ControllerLoop', 'FlyingStartSettings', 'finite',
           'INFO', 'WARN', 'ERROR']
