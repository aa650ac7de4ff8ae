"""The paper's figures from traces, several runs per figure (no pyplot, no display).

Fig. 1 (tracking performance): the trajectories against the reference in the plane, and the
Euclidean error over time. Fig. 2 (control signals): ``u_v`` and ``u_omega`` over time. Used by
``kideepc analyze`` (from bags) and ``kideepc experiment`` (offline runs).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..core.trace import Trace


def _save(figure: Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    return path


def _same_reference(runs: Mapping[str, Trace]) -> bool:
    refs = [run.reference[:, :2] for run in runs.values()]
    return all(r.shape == refs[0].shape and np.allclose(r, refs[0], equal_nan=True)
               for r in refs[1:])


def fig1_tracking(path: Path, runs: Mapping[str, Trace],
                  title: str = "Tracking performance") -> Path:
    """Fig. 1: trajectory vs reference (left) and Euclidean error over time (right).

    Args:
        path: PNG to write.
        runs: name -> the tracking ticks of a run (:meth:`Trace.tracking`).
        title: figure title.
    """
    figure = Figure(figsize=(11.0, 4.5), layout="constrained")
    plane, error = figure.subplots(1, 2, width_ratios=(1.0, 1.3))
    shared = _same_reference(runs)
    for index, (name, run) in enumerate(runs.items()):
        positions, reference, time, errors = run.positions, run.reference, run.time, run.errors
        if not shared or index == 0:
            plane.plot(reference[:, 0], reference[:, 1], "k--", linewidth=1.2,
                       label="reference" if shared else f"reference ({name})")
        plane.plot(positions[:, 0], positions[:, 1], linewidth=1.4, label=name)
        error.plot(time, errors, linewidth=1.2, label=name)
    plane.set(xlabel="$p_x$ [m]", ylabel="$p_y$ [m]", title="trajectory")
    plane.set_aspect("equal", adjustable="datalim")
    plane.grid(True, alpha=0.3)
    plane.legend(loc="best", fontsize="small")
    error.set(xlabel="time [s]", ylabel="Euclidean error [m]", title="tracking error")
    error.grid(True, alpha=0.3)
    error.legend(loc="best", fontsize="small")
    figure.suptitle(title)
    return _save(figure, path)


def fig2_inputs(path: Path, runs: Mapping[str, Trace],
                title: str = "Control signals") -> Path:
    """Fig. 2: ``u_v`` (top) and ``u_omega`` (bottom) over time, one line per run."""
    figure = Figure(figsize=(9.0, 5.5), layout="constrained")
    axes = figure.subplots(2, 1, sharex=True)
    for name, run in runs.items():
        time, inputs = run.time, run.inputs
        for channel, ax in enumerate(axes):
            ax.plot(time, inputs[:, channel], linewidth=1.0, label=name)
    for ax, label in zip(axes, ("$u_v$", r"$u_\omega$"), strict=True):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("time [s]")
    figure.suptitle(title)
    return _save(figure, path)
