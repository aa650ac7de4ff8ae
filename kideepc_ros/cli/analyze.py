"""``kideepc analyze BAG [BAG ...] --out DIR``: metrics and the paper's figures from bags.

Per bag ``DIR/<name>/metrics.json``, ``fig1_tracking.png`` and ``fig2_inputs.png``; for
several bags also ``DIR/comparison.md`` and ``DIR/comparison.json`` (with the paper's
results as reference columns) and both figures with every run in ``DIR``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..bag import BagError
from ..core.trace import Trace
from ..report import comparison, plots
from ..report.analysis import load_bag


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``analyze``."""
    parser = subparsers.add_parser(
        "analyze", help="metrics and Fig. 1/Fig. 2 from recorded bags",
        description="Read recorded bags only (no live nodes), compute the metrics.json figures "
        "plus deadline misses, stamp mismatches and timing from the controller's diagnostics, "
        "draw the paper's Fig. 1 and Fig. 2 per bag, and compare several bags side by side.")
    parser.add_argument("bags", type=Path, nargs="+", metavar="BAG", help="bag directories")
    parser.add_argument("--out", type=Path, default=Path("analysis"), metavar="DIR",
                        help="output directory (default: analysis)")
    parser.add_argument("--steps", type=int, default=None, metavar="N",
                        help="use only the first N tracking steps of each bag (e.g. the "
                        "paper's 5000, or the tracking ticks a live run reported)")
    parser.set_defaults(func=run)


def labels(paths: list[Path]) -> list[str]:
    """Short unique names: the fewest trailing path parts (at least two for ``.../bag``)."""
    parts = [p.resolve().parts for p in paths]
    for n in range(1, max(len(p) for p in parts) + 1):
        names = ["/".join(p[-(n + 1 if n == 1 and p[-1] == "bag" else n):]) for p in parts]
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


def run(args: argparse.Namespace) -> int:
    """Analyse every bag; 1 if any bag could not be read (the others are still analysed)."""
    out: Path = args.out
    if args.steps is not None and args.steps < 1:
        print("kideepc analyze: --steps must be >= 1", file=sys.stderr)
        return 2
    traces: dict[str, Trace] = {}
    records: dict[str, dict[str, Any]] = {}
    failed = 0
    for path, name in zip(args.bags, labels(list(args.bags)), strict=True):
        try:
            traces[name], records[name] = load_bag(path, args.steps)
        except BagError as error:
            print(f"kideepc analyze: {error}", file=sys.stderr)
            failed += 1
            continue
        except (ValueError, KeyError, AttributeError) as error:
            print(f"kideepc analyze: {path}: cannot analyse its messages "
                  f"({type(error).__name__}: {error})", file=sys.stderr)
            failed += 1
            continue
        directory = out / name
        directory.mkdir(parents=True, exist_ok=True)
        (directory / "metrics.json").write_text(
            json.dumps(comparison.json_safe(records[name]), indent=2) + "\n")
        _figures(directory, {name: traces[name]}, args.steps)
        print(f"{_summary(name, records[name])} -> {directory}")
        for note in records[name]["notes"]:
            print(f"  note: {note}")
    if len(records) >= 2:
        _, table = comparison.write(out, records)
        _figures(out, traces, args.steps)
        print(f"comparison: {table}")
    return 1 if failed else 0
