"""Metrics of a closed-loop run: the paper's Euclidean error, solver failures, smoothness of
the inputs and timing statistics. Offline runs, live runs and bags are all summarised by
:func:`summarize` from a :class:`~kideepc_ros.core.trace.Trace`."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .trace import COUNTERS, Phase, Trace


def euclidean_errors(positions: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-step distance (m) between robot positions (n, 2) and reference positions (n, 2)."""
    return np.linalg.norm(np.asarray(positions)[:, :2] - np.asarray(reference)[:, :2], axis=1)


def timing_ms(seconds: np.ndarray) -> dict[str, float]:
    """Median, 99th percentile and maximum of durations given in seconds, in ms."""
    values = np.asarray(seconds, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {"median": float("nan"), "p99": float("nan"), "max": float("nan")}
    ms = 1000.0 * values
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "max": float(ms.max())}


def expected_ticks(stamps: Sequence[float], sample_time: float) -> int:
    """Ticks a clock of period ``sample_time`` (s) runs from the first of ``stamps`` (s) to
    the last, both included (0 without stamps): what the received ticks are counted against."""
    return round((stamps[-1] - stamps[0]) / sample_time) + 1 if stamps else 0


def mean_abs_du(inputs: np.ndarray) -> float:
    """Mean over steps and channels of ``|u_k - u_{k-1}|`` for inputs (n, 2): chattering."""
    inputs = np.asarray(inputs, dtype=float)
    if len(inputs) < 2:
        return float("nan")
    return float(np.mean(np.abs(np.diff(inputs, axis=0))))


def error_metrics(method: str, positions: np.ndarray, reference: np.ndarray, inputs: np.ndarray,
              failures: np.ndarray, solve_times: np.ndarray) -> dict[str, Any]:
    """The ``metrics.json`` record of a tracking run.

    Args:
        method: controller method.
        positions: robot positions over the tracking steps (n, 2) (m).
        reference: reference positions at the same steps (n, 2) (m).
        inputs: commands applied (n, 2).
        failures: per-step solver failure flags (n,).
        solve_times: per-step solver wall times (n,) (s).
    """
    errors = euclidean_errors(positions, reference)
    return {
        "method": method,
        "steps": int(len(errors)),
        "mean_error_m": float(np.mean(errors)) if errors.size else float("nan"),
        "rms_error_m": float(np.sqrt(np.mean(errors**2))) if errors.size else float("nan"),
        "max_error_m": float(np.max(errors)) if errors.size else float("nan"),
        "solver_failures": int(np.sum(failures)),
        "mean_abs_du": mean_abs_du(inputs),
        "solve_ms": timing_ms(solve_times),
    }


def summarize(trace: Trace, steps: int | None = None) -> dict[str, Any]:
    """The ``metrics.json`` record of a run, over its tracking ticks.

    Keys: those of :func:`error_metrics`, plus ``work_ms``, ``work_cpu_ms``, ``jitter_ms``
    (tracking ticks, ms), ``housekeeping_ms`` and ``housekeeping_ticks`` (the work the
    controller did after a tick closed, a basis refresh or the periodic PE rank: its timing
    over the ticks that had any, and their number), the counters since start (deadline
    misses, stamp mismatches, stopped ticks), the tick counts per phase, fallbacks, and
    the trace's notes and excitation check.

    Args:
        trace: the run.
        steps: only the first ``steps`` tracking steps (e.g. the paper's 5000).
    """
    tracked = trace.tracking(steps)
    finite = np.all(np.isfinite(np.hstack([tracked.positions, tracked.reference[:, :2]])),
                    axis=1) if len(tracked) else np.zeros(0, dtype=bool)
    notes = list(trace.notes)
    if not finite.all():
        notes.append(f"{int(np.sum(~finite))} tracking ticks without a finite position or "
                     "reference left out")
        tracked = tracked.select(finite)
    if not len(tracked):
        notes.append("no tracking steps: error metrics unavailable")
    record = error_metrics(trace.method, tracked.positions, tracked.reference[:, :2],
                           tracked.inputs, tracked.failures, tracked.solve_time)
    record["work_ms"] = timing_ms(tracked.work_time)
    record["work_cpu_ms"] = timing_ms(tracked.work_cpu_time)
    record["jitter_ms"] = timing_ms(tracked.jitter_time)
    housekeeping = tracked.column("housekeeping_ms")[:, 0] if len(tracked) else np.zeros(0)
    record["housekeeping_ms"] = timing_ms(1e-3 * housekeeping[housekeeping > 0.0])
    record["housekeeping_ticks"] = int(np.sum(housekeeping > 0.0))
    record.update({name: trace.counter(name) for name in COUNTERS})
    record.update(ticks=len(trace), resync_ticks=trace.phase_count(Phase.RESYNC),
                  stopped_ticks=trace.phase_count(Phase.STOPPED),
                  fallbacks=int(sum(r.fallback for r in tracked.records)))
    if trace.excitation:
        record["excitation"] = dict(trace.excitation)
    if trace.window_excitation:
        record["window_excitation"] = dict(trace.window_excitation)
    if np.isfinite(trace.build_time):
        record["build_s"] = trace.build_time
    record["notes"] = notes
    return record


VERDICT_ERROR_RATIO = 3.0
"""A run whose mean error exceeds this many times its baseline's is flagged."""
VERDICT_GAP_FRACTION = 0.05
"""A run with more than this fraction of its ticks stopped, resyncing or off the grid is
flagged."""


def verdict(summary: dict[str, Any], baseline_error: float | None = None) -> tuple[str, list[str]]:
    """``("OK" | "WARN", reasons)`` for a run's :func:`summarize` record.

    WARN when the mean error is more than :data:`VERDICT_ERROR_RATIO` times
    ``baseline_error`` (e.g. the lock-stepped run of the same configuration), when solves
    failed, when more than :data:`VERDICT_GAP_FRACTION` of the ticks were stopped, resyncing
    or kept out of the data window, or when there was no tracking at all.
    """
    reasons: list[str] = []
    error = summary.get("mean_error_m")
    if not summary.get("steps") or error is None or not np.isfinite(error):
        reasons.append("no tracking steps")
    elif baseline_error is not None and np.isfinite(baseline_error) and baseline_error > 0 \
            and error > VERDICT_ERROR_RATIO * baseline_error:
        reasons.append(f"mean error {error:.4f} m is {error / baseline_error:.1f}x the "
                       f"lock-stepped figure for this configuration ({baseline_error:.4f} m)")
    if summary.get("solver_failures"):
        reasons.append(f"{summary['solver_failures']} solver failures")
    ticks = summary.get("ticks") or 0
    # stale_odom: stopped ticks once odometry had come (waiting for the first is no gap).
    gaps = sum(summary.get(key) or 0 for key in ("stale_odom", "resync_ticks", "off_grid"))
    if ticks and gaps > VERDICT_GAP_FRACTION * ticks:
        reasons.append(f"{gaps} of {ticks} ticks ({100 * gaps / ticks:.1f} %) stopped, "
                       "resyncing or off the tick grid")
    return ("WARN" if reasons else "OK"), reasons


def trailing_mean(values: np.ndarray, width: int) -> np.ndarray:
    """The mean of each value and the ``width - 1`` before it (fewer at the start), (n,)."""
    return np.convolve(values, np.ones(width) / width, mode="full")[: len(values)]


def recovery(trace: Trace, change_time: float, window: float = 5.0,
             ratio: float = 2.0) -> dict[str, float]:
    """How a run recovers from a change at tracking time ``change_time`` (s).

    Returns the mean error over the ``window`` seconds before the change (``before_m``), the
    worst ``window``-second mean after it (``peak_m``), and ``recovered_after_s``: the time
    from the change until the trailing ``window``-second mean error is back within ``ratio``
    times ``before_m`` and stays there (NaN if it never is).
    """
    tracked = trace.tracking()
    time, errors = tracked.time, tracked.errors
    step = float(np.median(np.diff(time))) if len(time) > 1 else 1.0
    width = max(1, round(window / step))
    trailing = trailing_mean(errors, width)
    before = errors[(time >= change_time - window) & (time < change_time)]
    before_m = float(np.mean(before)) if before.size else float("nan")
    after = time >= change_time + window
    peak = float(np.max(trailing[after])) if after.any() else float("nan")
    good = trailing <= ratio * before_m
    recovered = float("nan")
    for i in np.flatnonzero(after):
        if good[i:].all():
            recovered = float(time[i] - change_time)
            break
    return {"change_time_s": change_time, "before_m": before_m, "peak_m": peak,
            "recovered_after_s": recovered, "window_s": window, "ratio": ratio}
