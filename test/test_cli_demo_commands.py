"""The demo's child command lines (:mod:`kideepc_ros.cli.demo_commands`): what each node is
told, without starting it."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from kideepc_ros.cli.demo_commands import child_commands
from kideepc_ros.core.config import ControllerSettings


def _controller_args(plant: str | None, clock: str, config: Path | None = None) -> list[str]:
    args = argparse.Namespace(robots=1, clock=clock, no_record=True, view=False,
                              composition="processes", config=config, plant=plant)
    return child_commands(args, ControllerSettings(), Path("/tmp/unused"))["controller"]


@pytest.mark.parametrize(("plant", "clock", "expected"), [
    ("mujoco", "sim", "trapezoidal"),  # a robot that moves continuously on the sim clock
    ("lag", "sim", None),  # the Euler-stepped plant: auto already means euler there
    (None, "sim", None),
    ("mujoco", "wall", None),  # auto already means trapezoidal on the wall clock
])
def test_the_controller_propagates_poses_as_the_robot_moves(plant, clock, expected):
    """On the sim clock ``kinematics: auto`` means the Euler rule of the analytic plants; the
    demo asks for the trapezoidal rule when its robot is the MuJoCo one, as the offline run
    its verdict compares with does."""
    command = _controller_args(plant, clock)
    given = [token.split(":=", 1)[1] for token in command if token.startswith("kinematics:=")]
    assert given == ([expected] if expected else [])


def test_a_kinematics_the_user_chose_is_kept(tmp_path):
    config = tmp_path / "params.yaml"
    config.write_text("controller:\n  ros__parameters:\n    kinematics: euler\n"
                      "ugv_sim:\n  ros__parameters:\n    plant: mujoco\n")
    settings = ControllerSettings(kinematics="euler")
    args = argparse.Namespace(robots=1, clock="sim", no_record=True, view=False,
                              composition="processes", config=config, plant=None)
    command = child_commands(args, settings, tmp_path)["controller"]
    assert not any(token.startswith("kinematics:=") for token in command)
