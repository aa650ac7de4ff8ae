"""The wall-clock loop without ROS (core.wall_clock): a loaded computer's timing, replayed."""

import dataclasses

import numpy as np
import pytest

from kideepc_ros.core.config import ControllerSettings, SimSettings
from kideepc_ros.core.metrics import summarize
from kideepc_ros.core.wall_clock import LOADED, TimingModel, run_wall_clock

STEPS = 400


@pytest.mark.parametrize("seed", [0, 1])
def test_loaded_timing_tracks_like_an_idle_one(seed):
    # Stalls of up to 80 ms ~once a second: late ticks, skipped ticks, late odometry. The
    # loop kept the off-grid samples out and used the commands as if they acted on time,
    # which gave 0.008 m here; the pairs on the tick grid with the inputs as applied give
    # 0.004 m, the idle figure.
    loaded = run_wall_clock(ControllerSettings(), SimSettings(), STEPS,
                            dataclasses.replace(LOADED, seed=seed))
    idle = run_wall_clock(ControllerSettings(), SimSettings(), STEPS, TimingModel())
    late = np.array([record.jitter_ms for record in loaded.records])
    assert late.max() > 30.0 and loaded.records[-1].skipped_ticks > 0  # it was loaded
    error, idle_error = (summarize(trace, STEPS)["mean_error_m"] for trace in (loaded, idle))
    assert idle_error < 0.005
    assert error < 1.3 * idle_error, (error, idle_error)
    assert summarize(loaded, STEPS)["solver_failures"] == 0
    # Nearly every pair stays in the data window: a break costs L columns.
    assert loaded.records[-1].off_grid < 0.02 * len(loaded.records)


def test_the_nmpc_bound_models_the_continuous_robot_on_the_wall_clock():
    # The wall-clock robot moves continuously (exact lags, integrated pose). With the
    # paper's Euler model the NMPC, meant as the bound, tracked at 0.0039 m in this replay
    # against 0.0031 m lock-stepped; with the exact lags and trapezoidal poses at 0.0031 m.
    errors = {}
    for rule in ("euler", "trapezoidal"):
        settings = ControllerSettings(method="nmpc", kinematics=rule)
        trace = run_wall_clock(settings, SimSettings(), STEPS, LOADED)
        assert summarize(trace, STEPS)["solver_failures"] == 0
        errors[rule] = summarize(trace, STEPS)["mean_error_m"]
    assert errors["trapezoidal"] < 0.9 * errors["euler"], errors
    assert errors["trapezoidal"] < 0.0036, errors


def test_the_timing_model_is_deterministic():
    runs = [run_wall_clock(ControllerSettings(method="nmpc"), SimSettings(), 100, LOADED)
            for _ in range(2)]
    first, second = ([(r.stamp, r.x, r.u_v) for r in run.records] for run in runs)
    assert first == second


def test_after_a_stall_longer_than_odom_timeout_the_reference_meets_the_robot():
    # The computer stalls for 0.4 s: the odometry is stale when the ticks resume (stop,
    # resync), but the base kept its last command meanwhile, so the robot went on while the
    # reference stood. Braking back to the waiting reference gave a 0.15-0.3 m spike.
    timing = TimingModel(wake_mean=0.0003, work=0.0015, latency=0.0005, stalls=((20.0, 0.4),))
    trace = run_wall_clock(ControllerSettings(), SimSettings(), STEPS, timing)
    phases = [record.phase for record in trace.records]
    assert "stopped" in phases and "resync" in phases  # the stall was a gap
    metrics = summarize(trace, STEPS)
    assert metrics["max_error_m"] < 0.03, metrics["max_error_m"]
    assert metrics["mean_error_m"] < 0.005


def test_late_ticks_do_not_unsettle_the_data_model_on_the_mujoco_robot():
    """Ticks and odometry about 1 ms late at random, as in the nodes (median 0.9 ms), on the
    physics robot: with the slack's weight capped at its default the error stays near the
    punctual run's; a ceiling of 1000 trusts the initial window's timing errors and the
    robot drifts off the path on straights."""
    sim = SimSettings(plant="mujoco", mujoco_robot="jackal")
    late = TimingModel(work=0.0016, latency=0.0005, odom_phase=0.004, wake_mean=0.0012,
                       seed=2)

    def error(timing: TimingModel, **overrides) -> float:
        trace = run_wall_clock(ControllerSettings(**overrides), sim, 600, timing)
        return summarize(trace, 600)["mean_error_m"]

    punctual = error(dataclasses.replace(late, wake_mean=0.0))
    default, trusting = error(late), error(late, lambda_sigma_max=1000.0)
    assert default < 1.25 * punctual, (default, punctual)  # 1.01x measured
    assert trusting > 1.4 * punctual, (trusting, punctual)  # 1.58x measured
