"""``kideepc bench``: solve-time benchmark of every method x solver on the paper's problem.

Each combination runs the same closed loop (collection, then ``--steps`` tracking steps) in
this one process, one after another, so the figures are comparable within the run. Reported
per step: the solver call (linearisation + QP, or the IPOPT solve), the QP alone, and the
whole controller step (buffer update, parameter packing, solve, plan extraction), each as
median / p99 / max; the tracking error; and every solver's ratio to IPOPT for the same method.
Build time is reported separately. Timings are wall-clock on a shared machine: compare the
ratios and medians of one run, not absolute numbers across runs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from importlib import metadata
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..core.config import ConfigError, load_controller_settings, load_sim_settings
from ..core.experiment import run_closed_loop
from ..core.metrics import summarize, timing_ms
from ..report.comparison import json_safe

# OSQP is left out of the defaults: at the paper's weights the condensed Hessian's condition
# number is about 1e14 and OSQP failed half the steps at 50 ms each (measured); ask for it
# with --solvers rti/osqp.
DEFAULT_PAIRS = (("kideepc", "rti/daqp"), ("kideepc", "rti/qpoases"), ("kideepc", "ipopt"),
                 ("deepc", "rti/daqp"), ("deepc", "rti/qpoases"), ("nmpc", "rti/daqp"),
                 ("nmpc", "ipopt"))
SOLVERS = ("rti/daqp", "rti/qpoases", "rti/osqp", "ipopt")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``bench``."""
    parser = subparsers.add_parser("bench", help="solve-time benchmark (method x solver)",
                                   description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000, help="tracking steps per run")
    parser.add_argument("--methods", nargs="+", choices=("kideepc", "deepc", "nmpc"),
                        help="methods (with --solvers: their cross product; default: "
                        + ", ".join(f"{m}:{s}" for m, s in DEFAULT_PAIRS) + ")")
    parser.add_argument("--solvers", nargs="+", choices=SOLVERS, help="solvers")
    parser.add_argument("--ipopt-time-limit", type=float, default=1.0, metavar="S",
                        help="IPOPT wall-time cap per step (s); generous so that it "
                        "converges and serves as the reference (default 1.0)")
    parser.add_argument("--config", type=Path, help="controller params YAML")
    parser.add_argument("--out", type=Path, default=Path("runs/bench"))
    parser.add_argument("--no-progress", action="store_true")
    parser.set_defaults(func=run)


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict:
    """Cores, CPU model, Python and library versions, BLAS threads."""
    versions = {}
    for package in ("casadi", "numpy"):
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = "not installed"
    return {"cores": os.cpu_count(), "cpu_model": _cpu_model(), "python": sys.version.split()[0],
            "platform": platform.platform(), **versions,
            "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default")}


def _pairs(args: argparse.Namespace) -> list[tuple[str, str]]:
    if args.methods is None and args.solvers is None:
        return list(DEFAULT_PAIRS)
    methods = args.methods or ["kideepc"]
    solvers = args.solvers or ["rti/daqp"]
    return [(m, s) for m in methods for s in solvers]


def _overrides(method: str, solver: str, ipopt_time: float) -> dict:
    if solver == "ipopt":
        return {"method": method, "solver": "ipopt", "max_solve_time": ipopt_time}
    return {"method": method, "solver": "rti", "qp_solver": solver.split("/", 1)[1]}


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and write ``bench.json`` and ``bench.md``."""
    try:
        pairs = _pairs(args)
        settings = {pair: load_controller_settings(args.config, _overrides(*pair,
                                                                           args.ipopt_time_limit))
                    for pair in pairs}
        plant = load_sim_settings()
    except ConfigError as error:
        print(f"kideepc bench: {error}", file=sys.stderr)
        return 2
    runs = []
    for (method, solver), config in settings.items():
        with tqdm(total=args.steps, desc=f"{method} {solver}",
                  unit="step", disable=args.no_progress, leave=False) as bar:
            trace = run_closed_loop(config, plant, args.steps, progress=bar.update)
        metrics = summarize(trace)
        tracked = trace.tracking()
        runs.append({
            "method": method, "solver": solver, "steps": metrics["steps"],
            "build_s": trace.build_time, "mean_error_m": metrics["mean_error_m"],
            "solver_failures": metrics["solver_failures"],
            "solve_ms": metrics["solve_ms"], "qp_ms": timing_ms(tracked.column("qp_ms")[:, 0]
                                                                 * 1e-3),
            "work_ms": metrics["work_ms"],
            "period_ms": 1000.0 * config.sample_time,
            "steps_over_period": int(np.sum(tracked.work_time > config.sample_time)),
        })
    for entry in runs:
        reference = next((r for r in runs if r["method"] == entry["method"]
                          and r["solver"] == "ipopt"), None)
        if reference is not None and entry is not reference:
            entry["vs_ipopt"] = {
                "solve_median_speedup": reference["solve_ms"]["median"]
                / entry["solve_ms"]["median"],
                "work_median_speedup": reference["work_ms"]["median"]
                / entry["work_ms"]["median"],
                "error_relative_difference": abs(entry["mean_error_m"]
                                                 - reference["mean_error_m"])
                / reference["mean_error_m"],
            }
    report = {"machine": machine_info(), "steps": args.steps, "runs": runs}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(json_safe(report), indent=2) + "\n")
    table = markdown(report)
    (args.out / "bench.md").write_text(table)
    print(table)
    print(f"written: {args.out / 'bench.json'}")
    return 0


def markdown(report: dict) -> str:
    """The benchmark as a markdown table (times in ms: median / p99 / max)."""
    machine = report["machine"]
    lines = [f"Machine: {machine['cores']} cores, {machine['cpu_model']}; Python "
             f"{machine['python']}, CasADi {machine['casadi']}, numpy {machine['numpy']}, "
             f"BLAS threads {machine['blas_threads']}. {report['steps']} tracking steps a run.",
             "", "| method | solver | build [s] | solve [ms] | QP [ms] | whole step [ms] | "
             "steps > Ts | mean error [m] | failures | speed-up vs IPOPT (step median) | "
             "error vs IPOPT |", "|---|---|---:|---|---|---|---:|---:|---:|---:|---:|"]

    def fmt(t: dict) -> str:
        return f"{t['median']:.2f} / {t['p99']:.2f} / {t['max']:.1f}"

    for r in report["runs"]:
        versus = r.get("vs_ipopt")
        lines.append(
            f"| {r['method']} | {r['solver']} | {r['build_s']:.2f} | {fmt(r['solve_ms'])} | "
            f"{fmt(r['qp_ms'])} | {fmt(r['work_ms'])} | {r['steps_over_period']} | "
            f"{r['mean_error_m']:.4f} | {r['solver_failures']} | "
            + (f"{versus['work_median_speedup']:.1f}x | "
               f"{100 * versus['error_relative_difference']:.1f} % |" if versus else "– | – |"))
    return "\n".join(lines) + "\n"
