"""``kideepc results``: the tables of docs/results.md, measured and written by one command.

Each generated table of the page (between ``<!-- results:ID -->`` and ``<!-- /results -->``)
is an entry of :mod:`kideepc_ros.report.results`: the ``kideepc`` commands that measure it and
the function that renders it from their files. ``--measure`` runs the entries' commands into
``--runs DIR/<id>/<part>`` (skipping a part already done, so a stopped measurement resumes) and
records in ``DIR/<id>/run.json`` each command, when it ran, how long, the load average before
and after, how busy the other processes kept the cores, and the machine. ``--write`` copies
the files the tables are read from to ``--keep`` (default: ``results/`` beside the page) and
replaces the page's blocks with their rendering from those copies; ``--check`` says whether
the page equals that rendering (exit 1 if not). The prose between the blocks is not touched.
"""

from __future__ import annotations

import argparse
import datetime
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from .. import __version__
from ..core.config import ConfigError
from ..report import results
from ..report.environment import machine_info
from .common import HelpFormatter, plain, write_json

PAGE = Path("docs/results.md")
"""The page ``--write`` and ``--check`` work on by default."""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``results``."""
    parser = subparsers.add_parser(
        "results", help="measure and write the tables of docs/results.md from the runs' files",
        description=plain(__doc__), formatter_class=HelpFormatter)
    parser.add_argument("--runs", type=Path, default=Path("runs/results"), metavar="DIR",
                        help="where the entries' commands write, DIR/<id>/<part>")
    parser.add_argument("--only", metavar="ID,ID",
                        help="these entries only (default: all; --list names them)")
    parser.add_argument("--measure", action="store_true",
                        help="run the entries' commands that have not finished into --runs")
    parser.add_argument("--write", nargs="?", type=Path, const=PAGE, metavar="FILE",
                        help=f"keep the measured files and rewrite FILE's blocks (FILE "
                        f"default: {PAGE})")
    parser.add_argument("--keep", type=Path, metavar="DIR",
                        help="where the files the tables are read from are kept (default: "
                        "results/ beside the page)")
    parser.add_argument("--check", nargs="?", type=Path, const=PAGE, metavar="FILE",
                        help="exit 1 unless FILE's blocks equal their rendering from the kept "
                        f"files (FILE default: {PAGE})")
    parser.add_argument("--no-ros", action="store_true",
                        help="leave out the entries that start ROS nodes (kideepc demo)")
    parser.add_argument("--list", action="store_true",
                        help="print each entry's id and commands, and exit")
    parser.set_defaults(func=run)


def _entries(args: argparse.Namespace) -> list[results.Entry]:
    names = [n.strip() for n in args.only.split(",") if n.strip()] if args.only else None
    try:
        chosen = results.select(names)
    except KeyError as error:
        raise ConfigError(f"--only: {error.args[0]}") from error
    return [e for e in chosen if not (args.no_ros and e.ros)]


def _kept(args: argparse.Namespace, page: Path) -> Path:
    return args.keep or page.parent / "results"


def run(args: argparse.Namespace) -> int:
    """Measure, write or check as asked; 0 on success, 1 when a command failed or the page
    differs from its files."""
    entries = _entries(args)
    if args.list:
        for item in entries:
            for part in item.parts:
                print(f"{item.id}/{part.name}: "
                      f"{results.command_line(part.args, str(args.runs / item.id / part.name))}")
        return 0
    if not (args.measure or args.write or args.check):
        raise ConfigError("nothing to do: give --measure, --write, --check or --list")
    status = 0
    if args.measure:
        for item in entries:
            status |= measure(item, args.runs)
    if args.write:
        status |= write(args.write, entries, args.runs, _kept(args, args.write))
    if args.check:
        status |= check(args.check, _kept(args, args.check))
    return status


def _busy_jiffies() -> tuple[int, int] | None:
    """(busy, total) jiffies of all cores since boot, from /proc/stat; None off Linux."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle + iowait
    return sum(fields[:8]) - idle, sum(fields[:8])


def _child_cpu_s() -> float:
    usage = os.times()
    return usage.children_user + usage.children_system


class Sampler:
    """The mean number of cores other processes kept busy while a command ran.

    The machine's busy time (/proc/stat) less the CPU time the command's processes used,
    over the wall time; the command's own share is known exactly once it has been waited
    for, so the figure is computed at :meth:`stop`.
    """

    def __init__(self) -> None:
        self._start = _busy_jiffies()
        self._cpu = _child_cpu_s()
        self._wall = time.monotonic()
        self._ticks = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100

    def stop(self) -> float | None:
        """Cores busy with other work, on average (None when /proc/stat is unreadable)."""
        end = _busy_jiffies()
        wall = time.monotonic() - self._wall
        if self._start is None or end is None or wall <= 0.0:
            return None
        busy = (end[0] - self._start[0]) / self._ticks
        return max(0.0, (busy - (_child_cpu_s() - self._cpu)) / wall)


def _commit() -> str | None:
    """The git commit of the working tree this package is imported from, if it is one."""
    try:
        text = subprocess.run(["git", "describe", "--always", "--dirty", "--abbrev=10"],
                              cwd=Path(__file__).resolve().parent, capture_output=True,
                              text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return text or None


def _record(runs: Path, item: results.Entry) -> dict[str, Any]:
    path = runs / item.id / results.RUN_FILE
    if path.exists():
        return results.read_json(path)
    return {"entry": item.id, "version": __version__, "commit": _commit(),
            "machine": machine_info(), "parts": []}


def measure(item: results.Entry, runs: Path) -> int:
    """Run ``item``'s parts that have not finished; 0 when every part has, else 1.

    A part is done when ``run.json`` records it with exit status 0; one that is not is run
    again (after clearing its output unless it resumes by itself). A kept record's parts that
    the entry no longer has are dropped."""
    record = _record(runs, item)
    done = {p["name"]: p for p in record["parts"] if p["exit_code"] == 0}
    names = [part.name for part in item.parts]
    record["parts"] = [done[name] for name in names if name in done]
    for part in item.parts:
        if part.name in done:
            print(f"{item.id}/{part.name}: done before, kept", flush=True)
            continue
        out = runs / item.id / part.name
        if part.fresh and out.exists():
            shutil.rmtree(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        command = results.command_line(part.args, str(out))
        print(f"{item.id}/{part.name}: {command}", flush=True)
        started = datetime.datetime.now(datetime.timezone.utc)
        load_before = list(os.getloadavg())
        sampler = Sampler()
        wall = time.monotonic()
        log = runs / item.id / f"{part.name}.log"
        with log.open("w") as stream:
            code = subprocess.run([sys.executable, "-m", "kideepc_ros.cli", *part.args,
                                   "--out", str(out)], stdout=stream, stderr=subprocess.STDOUT,
                                  check=False).returncode
        entry = {"name": part.name, "command": command, "exit_code": code,
                 "started": started.isoformat(timespec="seconds"),
                 "wall_s": time.monotonic() - wall, "load_before": load_before,
                 "load_after": list(os.getloadavg()), "others_cores": sampler.stop(),
                 "log": log.name}
        record["parts"] = [p for p in record["parts"] if p["name"] != part.name] + [entry]
        record["parts"].sort(key=lambda p: names.index(p["name"]))
        write_json(runs / item.id / results.RUN_FILE, record)
        print(f"{item.id}/{part.name}: exit {code} after {entry['wall_s']:.0f} s (log {log})",
              flush=True)
        if code != 0:
            return 1
    return 0


def write(page: Path, entries: list[results.Entry], runs: Path, kept: Path) -> int:
    """Keep the measured files of ``entries`` and rewrite ``page``'s blocks from what is
    kept; 0, or 1 when the page holds no block of a measured entry."""
    text = page.read_text()
    present = set(results.blocks(text))
    status = 0
    for item in entries:
        if not results.measured(item, runs):
            continue
        copies = results.keep(item, runs, kept)
        print(f"{item.id}: kept {len(copies)} files in {kept / item.id}")
        if item.id not in present:
            print(f"{item.id}: {page} has no block <!-- results:{item.id} -->", file=sys.stderr)
            status = 1
    try:
        updated = results.render_page(text, kept)
    except (KeyError, FileNotFoundError) as error:
        raise ConfigError(f"{page}: {error}") from error
    if updated != text:
        page.write_text(updated)
    print(f"{page}: {len(present)} blocks, {'rewritten' if updated != text else 'unchanged'}")
    return status


def check(page: Path, kept: Path) -> int:
    """0 when ``page``'s blocks equal their rendering from ``kept``, else 1 (naming them)."""
    text = page.read_text()
    try:
        expected = results.render_page(text, kept)
    except (KeyError, FileNotFoundError) as error:
        raise ConfigError(f"{page}: {error}") from error
    if expected == text:
        print(f"{page}: every block equals its rendering from {kept}")
        return 0
    stale = [name for name, ours, theirs in zip(
        results.blocks(text), results.BLOCK.finditer(text), results.BLOCK.finditer(expected),
        strict=True) if ours["body"] != theirs["body"]]
    print(f"{page}: blocks differ from their files in {kept}: {', '.join(stale)}",
          file=sys.stderr)
    return 1
