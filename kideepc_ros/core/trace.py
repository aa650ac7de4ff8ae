"""The one record of a run: a :class:`TickRecord` per controller tick, gathered in a :class:`Trace`.

The controller node publishes each tick's record in its diagnostics (one
``diagnostic_msgs/DiagnosticStatus`` named :data:`STATUS_NAME` carrying the fields as key/value
strings), so a bag alone holds everything ``kideepc analyze`` reports; the offline loop builds
the same records through the same supervisor. Every tool reports from a :class:`Trace` through
:func:`kideepc_ros.core.metrics.summarize`. This module has no ROS imports: the node converts a
record to key/values with :meth:`TickRecord.to_values`, readers convert back with
:meth:`TickRecord.from_values` (or :func:`records_from_statuses` for whole messages).
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

STATUS_NAME = "kideepc_ros: controller"
"""``DiagnosticStatus.name`` of the per-tick record of the controller ``/controller``."""

STATUS_PREFIX = STATUS_NAME.split(":")[0] + ": "
"""``kideepc_ros: ``: what every controller's diagnostic status name starts with."""


def status_name(fully_qualified_name: str) -> str:
    """The diagnostic status name of the controller node ``fully_qualified_name``.

    ``/diagnostics`` is global, so the name tells robots apart: ``/controller`` gives
    :data:`STATUS_NAME` (``kideepc_ros: controller``) as before,
    ``/robot1/controller`` gives ``kideepc_ros: robot1/controller``.
    """
    return STATUS_PREFIX + fully_qualified_name.strip("/")


def status_node(name: str) -> str | None:
    """The controller's fully qualified node name of a status name (None: not a controller's)."""
    if not name.startswith(STATUS_PREFIX):
        return None
    return "/" + name[len(STATUS_PREFIX):]


class Phase(str, enum.Enum):
    """What a tick did (the ``phase`` of its record)."""

    COLLECTING = "collecting"
    """The multi-sine fills the data window."""
    TRACKING = "tracking"
    """One solve, its first input applied."""
    RESYNC = "resync"
    """Zero command while T_ini + 1 fresh samples rebuild the initial window after a gap."""
    STOPPED = "stopped"
    """No usable odometry: zero command, nothing recorded into the data window."""

    def __str__(self) -> str:
        return self.value


class Health(enum.IntEnum):
    """Level of a tick's diagnostic; the values are ``diagnostic_msgs/DiagnosticStatus``'s."""

    OK = 0
    WARN = 1
    ERROR = 2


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
        qp_ms: of which inside the QP solver (ms; IPOPT: the whole solve).
        work_ms: whole tick work (ms, wall clock: includes time the thread was not running).
        work_cpu_ms: CPU time the tick's thread spent in that work (ms).
        housekeeping_ms: the controller's work after the previous tick closed, outside its
            tick work (ms; a basis refresh, the periodic PE rank; 0 on most ticks).
        jitter_ms: tick start minus its scheduled time (ms).
        slack_norm: ||sigma|| of the initial window.
        slack_weight: the slack's weight lambda_sigma that solve used (0: NMPC), so that a
            bag shows when the data sized it and when a gap held it at its floor.
        model_order: the data model's rank r that solve used (reduced forms; 0 otherwise).
        disturbance_v, disturbance_omega: the estimated persistent input disturbance
            (offset-free KiDeePC; 0 without it).
        pe_rank, pe_required: rank of the data window's input Hankel and the full rank.
        failures, consecutive_failures, deadline_misses, stamp_mismatches, stale_odom,
            off_grid, skipped_ticks: counters since start (off_grid: ticks whose sample was
            kept out of the data window; skipped_ticks: periods with no tick at all, wall
            clock).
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
    qp_ms: float = 0.0
    work_ms: float = 0.0
    work_cpu_ms: float = 0.0
    housekeeping_ms: float = 0.0
    jitter_ms: float = 0.0
    slack_norm: float = 0.0
    slack_weight: float = 0.0
    model_order: int = 0
    disturbance_v: float = 0.0
    disturbance_omega: float = 0.0
    pe_rank: int = 0
    pe_required: int = 0
    failures: int = 0
    consecutive_failures: int = 0
    deadline_misses: int = 0
    stamp_mismatches: int = 0
    stale_odom: int = 0
    off_grid: int = 0
    skipped_ticks: int = 0

    def to_values(self) -> list[tuple[str, str]]:
        """Key/value strings for ``DiagnosticStatus.values`` (floats with full precision)."""
        return [(name, repr(float(value)) if isinstance(value, float) else str(value))
                for name in _FIELD_NAMES for value in (getattr(self, name),)]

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


_FIELD_NAMES = tuple(f.name for f in dataclasses.fields(TickRecord))
"""The record's fields in order (:meth:`TickRecord.to_values` runs every tick)."""

COUNTERS = ("deadline_misses", "stamp_mismatches", "stale_odom", "off_grid", "skipped_ticks")
"""Counters since start carried by every record; a run's value is the largest seen."""


def records_from_statuses(arrays: Iterable[Any], node: str | None = "/controller"
                          ) -> list[TickRecord]:
    """The records of controller ``node`` (fully qualified; None: every controller's) in
    decoded ``DiagnosticArray`` messages (rclpy or rosbags objects alike; other statuses are
    ignored). A bag of several namespaced robots holds one controller per namespace."""
    return [TickRecord.from_values([(kv.key, kv.value) for kv in status.values])
            for array in arrays for status in array.status
            if (found := status_node(status.name)) is not None
            and (node is None or found == node)]


@dataclass
class Trace:
    """A run: its tick records in order, and what only an offline run knows.

    The offline loop (:func:`~kideepc_ros.core.experiment.run_closed_loop`), the demo's live
    follower and the bag reader all produce this; :func:`~kideepc_ros.core.metrics.summarize`
    turns it into the ``metrics.json`` record.

    Attributes:
        records: one :class:`TickRecord` per tick, in order.
        truth: true plant state ``[p_x, p_y, theta, v, omega]`` at each tick, shape
            (len(records), 5); offline runs only (the error is then measured on the true
            position, not on the noisy odometry), else None.
        method: controller method ("" = take it from the records).
        build_time: problem + solver build time (s), NaN when unknown.
        excitation: PE check of the collected inputs (order, rank, required), if known.
        notes: what a reader could not determine, and why.
        window_excitation: PE check of the data window at the end of the run (and the rest
            repeats kept out of it), offline runs only.
    """

    records: list[TickRecord]
    truth: np.ndarray | None = None
    method: str = ""
    build_time: float = math.nan
    excitation: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    window_excitation: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.method:
            self.method = next((r.method for r in self.records if r.method), "unknown")

    def __len__(self) -> int:
        return len(self.records)

    def column(self, *names: str) -> np.ndarray:
        """Fields ``names`` of every record as floats, shape (len, len(names))."""
        return np.array([[getattr(r, n) for n in names] for r in self.records],
                        dtype=float).reshape(len(self.records), len(names))

    def select(self, keep: Sequence[bool] | np.ndarray) -> Trace:
        """The records where ``keep`` is true (truth rows alike)."""
        keep = np.asarray(keep, dtype=bool)
        truth = self.truth[keep] if self.truth is not None else None
        return Trace([r for r, k in zip(self.records, keep, strict=True) if k], truth,
                     self.method, self.build_time, self.excitation, list(self.notes),
                     self.window_excitation)

    def tracking(self, steps: int | None = None) -> Trace:
        """The tracking ticks (phase ``tracking``), of the first ``steps`` tracking steps if
        given: the samples every error figure is computed over."""
        return self.select([r.phase == Phase.TRACKING and (steps is None
                                                           or r.tracking_step < steps)
                            for r in self.records])

    def phase_count(self, phase: Phase) -> int:
        """Ticks in ``phase``."""
        return sum(r.phase == phase for r in self.records)

    def counter(self, name: str) -> int:
        """A counter since start (e.g. ``deadline_misses``): its largest value, 0 if none."""
        return max((int(getattr(r, name)) for r in self.records), default=0)

    # ----------------------------------------------------------------- arrays, SI units
    @property
    def time(self) -> np.ndarray:
        """Seconds since the first record (n,)."""
        stamps = self.column("stamp")[:, 0]
        return stamps - stamps[0] if stamps.size else stamps

    @property
    def state(self) -> np.ndarray:
        """The state the error is measured on: the truth offline, else the measured state
        of each record (n, 5)."""
        if self.truth is not None:
            return self.truth
        return self.column("x", "y", "theta", "v", "omega")

    @property
    def positions(self) -> np.ndarray:
        """Robot positions (n, 2) (m)."""
        return self.state[:, :2]

    @property
    def reference(self) -> np.ndarray:
        """Reference poses (n, 3) (m, m, rad)."""
        return self.column("ref_x", "ref_y", "ref_theta")

    @property
    def inputs(self) -> np.ndarray:
        """Commands published (n, 2)."""
        return self.column("u_v", "u_omega")

    @property
    def failures(self) -> np.ndarray:
        """Solver failure flags (n,): a solve was attempted and did not succeed."""
        return np.array([r.solved and not r.success for r in self.records], dtype=bool)

    @property
    def solve_time(self) -> np.ndarray:
        """Solver wall time (n,) (s); NaN where no solve was attempted."""
        solved = np.array([r.solved for r in self.records], dtype=bool)
        return np.where(solved, self.column("solve_ms")[:, 0] * 1e-3, np.nan)

    @property
    def work_time(self) -> np.ndarray:
        """Whole tick work (n,) (s)."""
        return self.column("work_ms")[:, 0] * 1e-3

    @property
    def work_cpu_time(self) -> np.ndarray:
        """CPU time of the tick's thread in its work (n,) (s)."""
        return self.column("work_cpu_ms")[:, 0] * 1e-3

    @property
    def jitter_time(self) -> np.ndarray:
        """Tick start minus its scheduled time (n,) (s)."""
        return self.column("jitter_ms")[:, 0] * 1e-3

    @property
    def errors(self) -> np.ndarray:
        """Euclidean distance robot - reference per record (n,) (m)."""
        return np.linalg.norm(self.positions - self.reference[:, :2], axis=1)
