"""
The ``plant`` node: executable ``plant_node``.

Foundation stage: the node starts under its name, declares the read-only sample period and
spins; its topics, parameters and core wiring are built by the ROS-nodes issue (#6).
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from ._skeleton import spin_node
from ..core.plant import CONTROL_PERIOD_S


class PlantNode(Node):
    """Plant node (name ``plant``)."""

    def __init__(self) -> None:
        super().__init__('plant')
        self.declare_parameter(
            'sample_period_s', CONTROL_PERIOD_S,
            ParameterDescriptor(description='Control and estimation period (s)', read_only=True))
        self.get_logger().info('plant node up (sample period %.3g s)'
                               % self.get_parameter('sample_period_s').value)


def main(args=None) -> None:
    """Entry point of ``ros2 run imdrive_sensorless plant_node``."""
    spin_node(PlantNode, args)


if __name__ == '__main__':
    main()
