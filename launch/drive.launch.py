"""
The drive: plant_node, estimator_node and controller_node (and the recorder on request).

    ros2 launch imdrive_sensorless drive.launch.py [scenario:=paper-step-detuned]
        [estimator:=rdkf+rs|rdkf|dkf|ekf|mras|rfo|PRESET] [feedback:=sensorless|sensored]
        [namespace:=/drive1]
        [record:=true bag:=DIR] [publish_clock:=true|false] [log_level:=info]

Each node reads its params file from ``share/imdrive_sensorless/config`` and the launch
arguments over it. The plant waits for its subscribers (the loop starts with every node
matched), runs the scenario to its end and exits; the launch then stops the others. Ctrl-C
stops every node cleanly.
"""

from imdrive_sensorless.nodes.launch_arguments import DRIVE
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, GroupAction, Shutdown
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node, PushRosNamespace
from launch_ros.substitutions import FindPackageShare


def _params(node: str):
    return PathJoinSubstitution([FindPackageShare('imdrive_sensorless'), 'config',
                                 f'{node}.yaml'])


def generate_launch_description() -> LaunchDescription:
    """Return the drive's launch description (see the module docstring)."""
    arg = LaunchConfiguration
    log = ['--log-level', arg('log_level')]
    scenario = {'scenario': arg('scenario')}
    record = IfCondition(arg('record'))

    def plant(wait: int, condition):
        return Node(package='imdrive_sensorless', executable='plant_node', name='plant',
                    parameters=[_params('plant'), scenario,
                                {'exit_when_done': True, 'wait_for_subscribers': wait,
                                 'publish_clock': arg('publish_clock')}],
                    ros_arguments=log, output='screen', condition=condition, on_exit=Shutdown(
                        reason='the plant ran the scenario to its end'))

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, default, text in DRIVE),
        GroupAction([
            PushRosNamespace(arg('namespace')),
            Node(package='imdrive_sensorless', executable='estimator_node', name='estimator',
                 parameters=[_params('estimator'), scenario, {'kind': arg('estimator')}],
                 ros_arguments=log, output='screen'),
            Node(package='imdrive_sensorless', executable='controller_node', name='controller',
                 parameters=[_params('controller'), scenario, {'feedback': arg('feedback')}],
                 ros_arguments=log, output='screen'),
            Node(package='imdrive_sensorless', executable='imdrive-record',
                 arguments=['--out', arg('bag'), '--quiet'], ros_arguments=log,
                 output='screen', condition=record),
            # the plant starts the loop once its subscribers are there: estimator and
            # controller, and the recorder when it records
            plant(2, UnlessCondition(arg('record'))),
            plant(3, record),
        ]),
    ])
