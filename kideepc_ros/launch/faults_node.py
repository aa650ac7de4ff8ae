"""Fault scenarios on the node: parameters set at run time or wrong at start, SIGTERM, SIGKILL."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from ..core.params import load_sim_settings
from ..nodes import messages
from . import processes
from .fault_measures import commands_between, quote
from .fault_rig import rig
from .fault_types import ZERO_WITHIN, Observation, Scenario, ScenarioError


# ---- 10: use_sim_time at run time
def run_use_sim_time(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("collecting", 5)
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
BAD_PARAMETERS: dict[str, tuple[str, str | None]] = {
    "param_typo": ("-p horizn:=10", None),
    "params_file_typo": ("params file with the key 'horizn'",
                         "controller:\n  ros__parameters:\n    horizn: 10\n"),
    "params_file_wrong_node": ("params file for node 'contoller'",
                               "contoller:\n  ros__parameters:\n    horizon: 10\n"),
    "params_file_unparsable": ("params file that does not parse",
                               "controller:\n  ros__parameters: [horizon: 10\n"),
    "params_file_missing": ("params file that does not exist", None),
}


def _run_bad_parameters(name: str, log_dir: Path) -> Observation:
    log_dir.mkdir(parents=True, exist_ok=True)
    text = BAD_PARAMETERS[name][1]
    if name == "param_typo":
        ros_args = ["-p", "horizn:=10"]
    else:
        path = log_dir / f"{name}.yaml"
        if text is not None:
            path.write_text(text)
        ros_args = ["--params-file", str(path)]
    start = time.monotonic()
    try:
        result = processes.run_to_exit("controller", ros_args, timeout=90.0,
                                       seed=os.getpid() + 31)
        code, output = result.returncode, result.stdout + result.stderr
    except subprocess.TimeoutExpired as error:
        code, output = None, f"still running after {error.timeout} s"
    (log_dir / "controller.log").write_text(output)
    return Observation(facts={"exit": code, "output": output.strip(),
                              "seconds": time.monotonic() - start})


def _check_bad_parameters(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    lines = [line for line in obs.facts["output"].splitlines() if line.strip()]
    first = lines[0] if lines else ""
    passed = (obs.facts["exit"] == 2 and len(lines) == 1 and "Traceback" not in
              obs.facts["output"])
    return passed, f"exit {obs.facts['exit']}, {len(lines)} line(s): {quote(first, 120)}"


def run_sigterm(log_dir: Path) -> Observation:
    with rig(log_dir) as r:
        r.start_controller()
        r.wait_phase("collecting", 10)
        r.expected_exit.add("controller")
        process = r.children["controller"]
        fault = time.monotonic()
        process.send_signal(signal.SIGTERM)
        # Spin meanwhile: the commands are timed as they arrive.
        r.spin_until(lambda: process.poll() is not None, 30.0)
        code = process.poll()
        end = r.spin_for(0.3)
        log = r.log("controller")
        return r.observation(fault, end, exit=code, traceback="Traceback" in log,
                             last_zero=bool(r.commands) and r.commands[-1].zero)


def check_sigterm(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    f = obs.facts
    moving = [c for c in commands_between(obs, obs.fault + ZERO_WITHIN) if not c.zero]
    passed = f["exit"] == 0 and f["last_zero"] and not f["traceback"] and not moving
    return passed, (f"exit {f['exit']}, zero after {m['zero_s']:.3f} s, last Twist zero: "
                    f"{f['last_zero']}, {len(moving)} non-zero later than {ZERO_WITHIN} s, "
                    f"traceback: {f['traceback']}")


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
                             final_v=speeds[-1] if speeds else math.nan, decay_from=drop)


def check_sigkill(obs: Observation, m: dict[str, Any]) -> tuple[bool, str]:
    f = obs.facts
    passed = f["final_v"] < 1e-2 and f["decay_from"] <= f["cmd_timeout"] + 0.15
    return passed, (f"sim's v decays from {f['decay_from']:.2f} s after the kill "
                    f"(cmd_timeout {f['cmd_timeout']:g} s), v {f['final_v']:.4f} m/s at "
                    f"{f['cmd_timeout'] + 2.5:g} s")


def bad_parameters_scenario(name: str, what: str) -> Scenario:
    return Scenario(name, f"{what}: exit 2, one line, no traceback",
                    lambda log_dir: _run_bad_parameters(name, log_dir),
                    _check_bad_parameters, generic=False)
