"""Thin rclpy adapters over the core: messages <-> core calls, parameters, QoS, diagnostics."""
