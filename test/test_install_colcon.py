"""``colcon build`` of the package in a temporary workspace, then the executables resolved and
started exactly the way ``ros2 run kideepc_ros <name>`` does (no ros2 CLI here)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kideepc_ros.launch import processes
from kideepc_ros.launch.domain import lease_domain

pytestmark = [pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "kideepc_ros"
PYTHON_DIR = f"python{sys.version_info.major}.{sys.version_info.minor}"


def ros2_run_executable(package: str, name: str, ament_prefix_path: str) -> Path:
    """What ``ros2 run package name`` would execute.

    As ros2run/ament_index do: the first prefix on AMENT_PREFIX_PATH holding the marker
    ``share/ament_index/resource_index/packages/<package>`` is the package's prefix; the
    executable is ``<prefix>/lib/<package>/<name>``, a file with the executable bit.
    """
    for prefix in filter(None, ament_prefix_path.split(os.pathsep)):
        marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / package
        if marker.is_file():
            candidate = Path(prefix) / "lib" / package / name
            if candidate.is_file() and os.access(candidate, os.X_OK):
                return candidate
            raise FileNotFoundError(f"No executable found: {candidate}")
    raise LookupError(f"Package '{package}' not found on AMENT_PREFIX_PATH")


@pytest.fixture(scope="module")
def install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The install prefix of ``colcon build`` of a copy of the package."""
    workspace = tmp_path_factory.mktemp("colcon_ws")
    shutil.copytree(ROOT, workspace / "src" / PACKAGE, ignore=shutil.ignore_patterns(
        ".git", ".venv", "__pycache__", "*.egg-info", "build", "install", "log", "runs", "out",
        ".pytest_cache", ".ruff_cache", "test"))
    colcon = shutil.which("colcon") or str(Path(sys.executable).parent / "colcon")
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}"
               f"{os.environ.get('PATH', '')}")
    result = subprocess.run([colcon, "build", "--base-paths", "src"], cwd=workspace, env=env,
                            capture_output=True, text=True, timeout=600, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    return workspace / "install" / PACKAGE


def _install_env(prefix: Path, domain_id: int) -> dict[str, str]:
    env = processes.isolated_env(domain_id)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(prefix), sys.prefix])
    env["PYTHONPATH"] = str(prefix / "lib" / PYTHON_DIR / "site-packages")
    env.pop("KIDEEPC_CONFIG_DIR", None)
    return env


def test_install_layout(install: Path) -> None:
    for name in ("controller", "ugv_sim"):
        executable = install / "lib" / PACKAGE / name
        assert executable.is_file() and os.access(executable, os.X_OK), executable
    marker = install / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
    assert marker.is_file()
    assert (install / "share" / PACKAGE / "package.xml").is_file()
    configs = sorted(p.name for p in (install / "share" / PACKAGE / "config").glob("*.yaml"))
    assert configs == ["controller.yaml", "recorder.yaml", "replay.yaml", "ugv_sim.yaml"]


def test_install_is_what_runs(install: Path) -> None:
    """With the install's environment the package and its config come from the install."""
    with lease_domain() as lease:
        probe = ("import kideepc_ros; from kideepc_ros.core.params import config_dir; "
                 "print(kideepc_ros.__file__); print(config_dir())")
        result = subprocess.run([sys.executable, "-c", probe], cwd=install,
                                env=_install_env(install, lease.domain_id), capture_output=True,
                                text=True, timeout=60, check=True)
    module, config = result.stdout.split()
    assert Path(module).is_relative_to(install), module
    assert Path(config) == install / "share" / PACKAGE / "config"


def test_ros2_run_resolution_and_start(install: Path) -> None:
    with lease_domain() as lease:
        env = _install_env(install, lease.domain_id)
        controller = ros2_run_executable(PACKAGE, "controller", env["AMENT_PREFIX_PATH"])
        sim = ros2_run_executable(PACKAGE, "ugv_sim", env["AMENT_PREFIX_PATH"])
        assert controller == install / "lib" / PACKAGE / "controller"
        assert sim == install / "lib" / PACKAGE / "ugv_sim"

        # The generated script runs (its entry-point lookup must not fail) and the node
        # refuses a bad parameter by name.
        result = subprocess.run([str(controller), "--ros-args", "-p", "horizon:=0"], env=env,
                                cwd=install, capture_output=True, text=True, timeout=120,
                                check=False)
        output = result.stdout + result.stderr
        assert result.returncode == 2, output
        assert "'horizon'" in output and "Traceback" not in output, output

        # The sim starts with the packaged parameters and ends cleanly on SIGINT.
        log = install.parent.parent / "ugv_sim.log"
        process = processes.start([str(sim)], env, log, cwd=install)
        try:
            deadline = time.monotonic() + 60.0
            while "UGV sim:" not in log.read_text() and time.monotonic() < deadline:
                assert process.poll() is None, log.read_text()
                time.sleep(0.1)
            assert "UGV sim:" in log.read_text()
            process.send_signal(signal.SIGINT)
            assert process.wait(30) == 0, log.read_text()
        finally:
            processes.stop(process)
        assert "Traceback" not in log.read_text()
