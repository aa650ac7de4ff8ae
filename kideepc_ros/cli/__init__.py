"""The ``kideepc`` command: one CLI with a subcommand per job.

Each subcommand lives in its own module exposing ``add_parser(subparsers)`` which registers
its arguments and sets ``func`` (a callable taking the parsed namespace and returning the exit
status).
"""

from __future__ import annotations

import argparse
import importlib
import sys

SUBCOMMANDS = ("experiment", "demo", "analyze", "bench", "recover")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="kideepc", description="KiDeePC for mobile robots: offline experiments, ROS 2 "
        "demos, bag analysis and benchmarks.")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"kideepc_ros.cli.{name}")
        except ModuleNotFoundError as error:
            if error.name != f"kideepc_ros.cli.{name}":
                raise
            continue
        module.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``kideepc``."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
