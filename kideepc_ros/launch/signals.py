"""SIGINT/SIGTERM as a request to stop, for the loops that spin rclpy in this process."""

from __future__ import annotations

import signal
from typing import Any


class StopRequest:
    """SIGINT/SIGTERM recorded, not raised (a KeyboardInterrupt raised inside rclpy's C++
    would surface as a RuntimeError): install it with ``signal.signal``; a loop ends at its
    next turn once it is true.

    Attributes:
        signal: the name of the signal received ('' before one is).
    """

    def __init__(self) -> None:
        self.signal = ""

    def __call__(self, signum: int, _frame: Any) -> None:
        self.signal = signal.Signals(signum).name

    def __bool__(self) -> bool:
        return bool(self.signal)
