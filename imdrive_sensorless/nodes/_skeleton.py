"""Shared start-up and shutdown for the package's nodes (ros2/examples pattern)."""

from __future__ import annotations

from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def spin_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> None:
    """Initialise rclpy, spin the node the factory builds, shut down cleanly on SIGINT/SIGTERM."""
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
