"""`kideepc sweep`: finished runs are stored as they finish and reused; Ray gives the same
figures as the process pool."""

import json
import shutil

import pytest
from conftest import LAG_SWEEP

from kideepc_ros.cli import main
from kideepc_ros.cli.sweep import CellStore

ARGS = [*LAG_SWEEP, "--no-progress"]


TIMINGS = ("solve_ms", "work_ms")  # wall-clock figures: the only ones that may differ


def figures(report: dict) -> list[dict]:
    return [{k: v for k, v in run.items() if k not in TIMINGS} for run in report["runs"]]


def sweep(out, *extra) -> dict:
    assert main([*ARGS, "--out", str(out), *extra]) == 0
    return json.loads((out / "sweep.json").read_text())


def test_an_interrupted_sweep_resumes_without_rerunning_finished_runs(tmp_path, lag_sweep):
    out = tmp_path / "sweep"
    shutil.copytree(lag_sweep, out)  # a finished LAG_SWEEP on two processes
    first = json.loads((out / "sweep.json").read_text())
    cells = sorted((out / "cells").glob("*.json"))
    assert first["reused"] == 0 and len(cells) == len(first["runs"]) == 8
    kept = {path: path.stat().st_mtime_ns for path in cells[2:]}
    for lost in cells[:2]:  # as if the sweep had been killed before these finished
        lost.unlink()
    second = sweep(out, "--jobs", "1")
    assert second["reused"] == 6
    assert second["table"] == first["table"] and figures(second) == figures(first)
    assert all(path.stat().st_mtime_ns == stamp for path, stamp in kept.items())
    assert sorted((out / "cells").glob("*.json")) == cells
    pivot = (out / "sweep_by_method.md").read_text().splitlines()
    assert pivot[2] == "| plant | loop [s] | noise (pose / twist std) | kideepc | nmpc |"
    quiet = {(t["method"]): t["mean_error_m"] for t in first["table"] if t["pose_std"] == 0}
    assert pivot[4] == f"| lag | 40 | 0 / 0 | {quiet['kideepc']:.4f} | {quiet['nmpc']:.4f} |"


def test_an_edited_configuration_is_not_served_from_the_store(tmp_path):
    config = tmp_path / "controller.yaml"
    config.write_text("controller:\n  ros__parameters:\n    horizon: 30\n")
    job = {"plant": "lag", "period": 40.0, "method": "kideepc", "level": (0.0, 0.0),
           "seed": 0, "steps": 40}
    before = CellStore(tmp_path / "cells", config, None).key(job)
    assert CellStore(tmp_path / "cells", config, None).key(job) == before
    config.write_text("controller:\n  ros__parameters:\n    horizon: 20\n")
    assert CellStore(tmp_path / "cells", config, None).key(job) != before
    assert CellStore(tmp_path / "cells", None, None).key({**job, "seed": 1}) != \
        CellStore(tmp_path / "cells", None, None).key(job)


@pytest.mark.slow
def test_ray_gives_the_process_pool_figures_to_the_last_digit(tmp_path, lag_sweep):
    pytest.importorskip("ray", reason="the 'cluster' extra is not installed")
    pool = json.loads((lag_sweep / "sweep.json").read_text())  # on two processes
    ray = sweep(tmp_path / "ray", "--ray")
    assert ray["reused"] == 0
    assert figures(ray) == figures(pool) and ray["table"] == pool["table"]
    assert (tmp_path / "ray" / "sweep.md").read_text() == (lag_sweep / "sweep.md").read_text()


def test_set_changes_every_run_and_is_part_of_the_stored_key(tmp_path, lag_sweep):
    job = {"plant": "lag", "period": 40.0, "method": "kideepc", "level": (0.0, 0.0),
           "seed": 0, "steps": 40}
    store = CellStore(tmp_path / "cells", None, None)
    assert store.key({**job, "set": {}, "sim_set": {}}) == store.key(job)  # old cells stay
    assert store.key({**job, "set": {"data_length": 300}}) != store.key(job)
    assert store.key({**job, "sim_set": {"tau_v": 0.4}}) != store.key(job)
    longer = sweep(tmp_path / "longer", "--methods", "kideepc", "--noise", "0:0", "--seeds", "1",
                   "--set", "data_length=300", "--sim-set", "tau_v=0.4")
    default = json.loads((lag_sweep / "sweep.json").read_text())
    assert longer["set"] == {"data_length": 300} and longer["sim_set"] == {"tau_v": 0.4}
    run, = longer["runs"]
    same_cell, = [r for r in default["runs"]
                  if r["method"] == "kideepc" and r["pose_std"] == 0 and r["seed"] == 0]
    assert run["mean_error_m"] != same_cell["mean_error_m"]  # another collection, another lag
    header = (tmp_path / "longer" / "sweep.md").read_text().splitlines()[0]
    assert "--set data_length=300 in every run." in header
    assert "--sim-set tau_v=0.4 in every run." in header
    stored, = (tmp_path / "longer" / "cells").glob("*.json")
    assert json.loads(stored.read_text())["job"]["set"] == {"data_length": 300}


def test_a_bad_set_fails_before_any_run_naming_the_parameter(tmp_path, capsys):
    assert main([*ARGS, "--out", str(tmp_path / "bad"), "--set", "data_length=-3"]) != 0
    assert "parameter 'data_length' must be >= 2" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()
    assert main([*ARGS, "--out", str(tmp_path / "bad"), "--set", "horizon"]) != 0
    assert "--set: 'horizon' is not NAME=VALUE" in capsys.readouterr().err
