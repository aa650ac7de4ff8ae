"""``kideepc experiment``: the paper's simulation study offline (no ROS).

Runs the closed loop for each method, writes ``DIR/<method>/metrics.json``, the per-step log
(``log.npz``) and the paper's Fig. 1 / Fig. 2, and with several methods a comparison table
``DIR/comparison.md`` (and ``.json``) next to the paper's figures.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..core.config import (
    ConfigError,
    ControllerSettings,
    choices,
    load_controller_settings,
    load_sim_settings,
)
from ..core.experiment import run_closed_loop
from ..core.metrics import summarize
from ..core.reference import TimedPath
from ..core.trace import Trace
from ..report import comparison, plots
from .common import HelpFormatter, non_negative_int, plain, positive_float, positive_int, write_json

METHODS = choices(ControllerSettings, "method")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``experiment``."""
    parser = subparsers.add_parser(
        "experiment", help="closed-loop simulation offline (no ROS), like the paper's Sec. III",
        description=plain(__doc__), formatter_class=HelpFormatter)
    parser.add_argument("--method", choices=(*METHODS, "all"), default="all",
                        help="method to run, or all three")
    parser.add_argument("--steps", type=positive_int, default=5000,
                        help="tracking steps (paper: 5000)")
    parser.add_argument("--solver", choices=choices(ControllerSettings, "solver"),
                        help="override 'solver'")
    parser.add_argument("--qp-solver", choices=choices(ControllerSettings, "qp_solver"),
                        help="override 'qp_solver'")
    parser.add_argument("--max-solve-time", type=positive_float, metavar="S",
                        help="override 'max_solve_time' (s); IPOPT needs more than the "
                        "20 Hz default to converge on this problem")
    parser.add_argument("--reference", metavar="NAME|CSV",
                        help="figure_eight, circle, or a CSV file of timed waypoints "
                        "'t,x,y' (s, m, m) in the odom frame")
    parser.add_argument("--config", type=Path, help="controller params YAML "
                        "(default: the packaged config/controller.yaml)")
    parser.add_argument("--sim-config", type=Path, help="ugv_sim params YAML "
                        "(default: the packaged config/ugv_sim.yaml)")
    parser.add_argument("--seed", type=non_negative_int,
                        help="seed of the excitation and the noise")
    parser.add_argument("--out", type=Path, default=Path("runs/experiment"),
                        help="output directory")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def _read_waypoints(path: Path) -> TimedPath:
    try:
        table = np.loadtxt(path, delimiter=",", ndmin=2, comments="#")
    except (OSError, ValueError) as error:
        raise ConfigError(f"cannot read waypoints from {path}: {error}") from error
    if table.shape[1] != 3:
        raise ConfigError(f"{path}: expected 3 columns t,x,y, got {table.shape[1]}")
    try:
        return TimedPath.from_waypoints(table[:, 0], table[:, 1:3])
    except ValueError as error:
        raise ConfigError(f"{path}: {error}") from error


def _save_run(directory: Path, method: str, trace: Trace, metrics: dict) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    write_json(directory / "metrics.json", metrics)
    tracked = trace.tracking()
    collection = trace.select([r.phase == "collecting" for r in trace.records])
    np.savez_compressed(directory / "log.npz", time=tracked.time, state=tracked.state,
                        reference=tracked.reference, inputs=tracked.inputs,
                        success=~tracked.failures, solve_time=tracked.solve_time,
                        work_time=tracked.work_time, collection_inputs=collection.inputs)
    plots.fig1_tracking(directory / "fig1_tracking.png", {method: tracked},
                        title=f"Tracking performance ({method})")
    plots.fig2_inputs(directory / "fig2_inputs.png", {method: tracked},
                      title=f"Control signals ({method})")


def run(args: argparse.Namespace) -> int:
    """Run the experiment; exit status 0 (a ConfigError: 2, mapped by :func:`cli.main`)."""
    methods = METHODS if args.method == "all" else (args.method,)
    overrides: dict = {}
    if args.solver:
        overrides["solver"] = args.solver
    if args.qp_solver:
        overrides["qp_solver"] = args.qp_solver
    if args.max_solve_time is not None:
        overrides["max_solve_time"] = args.max_solve_time
    reference = None
    if args.reference in choices(ControllerSettings, "reference"):
        overrides["reference"] = args.reference
    elif args.reference:
        reference = _read_waypoints(Path(args.reference))
    if args.seed is not None:
        overrides["excitation_seed"] = args.seed
    plant = load_sim_settings(args.sim_config, {"noise_seed": args.seed}
                              if args.seed is not None else None)
    settings = {m: load_controller_settings(args.config, {**overrides, "method": m})
                for m in methods}
    results: dict[str, dict] = {}
    traces: dict[str, Trace] = {}
    for method in methods:
        with tqdm(total=args.steps, desc=method, unit="step", disable=args.no_progress,
                  leave=False) as bar:
            trace = run_closed_loop(settings[method], plant, args.steps, reference, bar.update)
        metrics = summarize(trace)
        metrics["solver"] = settings[method].solver
        results[method], traces[method] = metrics, trace
        _save_run(args.out / method, method, trace, metrics)
        pe = metrics["excitation"]
        print(f"{method:8s} collection: PE rank {pe['rank']}/{pe['required']} "
              f"(order {pe['order']})")
        print(f"{method:8s} mean error {metrics['mean_error_m']:.4f} m, failures "
              f"{metrics['solver_failures']}/{metrics['steps']}, mean |du| "
              f"{metrics['mean_abs_du']:.4f}, solve median {metrics['solve_ms']['median']:.2f} "
              f"ms p99 {metrics['solve_ms']['p99']:.2f} ms")
    if len(methods) > 1:
        comparison.write(args.out, results)
        tracked = {m: trace.tracking() for m, trace in traces.items()}
        plots.fig1_tracking(args.out / "fig1_tracking.png", tracked)
        plots.fig2_inputs(args.out / "fig2_inputs.png", tracked)
        print(f"comparison: {args.out / 'comparison.md'}")
    return 0
