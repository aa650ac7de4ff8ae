"""Rendering ``config/<node>.yaml`` from the settings specs, and its command line.

``python -m kideepc_ros.core.render_params --write config/`` writes the files; ``--check DIR``
exits 1 if a file differs from its rendering.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Any

import yaml

from .config import NODE_SETTINGS, constraints_text, field_specs, ros_type

PARAMS_FILE_HEADERS = {
    "controller": "Controller node parameters (ROS 2 params file). Values are the paper's "
                  "(Zhang & Kayacan,\nSec. III) except where marked (ours). The offline tools "
                  "(kideepc experiment/bench) read this\nsame file.",
    "ugv_sim": "Simulated UGV parameters (ROS 2 params file): the paper's plant, Sec. III.",
    "recorder": "MCAP recorder parameters (ROS 2 params file).",
    "replay": "Bag replay parameters (ROS 2 params file).",
}
"""First comment lines of ``config/<node>.yaml``."""

_RENDERED_NOTE = ("Rendered from the specs in kideepc_ros/core/config.py by\n"
                  "`python -m kideepc_ros.core.render_params --write config/`: change a default "
                  "or a description\nthere, not here. Each entry: description, [ROS type], "
                  "unit, allowed range.")

_PLAIN_STRING = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


def _yaml_float(x: float) -> str:
    """Shortest text that both YAML 1.1 (PyYAML) and the rcl parser read back as ``x``."""
    if not math.isfinite(x):
        raise ValueError(f"cannot render {x!r} as a parameter default")
    if x == 0.0 or 1e-3 <= abs(x) < 1e5:
        return repr(x)  # 0.05, 40.0: repr never uses an exponent in this range
    for digits in range(17):
        text = f"{x:.{digits}e}"
        if float(text) == x:
            break
    mantissa, exponent = text.split("e")
    if "." not in mantissa:  # YAML 1.1 reads 1e-06 as a string; 1.0e-6 is a float
        mantissa += ".0"
    return f"{mantissa}e{exponent[0]}{int(exponent[1:])}"


def yaml_value(value: Any) -> str:
    """A parameter value as the params files write it (reads back equal, lists inline)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _yaml_float(value)
    if isinstance(value, str):
        if _PLAIN_STRING.match(value) and yaml.safe_load(value) == value:
            return value
        return json.dumps(value)  # a JSON string is a YAML double-quoted scalar
    if isinstance(value, list):
        return "[" + ", ".join(yaml_value(v) for v in value) + "]"
    raise TypeError(f"cannot render {value!r} as a parameter default")


def render_params_yaml(settings_type: type, node_name: str, header: str = "") -> str:
    """A ROS 2 params file of ``settings_type``'s defaults for node ``node_name``.

    Each parameter is preceded by a comment line: description, ROS type, unit and allowed
    range. ``header`` becomes the first comment lines.
    :func:`~kideepc_ros.core.params.read_params_file` reads the text back to the defaults
    exactly.
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"{node_name}:", "  ros__parameters:"]
    defaults = settings_type()
    for f in field_specs(settings_type):
        comment = f"{f.metadata['description']}. [{ros_type(f)}] unit: {f.metadata['unit']}"
        if constraints_text(f):
            comment += f"; {constraints_text(f)}"
        lines += [f"    # {comment}", f"    {f.name}: {yaml_value(getattr(defaults, f.name))}"]
    return "\n".join(lines) + "\n"


def params_file_text(node_name: str) -> str:
    """The text ``config/<node_name>.yaml`` must have (header, note, rendered specs)."""
    header = f"{PARAMS_FILE_HEADERS[node_name]}\n{_RENDERED_NOTE}"
    return render_params_yaml(NODE_SETTINGS[node_name], node_name, header)


def write_params_files(directory: str | os.PathLike) -> list[Path]:
    """Render ``<node>.yaml`` of every node of :data:`NODE_SETTINGS` into ``directory``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for node_name in NODE_SETTINGS:
        path = directory / f"{node_name}.yaml"
        path.write_text(params_file_text(node_name))
        written.append(path)
    return written


def stale_params_files(directory: str | os.PathLike) -> list[Path]:
    """The ``<node>.yaml`` files in ``directory`` that differ from their rendering."""
    directory = Path(directory)
    return [directory / f"{n}.yaml" for n in NODE_SETTINGS
            if not (directory / f"{n}.yaml").is_file()
            or (directory / f"{n}.yaml").read_text() != params_file_text(n)]


def main(argv: list[str] | None = None) -> int:
    """``python -m kideepc_ros.core.render_params --write DIR`` (or ``--check DIR``)."""
    parser = argparse.ArgumentParser(prog="python -m kideepc_ros.core.render_params",
                                     description="Render the nodes' params YAML files from "
                                                 "the settings specs.")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", metavar="DIR", help="write <node>.yaml for every node")
    group.add_argument("--check", metavar="DIR",
                       help="exit 1 if a file in DIR differs from its rendering")
    args = parser.parse_args(argv)
    if args.write:
        for path in write_params_files(args.write):
            print(f"wrote {path}")
        return 0
    stale = stale_params_files(args.check)
    for path in stale:
        print(f"{path} is not the rendering of the specs; run python -m "
              f"kideepc_ros.core.render_params --write {args.check}", file=sys.stderr)
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
