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
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, BinaryIO

from hev_ecms_ros.bag.metadata import (
    INFORMATION_KEY,
    ROS_DISTRO,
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


class BagWriter:
    """Writes a rosbag2 directory ``path`` holding ``<storage_name>_0.mcap`` and metadata.yaml.

    ``path`` must not exist (like ``ros2 bag record -o``) unless ``overwrite``. Messages are
    written in the order given; times are the caller's (no wall clock). Use as a context
    manager or call :meth:`close` (which writes the MCAP summary and metadata.yaml).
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
    ) -> None:
        from mcap.writer import CompressionType, Writer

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
        stem = storage_name or self.path.name
        self.file_name = file_name or f"{stem}_0.mcap"
        self.custom_data = dict(custom_data) if custom_data else None
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": None}
        if compression not in kinds:
            raise ValueError(
                f"compression: expected one of {', '.join(kinds)}, got {compression!r}"
            )
        self._stream: BinaryIO = (self.path / self.file_name).open("wb")
        kind = kinds[compression]
        self._writer = Writer(
            self._stream,
            chunk_size=chunk_size,
            compression=kind if kind is not None else CompressionType.NONE,
            use_chunking=True,
        )
        self._writer.start(profile="ros2", library=LIBRARY)
        self._stream.flush()  # the header on disk: never a 0-byte file
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, TopicInfo]] = {}
        self._counts: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self._min_ns: int | None = None
        self._max_ns: int | None = None
        self._closed = False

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
        if name in self._channels:
            existing = self._channels[name][1].type
            if existing != normalize_type(type_name):
                raise ValueError(f"topic {name}: registered as {existing}, got {type_name}")
            return
        full = normalize_type(type_name)
        if full not in self._schemas:
            text = definition if definition is not None else message_definition(full)
            self._schemas[full] = self._writer.register_schema(
                name=full, encoding="ros2msg", data=text.encode("utf-8")
            )
        profiles = list(qos) if qos is not None else [qos_dict()]
        if type_description_hash is not None:
            thash = type_description_hash
        else:
            thash = type_hash(full) if definition is None else ""
        channel_id = self._writer.register_channel(
            topic=name,
            message_encoding="cdr",
            schema_id=self._schemas[full],
            metadata={"offered_qos_profiles": dump_yaml(profiles), "topic_type_hash": thash},
        )
        info = TopicInfo(name, full, 0, "cdr", profiles, thash)
        self._channels[name] = (channel_id, info)
        self._counts[name] = 0
        self._seq[name] = 0

    def has_topic(self, name: str) -> bool:
        return name in self._channels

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
        if topic not in self._channels:
            raise ValueError(f"topic {topic}: not registered (call add_topic first)")
        if log_time_ns < 0:
            raise ValueError(f"topic {topic}: negative log time {log_time_ns}")
        pub = log_time_ns if publish_time_ns is None else publish_time_ns
        channel_id = self._channels[topic][0]
        self._writer.add_message(
            channel_id=channel_id,
            log_time=int(log_time_ns),
            data=bytes(data),
            publish_time=int(pub),
            sequence=self._seq[topic] if sequence is None else int(sequence),
        )
        self._seq[topic] += 1
        self._counts[topic] += 1
        self._min_ns = log_time_ns if self._min_ns is None else min(self._min_ns, log_time_ns)
        self._max_ns = log_time_ns if self._max_ns is None else max(self._max_ns, log_time_ns)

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
            replace(info, message_count=self._counts[name])
            for name, (_, info) in self._channels.items()
        ]
        info = bagfile_information(written, self.file_name, start, duration)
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
        meta = self.metadata()
        self._writer.add_metadata(
            "rosbag2",
            {
                "serialized_metadata": dump_yaml(meta[INFORMATION_KEY]),
                "ROS_DISTRO": ROS_DISTRO,
            },
        )
        self._writer.finish()
        self._stream.flush()
        self._stream.close()
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(dump_yaml(meta), encoding="utf-8")
        tmp.replace(self.path / "metadata.yaml")
