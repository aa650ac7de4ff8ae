"""``kideepc faults``: what the command adds to the scenarios (files, columns, --list, names).

Whether the scenarios pass is ``test_nodes_faults.py``'s; here two that start no rig (a bad
start each) go through the command's function and its command line.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kideepc_ros.cli import main
from kideepc_ros.cli.faults import COLUMNS, run_faults
from kideepc_ros.launch.faults import SCENARIOS

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FAST = "param_typo,params_file_missing"


def test_rows_are_written_as_json_and_markdown(tmp_path: Path) -> None:
    out = tmp_path / "faults"
    rows = run_faults(out, FAST, echo=False)
    assert [row["scenario"] for row in rows] == FAST.split(",")
    document = json.loads((out / "faults.json").read_text())
    assert document["columns"] == list(COLUMNS)
    assert [row["scenario"] for row in document["rows"]] == FAST.split(",")
    for key in ("expected", "observed", "passed", "zero_s", "out_of_bounds", "nan",
                "missing_ticks", "twist_minus_status", "stall_s", "seconds", "facts"):
        assert all(key in row for row in document["rows"]), key
    table = (out / "faults.md").read_text()
    assert "| " + " | ".join(COLUMNS) + " |" in table
    assert f"{sum(r['passed'] for r in rows)}/{len(rows)} scenarios pass." in table
    assert table.count("| PASS |") + table.count("| FAIL |") == len(rows)
    assert (out / "logs" / "param_typo" / "controller.log").exists()


def test_command_line_exit_status(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["faults", "--out", str(tmp_path / "run"), "--scenarios", "param_typo"])
    printed = capsys.readouterr().out
    assert "param_typo" in printed and str(tmp_path / "run" / "faults.md") in printed
    passed = json.loads((tmp_path / "run" / "faults.json").read_text())["rows"][0]["passed"]
    assert code == (0 if passed else 1)


def test_list_and_unknown_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["faults", "--list"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in listed] == [s.name for s in SCENARIOS]
    assert main(["faults", "--out", str(tmp_path / "x"), "--scenarios", "nope"]) == 2
    assert "unknown scenario(s) nope" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
