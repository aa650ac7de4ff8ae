"""Real-time scheduling for the wall-clock nodes: SCHED_FIFO for every thread of the process.

On a machine with other work (planners, perception, a build), a timer callback of a normal
process waits for the CPU: beside a CPU-bound process per core its sleeps wake milliseconds
late, now and then a tenth of a second, under SCHED_FIFO about on time (docs/development.md,
Design figures). A late tick moves the controller's sample off its grid and delays the command,
which the robot then feels as an input disturbance. Robot software raises the priority of its
control loop for that reason (ros2_control's controller manager runs at SCHED_FIFO 50 and warns
when it cannot); this does the same for ``controller`` and ``ugv_sim`` (the simulated base
stands for hardware, which other work on the computer would not slow down).

Every thread gets the priority, not only the caller: the odometry arrives on DDS's receive
threads, created when the node was, before this runs.

Lock-stepped (sim-clock) runs raise the controller alone: ROS time waits for its command
there, and at the normal policy the simulator it has just woken (and the recorder) preempted
it mid-tick, half of its tick's wall time. It blocks between ticks, so it cannot take a core;
the simulator keeps the normal policy, so the two never step each other at FIFO as fast as
they can. A fleet process (several robots' controllers and simulators, busy as long as the
run lasts) keeps the normal policy there (:func:`lockstep_priority`).
"""

from __future__ import annotations

import os
from pathlib import Path

_LOCKSTEP_PRIORITY = [True]


def lockstep_priority(allowed: bool | None = None) -> bool:
    """Whether a lock-stepped controller of this process raises its priority (default
    True); ``allowed`` sets it (the fleet process: False). Returns the setting."""
    if allowed is not None:
        _LOCKSTEP_PRIORITY[0] = allowed
    return _LOCKSTEP_PRIORITY[0]


def raise_priority(priority: int) -> str:
    """Put every thread of this process under SCHED_FIFO at ``priority`` (1-99; 0: leave
    the policy alone).

    Safe to call once per node of a process that hosts several (:mod:`.fleet`): each call
    covers the threads that exist by then, and a priority already raised higher by another
    node is kept (the process runs at the highest any of its nodes asked for).

    Returns:
        '' on success (or for 0), else why it could not be done (e.g. no ``CAP_SYS_NICE``
        and no ``rtprio`` limit), for a WARN: the node then runs at normal priority.
    """
    if priority <= 0:
        return ""
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO is not available on this platform"
    policy, level = current_policy()
    if policy == "SCHED_FIFO":  # several nodes in one process (a fleet): never lowered
        priority = max(priority, level)
    param = os.sched_param(priority)
    try:
        threads = [int(entry.name) for entry in Path("/proc/self/task").iterdir()]
    except OSError:
        threads = [0]
    for thread in threads:
        try:
            os.sched_setscheduler(thread, os.SCHED_FIFO, param)
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except OSError as error:
            return (f"could not set SCHED_FIFO priority {priority} ({error.strerror}): "
                    "running at normal priority, ticks may start late under load (allow "
                    "it with an rtprio limit or CAP_SYS_NICE, or set realtime_priority: 0)")
    return ""


def current_policy() -> tuple[str, int]:
    """(policy name, priority) of the calling thread, for the start-up log."""
    policy = os.sched_getscheduler(0)
    names = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO",
             os.SCHED_RR: "SCHED_RR"}
    return names.get(policy, str(policy)), os.sched_getparam(0).sched_priority


def apply(node, priority: int) -> None:
    """:func:`raise_priority` for ``node``'s process, logged: INFO with the policy it runs
    under, or WARN with why the priority could not be raised."""
    problem = raise_priority(priority)
    if problem:
        node.get_logger().warn(problem)
    elif priority > 0:
        policy, level = current_policy()
        node.get_logger().info(f"scheduling: {policy} priority {level}, all threads")
