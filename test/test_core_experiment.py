"""The offline closed loop (core/experiment.py): pacing changes the timing, not the run."""

import time

import numpy as np

from kideepc_ros.core.experiment import run_closed_loop
from kideepc_ros.core.params import load_controller_settings, load_sim_settings


def test_a_paced_run_idles_between_ticks_and_computes_the_same():
    settings = load_controller_settings(overrides={"data_length": 110})
    plant = load_sim_settings()
    tight = run_closed_loop(settings, plant, 20)
    started = time.perf_counter()
    paced = run_closed_loop(settings, plant, 20, pace=0.01)
    elapsed = time.perf_counter() - started
    ticks = len(paced.records)
    assert ticks == len(tight.records) > 110
    assert elapsed >= (ticks - 1) * 0.01  # tick i starts no earlier than i pace
    for name in ("u_v", "u_omega", "x", "y"):
        np.testing.assert_array_equal(paced.column(name), tight.column(name))


def test_a_spin_paced_run_keeps_the_schedule_busy_and_computes_the_same():
    """A busy wait instead of the sleep: the same schedule and inputs, and the process's
    CPU time covers the waits (a sleep's would not)."""
    import pytest

    settings = load_controller_settings(overrides={"data_length": 110})
    plant = load_sim_settings()
    tight = run_closed_loop(settings, plant, 20)
    started, cpu = time.perf_counter(), time.process_time()
    spun = run_closed_loop(settings, plant, 20, pace=0.01, pace_wait="spin")
    elapsed, busy = time.perf_counter() - started, time.process_time() - cpu
    ticks = len(spun.records)
    assert elapsed >= (ticks - 1) * 0.01
    assert busy >= 0.3 * (ticks - 1) * 0.01  # sleeping, the ticks alone take a few %
    for name in ("u_v", "u_omega", "x", "y"):
        np.testing.assert_array_equal(spun.column(name), tight.column(name))
    with pytest.raises(ValueError, match="pace_wait"):
        run_closed_loop(settings, plant, 1, pace=0.01, pace_wait="nap")


def test_the_basis_refresh_runs_after_the_tick_and_is_recorded_beside_it():
    settings = load_controller_settings(overrides={"data_length": 110, "basis_refresh": 5})
    trace = run_closed_loop(settings, load_sim_settings(), 31).tracking()
    housekeeping = trace.column("housekeeping_ms")[:, 0]
    steps = trace.column("tracking_step")[:, 0].astype(int)
    # Due at the slides of tracking steps 5, 10, ... (the first one builds the basis), run
    # after those ticks closed, recorded by the ticks after them.
    assert set(steps[housekeeping > 0.0]) == {6, 11, 16, 21, 26}
