"""The problem of a method and a Hankel form: :func:`build_problem`."""

from __future__ import annotations

from .config import ControllerSettings
from .problems import Problem, TrueModel
from .problems_hankel import build_deepc, build_kideepc
from .problems_nmpc import build_model_nmpc, build_nmpc
from .problems_reduced import build_deepc_reduced, build_kideepc_reduced

BUILDERS = {"kideepc": build_kideepc, "deepc": build_deepc, "nmpc": build_nmpc}


REDUCED_BUILDERS = {"kideepc": build_kideepc_reduced, "deepc": build_deepc_reduced}


def build_problem(settings: ControllerSettings, truth: TrueModel | None = None) -> Problem:
    """The problem of ``settings.method`` (in ``settings.hankel_form``), built once.

    ``truth``: the plant's drive and input delay, for ``nmpc_model: true`` (required then).
    """
    if settings.method == "nmpc" and settings.nmpc_model == "identified":
        return build_model_nmpc(settings)
    if settings.method == "nmpc" and settings.nmpc_model == "true":
        if truth is None:
            raise ValueError("nmpc_model: true needs the plant's model (only the offline "
                             "tools and ugv_sim know it)")
        return build_model_nmpc(settings, truth.drive, truth.delay)
    if settings.hankel_form == "reduced" and settings.method in REDUCED_BUILDERS:
        return REDUCED_BUILDERS[settings.method](settings)
    return BUILDERS[settings.method](settings)
