"""``kideepc recover`` and the bag checks on damaged inputs and a full disk (no ROS): every
failure is one line with status 1 and leaves no output that would block the retry."""

from __future__ import annotations

import errno
import importlib
import os
import shutil
from pathlib import Path
from typing import Any

import pytest
from bag_helpers import synthetic_records, write_run_bag

from kideepc_ros.bag import BagError, bag_topics, check_bag, read_messages
from kideepc_ros.cli import main

recover_module = importlib.import_module("kideepc_ros.bag.recover")  # not the function


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    """A complete run bag of 60 ticks in 6 chunks."""
    path = tmp_path / "run"
    write_run_bag(path, synthetic_records(collect=10, track=50), chunk_size=8 << 10)
    return path


def _recover(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, str, str]:
    code = main(["recover", *args])
    out, err = capsys.readouterr()
    return code, out, err


def _leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if ".partial-" in p.name)


def test_recover_of_a_complete_bag_copies_it(bag: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture) -> None:
    code, out, err = _recover(capsys, str(bag), "--out", str(tmp_path / "copy"))
    assert code == 0 and not err, err
    assert "the source bag was complete" in out
    assert bag_topics(tmp_path / "copy") == bag_topics(bag)
    assert (tmp_path / "copy" / "copy_0.mcap").exists()  # named after the output, not the temp
    assert _leftovers(tmp_path) == []


def test_bag_without_metadata_is_named_with_the_hint_and_recovers(
        bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (bag / "metadata.yaml").unlink()
    with pytest.raises(BagError, match=rf"{bag}: no metadata.yaml.*kideepc recover {bag}"):
        check_bag(bag)
    code, out, err = _recover(capsys, str(bag))
    assert code == 0, err
    assert check_bag(tmp_path / "run-recovered") and "recovered 230 messages" in out
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(BagError, match="not a rosbag2 bag"):
        check_bag(empty)
    code, _, err = _recover(capsys, str(empty))
    assert code == 1 and err == f"kideepc recover: {empty}: no .mcap file to recover\n"


def test_truncated_bag_is_named_with_the_hint(bag: Path, capsys: pytest.CaptureFixture) -> None:
    mcap = bag / "run_0.mcap"
    mcap.write_bytes(mcap.read_bytes()[:-4000])
    with pytest.raises(BagError, match=rf"run_0.mcap is truncated.*kideepc recover {bag}"):
        list(read_messages(bag))
    code, out, _ = _recover(capsys, str(bag))
    assert code == 0 and "the source was truncated" in out


def test_unreadable_file_is_one_line(bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """Permission denied (injected: root reads a chmod 000 file all the same)."""
    mcap = bag / "run_0.mcap"
    real_open = Path.open

    def denied(self: Path, *args: Any, **kwargs: Any) -> Any:
        if self == mcap:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))
        return real_open(self, *args, **kwargs)

    monkeypatch.setattr(Path, "open", denied)
    with pytest.raises(BagError, match=rf"^{mcap}: cannot read: Permission denied$"):
        check_bag(bag)
    code, _, err = _recover(capsys, str(bag), "--out", str(tmp_path / "new"))
    assert code == 1 and err == f"kideepc recover: cannot read {mcap}: Permission denied\n"
    assert not (tmp_path / "new").exists() and _leftovers(tmp_path) == []


def test_too_little_space_is_refused_before_writing(bag: Path, tmp_path: Path,
                                                    capsys: pytest.CaptureFixture,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(recover_module, "free_space", lambda _path: 300 << 10)
    code, out, err = _recover(capsys, str(bag), "--out", str(tmp_path / "new"))
    assert code == 1 and not out and err.count("\n") == 1, err
    assert err.startswith(f"kideepc recover: cannot recover {bag} into {tmp_path / 'new'}: "
                          "needs about 1.") and "0.3 MiB free there" in err
    assert not (tmp_path / "new").exists() and _leftovers(tmp_path) == []


def test_disk_full_while_recovering_leaves_no_output(bag: Path, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    real_write, written = os.write, [0]

    def filling(fd: int, data: Any) -> int:  # the disk fills after 20 kB of the new bag
        if ".partial-" in os.readlink(f"/proc/self/fd/{fd}"):
            if written[0] >= 20_000:
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            written[0] += len(data)
        return real_write(fd, data)

    monkeypatch.setattr(os, "write", filling)
    out_dir = tmp_path / "new"
    code, out, err = _recover(capsys, str(bag), "--out", str(out_dir))
    assert code == 1 and not out and err.count("\n") == 1, err
    assert "No space left on device (ENOSPC)" in err and "MiB free" in err
    assert "Traceback" not in err
    assert not out_dir.exists() and _leftovers(tmp_path) == []
    monkeypatch.undo()
    code, out, err = _recover(capsys, str(bag), "--out", str(out_dir))  # the retry works
    assert code == 0 and bag_topics(out_dir) == bag_topics(bag), err
    shutil.rmtree(out_dir)
