"""ugv_sim's real-time plant: when a command starts to act (no ROS graph needed)."""

import numpy as np
import pytest

from kideepc_ros.core.config import SimSettings
from kideepc_ros.core.plants import HeldCommand, make_plant
from kideepc_ros.nodes.sim_steppers import RealTimePlant

START_NS = 1_000_000_000_000
"""The clock's time when the plant starts (ns)."""


class _Clock:
    def __init__(self) -> None:
        self.ns = START_NS

    def now(self):
        return self

    @property
    def nanoseconds(self) -> int:
        return self.ns


class _Node:
    """What RealTimePlant needs of ugv_sim: settings, plant, command, clock, timers."""

    executor = None  # no wait-set executor: AfterReady runs its callback at once

    def __init__(self) -> None:
        self.settings = SimSettings()
        self.plant = make_plant(self.settings)
        self.command = HeldCommand(self.settings.cmd_timeout)
        self.clock = _Clock()
        self.published: list[int] = []
        self.odom_pub = type("Pub", (), {"get_subscription_count": lambda self: 1})()

    def get_clock(self):
        return self.clock

    def create_timer(self, period, callback):
        return object()

    def destroy_timer(self, timer) -> None:
        pass

    def publish_odom(self, stamp_ns: int) -> None:
        self.published.append(stamp_ns)


def _running(now_ns: int) -> tuple[_Node, RealTimePlant]:
    node = _Node()
    plant = RealTimePlant(node)
    plant.start()
    plant._on_timer()  # the first odometry at t = 0 starts the plant
    node.clock.ns = START_NS + now_ns
    plant._on_timer()  # integrated up to now_ns with the zero command
    return node, plant


@pytest.mark.parametrize("late_ms", [0, 30])
def test_a_command_acts_from_its_publication_time(late_ms):
    # Published at 50 ms; the sim's callback ran late_ms later (e.g. the sim was stalled),
    # and its last odometry was at 40 ms.
    node, plant = _running(40_000_000)
    node.clock.ns = START_NS + 50_000_000 + late_ms * 1_000_000
    plant.on_command(np.array([1.0, 0.0]), published_ns=START_NS + 50_000_000)
    assert node.command.time == pytest.approx(START_NS * 1e-9 + 0.05)
    node.clock.ns = START_NS + 100_000_000
    plant._on_timer()
    # v after 50 ms of u_v = 1 with tau_v = 0.3 s, whenever the callback ran.
    assert node.plant.state[3] == pytest.approx(1.0 - np.exp(-0.05 / 0.3))


def test_a_command_cannot_act_before_the_plant_time_nor_from_a_bogus_stamp():
    node, plant = _running(80_000_000)  # odometry already integrated to 80 ms
    plant.on_command(np.array([1.0, 0.0]), published_ns=START_NS + 50_000_000)
    assert node.command.time == pytest.approx(START_NS * 1e-9 + 0.08)  # cannot be rewound
    node.clock.ns = START_NS + 90_000_000
    plant.on_command(np.array([0.5, 0.0]), published_ns=0)  # older than cmd_timeout
    assert node.command.time == pytest.approx(START_NS * 1e-9 + 0.09)
    plant.on_command(np.array([0.5, 0.0]), published_ns=None)  # command_timing: received
    assert node.command.time == pytest.approx(START_NS * 1e-9 + 0.09)
