"""Reference trajectories x_kin^ref(t) = [p_x, p_y, theta] (m, m, rad).

Every reference is a :class:`TimedPath`: timed positions with the heading taken from the
tangent and unwrapped, so it can be compared with the robot's unwrapped heading. The built-in
figure-eight and circle are periodic paths; :meth:`TimedPath.from_waypoints` takes any timed
list of positions, such as the poses and stamps of a ``nav_msgs/Path``.

Placement: with ``anchor = "robot"`` the reference is rotated and translated so that its pose
at t = 0 equals the robot's pose when tracking starts (the end of the collection phase); the
tracking error then shows the convergence from the robot's velocity at that moment.
"""

from __future__ import annotations

import numpy as np


class TimedPath:
    """Piecewise-linear timed path with an unwrapped tangent heading.

    Args:
        times: sample times (s), shape (n,), strictly increasing, starting at 0.
        xy: positions (m), shape (n, 2).
        heading: unwrapped heading (rad), shape (n,); from the tangent when omitted.
        periodic: repeat with period ``times[-1]`` (the last sample closes the loop);
            otherwise hold the final pose after the last time.
    """

    def __init__(self, times: np.ndarray, xy: np.ndarray, heading: np.ndarray | None = None,
                 periodic: bool = False) -> None:
        times = np.asarray(times, dtype=float)
        xy = np.asarray(xy, dtype=float)
        if times.ndim != 1 or xy.shape != (times.size, 2) or times.size < 2:
            raise ValueError("a timed path needs n >= 2 times and an (n, 2) array of positions")
        if not np.all(np.isfinite(times)) or not np.all(np.isfinite(xy)):
            raise ValueError("a timed path must have finite times and positions")
        if np.any(np.diff(times) <= 0.0):
            raise ValueError("a timed path needs strictly increasing times")
        self.times = times - times[0]
        self.xy = xy
        if heading is None:
            heading = tangent_heading(xy)
        self.heading = np.asarray(heading, dtype=float)
        self.periodic = periodic

    @classmethod
    def from_waypoints(cls, times: np.ndarray, xy: np.ndarray) -> TimedPath:
        """A non-periodic path through timed waypoints (e.g. a ``nav_msgs/Path``)."""
        return cls(times, xy)

    @property
    def duration(self) -> float:
        """Time of the last sample (s); the period of a periodic path."""
        return float(self.times[-1])

    def poses(self, t: np.ndarray | float) -> np.ndarray:
        """Reference poses at times ``t`` (s): shape (len(t), 3), or (3,) for a scalar."""
        scalar = np.ndim(t) == 0
        t = np.atleast_1d(np.asarray(t, dtype=float))
        turns = np.zeros_like(t)
        if self.periodic:
            turns = np.floor(t / self.duration)
            t = t - turns * self.duration
        x = np.interp(t, self.times, self.xy[:, 0])
        y = np.interp(t, self.times, self.xy[:, 1])
        theta = np.interp(t, self.times, self.heading)
        if self.periodic:
            theta = theta + turns * (self.heading[-1] - self.heading[0])
        out = np.column_stack([x, y, theta])
        return out[0] if scalar else out

    def anchored(self, pose: np.ndarray) -> TimedPath:
        """The same path rotated and translated so that its pose at t = 0 is ``pose``."""
        pose = np.asarray(pose, dtype=float)
        rotation = pose[2] - self.heading[0]
        c, s = np.cos(rotation), np.sin(rotation)
        rotated = (self.xy - self.xy[0]) @ np.array([[c, s], [-s, c]])
        return TimedPath(self.times, rotated + pose[:2], self.heading + rotation, self.periodic)

    def speed_range(self) -> dict[str, float]:
        """Min/max linear (m/s) and max |angular| (rad/s) speed along the path."""
        dt = np.diff(self.times)
        v = np.linalg.norm(np.diff(self.xy, axis=0), axis=1) / dt
        w = np.abs(np.diff(self.heading)) / dt
        return {"v_min": float(v.min()), "v_max": float(v.max()), "omega_max": float(w.max())}


def tangent_heading(xy: np.ndarray) -> np.ndarray:
    """Unwrapped heading (rad) of the tangent of a sampled curve (n, 2)."""
    velocity = np.gradient(xy, axis=0)
    return np.unwrap(np.arctan2(velocity[:, 1], velocity[:, 0]))


def _closed_curve(period: float, samples: int, x_of, y_of) -> TimedPath:
    times = np.linspace(0.0, period, samples + 1)
    phase = 2.0 * np.pi * times / period
    xy = np.column_stack([x_of(phase), y_of(phase)])
    # Exact tangent from the derivative of the phase (central differences would round the
    # heading at the loop's closing point).
    eps = 1e-6
    dxy = np.column_stack([x_of(phase + eps) - x_of(phase - eps),
                           y_of(phase + eps) - y_of(phase - eps)])
    heading = np.unwrap(np.arctan2(dxy[:, 1], dxy[:, 0]))
    return TimedPath(times, xy, heading, periodic=True)


def figure_eight(half_width: float = 2.0, half_height: float = 1.0, period: float = 40.0,
                 samples: int = 4000) -> TimedPath:
    """Lissajous figure-eight ``x = a sin(wt)``, ``y = b sin(2 wt)`` with ``w = 2 pi / period``.

    Defaults (a = 2 m, b = 1 m, 40 s a loop, 4 m x 2 m overall) keep v in [0.21, 0.44] m/s
    and |omega| below 0.50 rad/s, inside the paper's bounds v in [0, 1], omega in [-1, 1].
    """
    return _closed_curve(period, samples, lambda p: half_width * np.sin(p),
                         lambda p: half_height * np.sin(2.0 * p))


def circle(radius: float = 2.0, period: float = 40.0, samples: int = 4000) -> TimedPath:
    """Counter-clockwise circle of ``radius`` (m) through the origin, one loop a ``period``."""
    return _closed_curve(period, samples, lambda p: radius * np.sin(p),
                         lambda p: radius * (1.0 - np.cos(p)))


def builtin_reference(kind: str, size: list[float], period: float) -> TimedPath:
    """The reference named by the ``reference`` parameter."""
    if kind == "figure_eight":
        return figure_eight(size[0], size[1], period)
    if kind == "circle":
        return circle(size[0], period)
    raise ValueError(f"unknown reference '{kind}'")
