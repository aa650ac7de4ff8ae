"""``kideepc recover BAG [--out NEW]``: a complete bag from one a crash left truncated."""

from __future__ import annotations

import argparse
from datetime import datetime, timezone
from pathlib import Path

from ..bag import recover


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``recover``."""
    parser = subparsers.add_parser(
        "recover", help="write a complete bag from a truncated one (recorder killed)",
        description="Read every intact MCAP chunk of BAG (a bag directory or .mcap file, e.g. "
        "left by a recorder killed with SIGKILL or a power cut) and write them as a new, "
        "complete rosbag2/MCAP bag. BAG itself is not modified. The new bag is written under a "
        "temporary name next to NEW and renamed when complete: a failure (e.g. a full disk) "
        "leaves nothing at NEW.")
    parser.add_argument("bag", type=Path, metavar="BAG", help="damaged bag")
    parser.add_argument("--out", type=Path, metavar="NEW", default=None,
                        help="new bag directory (default BAG-recovered; never overwritten)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Recover and report per topic.

    Raises:
        BagError: nothing recoverable, unreadable input, too little space, a failed write
            (one line and status 1 from :func:`kideepc_ros.cli.main`; no output is left).
    """
    report = recover(args.bag, args.out)
    total = sum(report.counts.values())
    print(f"recovered {total} messages from {report.source} into {report.output}")
    for topic, count in report.counts.items():
        print(f"  {topic}: {count}")
    if report.complete:
        print("the source bag was complete (nothing was cut off)")
    else:
        print(f"the source was truncated: {report.problem or 'no MCAP footer'}")
    if report.last_log_time:
        last = datetime.fromtimestamp(report.last_log_time / 1e9, tz=timezone.utc)
        print(f"last recovered message received at {last.isoformat()}")
    return 0
