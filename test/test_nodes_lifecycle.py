"""The controller as a managed node, driven like nav2's lifecycle manager does: a plain rclpy
client calls ``/controller/change_state`` and ``/controller/get_state`` (lock-stepped sim clock:
fast and deterministic)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from ros_fixtures import RosSession

from kideepc_ros.core.metrics import euclidean_errors
from kideepc_ros.core.params import load_controller_settings
from kideepc_ros.core.trace import TickRecord

pytestmark = [pytest.mark.slow]

SERVICE_TIMEOUT = 30.0


class LifecycleClient:
    """What nav2's lifecycle manager does to one node: get_state / change_state."""

    def __init__(self, ros: RosSession, node: str) -> None:
        self.ros = ros
        self.change = ros.node.create_client(ChangeState, f"{node}/change_state")
        self.get = ros.node.create_client(GetState, f"{node}/get_state")
        for client in (self.change, self.get):
            if not ros.spin_until(client.service_is_ready, SERVICE_TIMEOUT, alive=("controller",)):
                pytest.fail(f"{client.srv_name} not available\n{ros.logs()}")

    def _call(self, client: Any, request: Any) -> Any:
        future = client.call_async(request)
        if not self.ros.spin_until(future.done, SERVICE_TIMEOUT):
            pytest.fail(f"{client.srv_name}: no answer\n{self.ros.logs()}")
        return future.result()

    def state(self) -> int:
        return self._call(self.get, GetState.Request()).current_state.id

    def transition(self, transition_id: int) -> bool:
        return self._call(self.change, ChangeState.Request(
            transition=Transition(id=transition_id))).success


def _errors(records: list[TickRecord]) -> np.ndarray:
    tracking = [r for r in records if r.phase == "tracking"]
    return euclidean_errors(np.array([[r.x, r.y] for r in tracking]),
                            np.array([[r.ref_x, r.ref_y] for r in tracking]))


def _tracking(records: list[tuple[bytes, TickRecord]], since: int) -> int:
    return sum(r.phase == "tracking" for _, r in records[since:])


@pytest.mark.parametrize("stamped", [False, True], ids=["twist", "twist_stamped"])
def test_lifecycle_manager_drives_the_controller(ros: RosSession, stamped: bool) -> None:
    settings = load_controller_settings()
    flag = f"stamped_commands:={str(stamped).lower()}"
    records = ros.collect_records()
    commands = ros.collect(TwistStamped if stamped else Twist, "cmd_vel")
    ros.start("controller", "clock_mode:=sim", "use_sim_time:=true", "autostart:=false", flag)
    manager = LifecycleClient(ros, "/controller")
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert manager.transition(Transition.TRANSITION_CONFIGURE), ros.logs()
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    ros.wait_subscriptions_matched(alive=("controller",))
    ros.start("ugv_sim", "clock_mode:=sim", "step_timeout:=0.5", flag)
    ros.spin_for(1.0)
    assert not records, "an inactive controller ticked"

    # First activation: collection, then tracking.
    assert manager.transition(Transition.TRANSITION_ACTIVATE), ros.logs()
    assert manager.state() == State.PRIMARY_STATE_ACTIVE
    assert ros.spin_until(lambda: _tracking(records, 0) >= 100, 300.0,
                          alive=("controller", "ugv_sim")), ros.logs()
    first = [r for _, r in records]
    assert first[0].phase == "collecting"
    assert sum(r.phase == "collecting" for r in first) >= settings.data_length

    # Deactivate: a zero command, then no ticks while inactive (the sim keeps stepping).
    assert manager.transition(Transition.TRANSITION_DEACTIVATE), ros.logs()
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    ros.spin_for(0.5)
    settled = len(records)
    ros.spin_for(2.0)
    assert len(records) == settled, "ticks while inactive"
    last = messages_command(commands[-1], stamped)
    assert last == (0.0, 0.0), last

    # Activate again: resync (a fresh initial window), then tracking with a small error.
    assert manager.transition(Transition.TRANSITION_ACTIVATE), ros.logs()
    assert ros.spin_until(lambda: _tracking(records, settled) >= 500, 300.0,
                          alive=("controller", "ugv_sim")), ros.logs()
    again = [r for _, r in records[settled:]]
    phases = [r.phase for r in again]
    resync = settings.t_ini  # T_ini + 1 fresh samples: the last one is the first solve's
    assert phases[:resync] == ["resync"] * resync, phases[:resync + 3]
    assert set(phases[resync:]) == {"tracking"}, set(phases[resync:])
    errors = _errors(again)
    print(f"after re-activation: first {errors[0]:.4f} m, peak {errors.max():.4f} m, mean "
          f"{errors.mean():.4f} m, last 50 max {errors[-50:].max():.4f} m")
    # The reference waits during the resync; the robot coasted a few cm past it on the
    # deactivation's zero command (v decays with tau_v), so tracking starts a little ahead.
    assert errors[0] < 0.1 and errors.max() < 0.5, (errors[0], errors.max())
    assert errors[-50:].max() < 0.01, errors[-50:]
    assert again[-1].failures == 0 and again[-1].stamp_mismatches == 0

    # Down again, clean up, shut down: the node exits by itself with status 0.
    for transition, state in ((Transition.TRANSITION_DEACTIVATE, State.PRIMARY_STATE_INACTIVE),
                              (Transition.TRANSITION_CLEANUP, State.PRIMARY_STATE_UNCONFIGURED)):
        assert manager.transition(transition), ros.logs()
        assert manager.state() == state
    assert manager.transition(Transition.TRANSITION_UNCONFIGURED_SHUTDOWN), ros.logs()
    assert ros.children["controller"].wait(10.0) == 0, ros.log("controller")
    assert ros.stop("ugv_sim") == 0


def messages_command(msg: Twist | TwistStamped, stamped: bool) -> tuple[float, float]:
    twist = msg.twist if stamped else msg
    return (twist.linear.x, twist.angular.z)


def test_namespaced_robot_topics_services_and_status_name(ros: RosSession) -> None:
    """Under ``__ns:=/robot1`` every name is the robot's: odom, cmd_vel, ~/reference, the
    lifecycle services; /diagnostics and /clock stay global, the status names the node."""
    namespace = ("-r", "__ns:=/robot1")
    names: list[str] = []

    def on_diagnostics(msg: Any) -> None:
        names.extend(status.name for status in msg.status)

    ros.node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 100)
    ros.start("controller", "clock_mode:=sim", "use_sim_time:=true", ros_args=namespace)
    ros.wait_subscriptions_matched(alive=("controller",))
    ros.start("ugv_sim", "clock_mode:=sim", ros_args=namespace)
    assert ros.spin_until(lambda: len(names) >= 20, 120.0, alive=("controller", "ugv_sim"))
    assert set(names) == {"kideepc_ros: robot1/controller"}
    topics = dict(ros.node.get_topic_names_and_types())
    for topic in ("/robot1/odom", "/robot1/cmd_vel", "/robot1/controller/reference",
                  "/robot1/controller/predicted_path", "/diagnostics", "/clock"):
        assert topic in topics, sorted(topics)
    assert not {"/odom", "/cmd_vel", "/controller/reference"} & set(topics)
    services = dict(ros.node.get_service_names_and_types())
    assert "/robot1/controller/change_state" in services
    manager = LifecycleClient(ros, "/robot1/controller")
    assert manager.state() == State.PRIMARY_STATE_ACTIVE  # autostart
    assert ros.stop("controller") == 0
    assert ros.stop("ugv_sim") == 0
