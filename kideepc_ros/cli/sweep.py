"""``kideepc sweep``: plants x methods x loop periods x noise levels x seeds, offline, in parallel.

Each run is ``kideepc experiment``'s closed loop (the same supervisor, controller and plant)
on the named plant, with the plant's odometry noise set to the level's standard deviations
and the seed as the noise seed (the excitation stays the configured one, so every run
collects the same input). A method is ``kideepc``, ``kideepc/full`` (the paper's full
Hankel form), ``deepc``, ``nmpc`` (= ``nmpc/nominal``), ``nmpc/identified`` or ``nmpc/true``.
``--set`` and ``--sim-set`` change a controller or ugv_sim parameter in every run (the
method's own parameters, the loop period, the plant and the noise level still win).
The error is measured on the true position. Writes ``DIR/sweep.json`` (every run),
``DIR/sweep.md`` (per method and level: mean error over the seeds, its spread, the worst seed,
failures) and ``DIR/sweep.png`` (mean error against noise, the NMPC under the same noise drawn
as the bound no data-driven method can beat).

Every finished run is stored at once in ``DIR/cells/`` (one JSON file a run, named by a hash
of its job and the configuration files' contents), so a killed or interrupted sweep run again
with the same arguments and ``--out`` reuses what finished and runs only the rest. Runs go to
a local process pool (``--jobs``) or, with ``--ray [ADDRESS]``, to a Ray cluster (a local
one without an address; every node needs this package installed); both run the same
function on the same jobs, so the figures are the same to the last digit.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from .. import __version__
from ..core.config import ConfigError, SimSettings, choices
from ..report.comparison import json_safe
from ..report.markdown import table as markdown_table
from .common import HelpFormatter, assignments, no_progress, plain, positive_int, write_json

DEFAULT_LEVELS = "0:0,0.002:0.005,0.01:0.01"

VARIANTS: dict[str, dict[str, Any]] = {
    "kideepc": {"method": "kideepc"},
    "kideepc/full": {"method": "kideepc", "hankel_form": "full"},
    "deepc": {"method": "deepc"},
    "nmpc": {"method": "nmpc", "nmpc_model": "nominal"},
    "nmpc/nominal": {"method": "nmpc", "nmpc_model": "nominal"},
    "nmpc/identified": {"method": "nmpc", "nmpc_model": "identified"},
    "nmpc/true": {"method": "nmpc", "nmpc_model": "true"},
}
"""Method names of ``--methods`` -> the controller parameters they set."""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``sweep``."""
    parser = subparsers.add_parser(
        "sweep", help="methods x noise levels x seeds offline, in parallel, with a table "
        "and a plot", description=plain(__doc__), formatter_class=HelpFormatter)
    parser.add_argument("--methods", default="kideepc,nmpc",
                        help="comma-separated methods (" + ", ".join(VARIANTS) + ")")
    parser.add_argument("--plants", default="lag",
                        help="comma-separated plants (" + ", ".join(plant_names())
                        + "; mujoco is mujoco/jackal)")
    parser.add_argument("--periods", default="40",
                        help="comma-separated reference loop periods (s)")
    parser.add_argument("--noise", default=DEFAULT_LEVELS, metavar="POSE:TWIST,...",
                        help="noise levels: pose std (m, m and rad alike) and twist std "
                        "(m/s, rad/s alike) of the odometry")
    parser.add_argument("--seeds", type=positive_int, default=5, help="noise seeds per level")
    parser.add_argument("--steps", type=positive_int, default=5000, help="tracking steps a run")
    parser.add_argument("--jobs", type=positive_int, default=os.cpu_count() or 1,
                        help="parallel processes")
    parser.add_argument("--config", type=Path, help="controller params YAML")
    parser.add_argument("--sim-config", type=Path, help="ugv_sim params YAML")
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="set a controller parameter in every run (YAML value; "
                        "repeatable), e.g. 'data_length=300'")
    parser.add_argument("--sim-set", action="append", default=[], metavar="NAME=VALUE",
                        help="set a ugv_sim parameter in every run (YAML value; "
                        "repeatable), e.g. 'delay_steps=3'")
    parser.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                        help="run on a Ray cluster at ADDRESS (e.g. ray://head:10001 or "
                        "auto); without ADDRESS a local Ray; needs the 'cluster' extra")
    parser.add_argument("--out", type=Path, default=Path("runs/sweep"),
                        help="output directory; finished runs in DIR/cells are reused")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def parse_levels(text: str) -> list[tuple[float, float]]:
    """``"0:0,0.01:0.01"`` -> [(pose std, twist std), ...]."""
    levels = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        try:
            pose, twist = (float(value) for value in item.split(":"))
        except ValueError as error:
            raise ConfigError(f"--noise: {item!r} is not POSE:TWIST (two numbers)") from error
        if not (pose >= 0.0 and twist >= 0.0 and np.isfinite(pose + twist)):
            raise ConfigError(f"--noise: {item!r}: standard deviations must be >= 0")
        levels.append((pose, twist))
    if not levels:
        raise ConfigError("--noise: no levels given")
    return levels


def one_run(job: dict[str, Any]) -> dict[str, Any]:
    """One closed loop (runs in a worker process): its summary and the job's keys."""
    from ..core.experiment import run_closed_loop
    from ..core.metrics import summarize
    from ..core.params import load_controller_settings, load_sim_settings

    settings = load_controller_settings(job["config"], {
        **job.get("set", {}), **VARIANTS[job["method"]], "reference_period": job["period"]})
    pose, twist = job["level"]
    plant = load_sim_settings(job["sim_config"], {
        **job.get("sim_set", {}),
        "pose_noise_std": [pose, pose, pose], "twist_noise_std": [twist, twist],
        "noise_seed": job["seed"], **plant_overrides(job["plant"])})
    summary = summarize(run_closed_loop(settings, plant, job["steps"]))
    keep = ("mean_error_m", "max_error_m", "solver_failures", "mean_abs_du", "solve_ms",
            "work_ms")
    return {"plant": job["plant"], "period": job["period"], "method": job["method"],
            "pose_std": pose, "twist_std": twist,
            "seed": job["seed"], **{key: summary[key] for key in keep}}


def run(args: argparse.Namespace) -> int:
    """Run the sweep; 0 when every run finished."""
    methods = _names(args.methods, "--methods", VARIANTS)
    plants = _names(args.plants, "--plants", plant_names())
    periods = _periods(args.periods)
    levels = parse_levels(args.noise)
    changed = {"set": assignments(args.set, "--set"),
               "sim_set": assignments(args.sim_set, "--sim-set")}
    changed = {name: values for name, values in changed.items() if values}
    jobs = [{"plant": plant, "period": period, "method": m, "level": level, "seed": seed,
             "steps": args.steps, "config": args.config, "sim_config": args.sim_config,
             **changed}
            for plant in plants for period in periods for m in methods for level in levels
            for seed in range(args.seeds)
            if not (m == "nmpc/true" and plant.startswith("mujoco"))]  # no closed form
    one_run(dict(jobs[0], steps=1))  # a bad configuration fails here, once, not per worker
    store = CellStore(args.out / "cells", args.config, args.sim_config)
    stored = [store.load(job) for job in jobs]
    rows = [row for row in stored if row is not None]
    pending = [job for job, row in zip(jobs, stored, strict=True) if row is None]
    where = f"Ray ({args.ray})" if args.ray else f"{args.jobs} processes"
    print(f"{len(jobs)} runs: {len(rows)} reused from {store.directory}, "
          f"{len(pending)} to run on {where}", flush=True)
    runner = ray_runs(pending, args.ray) if args.ray else pool_runs(pending, args.jobs)
    with tqdm(total=len(pending), unit="run", disable=no_progress(args)) as bar:
        for job, row in runner:
            store.save(job, row)
            rows.append(row)
            bar.update(1)
    rows.sort(key=lambda r: (plants.index(r["plant"]), periods.index(r["period"]),
                             methods.index(r["method"]), r["pose_std"], r["twist_std"],
                             r["seed"]))
    table = aggregate(rows)
    report = {"steps": args.steps, "seeds": args.seeds, "levels": levels, **changed,
              "runs": rows, "table": table, "reused": len(jobs) - len(pending)}
    write_json(args.out / "sweep.json", report)
    text = markdown(table, args.steps, args.seeds, changed)
    (args.out / "sweep.md").write_text(text)
    (args.out / "sweep_by_method.md").write_text(by_method(table, methods))
    plot(args.out / "sweep.png", table)
    print(text)
    print(f"written: {args.out / 'sweep.json'}, {args.out / 'sweep.md'}, "
          f"{args.out / 'sweep_by_method.md'}, {args.out / 'sweep.png'}")
    return 0


class CellStore:
    """Finished runs as one JSON file each, keyed by the job and the configuration it read.

    The key hashes the job's plant, period, method, noise level, seed and steps, its
    ``--set`` and ``--sim-set`` values (where given), the package version and the contents of
    the params files (not their paths), so an edited configuration is run anew and a moved
    one is not.
    """

    def __init__(self, directory: Path, config: Path | None, sim_config: Path | None) -> None:
        self.directory = Path(directory)
        self._files = {"config": _contents(config), "sim_config": _contents(sim_config),
                       "version": __version__}

    def key(self, job: dict[str, Any]) -> str:
        """The job's file name stem: a SHA-256 of what decides its result."""
        decides = {name: job[name] for name in ("plant", "period", "method", "level",
                                                "seed", "steps")}
        decides.update({name: job[name] for name in ("set", "sim_set") if job.get(name)})
        text = json.dumps({**decides, **self._files}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:24]

    def load(self, job: dict[str, Any]) -> dict[str, Any] | None:
        """The stored row of ``job``, or None when it has not finished."""
        path = self.directory / f"{self.key(job)}.json"
        try:
            return json.loads(path.read_text())["row"]
        except (OSError, ValueError, KeyError):
            return None

    def save(self, job: dict[str, Any], row: dict[str, Any]) -> None:
        """Store ``row`` atomically (a killed sweep leaves no half-written cell)."""
        self.directory.mkdir(parents=True, exist_ok=True)
        path = self.directory / f"{self.key(job)}.json"
        temporary = path.with_suffix(".part")
        job_text = {k: v for k, v in job.items() if k not in ("config", "sim_config")}
        temporary.write_text(json.dumps(json_safe({"job": job_text, "row": row})))
        os.replace(temporary, path)


def _contents(path: Path | None) -> str | None:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest() if path else None


def pool_runs(jobs: list[dict[str, Any]], workers: int
              ) -> Iterator[tuple[dict[str, Any], dict[str, Any]]]:
    """(job, row) for each job as it finishes, on a local spawn process pool."""
    if not jobs:
        return
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(one_run, job): job for job in jobs}
        for future in as_completed(futures):
            yield futures[future], future.result()


SINGLE_THREADED = {name: "1" for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                          "MKL_NUM_THREADS")}
"""Ray workers' environment: one BLAS thread, as in the process pool (same last digits)."""


def ray_runs(jobs: list[dict[str, Any]], address: str
             ) -> Iterator[tuple[dict[str, Any], dict[str, Any]]]:
    """(job, row) for each job as it finishes, as Ray tasks of one CPU each."""
    if not jobs:
        return
    try:
        import ray
    except ImportError as error:
        raise ConfigError("--ray needs Ray: pip install -e '.[cluster]'") from error
    ray.init(address=None if address == "local" else address,
             runtime_env={"env_vars": SINGLE_THREADED}, include_dashboard=False,
             log_to_driver=False, configure_logging=False)
    try:
        task = ray.remote(num_cpus=1)(one_run)
        pending = {task.remote(job): job for job in jobs}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for reference in ready:
                yield pending.pop(reference), ray.get(reference)
    finally:
        ray.shutdown()


def plant_names() -> list[str]:
    """The ``--plants`` names: every ``plant`` choice, and ``mujoco/<robot>``."""
    return [*choices(SimSettings, "plant"),
            *(f"mujoco/{robot}" for robot in choices(SimSettings, "mujoco_robot"))]


def plant_overrides(name: str) -> dict[str, str]:
    """The ugv_sim parameters a ``--plants`` name sets."""
    plant, _, robot = name.partition("/")
    return {"plant": plant, **({"mujoco_robot": robot} if robot else {})}


def _names(text: str, option: str, known) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = sorted(set(names) - set(known))
    if unknown or not names:
        raise ConfigError(f"{option}: unknown {', '.join(unknown) or '(none given)'}; "
                          f"known: {', '.join(known)}")
    return names


def _periods(text: str) -> list[float]:
    try:
        periods = [float(p) for p in text.split(",") if p.strip()]
    except ValueError as error:
        raise ConfigError(f"--periods: {text!r} is not a list of numbers") from error
    if not periods or not all(p > 0.0 and np.isfinite(p) for p in periods):
        raise ConfigError(f"--periods: {text!r}: periods must be > 0 s")
    return periods


def aggregate(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per plant, period, method and noise level: mean, std and max of the seeds' mean
    errors, the worst max error, failures; ``vs_nmpc`` against the true-model NMPC of the
    same cell where run, else the nominal one."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        key = (row.get("plant", "lag"), row.get("period", 40.0), row["method"],
               row["pose_std"], row["twist_std"])
        groups.setdefault(key, []).append(row)
    table = []
    for (plant, period, method, pose, twist), runs in groups.items():
        errors = np.array([r["mean_error_m"] for r in runs], dtype=float)
        table.append({"plant": plant, "period": period, "method": method,
                      "pose_std": pose, "twist_std": twist,
                      "max_error_m": float(max(r["max_error_m"] for r in runs)),
                      "runs": len(runs), "mean_error_m": float(np.mean(errors)),
                      "std_error_m": float(np.std(errors)),
                      "worst_seed_error_m": float(np.max(errors)),
                      "solver_failures": int(sum(r["solver_failures"] for r in runs)),
                      "mean_abs_du": float(np.mean([r["mean_abs_du"] for r in runs]))})
    def cell(t: dict[str, Any]) -> tuple:
        return t["plant"], t["period"], t["pose_std"], t["twist_std"]

    bound = {cell(t): t["mean_error_m"] for t in table if t["method"] == "nmpc"}
    bound.update({cell(t): t["mean_error_m"] for t in table if t["method"] == "nmpc/true"})
    for entry in table:
        reference = bound.get(cell(entry))
        entry["vs_nmpc"] = (entry["mean_error_m"] / reference if reference else None)
    return table


def markdown(table: list[dict[str, Any]], steps: int, seeds: int,
             changed: dict[str, dict[str, Any]] | None = None) -> str:
    """The sweep as a markdown table; ``changed``: the ``set`` / ``sim_set`` overrides every
    run had, named in the header."""
    rows = [[t["plant"], f"{t['period']:g}", t["method"], f"{t['pose_std']:g}",
             f"{t['twist_std']:g}", f"{t['mean_error_m']:.4f}", f"{t['std_error_m']:.4f}",
             f"{t['worst_seed_error_m']:.4f}", f"{t['max_error_m']:.4f}",
             str(t["solver_failures"]), f"{t['mean_abs_du']:.4f}",
             f"{t['vs_nmpc']:.2f}x" if t["vs_nmpc"] else "–"] for t in table]
    lines = [f"{steps} tracking steps a run, {seeds} noise seeds a level; error on the true "
             "position; 'vs NMPC' = mean error / the true-model NMPC's (nmpc/true) in the "
             "same cell, where run, else the nominal NMPC's."
             + "".join(f" --{option.replace('_', '-')} " + ", ".join(
                 f"{name}={value}" for name, value in values.items()) + " in every run."
                 for option, values in (changed or {}).items()), "",
             *markdown_table(["plant", "loop [s]", "method", "pose std [m, rad]",
                              "twist std [m/s, rad/s]", "mean error [m]", "spread (std) [m]",
                              "worst seed [m]", "max error [m]", "failures", "mean abs Δu",
                              "vs NMPC"], rows, "lrlrrrrrrrrr")]
    return "\n".join(lines) + "\n"


def by_method(table: list[dict[str, Any]], methods: list[str]) -> str:
    """The mean errors as one row per plant, loop period and noise level and one column per
    method (failures in brackets; '–' where not run): the table to read first."""
    cells: dict[tuple, dict[str, dict[str, Any]]] = {}
    for t in table:
        key = (t["plant"], t["period"], t["pose_std"], t["twist_std"])
        cells.setdefault(key, {})[t["method"]] = t

    def value(entry: dict[str, Any] | None) -> str:
        if entry is None:
            return "–"
        failures = entry["solver_failures"]
        return f"{entry['mean_error_m']:.4f}" + (f" ({failures} f.)" if failures else "")

    rows = [[plant, f"{period:g}", f"{pose:g} / {twist:g}",
             *(value(row.get(method)) for method in methods)]
            for (plant, period, pose, twist), row in cells.items()]
    lines = markdown_table(["plant", "loop [s]", "noise (pose / twist std)", *methods], rows,
                           "lrr" + "r" * len(methods))
    return ("Mean Euclidean error [m] on the true position, per cell; (n f.): solver "
            "failures.\n\n" + "\n".join(lines) + "\n")


def plot(path: Path, table: list[dict[str, Any]]) -> Path:
    """One panel per plant: mean error (log) per loop period and noise level, one series per
    method (the true-model NMPC dashed, as the bound); the worst seed dotted."""
    from matplotlib.figure import Figure

    plants = list(dict.fromkeys(t["plant"] for t in table))
    methods = list(dict.fromkeys(t["method"] for t in table))
    columns = min(4, len(plants))
    rows = -(-len(plants) // columns)
    figure = Figure(figsize=(3.6 * columns + 1.0, 3.2 * rows + 0.8), layout="constrained")
    axes = figure.subplots(rows, columns, squeeze=False, sharey=True).ravel()
    colours = {m: f"C{i}" for i, m in enumerate(m for m in methods if m != "nmpc/true")}
    for ax, plant in zip(axes, plants, strict=False):
        entries = [t for t in table if t["plant"] == plant]
        cells = list(dict.fromkeys((t["period"], t["pose_std"], t["twist_std"])
                                   for t in entries))
        x = np.arange(len(cells))
        for method in methods:
            rows_of = {(t["period"], t["pose_std"], t["twist_std"]): t
                       for t in entries if t["method"] == method}
            if not rows_of:
                continue
            mean = np.array([rows_of[c]["mean_error_m"] if c in rows_of else np.nan
                             for c in cells])
            worst = np.array([rows_of[c]["worst_seed_error_m"] if c in rows_of else np.nan
                              for c in cells])
            style = (dict(color="0.2", linestyle="--", marker="s", label="nmpc/true (bound)")
                     if method == "nmpc/true" else
                     dict(color=colours[method], marker="o", label=method))
            ax.plot(x, np.maximum(mean, 1e-4), **style)
            ax.plot(x, np.maximum(worst, 1e-4), linestyle=":", color=style["color"],
                    linewidth=1.0)
        ax.set_xticks(x, [f"{period:g} s\n{pose:g}/{twist:g}" for period, pose, twist in cells],
                      fontsize="small")
        ax.set_title(plant)
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[len(plants):]:
        ax.set_visible(False)
    for ax in axes[::columns]:
        ax.set_ylabel("mean Euclidean error [m]")
    handles, labels = axes[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncols=len(labels),
                  fontsize="small")
    figure.suptitle("Tracking error per plant; x: loop period and odometry noise "
                    "(pose/twist std); dotted: worst seed")
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    return path
