"""``kideepc analyze BAG [BAG ...] --out DIR``: metrics and the paper's figures from bags.

Per bag ``DIR/<name>/metrics.json``, ``fig1_tracking.png`` and ``fig2_inputs.png``; for
several bags also ``DIR/comparison.md`` and ``DIR/comparison.json`` (with the paper's
results as reference columns) and both figures with every run in ``DIR``. A fleet's bag
(``kideepc demo --robots K``) is one run per robot: ``DIR/<name>/robot<i>/metrics.json``, ...,
and the robots side by side in the comparison.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..bag import BagError
from ..core.config import ConfigError, ControllerSettings, choices
from ..core.experiment import run_closed_loop
from ..core.metrics import summarize, verdict
from ..core.params import load_controller_settings, load_sim_settings
from ..core.trace import Trace
from ..report import comparison, plots
from ..report.analysis import bag_robots, load_bag
from .common import HelpFormatter, positive_int, write_json

METHODS = choices(ControllerSettings, "method")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``analyze``."""
    parser = subparsers.add_parser(
        "analyze", help="metrics and Fig. 1/Fig. 2 from recorded bags",
        formatter_class=HelpFormatter,
        description="Read recorded bags only (no live nodes), compute the metrics.json figures "
        "plus deadline misses, stamp mismatches and timing from the controller's diagnostics, "
        "draw the paper's Fig. 1 and Fig. 2 per bag, and compare several bags side by side.")
    parser.add_argument("bags", type=Path, nargs="+", metavar="BAG", help="bag directories")
    parser.add_argument("--out", type=Path, default=Path("runs/analysis"), metavar="DIR",
                        help="output directory")
    parser.add_argument("--steps", type=positive_int, default=None, metavar="N",
                        help="use only the first N tracking steps of each bag (e.g. the "
                        "paper's 5000, or the tracking ticks a live run reported)")
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help="the controller params file the runs used: the verdict compares "
                        "each bag with the lock-stepped offline run of it (default: the "
                        "packaged config/controller.yaml with the bag's method)")
    parser.add_argument("--no-verdict", action="store_true",
                        help="skip the offline baseline run behind the verdict")
    parser.set_defaults(func=run)


def labels(paths: list[Path]) -> list[str]:
    """Short unique names: the fewest trailing path parts (at least two for ``.../bag``), a
    ``.mcap`` suffix dropped (they name output directories)."""
    parts = [p.resolve().parts for p in paths]
    for n in range(1, max(len(p) for p in parts) + 1):
        names = ["/".join(p[-(n + 1 if n == 1 and p[-1] == "bag" else n):]).removesuffix(".mcap")
                 for p in parts]
        if len(set(names)) == len(names):
            return names
    return [str(p) for p in paths]


def _figures(directory: Path, runs: dict[str, Trace], steps: int | None) -> list[Path]:
    tracked = {name: trace.tracking(steps) for name, trace in runs.items()}
    tracked = {name: trace for name, trace in tracked.items() if len(trace)}
    if not tracked:
        return []
    return [plots.fig1_tracking(directory / "fig1_tracking.png", tracked),
            plots.fig2_inputs(directory / "fig2_inputs.png", tracked)]


def _summary(name: str, record: dict[str, Any]) -> str:
    error, failures = record.get("mean_error_m"), record.get("solver_failures")
    text = f"{name}: {record['method']}, {record['steps']} tracking steps"
    if error == error and error is not None:  # not NaN
        text += f", mean error {error:.3f} m"
    if failures is not None:
        text += f", {failures} solver failures"
    return text


def _baseline(method: str, config: Path | None, steps: int,
              cache: dict[tuple[str, Path | None, int], float]) -> float:
    """Mean error of the lock-stepped offline run (m); once per method, config and steps (a
    fleet's robots share it)."""
    key = (method, config, steps)
    if key not in cache:
        settings = load_controller_settings(config, {"method": method})
        cache[key] = summarize(run_closed_loop(settings, load_sim_settings(), steps)
                               )["mean_error_m"]
    return cache[key]


def _judge(record: dict[str, Any], config: Path | None,
           cache: dict[tuple[str, Path | None, int], float] | None = None) -> None:
    """Verdict of one bag's metrics: health counters, and the error against the lock-stepped
    offline run of the same method, configuration and number of tracking steps."""
    baseline = None
    if record.get("method") in METHODS and record.get("steps"):
        baseline = _baseline(record["method"], config, record["steps"],
                             {} if cache is None else cache)
    record["baseline_mean_error_m"] = baseline
    record["verdict"], record["verdict_reasons"] = verdict(record, baseline)


def run(args: argparse.Namespace) -> int:
    """Analyse every bag; 1 if any bag could not be read (the others are still analysed)."""
    out: Path = args.out
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a directory")
    traces: dict[str, Trace] = {}
    records: dict[str, dict[str, Any]] = {}
    baselines: dict[tuple[str, Path | None, int], float] = {}
    failed = 0
    for path, label in zip(args.bags, labels(list(args.bags)), strict=True):
        try:
            robots = bag_robots(path)
            runs = {label + namespace: load_bag(path, args.steps, namespace)
                    for namespace in robots}
        except BagError as error:
            print(f"kideepc analyze: {error}", file=sys.stderr)
            failed += 1
            continue
        except (ValueError, KeyError, AttributeError) as error:
            print(f"kideepc analyze: {path}: cannot analyse its messages "
                  f"({type(error).__name__}: {error})", file=sys.stderr)
            failed += 1
            continue
        if robots != [""]:
            print(f"{label}: {len(robots)} robots ({', '.join(robots)})")
        for name, (traces[name], records[name]) in runs.items():
            directory = out / name
            directory.mkdir(parents=True, exist_ok=True)
            if not args.no_verdict:
                _judge(records[name], args.config, baselines)
            write_json(directory / "metrics.json", records[name])
            _figures(directory, {name: traces[name]}, args.steps)
            print(f"{_summary(name, records[name])} -> {directory}")
            for note in records[name]["notes"]:
                print(f"  note: {note}")
            if "verdict" in records[name]:
                reasons = "; ".join(records[name]["verdict_reasons"]) or "no finding"
                print(f"  verdict: {records[name]['verdict']}: {reasons}")
    if len(records) >= 2:
        _, table = comparison.write(out, records)
        _figures(out, traces, args.steps)
        print(f"comparison: {table}")
    return 1 if failed else 0
