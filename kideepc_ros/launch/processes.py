"""Start and stop the package's nodes as child processes in an isolated ROS domain.

Used by ``kideepc demo``, the fault rig and the tests (no launch, no launch_testing; a probe
node with its children: :mod:`.probe`). Children run in their own session so that the whole
process group can be ended; Fast DDS shared memory left by a killed child is cleaned with
``fastdds shm clean``.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

from .domain import lease_domain

NODE_MODULES = {
    "controller": "kideepc_ros.nodes.controller",
    "ugv_sim": "kideepc_ros.nodes.ugv_sim",
    "recorder": "kideepc_ros.nodes.recorder",
    "replay": "kideepc_ros.nodes.replay",
    "sim_clock": "kideepc_ros.nodes.sim_clock",
    "fleet": "kideepc_ros.nodes.fleet",
}


def isolated_env(domain_id: int, base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for children in ROS domain ``domain_id``, discovery on localhost only."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def node_command(name: str, ros_args: list[str] | None = None) -> list[str]:
    """Command line that runs node ``name`` with the current interpreter."""
    command = [sys.executable, "-m", NODE_MODULES[name]]
    if ros_args:
        command += ["--ros-args", *ros_args]
    return command


def fleet_command(nodes: list[tuple[str, list[str]]], diagnostics_subscribers: int = 0,
                  threads: int = 1, executor: str = "waitset") -> list[str]:
    """Command line of one process hosting ``nodes`` ((name, ros_args) pairs, what
    :func:`node_command` would give each; :mod:`kideepc_ros.nodes.fleet`)."""
    from ..nodes.fleet import command_args  # rclpy: only where a fleet is started

    return [sys.executable, "-m", NODE_MODULES["fleet"],
            *command_args(nodes, diagnostics_subscribers, threads, executor)]


def start(command: list[str], env: dict[str, str], log_path: Path | None = None,
          cwd: Path | None = None) -> subprocess.Popen:
    """Start ``command`` in its own session, output to ``log_path`` (or inherited)."""
    log = open(log_path, "wb") if log_path else None  # noqa: SIM115 - closed in stop()
    process = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT if log
                               else None, stdin=subprocess.DEVNULL, start_new_session=True,
                               cwd=cwd)
    process._kideepc_log = log  # type: ignore[attr-defined]
    return process


def stop(process: subprocess.Popen, timeout: float = 10.0) -> int | None:
    """End ``process`` and its group: SIGINT, then SIGTERM, then SIGKILL; its exit code."""
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        if process.poll() is not None:
            break
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            break
        try:
            process.wait(wait)
        except subprocess.TimeoutExpired:
            continue
    code = process.poll()
    try:  # anything the child left in its group
        os.killpg(process.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    log = getattr(process, "_kideepc_log", None)
    if log is not None:
        log.close()
    return code


def clean_shared_memory() -> None:
    """Remove Fast DDS shared-memory files left behind by killed processes."""
    fastdds = shutil.which("fastdds") or str(Path(sys.executable).parent / "fastdds")
    if Path(fastdds).exists():
        subprocess.run([fastdds, "shm", "clean"], stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=30, check=False)


BUSY_LOOP = ("import signal, sys\n"
             "for s in (signal.SIGINT, signal.SIGTERM):\n"
             "    signal.signal(s, lambda *_: sys.exit(0))\n"
             "while True:\n"
             "    pass\n")
"""A CPU-bound child (``kideepc demo --load N``): one core's worth of other work."""


def run_to_exit(name: str, ros_args: list[str], timeout: float = 60.0,
                seed: int | None = None) -> subprocess.CompletedProcess:
    """Run node ``name`` in a leased domain of its own until it exits by itself (a bad
    parameter ends it at once), output captured as text.

    Raises:
        subprocess.TimeoutExpired: still running after ``timeout`` wall seconds.
    """
    with lease_domain(seed) as lease:
        return subprocess.run(node_command(name, ros_args), env=isolated_env(lease.domain_id),
                              capture_output=True, text=True, timeout=timeout, check=False)


def start_load(count: int) -> list[subprocess.Popen]:
    """Start ``count`` CPU-bound processes (end them with :func:`stop`)."""
    return [start([sys.executable, "-c", BUSY_LOOP], dict(os.environ)) for _ in range(count)]
