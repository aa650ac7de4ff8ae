"""The algorithm core: plain numpy and CasADi, never rclpy.

One piece of the paper (Zhang & Kayacan, KiDeePC) or one job a module:

- :mod:`.model`              UGV kinematics (1), dynamics (2), Euler step; angle wrapping
- :mod:`.plants`             the simulated robots behind one interface (analytic, MuJoCo)
- :mod:`.excitation`         multi-sine collection input, persistency of excitation
- :mod:`.identification`     the identified NMPC's ARX model, fitted on the collection
- :mod:`.data`               sliding window of the last T samples, Hankel matrices H_L
- :mod:`.hankel_basis`       the reduced form's low-rank basis of the Hankel data
- :mod:`.reference`          figure-eight, circle, timed waypoints, planner paths, a stop
- :mod:`.problems`           the problem types and shared weights and bounds
- :mod:`.problems_hankel`    KiDeePC (3a)-(3h) and DeePC in the paper's full Hankel form
- :mod:`.problems_reduced`   KiDeePC and DeePC in the reduced form
- :mod:`.problems_nmpc`      the model-based NMPCs (nominal, true, identified)
- :mod:`.builders`           the problem and the solver the settings name
- :mod:`.solvers`            IPOPT full solve and Gauss-Newton real-time iteration
- :mod:`.reduced_rti_solver` the reduced form's real-time iteration, in numpy
- :mod:`.conic`              the QP solver plugins and their options
- :mod:`.buffered_function`  a CasADi function evaluated into preallocated buffers
- :mod:`.pose_residual`      the kinematic residual (3a)/(3d) in the reduced coordinates
- :mod:`.pose_kernel`        its compiled loops (numba)
- :mod:`.kkt_kernel`         the reduced RTI's equality-constrained step, compiled
- :mod:`.metric_kernel`      the basis slide's update of the metric inverse, compiled
- :mod:`.controller`         the receding-horizon loop of Algorithm 1, fallback
- :mod:`.supervisor`         one call a tick: safety rules, counters and health
- :mod:`.odometry`           the odometry gate, the state between samples
- :mod:`.reference_gate`     whether a reference may be followed, and at what pace
- :mod:`.data_pairing`       the wall clock's data pairs on the controller's grid
- :mod:`.trace`              the record of a run (``TickRecord``, ``Trace``)
- :mod:`.metrics`            Euclidean error, failures, smoothness, timing, verdict
- :mod:`.disturbance`        a MuJoCo disturbance's recovery against the undisturbed run
- :mod:`.config`             the settings schema, the single source of the parameters
- :mod:`.validation`         settings checked field by field and across fields
- :mod:`.dimensions`         the Hankel sizes and rules the settings imply
- :mod:`.params`             finding and reading params files into settings
- :mod:`.render_params`      ``config/*.yaml`` rendered from the schema
- :mod:`.experiment`         the offline closed loop, lock-stepped (the paper's)
- :mod:`.wall_clock`         the offline wall-clock loop, timed by a seeded model
- :mod:`.fleet_clock`        one ROS time for several lock-stepped sims
"""
