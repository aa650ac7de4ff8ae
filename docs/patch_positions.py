"""The slippery patch at positions along the figure-eight: how KiDeePC and the identified
NMPC recover on the two MuJoCo robots (docs/plants.md, *Disturbances on the MuJoCo robots*).

The documented patch is one place on the loop, and whether a passage is recovered within
5 s turns on where the slide ends. This puts the same patch (0.7 m x 1.0 m, friction x 0.01)
centred on the reference at several tracking times instead, and reports each passage's
recovery time (``core.disturbance.episodes``, against the undisturbed twin). A position is
skipped where the collection's path comes within 0.2 m of the patch or the robot starts on
it. Lock-stepped, noise-free, deterministic.

Run from the project's venv: ``python docs/patch_positions.py`` (about 2 min on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from kideepc_ros.core.config import SimSettings
from kideepc_ros.core.disturbance import UNDISTURBED, episodes
from kideepc_ros.core.experiment import run_closed_loop
from kideepc_ros.core.params import load_controller_settings, load_sim_settings
from kideepc_ros.core.trace import Trace

METHODS = {"kideepc": {}, "nmpc/identified": {"method": "nmpc", "nmpc_model": "identified"}}
"""The two methods compared, as controller overrides."""

ROBOTS = ("turtlebot3", "jackal")

HALF_SIZE = (0.35, 0.5)
"""Half the patch's extent in x and y (m): the documented patch's size."""

FRICTION = 0.01
"""The patch's friction factor (the documented one: near ice)."""

CLEARANCE = 0.2
"""How close the collection's path may come to a patch (m)."""

STEPS = 1500
SAMPLE_TIME = load_controller_settings(None).sample_time
"""The controller period Ts of the packaged configuration (s)."""


def closed_loop(job: tuple[str, str, list[float] | None]) -> tuple[Trace, SimSettings]:
    """One lock-stepped run of ``(robot, method, patch)``; no patch: the undisturbed twin."""
    robot, method, patch = job
    settings = load_controller_settings(None, METHODS[method])
    plant = load_sim_settings(None, {"plant": "mujoco", "mujoco_robot": robot,
                                     "slippery_patch": patch or UNDISTURBED["slippery_patch"]})
    return run_closed_loop(settings, plant, STEPS), plant


def patch_at(trace: Trace, time: float) -> list[float] | None:
    """The patch centred on the reference ``time`` s into tracking, or None where the
    collection passes near it or tracking starts on it."""
    collecting = np.array([[r.x, r.y] for r in trace.records if r.phase == "collecting"])
    tracking = [r for r in trace.records if r.phase == "tracking"]
    centre = tracking[round(time / SAMPLE_TIME)]
    patch = [centre.ref_x - HALF_SIZE[0], centre.ref_y - HALF_SIZE[1],
             centre.ref_x + HALF_SIZE[0], centre.ref_y + HALF_SIZE[1], FRICTION]
    x, y = collecting[:, 0], collecting[:, 1]
    near = ((x > patch[0] - CLEARANCE) & (x < patch[2] + CLEARANCE)
            & (y > patch[1] - CLEARANCE) & (y < patch[3] + CLEARANCE)).any()
    start = tracking[0]
    on_start = patch[0] <= start.x <= patch[2] and patch[1] <= start.y <= patch[3]
    return None if near or on_start else patch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--times", default="2,6,10,14,18,22,26,30,34,38",
                        help="tracking times (s) whose reference point centres a patch")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("runs/patch_positions.json"))
    args = parser.parse_args()
    times = [float(t) for t in args.times.split(",")]
    with ProcessPoolExecutor(args.jobs) as pool:
        pairs = [(robot, method) for robot in ROBOTS for method in METHODS]
        twins = dict(zip(pairs, pool.map(closed_loop, [(r, m, None) for r, m in pairs]),
                         strict=True))
        jobs = []
        for robot in ROBOTS:
            for time in times:
                patch = patch_at(twins[(robot, "kideepc")][0], time)
                if patch is None:
                    print(f"{robot} {time:g} s: skipped (the collection or the start is on it)")
                    continue
                jobs += [(robot, method, patch, time) for method in METHODS]
        runs = list(pool.map(closed_loop, [job[:3] for job in jobs]))
    rows = []
    for (robot, method, patch, time), (trace, plant) in zip(jobs, runs, strict=True):
        passages = [e for e in episodes(plant, trace, twins[(robot, method)][0], SAMPLE_TIME)
                    if e.kind == "patch"]
        row = {"robot": robot, "method": method, "time_s": time,
               "patch": [round(value, 3) for value in patch],
               "peak_m": [round(e.peak_m, 4) for e in passages],
               # None: not back within the run.
               "recovered_after_s": [None if math.isnan(e.recovered_after_s)
                                     else round(e.recovered_after_s, 2) for e in passages]}
        rows.append(row)
        print(f"{robot:10s} {method:16s} {time:4g} s  peak {row['peak_m']}  "
              f"recovered after {row['recovered_after_s']} s")
    for robot in ROBOTS:
        for method in METHODS:
            slides = [(peak, after) for row in rows
                      if row["robot"] == robot and row["method"] == method
                      for peak, after in zip(row["peak_m"], row["recovered_after_s"],
                                             strict=True) if peak > 0.05]
            timed = [after for _, after in slides if after is not None]
            within = sum(after <= 5.0 for after in timed)
            print(f"{robot} {method}: {len(slides)} passages that slid (peak > 0.05 m), "
                  f"{len(timed)} recovered within the run, {within} of them within 5 s")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(rows, indent=1))
    print(f"written: {args.out}")


if __name__ == "__main__":
    main()
