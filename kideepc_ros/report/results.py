"""The tables of ``docs/results.md``, each rendered from the files of the command that measures it.

An :class:`Entry` names the ``kideepc`` command lines that measure a result (each into
``RUNS/<id>/<part>``), the small files of theirs the table is read from (kept next to the page
in ``docs/results/<id>/``, so that the page can be checked against them) and the function
that renders its Markdown. ``kideepc results`` runs the commands, keeps the files and replaces
each block between ``<!-- results:<id> -->`` and ``<!-- /results -->`` in the page with the
rendering; ``run.json`` (written by the runner beside the parts) records each command, when
it ran, how long, the load average around it and the machine.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .comparison import PAPER
from .markdown import table

RUN_FILE = "run.json"
"""The runner's record of an entry's commands, in ``RUNS/<id>/``."""

MISSING = "–"

BLOCK = re.compile(r"(<!-- results:(?P<id>[a-z0-9-]+) -->\n)(?P<body>.*?)(<!-- /results -->)",
                   re.DOTALL)
"""A generated block of the page: its start marker, the rendered text, its end marker."""


@dataclass(frozen=True)
class Part:
    """One command of an entry: ``kideepc ARGS --out RUNS/<id>/<name>``.

    Attributes:
        name: the subdirectory it writes into.
        args: the ``kideepc`` arguments, ``--out`` excluded.
        fresh: clear a partial output before running again (False: the command resumes from
            what it left, as ``kideepc sweep`` does from its cells).
    """

    name: str
    args: tuple[str, ...]
    fresh: bool = True


@dataclass(frozen=True)
class Entry:
    """A result of the page: what measures it, what of that is kept, how it is rendered.

    Attributes:
        id: the block's name in the page's markers and the directory of its files.
        parts: the commands that measure it, run in order.
        keep: globs (relative to ``RUNS/<id>``) of the files the rendering reads.
        render: the Markdown lines of the table from a directory laid out as ``RUNS/<id>``.
        ros: the commands start ROS nodes (``kideepc demo``).
    """

    id: str
    parts: tuple[Part, ...]
    keep: tuple[str, ...]
    render: Callable[[Path], list[str]]
    ros: bool = False


def read_json(path: Path) -> Any:
    """The JSON document at ``path``."""
    return json.loads(Path(path).read_text())


def number(value: Any, fmt: str = "{:.4f}") -> str:
    """``value`` formatted, or '–' when it is missing or not finite."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return MISSING
    return fmt.format(value)


def timing(record: Mapping[str, float] | None, keys: Sequence[str] = ("median", "p99"),
           fmt: str = "{:.2f}") -> str:
    """A :func:`~kideepc_ros.core.metrics.timing_ms` record as ``median / p99`` (ms)."""
    if not record:
        return MISSING
    return " / ".join(number(record.get(key), fmt) for key in keys)


def command_line(args: Sequence[str], out: str) -> str:
    """The command a part ran, as typed: ``kideepc ARGS --out OUT``."""
    words = ["kideepc", *args, "--out", out]
    return " ".join(w if re.fullmatch(r"[\w./:=,+-]+", w) else f"'{w}'" for w in words)


# -- the tables ----------------------------------------------------------------------------

def paper_study(root: Path) -> list[str]:
    """``kideepc experiment --method all``: each method's figures beside the paper's."""
    runs = {m: read_json(root / "experiment" / m / "metrics.json")
            for m in ("kideepc", "deepc", "nmpc")}
    paper = [PAPER["paper: KiDeePC"], PAPER["paper: DeePC"]]

    def line(label: str, cell: Callable[[dict], str], paper_key: str | None = None) -> list[str]:
        cited = [number(p.get(paper_key), "{}") if paper_key else MISSING for p in paper]
        return [label, *(cell(r) for r in runs.values()), *cited]

    rows = [
        line("tracking steps", lambda r: str(r["steps"]), "steps"),
        line("mean Euclidean error [m]", lambda r: number(r["mean_error_m"]), "mean_error_m"),
        line("max error [m]", lambda r: number(r["max_error_m"])),
        line("solver failures", lambda r: str(r["solver_failures"]), "solver_failures"),
        line("mean abs Δu (chattering)", lambda r: number(r["mean_abs_du"])),
        line("solve / whole tick median [ms]",
             lambda r: f"{number(r['solve_ms']['median'], '{:.2f}')} / "
                       f"{number(r['work_ms']['median'], '{:.2f}')}"),
    ]
    return table(["", "KiDeePC", "DeePC", "NMPC (nominal = true model here)",
                  "paper: KiDeePC", "paper: DeePC"], rows, "lrrrrr")


def _level(pose: float, twist: float) -> str:
    if pose == 0.0 and twist == 0.0:
        return "none"
    return f"{pose:g} m / {twist:g} m/s"


def noisy_odometry(root: Path) -> list[str]:
    """``kideepc sweep``: per noise level, KiDeePC over the seeds against the NMPC."""
    report = read_json(root / "sweep" / "sweep.json")
    cells: dict[tuple[float, float], dict[str, dict]] = {}
    for entry in report["table"]:
        cells.setdefault((entry["pose_std"], entry["twist_std"]), {})[entry["method"]] = entry
    rows = []
    for (pose, twist), methods in cells.items():
        ours, bound = methods.get("kideepc"), methods.get("nmpc")
        if ours is None:
            continue
        spread = (f" ({ours['std_error_m']:.4f}, {ours['worst_seed_error_m']:.4f})"
                  if ours["runs"] > 1 else "")
        failures = sum(m["solver_failures"] for m in methods.values())
        rows.append([_level(pose, twist), f"{ours['mean_error_m']:.4f}{spread}",
                     number(bound["mean_error_m"]) if bound else MISSING,
                     number(ours["vs_nmpc"], "{:.2f}×"), str(failures)])
    return table([f"noise std (pose / twist), {report['seeds']} seeds",
                  "KiDeePC mean error [m] (spread, worst seed)", "NMPC (nominal = true model)"
                  " [m]", "KiDeePC / NMPC", "failures (both)"], rows, "lrrrr")


def solver_benchmark(root: Path) -> list[str]:
    """``kideepc bench``: every method × solver, one after another in one process."""
    report = read_json(root / "bench" / "bench.json")
    rows = []
    for r in report["runs"]:
        versus = r.get("vs_ipopt")
        rows.append([r["method"], r["solver"], number(r["build_s"], "{:.2f}"),
                     timing(r["solve_ms"]), timing(r["work_ms"], ("median", "p99", "max")),
                     str(r["steps_over_period"]), number(r["mean_error_m"]),
                     str(r["solver_failures"]),
                     number(versus["work_median_speedup"], "{:.1f}×") if versus else MISSING])
    period = next((r["period_ms"] for r in report["runs"]), math.nan)
    return table(["method", "solver", "build [s]", "solve median / p99 [ms]",
                  "whole tick median / p99 / max [ms]", f"ticks > {period:g} ms",
                  "mean error [m]",
                  "failures", "vs IPOPT (tick median)"], rows, "lllllrrrr")


def _benches(root: Path) -> list[dict[str, Any]]:
    """The ``bench.json`` of every part under ``root``, by part name."""
    return [read_json(path) for path in sorted(root.glob("*/bench.json"))]


def data_window(root: Path) -> list[str]:
    """``kideepc bench --sweep data_length=...``: the tick against T, per horizon and form,
    and the two forms' errors (from every part's ``bench.json``)."""
    benches = _benches(root)
    runs = [r for report in benches for r in report["runs"]]
    growth = [g for report in benches for g in report.get("growth", [])]
    lengths = sorted({r["data_length"] for r in runs})
    groups = sorted({(r["form"], r["horizon"]) for r in runs},
                    key=lambda g: (g[0] != "reduced", g[1]))

    def run(form: str, horizon: int, length: int) -> dict | None:
        return next((r for r in runs if r["form"] == form and r["horizon"] == horizon
                     and r["data_length"] == length), None)

    rows = []
    for form, horizon in groups:
        cells = [timing(r["work_ms"]) if (r := run(form, horizon, t)) else MISSING
                 for t in lengths]
        fit = next((g for g in growth if g["form"] == form
                    and g["fixed"].get("horizon", horizon) == horizon), None)
        rows.append([f"{horizon} ({form})", *cells,
                     f"{fit['exponent']:.2f} ({fit['ratio_largest_to_smallest']:.2f}× from "
                     f"{fit['data_lengths'][0]:g} to {fit['data_lengths'][-1]:g})"
                     if fit else MISSING])
    if len({form for form, _ in groups}) > 1:
        horizon = min(h for f, h in groups if f == "full")
        pairs = [(run("reduced", horizon, t), run("full", horizon, t)) for t in lengths]
        cells = [f"{a['mean_error_m']:.5f} / {b['mean_error_m']:.5f}" if a and b else MISSING
                 for a, b in pairs]
        gaps = [abs(b["mean_error_m"] - a["mean_error_m"]) / a["mean_error_m"]
                for a, b in pairs if a and b]
        rows.append([f"mean error, reduced / full [m] (N = {horizon})", *cells,
                     f"within {100 * max(gaps):.1f} %" if gaps else MISSING])
    return table(["N (form)", *(f"T = {t}" for t in lengths), "growth exponent in T"], rows,
                 "l" + "l" * len(lengths) + "r")


def _skipped(root: Path) -> list[tuple[int, int]]:
    """(T, N) points a data-window sweep skipped as invalid."""
    return sorted({(s["data_length"], s["horizon"]) for report in _benches(root)
                   for s in report.get("skipped", [])})


def other_cases(root: Path) -> list[str]:
    """``kideepc experiment --method all`` on a reference with a stop and on a plant whose lags
    change mid-run: each method's error, and around the change its recovery."""
    cases = (("stop", "a 15 s stop at 40 s"), ("plant-change", "lags ×2 at 60 s"))
    rows = []
    for part, label in cases:
        for method in ("kideepc", "deepc", "nmpc"):
            path = root / part / method / "metrics.json"
            if not path.exists():
                continue
            r = read_json(path)
            change = r.get("plant_change") or {}
            rows.append([label, method, str(r["steps"]), number(r["mean_error_m"]),
                         number(r["max_error_m"]), str(r["solver_failures"]),
                         number(change.get("before_m")), number(change.get("peak_m")),
                         number(change.get("recovered_after_s"), "{:.1f}")])
    return table(["case", "method", "steps", "mean error [m]", "max [m]", "failures",
                  "5 s before the change [m]", "worst 5 s mean after [m]",
                  "back within 2× after [s]"], rows, "llrrrrrrr")


def demo(root: Path) -> list[str]:
    """``kideepc demo``, one robot, on the sim clock and on the wall clock."""
    rows = []
    for part, label in (("sim", "sim clock"), ("wall", "wall clock")):
        path = root / part / "demo.json"
        if not path.exists():
            continue
        r = read_json(path)
        m = r["metrics"]
        rows.append([f"{label}, {r['duration_s']:g} s of ROS time in {r['wall_time_s']:.1f} s "
                     "wall", number(m["mean_error_m"]), number(m["max_error_m"]),
                     number(r.get("baseline_mean_error_m")), str(r["failures"]),
                     str(r["deadline_misses"]),
                     str(m["off_grid"]), f"{r['ticks']} / {r['ticks_expected']}",
                     timing(r["jitter_ms"], ("p99", "max"), "{:.0f}"),
                     timing(r["work_ms"]), r.get("verdict", "?")])
    return table(["run", "mean error [m]", "max [m]", "lock-stepped [m]", "failures",
                  "deadline misses", "ticks off the grid", "ticks received / expected",
                  "tick lateness p99 / max [ms]", "tick work median / p99 [ms]", "verdict"],
                 rows, "lrrrrrrllll")


ENTRIES: tuple[Entry, ...] = (
    Entry("paper-study",
          (Part("experiment", ("experiment", "--method", "all", "--steps", "5000")),),
          ("experiment/*/metrics.json",), paper_study),
    Entry("noisy-odometry",
          (Part("sweep", ("sweep", "--steps", "5000", "--seeds", "5"), fresh=False),),
          ("sweep/sweep.json",), noisy_odometry),
    Entry("data-window",
          (Part("reduced", ("bench", "--steps", "400", "--methods", "kideepc", "--solvers",
                            "rti/daqp", "--sweep", "data_length=150,300,600,1200", "--sweep",
                            "horizon=30,60")),
           Part("full", ("bench", "--steps", "400", "--methods", "kideepc", "--solvers",
                         "rti/daqp", "--sweep", "data_length=150,300,600,1200", "--forms",
                         "full"))),
          ("reduced/bench.json", "full/bench.json"), data_window),
    Entry("solver-benchmark", (Part("bench", ("bench", "--steps", "2000")),),
          ("bench/bench.json",), solver_benchmark),
    Entry("other-cases",
          (Part("stop", ("experiment", "--method", "all", "--steps", "2000", "--set",
                         "reference_stop=[40,15]")),
           Part("plant-change", ("experiment", "--method", "all", "--steps", "3000",
                                 "--plant-change", "60:0.6:0.4"))),
          ("stop/*/metrics.json", "plant-change/*/metrics.json"), other_cases),
    Entry("demo",
          (Part("sim", ("demo",)),
           Part("wall", ("demo", "--clock", "wall", "--duration", "120"))),
          ("sim/demo.json", "wall/demo.json"), demo, ros=True),
)
"""Every generated table of the page, in the order ``--measure`` runs them."""


def entry(name: str) -> Entry:
    """The entry called ``name``; KeyError naming the known ones otherwise."""
    for candidate in ENTRIES:
        if candidate.id == name:
            return candidate
    raise KeyError(f"no result entry {name!r}; known: {', '.join(e.id for e in ENTRIES)}")


# -- the record of a run and the block around a table ---------------------------------------

def _load(values: Sequence[float] | None) -> str:
    return " / ".join(f"{v:.2f}" for v in values) if values else MISSING


def machine_line(machine: Mapping[str, Any]) -> str:
    """The machine a run recorded (:func:`~kideepc_ros.report.environment.machine_info`) in
    one sentence."""
    versions, blas = machine.get("versions", {}), machine.get("blas", {})
    flags = ", ".join(f.upper().replace("AVX512F", "AVX-512") for f in machine.get("cpu_flags",
                                                                                   []))
    return (f"{machine.get('cores')} cores ({machine.get('cpu_model')}; {flags or 'no AVX'}), "
            f"{blas.get('name')} {blas.get('version')} with its {blas.get('core')} kernel and "
            f"{blas.get('threads')} BLAS thread(s), Python {machine.get('python')}, CasADi "
            f"{versions.get('casadi')}, numpy {versions.get('numpy')}, rclpy "
            f"{versions.get('ros-jazzy-rclpy')}; {machine.get('platform')}")


def provenance(record: Mapping[str, Any]) -> list[str]:
    """The lines under a table: each command as run, when, how long and under which load."""
    lines = []
    for part in record["parts"]:
        others = part.get("others_cores")
        lines.append(
            f"- `{part['command']}`: {part['started'][:16].replace('T', ' ')} UTC, "
            f"{part['wall_s']:.0f} s wall, exit {part['exit_code']}; load average "
            f"(1 / 5 / 15 min) {_load(part['load_before'])} before, "
            f"{_load(part['load_after'])} after"
            + (f"; other processes kept {others:.1f} of the {record['machine']['cores']} "
               "cores busy on average" if others is not None else ""))
    return [f"Measured by kideepc {record['version']}"
            + (f" (commit {record['commit']})" if record.get("commit") else "") + ":", "",
            *lines]


def render(item: Entry, root: Path) -> str:
    """The block of ``item`` rendered from ``root`` (laid out as ``RUNS/<id>``): the table,
    then the commands and load of ``run.json`` when present."""
    lines = item.render(root)
    if item.id == "data-window" and (skipped := _skipped(root)):
        lines += ["", "Skipped as invalid (T, N): " + ", ".join(f"({t}, {n})"
                                                              for t, n in skipped) + "."]
    if (root / RUN_FILE).exists():
        lines += ["", *provenance(read_json(root / RUN_FILE))]
    return "\n".join(lines) + "\n"


def _machine(root: Path) -> dict[str, Any] | None:
    """The machine recorded under ``root``: a ``run.json``'s, else a ``metrics.json``'s
    (``environment``) or a ``bench.json``'s (``machine``)."""
    for path in sorted(root.glob(f"*/{RUN_FILE}")):
        return read_json(path)["machine"]
    for path in sorted(root.rglob("*.json")):
        document = read_json(path)
        if isinstance(document, dict):
            found = document.get("environment") or document.get("machine")
            if isinstance(found, dict) and "cores" in found:
                return found
    return None


def render_machine(root: Path) -> str:
    """The block ``machine``: the machine the kept runs under ``root`` recorded."""
    machine = _machine(root)
    if machine is None:
        raise FileNotFoundError(f"no recorded machine under {root}")
    return f"Measured on {machine_line(machine)}.\n"


def blocks(text: str) -> list[str]:
    """The ids of the page's generated blocks, in order."""
    return [match["id"] for match in BLOCK.finditer(text)]


def render_page(text: str, kept: Path) -> str:
    """``text`` with every generated block replaced by its rendering from ``kept``
    (``docs/results``: one directory an entry). A block whose id is no entry (nor
    ``machine``) raises KeyError."""
    def replace(match: re.Match) -> str:
        name = match["id"]
        body = render_machine(kept) if name == "machine" else render(entry(name), kept / name)
        return f"{match.group(1)}{body}{match.group(4)}"

    return BLOCK.sub(replace, text)


def keep(item: Entry, runs: Path, kept: Path) -> list[Path]:
    """Copy the files ``item``'s table is read from (and ``run.json``) from ``runs/<id>`` to
    ``kept/<id>``, replacing what was kept before; the copies' paths."""
    source, target = runs / item.id, kept / item.id
    files = sorted({path for pattern in (RUN_FILE, *item.keep) for path in source.glob(pattern)})
    if not files:
        raise FileNotFoundError(f"{source}: no files of {item.id} (measure it first)")
    if target.exists():
        shutil.rmtree(target)
    copies = []
    for path in files:
        copy = target / path.relative_to(source)
        copy.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, copy)
        copies.append(copy)
    return copies


def measured(item: Entry, runs: Path) -> bool:
    """Every file ``item`` renders from exists under ``runs/<id>``."""
    return all(any((runs / item.id).glob(pattern)) for pattern in item.keep)


def select(names: Iterable[str] | None) -> list[Entry]:
    """The entries named (all when None), in the order of :data:`ENTRIES`."""
    if names is None:
        return list(ENTRIES)
    wanted = {entry(name).id for name in names}
    return [e for e in ENTRIES if e.id in wanted]
