"""Which expected topics are silent: the view's "nothing is publishing" line, at a modest rate.

No ROS here: the node reports each message's arrival (:meth:`TopicActivity.seen`) and asks,
on a timer, for the line to print (:meth:`TopicActivity.report`).
"""

from __future__ import annotations

from collections.abc import Iterable

SILENCE = 5.0
"""Seconds without a message after which a topic counts as silent, and between two lines."""


class TopicActivity:
    """Arrival times of the expected topics (monotonic seconds).

    Args:
        topics: the ROS topics expected to publish.
        start: when watching began.
        silence: see :data:`SILENCE`.
    """

    def __init__(self, topics: Iterable[str], start: float, silence: float = SILENCE) -> None:
        self.topics = tuple(topics)
        self.silence = silence
        self._start = start
        self._last: dict[str, float] = {}
        self._counts: dict[str, int] = dict.fromkeys(self.topics, 0)
        self._reported = start

    def seen(self, topic: str, now: float) -> bool:
        """A message arrived on ``topic``; True for the first one (worth a line)."""
        first = topic not in self._last
        self._last[topic] = now
        self._counts[topic] = self._counts.get(topic, 0) + 1
        return first

    def count(self, topic: str) -> int:
        """Messages seen on ``topic``."""
        return self._counts.get(topic, 0)

    def silent(self, now: float) -> list[str]:
        """The topics with no message for :attr:`silence` seconds (or never, once watching
        has lasted that long)."""
        return [t for t in self.topics if now - self._last.get(t, self._start) >= self.silence]

    def report(self, now: float) -> str | None:
        """The line to print now, at most one per :attr:`silence` seconds: which topics are
        silent, or None when all publish (or a line went out too recently)."""
        if now - self._reported < self.silence:
            return None
        silent = self.silent(now)
        if not silent:
            return None
        self._reported = now
        if len(silent) == len(self.topics):
            return (f"nothing is publishing on the expected topics ({', '.join(silent)}) for "
                    f"{self.silence:g} s: is the controller running, in this ROS_DOMAIN_ID and "
                    "namespace?")
        return f"no message for {self.silence:g} s on {', '.join(silent)}"
