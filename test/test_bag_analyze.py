"""``kideepc analyze`` and ``kideepc recover`` on synthetic bags (no ROS needed)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import expected_metrics, synthetic_records, write_run_bag

from kideepc_ros.cli import main
from kideepc_ros.core.metrics import timing_ms

PNG = b"\x89PNG\r\n\x1a\n"


def _assert_png(path: Path) -> None:
    assert path.exists(), path
    data = path.read_bytes()
    assert data.startswith(PNG) and len(data) > 10_000, (path, len(data))


def _assert_close(actual: dict, expected: dict) -> None:
    for key, value in expected.items():
        if isinstance(value, dict):
            _assert_close(actual[key], value)
        elif isinstance(value, float):
            assert actual[key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
        else:
            assert actual[key] == value, key


def test_analyze_reproduces_core_metrics_and_draws_both_figures(tmp_path: Path) -> None:
    records = synthetic_records(fail_every=25)
    write_run_bag(tmp_path / "run" / "bag", records)
    assert main(["analyze", str(tmp_path / "run" / "bag"), "--out", str(tmp_path / "out")]) == 0

    out = tmp_path / "out" / "run" / "bag"
    result = json.loads((out / "metrics.json").read_text())
    expected = expected_metrics(records, "kideepc")
    _assert_close(result, expected)
    assert set(expected) <= set(result)
    assert result["steps"] == 200 and result["solver_failures"] == 8
    tracking = [r for r in records if r.phase == "tracking"]
    assert result["deadline_misses"] == tracking[-1].deadline_misses == 4
    assert result["stamp_mismatches"] == 1
    _assert_close(result["work_ms"], timing_ms(np.array([r.work_ms / 1e3 for r in tracking])))
    _assert_close(result["jitter_ms"], timing_ms(np.array([r.jitter_ms / 1e3 for r in tracking])))
    assert result["messages"]["/diagnostics"] == len(records)
    assert result["notes"] == []
    _assert_png(out / "fig1_tracking.png")
    _assert_png(out / "fig2_inputs.png")

    assert main(["analyze", str(tmp_path / "run" / "bag"), "--steps", "150", "--out",
                 str(tmp_path / "first150")]) == 0  # the first N steps, as a live run counted
    first = json.loads((tmp_path / "first150" / "run" / "bag" / "metrics.json").read_text())
    _assert_close(first, expected_metrics([r for r in records if r.tracking_step < 150],
                                          "kideepc"))
    assert first["steps"] == 150


@pytest.mark.slow  # over 10 s in the fast tier
def test_two_bags_give_the_papers_table_side_by_side(tmp_path: Path) -> None:
    kideepc = synthetic_records("kideepc", noise=0.03, seed=1)
    deepc = synthetic_records("deepc", noise=0.4, fail_every=10, seed=2)
    write_run_bag(tmp_path / "kideepc" / "bag", kideepc)
    write_run_bag(tmp_path / "deepc" / "bag", deepc)
    out = tmp_path / "out"
    assert main(["analyze", str(tmp_path / "kideepc" / "bag"), str(tmp_path / "deepc" / "bag"),
                 "--out", str(out)]) == 0

    table = json.loads((out / "comparison.json").read_text())["columns"]
    assert list(table) == ["kideepc/bag", "deepc/bag", "paper: KiDeePC", "paper: DeePC"]
    for name, records, method in (("kideepc/bag", kideepc, "kideepc"),
                                  ("deepc/bag", deepc, "deepc")):
        _assert_close(table[name], expected_metrics(records, method))
        assert table[name] == json.loads((out / name / "metrics.json").read_text())
    assert table["paper: KiDeePC"]["mean_error_m"] == 0.036
    assert table["paper: DeePC"]["solver_failures"] == 404
    markdown = (out / "comparison.md").read_text()
    header = markdown.splitlines()[0]
    assert all(name in header for name in table)
    mean_row = next(line for line in markdown.splitlines() if line.startswith("| mean error"))
    assert f"{table['kideepc/bag']['mean_error_m']:.4f}" in mean_row and "0.435" in mean_row
    _assert_png(out / "fig1_tracking.png")
    _assert_png(out / "fig2_inputs.png")


def test_damaged_bags_give_a_clear_message_and_no_traceback(tmp_path: Path) -> None:
    records = synthetic_records(track=100)
    good = tmp_path / "good"
    write_run_bag(good, records, chunk_size=16_000)
    cut = tmp_path / "cut"
    shutil.copytree(good, cut)
    data = (good / "good_0.mcap").read_bytes()
    (cut / "good_0.mcap").write_bytes(data[: len(data) // 2])
    killed = tmp_path / "killed"
    shutil.copytree(cut, killed)
    (killed / "metadata.yaml").unlink()
    junk = tmp_path / "junk"
    shutil.copytree(good, junk)
    (junk / "good_0.mcap").write_bytes(b"not an mcap file at all" * 10)

    run = subprocess.run([sys.executable, "-m", "kideepc_ros.cli", "analyze", str(good),
                          str(cut), str(killed), str(junk), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120, check=False)
    assert run.returncode == 1, run
    assert "Traceback" not in run.stderr + run.stdout
    lines = run.stderr.splitlines()
    assert any(str(cut) in line and "truncated" in line and f"kideepc recover {cut}" in line
               for line in lines), run.stderr
    assert any(str(killed) in line and "not closed" in line and "kideepc recover" in line
               for line in lines), run.stderr
    assert any(str(junk) in line and "not an MCAP file" in line for line in lines), run.stderr
    assert (tmp_path / "out" / "good" / "metrics.json").exists()  # the intact one is analysed

    assert main(["recover", str(killed), "--out", str(tmp_path / "fixed")]) == 0
    assert main(["analyze", str(tmp_path / "fixed"), "--out", str(tmp_path / "out2")]) == 0
    fixed = json.loads((tmp_path / "out2" / "fixed" / "metrics.json").read_text())
    assert 0 < fixed["steps"] < 100


def test_missing_topics_give_what_can_be_computed_and_a_note(tmp_path: Path) -> None:
    records = synthetic_records(track=120)
    write_run_bag(tmp_path / "nodiag", records,
                  topics=("/odom", "/cmd_vel", "/controller/reference_path"))
    write_run_bag(tmp_path / "diagonly", records, topics=("/diagnostics",))
    out = tmp_path / "out"
    assert main(["analyze", str(tmp_path / "nodiag"), str(tmp_path / "diagonly"),
                 "--out", str(out)]) == 0
    expected = expected_metrics(records, "kideepc")

    nodiag = json.loads((out / "nodiag" / "metrics.json").read_text())
    assert nodiag["steps"] == 120
    assert nodiag["mean_error_m"] == pytest.approx(expected["mean_error_m"], rel=1e-9)
    assert nodiag["solver_failures"] is None and nodiag["solve_ms"]["median"] is None
    assert any("/diagnostics" in note for note in nodiag["notes"])
    _assert_png(out / "nodiag" / "fig1_tracking.png")

    diagonly = json.loads((out / "diagonly" / "metrics.json").read_text())
    _assert_close(diagonly, expected)
    assert any("/odom" in note and "/cmd_vel" in note for note in diagonly["notes"])
    assert "–" in (out / "comparison.md").read_text()  # unavailable cells are marked
