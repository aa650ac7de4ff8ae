"""Supervisor: every safety rule of a tick, without ROS."""

import math
import time

import numpy as np
import pytest

from kideepc_ros.core.odometry import OdomSample, carried_forward, fitted, interpolated
from kideepc_ros.core.params import load_controller_settings, load_sim_settings
from kideepc_ros.core.plants import make_plant
from kideepc_ros.core.solvers import SolveResult
from kideepc_ros.core.supervisor import PE_RANK_TICKS, Supervisor
from kideepc_ros.core.trace import Health, Phase

TS = 0.05


def _supervisor(**overrides):
    return Supervisor(load_controller_settings(overrides=overrides))


def _run(supervisor, plant, ticks, start=0, odom=None):
    """``ticks`` lock-stepped ticks from tick ``start``; odom(k, now) may replace the sample."""
    outputs = []
    for k in range(start, start + ticks):
        now = k * TS
        sample = OdomSample(now, plant.measure(), now) if odom is None else odom(k, now)
        if sample is not None:
            supervisor.add_odometry(sample)
        output = supervisor.step(now)
        outputs.append(output)
        plant.step(output.command)
    return outputs


@pytest.fixture
def tracking():
    """A supervisor (lock-stepped) that has collected its data and tracks."""
    supervisor = _supervisor(clock_mode="sim")
    plant = make_plant(load_sim_settings())
    ticks = supervisor.settings.data_length + 3
    outputs = _run(supervisor, plant, ticks)
    assert outputs[-1].record.phase == Phase.TRACKING
    return supervisor, plant, ticks


def test_no_odometry_yet_is_a_stop_with_a_warning():
    supervisor = _supervisor()
    output = supervisor.step(0.0)
    assert output.record.phase == Phase.STOPPED
    assert output.level == Health.WARN and "no odometry yet" in output.message
    np.testing.assert_array_equal(output.command, [0.0, 0.0])
    assert supervisor.stale_odom == 0  # nothing was ever there to go stale


def test_collection_then_tracking_with_ok_health(tracking):
    supervisor, _, _ = tracking
    assert supervisor.stamp_mismatches == 0 and supervisor.stale_odom == 0
    assert supervisor.core.failures == 0


@pytest.mark.parametrize("bad", ["nan", "stale", "future", "received_long_ago"])
def test_unusable_odometry_stops_then_resyncs(tracking, bad):
    supervisor, plant, ticks = tracking
    settings = supervisor.settings

    def odom(k, now):
        state = plant.measure()
        if bad == "nan":
            return OdomSample(now, np.full(5, np.nan), now)
        if bad == "stale":
            return OdomSample(now - settings.odom_timeout - 0.01, state, now)
        if bad == "future":
            return OdomSample(now + settings.odom_future_tolerance + 0.5, state, now)
        # stamped in the future (tolerated), but its source died long ago
        return OdomSample(now + 0.5 * settings.odom_future_tolerance, state,
                          now - settings.odom_timeout - 0.01)

    bad_outputs = _run(supervisor, plant, 4, ticks, odom)
    for output in bad_outputs:
        assert output.record.phase == Phase.STOPPED
        assert output.level == Health.WARN and output.message.startswith("stopped:")
        np.testing.assert_array_equal(output.command, [0.0, 0.0])
    assert supervisor.stale_odom == 4
    good = _run(supervisor, plant, settings.t_ini + 2, ticks + 4)
    phases = [o.record.phase for o in good]
    assert phases[: settings.t_ini] == [Phase.RESYNC] * settings.t_ini
    assert phases[-1] == Phase.TRACKING
    assert all(o.level == Health.WARN for o in good[: settings.t_ini])


def test_lockstep_stamp_mismatch_is_counted_and_warned(tracking):
    supervisor, plant, ticks = tracking
    outputs = _run(supervisor, plant, 2, ticks,
                   lambda k, now: OdomSample(now - 2 * TS, plant.measure(), now))
    assert supervisor.stamp_mismatches == 2
    assert all(o.level == Health.WARN and "is not the tick time" in o.message for o in outputs)
    assert all(o.record.phase == Phase.TRACKING for o in outputs)


def test_wall_clock_repeated_odometry_is_a_mismatch_and_is_carried_forward():
    supervisor = _supervisor(clock_mode="wall")
    state = np.array([1.0, 2.0, 0.0, 0.5, 0.0])
    supervisor.add_odometry(OdomSample(0.0, state, 0.0))
    first = supervisor.step(0.01)
    second = supervisor.step(0.06)  # no newer odometry
    assert first.level == Health.OK and supervisor.stamp_mismatches == 1
    assert second.level == Health.WARN and "newer than the previous tick's" in second.message
    # The state used is the odometry carried forward to each tick's time.
    assert first.record.x == pytest.approx(1.0 + 0.5 * 0.01)
    assert second.record.x == pytest.approx(1.0 + 0.5 * 0.06)
    assert second.record.odom_age_ms == pytest.approx(60.0)


def test_carried_forward_follows_the_unicycle():
    state = np.array([0.0, 0.0, 0.0, 1.0, 0.5])
    moved = carried_forward(state, 0.2)
    assert moved[2] == pytest.approx(0.1)
    assert moved[0] == pytest.approx(0.2 * math.cos(0.05))
    assert moved[1] == pytest.approx(0.2 * math.sin(0.05))
    np.testing.assert_array_equal(moved[3:], state[3:])
    np.testing.assert_array_equal(carried_forward(state, 0.0), state)


def test_late_work_is_a_deadline_miss(tracking):
    supervisor, plant, ticks = tracking
    now, before = ticks * TS, supervisor.deadline_misses  # a busy machine may have had some
    supervisor.add_odometry(OdomSample(now, plant.measure(), now))
    output = supervisor.step(now, work_time=2 * TS)
    assert supervisor.deadline_misses == output.record.deadline_misses == before + 1
    assert output.level == Health.WARN and "tick work 100.0 ms > period 50 ms" in output.message


def test_solver_failures_warn_then_error(tracking):
    supervisor, plant, ticks = tracking
    limit = supervisor.settings.max_consecutive_failures

    def failing(w0, data, iterations=1):
        return SolveResult(np.full_like(w0, np.nan), False, "forced", 1, 0.0, np.zeros(1))

    supervisor.core.solver.solve = failing
    outputs = _run(supervisor, plant, limit + 2, ticks)
    assert [o.level for o in outputs[:limit]] == [Health.WARN] * limit
    assert outputs[-1].level == Health.ERROR and "zero command" in outputs[-1].message
    np.testing.assert_array_equal(outputs[-1].command, [0.0, 0.0])
    assert outputs[-1].record.failures == limit + 2
    for output in outputs:
        assert np.all(np.isfinite(output.command))
        assert np.all(np.abs(output.command) <= 1.0)


def test_pe_rank_is_reported_on_tracking(tracking):
    supervisor, plant, ticks = tracking
    output = _run(supervisor, plant, 1, ticks)[0]
    assert output.record.pe_required == 2 * supervisor.core.pe_order
    assert output.record.pe_rank == output.record.pe_required


def test_the_periodic_pe_rank_runs_after_the_tick_the_next_record_shows_it(tracking):
    supervisor, plant, ticks = tracking
    calls = []
    supervisor.core.pe_rank = lambda: calls.append(supervisor.ticks) or (len(calls), 99)
    outputs = _run(supervisor, plant, PE_RANK_TICKS + 1, ticks)
    assert len(calls) == 1  # due once in PE_RANK_TICKS ticks (the phase did not change)
    due = next(i for i, o in enumerate(outputs) if o.record.pe_rank == 1) - 1
    assert outputs[due].record.pe_required != 99  # the due tick's record: the old value
    assert outputs[due + 1].record.pe_required == 99
    assert outputs[due + 1].record.housekeeping_ms > 0.0  # timed apart, after that tick
    assert outputs[due].record.housekeeping_ms == 0.0


def test_a_heading_glitch_is_ignored_not_unwrapped_into_a_spin(tracking):
    supervisor, plant, ticks = tracking
    glitches = {ticks: 2.0, ticks + 1: 4.0}

    def odom(k, now):
        state = plant.measure()
        state[2] += glitches.get(k, 0.0)
        return OdomSample(now, state, now)

    outputs = _run(supervisor, plant, 8, ticks, odom)
    assert all("odometry ignored: turned" in outputs[i].message for i in (0, 1))
    # The heading the controller uses never left the true one (no 2 pi offset, no spin).
    for output in outputs:
        assert abs(output.record.theta - plant.state[2]) < 0.2
    assert outputs[-1].record.phase == Phase.TRACKING
    assert np.all(np.abs([o.command for o in outputs]) <= 1.0)


def test_a_rebased_frame_resyncs_and_restarts_the_reference_at_the_robot(tracking):
    supervisor, plant, ticks = tracking
    offset = np.array([-5.0, 3.0, 1.0, 0.0, 0.0])

    def odom(k, now):  # the robot's odometry restarts elsewhere and stays there
        return OdomSample(now, plant.measure() + offset, now)

    outputs = _run(supervisor, plant, 12, ticks, odom)
    assert "odometry ignored: moved" in outputs[0].message
    rebased = next(i for i, o in enumerate(outputs) if "re-based" in o.message)
    assert rebased == 2  # the third consistent sample
    assert outputs[rebased + 1].record.phase == Phase.RESYNC
    last = outputs[-1].record
    assert last.phase == Phase.TRACKING
    # The built-in reference restarted where the robot is in the new frame (5.9 m away in
    # the old one).
    assert np.hypot(last.ref_x - last.x, last.ref_y - last.y) < 0.15


def test_an_invalid_message_stops_with_its_reason(tracking):
    supervisor, plant, ticks = tracking
    outputs = _run(supervisor, plant, 2, ticks, lambda k, now: OdomSample(
        now, plant.measure(), now, problem="orientation quaternion of norm 0"))
    assert all(o.record.phase == Phase.STOPPED for o in outputs)
    assert "odometry is invalid: orientation quaternion of norm 0" in outputs[-1].message
    np.testing.assert_array_equal(outputs[-1].command, [0.0, 0.0])


def _path(n=50, speed=0.2, start=(0.0, 0.0)):
    times = np.arange(n) * 0.1
    xy = np.column_stack([start[0] + speed * times, np.full(n, start[1])])
    return times, xy


@pytest.mark.parametrize(("kind", "expected"), [
    ("long", "poses > max_reference_poses"),
    ("frame", "frame 'map' is not the odometry's 'odom'"),
    ("zero-length", "zero length"),
])
def test_refused_references_are_visible_in_the_diagnostics(tracking, kind, expected):
    supervisor, plant, ticks = tracking
    times, xy = _path(supervisor.settings.max_reference_poses + 1 if kind == "long" else 50)
    if kind == "zero-length":  # a planner path (no timing) that goes nowhere
        times, xy = np.zeros_like(times), np.zeros_like(xy)
    before = supervisor.core.reference
    assert supervisor.offer_reference(times, xy, "map" if kind == "frame" else "odom") is None
    assert supervisor.core.reference is before
    outputs = _run(supervisor, plant, 3, ticks)
    assert all(o.level == Health.ERROR and expected in o.message for o in outputs)


def test_a_planner_path_without_timing_is_time_parametrised(tracking):
    supervisor, plant, ticks = tracking
    _, xy = _path()
    followed = supervisor.offer_reference(np.zeros(len(xy)), xy, "odom")  # all stamps zero
    assert followed is not None
    assert followed.speed_range()["v_max"] == pytest.approx(supervisor.settings.path_speed)


def test_a_too_fast_reference_is_slowed_down_and_a_far_one_warned(tracking):
    supervisor, plant, ticks = tracking
    times, xy = _path(speed=2.0, start=(10.0, 0.0))  # 2 m/s against v <= 1 m/s
    followed = supervisor.offer_reference(times, xy, "odom")
    assert followed is not None
    assert followed.speed_range()["v_max"] == pytest.approx(1.0)
    message = _run(supervisor, plant, 1, ticks)[0].message
    assert "2.00x too fast for the bounds" in message and "m from the robot" in message


def test_interpolated_between_the_samples_around_a_tick():
    history = [OdomSample(0.00, np.array([0.0, 0.0, 3.1, 0.2, 0.0])),
               OdomSample(0.02, np.array([1.0, 2.0, -3.1, 0.4, 1.0]))]
    state = interpolated(history, 0.005, 0.05)
    np.testing.assert_allclose(state[[0, 1, 3, 4]], [0.25, 0.5, 0.25, 0.25])
    assert state[2] == pytest.approx(3.1 + 0.25 * (2 * math.pi - 6.2))  # the short way
    np.testing.assert_array_equal(interpolated(history, 0.02, 0.05), history[1].state)
    assert interpolated(history, 0.03, 0.05) is None  # no sample after it yet
    assert interpolated(history, 0.01, 0.01) is None  # the samples are too far apart


def _wall_ticks(supervisor, ticks, late=None, odometry_gap=None, work=0.002):
    """``ticks`` wall-clock ticks at 20 Hz with odometry at 50 Hz of a robot whose speed
    ramps up; tick k starts ``late(k)`` s late and publishes ``work`` s after it starts;
    odometry stamped inside ``odometry_gap`` (start, end) is lost."""
    def truth(t):
        return np.array([0.1 * t + 0.05 * t * t, 0.0, 0.0, 0.1 + 0.1 * t, 0.0])

    commands = []
    for k in range(ticks):
        scheduled = 0.05 * k
        delay = late(k) if late is not None else 0.0
        for i in range(50):  # every sample stamped before the tick's start has arrived
            t = 0.02 * i
            if scheduled - 0.05 < t <= scheduled + delay and not (
                    odometry_gap and odometry_gap[0] <= t <= odometry_gap[1]):
                supervisor.add_odometry(OdomSample(t, truth(t), t))
        output = supervisor.step(scheduled + delay, jitter=delay,
                                 publish=lambda _, at=scheduled + delay + work: at)
        commands.append(output.command)
    return np.array(commands), truth


def test_wall_clock_pairs_are_on_the_tick_grid_with_the_inputs_as_applied():
    supervisor = _supervisor(clock_mode="wall")
    late = {3: 0.03}  # the fourth tick starts 30 ms late: its command acts 32 ms late
    commands, truth = _wall_ticks(supervisor, 12, late=lambda k: late.get(k, 0.0))
    assert supervisor.off_grid == 0  # a late tick is no reason to lose its pair
    window = supervisor.core.data
    assert window.count == 11  # the last tick's pair waits for the odometry after it
    # The states are those at the scheduled times, 0.05 k, whatever the tick's start.
    states, inputs = window.states[-11:], window.inputs[-11:]  # oldest first
    np.testing.assert_allclose(states[:, 0], [truth(0.05 * k)[0] for k in range(11)],
                               atol=1e-5)  # a linear interpolation of a parabola: 5e-6 off
    # The inputs are what the plant had over each period: the previous command until the
    # tick's command was published.
    share = (0.03 + 0.002) / 0.05
    np.testing.assert_allclose(inputs[3], share * commands[2] + (1 - share) * commands[3])
    share = 0.002 / 0.05
    np.testing.assert_allclose(inputs[5], share * commands[4] + (1 - share) * commands[5])


def test_wall_clock_velocities_are_fitted_with_the_bend_where_a_command_acts():
    # v bends at 0.051 s (when the tick at 0.05 s published); odometry every 20 ms.
    def v(t):
        return 0.2 + 0.5 * t + 2.0 * max(0.0, t - 0.051)

    history = [OdomSample(t, np.array([0.0, 0.0, 0.0, v(t), 0.0]), t)
               for t in (0.0, 0.02, 0.04, 0.06, 0.08)]
    state = fitted(history, 0.05, 0.05, since=0.001, switch=0.051)
    assert state[3] == pytest.approx(v(0.05), abs=1e-9)
    # Interpolation across the bend misses it.
    assert abs(interpolated(history, 0.05, 0.05)[3] - v(0.05)) > 5e-3


def test_wall_clock_fit_falls_back_to_interpolation_on_repeated_stamps():
    # Three samples at one stamp: the line's slope is undetermined (a rank-deficient fit).
    history = [OdomSample(0.05, np.array([0.0, 0.0, 0.0, v, 0.0]), 0.05)
               for v in (0.2, 0.3, 0.4)]
    state = fitted(history, 0.05, 0.05, since=-1.0, switch=1.0)
    np.testing.assert_array_equal(state, interpolated(history, 0.05, 0.05))
    assert np.isfinite(state).all()


def test_wall_clock_a_tick_without_odometry_around_it_stays_out_of_the_data_window():
    supervisor = _supervisor(clock_mode="wall")
    _wall_ticks(supervisor, 12, odometry_gap=(0.13, 0.31))  # 0.12 ... 0.32: 200 ms apart
    assert supervisor.off_grid == 4  # the ticks at 0.15 ... 0.3 s: no bracket in 150 ms
    assert supervisor.core.data.count == 12 - 1 - 4


def test_step_publishes_once_between_deciding_and_closing():
    supervisor = _supervisor()
    seen = []
    output = supervisor.step(0.0, publish=lambda out: seen.append((out.command.copy(),
                                                                   out.message)))
    assert len(seen) == 1 and seen[0][1] == ""  # published before the tick was closed
    np.testing.assert_array_equal(seen[0][0], output.command)
    assert "no odometry yet" in output.message


def test_tick_work_is_split_into_wall_and_cpu_time(tracking):
    supervisor, plant, ticks = tracking
    now, spent = ticks * TS, []

    def compute(_) -> None:
        start = time.thread_time()
        sum(i * i for i in range(200_000))
        spent.append(1e3 * (time.thread_time() - start))

    supervisor.add_odometry(OdomSample(now, plant.measure(), now))
    busy = supervisor.step(now, publish=compute)
    supervisor.add_odometry(OdomSample(now + TS, plant.measure(), now + TS))
    waiting = supervisor.step(now + TS, publish=lambda _: time.sleep(0.02))
    for record in (busy.record, waiting.record):  # CPU time never exceeds the wall time
        assert 0.0 < record.work_cpu_ms <= record.work_ms + 1.0
    assert busy.record.work_cpu_ms >= spent[0]  # the computation's CPU time is in it
    assert waiting.record.work_ms >= 20.0 and waiting.record.work_cpu_ms < 15.0  # asleep


def test_the_velocity_fit_matches_least_squares_and_refuses_dependent_columns():
    from kideepc_ros.core.odometry import _intercept

    rng = np.random.default_rng(7)
    for columns in (2, 3):
        for _ in range(20):
            t = np.sort(rng.uniform(-0.05, 0.05, 5))
            design = np.column_stack([np.ones(5), t, np.maximum(0.0, t - 0.01)][:columns])
            values = rng.standard_normal((5, 2))
            expected, _, rank, _ = np.linalg.lstsq(design, values, rcond=None)
            if rank < columns:  # every sample on one side of the bend: lstsq's rank check
                assert _intercept(design, values) is None
            else:
                np.testing.assert_allclose(_intercept(design, values), expected[0], atol=1e-12)
    repeated = np.column_stack([np.ones(3), np.full(3, 0.02), np.zeros(3)])
    assert _intercept(repeated, np.ones((3, 2))) is None
    assert _intercept(repeated[:, :2], np.ones((3, 2))) is None
