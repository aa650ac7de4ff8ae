"""KiDeePC for mobile robots as a ROS 2 Jazzy package.

``kideepc_ros.core`` holds the method (no ROS imports); ``kideepc_ros.nodes`` holds the
thin rclpy adapters; ``kideepc_ros.cli`` is the ``kideepc`` command.
"""

import os

# Single-threaded BLAS unless the user chose otherwise. The controller's matrices are small
# (116 x 278); a threaded BLAS then only adds synchronisation, and with the other core busy
# it lengthens the step's tail several times (docs/methods.md, Solvers).
# This only takes effect when kideepc_ros is imported before numpy, as in its own commands.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

__version__ = "0.3.7"
