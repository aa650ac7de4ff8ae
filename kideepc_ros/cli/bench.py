"""``kideepc bench``: solve-time benchmark of every method x solver on the paper's problem.

Each combination runs the same closed loop (collection, then ``--steps`` tracking steps) in
this one process, one after another, so the figures are comparable within the run. Reported
per step: the solver call (linearisation + QP, or the IPOPT solve), the QP alone, and the
whole controller step (buffer update, parameter packing, solve, plan extraction), each as
median / p99 / max; the tracking error; and every solver's ratio to IPOPT for the same method.
Build time is reported separately. Timings are wall-clock on a shared machine: compare the
ratios and medians of one run, not absolute numbers across runs.

``--sweep NAME=V1,V2,...`` (repeatable) runs every combination for the cross product of the
swept controller parameters and ``--forms reduced,full`` for each Hankel form; with
``data_length`` swept it fits the growth exponent of the step median in T and plots the cost
against T (``sweep.png``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..core.config import ConfigError, ControllerSettings, choices
from ..core.experiment import run_closed_loop
from ..core.metrics import summarize, timing_ms
from ..core.params import load_controller_settings, load_sim_settings
from ..report.comparison import json_safe
from ..report.environment import machine_info
from ..report.markdown import table
from .common import (
    HelpFormatter,
    no_progress,
    non_negative_float,
    plain,
    positive_float,
    positive_int,
)

# OSQP is left out of the defaults: at the paper's weights the full form's condensed Hessian is
# too ill-conditioned for it (docs/methods.md, Solvers); ask for it with --solvers rti/osqp.
DEFAULT_PAIRS = (("kideepc", "rti/daqp"), ("kideepc", "rti/qpoases"), ("kideepc", "ipopt"),
                 ("deepc", "rti/daqp"), ("deepc", "rti/qpoases"), ("nmpc", "rti/daqp"),
                 ("nmpc", "ipopt"))
SOLVERS = ("rti/daqp", "rti/qpoases", "rti/osqp", "ipopt")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``bench``."""
    parser = subparsers.add_parser("bench", help="solve-time benchmark (method x solver)",
                                   description=plain(__doc__), formatter_class=HelpFormatter)
    parser.add_argument("--steps", type=positive_int, default=5000,
                        help="tracking steps per run")
    parser.add_argument("--methods", nargs="+", choices=choices(ControllerSettings, "method"),
                        help="methods (with --solvers: their cross product; default: "
                        + ", ".join(f"{m}:{s}" for m, s in DEFAULT_PAIRS) + ")")
    parser.add_argument("--solvers", nargs="+", choices=SOLVERS, help="solvers")
    parser.add_argument("--ipopt-time-limit", type=positive_float, default=1.0, metavar="S",
                        help="IPOPT wall-time cap per step (s); generous so that it "
                        "converges and serves as the reference")
    parser.add_argument("--config", type=Path, help="controller params YAML")
    parser.add_argument("--out", type=Path, default=Path("runs/bench"), help="output directory")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--sweep", action="append", default=[], metavar="NAME=V1,V2,...",
                        help="sweep a controller parameter (repeatable: the cross product "
                        "of all sweeps), e.g. --sweep data_length=150,300,600,1200 --sweep "
                        "horizon=30,60; invalid combinations are skipped and listed. Writes "
                        "sweep.png and the fitted growth exponent of the tick median in T")
    parser.add_argument("--pace", type=non_negative_float, default=0.0, metavar="S",
                        help="wall seconds from one step's start to the next, idle in "
                        "between as under a node's timer (e.g. 0.05: 20 Hz); default 0: "
                        "back to back. On a machine whose cores idle between ticks the "
                        "paced step is the node's offline counterpart")
    parser.add_argument("--pace-wait", choices=("sleep", "spin"), default="sleep",
                        help="how the time between paced steps passes: sleep (the core "
                        "may idle, as under a timer) or spin (a busy wait, the core never "
                        "idles); default sleep")
    parser.add_argument("--forms", default="reduced", metavar="F1,F2",
                        help="hankel_form(s) to run, comma-separated: reduced, full "
                        "(default reduced; NMPC has a single form)")
    parser.set_defaults(func=run)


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


def _parse_sweeps(specs: list[str]) -> dict[str, list]:
    sweeps: dict[str, list] = {}
    for spec in specs:
        name, sep, values = spec.partition("=")
        if not sep or not values:
            raise ConfigError(f"--sweep '{spec}': expected NAME=V1,V2,...")
        parsed = []
        for text in values.split(","):
            try:
                value = int(text)
            except ValueError:
                try:
                    value = float(text)
                except ValueError:
                    value = text
            parsed.append(value)
        sweeps[name.strip()] = parsed
    return sweeps


def _points(sweeps: dict[str, list]) -> list[dict]:
    points = [{}]
    for name, values in sweeps.items():
        points = [{**point, name: value} for point in points for value in values]
    return points


def run(args: argparse.Namespace) -> int:
    """Run the benchmark and write ``bench.json`` and ``bench.md`` (and, with ``--sweep``,
    ``sweep.png``)."""
    skipped: list[dict] = []
    # A ConfigError here ends the command with status 2 (kideepc_ros.cli.main).
    pairs = _pairs(args)
    sweeps = _parse_sweeps(args.sweep)
    forms = [f.strip() for f in args.forms.split(",") if f.strip()]
    for form in forms:
        if form not in ("reduced", "full"):
            raise ConfigError(f"--forms: unknown hankel_form '{form}' (reduced, full)")
    settings = {}
    for pair in pairs:
        for form in forms if pair[0] != "nmpc" else forms[:1]:
            for point in _points(sweeps):
                overrides = {**_overrides(*pair, args.ipopt_time_limit), **point}
                if pair[0] != "nmpc":
                    overrides["hankel_form"] = form
                key = (*pair, form if pair[0] != "nmpc" else "-", tuple(point.items()))
                try:
                    settings[key] = load_controller_settings(args.config, overrides)
                except ConfigError as error:
                    if not sweeps or "unknown parameter" in str(error):
                        raise
                    skipped.append({"method": pair[0], "solver": pair[1], "form": form,
                                    **point, "reason": str(error)})
    plant = load_sim_settings()
    runs = []
    for (method, solver, form, point), config in settings.items():
        label = " ".join([method, solver, form] + [f"{k}={v}" for k, v in point])
        with tqdm(total=args.steps, desc=label,
                  unit="step", disable=no_progress(args), leave=False) as bar:
            trace = run_closed_loop(config, plant, args.steps, progress=bar.update,
                                    pace=args.pace, pace_wait=args.pace_wait)
        metrics = summarize(trace)
        tracked = trace.tracking()
        runs.append({
            "method": method, "solver": solver, "form": form, "sweep": dict(point),
            "data_length": config.data_length, "horizon": config.horizon,
            "steps": metrics["steps"],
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
                          and r["solver"] == "ipopt" and r["form"] == entry["form"]
                          and r["sweep"] == entry["sweep"]), None)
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
    report = {"machine": machine_info(), "steps": args.steps, "pace_s": args.pace,
              "pace_wait": args.pace_wait if args.pace else None, "runs": runs}
    if sweeps:
        report["sweeps"] = sweeps
        report["skipped"] = skipped
        report["growth"] = growth_exponents(runs)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(json_safe(report), indent=2) + "\n")
    table = markdown(report)
    (args.out / "bench.md").write_text(table)
    print(table)
    if sweeps and "data_length" in sweeps:
        plot_sweep(report, args.out / "sweep.png")
        print(f"written: {args.out / 'sweep.png'}")
    print(f"written: {args.out / 'bench.json'}")
    return 0


def _group_key(run: dict) -> tuple:
    others = tuple((k, v) for k, v in run["sweep"].items() if k != "data_length")
    return (run["method"], run["solver"], run["form"], others)


def growth_exponents(runs: list[dict]) -> list[dict]:
    """Least-squares slope of log(tick median) against log(T) for every group of runs
    that differ only in ``data_length``: tick ~ T^exponent."""
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault(_group_key(r), []).append(r)
    result = []
    for (method, solver, form, others), members in groups.items():
        lengths = np.array([m["data_length"] for m in members], dtype=float)
        medians = np.array([m["work_ms"]["median"] for m in members], dtype=float)
        if np.unique(lengths).size < 2:
            continue
        slope = float(np.polyfit(np.log(lengths), np.log(medians), 1)[0])
        order = np.argsort(lengths)
        result.append({"method": method, "solver": solver, "form": form,
                       "fixed": dict(others), "exponent": slope,
                       "data_lengths": lengths[order].tolist(),
                       "work_median_ms": medians[order].tolist(),
                       "ratio_largest_to_smallest": float(medians[order][-1]
                                                          / medians[order][0])})
    return result


def plot_sweep(report: dict, path: Path) -> None:
    """Tick (work) median and p99 against T, one line per group, log-log."""
    import matplotlib  # only needed with --sweep

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(7.0, 4.5))
    groups: dict[tuple, list[dict]] = {}
    for r in report["runs"]:
        groups.setdefault(_group_key(r), []).append(r)
    exponents = {(g["method"], g["solver"], g["form"], tuple(g["fixed"].items())):
                 g["exponent"] for g in report.get("growth", [])}
    for key, members in groups.items():
        members = sorted(members, key=lambda m: m["data_length"])
        lengths = [m["data_length"] for m in members]
        label = " ".join([key[0], key[1], key[2]] + [f"{k}={v}" for k, v in key[3]])
        if key in exponents:
            label += f" (T^{exponents[key]:.2f})"
        line, = axis.plot(lengths, [m["work_ms"]["median"] for m in members], "o-",
                          label=label)
        axis.plot(lengths, [m["work_ms"]["p99"] for m in members], "x:",
                  color=line.get_color())
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.set_xlabel("data window T [samples]")
    axis.set_ylabel("whole controller step [ms] (o median, x p99)")
    axis.set_title(f"Tick cost against T ({report['steps']} tracking steps a point)")
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def markdown(report: dict) -> str:
    """The benchmark as a markdown table (times in ms: median / p99 / max)."""
    machine = report["machine"]
    versions, blas = machine["versions"], machine["blas"]
    lines = [f"Machine: {machine['cores']} cores, {machine['cpu_model']}; Python "
             f"{machine['python']}, CasADi {versions['casadi']}, numpy {versions['numpy']}, "
             f"{blas.get('name')} {blas.get('version')} (kernel {blas.get('core')}, "
             f"{blas.get('threads')} thread(s)). {report['steps']} tracking steps a run"
             + (f", a step every {report['pace_s']:g} s ("
                + ("a busy wait" if report.get("pace_wait") == "spin" else "idle")
                + " between)" if report.get("pace_s") else "")
             + "; times in ms as median / p99 / max.", ""]

    def fmt(t: dict) -> str:
        return f"{t['median']:.2f} / {t['p99']:.2f} / {t['max']:.1f}"

    rows = []
    for r in report["runs"]:
        versus = r.get("vs_ipopt")
        sweep = ", ".join(f"{k}={v}" for k, v in r.get("sweep", {}).items()) or "–"
        rows.append([
            r["method"], r["solver"], r.get("form", "-"), sweep, f"{r['build_s']:.2f}",
            fmt(r["solve_ms"]), fmt(r["qp_ms"]), fmt(r["work_ms"]),
            str(r["steps_over_period"]), f"{r['mean_error_m']:.4f}", str(r["solver_failures"]),
            *((f"{versus['work_median_speedup']:.1f}x",
               f"{100 * versus['error_relative_difference']:.1f} %") if versus else ("–", "–"))])
    lines += table(["method", "solver", "form", "sweep", "build [s]", "solve [ms]", "QP [ms]",
                    "whole step [ms]", "steps > Ts", "mean error [m]", "failures",
                    "speed-up vs IPOPT (step median)", "error vs IPOPT"], rows,
                   "llllrlllrrrrr")
    if report.get("growth"):
        lines += ["", "Growth of the whole-step median with T (least-squares fit of "
                  "log median against log T):", ""]
        lines += table(
            ["method", "solver", "form", "fixed", "T", "step median [ms]", "exponent",
             "largest / smallest T"],
            ([g["method"], g["solver"], g["form"],
              ", ".join(f"{k}={v}" for k, v in g["fixed"].items()) or "–",
              ", ".join(str(int(t)) for t in g["data_lengths"]),
              ", ".join(f"{m:.2f}" for m in g["work_median_ms"]),
              f"{g['exponent']:.2f}", f"{g['ratio_largest_to_smallest']:.2f}x"]
             for g in report["growth"]), "llllllrr")
    for s in report.get("skipped", []):
        lines.append(f"\nskipped {s['method']} {s['solver']} {s['form']} "
                     + ", ".join(f"{k}={v}" for k, v in s.items()
                                 if k not in ("method", "solver", "form", "reason"))
                     + f": {s['reason']}")
    return "\n".join(lines) + "\n"
