"""KiDeePC for mobile robots as a ROS 2 Jazzy package.

``kideepc_ros.core`` holds the method (no ROS imports); ``kideepc_ros.nodes`` holds the
thin rclpy adapters; ``kideepc_ros.cli`` is the ``kideepc`` command.
"""

__version__ = "0.1.0"
