"""``kideepc faults``: a few fast scenarios through the command's function, and the files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kideepc_ros.cli import main
from kideepc_ros.cli.faults import COLUMNS, run_faults

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FAST = "odometry_dies,nan_odometry,param_typo,params_file_missing"


def test_fast_scenarios_pass_and_are_written(tmp_path: Path) -> None:
    out = tmp_path / "faults"
    rows = run_faults(out, FAST, echo=False)
    assert [row["scenario"] for row in rows] == FAST.split(",")
    for row in rows:
        assert row["passed"], row
        assert row["out_of_bounds"] == 0 and row["nan"] == 0, row
    dies, nan = rows[0], rows[1]
    assert 0.0 < dies["zero_s"] <= 0.3 and 0.0 < nan["zero_s"] <= 0.3
    assert dies["ticks"] > 0 and dies["stall_s"] < 0.5
    document = json.loads((out / "faults.json").read_text())
    assert document["columns"] == list(COLUMNS)
    assert [row["scenario"] for row in document["rows"]] == FAST.split(",")
    for key in ("expected", "observed", "passed", "zero_s", "out_of_bounds", "nan",
                "missing_ticks", "twist_minus_status", "stall_s"):
        assert all(key in row for row in document["rows"]), key
    table = (out / "faults.md").read_text()
    assert "| " + " | ".join(COLUMNS) + " |" in table
    assert table.count("| PASS |") == len(rows)
    assert (out / "logs" / "odometry_dies" / "controller.log").exists()


def test_list_and_unknown_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["faults", "--list"]) == 0
    listed = capsys.readouterr().out
    assert "odometry_dies" in listed and "huge_reference" in listed
    assert main(["faults", "--out", str(tmp_path / "x"), "--scenarios", "nope"]) == 2
    assert "unknown scenario(s) nope" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
