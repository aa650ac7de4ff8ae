"""The fleet host's command line (:mod:`kideepc_ros.nodes.fleet`): what the demo builds parses
back into the same nodes, and bad input is refused with one line, exit 2."""

from __future__ import annotations

import subprocess
import sys

import pytest

from kideepc_ros.cli import main
from kideepc_ros.cli.demo_commands import fleet_names
from kideepc_ros.core.config import ConfigError
from kideepc_ros.launch import processes
from kideepc_ros.nodes import fleet

pytestmark: list = []  # fast tier: the command line only, no ROS graph


def test_command_line_round_trips() -> None:
    nodes = [("controller", ["-r", "__ns:=/robot1", "-p", "method:=kideepc"]),
             ("ugv_sim", ["-r", "__ns:=/robot1", "-p", "plant:=delay"]), ("controller", [])]
    parsed = fleet.parse(fleet.command_args(nodes, diagnostics_subscribers=2, threads=3))
    assert parsed.diagnostics_subscribers == 2 and parsed.threads == 3
    assert parsed.executor == "waitset"
    assert fleet.parse(fleet.command_args(nodes, executor="events")).executor == "events"
    assert [(n.name, list(n.ros_args)) for n in parsed.nodes] == nodes
    command = processes.fleet_command(nodes)
    assert command[:3] == [sys.executable, "-m", "kideepc_ros.nodes.fleet"]


@pytest.mark.parametrize(("argv", "message"), [
    ([], "no node given"),
    (["--node", "recorder"], "unknown node 'recorder'"),
    (["--node", "controller", "-p", "x:=1"], "expected --ros-args"),
    (["--node", "controller", "--ros-args", "-p", "a:=1", "--", "x"], "one --ros-args"),
    (["--threads", "0", "--node", "controller"], "--threads must be >= 1"),
    (["--threads", "two", "--node", "controller"], "--threads"),
    (["--bogus", "--node", "controller"], "unrecognised arguments --bogus"),
    (["--executor", "fast", "--node", "controller"], "--executor"),
    (["--executor", "events", "--threads", "2", "--node", "controller"],
     "--executor events runs one thread"),
])
def test_bad_command_lines_are_refused(argv: list[str], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        fleet.parse(argv)


def test_bad_command_line_exits_2_with_one_line() -> None:
    result = subprocess.run([sys.executable, "-m", "kideepc_ros.nodes.fleet", "--node", "x"],
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "[ERROR] invalid configuration: fleet: unknown node 'x' (hosted: controller, ugv_sim)"]


def test_fleet_processes_are_named_and_bounded(capsys: pytest.CaptureFixture[str]) -> None:
    assert fleet_names(16, 1) == ["fleet"]
    assert fleet_names(16, 2) == ["fleet1", "fleet2"]
    with pytest.raises(ConfigError, match="more fleet processes than --robots 2"):
        fleet_names(2, 3)
    assert main(["demo", "--robots", "4", "--fleets", "2", "--duration", "9"]) == 2
    assert "--fleets needs --composition fleet" in capsys.readouterr().err
    assert main(["demo", "--robots", "2", "--executor", "events", "--duration", "9"]) == 2
    assert "--executor needs --composition fleet" in capsys.readouterr().err
