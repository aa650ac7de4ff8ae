"""Fault scenarios against the real ``controller`` node (``kideepc faults``).

Each scenario starts the controller as a child process in a leased, localhost-only domain
(:mod:`.domain`, :mod:`.processes`) and drives it from an in-process rclpy probe node, as a
robot driver would: the probe integrates a :class:`~kideepc_ros.core.plants.base.Plant`
with the ``cmd_vel`` it receives and publishes its odometry at
:data:`~.fault_types.ODOM_RATE` Hz, stamped from its own (wall) clock; the fault is injected
into that odometry (or on the reference topic, the parameter service, the process). The probe
records every ``cmd_vel`` Twist and every controller status on ``/diagnostics`` with its
arrival time, and the same measures are taken for every scenario
(:func:`~.fault_measures.measure`): time from the fault to the first zero command, commands
out of bounds, NaN published, messages lost, the longest gap between ticks while the fault
is applied.

A :class:`Scenario` is data: a name, the expected behaviour in words, a ``run`` function
returning an :class:`Observation` and a ``check`` that turns it into (passed, observed text).
This module holds the table of them (:data:`SCENARIOS`) and :func:`run_scenario`; the rig,
the measures and the scenarios themselves are in the ``fault_*`` and ``faults_*`` modules.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from ..core.params import load_controller_settings
from .fault_measures import measure
from .fault_types import ZERO_WITHIN, Observation, Scenario, ScenarioError
from .faults_node import (
    BAD_PARAMETERS,
    EXIT_WITHIN,
    bad_parameters_scenario,
    check_no_clock_sigint,
    check_sigkill,
    check_sigkill_sim_clock,
    check_sigterm,
    check_sigterm_constructing,
    check_use_sim_time,
    run_no_clock_sigint,
    run_sigkill,
    run_sigkill_sim_clock,
    run_sigterm,
    run_sigterm_constructing,
    run_use_sim_time,
)
from .faults_odometry import (
    check_future_then_dies,
    check_heading_glitch,
    check_nan_odometry,
    check_pose_jump,
    check_rebased,
    check_source_dies,
    check_zero_quaternion,
    run_future_then_dies,
    run_heading_glitch,
    run_nan_odometry,
    run_pose_jump,
    run_rebased,
    run_source_dies,
    run_zero_quaternion,
)
from .faults_reference import (
    HUGE_POSES,
    check_far_reference,
    check_fast_reference,
    check_huge_reference,
    check_map_reference,
    check_nan_reference,
    run_far_reference,
    run_fast_reference,
    run_huge_reference,
    run_map_reference,
    run_nan_reference,
)

SCENARIOS: tuple[Scenario, ...] = (
    Scenario("future_stamp_then_dies", "odometry stamped 2 s ahead refused (stopped); "
             f"source dies: zero within {ZERO_WITHIN} s, no command after",
             run_future_then_dies, check_future_then_dies),
    Scenario("odometry_dies", f"zero within {ZERO_WITHIN} s (odom_timeout), no command after; "
             "every tick on odometry older than odom_timeout stopped with zero, no other",
             run_source_dies, check_source_dies),
    Scenario("pose_jump_100m", "ignored as a glitch (WARN 'odometry ignored'), no saturated "
             "command, no stop", run_pose_jump, check_pose_jump),
    Scenario("zero_quaternion", f"stopped 'odometry is invalid', zero within {ZERO_WITHIN} s, "
             "no saturated command, resumes", run_zero_quaternion, check_zero_quaternion),
    Scenario("heading_glitch", "+2 then +4 rad on two samples: ignored, u_w stays within 0.3 "
             "of before, no saturated u_w run", run_heading_glitch, check_heading_glitch),
    Scenario("rebased_odometry", "5 m jump that stays: WARN 're-based', resync, reference "
             "restarts at the robot (< 0.5 m), no drive back", run_rebased, check_rebased),
    Scenario("huge_reference", f"{HUGE_POSES} poses: ERROR 'max_reference_poses', no tick gap "
             ">= 2 Ts", run_huge_reference, check_huge_reference),
    Scenario("fast_reference", "needs 3 m/s: WARN 'too fast', followed slower",
             run_fast_reference, check_fast_reference),
    Scenario("far_reference", "starts 50 m away: WARN 'm from the robot'", run_far_reference,
             check_far_reference),
    Scenario("map_frame_reference", "frame 'map': ERROR naming the frame, not followed",
             run_map_reference, check_map_reference),
    Scenario("nan_reference", "a NaN position: ERROR with its reason in /diagnostics",
             run_nan_reference, check_nan_reference),
    Scenario("use_sim_time_at_run_time", "set_parameters use_sim_time (and horizon) refused "
             "(read-only), ticks go on", run_use_sim_time, check_use_sim_time),
    *(bad_parameters_scenario(name) for name in BAD_PARAMETERS),
    Scenario("nan_odometry", f"stopped 'not finite' (WARN), zero within {ZERO_WITHIN} s, "
             "resumes with no stopped tick", run_nan_odometry, check_nan_odometry),
    Scenario("sigterm", f"controller: exit 0 within {EXIT_WITHIN:g} s, last Twist zero, no "
             "traceback; then ugv_sim: exit 0, no traceback", run_sigterm, check_sigterm),
    Scenario("sigkill_sim_cmd_timeout", "ugv_sim stops applying the last command after its "
             "cmd_timeout, v and omega decay to 0", run_sigkill, check_sigkill),
    Scenario("sigkill_sim_clock", "sim clock: ugv_sim holds the last command while at most "
             "cmd_timeout old in sim time, then steps on with zero", run_sigkill_sim_clock,
             check_sigkill_sim_clock),
    Scenario("sigint_no_clock", f"sim clock, no /clock (no tick): exit 0 within {EXIT_WITHIN:g} "
             "s, 'zero command sent', no traceback", run_no_clock_sigint, check_no_clock_sigint),
    Scenario("sigterm_while_building", "SIGTERM while the solver is built: built, then shut "
             "down the normal way ('zero command sent'), exit 0, no traceback",
             run_sigterm_constructing, check_sigterm_constructing),
)
"""Every scenario, in the order of the table."""


def run_scenario(scenario: Scenario, log_dir: Path) -> dict[str, Any]:
    """Run one scenario; its row (measures, pass/fail, observed text)."""
    sample_time = load_controller_settings().sample_time
    start = time.monotonic()
    try:
        obs = scenario.run(log_dir)
    except ScenarioError as error:
        obs, problem = Observation(), str(error)
    else:
        problem = ""
    m = measure(obs, sample_time)
    if problem:
        passed, observed = False, f"could not run: {problem}"
    else:
        passed, observed = scenario.check(obs, m)
        if scenario.generic and (m["out_of_bounds"] or m["nan"]):
            passed = False
            observed += (f"; {m['out_of_bounds']} commands out of bounds, {m['nan']} NaN "
                         "published")
    return {"scenario": scenario.name, "expected": scenario.expected, "observed": observed,
            "passed": passed, **m, "seconds": time.monotonic() - start, "facts": obs.facts}
