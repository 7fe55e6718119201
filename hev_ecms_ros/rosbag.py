"""rosbag2 directories (metadata.yaml version 9 + NAME_0.mcap) without rosbag2.

Writer: one MCAP file per bag, profile ``ros2``, message encoding ``cdr``, schemas ``ros2msg``
(the message definition with every dependency appended after a line of 80 ``=`` and
``MSG: pkg/Name``, the layout rosbag2 writes), channel metadata ``offered_qos_profiles``
(YAML) and ``topic_type_hash``, a ``rosbag2`` metadata record holding the serialized
metadata, and ``metadata.yaml`` version 9 next to it (``ros_distro: jazzy``). Nothing depends on
the wall clock: the same messages give the same bytes.

Reader: a rosbag2 directory (its ``metadata.yaml`` lists the files, split bags included), a
directory of ``.mcap`` files without metadata, or a bare ``.mcap`` file. Bags written by
``ros2 bag record`` (MCAP storage) read the same way: messages come in log-time order with
their log time (receive time) and publish time. SQLite3 (``.db3``) storage is refused with
a message saying so.

Message (de)serialization uses rclpy (``serialize_message``) and is imported lazily: reading
raw CDR and writing raw CDR (the recorder) need only ``mcap``.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import yaml

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
LIBRARY = "hev_ecms_ros rosbag writer"
SEPARATOR = "=" * 80
INFINITE_DURATION = {"sec": 2147483647, "nsec": 4294967295}  # rmw "infinite" as rosbag2 writes


# --------------------------------------------------------------------------------------------
# message definitions and type hashes from the installed interface packages
# --------------------------------------------------------------------------------------------
def _share_dirs() -> list[Path]:
    import os

    dirs = [Path(sys.prefix) / "share"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    return dirs


def _interface_file(type_name: str, suffix: str) -> Path:
    pkg, kind, name = _split_type(type_name)
    for share in _share_dirs():
        path = share / pkg / kind / f"{name}{suffix}"
        if path.is_file():
            return path
    raise ValueError(f"message type {type_name!r}: no {kind}/{name}{suffix} in {pkg}'s share dir")


def _split_type(type_name: str) -> tuple[str, str, str]:
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"message type {type_name!r}: expected 'pkg/msg/Name'")
    return parts[0], parts[1], parts[2]


def normalize_type(type_name: str) -> str:
    """'pkg/Name' or 'pkg/msg/Name' -> 'pkg/msg/Name'."""
    return "/".join(_split_type(type_name))


def _dependencies(type_name: str) -> list[str]:
    """Every type the message refers to (transitively), from the rosidl type description."""
    desc = json.loads(_interface_file(type_name, ".json").read_text(encoding="utf-8"))
    refs = desc["type_description_msg"]["referenced_type_descriptions"]
    return [str(r["type_name"]) for r in refs] if refs else []


def message_definition(type_name: str) -> str:
    """ros2msg schema text: the .msg file, then each dependency as ``MSG: pkg/Name``."""
    full = normalize_type(type_name)
    parts = [_interface_file(full, ".msg").read_text(encoding="utf-8")]
    for dep in _dependencies(full):
        pkg, _, name = _split_type(dep)
        text = _interface_file(dep, ".msg").read_text(encoding="utf-8")
        parts.append(f"{SEPARATOR}\nMSG: {pkg}/{name}\n{text}")
    return "\n".join(p.rstrip("\n") for p in parts) + "\n"


def type_hash(type_name: str) -> str:
    """The RIHS01 type description hash shipped with the interface package."""
    full = normalize_type(type_name)
    desc = json.loads(_interface_file(full, ".json").read_text(encoding="utf-8"))
    for entry in desc["type_hashes"]:
        if entry["type_name"] == full:
            return str(entry["hash_string"])
    raise ValueError(f"message type {type_name!r}: no type hash in its .json description")


# --------------------------------------------------------------------------------------------
# QoS as rosbag2 stores it
# --------------------------------------------------------------------------------------------
def qos_dict(depth: int = 10, *, latched: bool = False, reliable: bool = True) -> dict[str, Any]:
    """One offered QoS profile in metadata version 9 form."""
    return {
        "history": "keep_last",
        "depth": int(depth),
        "reliability": "reliable" if reliable else "best_effort",
        "durability": "transient_local" if latched else "volatile",
        "deadline": dict(INFINITE_DURATION),
        "lifespan": dict(INFINITE_DURATION),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(INFINITE_DURATION),
        "avoid_ros_namespace_conventions": False,
    }


def qos_for_topic(topic: Any) -> list[dict[str, Any]]:
    """Offered QoS of a :class:`hev_ecms_ros.topics.Topic`."""
    return [qos_dict(topic.depth, latched=topic.latched)]


def _dump_yaml(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=1000)


# --------------------------------------------------------------------------------------------
# records
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    message_count: int
    serialization_format: str = "cdr"
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""


@dataclass(frozen=True)
class BagMessage:
    topic: str
    type: str
    data: bytes  # serialized CDR
    log_time_ns: int  # receive time (rosbag2 "recv_timestamp")
    publish_time_ns: int  # send time (rosbag2 "send_timestamp"; = log time in old bags)
    sequence: int = 0


def to_plain(msg: Any) -> Any:
    """An rclpy message as plain Python data (dicts in field order, lists, numbers, str)."""
    fields = getattr(msg, "get_fields_and_field_types", None)
    if fields is not None:
        return {name: to_plain(getattr(msg, name)) for name in fields()}
    if isinstance(msg, bytes | bytearray):  # rclpy: a `byte` scalar is bytes of length 1
        return int(msg[0]) if len(msg) == 1 else list(msg)
    if hasattr(msg, "tolist"):
        return msg.tolist()
    if isinstance(msg, list | tuple):
        return [to_plain(x) for x in msg]
    return msg


_ENCODERS: dict[str, Any] = {}


def serialize(msg: Any, type_name: str | None = None) -> bytes:
    """CDR bytes of an rclpy message, byte-deterministic (alignment padding is zero).

    rclpy's ``serialize_message`` leaves padding bytes uninitialised, so the same message can
    serialize to different bytes; this encodes from the message definition instead (the
    ros2msg schema text written into the bag, via mcap_ros2's CDR encoder). The result
    deserializes with rclpy to an equal message (tested).
    """
    from mcap_ros2._dynamic import serialize_dynamic

    if type_name is None:
        cls = type(msg)
        pkg = cls.__module__.split(".")[0]
        type_name = f"{pkg}/msg/{cls.__name__}"
    full = normalize_type(type_name)
    enc = _ENCODERS.get(full)
    if enc is None:
        enc = _ENCODERS[full] = serialize_dynamic(full, message_definition(full))[full]
    return bytes(enc(to_plain(msg)))


def deserialize(data: bytes, type_name: str) -> Any:
    from rclpy.serialization import deserialize_message

    from hev_ecms_ros.topics import msg_class

    return deserialize_message(data, msg_class(normalize_type(type_name)))


# --------------------------------------------------------------------------------------------
# writer
# --------------------------------------------------------------------------------------------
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
        self.file_name = f"{stem}_0.mcap"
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
    ) -> None:
        """Register a topic (once). ``qos`` defaults to reliable/volatile keep_last 10."""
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
        thash = type_hash(full) if definition is None else ""
        channel_id = self._writer.register_channel(
            topic=name,
            message_encoding="cdr",
            schema_id=self._schemas[full],
            metadata={"offered_qos_profiles": _dump_yaml(profiles), "topic_type_hash": thash},
        )
        info = TopicInfo(name, full, 0, "cdr", profiles, thash)
        self._channels[name] = (channel_id, info)
        self._counts[name] = 0
        self._seq[name] = 0

    def write(
        self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Append one serialized (CDR) message of a registered topic."""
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
            sequence=self._seq[topic],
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
        start = self._min_ns or 0
        duration = (self._max_ns - start) if self._max_ns is not None else 0
        count = self.message_count
        return {
            "rosbag2_bagfile_information": {
                "version": METADATA_VERSION,
                "storage_identifier": "mcap",
                "duration": {"nanoseconds": duration},
                "starting_time": {"nanoseconds_since_epoch": start},
                "message_count": count,
                "topics_with_message_count": [
                    {
                        "topic_metadata": {
                            "name": info.name,
                            "type": info.type,
                            "serialization_format": "cdr",
                            "offered_qos_profiles": info.offered_qos_profiles,
                            "type_description_hash": info.type_description_hash,
                        },
                        "message_count": self._counts[name],
                    }
                    for name, (_, info) in self._channels.items()
                ],
                "compression_format": "",
                "compression_mode": "",
                "relative_file_paths": [self.file_name],
                "files": [
                    {
                        "path": self.file_name,
                        "starting_time": {"nanoseconds_since_epoch": start},
                        "duration": {"nanoseconds": duration},
                        "message_count": count,
                    }
                ],
                "custom_data": None,
                "ros_distro": ROS_DISTRO,
            }
        }

    def close(self) -> None:
        """Finish the MCAP file (summary, indexes) and write metadata.yaml. Idempotent."""
        if self._closed:
            return
        self._closed = True
        meta = self.metadata()
        self._writer.add_metadata(
            "rosbag2",
            {
                "serialized_metadata": _dump_yaml(meta["rosbag2_bagfile_information"]),
                "ROS_DISTRO": ROS_DISTRO,
            },
        )
        self._writer.finish()
        self._stream.flush()
        self._stream.close()
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(_dump_yaml(meta), encoding="utf-8")
        tmp.replace(self.path / "metadata.yaml")


# --------------------------------------------------------------------------------------------
# reader
# --------------------------------------------------------------------------------------------
def _parse_qos(text_or_list: Any) -> list[dict[str, Any]]:
    if isinstance(text_or_list, str):
        loaded = yaml.safe_load(text_or_list) if text_or_list.strip() else []
    else:
        loaded = text_or_list
    return list(loaded or []) if isinstance(loaded, list) else []


class BagReader:
    """Reads a rosbag2 MCAP bag: a directory (with or without metadata.yaml) or a bare .mcap.

    ``topics`` (name -> TopicInfo with message counts), ``start_ns``/``end_ns``/
    ``duration_ns`` (log time of the first and last message), ``message_count``, and
    :meth:`messages` (log-time order, raw CDR) / :meth:`decoded` (with rclpy messages).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"bag not found: {self.path}")
        self.metadata: dict[str, Any] | None = None
        if self.path.is_dir():
            meta_path = self.path / "metadata.yaml"
            if meta_path.is_file():
                loaded = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
                if not isinstance(loaded, dict) or "rosbag2_bagfile_information" not in loaded:
                    raise ValueError(f"{meta_path}: not a rosbag2 metadata file")
                self.metadata = loaded["rosbag2_bagfile_information"]
                info = self.metadata
                storage = str(info.get("storage_identifier", ""))
                if storage != "mcap":
                    raise ValueError(
                        f"{self.path}: storage {storage!r} is not supported (MCAP only); convert "
                        "it with `ros2 bag convert` to mcap"
                    )
                if info.get("compression_mode"):
                    raise ValueError(
                        f"{self.path}: file/message compression "
                        f"({info.get('compression_format')}) is not supported"
                    )
                self.files = [self.path / str(p) for p in info.get("relative_file_paths", [])]
                missing = [str(f) for f in self.files if not f.is_file()]
                if missing:
                    raise ValueError(f"{self.path}: metadata lists missing file(s) {missing}")
            else:
                self.files = sorted(self.path.glob("*.mcap"), key=_split_index)
                if not self.files:
                    db3 = list(self.path.glob("*.db3"))
                    what = "SQLite3 (.db3) bags are not supported" if db3 else "no .mcap files"
                    raise ValueError(f"{self.path}: {what}")
        else:
            if self.path.suffix != ".mcap":
                raise ValueError(f"{self.path}: expected a bag directory or a .mcap file")
            self.files = [self.path]
        if not self.files:
            raise ValueError(f"{self.path}: the bag lists no files")
        self._scan()

    def _scan(self) -> None:
        from mcap.reader import make_reader

        types: dict[str, str] = {}
        qos: dict[str, list[dict[str, Any]]] = {}
        hashes: dict[str, str] = {}
        counts: dict[str, int] = {}
        start: int | None = None
        end: int | None = None
        for f in self.files:
            with f.open("rb") as fh:
                reader = make_reader(fh)
                header = reader.get_header()
                if header.profile not in ("ros2", ""):
                    raise ValueError(f"{f}: MCAP profile {header.profile!r} is not ros2")
                summary = reader.get_summary()
                if summary is None:
                    channels, schemas, stats = self._scan_without_summary(f)
                else:
                    channels, schemas = summary.channels, summary.schemas
                    stats = summary.statistics
                    if stats is not None:
                        per = dict(stats.channel_message_counts)
                        stats = (per, stats.message_start_time, stats.message_end_time)
                    else:
                        stats = self._count(f)
                per_channel, s, e = stats
                for cid, ch in channels.items():
                    if ch.message_encoding != "cdr":
                        raise ValueError(f"{f}: topic {ch.topic} is {ch.message_encoding}, not cdr")
                    schema = schemas.get(ch.schema_id)
                    if schema is None:
                        raise ValueError(f"{f}: topic {ch.topic} has no schema")
                    tname = normalize_type(schema.name)
                    if types.setdefault(ch.topic, tname) != tname:
                        raise ValueError(f"{self.path}: topic {ch.topic} has two types")
                    qos.setdefault(ch.topic, _parse_qos(ch.metadata.get("offered_qos_profiles")))
                    hashes.setdefault(ch.topic, ch.metadata.get("topic_type_hash", ""))
                    counts[ch.topic] = counts.get(ch.topic, 0) + int(per_channel.get(cid, 0))
                if sum(per_channel.values()):
                    start = s if start is None else min(start, s)
                    end = e if end is None else max(end, e)
        if self.metadata is not None:
            for entry in self.metadata.get("topics_with_message_count", []):
                tm = entry["topic_metadata"]
                name = str(tm["name"])
                types.setdefault(name, normalize_type(str(tm["type"])))
                counts.setdefault(name, 0)
                if not qos.get(name):
                    qos[name] = _parse_qos(tm.get("offered_qos_profiles"))
                if not hashes.get(name):
                    hashes[name] = str(tm.get("type_description_hash", ""))
        self.topics: dict[str, TopicInfo] = {
            name: TopicInfo(
                name,
                types[name],
                counts.get(name, 0),
                "cdr",
                qos.get(name, []),
                hashes.get(name, ""),
            )
            for name in sorted(types)
        }
        self.start_ns = int(start or 0)
        self.end_ns = int(end or 0)

    @staticmethod
    def _count(f: Path) -> tuple[dict[int, int], int, int]:
        from mcap.reader import make_reader

        per: dict[int, int] = {}
        s: int | None = None
        e: int | None = None
        with f.open("rb") as fh:
            for _, ch, msg in make_reader(fh).iter_messages():
                per[ch.id] = per.get(ch.id, 0) + 1
                s = msg.log_time if s is None else min(s, msg.log_time)
                e = msg.log_time if e is None else max(e, msg.log_time)
        return per, int(s or 0), int(e or 0)

    def _scan_without_summary(self, f: Path) -> tuple[Any, Any, tuple[dict[int, int], int, int]]:
        """A file without summary (e.g. a recording cut short): stream through it."""
        from mcap.records import Channel, Message, Schema
        from mcap.stream_reader import StreamReader

        channels: dict[int, Any] = {}
        schemas: dict[int, Any] = {}
        per: dict[int, int] = {}
        s: int | None = None
        e: int | None = None
        with f.open("rb") as fh:
            for rec in StreamReader(fh, skip_magic=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    per[rec.channel_id] = per.get(rec.channel_id, 0) + 1
                    s = rec.log_time if s is None else min(s, rec.log_time)
                    e = rec.log_time if e is None else max(e, rec.log_time)
        return channels, schemas, (per, int(s or 0), int(e or 0))

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Raw messages in log-time order (ties: file, then the order in the file)."""
        import heapq

        from mcap.reader import make_reader

        wanted = None if topics is None else set(topics)
        if wanted is not None:
            unknown = sorted(wanted - set(self.topics))
            if unknown:
                raise ValueError(f"{self.path}: no topic(s) {', '.join(unknown)} in the bag")

        def one(index: int, f: Path) -> Iterator[tuple[int, int, int, BagMessage]]:
            with f.open("rb") as fh:
                reader = make_reader(fh)
                it = reader.iter_messages(
                    topics=None if wanted is None else sorted(wanted), log_time_order=True
                )
                for k, (schema, ch, msg) in enumerate(it):
                    tname = normalize_type(schema.name) if schema is not None else ""
                    yield (
                        msg.log_time,
                        index,
                        k,
                        BagMessage(
                            ch.topic,
                            tname,
                            bytes(msg.data),
                            int(msg.log_time),
                            int(msg.publish_time),
                            int(msg.sequence),
                        ),
                    )

        streams = [one(i, f) for i, f in enumerate(self.files)]
        for item in heapq.merge(*streams, key=lambda x: (x[0], x[1], x[2])):
            yield item[3]

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """(raw, rclpy message) pairs in log-time order."""
        for m in self.messages(topics):
            yield m, deserialize(m.data, m.type)


def _split_index(path: Path) -> tuple[str, int]:
    stem, _, idx = path.stem.rpartition("_")
    return (stem, int(idx)) if idx.isdigit() else (path.stem, 0)


# --------------------------------------------------------------------------------------------
# `ros2 bag info`-like summary
# --------------------------------------------------------------------------------------------
def _fmt_ns(ns: int) -> str:
    return f"{ns / 1e9:.9f}"


def info_text(reader: BagReader) -> str:
    """A text summary in the layout of ``ros2 bag info``."""
    size = sum(f.stat().st_size for f in reader.files)
    lines = [
        f"Files:             {', '.join(f.name for f in reader.files)}",
        f"Bag size:          {_human_size(size)}",
        "Storage id:        mcap",
        f"ROS Distro:        {(reader.metadata or {}).get('ros_distro', 'unknown')}",
        f"Duration:          {_fmt_ns(reader.duration_ns)}s",
        f"Start:             {_fmt_ns(reader.start_ns)} (ns {reader.start_ns})",
        f"End:               {_fmt_ns(reader.end_ns)} (ns {reader.end_ns})",
        f"Messages:          {reader.message_count}",
    ]
    first = True
    for t in reader.topics.values():
        label = "Topic information: " if first else "                   "
        first = False
        lines.append(
            f"{label}Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | "
            f"Serialization Format: {t.serialization_format}"
        )
    if first:
        lines.append("Topic information: ")
    return "\n".join(lines)


def _human_size(n: int) -> str:
    x = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if x < 1024 or unit == "GiB":
            return f"{x:.1f} {unit}" if unit != "B" else f"{n} B"
        x /= 1024
    return f"{n} B"
