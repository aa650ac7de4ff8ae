"""What the children of a run use: resident memory and scheduling policy, read from ``/proc``.

``kideepc demo`` samples its children once, when the run has lasted its duration (before they
are stopped), and reports the memory per child, in total and per robot, and the scheduling
each node process ran under. Linux only; elsewhere (or for a process that has exited) the
figures are None.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

KIB = 1024
"""Bytes per kB as ``/proc`` counts them."""


def _status_kib(pid: int, field: str) -> int | None:
    """A ``kB`` field of ``/proc/<pid>/status`` (e.g. ``VmRSS``)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def _pss_kib(pid: int) -> int | None:
    """Proportional set size (kB): resident memory with each shared page divided among the
    processes that map it (``/proc/<pid>/smaps_rollup``); sums to the memory really used."""
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def scheduling(pid: int) -> str | None:
    """The scheduling policy of process ``pid``'s main thread: ``SCHED_FIFO 50``,
    ``SCHED_OTHER``, ...; None if it cannot be read."""
    try:
        policy = os.sched_getscheduler(pid)
        priority = os.sched_getparam(pid).sched_priority
    except (OSError, AttributeError):
        return None
    names = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO",
             os.SCHED_RR: "SCHED_RR"}
    name = names.get(policy, f"policy {policy}")
    return f"{name} {priority}" if policy in (os.SCHED_FIFO, os.SCHED_RR) else name


def sample(pids: dict[str, int]) -> dict[str, dict[str, Any]]:
    """Per child name: ``rss_mb`` (VmRSS), ``pss_mb`` (MB = 2^20 bytes) and ``scheduling``."""
    out: dict[str, dict[str, Any]] = {}
    for name, pid in pids.items():
        rss, pss = _status_kib(pid, "VmRSS"), _pss_kib(pid)
        out[name] = {"rss_mb": None if rss is None else rss / KIB,
                     "pss_mb": None if pss is None else pss / KIB,
                     "scheduling": scheduling(pid)}
    return out


def summary(children: dict[str, dict[str, Any]], robot_nodes: list[str],
            robots: int) -> dict[str, Any]:
    """Totals of :func:`sample`'s figures: every child, the robots' node processes
    (``robot_nodes``: the controllers and sims, or the fleet process) and per robot (MB),
    and the distinct scheduling policies of those node processes."""
    def total(key: str, names: list[str]) -> float | None:
        values = [children[n][key] for n in names if n in children]
        return None if not values or None in values else sum(values)

    nodes = total("rss_mb", robot_nodes)
    nodes_pss = total("pss_mb", robot_nodes)
    return {
        "rss_mb_total": total("rss_mb", list(children)),
        "pss_mb_total": total("pss_mb", list(children)),
        "rss_mb_robot_nodes": nodes, "pss_mb_robot_nodes": nodes_pss,
        "rss_mb_per_robot": None if nodes is None else nodes / robots,
        "pss_mb_per_robot": None if nodes_pss is None else nodes_pss / robots,
        "scheduling": sorted({str(children[n]["scheduling"]) for n in robot_nodes
                              if n in children}),
        "children": children,
    }


def text(resources: dict[str, Any]) -> str:
    """One line of a report: the node processes' memory and scheduling."""
    def mb(value: float | None) -> str:
        return "?" if value is None else f"{value:.0f}"

    return (f"memory {mb(resources['rss_mb_robot_nodes'])} MB resident (PSS "
            f"{mb(resources['pss_mb_robot_nodes'])} MB) for the robots' nodes, "
            f"{mb(resources['rss_mb_per_robot'])} MB a robot (PSS "
            f"{mb(resources['pss_mb_per_robot'])}); every child {mb(resources['rss_mb_total'])} "
            f"MB (PSS {mb(resources['pss_mb_total'])}); scheduling "
            f"{', '.join(resources['scheduling']) or '?'}")
