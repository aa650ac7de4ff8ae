"""The real system: ``kideepc demo`` bags (ugv_sim + controller + recorder, sim clock) for
KiDeePC and DeePC, read by two independent readers and analysed into the paper's table."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from kideepc_ros.cli import main
from kideepc_ros.core.trace import records_from_statuses

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DURATION = 12.0
"""ROS seconds per demo: the 7.5 s collection, then about 90 tracking steps."""


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One demo run per method; its output directory (``bag``, ``demo.json``, ``logs``)."""
    out = tmp_path_factory.mktemp("demos")
    runs = {}
    for method in ("kideepc", "deepc"):
        run = subprocess.run([sys.executable, "-m", "kideepc_ros.cli", "demo", "--method",
                              method, "--duration", str(DURATION), "--out", str(out / method)],
                             capture_output=True, text=True, timeout=300, check=False)
        assert run.returncode == 0, run.stdout + run.stderr
        runs[method] = out / method
    return runs


def _with_rosbags(bag: Path) -> tuple[dict[str, int], list[Any]]:
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        diagnostics = [c for c in reader.connections if c.topic == "/diagnostics"]
        arrays = [reader.deserialize(raw, c.msgtype) for c, _, raw in
                  reader.messages(diagnostics)]
    return counts, records_from_statuses(arrays)


def _with_mcap(bag: Path) -> tuple[dict[str, int], list[Any]]:
    counts: dict[str, int] = {}
    arrays = []
    with next(bag.glob("*.mcap")).open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages(log_time_order=True):
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/diagnostics":
                arrays.append(msg)
    return counts, records_from_statuses(arrays)


def test_demo_bags_read_the_same_with_rosbags_and_mcap(demos: dict[str, Path]) -> None:
    for method, out in demos.items():
        bag = out / "bag"
        report = json.loads((out / "demo.json").read_text())
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        declared = {t["topic_metadata"]["name"]: t["message_count"]
                    for t in meta["topics_with_message_count"]}
        counts, records = _with_rosbags(bag)
        mcap_counts, mcap_records = _with_mcap(bag)
        assert counts == declared == mcap_counts, method
        # The demo starts ugv_sim once the recorder subscribes to the controller's topics,
        # and the sim's first step waits for two odom and /clock subscribers (controller and
        # recorder): every topic is complete from the first step.
        assert {"/odom", "/clock", "/cmd_vel", "/controller/predicted_path",
                "/controller/reference_path", "/diagnostics"} <= set(counts), (method, counts)
        assert counts["/cmd_vel"] >= counts["/diagnostics"]  # a command each tick (+ stop)
        assert counts["/odom"] >= counts["/diagnostics"]  # the odometry of every tick
        assert [r.to_values() for r in records] == [r.to_values() for r in mcap_records]
        assert len(records) >= report["ticks"], "the bag has every tick the live run saw"
        assert {r.method for r in records} == {method}


def test_analyze_reproduces_the_live_runs_and_compares_them(demos: dict[str, Path],
                                                            tmp_path: Path) -> None:
    reports = {m: json.loads((out / "demo.json").read_text()) for m, out in demos.items()}
    steps = min(r["tracking_ticks"] for r in reports.values())
    bags = [str(out / "bag") for out in demos.values()]
    assert main(["analyze", *bags, "--steps", str(steps), "--out", str(tmp_path)]) == 0
    table = json.loads((tmp_path / "comparison.json").read_text())["columns"]
    for method in demos:
        live = reports[method]
        if live["tracking_ticks"] == steps:  # the same samples as the live summary
            for key in ("steps", "solver_failures"):
                assert table[f"{method}/bag"][key] == live["metrics"][key], (method, key)
            for key in ("mean_error_m", "rms_error_m", "max_error_m", "mean_abs_du"):
                assert table[f"{method}/bag"][key] == pytest.approx(live["metrics"][key],
                                                                    rel=1e-9), (method, key)
        assert table[f"{method}/bag"]["method"] == method
        for figure in ("fig1_tracking.png", "fig2_inputs.png"):
            assert (tmp_path / method / "bag" / figure).stat().st_size > 10_000
    markdown = (tmp_path / "comparison.md").read_text()
    assert "kideepc/bag" in markdown and "deepc/bag" in markdown and "paper: DeePC" in markdown
