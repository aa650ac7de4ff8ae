"""References: figure-eight, circle, timed waypoints; unwrapped heading; anchoring."""

import numpy as np
import pytest

from kideepc_ros.core.reference import (
    TimedPath,
    builtin_reference,
    circle,
    figure_eight,
    initial_speeds,
    reference_from_path,
    time_parametrised_path,
)


def test_figure_eight_shape_and_speeds_within_bounds():
    ref = figure_eight(2.0, 1.0, 60.0)
    poses = ref.poses(np.array([0.0, 15.0, 45.0]))
    np.testing.assert_allclose(poses[:, :2], [[0, 0], [2, 0], [-2, 0]], atol=1e-9)
    speeds = ref.speed_range()
    assert 0.13 < speeds["v_min"] < speeds["v_max"] < 0.31
    assert speeds["omega_max"] < 0.35


def test_periodic_heading_is_continuous_across_loops():
    ref = circle(2.0, 60.0)
    t = np.arange(0.0, 180.0, 0.05)
    theta = ref.poses(t)[:, 2]
    assert np.max(np.abs(np.diff(theta))) < 0.01
    assert theta[-1] == pytest.approx(2 * np.pi * 3, abs=0.02)  # three turns, unwrapped


def test_figure_eight_heading_has_no_jumps():
    ref = figure_eight()
    theta = ref.poses(np.arange(0.0, 120.0, 0.05))[:, 2]
    # |omega| <= 0.5 rad/s on the default figure-eight: at most 0.025 rad a 0.05 s step.
    assert np.max(np.abs(np.diff(theta))) < 0.03


def test_waypoints_heading_from_tangent_and_hold_at_end():
    times = np.array([0.0, 1.0, 2.0, 3.0])
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    path = TimedPath.from_waypoints(times, xy)
    assert path.poses(0.0)[2] == pytest.approx(0.0, abs=1e-9)
    assert path.poses(3.0)[2] == pytest.approx(np.pi, abs=1e-9)  # unwrapped, not -pi
    np.testing.assert_allclose(path.poses(10.0), path.poses(3.0))
    np.testing.assert_allclose(path.poses(0.5)[:2], [0.5, 0.0])


def test_anchoring_places_start_at_the_robot_pose():
    ref = figure_eight().anchored(np.array([1.0, -2.0, 7.0]))
    np.testing.assert_allclose(ref.poses(0.0), [1.0, -2.0, 7.0], atol=1e-12)
    original = figure_eight()
    # Rigid motion: distances between points are preserved.
    d0 = np.linalg.norm(original.poses(10.0)[:2] - original.poses(0.0)[:2])
    d1 = np.linalg.norm(ref.poses(10.0)[:2] - ref.poses(0.0)[:2])
    assert d1 == pytest.approx(d0)


def test_invalid_paths_are_refused():
    with pytest.raises(ValueError):
        TimedPath(np.array([0.0, 0.0]), np.zeros((2, 2)))
    with pytest.raises(ValueError):
        TimedPath(np.array([0.0, 1.0]), np.array([[0.0, np.nan], [1.0, 1.0]]))
    with pytest.raises(ValueError):
        builtin_reference("square", [1.0, 1.0], 10.0)


# ------------------------------------------------------------- geometry-only paths
RECT = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0], [0.0, 0.0]])
TS = 0.05


def _sampled(path, ts=TS):
    """Poses at the controller's period, and the v, omega, dv/dt they ask for."""
    poses = path.poses(np.arange(0.0, path.duration + ts, ts))
    v = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1) / ts
    omega = np.diff(poses[:, 2]) / ts
    return poses, v, omega, np.diff(v) / ts


def test_rectangle_heading_is_constant_along_each_side_and_turns_at_corners():
    path = time_parametrised_path(RECT, 0.3, 0.5, 1.0, 0.5)
    for side, (a, b) in enumerate(zip(RECT[:-1], RECT[1:], strict=True)):
        along = b - a
        offset = path.xy - a
        on_side = (np.abs(along[0] * offset[:, 1] - along[1] * offset[:, 0]) < 1e-9) & (
            np.linalg.norm(offset, axis=1) > 1e-6) & (np.linalg.norm(path.xy - b, axis=1) > 1e-6)
        assert on_side.sum() > 100
        np.testing.assert_allclose(path.heading[on_side], side * np.pi / 2.0, atol=1e-12)
    # Corners reached exactly, at rest; the heading unwrapped to 3 pi / 2 at the end.
    for corner in RECT[1:]:
        assert np.min(np.linalg.norm(path.xy - corner, axis=1)) < 1e-12
    assert path.heading[-1] == pytest.approx(1.5 * np.pi)
    np.testing.assert_allclose(path.poses(path.duration + 5.0)[:2], RECT[-1], atol=1e-12)


@pytest.mark.parametrize("options", [{}, {"spin_angle": 2.0}])  # turn in place / fillets
def test_geometric_timing_respects_speed_turn_rate_and_acceleration(options):
    path = time_parametrised_path(RECT, 0.3, 0.5, 1.0, 0.5, **options)
    _, v, omega, dv = _sampled(path)
    assert v.max() == pytest.approx(0.3, abs=1e-6)
    assert np.abs(omega).max() <= 0.5 + 1e-3
    assert np.abs(dv).max() <= 0.5 * 1.05  # sampling at Ts: within 5 %
    # Curvature bound: v * |kappa| = |omega| wherever it moves and turns.
    assert np.all(np.abs(omega[v > 1e-3]) <= 0.5 + 1e-3)
    # Perimeter 10 m at 0.3 m/s plus the corners: not much longer.
    assert 10.0 / 0.3 < path.duration < 10.0 / 0.3 + 4 * (np.pi / 2 / 0.5 + 2.0)


def test_fillets_cut_a_gentle_bend_within_tolerance_and_keep_moving():
    # A planner-style dense polyline: a half circle of radius 2 m in 60 points.
    angle = np.linspace(0.0, np.pi, 60)
    xy = np.column_stack([2.0 * np.cos(angle), 2.0 * np.sin(angle)])
    path = time_parametrised_path(xy, 0.3, 0.5, 1.0, 0.5, corner_tolerance=0.01)
    _, v, _, _ = _sampled(path)
    moving = slice(int(1.0 / TS), -int(1.0 / TS))  # away from the start and the stop
    assert v[moving].min() > 0.25
    radius = np.linalg.norm(path.xy, axis=1)
    assert np.all(radius <= 2.0 + 1e-9) and np.all(radius >= 2.0 * np.cos(np.pi / 118) - 0.01)


def test_reference_from_path_uses_increasing_stamps_and_times_the_rest():
    times = np.array([0.0, 10.0, 17.0, 27.0, 34.0])
    timed = reference_from_path(times + 100.0, RECT, 0.3, 0.5)
    np.testing.assert_allclose(timed.times, times)
    geometric = time_parametrised_path(RECT, 0.3, 0.5)
    for stamps in (np.zeros(5), np.full(5, 42.0), np.array([0.0, 1.0, 1.0, 2.0, 3.0]), None):
        path = reference_from_path(stamps, RECT, 0.3, 0.5)
        np.testing.assert_allclose(path.times, geometric.times)
        np.testing.assert_allclose(path.heading, geometric.heading)


@pytest.mark.parametrize(("xy", "message"), [
    (np.zeros((1, 2)), "at least 2"),
    (np.array([[0.0, 0.0], [np.nan, 1.0]]), "finite"),
    (np.ones((4, 2)), "zero length"),
])
def test_reference_from_path_refuses_unusable_geometry(xy, message):
    with pytest.raises(ValueError, match=message):
        reference_from_path(np.zeros(len(xy)), xy, 0.3, 0.5)


def test_waypoint_file_with_x_y_only_is_time_parametrised(tmp_path):
    from kideepc_ros.cli.experiment import _read_waypoints
    from kideepc_ros.core.dimensions import path_options
    from kideepc_ros.core.params import load_controller_settings

    settings = load_controller_settings()
    expected = time_parametrised_path(RECT, **path_options(settings))
    for header in ("x,y\n", "# x,y\n", ""):
        csv = tmp_path / "rect.csv"
        csv.write_text(header + "\n".join(f"{x},{y}" for x, y in RECT) + "\n")
        path = _read_waypoints(csv, settings)
        np.testing.assert_allclose(path.times, expected.times)
        np.testing.assert_allclose(path.xy, expected.xy)
    csv.write_text("t,x,y\n0,0,0\n1,1,0\n")
    np.testing.assert_allclose(_read_waypoints(csv, settings).times, [0.0, 1.0])


@pytest.mark.parametrize("method", ["nmpc", "kideepc"])
def test_rectangle_from_its_corners_is_tracked_closely(method):
    from kideepc_ros.core.experiment import run_closed_loop
    from kideepc_ros.core.params import load_controller_settings, load_sim_settings
    # The collection is centred on, and ends at, the speeds of the reference it is given:
    # pinned here, so that the built-in reference's run below finds where the path's starts.
    settings = load_controller_settings(overrides={"method": method,
                                                   "excitation_center": "offset",
                                                   "excitation_handover": "none"})
    plant = load_sim_settings()
    # A given path is used as-is in the odom frame: start it where tracking starts (the
    # collection is deterministic), first side along the robot's heading.
    start = run_closed_loop(settings, plant, 1).tracking().state[0]
    c, s = np.cos(start[2]), np.sin(start[2])
    corners = start[:2] + RECT @ np.array([[c, s], [-s, c]])
    path = time_parametrised_path(corners, 0.3, 0.5, omega_max=0.5, initial_speed=start[3])
    # 300 steps = 15 s: the first side, the first corner turned in place, part of the second.
    errors = run_closed_loop(settings, plant, 300, path).tracking().errors
    assert errors.mean() < 0.005
    assert errors[20:].max() < 0.02


def test_a_timed_stop_holds_the_heading():
    # Moving along +y, 2 s at rest, moving on: the heading at rest is the one before (pi / 2),
    # not atan2(0, 0) = 0, which would ask the robot to turn on the spot while it waits.
    times = np.arange(8.0)
    xy = np.array([[0, 0], [0, 1], [0, 2], [0, 2], [0, 2], [0, 2], [0, 3], [0, 4]], float)
    path = TimedPath.from_waypoints(times, xy)
    np.testing.assert_allclose(path.poses(np.array([3.0, 4.0, 4.5]))[:, 2], np.pi / 2)


def test_stopping_path_brakes_waits_and_goes_on():
    from kideepc_ros.core.reference import StoppingPath, builtin_reference

    path = StoppingPath(figure_eight(), start=10.0, duration=15.0, ramp=3.0)
    t = np.arange(0.0, 60.0, 0.01)
    along = path.path_time(t)
    speed = np.gradient(along, t)
    assert np.all(np.diff(along) >= 0.0)
    assert np.allclose(along[t < 10.0], t[t < 10.0])
    assert np.allclose(speed[(t > 13.1) & (t < 27.9)], 0.0)  # standing
    assert np.allclose(along[t > 31.1], t[t > 31.1] - 18.0)  # 15 s + half of each ramp
    assert np.max(np.abs(np.diff(speed))) < 0.01  # no jump in speed
    held = path.poses(np.array([14.0, 20.0, 27.0]))
    assert np.allclose(held, held[0])  # pose and heading held at rest
    assert np.allclose(path.anchored(np.array([1.0, 2.0, 0.5])).poses(0.0), [1.0, 2.0, 0.5])
    assert isinstance(builtin_reference("figure_eight", [2.0, 1.0], 40.0, [10.0, 15.0]),
                      StoppingPath)
    assert not isinstance(builtin_reference("circle", [2.0, 1.0], 40.0, [10.0, 0.0]),
                          StoppingPath)


def test_mean_speed_is_the_path_length_over_its_period():
    # The Lissajous figure-eight's length by the arc-length integral of its analytic speed.
    a, b, period = 2.0, 1.0, 40.0
    t = np.linspace(0.0, period, 200001)
    w = 2.0 * np.pi / period
    speed = np.hypot(a * w * np.cos(w * t), 2.0 * b * w * np.cos(2.0 * w * t))
    expected = np.trapezoid(speed, t) / period
    assert figure_eight(a, b, period).mean_speed() == pytest.approx(expected, rel=1e-4)
    assert figure_eight(a, b, period / 2).mean_speed() == pytest.approx(2.0 * expected, rel=1e-4)
    stopping = builtin_reference("figure_eight", [a, b], period, [10.0, 5.0])
    assert stopping.mean_speed() == pytest.approx(expected, rel=1e-4)  # between the stops


def test_initial_speeds_are_the_references_twist_at_its_start():
    radius, period = 2.0, 40.0
    np.testing.assert_allclose(initial_speeds(circle(radius, period), 0.05),
                               [2.0 * np.pi * radius / period, 2.0 * np.pi / period], rtol=1e-3)
    # The figure-eight starts at its crossing, straight, at |(a w, 2 b w)|.
    w = 2.0 * np.pi / period
    np.testing.assert_allclose(initial_speeds(figure_eight(2.0, 1.0, period), 0.05),
                               [np.hypot(2.0 * w, 2.0 * w), 0.0], atol=2e-3)
