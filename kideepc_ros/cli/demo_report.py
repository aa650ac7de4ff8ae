"""``kideepc demo``'s report: the figures from the received tick records, the verdict against
the offline run of the configuration, and the tables it prints."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import Any

from ..core import metrics
from ..core.config import ControllerSettings
from ..core.experiment import run_closed_loop
from ..core.metrics import VERDICT_ERROR_RATIO, summarize, verdict
from ..core.trace import TickRecord, Trace
from ..launch import resources
from ..report.markdown import table
from .demo_commands import demo_sim_settings, fleet_executor, namespaces


def add_process_facts(report: dict[str, Any], args: argparse.Namespace,
                       outcome: dict[str, Any]) -> None:
    """How the nodes ran: ``composition`` and ``resources`` (memory, scheduling)."""
    report["composition"] = getattr(args, "composition", "processes")
    report["fleet_processes"] = (getattr(args, "fleets", 1)
                                 if report["composition"] == "fleet" else 0)
    report["executor"] = fleet_executor(args)
    report["resources"] = outcome.get("resources")
    if report["resources"]:
        report["scheduling"] = report["resources"]["scheduling"]


def process_facts_text(report: dict[str, Any]) -> str:
    """The report's line on the processes (after the table)."""
    facts = report.get("resources")
    count = report.get("fleet_processes", 0)
    where = ("one process per node" if report["composition"] == "processes" else
             "one fleet process" if count == 1 else f"{count} fleet processes")
    if report.get("executor"):
        where += f" ({report['executor']} executor)"
    return f"\n{where}: {resources.text(facts)}" if facts else f"\n{where}"


def robots_report(settings: ControllerSettings, args: argparse.Namespace, duration: float,
                   out: Path, domain_id: int, outcome: dict[str, Any]) -> dict[str, Any]:
    """``demo.json`` of several robots: each robot's figures (as one robot's demo) and the
    totals; the verdict of each against the one offline run of the configuration."""
    robots: dict[str, Any] = {}
    for namespace in namespaces(args.robots):
        node = f"{namespace}/controller"
        codes = {name: code for name, code in outcome["exit_codes"].items()
                 if name.startswith(namespace.strip("/") + "/")}
        report = single_report(settings, args.clock, duration, out, domain_id,
                         {**outcome, "records": outcome["by_node"].get(node, []),
                          "exit_codes": codes})
        judge(report, settings, args)
        robots[namespace] = report
    rows = list(robots.values())
    work_p99 = [r["work_ms"]["p99"] for r in rows]
    errors = [r["mean_error_m"] for r in rows]
    return {
        "method": settings.method, "solver": settings.solver, "clock": args.clock,
        "duration_s": duration, "robots": robots, "robot_count": len(robots),
        "completed": outcome["completed"], "error": outcome["error"], "domain_id": domain_id,
        "wall_time_s": outcome.get("wall_time_s", math.nan),
        "exit_codes": outcome["exit_codes"], "load_processes": args.load,
        "bag": str(out / "bag") if (out / "bag").exists() else None,
        "totals": {
            "mean_error_m": sum(errors) / len(errors) if errors else math.nan,
            "max_mean_error_m": max(errors, default=math.nan),
            "failures": sum(r["failures"] for r in rows),
            "deadline_misses": sum(r["deadline_misses"] for r in rows),
            "stamp_mismatches": sum(r["stamp_mismatches"] for r in rows),
            "stale_odom": sum(r["stale_odom"] for r in rows),
            "work_ms_p99_max": max(work_p99, default=math.nan),
            "ticks": sum(r["ticks"] for r in rows),
            "ticks_expected": sum(r["ticks_expected"] for r in rows),
            "verdicts": [r["verdict"] for r in rows]},
        "logs": str(out / "logs"),
    }


def robots_table(report: dict[str, Any]) -> str:
    head = (f"kideepc demo: {report['robot_count']} robots, {report['method']} "
            f"({report['solver']}), {report['clock']} clock, {report['duration_s']:g} s of ROS "
            f"time in {report['wall_time_s']:.1f} s wall (domain {report['domain_id']})")
    rows = []
    for namespace, r in report["robots"].items():
        w = r["work_ms"]
        rows.append([namespace, f"{r['mean_error_m']:.4f}", str(r["failures"]),
                     str(r["deadline_misses"]), str(r["stamp_mismatches"]),
                     f"{w['median']:.2f} / {w['p99']:.2f} / {w['max']:.2f}",
                     f"{r['ticks']}/{r['ticks_expected']}", r["verdict"]])
    t = report["totals"]
    rows.append(["total", f"{t['mean_error_m']:.4f} (mean; worst {t['max_mean_error_m']:.4f})",
                 str(t["failures"]), str(t["deadline_misses"]), str(t["stamp_mismatches"]),
                 f"p99 worst {t['work_ms_p99_max']:.2f}", f"{t['ticks']}/{t['ticks_expected']}",
                 ""])
    lines = [head, *table(["robot", "mean error [m]", "failures", "deadline misses",
                           "stamp mismatches", "tick work median / p99 / max [ms]", "ticks",
                           "verdict"], rows, "lrrrrlll")]
    codes = ", ".join(f"{k} {v}" for k, v in report["exit_codes"].items())
    lines.append(f"exit codes: {codes}")
    if report["error"]:
        lines.append(f"NOT COMPLETED: {report['error']}")
    lines.append(f"report {Path(report['logs']).parent / 'demo.json'}"
                 + (f"; bag {report['bag']}" if report.get("bag") else ""))
    return "\n".join(lines)


def single_report(settings: ControllerSettings, clock: str, duration: float, out: Path,
            domain_id: int, outcome: dict[str, Any]) -> dict[str, Any]:
    """The figures of ``demo.json``, all from core.metrics over the received tick records."""
    records: list[TickRecord] = outcome["records"]
    active = [r for r in records if r.phase != "stopped"]
    end = active[0].stamp + duration - 0.5 * settings.sample_time if active else math.inf
    trace = Trace([r for r in records if r.stamp < end], method=settings.method)
    summary = metrics.summarize(trace)
    run = trace.records
    last = run[-1] if run else TickRecord()
    expected = metrics.expected_ticks([r.stamp for r in run], settings.sample_time)
    bag = out / "bag"
    return {
        "method": settings.method, "solver": settings.solver, "clock": clock,
        "duration_s": duration, "completed": outcome["completed"], "error": outcome["error"],
        "domain_id": domain_id, "wall_time_s": outcome.get("wall_time_s", math.nan),
        "ticks": len(run), "ticks_expected": expected, "tracking_ticks": summary["steps"],
        "mean_error_m": summary["mean_error_m"], "metrics": summary,
        "failures": last.failures, "solve_ms": summary["solve_ms"],
        "work_ms": summary["work_ms"], "work_cpu_ms": summary["work_cpu_ms"],
        "jitter_ms": summary["jitter_ms"],
        "work_ms_all_ticks": metrics.timing_ms(trace.work_time),
        "deadline_misses": last.deadline_misses, "stamp_mismatches": last.stamp_mismatches,
        "stale_odom": last.stale_odom, "pe_rank": [last.pe_rank, last.pe_required],
        "exit_codes": outcome["exit_codes"],
        "bag": str(bag) if bag.exists() else None, "logs": str(out / "logs"),
    }


def judge(report: dict[str, Any], settings: ControllerSettings,
           args: argparse.Namespace) -> None:
    """The run's verdict: against the offline (lock-stepped) run of the same configuration
    and tracking steps, computed now that the ROS run is over (it equals the sim-clock ROS
    run, tested), and on the run's health counters."""
    baseline = None
    steps = report["tracking_ticks"]
    if steps:
        offline = run_closed_loop(settings, demo_sim_settings(args), steps)
        # On the odometry, as the ROS run's error is: with odometry noise the true-position
        # error offline is the smaller figure, and the ratio would blame the noise.
        baseline = summarize(dataclasses.replace(offline, truth=None))["mean_error_m"]
    report["baseline_mean_error_m"] = baseline
    report["verdict"], report["verdict_reasons"] = verdict(report["metrics"], baseline)


def single_table(report: dict[str, Any]) -> str:
    def ms(timing: dict[str, float]) -> str:
        return f"median {timing['median']:.2f} ms, p99 {timing['p99']:.2f} ms, " \
               f"max {timing['max']:.2f} ms"

    m = report["metrics"]
    codes = ", ".join(f"{k} {v}" for k, v in report["exit_codes"].items())
    lines = [
        f"kideepc demo: {report['method']} ({report['solver']}), {report['clock']} clock, "
        f"{report['duration_s']:g} s of ROS time in {report['wall_time_s']:.1f} s wall "
        f"(domain {report['domain_id']})",
        f"  mean error        {m['mean_error_m']:.4f} m (rms {m['rms_error_m']:.4f}, max "
        f"{m['max_error_m']:.4f}) over {report['tracking_ticks']} tracking ticks",
        f"  solver failures   {report['failures']}",
        f"  solve time        {ms(report['solve_ms'])}",
        f"  tick work         {ms(report['work_ms'])} (tracking ticks)",
        f"    of it on the CPU {ms(report['work_cpu_ms'])}",
        f"  after the tick    {ms(m['housekeeping_ms'])} on "
        f"{m['housekeeping_ticks']} ticks (basis refreshes, PE rank; the command out)",
        f"  deadline misses   {report['deadline_misses']}",
        f"  stamp mismatches  {report['stamp_mismatches']}",
        f"  off the tick grid {report['metrics']['off_grid']} (kept out of the data window)",
        f"  ticks             {report['ticks']} received of {report['ticks_expected']}, "
        f"{report['stale_odom']} stopped on stale odometry",
        f"  exit codes        {codes}",
    ]
    if report["error"]:
        lines.append(f"  NOT COMPLETED     {report['error']}")
    baseline = report.get("baseline_mean_error_m")
    reasons = "; ".join(report.get("verdict_reasons", [])) or (
        f"within {VERDICT_ERROR_RATIO:g}x the lock-stepped {baseline:.4f} m, few gaps"
        if baseline is not None else "")
    lines.append(f"  verdict           {report.get('verdict', '?')}: {reasons}")
    lines.append(f"  report            {Path(report['logs']).parent / 'demo.json'}"
                 + (f"; bag {report['bag']}" if report["bag"] else ""))
    if report["bag"] and report["tracking_ticks"]:
        # The bag may hold a tick or two more: those the controller ran between the end of
        # the run and its stop. Its first tracking ticks are the report's.
        lines.append(f"  from the bag      kideepc analyze {report['bag']} --steps "
                     f"{report['tracking_ticks']}")
    return "\n".join(lines)
