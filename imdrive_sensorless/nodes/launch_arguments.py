"""
The launch files' arguments, one table: name, default, description.

``launch/drive.launch.py`` and ``launch/drive_composed.launch.py`` declare them from here; the
XML and YAML variants of the drive write them out, and ``test/test_launch_files.py`` checks
that they say the same. No ROS import (a launch file imports it before anything starts).
"""

from ..core.param_specs import DEFAULT_ESTIMATOR

__all__ = ['DRIVE', 'COMPOSED']

DRIVE = (
    ('scenario', 'paper-step-detuned', 'scenario name (config/scenarios) or .yaml path'),
    ('estimator', DEFAULT_ESTIMATOR, 'estimator kind (rdkf | dkf | ekf | mras | rfo) or shipped '
                                     'preset (config/presets/)'),
    ('feedback', 'sensorless', 'what closes the loop: sensorless | sensored'),
    ('namespace', '', 'namespace of the nodes and their topics (e.g. /drive1)'),
    ('record', 'false', 'record the run with imdrive-record: true | false'),
    ('bag', 'drive_bag', 'the bag directory when record:=true'),
    ('publish_clock', 'true', 'the plant publishes /clock: false on all drives of a graph '
                              'but one'),
    ('log_level', 'info', "the nodes' log level"),
)

# the one-process drive (imdrive-stack): no recorder, and it publishes /clock; its pace
COMPOSED = tuple(a for a in DRIVE
                 if a[0] in ('scenario', 'estimator', 'feedback', 'namespace', 'log_level')) + (
    ('mode', 'lockstep', "the plant's pace: lockstep | realtime (lockstep paced to the wall "
                         'clock, deadline misses counted) | free_run'),
    ('realtime_factor', '1.0', 'simulated s per wall s of mode realtime and free_run'),
)
