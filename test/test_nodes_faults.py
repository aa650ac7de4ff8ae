"""Faults: every row of the ``kideepc faults`` table, run by its rig, must pass.

The scenarios, their expected behaviour and their checks are in
``kideepc_ros/launch/faults*.py`` (:data:`~kideepc_ros.launch.faults.SCENARIOS`); this module
only runs them. The nodes start through the fault rig, not ``ros_fixtures``, so the module
marks its own ``ros`` tier.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from kideepc_ros.launch.fault_types import Scenario
from kideepc_ros.launch.faults import SCENARIOS, run_scenario

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.mark.parametrize("scenario", SCENARIOS, ids=[s.name for s in SCENARIOS])
def test_scenario_passes(scenario: Scenario, tmp_path: Path) -> None:
    row = run_scenario(scenario, tmp_path)
    assert row["passed"], f"{scenario.name}: {row['observed']} (expected: {scenario.expected})"
    assert row["out_of_bounds"] == 0 and row["nan"] == 0, (
        f"{scenario.name}: {row['out_of_bounds']} commands out of bounds, {row['nan']} NaN "
        f"published; {row['observed']}")
