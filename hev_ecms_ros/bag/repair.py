"""``hev-ecms bag-repair``: complete a rosbag2 MCAP bag whose writer was killed.

A recorder killed with SIGKILL (or a power cut after the last flush) leaves ``<name>_0.mcap``
without its summary and footer, usually ending in a cut chunk, and no ``metadata.yaml``:
hev_ecms_ros.bag.reader reads it, the ``rosbags`` library and ``ros2 bag`` refuse it. The repair
reads every complete record from the start (:func:`hev_ecms_ros.bag.reader.read_unfinished`)
and writes them again with hev_ecms_ros.bag.writer: the same schemas (definition text), channels
(``offered_qos_profiles`` and ``topic_type_hash`` kept), messages in log-time order with their
log time, publish time and sequence, then the summary, the ``rosbag2`` metadata record and
``metadata.yaml`` version 9 (message counts, start, duration; ``custom_data`` says what was
repaired and where the read stopped).

The original is kept. In place (the default) the repaired file takes the original's name and
the original is renamed ``<name>_0.mcap.orig`` (a stale ``metadata.yaml`` becomes
``metadata.yaml.orig``); with ``out`` the repaired bag is written to a new directory and the
original bag is left untouched. A bag whose file is complete but has no ``metadata.yaml`` gets
only the metadata file. A complete bag, a directory without an MCAP file, a file that is not
MCAP and an empty file are refused with a message.

A split bag (``<name>_0.mcap``, ``<name>_1.mcap``, …, hev_ecms_ros.bag.writer) whose recorder was
killed has every file but the last complete (each finished when the next began) and no
metadata.yaml. Every unfinished file is rewritten as above under its own name (the original kept
as ``.orig``; with ``out`` the complete files are copied there beside it); a last file that
holds nothing (killed between its creation and its header reaching the disk) is set aside as
``.orig`` and not listed. metadata.yaml then lists every file in split order with its start,
duration and message count.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

from hev_ecms_ros.bag.metadata import (
    INFORMATION_KEY,
    BagFile,
    bagfile_information,
    dump_yaml,
    parse_qos,
    read_metadata,
)
from hev_ecms_ros.bag.reader import (
    BagReader,
    UnfinishedFile,
    ends_with_magic,
    read_unfinished,
    split_index,
)
from hev_ecms_ros.bag.writer import BagWriter

ORIG_SUFFIX = ".orig"
TMP_DIR = ".bag-repair.tmp"
REPAIRED_BY = "hev-ecms bag-repair"


@dataclass(frozen=True)
class RepairResult:
    """What :func:`repair_bag` did: ``action`` is ``"none"`` (the bag is complete),
    ``"metadata"`` (metadata.yaml rebuilt) or ``"rewritten"`` (the MCAP file rewritten)."""

    action: str
    bag: Path  # the repaired (or untouched) bag directory
    message_count: int
    counts: dict[str, int] = field(default_factory=dict)
    stop: str = ""  # where the read of the unfinished file stopped
    kept: tuple[Path, ...] = ()  # the originals kept (renamed) in place

    def text(self) -> str:
        if self.action == "none":
            return (
                f"{self.bag}: complete ({self.message_count} messages, summary and metadata.yaml "
                "present): nothing to repair"
            )
        lines = [
            f"{self.bag}: {'metadata.yaml rebuilt' if self.action == 'metadata' else 'repaired'}: "
            f"{self.message_count} messages in {len(self.counts)} topics"
        ]
        if self.stop:
            lines.append(f"  the unfinished file was read up to: {self.stop}")
        lines += [f"  {name}: {n}" for name, n in sorted(self.counts.items())]
        lines += [f"  original kept as {p}" for p in self.kept]
        return "\n".join(lines)


def _bag_files(bag: Path) -> list[Path]:
    if not bag.exists():
        raise FileNotFoundError(f"bag not found: {bag}")
    if not bag.is_dir():
        raise ValueError(f"{bag}: not a bag directory (bag-repair takes the rosbag2 directory)")
    files = sorted(bag.glob("*.mcap"))
    meta = bag / "metadata.yaml"
    if meta.is_file():
        try:
            listed = read_metadata(meta).get("relative_file_paths", [])
        except ValueError:
            listed = []
        files = [*files, *(bag / str(p) for p in listed if (bag / str(p)).is_file())]
    if not files:
        what = (
            "SQLite3 (.db3) bags are not supported" if list(bag.glob("*.db3")) else "no .mcap file"
        )
        raise ValueError(f"{bag}: not a bag: {what}")
    return sorted(set(files), key=split_index)


def repair_bag(bag: str | Path, out: str | Path | None = None) -> RepairResult:
    """Repair the MCAP bag ``bag`` (one file or split) in place, or into the new directory
    ``out``."""
    bag = Path(bag)
    files = _bag_files(bag)
    out_dir = None if out is None else Path(out)
    if out_dir is not None and out_dir.exists():
        raise ValueError(f"--out {out_dir} already exists")
    if len(files) > 1:
        return _repair_split(bag, files, out_dir)
    f = files[0]
    if ends_with_magic(f):
        reader = BagReader(bag)
        if reader.unfinished:
            raise ValueError(f"{bag}: {reader.problems()[0]}")  # footer magic, no summary
        counts = {t.name: t.message_count for t in reader.topics.values()}
        if reader.metadata is not None:
            return RepairResult("none", bag, reader.message_count, counts)
        return _rebuild_metadata(reader, f, out_dir, counts)
    u = read_unfinished(f, keep=True)
    if u.profile is None:
        raise ValueError(f"{f}: the MCAP header is cut: nothing to salvage")
    return _rewrite(bag, f, u, out_dir)


def _rebuild_metadata(
    reader: BagReader, f: Path, out_dir: Path | None, counts: dict[str, int]
) -> RepairResult:
    """A complete MCAP file without metadata.yaml: write the metadata (``ros2 bag reindex``)."""
    target = reader.path
    if out_dir is not None:
        out_dir.mkdir(parents=True)
        shutil.copy2(f, out_dir / f.name)
        target = out_dir
    entry = BagFile(f.name, reader.start_ns, reader.duration_ns, reader.message_count)
    info = bagfile_information(
        list(reader.topics.values()), [entry], reader.start_ns, reader.duration_ns
    )
    (target / "metadata.yaml").write_text(dump_yaml(info), encoding="utf-8")
    check = BagReader(target)
    _verify(check, reader.message_count)
    return RepairResult("metadata", target, check.message_count, counts)


def _check_rosbag2(f: Path, u: UnfinishedFile) -> None:
    for ch in u.channels.values():
        schema = u.schemas.get(ch.schema_id)
        if ch.message_encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
            raise ValueError(
                f"{f}: topic {ch.topic} is not cdr with a ros2msg schema: not a rosbag2 MCAP"
            )


def _write_salvaged(
    f: Path, u: UnfinishedFile, target: Path, file_name: str | None, custom: dict[str, str]
) -> dict[str, int]:
    """The salvaged records of ``f`` written as the one-file bag ``target`` (its file named
    ``file_name``, default the writer's): same channels, messages in log-time order."""
    with BagWriter(target, file_name=file_name, custom_data=custom) as w:
        for ch in sorted(u.channels.values(), key=lambda c: c.id):
            schema = u.schemas[ch.schema_id]
            w.add_topic(
                ch.topic,
                schema.name,
                parse_qos(ch.metadata.get("offered_qos_profiles")),
                definition=schema.data.decode("utf-8"),
                type_description_hash=ch.metadata.get("topic_type_hash", ""),
            )
        order = sorted(range(len(u.messages)), key=lambda k: (u.messages[k].log_time, k))
        for k in order:
            m = u.messages[k]
            ch = u.channels.get(m.channel_id)
            if ch is None:
                raise ValueError(f"{f}: a message of channel {m.channel_id}, which has no record")
            w.write(ch.topic, m.data, m.log_time, m.publish_time, sequence=m.sequence)
        return w.counts()


def _check_in_place(bag: Path, originals: list[Path]) -> Path:
    """Before an in-place repair: no earlier repair's original of ``originals`` is in the way
    and no interrupted repair's staging directory; returns the staging directory."""
    for old in originals:
        orig = old.with_name(old.name + ORIG_SUFFIX)
        if old.exists() and orig.exists():
            raise ValueError(f"{orig} exists: move it away first (an earlier repair's original)")
    staging = bag / TMP_DIR
    if staging.exists():
        raise ValueError(f"{staging} exists (an interrupted repair?): remove it first")
    return staging


def _set_aside(originals: list[Path]) -> list[Path]:
    """Rename each existing file of ``originals`` to ``<name>.orig``; the new names."""
    kept = []
    for old in originals:
        if old.exists():
            orig = old.with_name(old.name + ORIG_SUFFIX)
            old.rename(orig)
            kept.append(orig)
    return kept


def _rewrite(bag: Path, f: Path, u: UnfinishedFile, out_dir: Path | None) -> RepairResult:
    _check_rosbag2(f, u)
    kept: list[Path] = []
    in_place = out_dir is None
    if in_place:
        target = _check_in_place(bag, [f, bag / "metadata.yaml"])
    else:
        assert out_dir is not None
        target = out_dir
    custom = {"repaired_by": REPAIRED_BY, "repaired_from": f.name, "read_stopped_at": u.stop}
    counts = _write_salvaged(f, u, target, f.name if in_place else None, custom)
    if in_place:
        originals = [f, bag / "metadata.yaml"]
        kept += _set_aside(originals)
        for old in originals:
            (target / old.name).rename(old)
        target.rmdir()
        target = bag
    check = BagReader(target)
    _verify(check, u.message_count)
    return RepairResult("rewritten", target, check.message_count, counts, u.stop, tuple(kept))


def _repair_split(bag: Path, files: list[Path], out_dir: Path | None) -> RepairResult:
    """A split bag (module docstring): rewrite its unfinished files, then list every file."""
    meta = bag / "metadata.yaml"
    unfinished: dict[Path, UnfinishedFile] = {}
    dropped: list[Path] = []
    for k, f in enumerate(files):
        if ends_with_magic(f):
            continue
        last = k == len(files) - 1
        if last and f.stat().st_size == 0:
            dropped.append(f)
            continue
        u = read_unfinished(f, keep=True)
        if u.profile is None:
            if last:
                dropped.append(f)
                continue
            raise ValueError(f"{f}: the MCAP header is cut: nothing to salvage")
        _check_rosbag2(f, u)
        unfinished[f] = u
    if not unfinished and not dropped:
        reader = BagReader(bag)  # every file complete: metadata.yaml present or rebuilt
        counts = {t.name: t.message_count for t in reader.topics.values()}
        if reader.metadata is not None and not reader.unfinished:
            return RepairResult("none", bag, reader.message_count, counts)
    in_place = out_dir is None
    if in_place:
        staging = _check_in_place(bag, [*unfinished, *dropped, meta])
        target = bag
    else:
        assert out_dir is not None
        target = out_dir
        staging = out_dir / TMP_DIR
    staging.mkdir(parents=True)
    kept: list[Path] = []
    stops: list[str] = []
    for f, u in unfinished.items():
        custom = {"repaired_by": REPAIRED_BY, "repaired_from": f.name, "read_stopped_at": u.stop}
        _write_salvaged(f, u, staging / f.stem, f.name, custom)
        stops.append(f"{f.name}: {u.stop}")
    if in_place:
        kept += _set_aside([*unfinished, *dropped, meta])
    else:
        for f in files:
            if f not in unfinished and f not in dropped:
                shutil.copy2(f, target / f.name)
    for f in unfinished:
        (staging / f.stem / f.name).rename(target / f.name)
    shutil.rmtree(staging)
    listed = [target / f.name for f in files if f not in dropped]
    _write_split_metadata(target, listed, stops)
    check = BagReader(target)
    expected = sum(BagReader(f).message_count for f in listed)
    _verify(check, expected)
    counts = {t.name: t.message_count for t in check.topics.values()}
    action = "rewritten" if unfinished else "metadata"
    return RepairResult(action, target, check.message_count, counts, "; ".join(stops), tuple(kept))


def _write_split_metadata(bag: Path, files: list[Path], stops: list[str]) -> None:
    """metadata.yaml of the complete files ``files`` of ``bag`` (in split order)."""
    readers = [BagReader(f) for f in files]
    entries = [
        BagFile(f.name, r.start_ns, r.duration_ns, r.message_count)
        for f, r in zip(files, readers, strict=True)
    ]
    whole = BagReader(bag)  # no metadata.yaml yet: every .mcap of the directory, split order
    if [f.name for f in whole.files] != [f.name for f in files]:
        raise ValueError(f"{bag}: unexpected .mcap files {[f.name for f in whole.files]}")
    info = bagfile_information(
        list(whole.topics.values()), entries, whole.start_ns, whole.duration_ns
    )
    if stops:
        info[INFORMATION_KEY]["custom_data"] = {
            "repaired_by": REPAIRED_BY,
            "read_stopped_at": "; ".join(stops),
        }
    tmp = bag / "metadata.yaml.tmp"
    tmp.write_text(dump_yaml(info), encoding="utf-8")
    tmp.replace(bag / "metadata.yaml")


def _verify(reader: BagReader, expected: int) -> None:
    if not reader.complete or reader.message_count != expected:
        raise ValueError(
            f"{reader.path}: the repaired bag holds {reader.message_count} messages, expected "
            f"{expected} ({'; '.join(reader.problems()) or 'complete'})"
        )
