"""Fig. 1 / Fig. 2 and comparison.md: what a reader needs is drawn (units, bounds, log error
axis, distinct styles, legends by method)."""

import numpy as np
import pytest

from kideepc_ros.core.trace import TickRecord, Trace
from kideepc_ros.report import comparison, plots


def _trace(method: str, offset: float, n: int = 80) -> Trace:
    t = np.arange(n) * 0.05
    records = [TickRecord(stamp=float(s), phase="tracking", method=method, tracking_step=k,
                          x=float(np.cos(s)) + offset, y=float(np.sin(s)), theta=float(s),
                          v=0.3, omega=0.3 + offset, ref_x=float(np.cos(s)),
                          ref_y=float(np.sin(s)), ref_theta=float(s), u_v=0.31,
                          u_omega=0.29, solved=True, solve_ms=1.0)
               for k, s in enumerate(t)]
    return Trace(records)


RUNS = {"kideepc": _trace("kideepc", 0.003), "deepc": _trace("deepc", 0.2),
        "nmpc": _trace("nmpc", 0.0)}  # nmpc: zero error, drawn at the floor


def test_fig1_has_distinct_styles_log_error_axis_start_and_direction(tmp_path):
    figure = plots.tracking_figure(RUNS)
    plane, error = figure.axes[:2]
    assert error.get_yscale() == "log"
    assert error.get_ylim()[0] == pytest.approx(plots.ERROR_FLOOR)
    lines = {line.get_label().split(" (mean")[0]: line for line in error.get_lines()}
    assert set(lines) == {"KiDeePC", "DeePC", "NMPC (true model)"}
    assert np.min(lines["NMPC (true model)"].get_ydata()) == pytest.approx(plots.ERROR_FLOOR)
    styles = {(line.get_linestyle(), line.get_color()) for line in lines.values()}
    assert len(styles) == 3
    # The NMPC sits on top of KiDeePC (they usually coincide), DeePC underneath.
    assert (lines["NMPC (true model)"].get_zorder() > lines["KiDeePC"].get_zorder()
            > lines["DeePC"].get_zorder())
    assert "[m]" in error.get_ylabel() and "[s]" in error.get_xlabel()
    assert "start" in [line.get_label() for line in plane.get_lines()]
    assert any(getattr(child, "arrow_patch", None) is not None for child in plane.texts)
    assert plots.fig1_tracking(tmp_path / "f1.png", RUNS).stat().st_size > 10_000


def test_legends_name_the_method_when_runs_are_named_after_bags():
    styles = plots.run_styles({"demo/bag": RUNS["kideepc"], "other/bag": RUNS["nmpc"]})
    assert [s["label"] for s in styles.values()] == ["KiDeePC", "NMPC (true model)"]
    twice = plots.run_styles({"a/bag": RUNS["kideepc"], "b/bag": RUNS["kideepc"]})
    assert [s["label"] for s in twice.values()] == ["KiDeePC (a/bag)", "KiDeePC (b/bag)"]
    assert len({(s["linestyle"], s["color"]) for s in twice.values()}) == 2
    labelled = plots.run_styles({"a/bag": RUNS["kideepc"]}, labels={"a/bag": "live"})
    assert labelled["a/bag"]["label"] == "live"


def test_fig2_shows_units_bounds_and_measured_velocities(tmp_path):
    figure = plots.inputs_figure(RUNS, u_min=(-1.0, -0.8), u_max=(1.0, 0.8),
                                 x_dyn_min=(0.0, -1.0), x_dyn_max=(1.0, 1.0))
    axes = figure.axes
    labels = [ax.get_ylabel() for ax in axes]
    assert any("u_v" in label and "[-]" in label and "normalised" in label for label in labels)
    assert any("omega" in label and "[-]" in label for label in labels)
    assert any("[m/s]" in label for label in labels) and any("[rad/s]" in label
                                                            for label in labels)

    def horizontal(ax):  # the bound lines (axhline: constant y, the bound style's colour)
        return sorted(line.get_ydata()[0] for line in ax.get_lines()
                      if line.get_color() == plots._BOUND_STYLE["color"])

    by_label = {ax.get_ylabel(): ax for ax in axes}
    u_omega = next(ax for label, ax in by_label.items() if "u_\\omega" in label)
    assert horizontal(u_omega) == [-0.8, 0.8]
    v = next(ax for label, ax in by_label.items() if "[m/s]" in label)
    assert horizontal(v) == [0.0, 1.0]
    # The measured omega of the nmpc run (state column 4) is what the panel shows.
    omega = next(ax for label, ax in by_label.items() if "[rad/s]" in label)
    assert any(np.allclose(line.get_ydata(), 0.3) for line in omega.get_lines())
    assert plots.fig2_inputs(tmp_path / "f2.png", RUNS).stat().st_size > 10_000


def test_comparison_drops_empty_rows_and_the_method_row_and_explains_timing():
    run = {"method": "kideepc", "steps": 10, "mean_error_m": 0.0031, "rms_error_m": 0.0032,
           "max_error_m": 0.006, "solver_failures": 0, "mean_abs_du": 0.003,
           "solve_ms": {"median": 1.1, "p99": 2.2, "max": 29.0},
           "work_ms": {"median": None, "p99": None, "max": None}, "deadline_misses": 0}
    table = comparison.markdown({"kideepc": run})
    rows = [line.split("|")[1].strip() for line in table.splitlines() if line.startswith("| ")]
    assert "method" not in rows
    assert "tick work [ms]" not in rows and "stamp mismatches" not in rows  # all "–"
    assert "solve time [ms]" in rows and "1.10 / 2.20 / 29.00" in table
    assert "median / p99 / max" in table
    untimed = comparison.markdown({"x": {"steps": 3, "mean_error_m": 0.1}})
    assert "median / p99 / max" not in untimed and "| tracking steps |" in untimed
