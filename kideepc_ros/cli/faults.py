"""``kideepc faults``: fault scenarios against the real controller node, one row each.

Each scenario starts the controller in a leased, localhost-only ROS domain and injects its
fault from an in-process probe node that plays the robot (a simulated UGV driven by the
``cmd_vel`` it receives, odometry at 50 Hz): odometry that dies, is stamped in the future, is
NaN, jumps, has a zero quaternion, is re-based; references that are huge, too fast, far
away, in another frame or invalid; ``use_sim_time`` set at run time; bad parameters and
params files; SIGTERM and SIGKILL on a wall and on a sim clock, a signal with no clock or
while the solver is built. See ``kideepc_ros/launch/faults.py`` (``test/test_nodes_faults.py``
runs the same table; the committed matrix is ``docs/faults.md``).

Writes ``DIR/faults.md`` and ``DIR/faults.json`` (one row per scenario: expected, observed,
pass/fail, time from the fault to the first zero command, commands out of bounds, NaN
published, ticks missing and Twist-minus-status count, the largest gap between two ticks
while the fault is applied) and the children's logs under ``DIR/logs/<scenario>``; prints
the table. Exit status 0 if every row passes, 1 otherwise.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

from ..core.config import ConfigError
from .common import HelpFormatter, empty_directory, plain, write_json

COLUMNS = ("scenario", "pass", "zero (s)", "out of bounds", "NaN", "lost (ticks/twists)",
           "max tick gap (ms)", "expected", "observed")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``faults``."""
    parser = subparsers.add_parser(
        "faults", help="run fault scenarios against the controller node and tabulate them",
        description=plain(__doc__), formatter_class=HelpFormatter)
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help="output directory (default: runs/faults-<timestamp>)")
    parser.add_argument("--scenarios", metavar="A,B",
                        help="comma-separated scenario names to run (default: all; see --list)")
    parser.add_argument("--list", action="store_true", help="list the scenarios and exit")
    parser.set_defaults(func=run)


def _number(value: float, scale: float = 1.0, digits: int = 3) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{scale * value:.{digits}f}"


def cells(row: dict[str, Any]) -> list[str]:
    """A row's table cells, in :data:`COLUMNS` order."""
    return [row["scenario"], "PASS" if row["passed"] else "FAIL", _number(row["zero_s"]),
            str(row["out_of_bounds"]), str(row["nan"]),
            f"{row['missing_ticks']}/{row['twist_minus_status']}",
            _number(row["stall_s"], 1e3, 0), row["expected"], row["observed"]]


def markdown(rows: list[dict[str, Any]]) -> str:
    """The rows as a Markdown table."""
    def line(values: list[str]) -> str:
        return "| " + " | ".join(v.replace("|", "\\|") for v in values) + " |"
    passed = sum(row["passed"] for row in rows)
    return "\n".join([
        "# kideepc faults", "", f"{passed}/{len(rows)} scenarios pass.", "",
        "zero: s from the fault to the first zero Twist ('-': not timed); lost: ticks "
        "missing from the tick stamps / Twists minus statuses received; max tick gap: "
        "largest gap between consecutive tick stamps while the fault is applied.", "",
        line(list(COLUMNS)), line(["---"] * len(COLUMNS)), *(line(cells(r)) for r in rows),
        ""])


def text_table(rows: list[dict[str, Any]]) -> str:
    """The rows as a plain-text table (the observed text last, unpadded)."""
    table = [list(COLUMNS[:-2]) + ["observed"]] + [cells(r)[:-2] + [cells(r)[-1]] for r in rows]
    widths = [max(len(r[i]) for r in table) for i in range(len(table[0]) - 1)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=False)) + "  " + r[-1]
                     for r in table)


def select(names: str | None) -> list[Any]:
    """The scenarios named in ``names`` (comma-separated; all if None)."""
    from ..launch.faults import SCENARIOS

    if not names:
        return list(SCENARIOS)
    known = {s.name: s for s in SCENARIOS}
    wanted = [name.strip() for name in names.split(",") if name.strip()]
    unknown = [name for name in wanted if name not in known]
    if unknown or not wanted:
        raise ConfigError(f"unknown scenario(s) {', '.join(unknown) or '(none given)'}; "
                          f"known: {', '.join(known)}")
    return [known[name] for name in wanted]


def run_faults(out: Path, names: str | None = None, echo: bool = True) -> list[dict[str, Any]]:
    """Run the scenarios, write ``out/faults.md`` and ``out/faults.json``; the rows."""
    from ..launch.faults import run_scenario

    scenarios = select(names)
    out = empty_directory(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for scenario in scenarios:
        row = run_scenario(scenario, out / "logs" / scenario.name)
        rows.append(row)
        if echo:
            print(f"{'PASS' if row['passed'] else 'FAIL'} {scenario.name} "
                  f"({row['seconds']:.1f} s): {row['observed']}", flush=True)
        write_json(out / "faults.json", {"columns": list(COLUMNS), "rows": rows})
    (out / "faults.md").write_text(markdown(rows))
    return rows


def run(args: argparse.Namespace) -> int:
    """``kideepc faults``."""
    if args.list:
        for scenario in select(args.scenarios):
            print(f"{scenario.name:<28} {scenario.expected}")
        return 0
    out = args.out or Path(time.strftime("runs/faults-%Y%m%d-%H%M%S"))
    rows = run_faults(out, args.scenarios)
    print()
    print(text_table(rows))
    print(f"\n{sum(r['passed'] for r in rows)}/{len(rows)} pass; {out / 'faults.md'}")
    return 0 if all(row["passed"] for row in rows) else 1
