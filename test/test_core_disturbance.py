"""Disturbance episodes of the MuJoCo plant and their recovery against the undisturbed twin."""

import json

import numpy as np
import pytest

from kideepc_ros.cli import main
from kideepc_ros.core.disturbance import UNDISTURBED, has_disturbance
from kideepc_ros.core.params import load_sim_settings

pytestmark = [pytest.mark.slow]  # two MuJoCo closed loops


def test_only_a_push_or_a_patch_on_the_mujoco_plant_counts():
    assert not has_disturbance(load_sim_settings(overrides={"plant": "mujoco"}))
    assert not has_disturbance(load_sim_settings(overrides={"push": [5.0, 1.0, 0.0, 50.0]}))
    pushed = load_sim_settings(overrides={"plant": "mujoco", "push": [5.0, 1.0, 0.0, 50.0]})
    assert has_disturbance(pushed)
    assert not has_disturbance(load_sim_settings(overrides={
        "plant": "mujoco", "push": [5.0, 1.0, 0.0, 50.0], **UNDISTURBED}))
    assert has_disturbance(load_sim_settings(overrides={
        "plant": "mujoco", "slippery_patch": [0.0, 0.0, 1.0, 1.0, 0.1]}))


def test_a_pushed_robot_is_back_on_the_reference_within_seconds(tmp_path):
    out = tmp_path / "push"
    assert main(["experiment", "--method", "kideepc", "--plant", "mujoco",
                 "--sim-set", "push=[15, 0.5, 0, 60]", "--steps", "300", "--out", str(out),
                 "--no-progress"]) == 0
    metrics = json.loads((out / "kideepc" / "metrics.json").read_text())
    (push,) = metrics["disturbances"]
    assert push["kind"] == "push" and push["end"] - push["start"] == pytest.approx(0.5)
    assert push["peak_m"] > 10 * push["undisturbed_peak_m"]  # it did knock the robot off
    assert np.isfinite(push["recovered_after_s"]) and push["recovered_after_s"] < 5.0
    assert metrics["mean_error_m"] > metrics["undisturbed_mean_error_m"]
    assert metrics["solver_failures"] == 0
