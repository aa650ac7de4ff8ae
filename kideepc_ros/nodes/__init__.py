"""Thin rclpy adapters over :mod:`kideepc_ros.core`: messages <-> numpy, timers, parameters."""
