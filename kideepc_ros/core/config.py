"""The settings schema: every node's parameters with unit, description and allowed range.

``config/controller.yaml`` and ``config/ugv_sim.yaml`` use the ROS 2 parameter-file layout
(``<node>: {ros__parameters: {...}}``). The offline tools read the same files
(:mod:`~kideepc_ros.core.params`) and the nodes declare their parameters from the same field
specs, so an offline run and a ROS run of one YAML solve the same problem.

Every field carries its unit, description and allowed range in ``dataclasses.field`` metadata;
:func:`~kideepc_ros.core.validation.validate` checks them and raises :class:`ConfigError`
naming the parameter.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field


class ConfigError(ValueError):
    """A parameter is missing, of the wrong type or outside its allowed range."""


def _spec(default, unit: str, description: str, *, low=None, high=None, choices=None,
          length: int | None = None, low_open: bool = False, node_only: bool = False,
          required: bool = False, writable: bool = False):
    """Field with the metadata used for validation, ROS parameter descriptors and the YAML files.

    ``low``/``high`` bound a number (each element of a list); ``low_open`` makes the lower bound
    strict. ``choices`` lists the allowed strings; ``required`` refuses an empty string.
    ``length`` fixes the length of a list (``None``: any). ``writable``: the node lets it be
    set while it runs (every other parameter is read-only).
    """
    meta = {"unit": unit, "description": description, "low": low, "high": high,
            "choices": choices, "length": length, "low_open": low_open, "node_only": node_only,
            "required": required, "writable": writable}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class ControllerSettings:
    """Parameters of the receding-horizon controller (node ``controller``).

    Defaults are the paper's (Sec. III) unless the description says otherwise.
    """

    method: str = _spec("kideepc", "-", "kideepc (3a)-(3h), deepc (full-state Hankel) or nmpc "
                        "(true model)", choices=("kideepc", "deepc", "nmpc"))
    solver: str = _spec("rti", "-", "rti: one Gauss-Newton QP per step; ipopt: full NLP solve",
                        choices=("rti", "ipopt"))
    qp_solver: str = _spec("daqp", "-", "CasADi conic plugin used by the rti solver",
                           choices=("daqp", "qpoases", "osqp"))
    hankel_update: str = _spec("sliding", "-", "sliding: Hankel from the last T samples "
                               "(Algorithm 1); fixed: offline data only",
                               choices=("sliding", "fixed"))
    hankel_form: str = _spec("reduced", "-", "reduced: decision z in the rank-r basis of "
                             "[H_u; H_x; 1'] (size independent of T; ours); full: alpha with "
                             "T - L + 1 entries (the paper's (3c))",
                             choices=("reduced", "full"))
    hankel_rank: int = _spec(0, "-", "rank r of the reduced form; 0: for KiDeePC m L + p "
                             "(T_ini + 1) + 1 regressors of which the data keeps m L + n + 1 "
                             "(the order n estimated), for DeePC 1.3 (m L + n + 1) (n = 5)",
                             low=0, high=2000)
    basis_refresh: int = _spec(100, "samples", "reduced form: slides of the data window "
                               "between eigendecompositions of D D' (the metric follows every "
                               "slide; 0: never)", low=0, high=100000)
    basis_gap: float = _spec(100.0, "-", "reduced form: a refresh replaces the basis only "
                             "if the window's eigenvalues have the gap lambda_r >= basis_gap "
                             "lambda_(r+1) (weakly exciting noisy data keeps the old basis; "
                             "0: always)", low=0.0)
    basis_tracking: str = _spec("auto", "-", "reduced form: on: one subspace-iteration step "
                                "of the basis every slide; auto: on for DeePC (its pose rows "
                                "drift with the robot), off for KiDeePC (LTI: the behaviour's "
                                "subspace does not move)", choices=("auto", "on", "off"))
    basis_estimate: str = _spec("auto", "-", "reduced form: pca: leading eigenvectors of "
                                "D D'; regression: graph of the ridge least-squares predictor "
                                "of the future velocities from the inputs, the initial "
                                "window's velocities and 1, the order chosen from the data "
                                "(needs the default hankel_rank); causal: the same with each "
                                "future velocity regressed on the inputs before it only; "
                                "auto: causal for KiDeePC, pca for DeePC",
                                choices=("auto", "pca", "regression", "causal"))
    kinematics: str = _spec("auto", "-", "KiDeePC's pose propagation (3d): euler (the paper's, "
                            "exact for its Euler-stepped plant), trapezoidal (mean velocity "
                            "over each step: second order for a robot that moves "
                            "continuously; the NMPC then also solves its lags exactly), "
                            "auto: euler on the sim clock, trapezoidal on the wall clock "
                            "(ours; docs/nodes.md)",
                            choices=("auto", "euler", "trapezoidal"))
    initial_velocity: str = _spec("measured", "-", "reduced KiDeePC: x_dyn at k = 0 in the "
                                  "kinematics (3d): measured (3b), or fitted: the prediction "
                                  "g at k = 0 (the data's least-squares estimate from the "
                                  "initial window)", choices=("measured", "fitted"))
    rest_tolerance: float = _spec(1e-3, "-, m/s, rad/s", "sliding window: a pair (u_k, x_k) "
                                  "with |u|, |v|, |omega| all <= this is not pushed when the "
                                  "last pushed pair was at rest too (a standstill would "
                                  "otherwise flood the window and lose persistency of "
                                  "excitation; rest samples are an equilibrium, so dropping "
                                  "repeats keeps the window a trajectory); 0: push all",
                                  low=0.0)
    sample_time: float = _spec(0.05, "s", "controller period Ts", low=0.0, high=1.0,
                               low_open=True)
    t_ini: int = _spec(5, "samples", "past window T_ini", low=1, high=50)
    horizon: int = _spec(30, "samples", "prediction horizon N", low=1, high=200)
    data_length: int = _spec(150, "samples", "data window T (checked for persistency of "
                             "excitation of order L + n)", low=2, high=5000)
    q_weights: list[float] = _spec([50.0, 50.0, 10.0], "1/m^2, 1/m^2, 1/rad^2",
                            "diag(Q) on (p_x, p_y, theta)", low=0.0, length=3, low_open=True)
    r_weights: list[float] = _spec([1.0, 1.0], "-", "diag(R) on (u_v, u_omega)", low=0.0, length=2,
                            low_open=True)
    lambda_alpha: float = _spec(1.0e-6, "-", "regularisation of alpha", low=0.0, low_open=True)
    disturbance_gain: float = _spec(0.5, "-", "reduced KiDeePC, regression basis: gain a "
                                    "tick of the estimate of a persistent input disturbance "
                                    "that makes the data model offset-free (0: none)",
                                    low=0.0, high=1.0)
    lambda_sigma: float = _spec(30.0, "-", "penalty of the slack sigma (ours; the paper's "
                                "1e6 makes the initial window fit measurement noise exactly); "
                                "reduced KiDeePC: its weight where the data model's residual "
                                "variance is lambda_sigma_variance or more",
                                low=0.0, low_open=True)
    lambda_sigma_max: float = _spec(100.0, "-", "reduced KiDeePC, regression basis: the "
                                    "slack's weight is lambda_sigma lambda_sigma_variance / "
                                    "s2 (s2 the data model's residual variance), kept within "
                                    "[lambda_sigma, this], and lambda_sigma for the first "
                                    "T_ini + 1 solves after a gap; equal to lambda_sigma: "
                                    "fixed (ours)",
                                    low=0.0, low_open=True)
    lambda_sigma_variance: float = _spec(1.2e-4, "(m/s)^2", "reduced KiDeePC: the residual "
                                         "variance at and above which the slack's weight is "
                                         "lambda_sigma (about that of 1 cm / 0.01 odometry "
                                         "noise; ours)", low=0.0, low_open=True)
    u_min: list[float] = _spec([-1.0, -1.0], "-", "lower input bound (u_v, u_omega)", length=2)
    u_max: list[float] = _spec([1.0, 1.0], "-", "upper input bound (u_v, u_omega)", length=2)
    x_dyn_min: list[float] = _spec([0.0, -1.0], "m/s, rad/s", "lower bound on (v, omega)", length=2)
    x_dyn_max: list[float] = _spec([1.0, 1.0], "m/s, rad/s", "upper bound on (v, omega)", length=2)
    excitation_center: str = _spec("reference_speed", "-", "mean of the collection's u_v: "
                                   "reference_speed (the reference's mean speed, kept within "
                                   "[amplitude, u_max - amplitude] so that u_v >= 0; ours) or "
                                   "offset (excitation_offset[0])",
                                   choices=("reference_speed", "offset"))
    excitation_handover: str = _spec("reference_start", "-", "where the collection ends: "
                                     "reference_start (the periodic multi-sine shifted so "
                                     "that its last T_ini inputs average about the "
                                     "reference's initial (v, omega), the best-excited such "
                                     "shift; ours) or none (as the seed gives)",
                                     choices=("reference_start", "none"))
    excitation_handover_samples: int = _spec(25, "samples", "reference_start: the last "
                                             "inputs of the collection cross-fade linearly "
                                             "to the reference's initial (v, omega), held "
                                             "for the last T_ini of them, so that tracking "
                                             "starts at the reference's speed; 0: no blend "
                                             "(ours)", low=0)
    excitation_offset: list[float] = _spec([0.45, 0.0], "-", "mean of the multi-sine input "
                                    "(u_v, u_omega) during collection; u_v's only with "
                                    "excitation_center offset (ours: keeps v >= 0)", length=2)
    excitation_amplitude: list[float] = _spec([0.35, 0.8], "-", "peak deviation of the multi-sine "
                                       "from its offset (ours)", low=0.0, length=2,
                                       low_open=True)
    excitation_seed: int = _spec(1, "-", "seed of the multi-sine phases", low=0)
    reference: str = _spec("figure_eight", "-", "built-in reference (a nav_msgs/Path on "
                           "~/reference overrides it in the node)",
                           choices=("figure_eight", "circle"))
    reference_size: list[float] = _spec([2.0, 1.0], "m", "figure-eight half-width and half-height "
                                 "(lobe radius) / circle radius (first value) (ours)",
                                 low=0.0, length=2, low_open=True)
    reference_period: float = _spec(40.0, "s", "time for one loop of the reference (ours)",
                                    low=0.0, low_open=True)
    reference_stop: list[float] = _spec([0.0, 0.0], "s", "a stop of the built-in reference: "
                                        "its start (tracking time) and length; it slows "
                                        "down over 3 s before and speeds up over 3 s after "
                                        "(a waypoint dwell; length 0: none) (ours)",
                                        low=0.0, length=2)
    reference_offset: list[float] = _spec([0.0, 0.0, 0.0], "m, m, rad", "with reference_anchor "
                                          "robot: the built-in reference's start pose in the "
                                          "frame of the robot's pose when tracking starts "
                                          "(e.g. [-3, 0, 3.14159]: 3 m behind it, facing it; "
                                          "a large initial error) (ours)", length=3)
    reference_anchor: str = _spec("robot", "-", "robot: the reference starts at the pose the "
                                  "collection phase ends in; origin: as defined",
                                  choices=("robot", "origin"))
    nmpc_model: str = _spec("nominal", "-", "the NMPC's velocity model: nominal (the lags "
                            "model_tau_v, model_tau_omega), identified (lags, gains, offsets "
                            "and input delays fitted to the collection data by least "
                            "squares), true (the simulated plant's own model: offline only)",
                            choices=("nominal", "identified", "true"))
    model_tau_v: float = _spec(0.3, "s", "tau_v of the NMPC model (nmpc only: assumed "
                               "known)", low=0.0, low_open=True)
    model_tau_omega: float = _spec(0.2, "s", "tau_omega of the NMPC model (nmpc only)",
                                   low=0.0, low_open=True)
    max_iterations: int = _spec(100, "-", "IPOPT iteration cap", low=1, high=10000)
    max_solve_time: float = _spec(0.04, "s", "solver time cap per step (IPOPT wall time; "
                                  "keeps a tick inside its period)", low=0.0, low_open=True)
    gn_iterations: int = _spec(1, "-", "Gauss-Newton QPs per step (rti); 1 is real-time "
                               "iteration", low=1, high=20)
    gn_extra_iterations: int = _spec(2, "-", "further Gauss-Newton QPs a step may take when "
                                     "the first moved the first input by more than "
                                     "gn_step_tolerance (globalised RTI) (ours)", low=0,
                                     high=20)
    gn_step_tolerance: float = _spec(0.1, "-", "change of the first input (against the "
                                     "previous plan) that calls for another QP (ours)",
                                     low=0.0, low_open=True)
    rti_hessian: str = _spec("exact", "-", "Hessian of the rti QPs in the reduced form: "
                             "exact (the kinematic residual's curvature added to J'J where "
                             "the QP stays convex; no chattering far from the reference) or "
                             "gauss_newton (J'J only); the full form and NMPC use "
                             "gauss_newton (ours)", choices=("exact", "gauss_newton"))
    warmup_iterations: int = _spec(10, "-", "Gauss-Newton QPs at the first tracking step "
                                   "(no previous plan to linearise about)", low=1, high=100)
    max_consecutive_failures: int = _spec(5, "-", "failed solves in a row served from the "
                                          "shifted previous plan before commanding zero",
                                          low=0, high=1000)
    odom_timeout: float = _spec(0.2, "s", "odometry older than this (by stamp or by receive "
                                "time) stops the robot (ours: with ticks every Ts the zero "
                                "command follows a dead source within odom_timeout + Ts + "
                                "one odometry period, 0.27 s at 50 Hz)", low=0.0,
                                low_open=True, node_only=True)
    odom_future_tolerance: float = _spec(0.05, "s", "odometry stamped further than this ahead "
                                         "of the tick is refused (clock offset allowance)",
                                         low=0.0, high=1.0, node_only=True)
    odom_jump_tolerance: list[float] = _spec(
        [0.2, 0.3], "m, rad", "odometry that moved further than the bounds allow since the "
        "last accepted sample by more than this (position, heading) is a glitch: ignored, or "
        "after 3 consistent such samples a re-based frame (ours)", low=0.0, length=2,
        low_open=True, node_only=True)
    max_reference_poses: int = _spec(5000, "-", "a nav_msgs/Path on ~/reference with more poses "
                                     "is refused unread (a long path must not stall the tick)",
                                     low=2, high=1000000, node_only=True)
    reference_any_frame: bool = _spec(False, "-", "accept a reference whose frame_id is not the "
                                      "odometry's (no tf here: it is then used as if in the "
                                      "odometry's frame)", node_only=True)
    infeasible_reference: str = _spec("scale", "-", "a reference faster than the (v, omega) "
                                      "bounds: scale (slow it down in time until it fits) or "
                                      "refuse", choices=("scale", "refuse"), node_only=True)
    path_speed: float = _spec(0.3, "m/s", "cruise speed of a reference path without timing "
                              "(equal or zero stamps, as a planner sends it; an x,y waypoint "
                              "file) (ours)", low=0.0, high=10.0, low_open=True)
    path_acceleration: float = _spec(0.5, "m/s^2", "acceleration bound of such a path (ours)",
                                     low=0.0, low_open=True)
    path_turn_rate: float = _spec(0.5, "rad/s", "|omega| bound of such a path: corners sharper "
                                  "than 60 deg are turned in place, bends at v <= rate / "
                                  "curvature (ours)", low=0.0, low_open=True)
    path_corner_tolerance: float = _spec(0.05, "m", "how far a rounded bend of such a path may "
                                         "cut inside its vertex (ours)", low=0.0)
    reference_start_distance: float = _spec(1.0, "m", "a reference that starts further than "
                                            "this from the robot is followed with a WARN",
                                            low=0.0, low_open=True, node_only=True)
    odom_gap_tolerance: float = _spec(0.15, "s", "wall clock: a tick's data pair takes the "
                                      "state at its scheduled time interpolated between "
                                      "odometry samples at most this far apart; without such "
                                      "a pair it stays out of the data window (ours: a busy "
                                      "computer delays odometry by up to ~0.1 s now and then, "
                                      "and a column needs L pairs in a row)",
                                      low=0.0, high=1.0, low_open=True, node_only=True)
    clock_mode: str = _spec("wall", "-", "wall: 20 Hz wall timer; sim: ROS time from /clock "
                            "(set use_sim_time too)", choices=("wall", "sim"), node_only=True)
    realtime_priority: int = _spec(50, "-", "SCHED_FIFO priority of every thread once "
                                   "configured, so other work on the machine does not "
                                   "delay the ticks (as ros2_control's controller manager); "
                                   "on both clocks, except in a lock-stepped fleet process; "
                                   "WARN and normal priority where not permitted; 0: off "
                                   "(ours)", low=0, high=99, node_only=True)
    autostart: bool = _spec(True, "-", "configure and activate at start-up (false: wait in "
                            "'unconfigured' for a lifecycle manager, as nav2's nodes do)",
                            node_only=True)
    stamped_commands: bool = _spec(False, "-", "publish cmd_vel as geometry_msgs/TwistStamped "
                                   "(nav2's and ros2_control's diff drive default on Jazzy) "
                                   "instead of Twist", node_only=True)

    @property
    def window(self) -> int:
        """L = T_ini + N (samples)."""
        return self.t_ini + self.horizon


@dataclass
class SimSettings:
    """Parameters of the simulated UGV (node ``ugv_sim``)."""

    sample_time: float = _spec(0.05, "s", "Euler step Ts of the plant", low=0.0, high=1.0,
                               low_open=True)
    tau_v: float = _spec(0.3, "s", "linear-velocity lag; writable while running (wall clock "
                         "and sim clock alike: a payload changes the robot, the controller is "
                         "not told)", low=0.0, low_open=True, writable=True)
    tau_omega: float = _spec(0.2, "s", "angular-velocity lag; writable while running",
                             low=0.0, low_open=True, writable=True)
    initial_pose: list[float] = _spec([0.0, 0.0, 0.0], "m, m, rad", "start (p_x, p_y, theta)",
                               length=3)
    plant: str = _spec("lag", "-", "the simulated robot: lag (the paper's first-order "
                       "velocity lags), delay (lags behind an input delay), second_order "
                       "(an underdamped drive), deadband_drag (deadband, gain and quadratic "
                       "drag), slip (speed-dependent turning slip), payload (slower lags), "
                       "mujoco (a physics-simulated differential drive)",
                       choices=("lag", "delay", "second_order", "deadband_drag", "slip",
                                "payload", "mujoco"))
    delay_steps: int = _spec(2, "samples", "delay plant: input delay in sample times Ts",
                             low=0, high=50)
    drive_frequency: list[float] = _spec([6.0, 8.0], "rad/s", "second_order plant: natural "
                                         "frequency of the (v, omega) drives", low=0.0,
                                         length=2, low_open=True)
    drive_damping: list[float] = _spec([0.4, 0.4], "-", "second_order plant: damping ratio "
                                       "of the (v, omega) drives", low=0.0, length=2,
                                       low_open=True)
    drive_gain: list[float] = _spec([1.2, 1.1], "-", "deadband_drag plant: steady-state gain "
                                    "of (u_v, u_omega) past the deadband", low=0.0, length=2,
                                    low_open=True)
    deadband: list[float] = _spec([0.05, 0.05], "-", "deadband_drag plant: |u| below this "
                                  "moves nothing", low=0.0, high=0.5, length=2)
    drag: list[float] = _spec([0.6, 0.3], "s/m, s/rad", "deadband_drag plant: quadratic drag "
                              "c in dv/dt = (g db(u) - v - c v|v|) / tau", low=0.0, length=2)
    slip: list[float] = _spec([0.25, 1.5], "s/rad, s^2/m^2", "slip plant: (c_v, c_omega): the "
                              "drive reaches u_v (1 - c_v |omega|) and u_omega / (1 + c_omega "
                              "v^2)", low=0.0, length=2)
    payload_scale: float = _spec(2.0, "-", "payload plant: the lags tau_v, tau_omega times "
                                 "this", low=0.0, low_open=True)
    mujoco_robot: str = _spec("jackal", "-", "mujoco plant: the packaged model, turtlebot3 "
                              "(~1 kg) or jackal (~16 kg)",
                              choices=("turtlebot3", "jackal"))
    mujoco_timestep: float = _spec(0.002, "s", "mujoco plant: physics time step "
                                   "(implicitfast)", low=0.0001, high=0.005)
    mujoco_wheel_servo: str = _spec("velocity", "-", "mujoco plant: each wheel's speed loop: "
                                    "velocity (the packaged proportional servo, torque kv "
                                    "(target - speed): a first-order lag) or pi (an "
                                    "integrating servo, MuJoCo's intvelocity: torque kp "
                                    "(integrated target - wheel angle) - kd speed, a "
                                    "second-order response set by mujoco_wheel_loop)",
                                    choices=("velocity", "pi"))
    mujoco_wheel_loop: list[float] = _spec([6.0, 0.5], "rad/s, -", "mujoco plant, pi servo: "
                                           "natural frequency and damping ratio of each "
                                           "wheel's speed loop on the robot's straight-line "
                                           "inertia", low=0.0, high=100.0, length=2,
                                           low_open=True)
    push: list[float] = _spec([0.0, 0.0, 0.0, 0.0], "s, s, N, N", "mujoco plant: an external "
                              "force on the chassis: start (plant time), duration, world "
                              "(f_x, f_y); duration 0: none", length=4)
    slippery_patch: list[float] = _spec([0.0, 0.0, 0.0, 0.0, 1.0], "m, m, m, m, -",
                                        "mujoco plant: a region (x_min, y_min, x_max, y_max) "
                                        "where the wheels' friction is scaled by the last "
                                        "value; an empty region: none", length=5)
    weak_motor: list[float] = _spec([0.0, 1.0], "s, -", "mujoco plant: from this plant time "
                                    "on, the left wheel's force limit times the second value "
                                    "(1: none)", length=2)
    u_min: list[float] = _spec([-1.0, -1.0], "-", "commands are clipped to [u_min, u_max]",
                               length=2)
    u_max: list[float] = _spec([1.0, 1.0], "-", "upper clip of (u_v, u_omega)", length=2)
    pose_noise_std: list[float] = _spec([0.0, 0.0, 0.0], "m, m, rad", "odometry pose noise std",
                                 low=0.0, length=3)
    twist_noise_std: list[float] = _spec([0.0, 0.0], "m/s, rad/s", "odometry twist noise std",
                                  low=0.0, length=2)
    noise_seed: int = _spec(0, "-", "seed of the measurement noise", low=0)
    cmd_timeout: float = _spec(0.5, "s", "a command older than this is no longer applied "
                               "(as ros2_control's diff drive)", low=0.0, low_open=True)
    clock_mode: str = _spec("wall", "-", "wall: real time, odometry at odom_rate; sim: "
                            "publish /clock and step Ts (Euler) when the command for the "
                            "step has arrived",
                            choices=("wall", "sim"))
    odom_rate: float = _spec(50.0, "Hz", "wall clock: odometry messages a second (the plant "
                             "integrates the time that passed between them; common "
                             "diff-drive bases publish at 50 Hz) (ours)", low=0.0, high=1000.0,
                             low_open=True)
    command_timing: str = _spec("published", "-", "wall clock: a command acts from its "
                                "publication time (published: a base on its own hardware, "
                                "which a stall of this computer does not delay) or from when "
                                "this node's callback receives it (received: a base sharing "
                                "the busy computer) (ours)", choices=("published", "received"))
    step_timeout: float = _spec(1.0, "s", "sim clock: wall time to wait for the command "
                                "before stepping anyway", low=0.0, low_open=True)
    subscribers: int = _spec(1, "-", "odom (and, sim clock, /clock) subscribers to wait for "
                             "before the first step, 10 s at most (kideepc demo asks for 2 "
                             "when it records: the controller and the recorder)", low=1,
                             high=100)
    realtime_priority: int = _spec(49, "-", "wall clock: SCHED_FIFO priority of every thread "
                                   "once configured (the simulated base stands for hardware, "
                                   "which other work on the computer does not slow down); "
                                   "below the controller's 50 so that it never holds up a "
                                   "tick; WARN and normal priority where not permitted; 0: "
                                   "off (ours)", low=0, high=99)
    autostart: bool = _spec(True, "-", "configure and activate at start-up (false: wait in "
                            "'unconfigured' for a lifecycle manager)")
    stamped_commands: bool = _spec(False, "-", "expect cmd_vel as geometry_msgs/TwistStamped "
                                   "(nav2's and ros2_control's diff drive default on Jazzy) "
                                   "instead of Twist")


@dataclass
class RecorderSettings:
    """Parameters of the MCAP recorder (node ``recorder``)."""

    output: str = _spec("", "-", "bag directory to create; an existing path is an error, never "
                        "overwritten; empty: runs/bag-<YYYYmmdd-HHMMSS>")
    flush_period: float = _spec(1.0, "s", "the chunk in progress is written and fsynced at "
                                "least this often: a SIGKILL loses at most that much",
                                low=0.0, low_open=True)
    topics: list[str] = _spec([], "-", "extra topics to record besides the run's: 'name' "
                              "(type discovered) or 'name:pkg/msg/Type'")


@dataclass
class ReplaySettings:
    """Parameters of the bag replay (node ``replay``)."""

    bag: str = _spec("", "-", "bag directory to play", required=True)
    rate: float = _spec(1.0, "-", "playback speed factor", low=0.0, low_open=True)
    publish_clock: bool = _spec(False, "-", "publish /clock with the bag time (receive times) "
                                "while playing, instead of any recorded /clock")
    wait_for_subscribers: int = _spec(0, "-", "before playing, wait up to 10 s until every "
                                      "topic has at least this many subscribers (0: start at "
                                      "once)", low=0)
    prefix: str = _spec("/replay", "-", "namespace the recorded topics are republished "
                        "under (/odom -> /replay/odom), so a replay never drives a live robot; "
                        "empty: the original names (explicitly); /clock from publish_clock "
                        "stays /clock")
    topics: list[str] = _spec([], "-", "recorded topics to republish, by their original names "
                              "(empty: all of the bag's)")


NODE_SETTINGS: dict[str, type] = {"controller": ControllerSettings, "ugv_sim": SimSettings,
                                  "recorder": RecorderSettings, "replay": ReplaySettings}
"""Node name -> its settings type; ``config/<node>.yaml`` is rendered from the type's specs."""


def field_specs(settings_type: type) -> list[dataclasses.Field]:
    """The dataclass fields of a settings type, each with its metadata."""
    return list(dataclasses.fields(settings_type))


def _field(settings_type: type, name: str) -> dataclasses.Field:
    for f in field_specs(settings_type):
        if f.name == name:
            return f
    raise KeyError(f"{settings_type.__name__} has no parameter {name!r}")


def choices(settings_type: type, name: str) -> tuple[str, ...]:
    """The allowed values of string parameter ``name`` of ``settings_type``, in spec order.

    E.g. ``choices(ControllerSettings, "method") == ("kideepc", "deepc", "nmpc")``.

    Raises:
        KeyError: no such parameter, or it has no fixed set of values.
    """
    f = _field(settings_type, name)
    if not f.metadata["choices"]:
        raise KeyError(f"parameter {name!r} of {settings_type.__name__} has no choices")
    return tuple(f.metadata["choices"])


_ROS_TYPE_NAMES = {"str": "string", "int": "integer", "float": "double", "bool": "bool",
                   "list[float]": "double[]", "list[str]": "string[]"}


def ros_type(f: dataclasses.Field) -> str:
    """ROS parameter type of a field: string, integer, double, bool, double[] or string[]."""
    return _ROS_TYPE_NAMES[f.type]


def constraints_text(f: dataclasses.Field) -> str:
    """The allowed values of a field in words (each element, for a list); '' if any value."""
    meta = f.metadata
    if meta["choices"]:
        return "one of " + "|".join(meta["choices"])
    parts = []
    if meta["required"]:
        parts.append("required (not empty)")
    if meta["low"] is not None:
        parts.append(f"{'>' if meta['low_open'] else '>='} {meta['low']}")
    if meta["high"] is not None:
        parts.append(f"<= {meta['high']}")
    return ", ".join(parts)
