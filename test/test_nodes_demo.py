"""``kideepc demo`` end to end, short: sim clock, collection plus a second and a half."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from kideepc_ros.launch import processes

pytestmark = [pytest.mark.ros]


def test_demo_sim_clock_short(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    try:
        result = subprocess.run(
            [sys.executable, "-m", "kideepc_ros.cli", "demo", "--duration", "9", "--no-record",
             "--out", str(out)], capture_output=True, text=True, timeout=600, check=False)
    finally:
        processes.clean_shared_memory()
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads((out / "demo.json").read_text())
    assert report["completed"] and report["clock"] == "sim" and report["method"] == "kideepc"
    assert report["exit_codes"] == {"controller": 0, "ugv_sim": 0}
    assert report["ticks"] == report["ticks_expected"] == 180  # 9 s at 20 Hz
    assert report["tracking_ticks"] == 30
    assert report["failures"] == 0 and report["stamp_mismatches"] == 0
    assert 0.0 <= report["mean_error_m"] < 0.05
    assert report["solve_ms"]["median"] > 0.0
    for name in ("controller", "ugv_sim"):
        assert (out / "logs" / f"{name}.log").is_file()
    assert "mean error" in result.stdout
    # Lock-stepped, the controller alone runs at SCHED_FIFO (where this user may).
    children = report["resources"]["children"]
    may = subprocess.run([sys.executable, "-c", "import os; os.sched_setscheduler(0, "
                          "os.SCHED_FIFO, os.sched_param(50))"], check=False).returncode == 0
    assert children["controller"]["scheduling"] == ("SCHED_FIFO 50" if may else "SCHED_OTHER")
    assert children["ugv_sim"]["scheduling"] == "SCHED_OTHER"


def test_demo_sim_clock_mujoco_equals_its_offline_run(tmp_path: Path) -> None:
    """Lock-stepped, the ROS run of the MuJoCo robot is the offline run of the same
    configuration: the same pose rule (trapezoidal for a robot that moves continuously),
    the same samples, so the same error to rounding (1.2x when the node used Euler)."""
    out = tmp_path / "demo"
    try:
        result = subprocess.run(
            [sys.executable, "-m", "kideepc_ros.cli", "demo", "--plant", "mujoco",
             "--duration", "12", "--no-record", "--out", str(out)],
            capture_output=True, text=True, timeout=600, check=False)
    finally:
        processes.clean_shared_memory()
    assert result.returncode == 0, result.stdout + result.stderr
    report = json.loads((out / "demo.json").read_text())
    assert report["tracking_ticks"] == 90 and report["failures"] == 0
    assert report["mean_error_m"] == pytest.approx(report["baseline_mean_error_m"], rel=1e-3)
