"""The controller's DiagnosticArray bytes, written without rclpy's message conversion."""

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message, serialize_message

from kideepc_ros.core.trace import TickRecord
from kideepc_ros.nodes.diagnostics_cdr import (
    DiagnosticsPublisher,
    diagnostics_message,
    serialize_diagnostics,
)


def test_bytes_decode_to_the_message_rclpy_builds():
    rng = np.random.default_rng(5)
    record = TickRecord(solve_ms=0.123456789, tracking_step=7)
    cases = [record.to_values(), [], [("", "")], [("ké", "wörd" * int(n)) for n in range(9)]]
    for values in cases:
        for level in (0, 1, 2, 3):
            stamp = int(rng.integers(0, 2**31 - 1)) * 1_000_000_000 + int(rng.integers(0, 10**9))
            for name, message in (("controller: kideepc", "tracking"), ("a", ""), ("", "x" * 5)):
                args = (stamp, level, name, message, "kideepc_ros", values)
                data = serialize_diagnostics(*args)
                assert deserialize_message(data, DiagnosticArray) == diagnostics_message(*args)
                assert len(data) == len(serialize_message(diagnostics_message(*args)))


def test_the_tick_record_survives_the_round_trip():
    record = TickRecord(stamp=12.05, solve_ms=0.123456789, tracking_step=7, phase="tracking",
                        odom_stamp=12.0, odom_age_ms=1.5)
    data = serialize_diagnostics(10**9, 0, "n", "m", "h", record.to_values())
    status = deserialize_message(data, DiagnosticArray).status[0]
    assert [(kv.key, kv.value) for kv in status.values] == record.to_values()
    back = TickRecord.from_values([(kv.key, kv.value) for kv in status.values])
    assert (back.stamp, back.solve_ms, back.tracking_step, back.phase) == (
        12.05, 0.123456789, 7, "tracking")


def test_the_publisher_checks_its_layout_once():
    class Sink:
        def __init__(self):
            self.sent = []

        def publish(self, msg):
            self.sent.append(msg)

    sink = Sink()
    publisher = DiagnosticsPublisher(sink)
    assert publisher.fast
    publisher.publish(5 * 10**9, 1, "n", "m", "h", [("k", "v")])
    assert isinstance(sink.sent[0], bytes)
    publisher.fast = False  # as on an rmw whose layout differs
    publisher.publish(5 * 10**9, 1, "n", "m", "h", [("k", "v")])
    assert deserialize_message(sink.sent[0], DiagnosticArray) == sink.sent[1]
