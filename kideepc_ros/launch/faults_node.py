"""Fault scenarios on the node: parameters set at run time or wrong at start, SIGTERM and
SIGKILL on a wall and on a sim clock, a signal with no clock or while the solver is built."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from ..core.params import load_sim_settings
from ..nodes import messages
from . import processes
from .fault_measures import quote, stops
from .fault_rig import Rig, rig
from .fault_types import (
    PHASE_TIMEOUT,
    START_TIMEOUT,
    Observation,
    Scenario,
    ScenarioError,
    fast_parameters,
)


# ---- 10: use_sim_time at run time
def run_use_sim_time(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_until("collecting", 5)
        client = r.node.create_client(SetParameters, "/controller/set_parameters")
        if not r.spin_until(client.service_is_ready, 10.0):
            raise ScenarioError("/controller/set_parameters is not available")
        results = []
        fault = time.monotonic()
        for parameter in (Parameter("use_sim_time", value=True), Parameter("horizon", value=10)):
            future = client.call_async(SetParameters.Request(
                parameters=[parameter.to_parameter_msg()]))
            if not r.spin_until(future.done, 10.0):
                raise ScenarioError("set_parameters did not answer")
            result = future.result().results[0]
            results.append({"name": parameter.name, "successful": result.successful,
                            "reason": result.reason})
        ticks_at = len(r.ticks)
        end = r.spin_for(1.0)
        return r.observation(fault, end, zero_from=math.nan, results=results,
                             ticks_after=len(r.ticks) - ticks_at)


def check_use_sim_time(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    results = obs.facts["results"]
    refused = all(not result["successful"] for result in results)
    ticks = obs.facts["ticks_after"]
    text = "; ".join(f"{r['name']}: {'accepted' if r['successful'] else 'refused'} "
                     f"{quote(r['reason'], 60)}" for r in results)
    return refused and ticks >= 15, f"{text}; {ticks} ticks in the next 1 s"


# ---- 11: bad parameters
PARAMS_FILE = "{params_file}"
"""In a :class:`BadStart`'s ``ros_args``: the path of the scenario's params file."""


class BadStart(NamedTuple):
    """A node started with a wrong parameter or params file; it must exit 2 with one line
    that says ``says``, no traceback."""

    what: str
    says: str
    node: str = "controller"
    ros_args: tuple[str, ...] = ("--params-file", PARAMS_FILE)
    params_file: str | None = None
    """The params file's text (None: none is written)."""


BAD_PARAMETERS: dict[str, BadStart] = {
    "param_typo": BadStart("-p horizn:=10", "horizn", ros_args=("-p", "horizn:=10")),
    "param_out_of_range": BadStart("-p horizon:=0", "'horizon'",
                                   ros_args=("-p", "horizon:=0")),
    "param_not_a_choice": BadStart("-p method:=lqr", "'method'",
                                   ros_args=("-p", "method:=lqr")),
    "sim_param_out_of_range": BadStart("ugv_sim -p tau_v:=-1.0", "'tau_v'", "ugv_sim",
                                       ("-p", "tau_v:=-1.0")),
    "params_file_typo": BadStart("params file with the key 'horizn'", "horizn", params_file=(
        "controller:\n  ros__parameters:\n    horizn: 10\n")),
    "params_file_wrong_node": BadStart("params file for node 'contoller'",
                                       "sections: contoller", params_file=(
                                           "contoller:\n  ros__parameters:\n    horizon: 10\n")),
    "params_file_unparsable": BadStart("params file that does not parse",
                                       "not a YAML parameter file", params_file=(
                                           "controller:\n  ros__parameters: [horizon: 10\n")),
    "params_file_missing": BadStart("params file that does not exist", "no such file"),
}
"""The bad starts, by scenario name."""


def _run_bad_parameters(name: str, log_dir: Path) -> Observation:
    log_dir.mkdir(parents=True, exist_ok=True)
    bad = BAD_PARAMETERS[name]
    path = log_dir / f"{name}.yaml"
    if bad.params_file is not None:
        path.write_text(bad.params_file)
    ros_args = [str(path) if arg == PARAMS_FILE else arg for arg in bad.ros_args]
    start = time.monotonic()
    try:
        result = processes.run_to_exit(bad.node, ros_args, timeout=90.0, seed=os.getpid() + 31)
        code, output = result.returncode, result.stdout + result.stderr
    except subprocess.TimeoutExpired as error:
        code, output = None, f"still running after {error.timeout} s"
    (log_dir / f"{bad.node}.log").write_text(output)
    return Observation(facts={"exit": code, "output": output.strip(), "says": bad.says,
                              "seconds": time.monotonic() - start})


def _check_bad_parameters(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    f = obs.facts
    lines = [line for line in f["output"].splitlines() if line.strip()]
    first = lines[0] if lines else ""
    says = f["says"] in first
    passed = f["exit"] == 2 and len(lines) == 1 and says and "Traceback" not in f["output"]
    return passed, (f"exit {f['exit']}, {len(lines)} line(s), {'with' if says else 'WITHOUT'} "
                    f"\"{f['says']}\": {quote(first, 120)}")


def _signalled(r: Rig, name: str, sig: signal.Signals) -> tuple[float, int | None, float]:
    """Send ``sig`` to child ``name`` and spin until it exits (:data:`EXIT_TIMEOUT` at most):
    when it was sent (monotonic s), the exit code (None: still running), s to the exit."""
    r.expected_exit.add(name)
    process = r.children[name]
    sent = time.monotonic()
    process.send_signal(sig)
    r.spin_until(lambda: process.poll() is not None, EXIT_TIMEOUT)
    return sent, process.poll(), time.monotonic() - sent


# ---- 12: NaN odometry (faults_odometry), SIGTERM, SIGKILL
def run_sigterm(log_dir: Path) -> Observation:
    with rig(log_dir, plant=False) as r:
        r.start("ugv_sim")
        r.start_until("collecting", 10)
        # Spin meanwhile: the commands are timed as they arrive.
        fault, code, exit_s = _signalled(r, "controller", signal.SIGTERM)
        end = r.spin_for(0.3)
        last_zero = bool(r.commands) and r.commands[-1].zero
        _, sim_code, _ = _signalled(r, "ugv_sim", signal.SIGTERM)
        return r.observation(fault, end, exit=code, exit_s=exit_s, last_zero=last_zero,
                             traceback="Traceback" in r.log("controller"), sim_exit=sim_code,
                             sim_traceback="Traceback" in r.log("ugv_sim"))


def check_sigterm(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    f = obs.facts
    stopped, stop_text = stops(obs, m, obs.fault)
    passed = (f["exit"] == 0 and f["exit_s"] <= EXIT_WITHIN and f["last_zero"]
              and not f["traceback"] and stopped and f["sim_exit"] == 0
              and not f["sim_traceback"])
    return passed, (f"exit {f['exit']} after {f['exit_s']:.2f} s, {stop_text}, last Twist zero: "
                    f"{f['last_zero']}, traceback: {f['traceback']}; ugv_sim: exit "
                    f"{f['sim_exit']}, traceback: {f['sim_traceback']}")


def run_sigkill(log_dir: Path) -> Observation:
    with rig(log_dir, plant=False) as r:
        r.start("ugv_sim")
        r.start_controller()
        if not r.spin_until(lambda: bool(r.odoms) and r.odoms[-1].twist.twist.linear.x > 0.2,
                            30.0):
            raise ScenarioError("the robot never moved")
        r.expected_exit.add("controller")
        fault = time.monotonic()
        r.children["controller"].send_signal(signal.SIGKILL)
        r.children["controller"].wait(10)
        at = len(r.odoms)
        cmd_timeout = load_sim_settings().cmd_timeout
        end = r.spin_for(cmd_timeout + 2.5)
        speeds = [m.twist.twist.linear.x for m in r.odoms[at:]]
        times = [messages.stamp_seconds(m.header.stamp) for m in r.odoms[at:]]
        # The sim's applied command drops to zero when v starts to decay from its hold.
        falling = next((i for i in range(1, len(speeds)) if speeds[i] < speeds[i - 1] - 1e-6
                        and all(s <= speeds[i - 1] + 1e-9 for s in speeds[i:])), None)
        drop = times[falling] - times[0] if falling is not None else math.nan
        return r.observation(fault, end, zero_from=math.nan, cmd_timeout=cmd_timeout,
                             final_v=speeds[-1] if speeds else math.nan,
                             final_omega=(r.odoms[-1].twist.twist.angular.z if speeds
                                          else math.nan), decay_from=drop)


def check_sigkill(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    f = obs.facts
    passed = (f["final_v"] < 1e-2 and abs(f["final_omega"]) < 1e-2
              and f["decay_from"] <= f["cmd_timeout"] + 0.15)
    return passed, (f"sim's v decays from {f['decay_from']:.2f} s after the kill "
                    f"(cmd_timeout {f['cmd_timeout']:g} s); v {f['final_v']:.4f} m/s, "
                    f"omega {f['final_omega']:.4f} rad/s at {f['cmd_timeout'] + 2.5:g} s")


# ---- sim clock: SIGKILL, a signal with no clock, a signal while building
SIM_STEP_TIMEOUT = 0.05
"""ugv_sim's step_timeout in the sim-clock kill (s wall): it steps on soon without a
controller."""


def run_sigkill_sim_clock(log_dir: Path) -> Observation:
    sim = load_sim_settings()
    with rig(log_dir, plant=False) as r:
        r.start("controller", *fast_parameters(), "clock_mode:=sim")
        r.wait_configured()  # then the sim's first step is served at once
        r.start("ugv_sim", "clock_mode:=sim", f"step_timeout:={SIM_STEP_TIMEOUT}")
        if not r.spin_until(lambda: len(r.odoms) >= 10 and sum(
                t.record.phase == "collecting" for t in r.ticks) >= 40, PHASE_TIMEOUT):
            raise ScenarioError("no 40 collecting ticks on the sim clock")
        r.expected_exit.add("controller")
        fault = time.monotonic()
        r.children["controller"].send_signal(signal.SIGKILL)
        r.children["controller"].wait(10)
        # The diagnostics the controller sent before it died may still be on their way (the
        # sim clock runs faster than real time): take them in before reading the last.
        r.spin_for(1.0)
        last_tick = r.ticks[-1].record.stamp
        horizon = last_tick + sim.cmd_timeout + 1.0
        if not r.spin_until(lambda: _sim_time(r.odoms[-1]) >= horizon, PHASE_TIMEOUT):
            raise ScenarioError("the sim did not step on without the controller")
        end = time.monotonic()
        states = [(_sim_time(m), m.twist.twist.linear.x, m.twist.twist.angular.z)
                  for m in r.odoms if _sim_time(m) >= last_tick - 1e-9]
        # The (noise-free) first-order lags give back the command each step applied.
        ts = sim.sample_time
        applied = [(t0, v0 + (v1 - v0) * sim.tau_v / ts, w0 + (w1 - w0) * sim.tau_omega / ts)
                   for (t0, v0, w0), (_, v1, w1) in zip(states, states[1:], strict=False)]
        return r.observation(fault, end, zero_from=math.nan, last_tick=last_tick,
                             applied=applied, sample_time=ts, cmd_timeout=sim.cmd_timeout)


def _sim_time(msg: Any) -> float:
    return messages.stamp_seconds(msg.header.stamp)


def check_sigkill_sim_clock(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    f = obs.facts
    ts, applied = f["sample_time"], [tuple(a) for a in f["applied"]]
    held = [t for t, u_v, u_w in applied if abs(u_v) > 1e-9 or abs(u_w) > 1e-9]
    if not held:
        return False, f"no command applied after the last tick ({len(applied)} sim steps)"
    zero_from = max(held) + ts
    zeros = sum(t >= zero_from for t, *_ in applied)
    # The last command arrived with the last tick seen (or the next, if the kill fell
    # between that tick's command and its diagnostics) and was held while at most
    # cmd_timeout old in sim time.
    before = [(t, u_v, u_w) for t, u_v, u_w in applied if t < zero_from]
    same = [t for t, *u in before if np.allclose(u, before[-1][1:], atol=1e-9, rtol=0.0)]
    received = min(same)
    one = same == [t for t, *_ in before if t >= received]
    steps, allowed = round((zero_from - received) / ts), round(f["cmd_timeout"] / ts)
    passed = (abs(received - f["last_tick"]) < 1.5 * ts and steps in (allowed, allowed + 1)
              and one and zeros >= round(0.5 / ts))
    return passed, (f"last command from {received - f['last_tick']:+.3f} s (sim) after the last "
                    f"tick, held {steps} steps ({'one command' if one else 'it changed'}; "
                    f"cmd_timeout {f['cmd_timeout']:g} s = {allowed} steps), then zero for "
                    f"{zeros} steps")


EXIT_TIMEOUT = 30.0
"""Wall seconds a signalled node is given to exit."""
EXIT_WITHIN = 5.0
"""A signalled node exits within this (s, signal to exit), solver or no clock aside."""


def run_no_clock_sigint(log_dir: Path) -> Observation:
    with rig(log_dir, plant=False) as r:  # no odometry, no /clock: no tick comes
        r.start("controller", *fast_parameters(), "clock_mode:=sim")
        r.wait_configured()
        fault, code, exit_s = _signalled(r, "controller", signal.SIGINT)
        end = r.spin_for(0.3)
        log = r.log("controller")
        # The probe matching the controller's cmd_vel does not mean the controller has
        # matched the probe yet: its zero Twist may reach no one, so the log is the measure.
        return r.observation(fault, end, exit=code, exit_s=exit_s, ticks=len(r.ticks),
                             zero_sent="zero command sent" in log,
                             zero_received=bool(r.commands) and r.commands[-1].zero,
                             traceback="Traceback" in log)


def check_no_clock_sigint(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    f = obs.facts
    passed = (f["exit"] == 0 and f["exit_s"] <= EXIT_WITHIN and f["ticks"] == 0
              and f["zero_sent"] and not f["traceback"])
    return passed, (f"{f['ticks']} ticks before it; exit {f['exit']} after {f['exit_s']:.2f} s, "
                    f"'zero command sent': {f['zero_sent']} (received: {f['zero_received']}), "
                    f"traceback: {f['traceback']}")


SIM_CLOCK_ON = "switching use_sim_time on"
"""What the controller logs on a sim clock before it builds its solver."""
BUILT = " built in "
"""What it logs once the solver is built."""


def run_sigterm_constructing(log_dir: Path) -> Observation:
    with rig(log_dir, plant=False) as r:
        process = r.start("controller", *fast_parameters(), "clock_mode:=sim")
        r.expected_exit.add("controller")
        if not r.spin_until(lambda: SIM_CLOCK_ON in r.log("controller"), START_TIMEOUT):
            raise ScenarioError(f"the controller never logged '{SIM_CLOCK_ON}'")
        fault = time.monotonic()
        process.send_signal(signal.SIGTERM)
        # Built before the signal: its line (unbuffered) would be in the log by now.
        building = BUILT not in r.log("controller")
        r.spin_until(lambda: process.poll() is not None, EXIT_TIMEOUT)
        end = time.monotonic()
        log = r.log("controller")
        return r.observation(fault, end, zero_from=math.nan, exit=process.poll(),
                             exit_s=end - fault, building=building, built=BUILT in log,
                             zero_sent="zero command sent" in log,
                             traceback="Traceback" in log)


def check_sigterm_constructing(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    f = obs.facts
    passed = (f["building"] and f["built"] and f["exit"] == 0 and f["zero_sent"]
              and not f["traceback"])
    return passed, (f"signal {'while' if f['building'] else 'AFTER'} the solver was built; "
                    f"built: {f['built']}, exit {f['exit']} after {f['exit_s']:.2f} s, "
                    f"'zero command sent': {f['zero_sent']}, traceback: {f['traceback']}")


def bad_parameters_scenario(name: str) -> Scenario:
    """The :class:`Scenario` of ``BAD_PARAMETERS[name]``."""
    bad = BAD_PARAMETERS[name]
    return Scenario(name, f"{bad.what}: exit 2, one line with \"{bad.says}\", no traceback",
                    lambda log_dir: _run_bad_parameters(name, log_dir),
                    _check_bad_parameters, generic=False)
