"""Finding and reading the ROS 2 params files into validated settings.

:func:`load_controller_settings` and :func:`load_sim_settings` read the packaged
``config/<node>.yaml`` (found by :func:`config_dir`) or a given file, with overrides on top.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path
from typing import Any

import yaml

from .config import NODE_SETTINGS, ConfigError, ControllerSettings, SimSettings
from .validation import from_mapping

PACKAGE = "kideepc_ros"


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2's floats: ``1e-7`` (no dot) is a number, as rcl's
    parameter parser reads it, not the string YAML 1.1 makes of it."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def load_yaml(text: str) -> Any:
    """A YAML document (a params file, a ``--set`` value) as rcl reads it: YAML 1.2 floats."""
    return yaml.load(text, Loader=_Loader)  # noqa: S506 (a SafeLoader subclass)


def _flatten(params: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in params.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat


def read_params_file(path: str | os.PathLike, node_name: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node_name`` (or ``/**``) in a ROS 2 params YAML file."""
    path = Path(path)
    try:
        document = load_yaml(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(f"cannot read parameter file {path}: {error}") from error
    for key in (node_name, f"/{node_name}", "/**"):
        section = document.get(key)
        if isinstance(section, dict) and "ros__parameters" in section:
            params = dict(_flatten(section["ros__parameters"] or {}))
            params.pop("use_sim_time", None)
            return params
    raise ConfigError(f"{path} has no '{node_name}: ros__parameters:' section")


def config_dir() -> Path:
    """Directory holding the packaged ``controller.yaml`` and ``ugv_sim.yaml``.

    Looked up, in order: ``$KIDEEPC_CONFIG_DIR``; the ament index (colcon install, or a
    pip install whose prefix is on ``AMENT_PREFIX_PATH``); ``<sys.prefix>/share/kideepc_ros``
    (``pip install .``); the source tree (``pip install -e .``).
    """
    candidates: list[Path] = []
    if os.environ.get("KIDEEPC_CONFIG_DIR"):
        candidates.append(Path(os.environ["KIDEEPC_CONFIG_DIR"]))
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        candidates.append(Path(prefix) / "share" / PACKAGE / "config")
    candidates.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    candidates.append(Path(__file__).resolve().parents[2] / "config")
    for candidate in candidates:
        if (candidate / "controller.yaml").is_file():
            return candidate
    raise ConfigError("cannot find the kideepc_ros config directory; looked in "
                      + ", ".join(str(c) for c in candidates)
                      + " (set KIDEEPC_CONFIG_DIR)")


def load_settings(node_name: str, path: str | os.PathLike | None = None,
                  overrides: dict[str, Any] | None = None) -> Any:
    """Settings of node ``node_name`` (a key of :data:`NODE_SETTINGS`) from a params file
    (default: the packaged ``<node_name>.yaml``), with ``overrides`` on top."""
    path = Path(path) if path else config_dir() / f"{node_name}.yaml"
    values = read_params_file(path, node_name)
    values.update(overrides or {})
    return from_mapping(NODE_SETTINGS[node_name], values, source=str(path))


def load_controller_settings(path: str | os.PathLike | None = None,
                             overrides: dict[str, Any] | None = None) -> ControllerSettings:
    """Settings of node ``controller`` from a params file (default: the packaged one)."""
    return load_settings("controller", path, overrides)


def load_sim_settings(path: str | os.PathLike | None = None,
                      overrides: dict[str, Any] | None = None) -> SimSettings:
    """Settings of node ``ugv_sim`` from a params file (default: the packaged one)."""
    return load_settings("ugv_sim", path, overrides)
