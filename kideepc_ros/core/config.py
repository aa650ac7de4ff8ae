"""One configuration source: ROS 2 params YAML -> validated, typed settings.

``config/controller.yaml`` and ``config/ugv_sim.yaml`` use the ROS 2 parameter-file layout
(``<node>: {ros__parameters: {...}}``). The offline tools read the same files through this
module and the nodes declare their parameters from the same field specs, so an offline run
and a ROS run of one YAML solve the same problem.

Every field carries its unit, description and allowed range in ``dataclasses.field`` metadata;
:func:`validate` checks them and raises :class:`ConfigError` naming the parameter.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

PACKAGE = "kideepc_ros"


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
                                "(needs the default hankel_rank); auto: regression for "
                                "KiDeePC, pca for DeePC", choices=("auto", "pca", "regression"))
    kinematics: str = _spec("auto", "-", "KiDeePC's pose propagation (3d): euler (the paper's, "
                            "exact for its Euler-stepped plant), trapezoidal (mean velocity "
                            "over each step: second order for a robot that moves "
                            "continuously; the NMPC then also solves its lags exactly), "
                            "auto: euler on the sim clock, trapezoidal on the wall clock "
                            "(ours: the wall-clock loop tracked at 0.0043 m with euler, "
                            "0.0030 m with trapezoidal, offline replay)",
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
    lambda_sigma: float = _spec(30.0, "-", "penalty of the slack sigma (ours; the paper's "
                                "1e6 makes the initial window fit measurement noise exactly)",
                                low=0.0, low_open=True)
    u_min: list[float] = _spec([-1.0, -1.0], "-", "lower input bound (u_v, u_omega)", length=2)
    u_max: list[float] = _spec([1.0, 1.0], "-", "upper input bound (u_v, u_omega)", length=2)
    x_dyn_min: list[float] = _spec([0.0, -1.0], "m/s, rad/s", "lower bound on (v, omega)", length=2)
    x_dyn_max: list[float] = _spec([1.0, 1.0], "m/s, rad/s", "upper bound on (v, omega)", length=2)
    excitation_offset: list[float] = _spec([0.45, 0.0], "-", "mean of the multi-sine input "
                                    "(u_v, u_omega) during collection (ours: keeps v >= 0)",
                                    length=2)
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
    realtime_priority: int = _spec(50, "-", "wall clock: SCHED_FIFO priority of every thread "
                                   "once configured, so other work on the machine does not "
                                   "delay the ticks (as ros2_control's controller manager); "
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
    realtime_priority: int = _spec(50, "-", "wall clock: SCHED_FIFO priority of every thread "
                                   "once configured (the simulated base stands for hardware, "
                                   "which other work on the computer does not slow down); "
                                   "WARN and normal priority where not permitted; 0: off "
                                   "(ours)", low=0, high=99)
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


def _check_field(f: dataclasses.Field, value: Any) -> Any:
    meta = f.metadata
    name = f.name
    expected = f.type

    def fail(why: str) -> ConfigError:
        return ConfigError(f"parameter '{name}' {why} (got {value!r}; unit {meta['unit']}: "
                           f"{meta['description']})")

    def check_number(x: Any, kind: type) -> float | int:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise fail(f"must be a {kind.__name__}")
        if kind is int and not float(x).is_integer():
            raise fail("must be an integer")
        if not math.isfinite(x):
            raise fail("must be finite")
        low, high = meta["low"], meta["high"]
        if low is not None and (x <= low if meta["low_open"] else x < low):
            raise fail(f"must be {'>' if meta['low_open'] else '>='} {low}"
                       + (f" and <= {high}" if high is not None else ""))
        if high is not None and x > high:
            raise fail(f"must be <= {high}" + (f" and >= {low}" if low is not None else ""))
        return kind(x)

    def check_list(items: str) -> list:
        length = meta["length"]
        if not isinstance(value, (list, tuple)) or (length is not None and len(value) != length):
            raise fail(f"must be a list of {items}" if length is None
                       else f"must be a list of {length} {items}")
        return list(value)

    if expected == "str":
        if meta["choices"]:
            if not isinstance(value, str) or value not in meta["choices"]:
                raise fail(f"must be one of {', '.join(meta['choices'])}")
        elif not isinstance(value, str):
            raise fail("must be a string")
        if meta["required"] and not value:
            raise fail("is required")
        return value
    if expected == "bool":
        if not isinstance(value, bool):
            raise fail("must be true or false")
        return value
    if expected == "int":
        return check_number(value, int)
    if expected == "float":
        return check_number(value, float)
    if expected == "list[float]":
        return [check_number(v, float) for v in check_list("numbers")]
    if expected == "list[str]":
        items = check_list("strings")
        if not all(isinstance(v, str) for v in items):
            raise fail("must be a list of strings")
        return items
    raise AssertionError(f"unsupported field type {expected}")  # pragma: no cover


def _check_pair(settings: Any, low: str, high: str) -> None:
    lows, highs = getattr(settings, low), getattr(settings, high)
    for i, (a, b) in enumerate(zip(lows, highs, strict=True)):
        if a > b:
            raise ConfigError(f"parameter '{low}'[{i}] = {a} must be <= '{high}'[{i}] = {b}")


def order_bound(method: str) -> int:
    """Order bound n of the system the Hankel matrices have to represent.

    2 for the velocity dynamics (KiDeePC; NMPC collects the same data), 5 for the full state
    (p_x, p_y, theta, v, omega) conventional DeePC has to represent.
    """
    return 5 if method == "deepc" else 2


def pe_order(settings: ControllerSettings) -> int:
    """Order L + n of persistency of excitation the input data must have."""
    return settings.window + order_bound(settings.method)


def path_options(settings: ControllerSettings) -> dict[str, float]:
    """Keyword arguments of :func:`~kideepc_ros.core.reference.reference_from_path` for a path
    without timing, from the ``path_*`` parameters and the bounds."""
    return {"speed": settings.path_speed, "acceleration": settings.path_acceleration,
            "v_max": settings.x_dyn_max[0], "omega_max": settings.path_turn_rate,
            "corner_tolerance": settings.path_corner_tolerance}


def min_data_length(settings: ControllerSettings) -> int:
    """Smallest T for which u can be persistently exciting of order L + n.

    A Hankel of depth ``L + n`` on ``m`` inputs has ``m (L + n)`` rows and ``T - L - n + 1``
    columns; full row rank needs ``T >= (m + 1)(L + n) - 1``, n from :func:`order_bound`.
    """
    return 3 * pe_order(settings) - 1


def hankel_shape(settings: ControllerSettings) -> tuple[int, int]:
    """(rows, columns) of the stacked data matrix ``[H_u; H_x; 1']`` of a Hankel method.

    KiDeePC: H_u and H_xdyn of depth L, T - L + 1 columns; DeePC: H_u of depth L and the full
    state of depth L + 1, T - L columns.
    """
    window = settings.window
    if settings.method == "deepc":
        return 2 * window + 5 * (window + 1) + 1, settings.data_length - window
    return 4 * window + 1, settings.data_length - window + 1


def kinematics_rule(settings: ControllerSettings) -> str:
    """The pose propagation ``kinematics`` stands for: ``euler`` or ``trapezoidal`` (auto:
    euler on the lock-stepped sim clock, whose plant is the paper's Euler one, trapezoidal on
    the wall clock, where the robot moves continuously)."""
    if settings.kinematics != "auto":
        return settings.kinematics
    return "euler" if settings.clock_mode == "sim" else "trapezoidal"


def reduced_rank(settings: ControllerSettings) -> int:
    """Rank r of the reduced form: ``hankel_rank``, or by default (``hankel_rank: 0``):

    - KiDeePC: ``m L + p (T_ini + 1) + 1``, the regressors of its regression basis (every
      input, the initial window's velocities, the 1); the basis keeps ``m L + n + 1`` of
      these directions, the order n chosen from the data (n >= 2), see
      :meth:`~kideepc_ros.core.data.HankelBasis._set_regression_basis`.
    - DeePC: ``1.3 (m L + n + 1)`` (n = 5), at most the number of columns. The full-state
      system is nonlinear (the poses), its Hankel has no exact low rank. Measured (1000
      tracking steps, noise-free, basis tracking on): r = 76 (the LTI bound) 1.34 m,
      90: 0.17 m, 100: 0.15 m, 115 (every column at T = 150): 0.32 m, full form 0.19 m.
    """
    if settings.hankel_rank:
        return settings.hankel_rank
    if settings.method == "deepc":
        return min(round(1.3 * (2 * settings.window + 5 + 1)), hankel_shape(settings)[1])
    return 2 * settings.window + 2 * (settings.t_ini + 1) + 1


def validate(settings: Any) -> Any:
    """Check every field of ``settings`` in place; return it. Raises :class:`ConfigError`."""
    for f in field_specs(type(settings)):
        setattr(settings, f.name, _check_field(f, getattr(settings, f.name)))
    if isinstance(settings, (ControllerSettings, SimSettings)):
        _check_pair(settings, "u_min", "u_max")
    if isinstance(settings, ControllerSettings):
        _check_pair(settings, "x_dyn_min", "x_dyn_max")
        for name, bound, index in (("path_speed", "x_dyn_max", 0),
                                   ("path_turn_rate", "x_dyn_max", 1)):
            if getattr(settings, name) > getattr(settings, bound)[index]:
                raise ConfigError(f"parameter '{name}' = {getattr(settings, name)} must be <= "
                                  f"'{bound}'[{index}] = {getattr(settings, bound)[index]}")
        needed = min_data_length(settings)
        if settings.data_length < needed:
            raise ConfigError(
                f"parameter 'data_length' must be >= {needed} for method '{settings.method}' "
                f"with t_ini={settings.t_ini}, horizon={settings.horizon} (persistency of "
                f"excitation of order L + n needs T >= 3 (L + n) - 1); got "
                f"{settings.data_length}")
        if settings.method != "nmpc" and settings.hankel_form == "reduced":
            rows, columns = hankel_shape(settings)
            rank = reduced_rank(settings)
            if not settings.hankel_rank and settings.method == "kideepc":
                rank = 2 * settings.window + 2 + 1  # fewest the data-chosen order keeps
            if rank > min(rows, columns):
                raise ConfigError(
                    f"parameter 'hankel_rank' = {rank} must be <= {min(rows, columns)} "
                    f"(rows {rows}, columns {columns} of [H_u; H_x; 1'] for method "
                    f"'{settings.method}')")
        for i in range(2):
            lo = settings.excitation_offset[i] - settings.excitation_amplitude[i]
            hi = settings.excitation_offset[i] + settings.excitation_amplitude[i]
            if lo < settings.u_min[i] or hi > settings.u_max[i]:
                raise ConfigError(
                    f"parameter 'excitation_amplitude'[{i}] with 'excitation_offset'[{i}] "
                    f"spans [{lo}, {hi}], outside [u_min, u_max] = "
                    f"[{settings.u_min[i]}, {settings.u_max[i]}]")
    return settings


def from_mapping(settings_type: type, values: dict[str, Any], *, source: str = "") -> Any:
    """Build and validate settings from a flat ``{name: value}`` mapping.

    Unknown names are refused so a typo cannot silently fall back to a default.
    """
    known = {f.name for f in field_specs(settings_type)}
    unknown = sorted(set(values) - known)
    if unknown:
        where = f" in {source}" if source else ""
        raise ConfigError(f"unknown parameter(s) {', '.join(unknown)}{where}; known: "
                          f"{', '.join(sorted(known))}")
    return validate(settings_type(**values))


def _flatten(params: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def read_params_file(path: str | os.PathLike, node_name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` (or ``/**``) in a ROS 2 params YAML file."""
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(f"cannot read parameter file {path}: {error}") from error
    for key in (node_name, f"/{node_name}", "/**"):
        section = document.get(key)
        if isinstance(section, dict) and "ros__parameters" in section:
            params = dict(_flatten(section["ros__parameters"] or {}))
            params.pop("use_sim_time", None)
            return params
    raise ConfigError(f"{path} has no '{node_name}: ros__parameters:' section")


def config_dir() -> Path:
    """Directory holding the packaged ``controller.yaml`` and ``ugv_sim.yaml``.

    Looked up, in order: ``$KIDEEPC_CONFIG_DIR``; the ament index (colcon install, or a
    pip install whose prefix is on ``AMENT_PREFIX_PATH``); ``<sys.prefix>/share/kideepc_ros``
    (``pip install .``); the source tree (``pip install -e .``).
    """
    candidates: list[Path] = []
    if os.environ.get("KIDEEPC_CONFIG_DIR"):
        candidates.append(Path(os.environ["KIDEEPC_CONFIG_DIR"]))
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        candidates.append(Path(prefix) / "share" / PACKAGE / "config")
    candidates.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    candidates.append(Path(__file__).resolve().parents[2] / "config")
    for candidate in candidates:
        if (candidate / "controller.yaml").is_file():
            return candidate
    raise ConfigError("cannot find the kideepc_ros config directory; looked in "
                      + ", ".join(str(c) for c in candidates)
                      + " (set KIDEEPC_CONFIG_DIR)")


def load_settings(node_name: str, path: str | os.PathLike | None = None,
                  overrides: dict[str, Any] | None = None) -> Any:
    """Settings of node ``node_name`` (a key of :data:`NODE_SETTINGS`) from a params file
    (default: the packaged ``<node_name>.yaml``), with ``overrides`` on top."""
    path = Path(path) if path else config_dir() / f"{node_name}.yaml"
    values = read_params_file(path, node_name)
    values.update(overrides or {})
    return from_mapping(NODE_SETTINGS[node_name], values, source=str(path))


def load_controller_settings(path: str | os.PathLike | None = None,
                             overrides: dict[str, Any] | None = None) -> ControllerSettings:
    """Settings of node ``controller`` from a params file (default: the packaged one)."""
    return load_settings("controller", path, overrides)


def load_sim_settings(path: str | os.PathLike | None = None,
                      overrides: dict[str, Any] | None = None) -> SimSettings:
    """Settings of node ``ugv_sim`` from a params file (default: the packaged one)."""
    return load_settings("ugv_sim", path, overrides)


# ------------------------------------------------------------------ rendering the YAML files
PARAMS_FILE_HEADERS = {
    "controller": "Controller node parameters (ROS 2 params file). Values are the paper's "
                  "(Zhang & Kayacan,\nSec. III) except where marked (ours). The offline tools "
                  "(kideepc experiment/bench) read this\nsame file.",
    "ugv_sim": "Simulated UGV parameters (ROS 2 params file): the paper's plant, Sec. III.",
    "recorder": "MCAP recorder parameters (ROS 2 params file).",
    "replay": "Bag replay parameters (ROS 2 params file).",
}
"""First comment lines of ``config/<node>.yaml``."""

_RENDERED_NOTE = ("Rendered from the specs in kideepc_ros/core/config.py by\n"
                  "`python -m kideepc_ros.core.config --write config/`: change a default or a "
                  "description there,\nnot here. Each entry: description, [ROS type], unit, "
                  "allowed range.")

_PLAIN_STRING = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _yaml_float(x: float) -> str:
    """Shortest text that both YAML 1.1 (PyYAML) and the rcl parser read back as ``x``."""
    if not math.isfinite(x):
        raise ValueError(f"cannot render {x!r} as a parameter default")
    if x == 0.0 or 1e-3 <= abs(x) < 1e5:
        return repr(x)  # 0.05, 40.0: repr never uses an exponent in this range
    for digits in range(17):
        text = f"{x:.{digits}e}"
        if float(text) == x:
            break
    mantissa, exponent = text.split("e")
    if "." not in mantissa:  # YAML 1.1 reads 1e-06 as a string; 1.0e-6 is a float
        mantissa += ".0"
    return f"{mantissa}e{exponent[0]}{int(exponent[1:])}"


def yaml_value(value: Any) -> str:
    """A parameter value as the params files write it (reads back equal, lists inline)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _yaml_float(value)
    if isinstance(value, str):
        if _PLAIN_STRING.match(value) and yaml.safe_load(value) == value:
            return value
        return json.dumps(value)  # a JSON string is a YAML double-quoted scalar
    if isinstance(value, list):
        return "[" + ", ".join(yaml_value(v) for v in value) + "]"
    raise TypeError(f"cannot render {value!r} as a parameter default")


def render_params_yaml(settings_type: type, node_name: str, header: str = "") -> str:
    """A ROS 2 params file of ``settings_type``'s defaults for node ``node_name``.

    Each parameter is preceded by a comment line: description, ROS type, unit and allowed
    range. ``header`` becomes the first comment lines. :func:`read_params_file` reads the text
    back to the defaults exactly.
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"{node_name}:", "  ros__parameters:"]
    defaults = settings_type()
    for f in field_specs(settings_type):
        comment = f"{f.metadata['description']}. [{ros_type(f)}] unit: {f.metadata['unit']}"
        if constraints_text(f):
            comment += f"; {constraints_text(f)}"
        lines += [f"    # {comment}", f"    {f.name}: {yaml_value(getattr(defaults, f.name))}"]
    return "\n".join(lines) + "\n"


def params_file_text(node_name: str) -> str:
    """The text ``config/<node_name>.yaml`` must have (header, note, rendered specs)."""
    header = f"{PARAMS_FILE_HEADERS[node_name]}\n{_RENDERED_NOTE}"
    return render_params_yaml(NODE_SETTINGS[node_name], node_name, header)


def write_params_files(directory: str | os.PathLike) -> list[Path]:
    """Render ``<node>.yaml`` of every node of :data:`NODE_SETTINGS` into ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for node_name in NODE_SETTINGS:
        path = directory / f"{node_name}.yaml"
        path.write_text(params_file_text(node_name))
        written.append(path)
    return written


def stale_params_files(directory: str | os.PathLike) -> list[Path]:
    """The ``<node>.yaml`` files in ``directory`` that differ from their rendering."""
    directory = Path(directory)
    return [directory / f"{n}.yaml" for n in NODE_SETTINGS
            if not (directory / f"{n}.yaml").is_file()
            or (directory / f"{n}.yaml").read_text() != params_file_text(n)]


def main(argv: list[str] | None = None) -> int:
    """``python -m kideepc_ros.core.config --write DIR`` (or ``--check DIR``)."""
    parser = argparse.ArgumentParser(prog="python -m kideepc_ros.core.config",
                                     description="Render the nodes' params YAML files from "
                                                 "the settings specs.")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", metavar="DIR", help="write <node>.yaml for every node")
    group.add_argument("--check", metavar="DIR",
                       help="exit 1 if a file in DIR differs from its rendering")
    args = parser.parse_args(argv)
    if args.write:
        for path in write_params_files(args.write):
            print(f"wrote {path}")
        return 0
    stale = stale_params_files(args.check)
    for path in stale:
        print(f"{path} is not the rendering of the specs; run python -m "
              f"kideepc_ros.core.config --write {args.check}", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
