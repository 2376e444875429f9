"""
imdrive_sensorless: sensorless induction-motor drive (RDKF + TLS EXIN) for ROS 2 Jazzy.

Layout (README.md, "Layout"; a test checks that both name every subpackage): ``core``
(physics and algorithms, no ROS), ``wire`` (the message contract), ``nodes`` (rclpy adapters),
``bag`` (MCAP and rosbag2 I/O), ``sweep_runner`` (sweep backends and storage), ``live`` (the
Foxglove live view), ``cli`` (command-line entry points). Imports flow towards ``core``.
"""

__version__ = '0.1.0'
