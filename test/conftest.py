"""Test tiers, decided here from what a test uses, and the fixtures the modules share.

The markers (``ros``, ``slow``, ``install``) are registered in ``setup.cfg`` with
``--strict-markers``. :func:`pytest_collection_modifyitems` marks a test

- ``ros`` if it uses a ROS fixture (:data:`ROS_FIXTURES`, directly or through another
  fixture) or its module starts nodes through the helpers of ``ros_fixtures.py``;
- ``install`` if its module is ``test_install_*.py`` (colcon and pip installs).

``slow`` and the ``ros`` of a module that starts nodes some other way (through the ``kideepc``
command line) are marked in the module. The rest is the fast tier::

    python -m pytest -q -m "not ros and not install and not slow" test
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from ros_fixtures import RosSession

ROS_FIXTURES = frozenset({"ros"})
"""Fixtures that start a ROS session (a leased domain, a probe node, child nodes)."""

HELPERS = "ros_fixtures"
"""The module of the ROS helpers: a test module that imports from it starts nodes."""


@pytest.fixture
def source_config() -> Path:
    """The committed ``config/`` directory (``config_dir()`` may be an installed copy)."""
    return Path(__file__).resolve().parents[1] / "config"


def kideepc(*args: str | Path) -> None:
    """Run ``kideepc ARGS --no-progress`` in this process; it must succeed."""
    from kideepc_ros.cli import main

    assert main([str(arg) for arg in args] + ["--no-progress"]) == 0


LAG_SWEEP = ("sweep", "--methods", "kideepc,nmpc", "--noise", "0:0,0.01:0.01", "--seeds", "2",
             "--steps", "40")
"""The arguments of :func:`lag_sweep` (``--jobs`` and ``--out`` aside)."""


@pytest.fixture(scope="session")
def lag_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``--out`` of one small :data:`LAG_SWEEP` on two processes; read it, do not change
    it (copy it first)."""
    out = tmp_path_factory.mktemp("lag_sweep") / "sweep"
    kideepc(*LAG_SWEEP, "--jobs", "2", "--out", out)
    return out


@pytest.fixture(scope="session")
def nmpc_bench(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The ``--out`` of a short ``kideepc bench`` of the NMPC on RTI/DAQP and IPOPT."""
    out = tmp_path_factory.mktemp("nmpc_bench") / "bench"
    kideepc("bench", "--steps", "15", "--methods", "nmpc", "--solvers", "rti/daqp", "ipopt",
            "--out", out)
    return out


@pytest.fixture
def ros(tmp_path: Path) -> Iterator[RosSession]:
    """A ROS session for one test (see ``ros_fixtures.ros_session``)."""
    from ros_fixtures import ros_session  # rclpy is loaded for the ROS tier only

    with ros_session(tmp_path) as session:
        yield session


def _starts_nodes(module: object) -> bool:
    return any(getattr(value, "__module__", None) == HELPERS for value in vars(module).values())


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark each test ``ros`` and ``install`` from what it uses (see the module docstring)."""
    for item in items:
        module = getattr(item, "module", None)
        if ROS_FIXTURES & set(getattr(item, "fixturenames", ())) or (
                module is not None and _starts_nodes(module)):
            item.add_marker(pytest.mark.ros)
        if item.path.name.startswith("test_install_"):
            item.add_marker(pytest.mark.install)
