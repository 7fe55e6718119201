"""Split bags (``ros2 bag record --max-bag-size / --max-bag-duration``): the files, their
metadata, every message exactly once across them, and a killed writer's last file repaired.

References: the messages the test wrote (values and counts per topic), hand-computed split
points of the duration rule (rosbag2's SequentialWriter: a message more than the duration after
the file's first message starts the next file), and the independent ``rosbags`` reader.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from hev_ecms_ros.bag.reader import BagReader
from hev_ecms_ros.bag.repair import repair_bag
from hev_ecms_ros.bag.writer import BagWriter

from ..conftest import run_cli

pytest.importorskip("rclpy")

DEMAND, DEMAND_TYPE = "/hev/demand", "std_msgs/msg/Float64MultiArray"
BETA, BETA_TYPE = "/hev/beta", "std_msgs/msg/Float64"
QUIET = "/hev/quiet"  # a topic without messages: registered in every file all the same
STEP_NS = 100_000_000  # 10 Hz log times
T0_NS = 10**9


def _demand(k: int) -> bytes:
    from std_msgs.msg import Float64MultiArray

    from hev_ecms_ros.bag.typesupport import serialize

    return serialize(Float64MultiArray(data=[float(k), 0.5 * k, 1.0]))


def _beta(k: int) -> bytes:
    from std_msgs.msg import Float64

    from hev_ecms_ros.bag.typesupport import serialize

    return serialize(Float64(data=2.0 + 1e-3 * k))


def _write(path: Path, n: int, *, close: bool = True, **split: Any) -> BagWriter:
    """n demand messages at 10 Hz and a β every 4th; the writer (closed unless ``close``)."""
    w = BagWriter(path, chunk_size=4096, **split)
    w.add_topic(DEMAND, DEMAND_TYPE)
    w.add_topic(BETA, BETA_TYPE)
    w.add_topic(QUIET, BETA_TYPE)
    for k in range(n):
        t = T0_NS + k * STEP_NS
        w.write(DEMAND, _demand(k), t)
        if k % 4 == 0:
            w.write(BETA, _beta(k), t)
    if close:
        w.close()
    return w


def _rosbags(path: Path) -> dict[str, list[float]]:
    """Per topic, the first field of every message in log-time order (rosbags' reader)."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[float]] = {}
    with AnyReader([path]) as ar:
        for c, _, raw in ar.messages():
            msg = ar.deserialize(raw, c.msgtype)
            value = float(msg.data[0]) if c.topic == DEMAND else float(msg.data)
            out.setdefault(c.topic, []).append(value)
    return out


def _info(path: Path) -> dict[str, Any]:
    loaded = yaml.safe_load((path / "metadata.yaml").read_text())
    info: dict[str, Any] = loaded["rosbag2_bagfile_information"]
    return info


def _expected(n: int) -> dict[str, list[float]]:
    return {
        DEMAND: [float(k) for k in range(n)],
        BETA: [2.0 + 1e-3 * k for k in range(0, n, 4)],
    }


def test_split_by_duration_at_the_hand_computed_points(tmp_path: Path) -> None:
    n = 1000  # 0 .. 99.9 s
    _write(tmp_path / "rec", n, max_bag_duration_s=30.0)
    # a message more than 30 s after the file's first starts the next file: file i begins at
    # k = 301 i (30.0 s after k = 0 is still in file 0, 30.1 s is not)
    bounds = [(0, 300), (301, 601), (602, 902), (903, 999)]
    names = [f"rec_{i}.mcap" for i in range(4)]
    assert sorted(p.name for p in (tmp_path / "rec").iterdir()) == sorted([*names, "metadata.yaml"])
    info = _info(tmp_path / "rec")
    assert info["relative_file_paths"] == names
    for entry, name, (a, b) in zip(info["files"], names, bounds, strict=True):
        betas = len(range((a + 3) // 4 * 4, b + 1, 4))
        assert entry == {
            "path": name,
            "starting_time": {"nanoseconds_since_epoch": T0_NS + a * STEP_NS},
            "duration": {"nanoseconds": (b - a) * STEP_NS},
            "message_count": (b - a + 1) + betas,
        }
    assert info["message_count"] == n + 250
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0_NS
    assert info["duration"]["nanoseconds"] == (n - 1) * STEP_NS
    counts = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert counts == {DEMAND: n, BETA: 250, QUIET: 0}
    # every message exactly once, in order, across the files (independent reader)
    assert _rosbags(tmp_path / "rec") == _expected(n)
    # each file reads on its own, with every channel (rosbags on the bare file)
    from rosbags.highlevel import AnyReader

    for name, (a, b) in zip(names, bounds, strict=True):
        with AnyReader([tmp_path / "rec" / name]) as ar:
            assert {c.topic for c in ar.connections} == {DEMAND, BETA, QUIET}
            got = [
                float(ar.deserialize(raw, c.msgtype).data[0])
                for c, _, raw in ar.messages()
                if c.topic == DEMAND
            ]
        assert got == [float(k) for k in range(a, b + 1)]


def test_split_by_size_keeps_every_message_once(tmp_path: Path) -> None:
    n, limit = 4000, 20_000
    w = _write(tmp_path / "rec", n, max_bag_size=limit)
    files = [tmp_path / "rec" / name for name in w.file_names]
    assert len(files) >= 3
    assert [f.name for f in files] == [f"rec_{i}.mcap" for i in range(len(files))]
    # a file is finished once the bytes on disk reach the limit (before the next message):
    # every file but the last holds at least the limit, and at most one more chunk (4096 bytes
    # before compression) plus its summary beyond it
    for f in files[:-1]:
        assert limit <= f.stat().st_size <= limit + 4096 + 8192, f
    info = _info(tmp_path / "rec")
    assert info["relative_file_paths"] == [f.name for f in files]
    assert sum(e["message_count"] for e in info["files"]) == n + n // 4
    # consecutive files: the next starts at or after the previous one's last message
    for e, nxt in zip(info["files"], info["files"][1:], strict=False):
        end = e["starting_time"]["nanoseconds_since_epoch"] + e["duration"]["nanoseconds"]
        assert nxt["starting_time"]["nanoseconds_since_epoch"] >= end
    assert _rosbags(tmp_path / "rec") == _expected(n)
    # the project's reader and bag-info agree
    r = BagReader(tmp_path / "rec")
    assert r.complete and [f.name for f in r.files] == [f.name for f in files]
    assert r.topics[DEMAND].message_count == n and r.topics[BETA].message_count == n // 4
    assert [float(k) for k in range(n)] == [float(msg.data[0]) for _, msg in r.decoded([DEMAND])]
    out = run_cli("bag-info", str(tmp_path / "rec"))
    assert out.returncode == 0, out.stderr
    assert f"Files:             {', '.join(f.name for f in files)}" in out.stdout
    assert f"Topic: {DEMAND} | Type: {DEMAND_TYPE} | Count: {n} |" in out.stdout
    assert "Status:" not in out.stdout


def test_both_limits_split_at_whichever_comes_first(tmp_path: Path) -> None:
    by_time = _write(tmp_path / "t", 1000, max_bag_duration_s=30.0).file_names
    by_size = _write(tmp_path / "s", 1000, max_bag_size=20_000).file_names
    both = _write(tmp_path / "b", 1000, max_bag_duration_s=30.0, max_bag_size=20_000)
    assert len(both.file_names) >= max(len(by_time), len(by_size))
    assert _rosbags(tmp_path / "b") == _expected(1000)


def test_echo_reads_a_split_bag(tmp_path: Path) -> None:
    _write(tmp_path / "rec", 1000, max_bag_duration_s=30.0)
    out = run_cli("echo", BETA, "--bag", str(tmp_path / "rec"), "--field", "data")
    assert out.returncode == 0, out.stderr
    values = [float(line) for line in out.stdout.split() if line != "---"]
    assert values == pytest.approx(_expected(1000)[BETA])


def test_bad_split_limits_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="max_bag_size"):
        BagWriter(tmp_path / "a", max_bag_size=-1)
    with pytest.raises(ValueError, match="max_bag_duration_s"):
        BagWriter(tmp_path / "b", max_bag_duration_s=-1.0)
    with pytest.raises(ValueError, match="max_bag_duration_s"):
        BagWriter(tmp_path / "c", max_bag_duration_s=float("nan"))


def _killed_split(tmp: Path, n_flushed: int, n_pending: int) -> tuple[Path, list[str]]:
    """A split bag as a SIGKILL leaves it: the files' bytes on disk after ``n_flushed`` messages
    and a flush, ``n_pending`` more in the chunk in progress (lost); no metadata.yaml."""
    live = tmp / "live"
    w = _write(live, n_flushed, close=False, max_bag_duration_s=30.0)
    w.flush()
    for k in range(n_flushed, n_flushed + n_pending):
        w.write(DEMAND, _demand(k), T0_NS + k * STEP_NS)
    bag = tmp / "rec"
    bag.mkdir()
    names = w.file_names
    for name in names:
        (bag / f"rec{name[len('live') :]}").write_bytes((live / name).read_bytes())
    w.close()
    return bag, [f"rec{name[len('live') :]}" for name in names]


def test_a_killed_split_bag_is_read_and_repaired(tmp_path: Path) -> None:
    n = 700  # files 0 and 1 complete (k <= 601), file 2 unfinished with 98 flushed messages
    bag, names = _killed_split(tmp_path, n, 5)
    assert names == ["rec_0.mcap", "rec_1.mcap", "rec_2.mcap"]
    r = BagReader(bag)
    assert [f.name for f in r.unfinished] == ["rec_2.mcap"]
    assert r.topics[DEMAND].message_count == n
    info = run_cli("bag-info", str(bag))
    assert "Status:            rec_2.mcap: unfinished: no summary" in info.stdout
    from rosbags.rosbag2 import Reader

    with pytest.raises(FileNotFoundError, match="metadata"), Reader(bag):
        pass
    res = run_cli("bag-repair", str(bag))
    assert res.returncode == 0, res.stderr
    assert f"{bag}: repaired: {n + 175} messages in 3 topics" in res.stdout
    assert sorted(p.name for p in bag.iterdir()) == [
        "metadata.yaml",
        "rec_0.mcap",
        "rec_1.mcap",
        "rec_2.mcap",
        "rec_2.mcap.orig",
    ]
    assert _rosbags(bag) == _expected(n)
    meta = _info(bag)
    assert meta["relative_file_paths"] == names
    assert [e["message_count"] for e in meta["files"]] == [301 + 76, 301 + 75, 98 + 24]
    assert meta["files"][2]["starting_time"]["nanoseconds_since_epoch"] == T0_NS + 602 * STEP_NS
    assert meta["files"][2]["duration"]["nanoseconds"] == 97 * STEP_NS
    again = BagReader(bag)
    assert again.complete and again.message_count == n + 175
    # a second run: nothing to do
    twice = run_cli("bag-repair", str(bag))
    assert twice.returncode == 0 and "nothing to repair" in twice.stdout


def test_a_killed_split_bag_repaired_into_a_new_directory(tmp_path: Path) -> None:
    bag, names = _killed_split(tmp_path, 700, 5)
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    res = repair_bag(bag, tmp_path / "fixed")
    assert res.action == "rewritten" and res.message_count == 700 + 175
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before
    assert sorted(p.name for p in (tmp_path / "fixed").iterdir()) == sorted(
        [*names, "metadata.yaml"]
    )
    assert _rosbags(tmp_path / "fixed") == _expected(700)


def test_a_split_file_killed_before_its_header_is_set_aside(tmp_path: Path) -> None:
    bag, names = _killed_split(tmp_path, 610, 0)
    (bag / "rec_2.mcap").write_bytes(b"")  # killed before the third file's header was written
    res = repair_bag(bag)
    assert res.action == "metadata"  # nothing to rewrite: two complete files get metadata.yaml
    assert (bag / "rec_2.mcap.orig").is_file() and not (bag / "rec_2.mcap").exists()
    assert _info(bag)["relative_file_paths"] == names[:2]
    assert _rosbags(bag) == {
        DEMAND: [float(k) for k in range(602)],
        BETA: [2.0 + 1e-3 * k for k in range(0, 602, 4)],
    }
