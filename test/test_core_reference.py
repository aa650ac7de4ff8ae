"""References: figure-eight, circle, timed waypoints; unwrapped heading; anchoring."""

import numpy as np
import pytest

from kideepc_ros.core.reference import TimedPath, builtin_reference, circle, figure_eight

pytestmark: list = []  # fast tier: no ROS, no install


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
