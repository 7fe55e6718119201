"""Unfinished bags (a writer killed before ``close``): the reader, ``bag-info`` and
``hev-ecms bag-repair`` (hev_ecms_ros.bag.repair).

An unfinished file is made the way a SIGKILL leaves it: the bytes on disk while the writer is
still open (after some flushes), or a complete file cut at an arbitrary offset. References: the
``mcap`` library's own chunk index of the complete file (which messages lie before a cut) and
the independent ``rosbags`` reader (refuses the unfinished bag, reads the repaired one).
"""

from __future__ import annotations

import random
import shutil
from pathlib import Path
from typing import Any

import pytest
import yaml

from hev_ecms_ros.bag.reader import BagReader, read_unfinished
from hev_ecms_ros.bag.repair import repair_bag
from hev_ecms_ros.bag.typesupport import qos_dict
from hev_ecms_ros.bag.writer import BagWriter

from ..conftest import run_cli

TOPIC, TYPE = "/hev/demand", "std_msgs/msg/Float64MultiArray"
CHUNK = 10  # messages per chunk: the writer is flushed after every CHUNK messages
BEST_EFFORT = [qos_dict(1, reliable=False)]


def _payload(k: int) -> bytes:
    from std_msgs.msg import Float64MultiArray

    from hev_ecms_ros.bag.typesupport import serialize

    return serialize(Float64MultiArray(data=[float(k), 1.0]))


def _write(path: Path, n: int, *, close: bool) -> tuple[BagWriter, Path]:
    """n messages on TOPIC, flushed every CHUNK; log time 1 s + k ms. Returns the writer and
    its file; ``close=False`` leaves the writer open, as a killed recorder does."""
    w = BagWriter(path, compression="zstd")
    w.add_topic(TOPIC, TYPE, BEST_EFFORT)
    w.add_topic("/hev/beta", "std_msgs/msg/Float64")  # a topic without messages
    for k in range(n):
        w.write(TOPIC, _payload(k), 10**9 + k * 10**6, 10**9 + k * 10**6 - 5, sequence=k)
        if (k + 1) % CHUNK == 0:
            w.flush()
    if close:
        w.close()
    return w, path / w.file_name


def _killed(tmp: Path, name: str = "rec", flushed: int = 35, pending: int = 4) -> Path:
    """A bag directory as a SIGKILL leaves it: the file's bytes on disk with ``flushed``
    messages written (the last flush after floor(flushed / CHUNK) chunks) and ``pending``
    more in the chunk in progress; no metadata.yaml."""
    w, f = _write(tmp / f"{name}-live", flushed, close=False)
    for k in range(flushed, flushed + pending):
        w.write(TOPIC, _payload(k), 10**9 + k * 10**6)
    out = tmp / name
    out.mkdir()
    (out / f"{name}_0.mcap").write_bytes(f.read_bytes())
    w.close()
    return out


def _rosbags(path: Path) -> dict[str, Any]:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as ar:
        values = [ar.deserialize(raw, c.msgtype).data[0] for c, _, raw in ar.messages()]
        conns = {c.topic: c.msgcount for c in ar.connections}
    return {"values": values, "counts": conns}


def test_reader_reads_an_unfinished_bag_and_says_so(tmp_path: Path) -> None:
    bag = _killed(tmp_path)
    n = 30  # three flushed chunks of 10; the 5 + 4 messages after the last flush are lost
    r = BagReader(bag)
    assert not r.complete
    assert r.topics[TOPIC].message_count == n
    assert r.topics[TOPIC].offered_qos_profiles == BEST_EFFORT  # channel metadata kept
    msgs = list(r.messages())
    assert [m.sequence for m in msgs] == list(range(n))
    assert [m.log_time_ns for m in msgs] == [10**9 + k * 10**6 for k in range(n)]
    assert msgs[0].publish_time_ns == 10**9 - 5
    assert r.start_ns == 10**9 and r.duration_ns == (n - 1) * 10**6
    (problem, missing) = r.problems()
    assert problem.startswith(
        f"rec_0.mcap: unfinished: no summary (the writer was not closed); {n}"
    )
    assert missing == "metadata.yaml missing"
    out = run_cli("bag-info", str(bag))
    assert out.returncode == 0, out.stderr
    assert f"Messages:          {n}" in out.stdout
    assert "Status:            rec_0.mcap: unfinished: no summary" in out.stdout
    assert f"`hev-ecms bag-repair {bag}` rewrites it" in out.stdout
    # the independent reader refuses it
    from rosbags.rosbag2 import Reader, ReaderError

    with pytest.raises(ReaderError, match="magic"), Reader(bag / "rec_0.mcap"):
        pass


def test_header_is_on_disk_before_the_first_message(tmp_path: Path) -> None:
    w = BagWriter(tmp_path / "b")
    f = tmp_path / "b" / w.file_name
    assert f.stat().st_size > 0  # never a 0-byte file
    u = read_unfinished(f)
    assert u.profile == "ros2" and u.message_count == 0
    w.close()


@pytest.mark.slow
def test_repair_in_place_keeps_the_original_and_rosbags_reads_it(tmp_path: Path) -> None:
    bag = _killed(tmp_path)
    original = (bag / "rec_0.mcap").read_bytes()
    out = run_cli("bag-repair", str(bag))
    assert out.returncode == 0, out.stderr
    assert f"{bag}: repaired: 30 messages in 2 topics" in out.stdout
    assert (bag / "rec_0.mcap.orig").read_bytes() == original
    assert sorted(p.name for p in bag.iterdir()) == [
        "metadata.yaml",
        "rec_0.mcap",
        "rec_0.mcap.orig",
    ]
    got = _rosbags(bag)
    assert got["values"] == [float(k) for k in range(30)]
    assert got["counts"] == {TOPIC: 30, "/hev/beta": 0}
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["message_count"] == 30
    assert info["duration"]["nanoseconds"] == 29 * 10**6
    assert info["starting_time"]["nanoseconds_since_epoch"] == 10**9
    assert info["custom_data"]["repaired_from"] == "rec_0.mcap"
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics[TOPIC]["topic_metadata"]["offered_qos_profiles"] == BEST_EFFORT
    assert topics[TOPIC]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    r = BagReader(bag)
    assert r.complete and r.message_count == 30
    assert [m.publish_time_ns for m in r.messages()][:1] == [10**9 - 5]
    # a second run: nothing to do
    again = run_cli("bag-repair", str(bag))
    assert again.returncode == 0 and "nothing to repair" in again.stdout


def test_repair_into_a_new_directory_leaves_the_bag_untouched(tmp_path: Path) -> None:
    bag = _killed(tmp_path)
    before = sorted(p.name for p in bag.iterdir())
    res = repair_bag(bag, tmp_path / "fixed")
    assert res.action == "rewritten" and res.message_count == 30
    assert sorted(p.name for p in bag.iterdir()) == before
    assert sorted(p.name for p in (tmp_path / "fixed").iterdir()) == [
        "fixed_0.mcap",
        "metadata.yaml",
    ]
    assert _rosbags(tmp_path / "fixed")["counts"][TOPIC] == 30


def test_cut_anywhere_salvages_the_complete_chunks(tmp_path: Path) -> None:
    """A complete file cut at random offsets: the read never fails, recovers exactly the
    messages of the chunks that lie wholly before the cut (the mcap library's chunk index),
    and the repaired bag holds them for rosbags."""
    from mcap.reader import make_reader

    _, f = _write(tmp_path / "full", 95, close=True)
    data = f.read_bytes()
    with f.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    ends = sorted(c.chunk_start_offset + c.chunk_length for c in summary.chunk_indexes)
    assert len(ends) == 10  # 9 flushed chunks of 10 + the last 5 written at close
    rng = random.Random(5)
    cuts = sorted(rng.randrange(8, len(data) - 1) for _ in range(60))
    for i, cut in enumerate(cuts):
        d = tmp_path / f"cut{i}"
        d.mkdir()
        (d / "cut_0.mcap").write_bytes(data[:cut])
        expected = sum(CHUNK if k < 9 else 5 for k, end in enumerate(ends) if end <= cut)
        r = BagReader(d)
        assert r.message_count == expected, (cut, r.unfinished[d / "cut_0.mcap"].stop)
        if i % 15 == 0 and expected:
            repair_bag(d)
            assert _rosbags(d)["values"] == [float(k) for k in range(expected)]


@pytest.mark.slow
def test_repair_refuses_what_it_cannot_or_need_not_repair(tmp_path: Path) -> None:
    # a complete bag: nothing to do (exit 0, nothing written)
    _write(tmp_path / "ok", 12, close=True)
    before = sorted(p.name for p in (tmp_path / "ok").iterdir())
    out = run_cli("bag-repair", str(tmp_path / "ok"))
    assert out.returncode == 0 and "complete (12 messages" in out.stdout
    assert "nothing to repair" in out.stdout
    assert sorted(p.name for p in (tmp_path / "ok").iterdir()) == before
    # a complete file without metadata.yaml: only the metadata is written
    shutil.copytree(tmp_path / "ok", tmp_path / "nometa")
    (tmp_path / "nometa" / "metadata.yaml").unlink()
    assert repair_bag(tmp_path / "nometa").action == "metadata"
    assert _rosbags(tmp_path / "nometa")["counts"][TOPIC] == 12

    def refused(path: Path, needle: str, *extra: str) -> None:
        res = run_cli("bag-repair", str(path), *extra)
        assert res.returncode == 2, res.stdout
        assert needle in res.stderr and res.stderr.startswith("hev-ecms bag-repair: error:")
        assert "Traceback" not in res.stderr

    refused(tmp_path / "missing", "bag not found")
    (tmp_path / "empty").mkdir()
    refused(tmp_path / "empty", "not a bag: no .mcap file")
    refused(tmp_path / "ok" / "ok_0.mcap", "not a bag directory")
    (tmp_path / "zero").mkdir()
    (tmp_path / "zero" / "zero_0.mcap").write_bytes(b"")
    refused(tmp_path / "zero", "empty file (0 bytes)")
    (tmp_path / "text").mkdir()
    (tmp_path / "text" / "text_0.mcap").write_text("hello, this is not an MCAP file\n")
    refused(tmp_path / "text", "not an MCAP file")
    split = _killed(tmp_path, "split")
    (split / "split_1.mcap").write_bytes((split / "split_0.mcap").read_bytes())
    refused(split, "split bag")
    bag = _killed(tmp_path, "twice")
    (bag / "twice_0.mcap.orig").write_bytes(b"an earlier original")
    refused(bag, "move it away first")
    refused(_killed(tmp_path, "into"), "already exists", "--out", str(tmp_path / "ok"))
