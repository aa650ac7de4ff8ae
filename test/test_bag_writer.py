"""kideepc_ros.bag without ROS: what it writes is read back by two independent readers, it
never overwrites, a bag cut off by a crash is recovered up to its last flush, and a full or
failing disk (injected: ``os.write``/``os.fsync`` fail) stops the writer with one error."""

from __future__ import annotations

import errno
import os
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml
from bag_helpers import BEST_EFFORT, RELIABLE, T0, odometry, serialize, twist
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from kideepc_ros.bag import (
    BagError,
    BagWriteError,
    BagWriter,
    check_bag,
    jazzy_typestore,
    read_messages,
    recover,
    topic_from_type,
)

ODOM, TWIST = "nav_msgs/msg/Odometry", "geometry_msgs/msg/Twist"


def _write(writer: BagWriter, start: int, count: int) -> None:
    for i in range(start, start + count):
        t = T0 + i * 10**7
        writer.write("/odom", serialize(odometry(i * 0.01, float(i), -float(i))), t, t - 500, i)
        writer.write("/cmd_vel", serialize(twist(0.01 * i, -0.01 * i)), t + 1)


def _open(bag: Path, flush_period: float = 1.0) -> BagWriter:
    writer = BagWriter(bag, flush_period=flush_period)
    writer.add_topic(topic_from_type("/odom", ODOM, [RELIABLE]))
    writer.add_topic(topic_from_type("/cmd_vel", TWIST, [BEST_EFFORT]))
    return writer


def _mcap(bag: Path) -> Path:
    return next(bag.glob("*.mcap"))


def test_bag_reads_back_with_rosbags_and_mcap_ros2(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    with _open(bag) as writer:
        _write(writer, 0, 50)

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == 100
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics["/odom"]["message_count"] == 50
    assert topics["/odom"]["topic_metadata"]["type_description_hash"] == (
        jazzy_typestore().hash_rihs01(ODOM))
    assert topics["/cmd_vel"]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == (
        "best_effort")

    with AnyReader([bag]) as reader:  # embedded definitions, hashes checked by rosbags
        by_topic = {c.topic: c for c in reader.connections}
        assert by_topic["/odom"].msgcount == 50
        assert by_topic["/cmd_vel"].ext.offered_qos_profiles == [BEST_EFFORT]
        odom = [reader.deserialize(raw, c.msgtype) for c, _, raw in
                reader.messages([by_topic["/odom"]])]
    assert [m.pose.pose.position.x for m in odom] == [float(i) for i in range(50)]
    assert odom[7].header.stamp.nanosec == 7 * 10**7

    with _mcap(bag).open("rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages())
        summary = reader.get_summary()
    assert len(decoded) == 100
    assert summary is not None and summary.statistics.message_count == 100
    odom_msgs = [(m, d) for _, c, m, d in decoded if c.topic == "/odom"]
    assert [d.pose.pose.position.y for _, d in odom_msgs] == [-float(i) for i in range(50)]
    message, _ = odom_msgs[3]
    assert (message.log_time, message.publish_time, message.sequence) == (
        T0 + 3 * 10**7, T0 + 3 * 10**7 - 500, 3)
    channel = next(c for _, c, _, _ in decoded if c.topic == "/odom")
    assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
    assert "reliable" in channel.metadata["offered_qos_profiles"]


def test_existing_path_is_never_overwritten(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    with _open(bag) as writer:
        _write(writer, 0, 5)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    with pytest.raises(BagError, match="already exists"):
        BagWriter(bag)
    (tmp_path / "file").write_text("keep")
    with pytest.raises(BagError, match="never overwritten"):
        BagWriter(tmp_path / "file")
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before
    assert (tmp_path / "file").read_text() == "keep"
    with pytest.raises(BagError, match="already exists"):
        recover(bag, bag)


def test_killed_writer_loses_only_the_unflushed_chunk(tmp_path: Path) -> None:
    bag = tmp_path / "killed"
    writer = _open(bag, flush_period=3600.0)
    _write(writer, 0, 30)
    writer.flush()  # what the recorder does every flush_period
    _write(writer, 30, 10)
    writer.abort()  # the process dies: no summary, no footer, no metadata.yaml

    with pytest.raises(BagError, match=r"not closed.*kideepc recover"):
        check_bag(bag)
    report = recover(bag)
    assert report.output == tmp_path / "killed-recovered"
    assert report.counts == {"/odom": 30, "/cmd_vel": 30}
    assert not report.complete
    assert report.last_log_time == T0 + 29 * 10**7 + 1
    odom = [m.msg for m in read_messages(report.output, ["/odom"])]
    assert [m.pose.pose.position.x for m in odom] == [float(i) for i in range(30)]
    with _mcap(report.output).open("rb") as stream:  # a complete file for the mcap reader too
        assert make_reader(stream).get_summary().statistics.message_count == 60


def test_truncated_and_corrupt_files_recover_the_intact_chunks(tmp_path: Path) -> None:
    bag = tmp_path / "run"
    with _open(bag, flush_period=3600.0) as writer:
        for block in range(4):  # four chunks of 10 + 10 messages
            _write(writer, 10 * block, 10)
            writer.flush()
    data = _mcap(bag).read_bytes()
    cut = tmp_path / "cut"
    shutil.copytree(bag, cut)
    (cut / "run_0.mcap").write_bytes(data[: len(data) * 3 // 5])
    with pytest.raises(BagError, match=r"run_0.mcap is truncated.*kideepc recover"):
        check_bag(cut)
    report = recover(cut, tmp_path / "cut-new")
    assert 0 < report.counts["/odom"] < 40 and report.counts["/odom"] % 10 == 0
    assert "intact up to byte" in report.problem and "cut off" in report.problem

    bad = tmp_path / "bad"
    shutil.copytree(bag, bad)
    with _mcap(bag).open("rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    corrupt = bytearray(data)
    corrupt[chunks[2].chunk_start_offset + chunks[2].chunk_length - 100] ^= 0xFF
    (bad / "run_0.mcap").write_bytes(bytes(corrupt))
    report = recover(bad, tmp_path / "bad-new")
    assert report.counts == {"/odom": 20, "/cmd_vel": 20}  # the chunks before the bad one
    assert "CRC" in report.problem or "crc" in report.problem


class _FailingDisk:
    """``os.write``/``os.fsync`` of one file descriptor failing like a full or broken disk:
    writes succeed up to ``budget`` bytes (the last one short, as the kernel does), then raise
    ``error``; ``fsync_error`` makes fsync fail instead."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, fd: int, budget: int = 0,
                 error: int = errno.ENOSPC, fsync_error: int | None = None) -> None:
        self.fd, self.budget, self.error, self.calls = fd, budget, error, 0
        real_write, real_fsync = os.write, os.fsync

        def write(fd: int, data: Any) -> int:
            if fd != self.fd:
                return real_write(fd, data)
            self.calls += 1
            if self.budget <= 0:
                raise OSError(self.error, os.strerror(self.error))
            done = real_write(fd, bytes(data)[: self.budget])
            self.budget -= done
            return done

        def fsync(fd: int) -> None:
            if fd == self.fd and fsync_error is not None:
                self.calls += 1
                raise OSError(fsync_error, os.strerror(fsync_error))
            real_fsync(fd)

        monkeypatch.setattr(os, "write", write)
        monkeypatch.setattr(os, "fsync", fsync)


@pytest.mark.parametrize("failure", ["ENOSPC in a write", "EIO in fsync"])
def test_failing_disk_stops_the_writer_and_leaves_a_recoverable_bag(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, failure: str) -> None:
    bag = tmp_path / "full"
    writer = _open(bag, flush_period=3600.0)
    _write(writer, 0, 30)
    writer.flush()  # on the disk: must survive whatever follows
    disk = (_FailingDisk(monkeypatch, writer._stream.fd, budget=300)
            if failure.startswith("ENOSPC") else
            _FailingDisk(monkeypatch, writer._stream.fd, budget=1 << 30, fsync_error=errno.EIO))
    _write(writer, 30, 10)
    with pytest.raises(BagWriteError) as caught:
        writer.flush()
    message = str(caught.value)
    assert "\n" not in message and str(bag / "full_0.mcap") in message
    assert ("No space left on device (ENOSPC)" in message if failure.startswith("ENOSPC")
            else "fsyncing" in message and "(EIO)" in message)
    assert "MiB free" in message and f"kideepc recover {bag}" in message
    calls = disk.calls
    with pytest.raises(BagWriteError):  # the same error again, and nothing more written
        _write(writer, 40, 1)
    with pytest.raises(BagWriteError):
        writer.flush()
    with pytest.raises(BagWriteError):
        writer.close()
    assert disk.calls == calls and writer.closed
    monkeypatch.undo()

    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(BagError, match=r"not closed.*kideepc recover"):
        check_bag(bag)
    report = recover(bag)
    assert report.counts["/odom"] >= 30 and report.counts["/cmd_vel"] >= 30
    odom = [m.msg.pose.pose.position.x for m in read_messages(report.output, ["/odom"])]
    assert odom == [float(i) for i in range(len(odom))]


def test_a_bag_that_cannot_be_created_leaves_nothing(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    real_write = os.write

    def full(fd: int, data: Any) -> int:
        if os.readlink(f"/proc/self/fd/{fd}").endswith(".mcap"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", full)
    with pytest.raises(BagError, match=r"cannot create bag .*No space left on device.*MiB free"):
        BagWriter(tmp_path / "new")
    monkeypatch.undo()
    assert not (tmp_path / "new").exists()
    BagWriter(tmp_path / "new").close()  # the retry is not blocked
