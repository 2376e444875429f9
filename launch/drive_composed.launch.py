"""
The drive in one process: ``imdrive-stack`` (plant, estimator and controller on one executor).

    ros2 launch imdrive_sensorless drive_composed.launch.py [scenario:=...] [estimator:=...]
        [feedback:=...] [namespace:=/drive1] [log_level:=info] [mode:=realtime]
        [realtime_factor:=1.0]

The same nodes, parameters files and arguments as ``drive.launch.py``; the plant runs the
scenario to its end and the launch ends with it.
"""

from imdrive_sensorless.nodes.launch_arguments import COMPOSED
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction, Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node, PushRosNamespace
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    """Return the composed drive's launch description (see the module docstring)."""
    arg = LaunchConfiguration
    share = FindPackageShare('imdrive_sensorless')
    files = []
    for node in ('plant', 'estimator', 'controller'):
        files += ['--params-file', PathJoinSubstitution([share, 'config', f'{node}.yaml'])]
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, default, text in COMPOSED),
        GroupAction([
            PushRosNamespace(arg('namespace')),
            # one process, three nodes: the settings of one node are addressed to it by name
            Node(package='imdrive_sensorless', executable='imdrive-stack', output='screen',
                 ros_arguments=[*files, '--log-level', arg('log_level'),
                                '-p', ['scenario:=', arg('scenario')],
                                '-p', ['estimator:kind:=', arg('estimator')],
                                '-p', ['controller:feedback:=', arg('feedback')],
                                '-p', ['plant:mode:=', arg('mode')],
                                '-p', ['plant:realtime_factor:=', arg('realtime_factor')],
                                '-p', 'plant:exit_when_done:=true',
                                '-p', 'plant:wait_for_subscribers:=2'],
                 on_exit=Shutdown(reason='the stack ran the scenario to its end')),
        ]),
    ])
