"""The odometry gate: a sample's checks, and the state at a time between samples.

:func:`odometry_problem` decides whether a tick may use the newest sample,
:func:`jump_reason` whether a sample can follow the last accepted one; :func:`interpolated`,
:func:`fitted` and :func:`carried_forward` give the state at a tick's time from the samples
around it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import ControllerSettings
from .model import wrap_angle
from .trace import TickRecord

REBASE_SAMPLES = 3
"""Consecutive odometry samples, consistent with each other but not with the last accepted
one, that make a re-based frame (a single outlier is a glitch)."""
HISTORY = 16
"""Odometry samples kept for interpolating the state at a past tick."""
FIT_REACH = 0.05
"""Odometry within this of a tick's time (s) enters the fit of its velocities (:func:`fitted`):
about two samples each side at 50 Hz, close enough for a bent line to fit the lag's curve."""


@dataclass(frozen=True)
class OdomSample:
    """One odometry message as numbers.

    Attributes:
        stamp: header stamp (s of ROS time).
        state: ``[p_x, p_y, yaw, v, omega]`` (m, m, rad, m/s, rad/s), shape (5,).
        received: when it arrived, on the same clock as the ticks (s); NaN if unknown.
        problem: why the message itself is invalid (e.g. a zero quaternion), '' if it is not.
    """

    stamp: float
    state: np.ndarray
    received: float = math.nan
    problem: str = ""


def jump_reason(before: OdomSample, after: OdomSample, settings: ControllerSettings) -> str:
    """Why ``after`` cannot follow ``before`` ('' if it can): it moved further than the
    velocity bounds allow in the time between their stamps, plus the tolerance."""
    dt = abs(after.stamp - before.stamp)
    v_max = max(abs(settings.x_dyn_min[0]), abs(settings.x_dyn_max[0]))
    w_max = max(abs(settings.x_dyn_min[1]), abs(settings.x_dyn_max[1]))
    moved = float(np.hypot(*(after.state[:2] - before.state[:2])))
    turned = abs(wrap_angle(float(after.state[2] - before.state[2])))
    tolerance_xy, tolerance_theta = settings.odom_jump_tolerance
    if moved > v_max * dt + tolerance_xy:
        return f"moved {moved:.2f} m in {dt:.3f} s"
    if turned > w_max * dt + tolerance_theta:
        return f"turned {turned:.2f} rad in {dt:.3f} s"
    return ""


def odometry_problem(odom: OdomSample | None, now: float, record: TickRecord,
                     settings: ControllerSettings, lockstep: bool,
                     used_stamp: float | None) -> tuple[str, bool]:
    """Why the odometry cannot be used ('' if it can) and, if it can, whether it is not
    the odometry this tick expects (a stamp mismatch): the odometry gate of a tick.

    Writes the sample's stamp and age into ``record``. ``lockstep``: the sim clock's rule (the
    stamp must be the tick's); otherwise the stamp must be newer than ``used_stamp``, the
    previous tick's.
    """
    if odom is None:
        return "no odometry yet", False
    age = now - odom.stamp
    record.odom_stamp = odom.stamp
    record.odom_age_ms = 1e3 * age
    if odom.problem:
        return f"odometry is invalid: {odom.problem}", False
    if not np.isfinite(odom.state).all():
        return "odometry is not finite", False
    if -age > settings.odom_future_tolerance:
        return (f"odometry is stamped {-age:.3f} s ahead of the tick "
                f"(odom_future_tolerance {settings.odom_future_tolerance} s)"), False
    received_age = now - odom.received if math.isfinite(odom.received) else age
    if max(age, received_age) > settings.odom_timeout:
        return (f"odometry is {max(age, received_age):.3f} s old (odom_timeout "
                f"{settings.odom_timeout} s)"), False
    half = 0.5 * settings.sample_time
    if lockstep:
        return "", abs(age) > half
    return "", used_stamp is not None and odom.stamp <= used_stamp


def state_at(history: Sequence[OdomSample], when: float, odom: OdomSample,
             widest: float) -> np.ndarray:
    """The state at ``when`` (a tick's scheduled time): interpolated when odometry on
    both sides of it has arrived (a late tick), else the newest sample before it carried
    forward (the unicycle with v and omega held)."""
    if odom.stamp > when:
        state = interpolated(history, when, widest)
        if state is not None:
            return state
    return carried_forward(odom.state, when - odom.stamp)


def interpolated(history: Sequence[OdomSample], when: float,
                 widest: float) -> np.ndarray | None:
    """The state at time ``when`` (s) interpolated between the samples of ``history`` (oldest
    first) just before and just after it, or None when none brackets it within ``widest``
    seconds. Positions and velocities linearly, the heading along the shorter way."""
    after = next((i for i, sample in enumerate(history) if sample.stamp >= when), None)
    if after is None:
        return None
    late = history[after]
    if late.stamp == when or after == 0:
        return late.state.copy() if late.stamp == when else None
    early = history[after - 1]
    span = late.stamp - early.stamp
    if not 0.0 < span <= widest:
        return None
    share = (when - early.stamp) / span
    state = early.state + share * (late.state - early.state)
    state[2] = early.state[2] + share * wrap_angle(float(late.state[2] - early.state[2]))
    return state


def fitted(history: Sequence[OdomSample], when: float, widest: float, since: float,
           switch: float, reach: float = FIT_REACH) -> np.ndarray | None:
    """The state at ``when`` from the odometry around it, knowing that the command changed at
    ``since`` (before ``when``) and at ``switch`` (at or after it).

    The velocities are smooth between command changes and bend where one acts, so they are a
    least-squares fit of ``a + b (t - when) + c max(0, t - switch)`` to the samples within
    ``reach`` of ``when`` and after ``since`` (a line bent at ``switch``): exact to second
    order without noise, and an average of several samples with it. Interpolating across the
    bend instead misses the bend's share (about |du| / tau * dt / 2, 1-2 mm/s at 50 Hz
    odometry), which is inconsistent data for the Hankel matrices. The pose is interpolated
    (it does not bend), as are the velocities when fewer than three samples are in reach.
    None when no two samples at most ``widest`` apart bracket ``when``.
    """
    pose = interpolated(history, when, widest)
    if pose is None:
        return None
    near = [sample for sample in history
            if since < sample.stamp and abs(sample.stamp - when) <= reach]
    if len(near) < 3 or near[0].stamp > when:
        return pose
    t = np.array([sample.stamp - when for sample in near])
    columns = [np.ones_like(t), t]
    if t[-1] > switch - when:
        columns.append(np.maximum(0.0, t - (switch - when)))
    design = np.column_stack(columns)
    velocities = np.array([sample.state[3:] for sample in near])
    intercept = _intercept(design, velocities)
    if intercept is not None:
        pose[3:] = intercept
    return pose


COLLINEAR = 1e-10
"""A fit's columns count as dependent when ``det(G) / prod(diag(G))`` of their Gram matrix
``G`` is below this (1 for orthogonal columns, 0 for dependent ones)."""


def _intercept(design: np.ndarray, values: np.ndarray) -> np.ndarray | None:
    """The first coefficient (2,) of the least-squares fit ``design c = values`` (n x 2 or
    n x 3 columns, n x 2 values) by the normal equations solved in closed form, or None when
    the columns are (nearly) dependent (:data:`COLLINEAR`). For these few small columns it
    is several times cheaper than ``np.linalg.lstsq`` and exact to rounding."""
    gram = (design.T @ design).tolist()
    rhs = design.T @ values
    if len(gram) == 2:
        (a, b), (_, d) = gram
        det = a * d - b * b
        if not det > COLLINEAR * a * d:
            return None
        return (d * rhs[0] - b * rhs[1]) / det
    (a, b, c), (_, e, f), (_, _, i) = gram
    cofactors = (e * i - f * f, c * f - b * i, b * f - c * e)  # the first row of adj(G)
    det = a * cofactors[0] + b * cofactors[1] + c * cofactors[2]
    if not det > COLLINEAR * a * e * i:
        return None
    return (cofactors[0] * rhs[0] + cofactors[1] * rhs[1] + cofactors[2] * rhs[2]) / det


def carried_forward(state: np.ndarray, seconds: float) -> np.ndarray:
    """The state ``seconds`` later under the unicycle model with v and omega held.

    Args:
        state: ``[p_x, p_y, theta, v, omega]`` (5,).
        seconds: how far ahead (s), >= 0; 0 returns a copy.
    """
    out = np.array(state, dtype=float)
    if seconds <= 0.0:
        return out
    v, omega = out[3], out[4]
    heading = out[2] + 0.5 * omega * seconds  # midpoint heading: exact for straight lines
    out[0] += seconds * v * math.cos(heading)
    out[1] += seconds * v * math.sin(heading)
    out[2] += seconds * omega
    return out
