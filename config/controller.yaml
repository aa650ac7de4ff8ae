# Controller node parameters (ROS 2 params file). Values are the paper's (Zhang & Kayacan,
# Sec. III) except where marked (ours). The offline tools (kideepc experiment/bench) read this
# same file.
# Rendered from the specs in kideepc_ros/core/config.py by
# `python -m kideepc_ros.core.render_params --write config/`: change a default or a description
# there, not here. Each entry: description, [ROS type], unit, allowed range.
controller:
  ros__parameters:
    # kideepc (3a)-(3h), deepc (full-state Hankel) or nmpc (true model). [string] unit: -; one of kideepc|deepc|nmpc
    method: kideepc
    # rti: one Gauss-Newton QP per step; ipopt: full NLP solve. [string] unit: -; one of rti|ipopt
    solver: rti
    # CasADi conic plugin used by the rti solver. [string] unit: -; one of daqp|qpoases|osqp
    qp_solver: daqp
    # sliding: Hankel from the last T samples (Algorithm 1); fixed: offline data only. [string] unit: -; one of sliding|fixed
    hankel_update: sliding
    # reduced: decision z in the rank-r basis of [H_u; H_x; 1'] (size independent of T; ours); full: alpha with T - L + 1 entries (the paper's (3c)). [string] unit: -; one of reduced|full
    hankel_form: reduced
    # rank r of the reduced form; 0: for KiDeePC m L + p (T_ini + 1) + 1 regressors of which the data keeps m L + n + 1 (the order n estimated), for DeePC 1.3 (m L + n + 1) (n = 5). [integer] unit: -; >= 0, <= 2000
    hankel_rank: 0
    # reduced form: slides of the data window between eigendecompositions of D D' (the metric follows every slide; 0: never). [integer] unit: samples; >= 0, <= 100000
    basis_refresh: 100
    # reduced form: a refresh replaces the basis only if the window's eigenvalues have the gap lambda_r >= basis_gap lambda_(r+1) (weakly exciting noisy data keeps the old basis; 0: always). [double] unit: -; >= 0.0
    basis_gap: 100.0
    # reduced form: on: one subspace-iteration step of the basis every slide; auto: on for DeePC (its pose rows drift with the robot), off for KiDeePC (LTI: the behaviour's subspace does not move). [string] unit: -; one of auto|on|off
    basis_tracking: auto
    # reduced form: pca: leading eigenvectors of D D'; regression: graph of the ridge least-squares predictor of the future velocities from the inputs, the initial window's velocities and 1, the order chosen from the data (needs the default hankel_rank); causal: the same with each future velocity regressed on the inputs before it only; auto: causal for KiDeePC, pca for DeePC. [string] unit: -; one of auto|pca|regression|causal
    basis_estimate: auto
    # KiDeePC's pose propagation (3d): euler (the paper's, exact for its Euler-stepped plant), trapezoidal (mean velocity over each step: second order for a robot that moves continuously; the NMPC then also solves its lags exactly), auto: euler on the sim clock, trapezoidal on the wall clock (ours; docs/nodes.md). [string] unit: -; one of auto|euler|trapezoidal
    kinematics: auto
    # reduced KiDeePC: x_dyn at k = 0 in the kinematics (3d): measured (3b), or fitted: the prediction g at k = 0 (the data's least-squares estimate from the initial window). [string] unit: -; one of measured|fitted
    initial_velocity: measured
    # sliding window: a pair (u_k, x_k) with |u|, |v|, |omega| all <= this is not pushed when the last pushed pair was at rest too (a standstill would otherwise flood the window and lose persistency of excitation; rest samples are an equilibrium, so dropping repeats keeps the window a trajectory); 0: push all. [double] unit: -, m/s, rad/s; >= 0.0
    rest_tolerance: 0.001
    # controller period Ts. [double] unit: s; > 0.0, <= 1.0
    sample_time: 0.05
    # past window T_ini. [integer] unit: samples; >= 1, <= 50
    t_ini: 5
    # prediction horizon N. [integer] unit: samples; >= 1, <= 200
    horizon: 30
    # data window T (checked for persistency of excitation of order L + n). [integer] unit: samples; >= 2, <= 5000
    data_length: 150
    # diag(Q) on (p_x, p_y, theta). [double[]] unit: 1/m^2, 1/m^2, 1/rad^2; > 0.0
    q_weights: [50.0, 50.0, 10.0]
    # diag(R) on (u_v, u_omega). [double[]] unit: -; > 0.0
    r_weights: [1.0, 1.0]
    # regularisation of alpha. [double] unit: -; > 0.0
    lambda_alpha: 1.0e-6
    # reduced KiDeePC, regression basis: gain a tick of the estimate of a persistent input disturbance that makes the data model offset-free (0: none). [double] unit: -; >= 0.0, <= 1.0
    disturbance_gain: 0.5
    # penalty of the slack sigma (ours; the paper's 1e6 makes the initial window fit measurement noise exactly); reduced KiDeePC: its weight where the data model's residual variance is lambda_sigma_variance or more. [double] unit: -; > 0.0
    lambda_sigma: 30.0
    # reduced KiDeePC, regression basis: the slack's weight is lambda_sigma lambda_sigma_variance / s2 (s2 the data model's residual variance), kept within [lambda_sigma, this], and lambda_sigma for the first T_ini + 1 solves after a gap; equal to lambda_sigma: fixed (ours). [double] unit: -; > 0.0
    lambda_sigma_max: 100.0
    # reduced KiDeePC: the residual variance at and above which the slack's weight is lambda_sigma (about that of 1 cm / 0.01 odometry noise; ours). [double] unit: (m/s)^2; > 0.0
    lambda_sigma_variance: 1.2e-4
    # lower input bound (u_v, u_omega). [double[]] unit: -
    u_min: [-1.0, -1.0]
    # upper input bound (u_v, u_omega). [double[]] unit: -
    u_max: [1.0, 1.0]
    # lower bound on (v, omega). [double[]] unit: m/s, rad/s
    x_dyn_min: [0.0, -1.0]
    # upper bound on (v, omega). [double[]] unit: m/s, rad/s
    x_dyn_max: [1.0, 1.0]
    # mean of the collection's u_v: reference_speed (the reference's mean speed, kept within [amplitude, u_max - amplitude] so that u_v >= 0; ours) or offset (excitation_offset[0]). [string] unit: -; one of reference_speed|offset
    excitation_center: reference_speed
    # where the collection ends: reference_start (the periodic multi-sine shifted so that its last T_ini inputs average about the reference's initial (v, omega), the best-excited such shift; ours) or none (as the seed gives). [string] unit: -; one of reference_start|none
    excitation_handover: reference_start
    # reference_start: the last inputs of the collection cross-fade linearly to the reference's initial (v, omega), held for the last T_ini of them, so that tracking starts at the reference's speed; 0: no blend (ours). [integer] unit: samples; >= 0
    excitation_handover_samples: 25
    # mean of the multi-sine input (u_v, u_omega) during collection; u_v's only with excitation_center offset (ours: keeps v >= 0). [double[]] unit: -
    excitation_offset: [0.45, 0.0]
    # peak deviation of the multi-sine from its offset (ours). [double[]] unit: -; > 0.0
    excitation_amplitude: [0.35, 0.8]
    # seed of the multi-sine phases. [integer] unit: -; >= 0
    excitation_seed: 1
    # built-in reference (a nav_msgs/Path on ~/reference overrides it in the node). [string] unit: -; one of figure_eight|circle
    reference: figure_eight
    # figure-eight half-width and half-height (lobe radius) / circle radius (first value) (ours). [double[]] unit: m; > 0.0
    reference_size: [2.0, 1.0]
    # time for one loop of the reference (ours). [double] unit: s; > 0.0
    reference_period: 40.0
    # a stop of the built-in reference: its start (tracking time) and length; it slows down over 3 s before and speeds up over 3 s after (a waypoint dwell; length 0: none) (ours). [double[]] unit: s; >= 0.0
    reference_stop: [0.0, 0.0]
    # with reference_anchor robot: the built-in reference's start pose in the frame of the robot's pose when tracking starts (e.g. [-3, 0, 3.14159]: 3 m behind it, facing it; a large initial error) (ours). [double[]] unit: m, m, rad
    reference_offset: [0.0, 0.0, 0.0]
    # robot: the reference starts at the pose the collection phase ends in; origin: as defined. [string] unit: -; one of robot|origin
    reference_anchor: robot
    # the NMPC's velocity model: nominal (the lags model_tau_v, model_tau_omega), identified (lags, gains, offsets and input delays fitted to the collection data by least squares), true (the simulated plant's own model: offline only). [string] unit: -; one of nominal|identified|true
    nmpc_model: nominal
    # tau_v of the NMPC model (nmpc only: assumed known). [double] unit: s; > 0.0
    model_tau_v: 0.3
    # tau_omega of the NMPC model (nmpc only). [double] unit: s; > 0.0
    model_tau_omega: 0.2
    # IPOPT iteration cap. [integer] unit: -; >= 1, <= 10000
    max_iterations: 100
    # solver time cap per step (IPOPT wall time; keeps a tick inside its period). [double] unit: s; > 0.0
    max_solve_time: 0.04
    # Gauss-Newton QPs per step (rti); 1 is real-time iteration. [integer] unit: -; >= 1, <= 20
    gn_iterations: 1
    # further Gauss-Newton QPs a step may take when the first moved the first input by more than gn_step_tolerance (globalised RTI) (ours). [integer] unit: -; >= 0, <= 20
    gn_extra_iterations: 2
    # change of the first input (against the previous plan) that calls for another QP (ours). [double] unit: -; > 0.0
    gn_step_tolerance: 0.1
    # Hessian of the rti QPs in the reduced form: exact (the kinematic residual's curvature added to J'J where the QP stays convex; no chattering far from the reference) or gauss_newton (J'J only); the full form and NMPC use gauss_newton (ours). [string] unit: -; one of exact|gauss_newton
    rti_hessian: exact
    # Gauss-Newton QPs at the first tracking step (no previous plan to linearise about). [integer] unit: -; >= 1, <= 100
    warmup_iterations: 10
    # failed solves in a row served from the shifted previous plan before commanding zero. [integer] unit: -; >= 0, <= 1000
    max_consecutive_failures: 5
    # odometry older than this (by stamp or by receive time) stops the robot (ours: with ticks every Ts the zero command follows a dead source within odom_timeout + Ts + one odometry period, 0.27 s at 50 Hz). [double] unit: s; > 0.0
    odom_timeout: 0.2
    # odometry stamped further than this ahead of the tick is refused (clock offset allowance). [double] unit: s; >= 0.0, <= 1.0
    odom_future_tolerance: 0.05
    # odometry that moved further than the bounds allow since the last accepted sample by more than this (position, heading) is a glitch: ignored, or after 3 consistent such samples a re-based frame (ours). [double[]] unit: m, rad; > 0.0
    odom_jump_tolerance: [0.2, 0.3]
    # a nav_msgs/Path on ~/reference with more poses is refused unread (a long path must not stall the tick). [integer] unit: -; >= 2, <= 1000000
    max_reference_poses: 5000
    # accept a reference whose frame_id is not the odometry's (no tf here: it is then used as if in the odometry's frame). [bool] unit: -
    reference_any_frame: false
    # a reference faster than the (v, omega) bounds: scale (slow it down in time until it fits) or refuse. [string] unit: -; one of scale|refuse
    infeasible_reference: scale
    # cruise speed of a reference path without timing (equal or zero stamps, as a planner sends it; an x,y waypoint file) (ours). [double] unit: m/s; > 0.0, <= 10.0
    path_speed: 0.3
    # acceleration bound of such a path (ours). [double] unit: m/s^2; > 0.0
    path_acceleration: 0.5
    # |omega| bound of such a path: corners sharper than 60 deg are turned in place, bends at v <= rate / curvature (ours). [double] unit: rad/s; > 0.0
    path_turn_rate: 0.5
    # how far a rounded bend of such a path may cut inside its vertex (ours). [double] unit: m; >= 0.0
    path_corner_tolerance: 0.05
    # a reference that starts further than this from the robot is followed with a WARN. [double] unit: m; > 0.0
    reference_start_distance: 1.0
    # wall clock: a tick's data pair takes the state at its scheduled time interpolated between odometry samples at most this far apart; without such a pair it stays out of the data window (ours: a busy computer delays odometry by up to ~0.1 s now and then, and a column needs L pairs in a row). [double] unit: s; > 0.0, <= 1.0
    odom_gap_tolerance: 0.15
    # wall: 20 Hz wall timer; sim: ROS time from /clock (set use_sim_time too). [string] unit: -; one of wall|sim
    clock_mode: wall
    # SCHED_FIFO priority of every thread once configured, so other work on the machine does not delay the ticks (as ros2_control's controller manager); on both clocks, except in a lock-stepped fleet process; WARN and normal priority where not permitted; 0: off (ours). [integer] unit: -; >= 0, <= 99
    realtime_priority: 50
    # configure and activate at start-up (false: wait in 'unconfigured' for a lifecycle manager, as nav2's nodes do). [bool] unit: -
    autostart: true
    # publish cmd_vel as geometry_msgs/TwistStamped (nav2's and ros2_control's diff drive default on Jazzy) instead of Twist. [bool] unit: -
    stamped_commands: false
