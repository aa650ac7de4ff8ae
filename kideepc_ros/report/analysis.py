"""A run's figures from a bag alone: TickRecords (``/diagnostics``) -> samples -> metrics.

Every number comes from :mod:`kideepc_ros.core.metrics`, with the keys of ``metrics.json``
(method, steps, mean/rms/max error, solver_failures, mean_abs_du, solve_ms) plus timing and
health figures from the diagnostics. The samples are the *tracking* ticks (phase
``tracking``): robot (x, y) against (ref_x, ref_y), the commands (u_v, u_omega), a failure
where a solve was attempted and did not succeed, its solve time. :func:`tracking_samples` is
the one place that selects them, for a bag and for live records alike.

Without ``/diagnostics`` the tracking error is still computed from ``odom`` against the first
pose of ``/controller/reference_path`` and the inputs from ``cmd_vel``; what needs the
diagnostics is reported as unavailable with a note.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..bag import bag_topics, read_messages
from ..core.metrics import euclidean_errors, summarize, timing_ms
from ..core.trace import STATUS_NAME, TickRecord

DIAGNOSTICS, ODOM, CMD_VEL = "/diagnostics", "/odom", "/cmd_vel"
REFERENCE_PATH = "/controller/reference_path"

COUNTERS = ("deadline_misses", "stamp_mismatches", "stale_odom")
"""Counters since start carried by every TickRecord; a run's value is the last one."""


@dataclass
class RunSamples:
    """The tracking samples of one run (n steps) and what else the record says about it.

    Attributes:
        method: controller method ("unknown" without diagnostics).
        time: seconds since the first tracking step (n,).
        positions, reference, inputs: (n, 2) each.
        failures: solver failure flags (n,).
        solve_times: solver wall time (n,) (s; NaN where no solve was attempted).
        work_times, jitter_times: tick work and start jitter (n,) (s).
        extras: figures beyond metrics.json (counters, tick counts).
        notes: what could not be computed, and why.
        input_time: time axis of ``inputs`` when it is not ``time`` (s).
    """

    method: str
    time: np.ndarray
    positions: np.ndarray
    reference: np.ndarray
    inputs: np.ndarray
    failures: np.ndarray
    solve_times: np.ndarray
    work_times: np.ndarray
    jitter_times: np.ndarray
    extras: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    input_time: np.ndarray | None = None

    @property
    def errors(self) -> np.ndarray:
        """Euclidean error per step (m)."""
        return euclidean_errors(self.positions, self.reference)


def column(records: Sequence[TickRecord], *names: str) -> np.ndarray:
    """The fields ``names`` of ``records`` as a float array (len(records), len(names))."""
    return np.array([[getattr(r, n) for n in names] for r in records], dtype=float).reshape(
        len(records), len(names))


def tracking_samples(records: Sequence[TickRecord], steps: int | None = None) -> RunSamples:
    """Samples of the tracking ticks of ``records`` (in order), and the run's counters.

    Args:
        records: a run's tick records in order.
        steps: keep only the first ``steps`` tracking steps (``tracking_step < steps``).
    """
    ticks = [r for r in records if r.phase == "tracking"
             and (steps is None or r.tracking_step < steps)]
    finite = [r for r in ticks if all(math.isfinite(v) for v in (r.x, r.y, r.ref_x, r.ref_y))]
    notes = []
    if len(finite) < len(ticks):
        notes.append(f"{len(ticks) - len(finite)} tracking ticks without a finite position or "
                     "reference left out")
    stamps = column(finite, "stamp")[:, 0]
    solved = np.array([r.solved for r in finite], dtype=bool)
    phases = [r.phase for r in records]
    extras: dict[str, Any] = {name: max((getattr(r, name) for r in records), default=0)
                              for name in COUNTERS}
    extras.update(ticks=len(records), resync_ticks=phases.count("resync"),
                  stopped_ticks=phases.count("stopped"),
                  fallbacks=sum(r.fallback for r in finite))
    return RunSamples(
        method=next((r.method for r in records if r.method), "unknown"),
        time=stamps - stamps[0] if stamps.size else stamps,
        positions=column(finite, "x", "y"), reference=column(finite, "ref_x", "ref_y"),
        inputs=column(finite, "u_v", "u_omega"),
        failures=np.array([r.solved and not r.success for r in finite], dtype=bool),
        solve_times=np.where(solved, column(finite, "solve_ms")[:, 0] / 1e3, np.nan),
        work_times=column(finite, "work_ms")[:, 0] / 1e3,
        jitter_times=column(finite, "jitter_ms")[:, 0] / 1e3, extras=extras, notes=notes)


def metrics(samples: RunSamples) -> dict[str, Any]:
    """The ``metrics.json`` record of ``samples`` plus timing, counters and notes."""
    record = summarize(samples.method, samples.positions, samples.reference, samples.inputs,
                       samples.failures, samples.solve_times)
    record["work_ms"] = timing_ms(samples.work_times)
    record["jitter_ms"] = timing_ms(samples.jitter_times)
    record.update(samples.extras)
    record["notes"] = list(samples.notes)
    return record


# --- from a bag ----------------------------------------------------------------------------

def records_from_statuses(arrays: Iterable[Any]) -> list[TickRecord]:
    """TickRecords in decoded ``DiagnosticArray`` messages (other statuses ignored)."""
    return [TickRecord.from_values([(kv.key, kv.value) for kv in status.values])
            for array in arrays for status in array.status if status.name == STATUS_NAME]


def _stamp(header: Any) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def _from_topics(path: Path, topics: dict[str, tuple[str, int]], steps: int | None
                 ) -> RunSamples:
    """Tracking error from odom vs the reference path, inputs from cmd_vel (no diagnostics)."""
    odom_t, odom_xy, ref_t, ref_xy, cmd_t, cmd = [], [], [], [], [], []
    for m in read_messages(path, [t for t in (ODOM, REFERENCE_PATH, CMD_VEL) if t in topics]):
        if m.topic == ODOM:
            odom_t.append(_stamp(m.msg.header))
            odom_xy.append((m.msg.pose.pose.position.x, m.msg.pose.pose.position.y))
        elif m.topic == REFERENCE_PATH and m.msg.poses:
            ref_t.append(_stamp(m.msg.header))
            pose = m.msg.poses[0].pose.position
            ref_xy.append((pose.x, pose.y))
        elif m.topic == CMD_VEL:
            cmd_t.append(m.log_time * 1e-9)
            cmd.append((m.msg.linear.x, m.msg.angular.z))
    notes = [f"no {DIAGNOSTICS}: solver_failures, solve_ms, work_ms, jitter_ms and the "
             "counters are unavailable"]
    usable = [i for i, t in enumerate(ref_t) if odom_t and t >= odom_t[0]][:steps]
    if not usable:
        notes.append(f"no {REFERENCE_PATH} poses with odometry before them: no tracking error")
    index = np.searchsorted(np.asarray(odom_t), np.asarray(ref_t)[usable], side="right") - 1
    stamps = np.asarray(ref_t)[usable]
    inputs = np.asarray(cmd, dtype=float).reshape(-1, 2)
    if not cmd:
        notes.append(f"no {CMD_VEL}: no inputs")
    nan = np.full(len(usable), np.nan)
    return RunSamples(
        method="unknown", time=stamps - stamps[0] if stamps.size else stamps,
        positions=np.asarray(odom_xy, dtype=float).reshape(-1, 2)[index],
        reference=np.asarray(ref_xy, dtype=float).reshape(-1, 2)[usable],
        inputs=inputs, failures=np.zeros(len(usable), dtype=bool), solve_times=nan,
        work_times=nan, jitter_times=nan, notes=notes,
        input_time=np.asarray(cmd_t) - (cmd_t[0] if cmd_t else 0.0))


def load_bag(path: str | Path, steps: int | None = None) -> tuple[RunSamples, dict[str, Any]]:
    """Samples and metrics of one bag (of its first ``steps`` tracking steps if given).

    Raises:
        BagError: the bag is truncated or damaged.
    """
    path = Path(path)
    topics = bag_topics(path)
    counts = {name: count for name, (_, count) in topics.items()}
    if topics.get(DIAGNOSTICS, ("", 0))[1]:
        records = records_from_statuses(m.msg for m in read_messages(path, [DIAGNOSTICS]))
        samples = tracking_samples(records, steps)
        if not records:
            samples.notes.append(f"{DIAGNOSTICS} has no '{STATUS_NAME}' status")
    else:
        samples = _from_topics(path, topics, steps)
    if not samples.time.size:
        samples.notes.append("no tracking steps: error metrics unavailable")
    missing = [t for t in (ODOM, CMD_VEL, REFERENCE_PATH, DIAGNOSTICS) if not counts.get(t)]
    if missing:
        samples.notes.append(f"topics missing or empty: {', '.join(missing)}")
    result = metrics(samples)
    if DIAGNOSTICS not in topics or not counts[DIAGNOSTICS]:
        result["solver_failures"] = None
        for key in (*COUNTERS, "ticks", "resync_ticks", "stopped_ticks", "fallbacks"):
            result.pop(key, None)
    result["messages"] = counts
    result["bag"] = str(path)
    return samples, result
