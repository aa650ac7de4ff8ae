"""The ``kideepc`` command: one CLI with a subcommand per job.

Each subcommand lives in its own module exposing ``add_parser(subparsers)`` which registers
its arguments and sets ``func`` (a callable taking the parsed namespace and returning the exit
status). Only the module of the subcommand being run is imported, so the ROS-free
``kideepc experiment`` never loads rclpy. Errors map to exit codes in one place
(:data:`EXIT_CODES`): a subcommand raises, :func:`main` prints one line and exits.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .. import __version__
from ..core.config import ConfigError

SUBCOMMANDS = {
    "experiment": "closed-loop simulation offline (no ROS), like the paper's Sec. III",
    "demo": "run ugv_sim + controller (+ recorder) in an isolated ROS domain and report",
    "analyze": "metrics and Fig. 1/Fig. 2 from recorded bags",
    "bench": "solve-time benchmark (method x solver, sweeps over T and N)",
    "recover": "write a complete bag from a truncated one (recorder killed)",
    "sweep": "methods x odometry-noise levels x seeds offline, in parallel: table and plot",
    "faults": "fault scenarios against the controller node: one pass/fail row each",
    "watch": "check a running controller's tracking from its odometry, as an independent "
             "subscriber",
    "view": "live view of a running controller in Foxglove (WebSocket protocol)",
    "results": "measure and write the tables of docs/results.md from the runs' files",
}
"""Subcommand -> one-line help (shown without importing the subcommand)."""

EXIT_CODES: tuple[tuple[type[BaseException], int], ...] = (
    (ConfigError, 2),
    (KeyboardInterrupt, 130),
)
"""Exception -> exit status (first match wins); BagError (status 1) is added lazily."""


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; the full arguments of subcommand ``only`` (all if None)."""
    parser = argparse.ArgumentParser(
        prog="kideepc", description="KiDeePC for mobile robots: offline experiments, ROS 2 "
        "demos, bag analysis and benchmarks.")
    parser.add_argument("--version", action="version", version=f"kideepc {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, summary in SUBCOMMANDS.items():
        if only is None or name == only:
            importlib.import_module(f"kideepc_ros.cli.{name}").add_parser(subparsers)
        else:
            subparsers.add_parser(name, help=summary)
    return parser


def _command(argv: list[str]) -> str | None:
    """The subcommand named in ``argv`` (the first word that is one), else None."""
    return next((word for word in argv if word in SUBCOMMANDS), None)


def _exit_code(error: BaseException) -> int | None:
    from ..bag import BagError  # imported here: only a failing command needs it

    for kind, code in (*EXIT_CODES, (BagError, 1)):
        if isinstance(error, kind):
            return code
    return None


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``kideepc``."""
    argv = sys.argv[1:] if argv is None else argv
    command = _command(argv)
    # With a subcommand only its module is imported; without one, none is.
    try:
        args = build_parser(only=command or "").parse_args(argv)
    except SystemExit as error:  # argparse: --help, --version (0) or a usage error (2)
        return int(error.code or 0)
    try:
        return int(args.func(args) or 0)
    except (Exception, KeyboardInterrupt) as error:  # mapped to a status, else re-raised
        code = _exit_code(error)
        if code is None:
            raise
        text = "interrupted" if isinstance(error, KeyboardInterrupt) else str(error)
        print(f"kideepc {args.command}: {text}", file=sys.stderr)
        return code


if __name__ == "__main__":
    sys.exit(main())
