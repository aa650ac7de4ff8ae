"""A ROS domain of one's own for a run: ``kideepc demo`` and the tests lease one each.

Leases are advisory ``flock`` locks on ``<tmp>/kideepc_ros-domain-<id>.lock``, so concurrent
demos and test runs on one machine never share a domain; the lock goes with the process that
holds it, even when killed. Domain 0 (everyone's default) and the ``ROS_DOMAIN_ID`` of the
calling environment are never leased.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path

USABLE_DOMAINS = tuple(range(1, 102)) + tuple(range(215, 233))
"""Domain ids whose Fast DDS ports stay clear of the Linux ephemeral range."""


class DomainLease:
    """A leased ROS domain id; :meth:`release` (or exiting the ``with`` block) frees it."""

    def __init__(self, domain_id: int, fd: int) -> None:
        self.domain_id = domain_id
        self._fd: int | None = fd

    def release(self) -> None:
        """Give the domain back."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.release()


def lease_domain(seed: int | None = None) -> DomainLease:
    """Lease a free domain id, trying ids in order from one derived from ``seed`` (pid).

    Raises:
        RuntimeError: every usable domain is leased.
    """
    taken = os.environ.get("ROS_DOMAIN_ID", "")
    start = (os.getpid() if seed is None else seed) % len(USABLE_DOMAINS)
    for i in range(len(USABLE_DOMAINS)):
        domain_id = USABLE_DOMAINS[(start + i) % len(USABLE_DOMAINS)]
        if str(domain_id) == taken:
            continue
        path = Path(tempfile.gettempdir()) / f"kideepc_ros-domain-{domain_id}.lock"
        fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        return DomainLease(domain_id, fd)
    raise RuntimeError("no free ROS domain id: all of "
                       f"{USABLE_DOMAINS[0]}..{USABLE_DOMAINS[-1]} are leased")
