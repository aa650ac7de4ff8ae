"""The reference gate: whether a reference path may be followed, and at what pace.

:func:`reference_size_problem` refuses a path too long to read; :func:`checked_reference`
turns an acceptable one into a :class:`~kideepc_ros.core.reference.TimedPath` (slowed down
to the bounds if asked to) with the notes for the diagnostics.
"""

from __future__ import annotations

import numpy as np

from .config import ControllerSettings
from .dimensions import path_options
from .odometry import OdomSample
from .reference import TimedPath, reference_from_path
from .trace import Health


def reference_size_problem(poses: int, settings: ControllerSettings) -> str:
    """Why a reference of ``poses`` poses may not be read at all ('' if it may): more than
    ``max_reference_poses``."""
    if poses <= settings.max_reference_poses:
        return ""
    return (f"reference refused: {poses} poses > max_reference_poses "
            f"{settings.max_reference_poses}")


def checked_reference(times: np.ndarray, xy: np.ndarray, frame: str, odom_frame: str,
                      settings: ControllerSettings, odom: OdomSample | None,
                      ) -> tuple[TimedPath | None, list[tuple[Health, str]]]:
    """A reference from pose times (s, shape (n,)) and positions (m, shape (n, 2)) in frame
    ``frame`` ('' = unstated), checked against the odometry's frame ``odom_frame``, the
    bounds and the robot's last odometry ``odom``; None when refused. The notes say why, or
    what was changed (slowed down) or is odd (a start far from the robot)."""
    notes: list[tuple[Health, str]] = []
    if frame not in ("", odom_frame) and not settings.reference_any_frame:
        notes.append((Health.ERROR, f"reference refused: frame '{frame}' is not the "
                      f"odometry's '{odom_frame}' (no tf here; reference_any_frame: true "
                      "uses it as if it were)"))
        return None, notes
    try:
        reference = reference_from_path(times, xy, **path_options(settings))
    except ValueError as error:
        notes.append((Health.ERROR, f"reference refused: {error}"))
        return None, notes
    speeds = reference.speed_range()
    v_bound, w_bound = settings.x_dyn_max
    factor = max(speeds["v_max"] / v_bound, speeds["omega_max"] / w_bound)
    if factor > 1.0:
        if settings.infeasible_reference == "refuse":
            notes.append((Health.ERROR, f"reference refused: it needs v {speeds['v_max']:.2f} "
                          f"m/s, omega {speeds['omega_max']:.2f} rad/s (bounds {v_bound:g}, "
                          f"{w_bound:g})"))
            return None, notes
        reference = TimedPath(reference.times * factor, reference.xy, reference.heading)
        notes.append((Health.WARN, f"reference {factor:.2f}x too fast for the bounds: "
                      f"followed {factor:.2f}x slower"))
    if odom is not None and np.isfinite(odom.state[:2]).all():
        distance = float(np.hypot(*(reference.xy[0] - odom.state[:2])))
        if distance > settings.reference_start_distance:
            notes.append((Health.WARN, f"reference starts {distance:.2f} m from the robot"))
    return reference, notes
