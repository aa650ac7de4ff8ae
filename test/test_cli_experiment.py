"""`kideepc experiment` and `kideepc bench` from the command line (no ROS)."""

import json
import os

import numpy as np
import pytest

from kideepc_ros.cli import main

METRIC_KEYS = {"method", "steps", "mean_error_m", "rms_error_m", "max_error_m",
               "solver_failures", "mean_abs_du", "solve_ms"}


@pytest.mark.slow  # over 10 s in the fast tier
def test_experiment_all_writes_metrics_plots_and_comparison(tmp_path):
    out = tmp_path / "exp"
    assert main(["experiment", "--method", "all", "--steps", "60", "--out", str(out),
                 "--no-progress"]) == 0
    for method in ("kideepc", "deepc", "nmpc"):
        metrics = json.loads((out / method / "metrics.json").read_text())
        assert METRIC_KEYS <= set(metrics)
        assert metrics["method"] == method and metrics["steps"] == 60
        assert set(metrics["solve_ms"]) == {"median", "p99", "max"}
        for figure in ("fig1_tracking.png", "fig2_inputs.png"):
            assert (out / method / figure).stat().st_size > 10_000
        log = np.load(out / method / "log.npz")
        assert log["state"].shape == (60, 5)
    table = (out / "comparison.md").read_text()
    assert "paper: KiDeePC" in table and "0.435" in table and "404" in table
    kideepc = json.loads((out / "kideepc" / "metrics.json").read_text())
    assert kideepc["solver_failures"] == 0 and kideepc["mean_error_m"] < 0.01
    assert kideepc["excitation"] == {"order": 37, "rank": 74, "required": 74,
                                     "persistently_exciting": True,
                                     "mean_input": [0.35, 0.0]}  # the 40 s loop's centre
    deepc = json.loads((out / "deepc" / "metrics.json").read_text())
    assert deepc["excitation"]["order"] == 40 and deepc["excitation"]["persistently_exciting"]


def test_experiment_follows_timed_waypoints(tmp_path):
    csv = tmp_path / "path.csv"
    t = np.arange(0.0, 30.0, 0.5)
    rows = np.column_stack([t, 0.2 * t, 0.5 * np.sin(0.2 * t)])
    np.savetxt(csv, rows, delimiter=",", header="t,x,y")
    out = tmp_path / "wp"
    assert main(["experiment", "--method", "kideepc", "--steps", "80", "--reference", str(csv),
                 "--out", str(out), "--no-progress", "--no-figures"]) == 0
    log = np.load(out / "kideepc" / "log.npz")
    # Waypoints are in the odom frame: not re-anchored at the robot.
    np.testing.assert_allclose(log["reference"][0, :2], [0.0, 0.0], atol=1e-9)


@pytest.mark.parametrize(("args", "message"), [
    (["--steps", "0"], "--steps: must be >= 1"),
    (["--seed", "-1"], "--seed: must be >= 0"),
    (["--reference", "/nonexistent.csv"], "cannot read waypoints"),
])
def test_experiment_refuses_bad_input(tmp_path, capsys, args, message):
    assert main(["experiment", "--method", "kideepc", "--out", str(tmp_path), "--no-progress",
                 *args]) == 2
    assert message in capsys.readouterr().err


def test_experiment_reports_invalid_config(tmp_path, capsys):
    config = tmp_path / "controller.yaml"
    config.write_text("controller:\n  ros__parameters:\n    horizon: 0\n")
    assert main(["experiment", "--config", str(config), "--out", str(tmp_path),
                 "--no-progress"]) == 2
    assert "'horizon' must be >= 1" in capsys.readouterr().err


def test_bench_reports_every_pair_and_ratio(nmpc_bench):
    out = nmpc_bench
    report = json.loads((out / "bench.json").read_text())
    assert report["machine"]["cores"] == os.cpu_count()
    assert report["machine"]["versions"]["casadi"] and report["machine"]["blas"]["name"]
    pairs = [(r["method"], r["solver"]) for r in report["runs"]]
    assert pairs == [("nmpc", "rti/daqp"), ("nmpc", "ipopt")]
    rti = report["runs"][0]
    for key in ("solve_ms", "qp_ms", "work_ms"):
        assert set(rti[key]) == {"median", "p99", "max"}
    assert rti["vs_ipopt"]["work_median_speedup"] > 0
    assert rti["solver_failures"] == 0
    assert (out / "bench.md").read_text().count("| nmpc |") == 2


def test_experiment_plant_change_reports_the_recovery(tmp_path):
    out = tmp_path / "change"
    assert main(["experiment", "--method", "nmpc", "--steps", "400", "--plant-change",
                 "10:0.6:0.4", "--out", str(out), "--no-progress", "--no-figures"]) == 0
    assert sorted(p.name for p in (out / "nmpc").iterdir()) == ["log.npz", "metrics.json"]
    change = json.loads((out / "nmpc" / "metrics.json").read_text())["plant_change"]
    assert change["tau_v"] == 0.6 and change["change_time_s"] == 10.0
    assert 0.0 < change["before_m"] < 0.01
    assert change["recovered_after_s"] >= change["window_s"]


def test_experiment_replays_the_wall_clock_loop(tmp_path):
    out = tmp_path / "wall"
    assert main(["experiment", "--method", "kideepc", "--steps", "300", "--timing", "loaded",
                 "--out", str(out), "--no-progress", "--no-figures"]) == 0
    metrics = json.loads((out / "kideepc" / "metrics.json").read_text())
    assert metrics["steps"] == 300 and metrics["solver_failures"] == 0
    assert metrics["mean_error_m"] < 0.006
    assert metrics["excitation"]["rank"] == metrics["excitation"]["required"]
    assert max(metrics["jitter_ms"].values()) > 30.0  # the ticks were late


def test_sweep_writes_a_table_and_a_plot(tmp_path):
    out = tmp_path / "sweep"
    assert main(["sweep", "--methods", "nmpc", "--noise", "0:0,0.01:0.01", "--seeds", "2",
                 "--steps", "60", "--jobs", "1", "--out", str(out), "--no-progress"]) == 0
    report = json.loads((out / "sweep.json").read_text())
    assert len(report["runs"]) == 4 and len(report["table"]) == 2
    quiet, noisy = report["table"]
    assert (quiet["pose_std"], noisy["twist_std"]) == (0.0, 0.01)
    assert quiet["std_error_m"] == 0.0  # no noise: every seed runs the same loop
    assert noisy["std_error_m"] > 0.0 and noisy["vs_nmpc"] == 1.0
    assert (out / "sweep.png").stat().st_size > 10_000
    assert "| lag | 40 | nmpc | 0.01 | 0.01 |" in (out / "sweep.md").read_text()


@pytest.mark.slow  # over 10 s in the fast tier
def test_bench_sweep_fits_growth_and_plots(tmp_path):
    out = tmp_path / "sweep"
    assert main(["bench", "--steps", "12", "--methods", "kideepc", "--solvers", "rti/daqp",
                 "--sweep", "data_length=150,200", "--sweep", "horizon=30,60",
                 "--forms", "reduced,full", "--out", str(out), "--no-progress"]) == 0
    report = json.loads((out / "bench.json").read_text())
    points = {(r["form"], r["data_length"], r["horizon"]) for r in report["runs"]}
    # horizon = 60 needs T >= 200: (150, 60) is skipped and reported, not an error.
    assert points == {(f, t, n) for f in ("reduced", "full") for t, n in
                      ((150, 30), (200, 30), (200, 60))}
    assert {(s["form"], s["data_length"], s["horizon"]) for s in report["skipped"]} == {
        ("reduced", 150, 60), ("full", 150, 60)}
    growth = {(g["form"], g["fixed"]["horizon"]): g for g in report["growth"]}
    assert set(growth) == {("reduced", 30), ("full", 30)}
    assert all(np.isfinite(g["exponent"]) for g in growth.values())
    assert (out / "sweep.png").stat().st_size > 10_000
    assert "exponent" in (out / "bench.md").read_text()


def test_bench_paced_with_a_busy_wait_says_so(tmp_path):
    out = tmp_path / "spin"
    assert main(["bench", "--steps", "5", "--methods", "nmpc", "--solvers", "rti/daqp",
                 "--pace", "0.01", "--pace-wait", "spin", "--out", str(out),
                 "--no-progress"]) == 0
    report = json.loads((out / "bench.json").read_text())
    assert report["pace_s"] == 0.01 and report["pace_wait"] == "spin"
    assert "a step every 0.01 s (a busy wait between)" in (out / "bench.md").read_text()
