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

