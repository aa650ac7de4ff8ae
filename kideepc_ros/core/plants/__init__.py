"""The simulated robots, one family (see ``docs`` and each module): :func:`make_plant` builds
the one ``SimSettings.plant`` names."""

from __future__ import annotations

from ..config import SimSettings
from .analytic import Drive, DrivePlant, LagPlant, drive_for, input_delay
from .base import HeldCommand, Plant

__all__ = ["Drive", "DrivePlant", "HeldCommand", "LagPlant", "Plant", "drive_for",
           "input_delay", "make_plant"]


def make_plant(settings: SimSettings) -> Plant:
    """The plant ``settings.plant`` names, built from ``settings``."""
    if settings.plant in ("lag", "payload"):
        return LagPlant(settings)
    if settings.plant == "mujoco":
        from .mujoco_robot import MujocoPlant  # noqa: PLC0415 (mujoco loads only when asked)

        return MujocoPlant(settings)
    return DrivePlant(settings)
