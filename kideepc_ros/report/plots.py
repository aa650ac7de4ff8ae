"""The paper's figures from traces, several runs per figure (no pyplot, no display).

Fig. 1 (tracking performance): the trajectories against the reference in the plane, and the
Euclidean error over time on a log scale. Fig. 2 (control signals): the normalised commands
``u_v``, ``u_omega`` with their bounds, beside the measured ``v``, ``omega`` they produce. Used
by ``kideepc analyze`` (from bags) and ``kideepc experiment`` (offline runs).

Every run has one style throughout, chosen by its method (:data:`STYLES`): KiDeePC solid and
wide, the NMPC dashed and narrower on top of it (the two usually coincide: each stays visible),
DeePC dotted underneath. :func:`tracking_figure` and :func:`inputs_figure` build the
:class:`~matplotlib.figure.Figure`; :func:`fig1_tracking` and :func:`fig2_inputs` write it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..core.trace import Trace

ERROR_FLOOR = 1e-4
"""Errors are drawn no lower than this (m): the floor of the log-scale error axis."""

METHOD_NAMES = {"kideepc": "KiDeePC", "deepc": "DeePC", "nmpc": "NMPC (true model)"}
"""Legend names of the methods."""

STYLES: dict[str, dict[str, Any]] = {
    "kideepc": {"color": "tab:blue", "linestyle": "-", "linewidth": 2.4, "zorder": 3},
    "nmpc": {"color": "tab:orange", "linestyle": (0, (5, 3)), "linewidth": 1.4, "zorder": 4},
    "deepc": {"color": "tab:green", "linestyle": ":", "linewidth": 1.8, "zorder": 2},
}
"""Line style per method; ``zorder`` fixes the drawing order (higher on top)."""

_SPARE_COLOURS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:red")
_REPEAT_LINESTYLES = ((0, (5, 3)), ":", "-.")
_BOUND_STYLE = {"color": "0.35", "linestyle": "--", "linewidth": 0.9, "zorder": 1}
_REFERENCE_STYLE = {"color": "black", "linestyle": "-", "linewidth": 0.9, "alpha": 0.6,
                    "zorder": 1}


def _save(figure: Figure, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    return path


def _same_reference(runs: Mapping[str, Trace]) -> bool:
    refs = [run.reference[:, :2] for run in runs.values()]
    return all(r.shape == refs[0].shape and np.allclose(r, refs[0], equal_nan=True)
               for r in refs[1:])


def run_styles(runs: Mapping[str, Trace],
               labels: Mapping[str, str] | None = None) -> dict[str, dict[str, Any]]:
    """Legend label and line style of each run.

    The label is ``labels[name]`` if given, else the method's name (:data:`METHOD_NAMES`),
    with the run's name after it when several runs share a method (e.g. two bags). The style
    is the method's (:data:`STYLES`); a repeated or unknown method gets a spare colour.
    """
    methods = [run.method for run in runs.values()]
    out: dict[str, dict[str, Any]] = {}
    seen: dict[str, int] = {}
    spare = iter(_SPARE_COLOURS * (len(runs) // len(_SPARE_COLOURS) + 1))
    for name, run in runs.items():
        method = run.method
        style = dict(STYLES.get(method, {"linestyle": "-", "linewidth": 1.4, "zorder": 2}))
        repeat = seen.get(method, 0)
        seen[method] = repeat + 1
        if repeat or "color" not in style:
            style["color"] = next(spare)
        if repeat:  # narrower, broken and on top, so the earlier run stays visible
            style.update(linestyle=_REPEAT_LINESTYLES[(repeat - 1) % len(_REPEAT_LINESTYLES)],
                         linewidth=1.4, zorder=style["zorder"] + 0.1 * repeat)
        if labels and name in labels:
            label = labels[name]
        else:
            label = METHOD_NAMES.get(method, method)
            if methods.count(method) > 1 or method in ("", "unknown"):
                label = f"{label} ({name})"
        out[name] = {**style, "label": label}
    return out


def _direction_arrow(ax: Axes, xy: np.ndarray) -> None:
    """Start marker and a direction-of-travel arrow on the reference ``xy`` (n, 2)."""
    finite = xy[np.all(np.isfinite(xy), axis=1)]
    if len(finite) < 2:
        return
    ax.plot(*finite[0], marker="o", markersize=7, markerfacecolor="white",
            markeredgecolor="black", linestyle="none", zorder=6, label="start")
    # An arrow a short way along the path, where the reference has moved a visible distance.
    travelled = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(finite, axis=0), axis=1))]
    if travelled[-1] <= 0.0:
        return
    scale = np.ptp(finite, axis=0).max() or 1.0
    i = int(np.searchsorted(travelled, min(0.12 * scale, 0.5 * travelled[-1])))
    j = int(np.searchsorted(travelled, travelled[i] + 0.06 * scale))
    i, j = min(i, len(finite) - 2), min(max(j, i + 1), len(finite) - 1)
    ax.annotate("", xy=finite[j], xytext=finite[i], zorder=6,
                arrowprops={"arrowstyle": "-|>,head_length=0.8,head_width=0.4",
                            "color": "black", "linewidth": 1.2})


def tracking_figure(runs: Mapping[str, Trace], title: str = "Tracking performance",
                    labels: Mapping[str, str] | None = None) -> Figure:
    """Fig. 1: trajectory vs reference (left) and Euclidean error over time (right).

    Args:
        runs: name -> the tracking ticks of a run (:meth:`Trace.tracking`).
        title: figure title.
        labels: optional legend label per run name (default: from the run's method).

    The reference is thin black with a start marker and an arrow in the direction of travel;
    the error axis is logarithmic (errors floored at :data:`ERROR_FLOOR`), each run's legend
    entry gives its mean error.
    """
    figure = Figure(figsize=(12.0, 4.8), layout="constrained")
    plane, error = figure.subplots(1, 2, width_ratios=(1.0, 1.3))
    shared = _same_reference(runs)
    styles = run_styles(runs, labels)
    for index, (name, run) in enumerate(runs.items()):
        style = styles[name]
        reference = run.reference
        if not shared or index == 0:
            plane.plot(reference[:, 0], reference[:, 1], **_REFERENCE_STYLE,
                       label="reference" if shared else f"reference ({style['label']})")
            _direction_arrow(plane, reference[:, :2])
        positions, errors = run.positions, run.errors
        plane.plot(positions[:, 0], positions[:, 1], **style)
        finite = errors[np.isfinite(errors)]
        mean = f" (mean {np.mean(finite):.2g} m)" if finite.size else ""
        error.plot(run.time, np.maximum(errors, ERROR_FLOOR), **{**style,
                                                                 "label": style["label"] + mean})
    plane.set(xlabel="$p_x$ [m]", ylabel="$p_y$ [m]", title="trajectory (odom frame)")
    plane.set_aspect("equal", adjustable="datalim")
    plane.grid(True, alpha=0.3)
    _dedupe_legend(plane)
    error.set_yscale("log")
    top = max((np.nanmax(run.errors) for run in runs.values() if len(run)), default=1.0)
    error.set_ylim(ERROR_FLOOR, max(10.0 * ERROR_FLOOR, 2.0 * top))
    error.set(xlabel="time since tracking started [s]", ylabel="Euclidean error [m] (log)",
              title=f"tracking error (floored at {ERROR_FLOOR:g} m)")
    error.grid(True, which="major", alpha=0.3)
    error.grid(True, which="minor", alpha=0.1)
    error.legend(loc="upper right", fontsize="small")
    figure.suptitle(title)
    return figure


def _dedupe_legend(ax: Axes) -> None:
    handles, names = ax.get_legend_handles_labels()
    unique = dict(zip(names, handles, strict=True))
    ax.legend(unique.values(), unique.keys(), loc="best", fontsize="small")


def inputs_figure(runs: Mapping[str, Trace], title: str = "Control signals",
                  labels: Mapping[str, str] | None = None,
                  u_min: Sequence[float] = (-1.0, -1.0), u_max: Sequence[float] = (1.0, 1.0),
                  x_dyn_min: Sequence[float] | None = None,
                  x_dyn_max: Sequence[float] | None = None) -> Figure:
    """Fig. 2: the commands (left) and the measured velocities they produce (right).

    Left ``u_v``, ``u_omega`` (normalised commands, dimensionless) with the input bounds
    ``u_min``/``u_max`` dashed; right the measured ``v`` (m/s) and ``omega`` (rad/s) of the
    same ticks (the trace's state columns 3 and 4), with the velocity bounds
    ``x_dyn_min``/``x_dyn_max`` (3g) dashed when given.

    Args:
        runs: name -> the tracking ticks of a run.
        title: figure title.
        labels: optional legend label per run name.
        u_min, u_max: input bounds (u_v, u_omega).
        x_dyn_min, x_dyn_max: velocity bounds (v, omega) (m/s, rad/s), or None.
    """
    figure = Figure(figsize=(12.0, 6.0), layout="constrained")
    axes = figure.subplots(2, 2, sharex=True)
    styles = run_styles(runs, labels)
    for name, run in runs.items():
        style = {**styles[name], "linewidth": min(styles[name]["linewidth"], 1.6)}
        time, inputs, state = run.time, run.inputs, run.state
        for channel in range(2):
            axes[channel, 0].plot(time, inputs[:, channel], **style)
            axes[channel, 1].plot(time, state[:, 3 + channel], **style)
    left = ("$u_v$ [-] (throttle, normalised)", r"$u_\omega$ [-] (steering, normalised)")
    right = ("measured $v$ [m/s]", r"measured $\omega$ [rad/s]")
    bounds = {0: (u_min, u_max), 1: (x_dyn_min, x_dyn_max)}
    for column, names in enumerate((left, right)):
        low, high = bounds[column]
        for channel, label in enumerate(names):
            ax = axes[channel, column]
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            if low is not None and high is not None:
                lo, hi = float(low[channel]), float(high[channel])
                ax.axhline(lo, **_BOUND_STYLE, label="bounds")
                ax.axhline(hi, **_BOUND_STYLE)
                span = hi - lo
                ax.set_ylim(lo - 0.08 * span, hi + 0.08 * span)
    axes[0, 0].set_title("commands (controller output)")
    axes[0, 1].set_title("measured velocities (plant)")
    for ax in axes[-1]:
        ax.set_xlabel("time since tracking started [s]")
    handles, names = axes[0, 0].get_legend_handles_labels()
    unique = dict(zip(names, handles, strict=True))
    figure.legend(unique.values(), unique.keys(), loc="outside lower center",
                  ncols=len(unique), fontsize="small", frameon=False)
    figure.suptitle(title)
    return figure


def fig1_tracking(path: Path, runs: Mapping[str, Trace], title: str = "Tracking performance",
                  labels: Mapping[str, str] | None = None) -> Path:
    """Write Fig. 1 (:func:`tracking_figure`) to the PNG ``path``."""
    return _save(tracking_figure(runs, title, labels), path)


def fig2_inputs(path: Path, runs: Mapping[str, Trace], title: str = "Control signals",
                labels: Mapping[str, str] | None = None, **bounds: Sequence[float] | None
                ) -> Path:
    """Write Fig. 2 (:func:`inputs_figure`; ``bounds``: ``u_min``, ``u_max``, ``x_dyn_min``,
    ``x_dyn_max``) to the PNG ``path``."""
    return _save(inputs_figure(runs, title, labels, **bounds), path)
