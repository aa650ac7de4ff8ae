"""Re-measure the figures behind four design choices of the nodes (docs/development.md).

Run from the project's venv: ``python docs/design_figures.py`` (about 15 s; the last part
starts one CPU-bound process per core for a few seconds, and needs the right to SCHED_FIFO).
"""

from __future__ import annotations

import gc
import os
import statistics
import subprocess
import sys
import time
import timeit
from collections.abc import Callable

import numpy as np
from rclpy.serialization import serialize_message

from kideepc_ros.core.config import ControllerSettings
from kideepc_ros.core.controller import RecedingHorizonController
from kideepc_ros.nodes.messages import PathBuffer
from kideepc_ros.nodes.path_cdr import PathSerializer


def median_ms(function: Callable[[], object], number: int, repeat: int = 7) -> float:
    """Median over ``repeat`` runs of one call's time (ms), each run ``number`` calls."""
    return 1e3 * statistics.median(timeit.repeat(function, number=number, repeat=repeat)) / number


def sleep_lateness_ms(samples: int = 1000, period: float = 0.01) -> tuple[float, float, float]:
    """Median, p99 and max of how late a ``period`` s sleep returns (ms)."""
    late = []
    for _ in range(samples):
        start = time.perf_counter()
        time.sleep(period)
        late.append(1e3 * (time.perf_counter() - start - period))
    median, p99 = np.percentile(late, [50, 99])
    return float(median), float(p99), max(late)


def main() -> None:
    """Print the garbage collector's, the Path conversion's and the scheduler's figures."""
    controller = RecedingHorizonController(ControllerSettings())
    print(f"gc.collect() beside a built controller: {median_ms(gc.collect, 1):.1f} ms")
    gc.freeze()
    print(f"gc.collect() after gc.freeze():         {median_ms(gc.collect, 1):.2f} ms")
    del controller

    poses = np.random.default_rng(0).normal(size=(31, 3))
    buffer, serializer = PathBuffer(), PathSerializer(len(poses))
    converted = median_ms(lambda: serialize_message(buffer.fill(poses, 0, 50_000_000)), 200)
    raw = median_ms(lambda: serializer.serialize(poses, 0, 50_000_000), 200)
    print(f"31-pose Path: refilled message + serialize_message {converted:.3f} ms, "
          f"PathSerializer {raw:.3f} ms")

    cores = os.cpu_count() or 2
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(cores)]
    try:
        for name, policy, priority in (("SCHED_OTHER", os.SCHED_OTHER, 0),
                                       ("SCHED_FIFO 50", os.SCHED_FIFO, 50)):
            os.sched_setscheduler(0, policy, os.sched_param(priority))
            median, p99, worst = sleep_lateness_ms()
            print(f"10 ms sleep beside {cores} CPU-bound processes, {name}: late median "
                  f"{median:.2f} ms, p99 {p99:.1f} ms, max {worst:.1f} ms")
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        for process in busy:
            process.kill()


if __name__ == "__main__":
    main()
