"""The per-tick record the controller node publishes in its diagnostics.

One ``diagnostic_msgs/DiagnosticStatus`` named :data:`STATUS_NAME` per tick carries these
fields as key/value strings, so a bag alone holds everything ``kideepc analyze`` reports.
This module has no ROS imports: the node converts a :class:`TickRecord` to key/values with
:meth:`TickRecord.to_values`, the analysis converts back with :meth:`TickRecord.from_values`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

STATUS_NAME = "kideepc_ros: controller"
"""``DiagnosticStatus.name`` of the controller's per-tick record."""


@dataclass
class TickRecord:
    """One controller tick.

    Attributes:
        stamp: ROS time of the tick (s).
        phase: collecting | tracking | resync | stopped.
        method: kideepc | deepc | nmpc.
        tracking_step: steps since tracking started (-1 before).
        odom_stamp: header stamp of the odometry used (s), NaN if none.
        odom_age_ms: age of that odometry at the tick (ms).
        x, y, theta, v, omega: the measured state used (m, m, rad unwrapped, m/s, rad/s).
        ref_x, ref_y, ref_theta: reference pose at this tick (NaN while not tracking).
        u_v, u_omega: command published.
        solved: a solve was attempted.
        success: it succeeded.
        fallback: command from the shifted previous plan or zero.
        status: solver status text.
        iterations: solver iterations.
        solve_ms: solver wall time (ms).
        work_ms: whole tick work (ms).
        jitter_ms: tick start minus its scheduled time (ms).
        slack_norm: ||sigma|| of the initial window.
        pe_rank, pe_required: rank of the data window's input Hankel and the full rank.
        failures, consecutive_failures, deadline_misses, stamp_mismatches, stale_odom:
            counters since start.
    """

    stamp: float = math.nan
    phase: str = "collecting"
    method: str = ""
    tracking_step: int = -1
    odom_stamp: float = math.nan
    odom_age_ms: float = math.nan
    x: float = math.nan
    y: float = math.nan
    theta: float = math.nan
    v: float = math.nan
    omega: float = math.nan
    ref_x: float = math.nan
    ref_y: float = math.nan
    ref_theta: float = math.nan
    u_v: float = 0.0
    u_omega: float = 0.0
    solved: bool = False
    success: bool = True
    fallback: bool = False
    status: str = ""
    iterations: int = 0
    solve_ms: float = 0.0
    work_ms: float = 0.0
    jitter_ms: float = 0.0
    slack_norm: float = 0.0
    pe_rank: int = 0
    pe_required: int = 0
    failures: int = 0
    consecutive_failures: int = 0
    deadline_misses: int = 0
    stamp_mismatches: int = 0
    stale_odom: int = 0

    def to_values(self) -> list[tuple[str, str]]:
        """Key/value strings for ``DiagnosticStatus.values`` (floats with full precision)."""
        out = []
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out.append((f.name, repr(float(value)) if isinstance(value, float) else
                        str(value)))
        return out

    @classmethod
    def from_values(cls, values: list[tuple[str, str]] | dict[str, str]) -> TickRecord:
        """Parse key/values (unknown keys ignored, missing ones left at their default)."""
        mapping = dict(values)
        kwargs = {}
        for f in dataclasses.fields(cls):
            if f.name not in mapping:
                continue
            text = mapping[f.name]
            if f.type == "bool":
                kwargs[f.name] = text == "True"
            elif f.type == "int":
                kwargs[f.name] = int(text)
            elif f.type == "float":
                kwargs[f.name] = float(text)
            else:
                kwargs[f.name] = text
        return cls(**kwargs)
