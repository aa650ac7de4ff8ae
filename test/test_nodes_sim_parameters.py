"""ugv_sim's writable lags: a payload changes the robot while it runs (issue: adaptation)."""

from __future__ import annotations

import math

import pytest
from geometry_msgs.msg import Twist, Vector3
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from ros_fixtures import RosSession

from kideepc_ros.nodes import messages


def _set(ros: RosSession, client, name: str, value: float):
    request = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
    future = client.call_async(request)
    assert ros.spin_until(future.done, 30.0, ("ugv_sim",)), ros.logs()
    return future.result().results[0]


def _decay_time_constant(odoms: list[Odometry], since: float) -> float:
    """tau from v(t) = v0 exp(-t / tau) between the first and the last sample after
    ``since`` (s) (the command is zero from then on; the exact plant makes this exact)."""
    samples = [(messages.stamp_seconds(m.header.stamp), m.twist.twist.linear.x)
               for m in odoms if messages.stamp_seconds(m.header.stamp) > since]
    (t0, v0), (t1, v1) = samples[0], samples[-1]
    return (t1 - t0) / math.log(v0 / v1)


def test_tau_v_can_be_changed_while_the_sim_runs(ros: RosSession) -> None:
    odoms = ros.collect(Odometry, "odom", depth=5000)
    commands = ros.node.create_publisher(Twist, "cmd_vel", 10)
    ros.start("ugv_sim")
    client = ros.node.create_client(SetParameters, "ugv_sim/set_parameters")
    assert ros.spin_until(client.service_is_ready, 30.0, ("ugv_sim",)), ros.logs()
    ros.wait_matched(commands)

    def measured_tau() -> float:
        # Full speed for 1.5 s, then zero: the decay of v gives tau_v.
        for _ in range(30):
            commands.publish(Twist(linear=Vector3(x=1.0)))
            ros.spin_for(0.05)
        stop = ros.node.get_clock().now().nanoseconds * 1e-9 + 0.005
        for _ in range(10):
            commands.publish(Twist())
            ros.spin_for(0.05)
        return _decay_time_constant(odoms, stop)

    assert measured_tau() == pytest.approx(0.3, rel=0.02)
    refused = _set(ros, client, "tau_v", -0.1)  # outside the descriptor's range
    assert not refused.successful and "tau_v" in refused.reason
    refused = _set(ros, client, "tau_v", 0.0)  # inside it, but the lag must be > 0
    assert not refused.successful and "tau_v" in refused.reason and "> 0" in refused.reason
    assert _set(ros, client, "tau_v", 0.6).successful
    assert measured_tau() == pytest.approx(0.6, rel=0.02)
    assert ros.stop("ugv_sim") == 0
