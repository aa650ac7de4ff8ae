"""Runs side by side with the paper's figures: ``comparison.json`` and ``comparison.md``."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .markdown import table

PAPER = {
    "paper: KiDeePC": {"method": "kideepc", "steps": 5000, "mean_error_m": 0.036,
                       "solver_failures": 0},
    "paper: DeePC": {"method": "deepc", "steps": 5000, "mean_error_m": 0.435,
                     "solver_failures": 404},
}
"""Zhang & Kayacan, Sec. III: mean Euclidean error and solver failures over 5000 steps."""

ROWS = (
    ("tracking steps", ("steps",), "{}"),
    ("mean error [m]", ("mean_error_m",), "{:.4f}"),
    ("RMS error [m]", ("rms_error_m",), "{:.4f}"),
    ("max error [m]", ("max_error_m",), "{:.4f}"),
    ("solver failures", ("solver_failures",), "{}"),
    ("mean abs Δu", ("mean_abs_du",), "{:.4f}"),
    ("solve time [ms]", ("solve_ms",), "timing"),
    ("tick work [ms]", ("work_ms",), "timing"),
    ("tick jitter [ms]", ("jitter_ms",), "timing"),
    ("deadline misses", ("deadline_misses",), "{}"),
    ("stamp mismatches", ("stamp_mismatches",), "{}"),
    ("stale odometry ticks", ("stale_odom",), "{}"),
)
"""(row label, key path in a metrics record, format) of the markdown table; format
``timing`` renders a :func:`~kideepc_ros.core.metrics.timing_ms` record as
median / p99 / max."""

TIMING_CAPTION = ("Timing cells [ms]: median / p99 / max over the tracking ticks "
                  "(solve: solver wall time; tick work: the whole control step; jitter: tick "
                  "start after its scheduled time).")

MISSING = "–"


def json_safe(value: Any) -> Any:
    """``value`` with NaN/inf floats as None (strict JSON) and tuples as lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "item"):  # numpy scalar
        return json_safe(value.item())
    return value


def _number(value: Any) -> bool:
    return value is not None and not (isinstance(value, float) and not math.isfinite(value))


def _cell(record: Mapping[str, Any], path: tuple[str, ...], fmt: str) -> str:
    value: Any = record
    for key in path:
        value = value.get(key) if isinstance(value, Mapping) else None
    if fmt == "timing":
        if not isinstance(value, Mapping) or not _number(value.get("median")):
            return MISSING
        return " / ".join(f"{value[k]:.2f}" if _number(value.get(k)) else MISSING
                          for k in ("median", "p99", "max"))
    if not _number(value):
        return MISSING
    return fmt.format(value)


def comparison(runs: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The runs' metrics and the paper's, one column each (JSON-safe)."""
    return {"columns": json_safe({**runs, **PAPER}), "paper_source":
            "Zhang & Kayacan, KiDeePC, Sec. III (5000 steps, figure-eight)"}


def markdown(runs: Mapping[str, Mapping[str, Any]]) -> str:
    """A markdown table, one column per run (headed by its name) and per paper result, then
    a caption for the timing cells and each run's notes.

    A row none of the runs has a value for is left out (the paper's columns alone compare
    nothing).
    """
    columns = {**runs, **PAPER}
    rows, timing = [], False
    for label, path, fmt in ROWS:
        cells = [_cell(c, path, fmt) for c in columns.values()]
        if all(cell == MISSING for cell in cells[:len(runs)]):
            continue
        timing |= fmt == "timing"
        rows.append([label, *cells])
    lines = table(["", *columns], rows, "l" + "r" * len(columns))
    if timing:
        lines += ["", TIMING_CAPTION]
    notes = [f"- {name}: {note}" for name, run in runs.items() for note in run.get("notes", [])]
    if notes:
        lines += ["", "Notes:", *notes]
    return "\n".join(lines) + "\n"


def write(directory: Path, runs: Mapping[str, Mapping[str, Any]]) -> tuple[Path, Path]:
    """Write ``comparison.json`` and ``comparison.md`` into ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    as_json, as_md = directory / "comparison.json", directory / "comparison.md"
    as_json.write_text(json.dumps(comparison(runs), indent=2) + "\n")
    as_md.write_text(markdown(runs))
    return as_json, as_md
