"""``kideepc experiment``: the paper's simulation study offline (no ROS).

Runs the closed loop for each method, writes ``DIR/<method>/metrics.json``, the per-step log
(``log.npz``) and the paper's Fig. 1 / Fig. 2 (not with ``--no-figures``), and with several
methods a comparison table ``DIR/comparison.md`` (and ``.json``) next to the paper's figures.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..core.config import ConfigError, ControllerSettings, SimSettings, choices
from ..core.dimensions import path_options
from ..core.disturbance import RATIO, UNDISTURBED, episodes, has_disturbance
from ..core.experiment import PlantChange, run_closed_loop
from ..core.metrics import recovery, summarize
from ..core.params import load_controller_settings, load_sim_settings, read_params_file
from ..core.reference import TimedPath, reference_from_path
from ..core.trace import Trace
from ..core.wall_clock import LOADED, TimingModel, run_wall_clock
from ..report import comparison, plots
from ..report.environment import machine_info
from .common import (
    HelpFormatter,
    assignments,
    no_progress,
    non_negative_int,
    plain,
    positive_float,
    positive_int,
    write_json,
)

METHODS = choices(ControllerSettings, "method")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``experiment``."""
    parser = subparsers.add_parser(
        "experiment", help="closed-loop simulation offline (no ROS), like the paper's Sec. III",
        description=plain(__doc__), formatter_class=HelpFormatter)
    parser.add_argument("--method", choices=(*METHODS, "all"),
                        help="method to run, or all three (default: the --config file's "
                        "'method' if it sets one, else all)")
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
                        help="figure_eight, circle, or a CSV file of waypoints in the odom "
                        "frame: 't,x,y' (s, m, m) timed, or 'x,y' (m, m) geometry only "
                        "(timed with the path_speed, path_acceleration and path_turn_rate "
                        "parameters)")
    parser.add_argument("--config", type=Path, help="controller params YAML "
                        "(default: the packaged config/controller.yaml)")
    parser.add_argument("--sim-config", type=Path, help="ugv_sim params YAML "
                        "(default: the packaged config/ugv_sim.yaml)")
    parser.add_argument("--plant", choices=choices(SimSettings, "plant"),
                        help="override the ugv_sim 'plant' (the simulated robot)")
    parser.add_argument("--seed", type=non_negative_int,
                        help="seed of the excitation and the noise")
    parser.add_argument("--out", type=Path, default=Path("runs/experiment"),
                        help="output directory")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="set a controller parameter (YAML value; repeatable), e.g. "
                        "'nmpc_model=identified'")
    parser.add_argument("--sim-set", action="append", default=[], metavar="NAME=VALUE",
                        help="set a ugv_sim parameter (YAML value; repeatable), e.g. "
                        "'push=[40, 0.5, 0, 60]' or 'slippery_patch=[4.7, -1.4, 5.4, -0.4, "
                        "0.01]'; with a push or a patch the undisturbed twin runs too and "
                        "metrics.json reports each episode's recovery")
    parser.add_argument("--plant-change", type=_plant_change, metavar="T:TAU_V:TAU_OMEGA",
                        help="at tracking time T (s) the plant's lags become TAU_V, TAU_OMEGA "
                        "(s), unknown to the controller (e.g. 60:0.6:0.4, a payload); "
                        "metrics.json then reports the recovery")
    parser.add_argument("--timing", choices=tuple(TIMINGS),
                        help="replay the wall-clock loop instead (core.wall_clock): the robot "
                        "moves in real time, odometry at 50 Hz in its own phase, the commands "
                        "act when published; idle: no delays; loaded: a 2-core machine "
                        "with two CPU-bound processes (late and skipped ticks, late "
                        "odometry: core.wall_clock.LOADED), seeded by --seed "
                        "(default: the lock-stepped loop of the paper)")
    parser.add_argument("--no-figures", action="store_true",
                        help="write metrics.json, log.npz and the comparison only, no Fig. 1 / "
                        "Fig. 2 (drawing them is most of a short run's time)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


TIMINGS = {"idle": TimingModel(), "loaded": LOADED}
"""The timing models of ``--timing``."""


def _config_method(path: Path | None) -> str | None:
    """The 'method' a controller params file sets, if any."""
    return read_params_file(path, "controller").get("method") if path else None


def _plant_change(text: str) -> PlantChange:
    """``T:TAU_V:TAU_OMEGA`` (s, s, s), every number > 0."""
    try:
        values = [float(v) for v in text.split(":")]
    except ValueError:
        values = []
    if len(values) != 3 or not all(v > 0.0 and np.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r} is not T:TAU_V:TAU_OMEGA (three numbers > 0)")
    return PlantChange(*values)


def _numbers(line: str) -> bool:
    try:
        [float(cell) for cell in line.split(",")]
    except ValueError:
        return False
    return True


def _read_waypoints(path: Path, settings: ControllerSettings) -> TimedPath:
    """Waypoints ``t,x,y`` (timed as given) or ``x,y`` (geometry only: timed with the
    ``path_*`` parameters of ``settings``); a header line of column names (``x,y`` or
    ``t,x,y``, optionally after ``#``) may come first."""
    try:
        text = path.read_text().splitlines()
    except OSError as error:
        raise ConfigError(f"cannot read waypoints from {path}: {error}") from error
    header = next((line for line in text if line.strip()), "")
    names = [n.strip().lower() for n in header.lstrip("#").split(",")]
    rows = [line.split("#", 1)[0].strip() for line in text]
    rows = [line for line in rows if line]
    if rows and not _numbers(rows[0]):
        rows = rows[1:]  # a header without '#'
    try:
        table = np.loadtxt(rows, delimiter=",", ndmin=2) if rows else np.zeros((0, 2))
    except ValueError as error:
        raise ConfigError(f"cannot read waypoints from {path}: {error}") from error
    if table.shape[1] not in (2, 3):
        raise ConfigError(f"{path}: expected columns t,x,y or x,y, got {table.shape[1]}")
    if set(names) >= {"x", "y"} and len(names) == table.shape[1]:
        columns = {name: table[:, i] for i, name in enumerate(names)}
        times = columns.get("t")
        xy = np.column_stack([columns["x"], columns["y"]])
    else:
        times = table[:, 0] if table.shape[1] == 3 else None
        xy = table[:, -2:]
    try:
        if times is not None:
            return TimedPath.from_waypoints(times, xy)
        return reference_from_path(None, xy, **path_options(settings))
    except ValueError as error:
        raise ConfigError(f"{path}: {error}") from error


def _bounds(settings: ControllerSettings) -> dict[str, list[float]]:
    """Input and velocity bounds of Fig. 2."""
    return {"u_min": settings.u_min, "u_max": settings.u_max,
            "x_dyn_min": settings.x_dyn_min, "x_dyn_max": settings.x_dyn_max}


def _save_run(directory: Path, method: str, trace: Trace, metrics: dict,
              settings: ControllerSettings, figures: bool = True) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    write_json(directory / "metrics.json", metrics)
    tracked = trace.tracking()
    collection = trace.select([r.phase == "collecting" for r in trace.records])
    np.savez_compressed(directory / "log.npz", time=tracked.time, state=tracked.state,
                        reference=tracked.reference, inputs=tracked.inputs,
                        success=~tracked.failures, solve_time=tracked.solve_time,
                        work_time=tracked.work_time, collection_inputs=collection.inputs)
    if not figures:
        return
    plots.fig1_tracking(directory / "fig1_tracking.png", {method: tracked},
                        title=f"Tracking performance ({method})")
    plots.fig2_inputs(directory / "fig2_inputs.png", {method: tracked},
                      title=f"Control signals ({method})", **_bounds(settings))


def run(args: argparse.Namespace) -> int:
    """Run the experiment; exit status 0 (a ConfigError: 2, mapped by :func:`cli.main`)."""
    method = args.method or _config_method(args.config) or "all"
    methods = METHODS if method == "all" else (method,)
    overrides: dict = assignments(args.set, "--set")
    if args.solver:
        overrides["solver"] = args.solver
    if args.qp_solver:
        overrides["qp_solver"] = args.qp_solver
    if args.max_solve_time is not None:
        overrides["max_solve_time"] = args.max_solve_time
    if args.reference in choices(ControllerSettings, "reference"):
        overrides["reference"] = args.reference
    if args.seed is not None:
        overrides["excitation_seed"] = args.seed
    sim_overrides: dict = {} if args.seed is None else {"noise_seed": args.seed}
    if args.plant:
        sim_overrides["plant"] = args.plant
    sim_overrides.update(assignments(args.sim_set, "--sim-set"))
    plant = load_sim_settings(args.sim_config, sim_overrides)
    twin = (load_sim_settings(args.sim_config, {**sim_overrides, **UNDISTURBED})
            if has_disturbance(plant) and not args.timing else None)
    settings = {m: load_controller_settings(args.config, {**overrides, "method": m})
                for m in methods}
    reference = None
    if args.reference and "reference" not in overrides:
        reference = _read_waypoints(Path(args.reference), settings[methods[0]])
    results: dict[str, dict] = {}
    traces: dict[str, Trace] = {}
    environment = machine_info()
    for method in methods:
        if args.timing:
            if args.plant_change is not None:
                raise ConfigError("--plant-change works with the lock-stepped loop only "
                                  "(no --timing)")
            timing = dataclasses.replace(TIMINGS[args.timing], seed=args.seed or 0)
            trace = run_wall_clock(settings[method], plant, args.steps, timing, reference)
        else:
            with tqdm(total=args.steps, desc=method, unit="step", disable=no_progress(args),
                      leave=False) as bar:
                trace = run_closed_loop(settings[method], plant, args.steps, reference,
                                        bar.update, args.plant_change)
        metrics = summarize(trace)
        metrics["environment"] = environment
        if args.plant_change is not None:
            metrics["plant_change"] = {**recovery(trace, args.plant_change.time),
                                       "tau_v": args.plant_change.tau_v,
                                       "tau_omega": args.plant_change.tau_omega}
        if twin is not None:
            baseline = run_closed_loop(settings[method], twin, args.steps, reference)
            metrics["undisturbed_mean_error_m"] = summarize(baseline)["mean_error_m"]
            metrics["disturbances"] = [dataclasses.asdict(episode) for episode in episodes(
                plant, trace, baseline, settings[method].sample_time)]
        metrics["solver"] = settings[method].solver
        results[method], traces[method] = metrics, trace
        _save_run(args.out / method, method, trace, metrics, settings[method],
                  not args.no_figures)
        pe = metrics["excitation"]
        print(f"{method:8s} collection: PE rank {pe['rank']}/{pe['required']} "
              f"(order {pe['order']})")
        print(f"{method:8s} mean error {metrics['mean_error_m']:.4f} m, failures "
              f"{metrics['solver_failures']}/{metrics['steps']}, mean |du| "
              f"{metrics['mean_abs_du']:.4f}, solve median {metrics['solve_ms']['median']:.2f} "
              f"ms p99 {metrics['solve_ms']['p99']:.2f} ms")
        if "plant_change" in metrics:
            change = metrics["plant_change"]
            print(f"{method:8s} plant change at {change['change_time_s']:g} s: error "
                  f"{change['before_m']:.4f} m before, worst {change['window_s']:g} s mean "
                  f"{change['peak_m']:.4f} m after, back within {change['ratio']:g}x after "
                  f"{change['recovered_after_s']:.1f} s")
        for episode in metrics.get("disturbances", []):
            print(f"{method:8s} {episode['kind']} {episode['start']:.1f}-{episode['end']:.1f} "
                  f"s: peak error {episode['peak_m']:.4f} m (undisturbed "
                  f"{episode['undisturbed_peak_m']:.4f}), back within {RATIO:g}x the "
                  f"undisturbed error {episode['recovered_after_s']:.2f} s after its end")
    if len(methods) > 1:
        comparison.write(args.out, results)
        if not args.no_figures:
            tracked = {m: trace.tracking() for m, trace in traces.items()}
            plots.fig1_tracking(args.out / "fig1_tracking.png", tracked)
            plots.fig2_inputs(args.out / "fig2_inputs.png", tracked,
                              **_bounds(settings[methods[0]]))
        print(f"comparison: {args.out / 'comparison.md'}")
    return 0
