"""Starting the package's nodes as processes (no ROS launch on PyPI): children in their own
process groups, leased ROS domains, and following a run's diagnostics from outside.

- :mod:`.processes`  start/stop child nodes, isolated environments, shared-memory clean-up
- :mod:`.domain`     advisory leases of ROS domain ids
- :mod:`.follow`     an rclpy node that collects the controller's tick records
- :mod:`.signals`    SIGINT/SIGTERM as a request to stop a loop that spins rclpy
"""
