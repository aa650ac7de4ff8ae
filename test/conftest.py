"""Test tiers and what only the configuration tests share.

The markers (``ros``, ``slow``, ``install``) are registered in ``setup.cfg`` with
``--strict-markers``; every module sets ``pytestmark``. The fast tier::

    python -m pytest -q -m "not ros and not install and not slow" test

The ROS fixtures stay in ``ros_fixtures.py`` (imported by the modules that start nodes).
"""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture
def source_config() -> Path:
    """The committed ``config/`` directory (``config_dir()`` may be an installed copy)."""
    return Path(__file__).resolve().parents[1] / "config"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Every test module states its tier (``pytestmark``), so none lands in the fast tier by
    omission."""
    missing = sorted({item.module.__name__ for item in items
                      if item.module is not None and not hasattr(item.module, "pytestmark")})
    if missing:
        raise pytest.UsageError(f"test module(s) without a pytestmark tier line: "
                                f"{', '.join(missing)} (see test/conftest.py)")
