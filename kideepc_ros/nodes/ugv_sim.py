"""Node ``ugv_sim``: a simulated UGV (``plant``: :mod:`kideepc_ros.core.plants`) on ROS.

Publishes ``nav_msgs/Odometry`` on ``odom`` (frame ``odom``, child ``base_link``) and applies
the ``geometry_msgs/Twist`` (``TwistStamped`` with ``stamped_commands``) received on
``cmd_vel`` (``linear.x`` = u_v, ``angular.z`` = u_omega, clipped; NaN -> 0). A command older
than ``cmd_timeout`` is no longer applied. How the plant moves in each clock mode
(``clock_mode``: wall or sim) is in :mod:`.sim_steppers`.

A managed (lifecycle) node: ``configure`` builds the plant and the endpoints, ``activate``
starts the simulation, ``deactivate`` pauses it (sim clock: ROS time stands still),
``cleanup`` releases the plant; ``autostart`` (default) configures and activates at start-up.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.time import Time

from ..core.config import SimSettings
from ..core.plants import HeldCommand, make_plant
from . import messages, realtime
from .common import (
    accept_writable,
    autostart,
    declare_settings,
    info_callback,
    keep_use_sim_time,
    run_node,
)
from .sim_steppers import LockstepPlant, RealTimePlant, plant_stepper

SUCCESS = TransitionCallbackReturn.SUCCESS


class UgvSimNode(LifecycleNode):
    """The simulated UGV; see the module docstring for the topics and clock modes."""

    NAME = "ugv_sim"

    def __init__(self, **options: Any) -> None:
        """``options``: rclpy ``Node`` keyword arguments, e.g. ``cli_args`` (this node's own
        ``--ros-args``, as :mod:`.fleet` gives each of the nodes it hosts)."""
        super().__init__(self.NAME, **options)
        self.settings: SimSettings = declare_settings(self, SimSettings, "ugv_sim.yaml")
        keep_use_sim_time(self)
        accept_writable(self, self.settings, self._change_settings)
        self.stepper: RealTimePlant | LockstepPlant | None = None
        if self.settings.autostart:
            autostart(self)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build the plant, the odometry publisher, the command subscription, the stepper."""
        s = self.settings
        self.plant = make_plant(s)
        self._pose_std = np.asarray(s.pose_noise_std)
        self._twist_std = np.asarray(s.twist_noise_std)
        self.command = HeldCommand(s.cmd_timeout)
        self.odom_pub = self.create_publisher(Odometry, "odom", 10)
        self.cmd_sub = self.create_subscription(messages.command_type(s.stamped_commands),
                                                "cmd_vel", info_callback(self, self._on_cmd),
                                                10)
        self.stepper = plant_stepper(self)
        if s.clock_mode == "wall":
            realtime.apply(self, s.realtime_priority)
        self.get_logger().info(
            f"UGV sim: plant {s.plant}, Ts={s.sample_time} s, tau_v={s.tau_v} s, "
            f"tau_omega={s.tau_omega} s, "
            f"clock {s.clock_mode}, cmd_timeout {s.cmd_timeout} s")
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Run the simulation."""
        self.stepper.start()
        return SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Pause the simulation."""
        self.stepper.stop()
        return SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Release the plant and the endpoints."""
        self._release()
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Log how far the simulation got."""
        if self.stepper is not None:
            self.stepper.stop()
            self.get_logger().info(self.stepper.summary())
            self._release()
        return SUCCESS

    def _release(self) -> None:
        self.stepper.stop()
        clock_pub = getattr(self.stepper, "clock_pub", None)
        if clock_pub is not None:
            self.destroy_publisher(clock_pub)
        self.destroy_publisher(self.odom_pub)
        self.destroy_subscription(self.cmd_sub)
        self.stepper = None

    def _change_settings(self, settings: SimSettings) -> None:
        """A writable parameter changed (tau_v, tau_omega): the plant's lags from now on."""
        self.settings = settings
        if self.stepper is not None:  # configured
            self.stepper.sync()  # the time before the change ran with the old lags
            try:
                self.plant.set_lags(settings.tau_v, settings.tau_omega)
            except ValueError as error:  # a plant without lags: say so, keep running
                self.get_logger().warning(f"tau_v/tau_omega not applied: {error}")
                return
        self.get_logger().info(f"plant lags now tau_v={settings.tau_v} s, "
                               f"tau_omega={settings.tau_omega} s")

    def _on_cmd(self, msg, info: dict) -> None:
        published = None
        if self.settings.command_timing == "published":
            published = info.get("source_timestamp")
            if published is None and isinstance(msg, TwistStamped):  # no message info given
                published = Time.from_msg(msg.header.stamp).nanoseconds
        self.stepper.on_command(self.plant.clip(messages.twist_command(msg)), published)

    def publish_odom(self, stamp_ns: int) -> None:
        """The measured state as odometry stamped ``stamp_ns``."""
        self.odom_pub.publish(messages.odometry(self.plant.measure(), stamp_ns,
                                                self._pose_std, self._twist_std))


def main(args: list[str] | None = None) -> None:
    """Entry point of ``ugv_sim``."""
    sys.exit(run_node(UgvSimNode, args))


if __name__ == "__main__":
    main()
