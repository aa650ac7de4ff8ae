"""What a figure was measured on: machine, libraries, and the BLAS kernel numpy runs.

Recorded in every ``metrics.json`` and ``bench.json``. Two installs gave 0.43 m and 0.72 m for
the same 5000-step DeePC study while KiDeePC agreed to 0.1 mm: DeePC's closed loop is chaotic,
so rounding differences in the dense linear algebra (OpenBLAS picks its kernels for the CPU
at run time: e.g. SkylakeX with AVX-512, Haswell with AVX2) grow into different trajectories.
"""

from __future__ import annotations

import ctypes
import glob
import os
import platform
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

PACKAGES = ("casadi", "numpy", "ros-jazzy-rclpy", "mcap", "rosbags")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _cpu_flags() -> list[str]:
    """The vector extensions that decide the BLAS kernels (Linux only, else [])."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return []
    flags = next((line.split(":", 1)[1].split() for line in text.splitlines()
                  if line.startswith("flags")), [])
    return sorted(flag for flag in set(flags) if flag in ("avx", "avx2", "fma", "avx512f"))


def blas() -> dict[str, Any]:
    """numpy's BLAS build and, for OpenBLAS, the kernel it chose on this CPU."""
    info: dict[str, Any] = {}
    try:
        build = np.show_config(mode="dicts").get("Build Dependencies", {}).get("blas", {})
        info = {"name": build.get("name"), "version": build.get("version"),
                "configuration": build.get("openblas configuration")}
    except (TypeError, ValueError):  # older numpy: no dict mode
        pass
    libraries = glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs",
                                       "*openblas*"))
    for path in libraries:  # scipy-openblas (numpy's wheels) exports its core name
        try:
            library = ctypes.CDLL(path)
            for name in ("scipy_openblas_get_corename64_", "openblas_get_corename"):
                if hasattr(library, name):
                    function = getattr(library, name)
                    function.restype = ctypes.c_char_p
                    info["core"] = function().decode()
                    break
        except OSError:
            continue
    info["threads"] = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    info["coretype_override"] = os.environ.get("OPENBLAS_CORETYPE")
    return info


def machine_info() -> dict[str, Any]:
    """Cores, CPU, Python, platform, package versions and the BLAS kernel."""
    versions = {}
    for package in PACKAGES:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            versions[package] = None
    return {"cores": os.cpu_count(), "cpu_model": _cpu_model(), "cpu_flags": _cpu_flags(),
            "python": sys.version.split()[0], "platform": platform.platform(),
            "versions": versions, "blas": blas()}
