"""How a run recovers from the MuJoCo plant's disturbances, against its undisturbed twin.

A push (``push``) is one episode, from its start to its end; a slippery patch
(``slippery_patch``) is one episode per passage of the robot's true position through the
region. After each episode's end, the recovery time is how long the trailing
:data:`WINDOW`-second mean error takes to come back within :data:`RATIO` times the
undisturbed error (the undisturbed run's trailing mean at the same time, or its mean error
over the run where that is larger) and stay there :data:`HOLD` seconds.
Both runs collect the same data and follow the same reference, so the undisturbed run is the
error the robot would have had at that moment of the loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import SimSettings
from .metrics import trailing_mean
from .trace import Trace

WINDOW = 1.0
"""Length of the trailing mean of the error (s)."""

RATIO = 2.0
"""Recovered: the trailing mean within this many times the undisturbed one."""

HOLD = 3.0
"""... and staying there this long (s)."""


@dataclass(frozen=True)
class Episode:
    """One disturbance the robot met and how it recovered (times in tracking time, s).

    Attributes:
        kind: ``push`` or ``patch``.
        start, end: when it began and ended.
        peak_m: the largest error from its start to :data:`HOLD` s after its end (m).
        undisturbed_peak_m: the undisturbed run's largest error over the same span (m).
        recovered_after_s: from its end until recovered (NaN: not within the run).
    """

    kind: str
    start: float
    end: float
    peak_m: float
    undisturbed_peak_m: float
    recovered_after_s: float


def has_disturbance(sim: SimSettings) -> bool:
    """Whether ``sim`` sets a push or a slippery patch (the two with an end to recover from)."""
    return sim.plant == "mujoco" and (_push_span(sim) is not None or _patch(sim) is not None)


UNDISTURBED = {"push": [0.0, 0.0, 0.0, 0.0], "slippery_patch": [0.0, 0.0, 0.0, 0.0, 1.0]}
"""The ugv_sim overrides that remove the push and the patch (the undisturbed twin)."""


def _push_span(sim: SimSettings) -> tuple[float, float] | None:
    start, duration, fx, fy = sim.push
    return (start, start + duration) if duration > 0.0 and (fx or fy) else None


def _patch(sim: SimSettings) -> tuple[float, float, float, float] | None:
    x_min, y_min, x_max, y_max, _ = sim.slippery_patch
    return (x_min, y_min, x_max, y_max) if x_max > x_min and y_max > y_min else None


def episodes(sim: SimSettings, disturbed: Trace, baseline: Trace,
             sample_time: float) -> list[Episode]:
    """Every push and patch passage during tracking, with its recovery.

    Args:
        sim: the disturbed run's plant settings.
        disturbed, baseline: the two runs' traces (offline: the truth is known).
        sample_time: the controller period Ts (s).
    """
    run, twin = disturbed.tracking(), baseline.tracking()
    n = min(len(run), len(twin))
    stamps = run.column("stamp")[:n, 0]
    time = run.time[:n]
    errors, reference_errors = run.errors[:n], twin.errors[:n]
    width = max(1, round(WINDOW / sample_time))
    hold = max(1, round(HOLD / sample_time))
    undisturbed_error = np.maximum(trailing_mean(reference_errors, width), reference_errors.mean())
    good = trailing_mean(errors, width) <= RATIO * undisturbed_error
    spans: list[tuple[str, int, int]] = []
    push = _push_span(sim)
    if push is not None:
        inside = np.flatnonzero((stamps >= push[0]) & (stamps < push[1]))
        if inside.size:
            spans.append(("push", int(inside[0]), int(inside[-1]) + 1))
    patch = _patch(sim)
    if patch is not None:
        x, y = run.positions[:n, 0], run.positions[:n, 1]
        inside = (x >= patch[0]) & (y >= patch[1]) & (x <= patch[2]) & (y <= patch[3])
        edges = np.diff(np.concatenate([[0], inside.astype(int), [0]]))
        spans += [("patch", int(a), int(b)) for a, b in
                  zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True)]
    out = []
    for kind, first, end in sorted(spans, key=lambda span: span[1]):
        recovered = math.nan
        for i in range(end, n - hold + 1):
            if good[i:i + hold].all():
                recovered = float(max(i - end, 0) * sample_time)
                break
        last = min(n, end + hold)
        out.append(Episode(kind, float(time[first]), float(time[min(end, n - 1)]),
                           float(errors[first:last].max()),
                           float(reference_errors[first:last].max()), recovered))
    return out
