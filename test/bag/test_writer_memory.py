"""The recorder's writer over a long recording: memory that does not grow with the recording.

An MCAP file's summary lists one Chunk Index record per chunk (the MCAP specification), and the
recorder writes a chunk at every flush (``flush_period_s``), four a second: ~350 000 over a day
at real time. The ``mcap`` library's writer keeps each as an object until the file is finished;
the project's writer keeps them serialized in a temporary file (``_SpilledIndex``) and must
write the same bytes. References: the ``mcap`` writer itself (the same calls, byte for byte;
its growth over the same stretch), memory measured by ``tracemalloc``, independently of the
writer.
"""

from __future__ import annotations

import gc
import io
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from hev_ecms_ros.bag.writer import BagWriter, _SpilledIndex

pytest.importorskip("rclpy")

TOPIC, TYPE = "/hev/beta", "std_msgs/msg/Float64"
STEP_NS = 1_000_000_000  # 1 Hz log times
FLUSH_EVERY = 2  # a chunk every 2 messages, as the recorder's flush timer makes small chunks
FILE_S = 400  # --max-bag-duration of the split writer, s: 200 chunks per file
FILES = 12
DATA = b"\x00\x01\x00\x00" + bytes(8)  # a CDR Float64


def _mcap_calls(writer: Any, chunks: int, channels: int = 3) -> None:
    """The same sequence of calls on an ``mcap`` writer: ``chunks`` flushed chunks."""
    writer.start(profile="ros2", library="test")
    schema = writer.register_schema(name="std_msgs/msg/Float64", encoding="ros2msg", data=b"x")
    ids = [
        writer.register_channel(topic=f"/t{i}", message_encoding="cdr", schema_id=schema)
        for i in range(channels)
    ]
    t = 0
    for k in range(chunks):
        for c in ids[: 1 + k % channels]:  # chunks with different channel sets
            writer.add_message(channel_id=c, log_time=t, publish_time=t + 1, data=DATA)
            t += 7
        writer.flush()
    writer.add_metadata("rosbag2", {"k": "v"})
    writer.finish()


def _mcap_bytes(spill_dir: Path | None, chunks: int) -> bytes:
    from mcap.writer import CompressionType, Writer

    out = io.BytesIO()
    w = Writer(out, chunk_size=1 << 20, compression=CompressionType.ZSTD, use_chunking=True)
    if spill_dir is not None:
        w._Writer__chunk_indices = _SpilledIndex(spill_dir)  # type: ignore[attr-defined]
    _mcap_calls(w, chunks)
    return out.getvalue()


@pytest.mark.parametrize("chunks", [0, 1, 5, 300])
def test_spilled_chunk_indexes_give_the_mcap_writers_bytes(tmp_path: Path, chunks: int) -> None:
    plain = _mcap_bytes(None, chunks)
    spilled = _mcap_bytes(tmp_path, chunks)
    assert spilled == plain
    assert list(tmp_path.iterdir()) == []  # the temporary file has no name


def test_spilled_file_reads_with_its_chunk_index(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    data = _mcap_bytes(tmp_path, 40)
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert summary is not None and len(summary.chunk_indexes) == 40
    assert [i.message_start_time for i in summary.chunk_indexes][:3] == [0, 7, 21]


def _traced_growth(step: Callable[[int], None], total: int, first: int) -> int:
    """Bytes traced after ``total`` steps minus after ``first`` steps."""
    marks = {}
    tracemalloc.start()
    try:
        for k in range(total):
            step(k)
            if k + 1 in (first, total):
                gc.collect()
                marks[k + 1] = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
    return marks[total] - marks[first]


def _bag_growth(path: Path, **split: float) -> tuple[int, BagWriter]:
    w = BagWriter(path, **split)  # type: ignore[arg-type]
    w.add_topic(TOPIC, TYPE)

    def step(k: int) -> None:
        w.write(TOPIC, DATA, 10**9 + k * STEP_NS)
        if k % FLUSH_EVERY == FLUSH_EVERY - 1:
            w.flush()

    growth = _traced_growth(step, FILES * FILE_S, 2 * FILE_S)
    w.close()
    return growth, w


def test_writer_memory_does_not_grow_with_the_recording(tmp_path: Path) -> None:
    from mcap.writer import CompressionType, Writer

    # the reference: the mcap writer alone over the same 2000 chunks keeps ~0.3-0.5 kB each
    ref = Writer(io.BytesIO(), compression=CompressionType.ZSTD, use_chunking=True)
    ref.start(profile="ros2", library="test")
    sid = ref.register_schema(name=TYPE, encoding="ros2msg", data=b"x")
    cid = ref.register_channel(topic=TOPIC, message_encoding="cdr", schema_id=sid)
    sink = io.BytesIO()
    ref._Writer__stream = sink  # type: ignore[attr-defined]

    def ref_step(k: int) -> None:
        ref.add_message(channel_id=cid, log_time=k, publish_time=k, data=DATA)
        if k % FLUSH_EVERY == FLUSH_EVERY - 1:
            ref.flush()
            sink.seek(0)
            sink.truncate()  # the file's bytes are not the writer's memory

    ref_growth = _traced_growth(ref_step, FILES * FILE_S, 2 * FILE_S)
    assert ref_growth > 300_000

    one_growth, one = _bag_growth(tmp_path / "one")
    split_growth, split = _bag_growth(tmp_path / "split", max_bag_duration_s=FILE_S - 1)
    assert len(one.file_names) == 1 and len(split.file_names) == FILES
    # one file or split: far below what the chunk indexes would take in memory (what stays
    # per finished file of the split is its metadata entry)
    assert one_growth < ref_growth / 20
    assert split_growth < ref_growth / 20
    assert sorted(p.name for p in (tmp_path / "one").iterdir()) == ["metadata.yaml", "one_0.mcap"]
