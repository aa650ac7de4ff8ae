"""``kideepc demo --robots 2`` on the sim clock, recorded, short: one bag with both robots'
topics, ``kideepc analyze`` giving each robot the live report's figures, and a second run, in
one fleet process (``--composition fleet``), giving the same figures (one /clock from
``sim_clock``: deterministic like one robot, whatever process each node runs in)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from kideepc_ros.bag import bag_topics
from kideepc_ros.cli import main
from kideepc_ros.launch import processes

pytestmark = [pytest.mark.ros]

DURATION = 9.0
"""ROS seconds: the 7.5 s collection, then 30 tracking steps."""
FIGURES = ("steps", "mean_error_m", "rms_error_m", "max_error_m", "mean_abs_du",
           "solver_failures")
"""The figures of a run that do not depend on the machine (timings do)."""


def _demo(out: Path, *options: str) -> dict[str, Any]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("ROS_DOMAIN_ID", None)  # the demo leases a domain of its own
    try:
        result = subprocess.run(
            [sys.executable, "-m", "kideepc_ros.cli", "demo", "--robots", "2", "--duration",
             str(DURATION), "--out", str(out), *options], capture_output=True, text=True,
            timeout=600, check=False, env=env, start_new_session=True)
    finally:
        processes.clean_shared_memory()
    assert result.returncode == 0, result.stdout + result.stderr
    return json.loads((out / "demo.json").read_text())


def _figures(metrics: dict[str, Any]) -> dict[str, Any]:
    return {key: metrics[key] for key in FIGURES}


def test_fleet_sim_clock_demo_is_recorded_analysed_and_repeatable(tmp_path: Path) -> None:
    report = _demo(tmp_path / "first")
    assert report["completed"] and report["clock"] == "sim" and report["robot_count"] == 2
    assert set(report["exit_codes"]) == {"robot1/controller", "robot2/controller",
                                         "robot1/ugv_sim", "robot2/ugv_sim", "recorder",
                                         "sim_clock"}
    assert not any(report["exit_codes"].values()), report["exit_codes"]
    robots = report["robots"]
    assert list(robots) == ["/robot1", "/robot2"]
    for robot in robots.values():
        assert robot["ticks"] == robot["ticks_expected"] == 180  # 9 s at 20 Hz
        assert robot["tracking_ticks"] == 30 and robot["stamp_mismatches"] == 0
        assert robot["failures"] == 0 and 0.0 <= robot["mean_error_m"] < 0.05
    for namespace in ("robot1", "robot2"):  # no step went without its command
        log = (tmp_path / "first" / "logs" / f"{namespace}-ugv_sim.log").read_text()
        assert "; 0 steps without a fresh command" in log, log

    bag = tmp_path / "first" / "bag"
    topics = bag_topics(bag)
    for namespace in ("/robot1", "/robot2"):
        for name in ("odom", "cmd_vel", "controller/predicted_path",
                     "controller/reference_path", "clock"):
            assert topics.get(f"{namespace}/{name}", ("", 0))[1] > 0, (namespace, name, topics)
    assert topics["/clock"][1] > 0 and topics["/diagnostics"][1] > 0

    steps = robots["/robot1"]["tracking_ticks"]
    out = tmp_path / "analysis"
    assert main(["analyze", str(bag), "--steps", str(steps), "--no-verdict", "--out",
                 str(out)]) == 0
    for namespace, live in robots.items():
        analysed = json.loads((out / "first" / "bag" / namespace.strip("/") / "metrics.json")
                              .read_text())
        assert analysed["robot"] == namespace
        assert analysed["messages"].get(f"{namespace}/odom", 0) > 0
        assert not any(t.startswith(("/robot1/", "/robot2/")) and not t.startswith(namespace)
                       for t in analysed["messages"]), "only this robot's topics"
        assert _figures(analysed) == pytest.approx(_figures(live["metrics"]), rel=1e-12), \
            namespace
    assert report["composition"] == "processes"
    assert report["resources"]["rss_mb_per_robot"] > 0

    again = _demo(tmp_path / "second", "--composition", "fleet")
    assert again["completed"] and again["composition"] == "fleet"
    assert set(again["exit_codes"]) == {"fleet", "recorder", "sim_clock"}
    assert not any(again["exit_codes"].values()), again["exit_codes"]
    assert set(again["resources"]["children"]) == {"fleet", "recorder", "sim_clock"}
    assert again["resources"]["rss_mb_robot_nodes"] > 0
    log = (tmp_path / "second" / "logs" / "fleet.log").read_text()
    for namespace in ("robot1", "robot2"):
        assert f"[{namespace}.ugv_sim]: stopped at step" in log, log
    assert log.count("; 0 steps without a fresh command") == 2, log
    for namespace, live in robots.items():
        fleet = again["robots"][namespace]
        assert fleet["ticks"] == live["ticks"] and fleet["stamp_mismatches"] == 0
        assert _figures(fleet["metrics"]) == _figures(live["metrics"]), namespace
    assert bag_topics(tmp_path / "second" / "bag")["/robot2/odom"][1] > 0
    assert again["executor"] == "events"

    # The wait-set executor: the same figures too.
    third = _demo(tmp_path / "third", "--composition", "fleet", "--executor", "waitset")
    assert third["completed"] and third["executor"] == "waitset"
    for namespace, live in robots.items():
        assert _figures(third["robots"][namespace]["metrics"]) == _figures(live["metrics"])
