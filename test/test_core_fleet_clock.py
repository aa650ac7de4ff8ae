"""The fleet's one /clock (the earliest of the sims' times) and a fleet bag's robots."""

from __future__ import annotations

import pytest

from kideepc_ros.bag.robots import bag_namespaces, recorder_topics
from kideepc_ros.core.config import ConfigError
from kideepc_ros.core.fleet_clock import EarliestClock


def test_the_clock_moves_once_every_sim_has_reached_a_step() -> None:
    clock = EarliestClock(["/robot1/clock", "/robot2/clock"])
    for member in ("/robot1/clock", "/robot2/clock", "/robot1/clock"):
        assert clock.report(member, 0) is None  # waiting to start, republished: not stepped
    assert clock.report("/robot1/clock", 50) is None  # robot1 stepped, robot2 has not
    assert clock.waiting_for == ["/robot2/clock"]
    assert clock.report("/robot2/clock", 50) == 50  # the fleet's first /clock: Ts
    assert clock.report("/robot1/clock", 100) is None  # robot2 still at step 1
    assert clock.report("/robot1/clock", 100) is None  # a republished time
    assert clock.report("/robot2/clock", 100) == 100
    assert clock.current == 100 and clock.waiting_for == []
    with pytest.raises(KeyError):
        clock.report("/robot3/clock", 0)


@pytest.mark.parametrize("members", [[], [""], ["/a/clock", "/a/clock"]])
def test_the_clock_refuses_no_or_repeated_members(members: list[str]) -> None:
    with pytest.raises(ConfigError, match="parameter 'clocks'"):
        EarliestClock(members)


def test_a_bags_robots_come_from_its_topic_names() -> None:
    assert bag_namespaces(["/odom", "/cmd_vel", "/diagnostics", "/clock"]) == [""]
    assert bag_namespaces(["/diagnostics"]) == [""]  # read as one robot's, as before
    fleet = [t.partition(":")[0] for ns in ("/robot10", "/robot2")
             for t in recorder_topics(ns, sim_clock=True)]
    assert bag_namespaces([*fleet, "/diagnostics", "/clock"]) == ["/robot2", "/robot10"]
    assert "/robot2/clock:rosgraph_msgs/msg/Clock" in recorder_topics("/robot2", True)
    assert "/robot2/cmd_vel" in recorder_topics("/robot2")  # its type as published
