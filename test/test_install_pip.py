"""``pip install .`` (not editable): console scripts work and find ``share/kideepc_ros/config``.

The package goes into a fresh venv without its dependencies; those are made visible by a
``.pth`` line pointing at this interpreter's site-packages (which does not make the editable
kideepc_ros visible: ``.pth`` files there are not processed), so nothing is downloaded.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from kideepc_ros.launch.domain import lease_domain
from kideepc_ros.launch.processes import isolated_env

pytestmark = [pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A venv holding a plain ``pip install .`` of a copy of the package."""
    base = tmp_path_factory.mktemp("pip_install")
    source = base / "src"
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "__pycache__", "*.egg-info", "build", "install", "log", "runs", "test"))
    target = base / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(target)], check=True, timeout=120)
    site = next((target / "lib").glob("python3*/site-packages"))
    (site / "kideepc_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    # What `pip install .` does: build a wheel (with this environment's setuptools, so that
    # nothing is fetched), then install it.
    dist = base / "dist"
    result = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                             "--no-build-isolation", "-w", str(dist), str(source)],
                            capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    result = subprocess.run([str(target / "bin" / "python"), "-m", "pip", "install", "-q",
                             "--no-deps", *map(str, dist.glob("*.whl"))],
                            capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    shutil.rmtree(source)  # the install must not rely on the source tree
    return target


def test_config_is_installed_under_share(venv: Path) -> None:
    result = subprocess.run(
        [str(venv / "bin" / "python"), "-c",
         "import kideepc_ros, sys; from kideepc_ros.core.params import config_dir; "
         "print(kideepc_ros.__file__); print(config_dir()); print(sys.prefix)"],
        capture_output=True, text=True, timeout=60, check=True, cwd=venv)
    package_file, config, prefix = result.stdout.split()
    assert package_file.startswith(str(venv))
    assert Path(config) == Path(prefix) / "share" / "kideepc_ros" / "config"
    assert (Path(config) / "controller.yaml").is_file()


def test_console_scripts_run_from_the_install(venv: Path) -> None:
    for script in ("controller", "ugv_sim", "recorder", "replay", "kideepc"):
        assert (venv / "bin" / script).is_file(), script
    result = subprocess.run([str(venv / "bin" / "kideepc"), "experiment", "--method", "nmpc",
                             "--steps", "5", "--out", str(venv / "run"), "--no-progress"],
                            capture_output=True, text=True, timeout=300, check=False,
                            cwd=venv)
    assert result.returncode == 0, result.stderr
    with lease_domain() as lease:
        result = subprocess.run([str(venv / "bin" / "controller"), "--ros-args", "-p",
                                 "horizon:=0"], env=isolated_env(lease.domain_id),
                                capture_output=True, text=True, timeout=120, check=False,
                                cwd=venv)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "'horizon' must be >= 1" in result.stderr
    assert "Traceback" not in result.stderr
