"""rosbag2 reader: a rosbag2 directory (its ``metadata.yaml`` lists the files, split bags
included), a directory of ``.mcap`` files without metadata, or a bare ``.mcap`` file. Bags written
by ``ros2 bag record`` (MCAP storage) read the same way: messages come in log-time order with
their log time (receive time) and publish time. SQLite3 (``.db3``) storage is refused with a
message saying so.

An *unfinished* MCAP file (its writer was killed: no summary, no footer, often a chunk cut in
the middle) is read too: :func:`read_unfinished` streams it from the start and keeps every
complete record up to the first one that is cut (the MCAP stream reader raises there:
``EndOfFile``, ``struct.error``, ``RecordLengthLimitExceeded``, a chunk that does not
decompress); :attr:`BagReader.unfinished` names such files and why the read stopped, and
``hev-ecms bag-info`` says so. ``hev-ecms bag-repair`` (hev_ecms_ros.bag.repair) rewrites them.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hev_ecms_ros.bag.metadata import TopicInfo, parse_qos, read_metadata
from hev_ecms_ros.bag.typesupport import deserialize, normalize_type


@dataclass(frozen=True)
class BagMessage:
    topic: str
    type: str
    data: bytes  # serialized CDR
    log_time_ns: int  # receive time (rosbag2 "recv_timestamp")
    publish_time_ns: int  # send time (rosbag2 "send_timestamp"; = log time in old bags)
    sequence: int = 0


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
                self.metadata = read_metadata(meta_path)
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
                self.files = sorted(self.path.glob("*.mcap"), key=split_index)
                if not self.files:
                    db3 = list(self.path.glob("*.db3"))
                    what = "SQLite3 (.db3) bags are not supported" if db3 else "no .mcap files"
                    raise ValueError(f"{self.path}: {what}")
        else:
            if self.path.suffix != ".mcap":
                raise ValueError(
                    f"{self.path}: expected a bag directory or a .mcap file{_log_hint(self.path)}"
                )
            self.files = [self.path]
        if not self.files:
            raise ValueError(f"{self.path}: the bag lists no files")
        # Files without summary and footer (writer killed): read from the start, see module doc.
        self.unfinished: dict[Path, UnfinishedFile] = {}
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
            if not ends_with_magic(f):
                u = read_unfinished(f)
                self.unfinished[f] = u
                _check_profile(f, u.profile)
                channels, schemas = u.channels, u.schemas
                stats = (u.counts, u.start_ns, u.end_ns)
            else:
                with f.open("rb") as fh:
                    reader = make_reader(fh)
                    _check_profile(f, reader.get_header().profile)
                    summary = reader.get_summary()
                if summary is None:
                    u = read_unfinished(f)
                    channels, schemas = u.channels, u.schemas
                    stats = (u.counts, u.start_ns, u.end_ns)
                else:
                    channels, schemas = summary.channels, summary.schemas
                    st = summary.statistics
                    if st is not None:
                        per = dict(st.channel_message_counts)
                        stats = (per, st.message_start_time, st.message_end_time)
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
                qos.setdefault(ch.topic, parse_qos(ch.metadata.get("offered_qos_profiles")))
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
                    qos[name] = parse_qos(tm.get("offered_qos_profiles"))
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

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns

    @property
    def message_count(self) -> int:
        return sum(t.message_count for t in self.topics.values())

    @property
    def complete(self) -> bool:
        """True when every file was closed (summary and footer) and a directory has its
        metadata.yaml; see :meth:`problems`."""
        return not self.problems()

    def problems(self) -> list[str]:
        """One line per reason the bag is not complete (empty for a complete bag)."""
        out = [
            f"{f.name}: unfinished: no summary (the writer was not closed); "
            f"{u.message_count} messages readable, read stopped at {u.stop}"
            for f, u in self.unfinished.items()
        ]
        if self.path.is_dir() and self.metadata is None:
            out.append("metadata.yaml missing")
        return out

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
            if f in self.unfinished:
                yield from salvaged(index, f)
                return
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

        def salvaged(index: int, f: Path) -> Iterator[tuple[int, int, int, BagMessage]]:
            # An unfinished file has no index to read in log-time order: read it all, then
            # sort (stable: ties keep the order in the file).
            u = read_unfinished(f, keep=True)
            chosen: list[tuple[int, int, Any, Any]] = []
            for rec in u.messages:
                ch = u.channels.get(rec.channel_id)
                if ch is not None and (wanted is None or ch.topic in wanted):
                    chosen.append((int(rec.log_time), len(chosen), rec, ch))
            chosen.sort(key=lambda x: (x[0], x[1]))
            for t, k, rec, ch in chosen:
                schema = u.schemas.get(ch.schema_id)
                tname = normalize_type(schema.name) if schema is not None else ""
                yield (
                    t,
                    index,
                    k,
                    BagMessage(
                        ch.topic,
                        tname,
                        bytes(rec.data),
                        t,
                        int(rec.publish_time),
                        int(rec.sequence),
                    ),
                )

        streams = [one(i, f) for i, f in enumerate(self.files)]
        for item in heapq.merge(*streams, key=lambda x: (x[0], x[1], x[2])):
            yield item[3]

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """(raw, rclpy message) pairs in log-time order."""
        for m in self.messages(topics):
            yield m, deserialize(m.data, m.type)


MCAP_MAGIC = b"\x89MCAP0\r\n"
# The largest record the salvage reads (a chunk of the recorder is about 1 MiB; a cut file's last
# length field may be garbage or a writer's placeholder).
SALVAGE_RECORD_LIMIT = 256 * 1024 * 1024


def ends_with_magic(path: Path) -> bool:
    """True when the file ends with the MCAP magic (the writer finished it)."""
    size = path.stat().st_size
    if size < 2 * len(MCAP_MAGIC):
        return False
    with path.open("rb") as fh:
        fh.seek(size - len(MCAP_MAGIC))
        return fh.read(len(MCAP_MAGIC)) == MCAP_MAGIC


@dataclass
class UnfinishedFile:
    """What :func:`read_unfinished` found in an MCAP file read from its start."""

    path: Path
    profile: str | None = None  # the header's profile; None when the header is cut
    schemas: dict[int, Any] = field(default_factory=dict)  # mcap.records.Schema by id
    channels: dict[int, Any] = field(default_factory=dict)  # mcap.records.Channel by id
    counts: dict[int, int] = field(default_factory=dict)  # messages per channel id
    start_ns: int = 0
    end_ns: int = 0
    messages: list[Any] = field(default_factory=list)  # mcap.records.Message (``keep=True``)
    stop: str = "footer"  # "footer" (complete) or why the read stopped

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


def read_unfinished(path: Path, *, keep: bool = False) -> UnfinishedFile:
    """Every complete record of an MCAP file, read in file order from the start (chunks
    expanded), up to the footer or the first record that is cut or unreadable; ``keep`` keeps
    the Message records. ValueError when the file is empty or not an MCAP file."""
    from mcap.exceptions import InvalidMagic, McapError
    from mcap.records import Channel, Header, Message, Schema
    from mcap.stream_reader import StreamReader

    size = path.stat().st_size
    if size == 0:
        raise ValueError(
            f"{path}: empty file (0 bytes): its writer stopped before anything was written"
        )
    out = UnfinishedFile(path)
    start: int | None = None
    end: int | None = None
    with path.open("rb") as fh:
        records = StreamReader(fh, record_size_limit=SALVAGE_RECORD_LIMIT).records
        try:
            for rec in records:
                if isinstance(rec, Message):
                    out.counts[rec.channel_id] = out.counts.get(rec.channel_id, 0) + 1
                    t = int(rec.log_time)
                    start = t if start is None else min(start, t)
                    end = t if end is None else max(end, t)
                    if keep:
                        out.messages.append(rec)
                elif isinstance(rec, Schema):
                    out.schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    out.channels[rec.id] = rec
                elif isinstance(rec, Header):
                    out.profile = rec.profile
        except InvalidMagic:
            raise ValueError(f"{path}: not an MCAP file (no MCAP magic at its start)") from None
        except (McapError, struct.error, EOFError) as exc:
            out.stop = _stop_reason(exc, fh.tell(), size)
        except Exception as exc:  # e.g. a chunk cut so that it does not decompress
            out.stop = _stop_reason(exc, fh.tell(), size)
    out.start_ns, out.end_ns = int(start or 0), int(end or 0)
    return out


def _stop_reason(exc: BaseException, offset: int, size: int) -> str:
    text = str(exc).strip()
    what = type(exc).__name__ + (f" ({text[:80]})" if text else "")
    return f"{what} near byte {offset} of {size}"


def _check_profile(f: Path, profile: str | None) -> None:
    if profile not in (None, "ros2", ""):
        raise ValueError(f"{f}: MCAP profile {profile!r} is not ros2")


def split_index(path: Path) -> tuple[str, int]:
    """Sort key of a split bag's files: ``name_10.mcap`` after ``name_9.mcap``."""
    stem, _, idx = path.stem.rpartition("_")
    return (stem, int(idx)) if idx.isdigit() else (path.stem, 0)


def _log_hint(path: Path) -> str:
    """What to do with a GNSS log given where a bag is wanted (its extension says it is one)."""
    from hev_ecms_ros.gnsslog.readers import EXTENSIONS

    log = EXTENSIONS.get(path.suffix.lower())
    if log is None:
        return ""
    if log == "csv":
        return (
            f"; a GNSS log CSV becomes one with `hev-ecms import {path} --out DIR`, a cycle CSV "
            "(time_s,speed_kmh) runs offline as `--cycle`"
        )
    return f"; a {log.upper()} GNSS log becomes one with `hev-ecms import {path} --out DIR`"
