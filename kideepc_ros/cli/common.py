"""What the subcommands share: help formatting, validated numbers, JSON output."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..core.config import ConfigError
from ..core.params import load_yaml
from ..report.comparison import json_safe


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Module docstrings as written, and each option's default shown where it has one."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (default is None or default is False or default == argparse.SUPPRESS
                or "default" in text or action.option_strings == []):
            return text
        return f"{text} (default: {default})"


def plain(docstring: str | None) -> str:
    """A module docstring as ``--help`` text: reStructuredText roles and literals unmarked."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", docstring or "")
    return text.replace("``", "'")


def _number(kind: type, low: float, strict: bool) -> Callable[[str], Any]:
    """An argparse type: a finite ``kind`` (int or float) >= ``low`` (> when ``strict``)."""
    relation = ">" if strict else ">="
    noun = "an integer" if kind is int else "a number"

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError as error:
            raise argparse.ArgumentTypeError(f"{text!r} is not {noun}") from error
        if not math.isfinite(value) or value < low or (strict and value == low):
            raise argparse.ArgumentTypeError(f"must be {relation} {low:g} (got {value})")
        return value

    parse.__name__ = f"{kind.__name__} {relation} {low:g}"
    return parse


positive_int = _number(int, 1, strict=False)
"""An integer >= 1."""
non_negative_int = _number(int, 0, strict=False)
"""An integer >= 0."""
positive_float = _number(float, 0.0, strict=True)
"""A finite number > 0."""
non_negative_float = _number(float, 0.0, strict=False)
"""A finite number >= 0."""


def no_progress(args: argparse.Namespace) -> bool:
    """No progress bar when asked (--no-progress) or when stderr is not a terminal, so that a
    redirected log holds no carriage-return frames."""
    return bool(getattr(args, "no_progress", False)) or not sys.stderr.isatty()


def write_json(path: Path, value: Any) -> Path:
    """``value`` as strict JSON (NaN -> null), indented, into ``path`` (parents created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_safe(value), indent=2) + "\n")
    return path


def empty_directory(path: Path, what: str = "--out") -> Path:
    """``path`` if it is a new or empty directory; ConfigError if it is a file or holds files."""
    path = Path(path)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise ConfigError(f"{what} {path} exists and is not an empty directory; choose another")
    return path


def assignments(items: list[str], option: str) -> dict[str, Any]:
    """``NAME=VALUE`` pairs (VALUE as YAML) of a repeatable ``option`` -> overrides; the
    names and values are validated where the settings are loaded."""
    overrides = {}
    for item in items:
        name, separator, value = item.partition("=")
        if not separator or not name.strip():
            raise ConfigError(f"{option}: {item!r} is not NAME=VALUE")
        overrides[name.strip()] = load_yaml(value)
    return overrides
