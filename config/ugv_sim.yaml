# Simulated UGV parameters (ROS 2 params file): the paper's plant, Sec. III.
# Rendered from the specs in kideepc_ros/core/config.py by
# `python -m kideepc_ros.core.render_params --write config/`: change a default or a description
# there, not here. Each entry: description, [ROS type], unit, allowed range.
ugv_sim:
  ros__parameters:
    # Euler step Ts of the plant. [double] unit: s; > 0.0, <= 1.0
    sample_time: 0.05
    # linear-velocity lag; writable while running (wall clock and sim clock alike: a payload changes the robot, the controller is not told). [double] unit: s; > 0.0
    tau_v: 0.3
    # angular-velocity lag; writable while running. [double] unit: s; > 0.0
    tau_omega: 0.2
    # start (p_x, p_y, theta). [double[]] unit: m, m, rad
    initial_pose: [0.0, 0.0, 0.0]
    # the simulated robot: lag (the paper's first-order velocity lags), delay (lags behind an input delay), second_order (an underdamped drive), deadband_drag (deadband, gain and quadratic drag), slip (speed-dependent turning slip), payload (slower lags), mujoco (a physics-simulated differential drive). [string] unit: -; one of lag|delay|second_order|deadband_drag|slip|payload|mujoco
    plant: lag
    # delay plant: input delay in sample times Ts. [integer] unit: samples; >= 0, <= 50
    delay_steps: 2
    # second_order plant: natural frequency of the (v, omega) drives. [double[]] unit: rad/s; > 0.0
    drive_frequency: [6.0, 8.0]
    # second_order plant: damping ratio of the (v, omega) drives. [double[]] unit: -; > 0.0
    drive_damping: [0.4, 0.4]
    # deadband_drag plant: steady-state gain of (u_v, u_omega) past the deadband. [double[]] unit: -; > 0.0
    drive_gain: [1.2, 1.1]
    # deadband_drag plant: |u| below this moves nothing. [double[]] unit: -; >= 0.0, <= 0.5
    deadband: [0.05, 0.05]
    # deadband_drag plant: quadratic drag c in dv/dt = (g db(u) - v - c v|v|) / tau. [double[]] unit: s/m, s/rad; >= 0.0
    drag: [0.6, 0.3]
    # slip plant: (c_v, c_omega): the drive reaches u_v (1 - c_v |omega|) and u_omega / (1 + c_omega v^2). [double[]] unit: s/rad, s^2/m^2; >= 0.0
    slip: [0.25, 1.5]
    # payload plant: the lags tau_v, tau_omega times this. [double] unit: -; > 0.0
    payload_scale: 2.0
    # mujoco plant: the packaged model, turtlebot3 (~1 kg) or jackal (~16 kg). [string] unit: -; one of turtlebot3|jackal
    mujoco_robot: jackal
    # mujoco plant: physics time step (implicitfast). [double] unit: s; >= 0.0001, <= 0.005
    mujoco_timestep: 0.002
    # mujoco plant: each wheel's speed loop: velocity (the packaged proportional servo, torque kv (target - speed): a first-order lag) or pi (an integrating servo, MuJoCo's intvelocity: torque kp (integrated target - wheel angle) - kd speed, a second-order response set by mujoco_wheel_loop). [string] unit: -; one of velocity|pi
    mujoco_wheel_servo: velocity
    # mujoco plant, pi servo: natural frequency and damping ratio of each wheel's speed loop on the robot's straight-line inertia. [double[]] unit: rad/s, -; > 0.0, <= 100.0
    mujoco_wheel_loop: [6.0, 0.5]
    # mujoco plant: an external force on the chassis: start (plant time), duration, world (f_x, f_y); duration 0: none. [double[]] unit: s, s, N, N
    push: [0.0, 0.0, 0.0, 0.0]
    # mujoco plant: a region (x_min, y_min, x_max, y_max) where the wheels' friction is scaled by the last value; an empty region: none. [double[]] unit: m, m, m, m, -
    slippery_patch: [0.0, 0.0, 0.0, 0.0, 1.0]
    # mujoco plant: from this plant time on, the left wheel's force limit times the second value (1: none). [double[]] unit: s, -
    weak_motor: [0.0, 1.0]
    # commands are clipped to [u_min, u_max]. [double[]] unit: -
    u_min: [-1.0, -1.0]
    # upper clip of (u_v, u_omega). [double[]] unit: -
    u_max: [1.0, 1.0]
    # odometry pose noise std. [double[]] unit: m, m, rad; >= 0.0
    pose_noise_std: [0.0, 0.0, 0.0]
    # odometry twist noise std. [double[]] unit: m/s, rad/s; >= 0.0
    twist_noise_std: [0.0, 0.0]
    # seed of the measurement noise. [integer] unit: -; >= 0
    noise_seed: 0
    # a command older than this is no longer applied (as ros2_control's diff drive). [double] unit: s; > 0.0
    cmd_timeout: 0.5
    # wall: real time, odometry at odom_rate; sim: publish /clock and step Ts (Euler) when the command for the step has arrived. [string] unit: -; one of wall|sim
    clock_mode: wall
    # wall clock: odometry messages a second (the plant integrates the time that passed between them; common diff-drive bases publish at 50 Hz) (ours). [double] unit: Hz; > 0.0, <= 1000.0
    odom_rate: 50.0
    # wall clock: a command acts from its publication time (published: a base on its own hardware, which a stall of this computer does not delay) or from when this node's callback receives it (received: a base sharing the busy computer) (ours). [string] unit: -; one of published|received
    command_timing: published
    # sim clock: wall time to wait for the command before stepping anyway. [double] unit: s; > 0.0
    step_timeout: 1.0
    # odom (and, sim clock, /clock) subscribers to wait for before the first step, 10 s at most (kideepc demo asks for 2 when it records: the controller and the recorder). [integer] unit: -; >= 1, <= 100
    subscribers: 1
    # wall clock: SCHED_FIFO priority of every thread once configured (the simulated base stands for hardware, which other work on the computer does not slow down); below the controller's 50 so that it never holds up a tick; WARN and normal priority where not permitted; 0: off (ours). [integer] unit: -; >= 0, <= 99
    realtime_priority: 49
    # configure and activate at start-up (false: wait in 'unconfigured' for a lifecycle manager). [bool] unit: -
    autostart: true
    # expect cmd_vel as geometry_msgs/TwistStamped (nav2's and ros2_control's diff drive default on Jazzy) instead of Twist. [bool] unit: -
    stamped_commands: false
