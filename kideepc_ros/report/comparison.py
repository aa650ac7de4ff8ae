"""Runs side by side with the paper's figures: ``comparison.json`` and ``comparison.md``."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

PAPER = {
    "paper: KiDeePC": {"method": "kideepc", "steps": 5000, "mean_error_m": 0.036,
                       "solver_failures": 0},
    "paper: DeePC": {"method": "deepc", "steps": 5000, "mean_error_m": 0.435,
                     "solver_failures": 404},
}
"""Zhang & Kayacan, Sec. III: mean Euclidean error and solver failures over 5000 steps."""

ROWS = (
    ("method", ("method",), "{}"),
    ("tracking steps", ("steps",), "{}"),
    ("mean error [m]", ("mean_error_m",), "{:.3f}"),
    ("RMS error [m]", ("rms_error_m",), "{:.3f}"),
    ("max error [m]", ("max_error_m",), "{:.3f}"),
    ("solver failures", ("solver_failures",), "{}"),
    ("mean abs Δu", ("mean_abs_du",), "{:.4f}"),
    ("solve time median [ms]", ("solve_ms", "median"), "{:.2f}"),
    ("solve time p99 [ms]", ("solve_ms", "p99"), "{:.2f}"),
    ("solve time max [ms]", ("solve_ms", "max"), "{:.2f}"),
    ("tick work p99 [ms]", ("work_ms", "p99"), "{:.2f}"),
    ("tick jitter p99 [ms]", ("jitter_ms", "p99"), "{:.2f}"),
    ("deadline misses", ("deadline_misses",), "{}"),
    ("stamp mismatches", ("stamp_mismatches",), "{}"),
    ("stale odometry ticks", ("stale_odom",), "{}"),
)
"""(row label, key path in a metrics record, format) of the markdown table."""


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


def _cell(record: Mapping[str, Any], path: tuple[str, ...], fmt: str) -> str:
    value: Any = record
    for key in path:
        value = value.get(key) if isinstance(value, Mapping) else None
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return fmt.format(value)


def comparison(runs: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The runs' metrics and the paper's, one column each (JSON-safe)."""
    return {"columns": json_safe({**runs, **PAPER}), "paper_source":
            "Zhang & Kayacan, KiDeePC, Sec. III (5000 steps, figure-eight)"}


def markdown(runs: Mapping[str, Mapping[str, Any]]) -> str:
    """A markdown table, one column per run and per paper result, then each run's notes."""
    columns = {**runs, **PAPER}
    lines = ["| | " + " | ".join(columns) + " |", "|---|" + "---:|" * len(columns)]
    for label, path, fmt in ROWS:
        lines.append(f"| {label} | " + " | ".join(_cell(c, path, fmt) for c in columns.values())
                     + " |")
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
