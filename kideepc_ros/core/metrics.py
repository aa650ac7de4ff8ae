"""Metrics of a closed-loop run: the paper's Euclidean error, solver failures, smoothness of
the inputs and timing statistics. Offline runs, live runs and bags are all summarised by
:func:`summarize` from a :class:`~kideepc_ros.core.trace.Trace`."""

from __future__ import annotations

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

    Keys: those of :func:`error_metrics`, plus ``work_ms`` and ``jitter_ms`` (tracking ticks,
    ms), the counters since start (deadline misses, stamp mismatches, stopped ticks), the tick
    counts per phase, fallbacks, and the trace's notes and excitation check.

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
    record["jitter_ms"] = timing_ms(tracked.jitter_time)
    record.update({name: trace.counter(name) for name in COUNTERS})
    record.update(ticks=len(trace), resync_ticks=trace.phase_count(Phase.RESYNC),
                  stopped_ticks=trace.phase_count(Phase.STOPPED),
                  fallbacks=int(sum(r.fallback for r in tracked.records)))
    if trace.excitation:
        record["excitation"] = dict(trace.excitation)
    if np.isfinite(trace.build_time):
        record["build_s"] = trace.build_time
    record["notes"] = notes
    return record
