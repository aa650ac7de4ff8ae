"""Reference trajectories x_kin^ref(t) = [p_x, p_y, theta] (m, m, rad).

Every reference is a :class:`TimedPath`: timed positions with the heading taken from the
tangent and unwrapped, so it can be compared with the robot's unwrapped heading. The built-in
figure-eight and circle are periodic paths; :meth:`TimedPath.from_waypoints` takes any timed
list of positions, such as the poses and stamps of a ``nav_msgs/Path``; a
:class:`StoppingPath` adds a stop to one. A planner's path gives
geometry only (its stamps are all equal or zero): :func:`time_parametrised_path` times it for a
unicycle (segment headings, turns at the corners, a speed profile within v, ω and acceleration
bounds), and :func:`reference_from_path` picks one or the other from the stamps.

Placement: with ``anchor = "robot"`` the reference is rotated and translated so that its pose
at t = 0 equals the robot's pose when tracking starts (the end of the collection phase); the
tracking error then shows the convergence from the robot's velocity at that moment.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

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

    def mean_speed(self) -> float:
        """Path length over duration (m/s): the speed the robot keeps on average."""
        length = float(np.linalg.norm(np.diff(self.xy, axis=0), axis=1).sum())
        return length / self.duration

    def speed_range(self) -> dict[str, float]:
        """Min/max linear (m/s) and max |angular| (rad/s) speed along the path."""
        dt = np.diff(self.times)
        v = np.linalg.norm(np.diff(self.xy, axis=0), axis=1) / dt
        w = np.abs(np.diff(self.heading)) / dt
        return {"v_min": float(v.min()), "v_max": float(v.max()), "omega_max": float(w.max())}


def tangent_heading(xy: np.ndarray) -> np.ndarray:
    """Unwrapped heading (rad) of the tangent of a sampled curve (n, 2).

    Where the curve stands still (repeated positions: a stop at a waypoint) the heading is
    held from before the stop (from after it at the very start), not atan2(0, 0) = 0.
    """
    velocity = np.gradient(xy, axis=0)
    moving = np.hypot(velocity[:, 0], velocity[:, 1]) > 1e-9
    if not moving.any():
        return np.zeros(len(xy))
    heading = np.arctan2(velocity[:, 1], velocity[:, 0])
    index = np.where(moving, np.arange(len(xy)), 0)
    np.maximum.accumulate(index, out=index)  # the last moving sample at or before each one
    index[: np.argmax(moving)] = np.argmax(moving)
    return np.unwrap(heading[index])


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


@dataclass(frozen=True)
class StoppingPath:
    """``path`` with a stop: from ``start`` (s) the reference decelerates linearly to rest
    over ``ramp`` (s), stands for ``duration`` (s) at the pose it reached, then accelerates
    back over ``ramp`` and follows ``path`` on, ``duration + ramp`` behind it. Its pose (and
    heading) is held at rest: a waypoint dwell, a traffic stop."""

    path: TimedPath
    start: float
    duration: float
    ramp: float = 3.0

    def path_time(self, t: np.ndarray) -> np.ndarray:
        """The time along ``path`` reached at time ``t`` (s): the integral of the speed
        factor (1, ramping to 0, 0, ramping back to 1)."""
        t = np.asarray(t, dtype=float)
        start, ramp, rest = self.start, self.ramp, self.duration
        braking = np.clip(t - start, 0.0, ramp)
        going = np.clip(t - start - ramp - rest, 0.0, ramp)
        after = np.maximum(t - start - 2.0 * ramp - rest, 0.0)
        return (np.minimum(t, start) + braking - braking ** 2 / (2.0 * ramp)
                + going ** 2 / (2.0 * ramp) + after)

    def poses(self, t: np.ndarray | float) -> np.ndarray:
        """Reference poses at times ``t`` (s): (len(t), 3), or (3,) for a scalar."""
        return self.path.poses(self.path_time(t))

    def mean_speed(self) -> float:
        """The mean speed of ``path`` (m/s), the speed between stops."""
        return self.path.mean_speed()

    def anchored(self, pose: np.ndarray) -> StoppingPath:
        """The same, with ``path`` anchored at ``pose`` (see :meth:`TimedPath.anchored`)."""
        return dataclasses.replace(self, path=self.path.anchored(pose))


def initial_speeds(reference: TimedPath | StoppingPath, dt: float) -> np.ndarray:
    """The reference's (v, omega) over its first ``dt`` seconds (m/s, rad/s), shape (2,)."""
    start, end = reference.poses(np.array([0.0, dt]))
    return np.array([np.hypot(*(end[:2] - start[:2])), end[2] - start[2]]) / dt


def builtin_reference(kind: str, size: list[float], period: float,
                      stop: list[float] | None = None) -> TimedPath | StoppingPath:
    """The reference named by the ``reference`` parameter, with the ``reference_stop``
    ``[start, length]`` (s) if its length is not 0."""
    if kind == "figure_eight":
        path = figure_eight(size[0], size[1], period)
    elif kind == "circle":
        path = circle(size[0], period)
    else:
        raise ValueError(f"unknown reference '{kind}'")
    if stop is not None and stop[1] > 0.0:
        return StoppingPath(path, stop[0], stop[1])
    return path


# --------------------------------------------------------------------- geometric paths
def stamps_increase(times: np.ndarray) -> bool:
    """The stamps are finite and strictly increasing: they time the path."""
    times = np.asarray(times, dtype=float)
    return bool(times.ndim == 1 and times.size >= 2 and np.all(np.isfinite(times))
                and np.all(np.diff(times) > 0.0))


def reference_from_path(times: np.ndarray | None, xy: np.ndarray, speed: float,
                        acceleration: float, v_max: float = np.inf, omega_max: float = 1.0,
                        **options) -> TimedPath:
    """The reference of a ``nav_msgs/Path`` (or a waypoint file): its stamps if they time it.

    Strictly increasing ``times`` are used as they are (:meth:`TimedPath.from_waypoints`).
    Otherwise (``None``, all equal or zero as a planner sends them, or not increasing) the
    path is geometry only and is timed by :func:`time_parametrised_path` with ``speed``,
    ``acceleration``, ``v_max``, ``omega_max`` and ``options``.

    Raises:
        ValueError: fewer than 2 poses, non-finite positions, or a path of zero length.
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise ValueError(f"a path needs at least 2 poses (got {len(xy) if xy.ndim else 0})")
    if not np.all(np.isfinite(xy)):
        raise ValueError("a path must have finite positions")
    if times is not None and len(times) != len(xy):
        raise ValueError(f"{len(times)} stamps for {len(xy)} poses")
    if times is not None and stamps_increase(times):
        return TimedPath.from_waypoints(times, xy)
    return time_parametrised_path(xy, speed, acceleration, v_max, omega_max, **options)


def time_parametrised_path(xy: np.ndarray, speed: float, acceleration: float,
                           v_max: float = np.inf, omega_max: float = 1.0, *,
                           corner_tolerance: float = 0.05, spin_angle: float = np.pi / 3,
                           angular_acceleration: float = 2.0, initial_speed: float = 0.0,
                           spacing: float = 0.01, time_step: float = 0.02) -> TimedPath:
    """A unicycle-feasible timed path along a polyline that gives geometry only.

    Geometry: each straight segment keeps its own direction as heading (constant along it).
    At a vertex the heading has to change by the turn angle φ; a unicycle with v >= 0 and
    |ω| <= ``omega_max`` can do that two ways:

    * a corner (|φ| > ``spin_angle``, default 60°) is turned in place: the reference stops at
      the vertex (v = 0) and turns with ω a rest-to-rest trapezoid bounded by ``omega_max``
      and ``angular_acceleration``. It stays on the given polyline exactly and never asks for
      v and ω at once, nor for a step in ω, so the velocity lags cost next to no position
      error; the price is a stop at the corner.
    * a gentle bend (|φ| <= ``spin_angle``, as between the many short segments of a
      planner's path) is rounded by a tangent circular fillet that cuts the vertex by at most
      ``corner_tolerance`` (radius r = tol / (1/cos(φ/2) - 1)), shrunk to fit in half of
      each adjacent segment, and driven at v <= ``omega_max`` · r: the robot keeps moving.
      A fillet shorter than ``spacing`` (or ``corner_tolerance = 0``) turns in place instead.

    Timing: the speed is ``min(speed, v_max)`` (m/s) along the path, at most ``omega_max / κ``
    on a fillet of curvature κ, zero at the end and at a turn in place, and changes by at most
    ``acceleration`` (m/s²) (a forward and a backward pass over samples ``spacing`` apart,
    starting from ``initial_speed``). The result is sampled every ``time_step`` in time, with
    constant acceleration between the samples in arc length, so that its linear
    interpolation in time keeps those bounds.

    Args:
        xy: polyline vertices (m), shape (n, 2), n >= 2; repeated points are dropped.
        speed: cruise speed (m/s), > 0.
        acceleration: bound on |dv/dt| (m/s²), > 0.
        v_max: bound on v (m/s).
        omega_max: bound on |ω| (rad/s), > 0.
        corner_tolerance: largest distance a fillet may cut inside a vertex (m), >= 0.
        spin_angle: turns sharper than this (rad) are made in place.
        angular_acceleration: bound on |dω/dt| of a turn in place (rad/s²), > 0.
        initial_speed: speed at the first pose (m/s), e.g. the robot's when the path arrives.
        spacing: arc length between samples of the speed profile (m).
        time_step: time between samples of the result (s).

    Returns:
        A non-periodic :class:`TimedPath` (holds the last pose at the end); its heading is
        unwrapped (the running sum of the turns).

    Raises:
        ValueError: non-finite or too few positions, zero length, or bad bounds.
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise ValueError("a path needs at least 2 positions, shape (n, 2)")
    if not np.all(np.isfinite(xy)):
        raise ValueError("a path must have finite positions")
    for name, value in (("speed", speed), ("acceleration", acceleration),
                        ("v_max", v_max), ("omega_max", omega_max),
                        ("angular_acceleration", angular_acceleration),
                        ("spacing", spacing), ("time_step", time_step)):
        if not value > 0.0:
            raise ValueError(f"{name} must be > 0 (got {value})")
    if not (corner_tolerance >= 0.0 and np.isfinite(corner_tolerance)):
        raise ValueError(f"corner_tolerance must be >= 0 (got {corner_tolerance})")
    keep = np.r_[True, np.linalg.norm(np.diff(xy, axis=0), axis=1) > 1e-9]
    xy = xy[keep]
    if len(xy) < 2:
        raise ValueError("a path of zero length (all positions equal)")
    cruise = min(speed, v_max)

    delta = np.diff(xy, axis=0)
    lengths = np.linalg.norm(delta, axis=1)
    direction = np.arctan2(delta[:, 1], delta[:, 0])
    # Signed turn at each interior vertex, in (-pi, pi]; the heading is their running sum,
    # so it comes out unwrapped.
    turns = (np.diff(direction) + np.pi) % (2.0 * np.pi) - np.pi
    turns[np.isclose(turns, -np.pi)] = np.pi  # a U-turn: turn left, by convention
    heading = direction[0] + np.r_[0.0, np.cumsum(turns)]  # of each segment

    radius = np.zeros(turns.size)
    for j, phi in enumerate(turns):
        half = abs(phi) / 2.0
        if corner_tolerance == 0.0 or half < 1e-9 or abs(phi) > spin_angle:
            continue
        r = min(corner_tolerance / (1.0 / np.cos(half) - 1.0),
                0.5 * min(lengths[j], lengths[j + 1]) / np.tan(half))
        if r * abs(phi) >= spacing:
            radius[j] = r
    cut = radius * np.tan(np.abs(turns) / 2.0)  # vertex -> tangent points

    # Samples in arc length: position, heading, speed bound; turns in place by sample index.
    pts: list[np.ndarray] = [xy[:1]]
    hdg: list[np.ndarray] = [heading[:1]]
    vlim: list[np.ndarray] = [np.array([cruise])]
    spins: dict[int, float] = {}
    for i in range(lengths.size):
        start = cut[i - 1] if i > 0 else 0.0
        end = lengths[i] - (cut[i] if i < turns.size else 0.0)
        unit = delta[i] / lengths[i]
        n = max(2, int(np.ceil((end - start) / spacing))) if end - start > 1e-12 else 0
        s = np.linspace(start, end, n + 1)[1:]
        pts.append(xy[i] + s[:, None] * unit)
        hdg.append(np.full(n, heading[i]))
        vlim.append(np.full(n, cruise))
        if i == turns.size:
            break
        phi = turns[i]
        if radius[i] > 0.0:
            r = radius[i]
            arc_limit = min(cruise, omega_max * r)
            vlim[-1][-1:] = np.minimum(vlim[-1][-1:], arc_limit)  # ω steps up here
            normal = np.array([-unit[1], unit[0]]) * np.sign(phi)
            centre = xy[i + 1] - cut[i] * unit + r * normal
            m = max(2, int(np.ceil(r * abs(phi) / spacing)))
            a = heading[i] + np.linspace(0.0, phi, m + 1)[1:]
            pts.append(centre + r * np.sign(phi) * np.column_stack([np.sin(a), -np.cos(a)]))
            hdg.append(a)
            vlim.append(np.full(m, arc_limit))
        elif abs(phi) > 1e-12:
            index = sum(len(p) for p in pts) - 1
            vlim[-1][-1:] = 0.0
            spins[index] = spins.get(index, 0.0) + float(phi)
    xy_s = np.vstack(pts)
    heading_s = np.concatenate(hdg)
    limit = np.concatenate(vlim)
    limit[0] = min(limit[0], max(initial_speed, 0.0))
    limit[-1] = 0.0

    # Speed profile: v_{k+1}^2 <= v_k^2 + 2 a ds, forward then backward.
    ds = np.linalg.norm(np.diff(xy_s, axis=0), axis=1)
    s_s = np.r_[0.0, np.cumsum(ds)]
    v = limit.copy()
    for k in range(1, v.size):
        v[k] = min(v[k], np.sqrt(v[k - 1] ** 2 + 2.0 * acceleration * ds[k - 1]))
    for k in range(v.size - 2, -1, -1):
        v[k] = min(v[k], np.sqrt(v[k + 1] ** 2 + 2.0 * acceleration * ds[k]))
    if np.any(v[:-1] + v[1:] <= 0.0):
        raise ValueError("path timing failed: a stretch with zero speed")
    dt = 2.0 * ds / (v[:-1] + v[1:])
    clock_s = np.r_[0.0, np.cumsum(dt)]  # driving time at each sample, turns excluded
    accel = (v[1:] ** 2 - v[:-1] ** 2) / (2.0 * ds)

    # Heading leaving each sample: past a turn in place, the next segment's.
    leaving = heading_s.copy()
    for index, phi in spins.items():
        leaving[index] += phi

    def at(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = np.clip(np.searchsorted(s_s, s, side="left") - 1, 0, ds.size - 1)
        w = np.clip((s - s_s[k]) / ds[k], 0.0, 1.0)[:, None]
        h = leaving[k] + w[:, 0] * (heading_s[k + 1] - leaving[k])
        return xy_s[k] + w * (xy_s[k + 1] - xy_s[k]), h

    stops = [0, *sorted(spins), len(xy_s) - 1]
    times_out, xy_out, heading_out = [np.zeros(1)], [xy_s[:1]], [heading_s[:1]]
    offset = 0.0  # time spent turning in place so far
    for a, b in zip(stops[:-1], stops[1:], strict=True):
        if b > a:
            span = clock_s[b] - clock_s[a]
            t = clock_s[a] + np.linspace(0.0, span, max(2, int(np.ceil(span / time_step)))
                                         + 1)[1:]
            k = np.clip(np.searchsorted(clock_s, t, side="right") - 1, 0, ds.size - 1)
            tau = t - clock_s[k]
            s = np.minimum(s_s[k] + v[k] * tau + 0.5 * accel[k] * tau**2, s_s[k + 1])
            s[-1] = s_s[b]
            p, h = at(s)
            times_out.append(t + offset)
            xy_out.append(p)
            heading_out.append(h)
        if b in spins:
            t_spin, turned = _spin_profile(abs(spins[b]), omega_max, angular_acceleration,
                                           time_step)
            times_out.append(clock_s[b] + offset + t_spin)
            xy_out.append(np.repeat(xy_s[b:b + 1], t_spin.size, axis=0))
            heading_out.append(heading_s[b] + np.sign(spins[b]) * turned)
            offset += t_spin[-1]
    return TimedPath(np.concatenate(times_out), np.vstack(xy_out), np.concatenate(heading_out))


def _spin_profile(angle: float, omega_max: float, alpha: float,
                  step: float) -> tuple[np.ndarray, np.ndarray]:
    """Times after the start (the start excluded) and angles turned of a rest-to-rest turn
    by ``angle`` (rad) with |ω| <= ``omega_max`` and |dω/dt| <= ``alpha``: a trapezoid, or a
    triangle when the turn is short."""
    omega = min(omega_max, np.sqrt(angle * alpha))
    ramp = omega / alpha
    duration = angle / omega + ramp
    t = np.linspace(0.0, duration, max(2, int(np.ceil(duration / step))) + 1)[1:]
    turned = np.where(t < ramp, 0.5 * alpha * t**2,
                      np.where(t <= duration - ramp, 0.5 * alpha * ramp**2 + omega * (t - ramp),
                               angle - 0.5 * alpha * (duration - t) ** 2))
    return t, turned
