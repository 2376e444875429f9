"""
imdrive_sensorless: sensorless induction-motor drive (RDKF + TLS EXIN) for ROS 2 Jazzy.

Layout: ``core`` (physics and algorithms, no ROS), ``nodes`` (rclpy adapters), ``bag`` (MCAP and
rosbag2 I/O), ``cli`` (command-line entry points). Imports flow ``nodes/bag/cli -> core``.
"""

__version__ = '0.1.0'
