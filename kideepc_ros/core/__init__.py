"""The algorithm core: plain numpy and CasADi, never rclpy.

Each module holds one piece of the paper (Zhang & Kayacan, KiDeePC):

- :mod:`.model`       UGV kinematics (1), dynamics (2), Euler step
- :mod:`.plant`       the simulated UGV (model + input clipping + measurement noise)
- :mod:`.excitation`  multi-sine collection input and persistency-of-excitation check
- :mod:`.data`        sliding window of the last T samples and Hankel matrices H_L
- :mod:`.reference`   figure-eight, circle and timed-waypoint references
- :mod:`.problems`    KiDeePC (3a)-(3h), conventional DeePC, model-based NMPC
- :mod:`.solvers`     full IPOPT solve and Gauss-Newton real-time iteration (one QP)
- :mod:`.controller`  the receding-horizon loop of Algorithm 1
- :mod:`.metrics`     Euclidean error, failures, smoothness, timing statistics
- :mod:`.config`      ROS 2 params YAML -> validated settings
- :mod:`.experiment`  the offline closed loop (controller against the simulated plant)
"""
