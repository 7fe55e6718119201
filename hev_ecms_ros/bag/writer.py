"""rosbag2 writer: one MCAP file per bag, profile ``ros2``, message encoding ``cdr``, schemas
``ros2msg`` (the message definition with every dependency appended after a line of 80 ``=`` and
``MSG: pkg/Name``, the layout rosbag2 writes), channel metadata ``offered_qos_profiles`` (YAML)
and ``topic_type_hash``, a ``rosbag2`` metadata record holding the serialized metadata, and
``metadata.yaml`` version 9 next to it (``ros_distro: jazzy``). Nothing depends on the wall
clock: the same messages give the same bytes.

Crash safety: the MCAP header is on disk when the writer is created; :meth:`BagWriter.flush`
writes the chunk in progress (with the schemas and channels registered in it) and flushes the
file, so a process killed afterwards leaves a file whose messages up to that flush are
readable (``BagReader`` reads such an unfinished file; ``hev-ecms bag-repair`` completes it).
The recorder calls it on a wall-clock timer.

Splitting (``ros2 bag record --max-bag-size / --max-bag-duration``, rosbag2's
``SequentialWriter``): with ``max_bag_size`` (bytes) and/or ``max_bag_duration_s`` the bag is
written as ``<stem>_0.mcap``, ``<stem>_1.mcap``, … Before each message the writer checks the
file in progress: when the bytes written to it so far reach ``max_bag_size``, or the message's
log time is more than ``max_bag_duration_s`` after the file's first message, that file is
finished (summary, footer: complete on disk from then on) and the message starts the next one,
which registers every schema and channel again (each file reads on its own). As in rosbag2's
MCAP storage the size is that of the file on disk, which grows by whole chunks: a file exceeds
the limit by at most one chunk (``chunk_size`` before compression). A file holds at least one
message. metadata.yaml, written at :meth:`close`, lists every file with its start, duration and
message count (hev_ecms_ros.bag.metadata).

Memory over a long recording: the MCAP summary holds one Chunk Index record per chunk, and the
recorder writes a chunk at every flush (four a second with ``flush_period_s`` 0.25), so a day
at real time is ~350 000 chunks. The ``mcap`` writer keeps each as a Python object until
``finish`` (~1.3 kB with a dozen channels: ~19 MB per hour of recording). Here each one is
serialized as it is made and kept in an unnamed temporary file beside the bag (``_SpilledIndex``;
nothing is left behind if the process dies), and read back into the summary at ``finish``:
the file's bytes are those the ``mcap`` writer writes without it.
"""

from __future__ import annotations

import struct
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, BinaryIO

from hev_ecms_ros.bag.metadata import (
    INFORMATION_KEY,
    ROS_DISTRO,
    BagFile,
    TopicInfo,
    bagfile_information,
    dump_yaml,
)
from hev_ecms_ros.bag.typesupport import (
    message_definition,
    normalize_type,
    qos_dict,
    serialize,
    type_hash,
)

LIBRARY = "hev_ecms_ros rosbag writer"

_RECORD_HEAD = struct.Struct("<BQ")  # an MCAP record: opcode, then the body's length


class _RawRecord:
    """One serialized MCAP record that writes its bytes into a summary as they are."""

    __slots__ = ("data",)

    def __init__(self, data: bytes) -> None:
        self.data = data

    def write(self, builder: Any) -> None:
        builder.write(self.data)


class _SpilledIndex:
    """The ``mcap`` writer's list of Chunk Index records, kept on disk instead of in memory.

    ``append`` serializes the record into an unnamed temporary file in ``directory``;
    iterating reads the records back in order (the writer does both and nothing else with
    its list: ``mcap`` 1.6, requirements.txt). Memory stays constant however many chunks."""

    def __init__(self, directory: Path) -> None:
        from mcap.data_stream import RecordBuilder

        self._file = tempfile.TemporaryFile(dir=directory, prefix=".chunk_index_")
        self._builder = RecordBuilder()
        self._count = 0

    def append(self, record: Any) -> None:
        record.write(self._builder)
        self._file.write(self._builder.end())
        self._count += 1

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[_RawRecord]:
        f = self._file
        f.flush()
        f.seek(0)
        for _ in range(self._count):
            head = f.read(_RECORD_HEAD.size)
            _, length = _RECORD_HEAD.unpack(head)
            yield _RawRecord(head + f.read(length))
        f.seek(0, 2)

    def close(self) -> None:
        self._file.close()


@dataclass
class _FileStats:
    """The messages written to one file of the bag (its metadata.yaml ``files:`` entry)."""

    name: str
    count: int = 0
    min_ns: int | None = None
    max_ns: int | None = None

    def entry(self) -> BagFile:
        start = self.min_ns or 0
        end = self.max_ns if self.max_ns is not None else start
        return BagFile(self.name, start, end - start, self.count)


@dataclass(frozen=True)
class _TopicRecord:
    """What a topic's schema and channel are registered with (again in every split file)."""

    info: TopicInfo
    definition: str


class BagWriter:
    """Writes a rosbag2 directory ``path`` holding ``<storage_name>_0.mcap`` (and ``_1``, … when
    split, see the module docstring) and metadata.yaml.

    ``path`` must not exist (like ``ros2 bag record -o``) unless ``overwrite``. Messages are
    written in the order given; times are the caller's (no wall clock). Use as a context
    manager or call :meth:`close` (which writes the MCAP summary and metadata.yaml).
    ``max_bag_size`` (bytes) / ``max_bag_duration_s`` (s of log time): 0 = no split.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        storage_name: str | None = None,
        compression: str = "zstd",
        chunk_size: int = 1024 * 1024,
        overwrite: bool = False,
        file_name: str | None = None,
        custom_data: dict[str, str] | None = None,
        max_bag_size: int = 0,
        max_bag_duration_s: float = 0.0,
    ) -> None:
        from mcap.writer import CompressionType

        if not (isinstance(max_bag_size, int) and max_bag_size >= 0):
            raise ValueError(f"max_bag_size: expected bytes >= 0 (0: no split), got {max_bag_size}")
        if not max_bag_duration_s >= 0.0:
            raise ValueError(
                f"max_bag_duration_s: expected s >= 0 (0: no split), got {max_bag_duration_s}"
            )
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise ValueError(f"bag output {self.path} already exists")
            if not self.path.is_dir():
                raise ValueError(f"bag output {self.path} exists and is not a directory")
            for old in [*self.path.glob("*.mcap"), self.path / "metadata.yaml"]:
                if old.is_file():
                    old.unlink()
        self.path.mkdir(parents=True, exist_ok=True)
        self._stem = storage_name or self.path.name
        self.custom_data = dict(custom_data) if custom_data else None
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": None}
        if compression not in kinds:
            raise ValueError(
                f"compression: expected one of {', '.join(kinds)}, got {compression!r}"
            )
        kind = kinds[compression]
        self._compression = kind if kind is not None else CompressionType.NONE
        self._chunk_size = chunk_size
        self.max_bag_size = max_bag_size
        self._max_duration_ns = round(max_bag_duration_s * 1e9)
        self._topics: dict[str, _TopicRecord] = {}  # registration order
        self._counts: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._min_ns: int | None = None
        self._max_ns: int | None = None
        self._files: list[_FileStats] = []
        self._closed = False
        self._open_file(file_name or f"{self._stem}_0.mcap")

    @property
    def file_name(self) -> str:
        """The name of the file in progress (the last one once closed)."""
        return self._files[-1].name

    @property
    def file_names(self) -> list[str]:
        """Every file of the bag so far, in recording order."""
        return [f.name for f in self._files]

    def _open_file(self, name: str) -> None:
        """Start the MCAP file ``name`` and register every topic known so far in it."""
        from mcap.writer import Writer

        self._stream: BinaryIO = (self.path / name).open("wb")
        self._writer = Writer(
            self._stream,
            chunk_size=self._chunk_size,
            compression=self._compression,
            use_chunking=True,
        )
        self._index = _SpilledIndex(self.path)
        # the writer's own list of Chunk Index records (name-mangled), replaced by one on disk
        self._writer._Writer__chunk_indices = self._index  # type: ignore[attr-defined]
        self._writer.start(profile="ros2", library=LIBRARY)
        self._stream.flush()  # the header on disk: never a 0-byte file
        self._files.append(_FileStats(name))
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        for record in self._topics.values():
            self._register(record)

    def _register(self, record: _TopicRecord) -> None:
        info = record.info
        if info.type not in self._schemas:
            self._schemas[info.type] = self._writer.register_schema(
                name=info.type, encoding="ros2msg", data=record.definition.encode("utf-8")
            )
        self._channels[info.name] = self._writer.register_channel(
            topic=info.name,
            message_encoding="cdr",
            schema_id=self._schemas[info.type],
            metadata={
                "offered_qos_profiles": dump_yaml(info.offered_qos_profiles),
                "topic_type_hash": info.type_description_hash,
            },
        )

    def _finish_file(self) -> None:
        """Write the file in progress' rosbag2 metadata record, summary and footer; close it."""
        self._writer.add_metadata(
            "rosbag2",
            {
                "serialized_metadata": dump_yaml(self.metadata()[INFORMATION_KEY]),
                "ROS_DISTRO": ROS_DISTRO,
            },
        )
        self._writer.finish()
        self._stream.flush()
        self._stream.close()
        self._index.close()

    def _should_split(self, log_time_ns: int) -> bool:
        current = self._files[-1]
        if current.count == 0 or current.min_ns is None:
            return False
        if self.max_bag_size and self._stream.tell() >= self.max_bag_size:
            return True
        return bool(self._max_duration_ns) and log_time_ns - current.min_ns > self._max_duration_ns

    def _split(self) -> None:
        self._finish_file()
        self._open_file(f"{self._stem}_{len(self._files)}.mcap")

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def add_topic(
        self,
        name: str,
        type_name: str,
        qos: Sequence[dict[str, Any]] | None = None,
        *,
        definition: str | None = None,
        type_description_hash: str | None = None,
    ) -> None:
        """Register a topic (once). ``qos`` defaults to reliable/volatile keep_last 10;
        ``definition`` (ros2msg text) and ``type_description_hash`` default to the installed
        interface's (no hash when only the definition is given)."""
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")
        if name in self._topics:
            existing = self._topics[name].info.type
            if existing != normalize_type(type_name):
                raise ValueError(f"topic {name}: registered as {existing}, got {type_name}")
            return
        full = normalize_type(type_name)
        known = next((r.definition for r in self._topics.values() if r.info.type == full), None)
        if known is not None:
            text = known  # one schema per type
        else:
            text = definition if definition is not None else message_definition(full)
        profiles = list(qos) if qos is not None else [qos_dict()]
        if type_description_hash is not None:
            thash = type_description_hash
        else:
            thash = type_hash(full) if definition is None else ""
        record = _TopicRecord(TopicInfo(name, full, 0, "cdr", profiles, thash), text)
        self._register(record)
        self._topics[name] = record
        self._counts[name] = 0
        self._seq[name] = 0

    def has_topic(self, name: str) -> bool:
        return name in self._topics

    def write(
        self,
        topic: str,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int | None = None,
    ) -> None:
        """Append one serialized (CDR) message of a registered topic; ``sequence`` defaults to
        the topic's message count so far."""
        if self._closed:
            raise ValueError(f"bag {self.path} is closed")
        if topic not in self._topics:
            raise ValueError(f"topic {topic}: not registered (call add_topic first)")
        if log_time_ns < 0:
            raise ValueError(f"topic {topic}: negative log time {log_time_ns}")
        pub = log_time_ns if publish_time_ns is None else publish_time_ns
        if self._should_split(log_time_ns):
            self._split()
        self._writer.add_message(
            channel_id=self._channels[topic],
            log_time=int(log_time_ns),
            data=bytes(data),
            publish_time=int(pub),
            sequence=self._seq[topic] if sequence is None else int(sequence),
        )
        self._seq[topic] += 1
        self._counts[topic] += 1
        self._min_ns = log_time_ns if self._min_ns is None else min(self._min_ns, log_time_ns)
        self._max_ns = log_time_ns if self._max_ns is None else max(self._max_ns, log_time_ns)
        f = self._files[-1]
        f.count += 1
        f.min_ns = log_time_ns if f.min_ns is None else min(f.min_ns, log_time_ns)
        f.max_ns = log_time_ns if f.max_ns is None else max(f.max_ns, log_time_ns)

    def write_message(
        self, topic: str, msg: Any, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Serialize ``msg`` with rclpy and append it."""
        self.write(topic, serialize(msg), log_time_ns, publish_time_ns)

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    def counts(self) -> dict[str, int]:
        return dict(self._counts)

    def metadata(self) -> dict[str, Any]:
        """The metadata.yaml mapping of what was written so far."""
        start = self._min_ns or 0
        duration = (self._max_ns - start) if self._max_ns is not None else 0
        written = [
            replace(record.info, message_count=self._counts[name])
            for name, record in self._topics.items()
        ]
        files = [f.entry() for f in self._files]
        info = bagfile_information(written, files, start, duration)
        if self.custom_data:
            info[INFORMATION_KEY]["custom_data"] = dict(self.custom_data)
        return info

    def flush(self) -> None:
        """Write the chunk in progress and flush the file (no fsync: this protects against a
        process crash, not a power loss). Cheap when nothing was written since the last call."""
        if not self._closed:
            self._writer.flush()

    def close(self) -> None:
        """Finish the MCAP file (summary, indexes) and write metadata.yaml. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._finish_file()
        meta = self.metadata()
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(dump_yaml(meta), encoding="utf-8")
        tmp.replace(self.path / "metadata.yaml")
