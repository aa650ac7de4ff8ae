"""Closed loop through ROS in sim clock: ugv_sim + controller over one full figure-eight loop,
compared with the same core controller and plant run offline on the same config."""

from __future__ import annotations

import multiprocessing
from collections import Counter

import pytest
from ros_fixtures import RosSession, offline_closed_loop, tracking_summary

from kideepc_ros.core.params import load_controller_settings

pytestmark = [pytest.mark.slow]


def test_kideepc_sim_clock_loop_matches_offline(ros: RosSession) -> None:
    settings = load_controller_settings()
    steps = round(settings.reference_period / settings.sample_time)  # one full loop
    # The offline run goes on the other core while the ROS loop runs.
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        offline_job = pool.apply_async(offline_closed_loop, (steps,))
        records = ros.collect_records()
        # The sim starts stepping once it sees the controller: the probe must see the
        # controller's diagnostics before that, or the first ticks pass unseen.
        ros.start("controller", "clock_mode:=sim", "use_sim_time:=true")
        ros.wait_subscriptions_matched(alive=("controller",))
        ros.start("ugv_sim", "clock_mode:=sim", "step_timeout:=30.0")
        done = ros.spin_until(lambda: bool(records) and records[-1][1].tracking_step >= steps,
                              timeout=900.0, alive=("ugv_sim", "controller"))
        assert done, f"the loop did not finish: {len(records)} ticks\n{ros.logs()}"
        offline = offline_job.get(timeout=900.0)
    assert ros.stop("controller") == 0
    assert ros.stop("ugv_sim") == 0

    ticks = [record for _, record in records]
    online = tracking_summary(ticks, "kideepc", steps)
    last = ticks[-1]
    phases = Counter(r.phase for r in ticks)
    assert online["steps"] == steps, (
        f"{online['steps']} of {steps} tracking ticks: phases {dict(phases)}, last {last}\n"
        f"{ros.logs()}")
    assert [r.tracking_step for r in ticks if r.phase == "tracking"][:steps] == list(range(steps))
    assert not any(r.phase in ("stopped", "resync") for r in ticks)
    assert last.failures == 0 and online["solver_failures"] == 0
    assert last.stamp_mismatches == 0
    assert last.stale_odom == 0
    assert offline["solver_failures"] == 0
    assert abs(online["mean_error_m"] - offline["mean_error_m"]) <= 0.1 * offline["mean_error_m"], (
        online, offline)
