"""`kideepc results`: each table of docs/results.md rendered from the files of tiny runs, the
page equal to the rendering of its committed files, and the measurement resuming."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from conftest import kideepc

from kideepc_ros.cli import main
from kideepc_ros.cli import results as command
from kideepc_ros.report import results

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny paper study, laid out as ``kideepc results --measure`` writes it."""
    root = tmp_path_factory.mktemp("paper-study")
    kideepc("experiment", "--method", "all", "--steps", "50", "--no-figures", "--out",
            root / "experiment")
    return root


@pytest.fixture(scope="module")
def window(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny data-window entry: the reduced form over T = 150, 200 and N = 30, 60 ((150, 60)
    is invalid: skipped), the full form over T = 150, 200 at N = 30, as two parts."""
    root = tmp_path_factory.mktemp("data-window")
    sweep = ["bench", "--steps", "12", "--methods", "kideepc", "--solvers", "rti/daqp",
             "--sweep", "data_length=150,200"]
    kideepc(*sweep, "--sweep", "horizon=30,60", "--out", root / "reduced")
    kideepc(*sweep, "--forms", "full", "--out", root / "full")
    return root


def rows(lines: list[str]) -> dict[str, str]:
    """A rendered table's body rows by their first cell."""
    return {line.split("|")[1].strip(): line for line in lines[2:]}


def test_the_paper_study_table_holds_each_methods_figures_and_the_papers(study):
    table = rows(results.paper_study(study))
    for method in ("kideepc", "deepc", "nmpc"):
        metrics = json.loads((study / "experiment" / method / "metrics.json").read_text())
        assert f" {metrics['mean_error_m']:.4f} " in table["mean Euclidean error [m]"]
        assert f" {metrics['max_error_m']:.4f} " in table["max error [m]"]
        assert f" {metrics['mean_abs_du']:.4f} " in table["mean abs Δu (chattering)"]
        assert (f" {metrics['solve_ms']['median']:.2f} / {metrics['work_ms']['median']:.2f} "
                in table["solve / whole tick median [ms]"])
    assert table["tracking steps"].startswith("| tracking steps | 50 | 50 | 50 | 5000 | 5000 |")
    assert table["mean Euclidean error [m]"].endswith("| 0.036 | 0.435 |")
    assert table["solver failures"].endswith("| 0 | 404 |")


def test_the_noise_table_has_a_row_a_level_with_the_seeds_spread(lag_sweep):
    report = json.loads((lag_sweep / "sweep.json").read_text())
    table = rows(results.noisy_odometry(lag_sweep.parent))
    assert list(table) == ["none", "0.01 m / 0.01 m/s"]
    for entry in report["table"]:
        row = table["none" if entry["pose_std"] == 0 else "0.01 m / 0.01 m/s"]
        if entry["method"] == "kideepc":
            assert (f" {entry['mean_error_m']:.4f} ({entry['std_error_m']:.4f}, "
                    f"{entry['worst_seed_error_m']:.4f}) " in row)
            assert f" {entry['vs_nmpc']:.2f}× " in row
        else:
            assert f" {entry['mean_error_m']:.4f} " in row


def test_the_benchmark_table_has_a_row_a_run_with_its_ratio_to_ipopt(nmpc_bench):
    report = json.loads((nmpc_bench / "bench.json").read_text())
    lines = results.solver_benchmark(nmpc_bench.parent)
    assert len(lines) == 2 + len(report["runs"]) == 4
    for run, line in zip(report["runs"], lines[2:], strict=True):
        assert line.startswith(f"| {run['method']} | {run['solver']} | {run['build_s']:.2f} |")
        assert f" {run['mean_error_m']:.4f} " in line
        work = run["work_ms"]
        assert f" {work['median']:.2f} / {work['p99']:.2f} / {work['max']:.2f} " in line
        ratio = run.get("vs_ipopt", {}).get("work_median_speedup")
        assert line.endswith(f" {ratio:.1f}× |" if ratio else " – |")


def test_the_data_window_table_has_a_column_a_window_and_the_fitted_growth(window):
    reduced, full = (json.loads((window / part / "bench.json").read_text())
                     for part in ("reduced", "full"))
    lines = results.data_window(window)
    assert lines[0] == "| N (form) | T = 150 | T = 200 | growth exponent in T |"
    table = rows(lines)
    assert list(table) == ["30 (reduced)", "60 (reduced)", "30 (full)",
                           "mean error, reduced / full [m] (N = 30)"]
    assert table["60 (reduced)"].startswith("| 60 (reduced) | – |")  # T = 150 < 200
    for run in reduced["runs"] + full["runs"]:
        work = run["work_ms"]
        assert f" {work['median']:.2f} / {work['p99']:.2f} " in table[
            f"{run['horizon']} ({run['form']})"]
    fits = reduced["growth"] + full["growth"]
    assert len(fits) == 2  # N = 60 has one valid T: no fit
    for fit in fits:
        horizon = fit["fixed"].get("horizon", 30)
        assert table[f"{horizon} ({fit['form']})"].endswith(
            f" {fit['exponent']:.2f} ({fit['ratio_largest_to_smallest']:.2f}× from 150 to 200) |")
    errors = table["mean error, reduced / full [m] (N = 30)"]
    for length in (150, 200):
        a, b = (next(r["mean_error_m"] for r in report["runs"]
                     if r["data_length"] == length and r["horizon"] == 30)
                for report in (reduced, full))
        assert f" {a:.5f} / {b:.5f} " in errors
    assert "Skipped as invalid (T, N): (150, 60)." in results.render(
        results.entry("data-window"), window)


def test_the_page_equals_the_rendering_of_its_committed_files():
    page = (DOCS / "results.md").read_text()
    assert {"machine", "paper-study", "noisy-odometry", "data-window",
            "solver-benchmark"} <= set(results.blocks(page))
    assert results.render_page(page, DOCS / "results") == page
    for name in results.blocks(page):
        if name != "machine":
            assert (DOCS / "results" / name / results.RUN_FILE).is_file()


def test_write_replaces_the_blocks_only_and_check_sees_an_edited_figure(study, tmp_path):
    runs = tmp_path / "runs"
    shutil.copytree(study, runs / "paper-study")
    page = tmp_path / "results.md"
    prose = "# Results\n\nProse, kept as written.\n\n"
    page.write_text(f"{prose}<!-- results:machine -->\nold\n<!-- /results -->\n\nMiddle.\n\n"
                    "<!-- results:paper-study -->\n<!-- /results -->\nEnd.\n")
    assert main(["results", "--runs", str(runs), "--only", "paper-study", "--write",
                 str(page)]) == 0
    kept = tmp_path / "results" / "paper-study" / "experiment"
    assert sorted(p.name for p in kept.iterdir()) == ["deepc", "kideepc", "nmpc"]
    text = page.read_text()
    assert text.startswith(prose + "<!-- results:machine -->\nMeasured on ")
    assert "\n<!-- /results -->\n\nMiddle.\n\n<!-- results:paper-study -->\n| |" in text
    assert text.endswith("\n<!-- /results -->\nEnd.\n")
    assert "old" not in text
    metrics = json.loads((kept / "kideepc" / "metrics.json").read_text())
    assert f"| {metrics['mean_error_m']:.4f} |" in text
    assert main(["results", "--check", str(page)]) == 0
    page.write_text(text.replace(f"| {metrics['mean_error_m']:.4f} |", "| 0.0001 |", 1))
    assert main(["results", "--check", str(page)]) == 1


def test_measure_records_the_load_and_the_machine_and_resumes(tmp_path, capsys):
    item = results.Entry("tiny", (results.Part("one", ("experiment", "--method", "nmpc",
                                                       "--steps", "5", "--no-figures")),),
                         ("one/nmpc/metrics.json",), results.paper_study)
    assert command.measure(item, tmp_path) == 0
    record = json.loads((tmp_path / "tiny" / results.RUN_FILE).read_text())
    part, = record["parts"]
    assert part["exit_code"] == 0 and part["wall_s"] > 0
    assert len(part["load_before"]) == len(part["load_after"]) == 3
    assert part["command"] == ("kideepc experiment --method nmpc --steps 5 --no-figures --out "
                               f"{tmp_path / 'tiny' / 'one'}")
    assert record["machine"]["cores"] >= 1 and record["machine"]["blas"]
    metrics = tmp_path / "tiny" / "one" / "nmpc" / "metrics.json"
    assert json.loads(metrics.read_text())["steps"] == 5
    stamp = metrics.stat().st_mtime_ns
    capsys.readouterr()
    assert command.measure(item, tmp_path) == 0
    assert "tiny/one: done before, kept" in capsys.readouterr().out
    assert metrics.stat().st_mtime_ns == stamp
    lines = results.provenance(record)
    assert lines[-1].startswith(f"- `{part['command']}`: ")
    assert f"{part['load_before'][0]:.2f} / " in lines[-1]


def test_the_command_lists_its_entries_and_refuses_what_it_cannot_do(capsys):
    assert main(["results", "--list", "--only", "paper-study,demo", "--no-ros"]) == 0
    assert capsys.readouterr().out == (
        "paper-study/experiment: kideepc experiment --method all --steps 5000 --out "
        "runs/results/paper-study/experiment\n")
    assert main(["results"]) == 2
    assert "nothing to do" in capsys.readouterr().err
    assert main(["results", "--only", "paper", "--list"]) == 2
    assert "no result entry 'paper'; known: paper-study," in capsys.readouterr().err
