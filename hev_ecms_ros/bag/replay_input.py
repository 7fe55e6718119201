"""A GNSS bag checked for what the lock-step replay needs, when it loads (``hev-ecms launch`` and
replay_node): refused with one line, or played with what was repaired counted.

Refused (ValueError, one line naming the bag and what to do):

* a GNSS topic missing: the history node pairs a fix and a velocity per sample; with one of them
  absent no sample is ever complete;
* fixes further apart (median stamp step) than the longest gap the history node bridges
  (config/gnss.yaml ``max_gap_s``): every model sample would be a dropout, nothing simulated;
* fewer than two samples.

Any other rate plays (1-10 Hz receivers and faster ones, irregular steps, jittered stamps): the
history node puts the fixes onto the model grid of ``sample_period_s``
(``core.onboard.FixGrid``) and the lock-step pacer groups the fixes of one model sample
(``core.onboard.pacer``).

Repaired and counted (:class:`LoadReport`, logged and on the replay's /diagnostics):

* ``duplicates``: a second message of a topic with the same header stamp (the first in log
  order is played, the rest dropped);
* ``incomplete``: a stamp with a fix but no velocity or the reverse; not played, so the history
  node sees a missing sample (a dropout it interpolates or reports);
* ``out_of_order``: samples whose messages were logged before those of an earlier stamp (a
  backward stamp in the bag); the replay plays in stamp order.

Streaming: the bag is read twice, message by message (the MCAP reader decompresses one chunk at
a time), and never held. :func:`index_replay_bag` checks it and keeps the played stamps (8 bytes
per sample: 0.7 MB for a day at 1 Hz; while it reads, ~40 bytes per sample); then
:func:`iter_samples` (stamp order, the lock-step replay) or :func:`iter_timeline` (log-time
order, the timed replay) read it again and give the played messages one at a time, holding only
the samples read ahead of the one due (a bag in stamp order: one). What is played is what
:func:`load_replay_samples` returns (the whole bag in memory, for tests and small tools).
"""

from __future__ import annotations

import itertools
from array import array
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from hev_ecms_ros.bag.gnss import GNSS_TOPICS, Sample

if TYPE_CHECKING:
    from hev_ecms_ros.bag.reader import BagMessage

if TYPE_CHECKING:  # the replay loads the core's cycles only when it publishes a preview
    from hev_ecms_ros.core.cycles.preview import Positions, RoutePreview


@dataclass(frozen=True)
class LoadReport:
    samples: int  # played
    period_s: float  # the bag's median stamp step
    duplicates: int = 0
    incomplete: int = 0
    out_of_order: int = 0

    @property
    def repaired(self) -> bool:
        return bool(self.duplicates or self.incomplete or self.out_of_order)

    def describe(self) -> str:
        hz = f" ({1.0 / self.period_s:g} Hz)" if self.period_s > 0 else ""
        parts = [f"{self.samples} samples every {self.period_s:g} s{hz}"]
        if self.duplicates:
            parts.append(f"{self.duplicates} duplicate message(s) dropped (first kept)")
        if self.incomplete:
            parts.append(f"{self.incomplete} stamp(s) with only a fix or only a velocity dropped")
        if self.out_of_order:
            parts.append(f"{self.out_of_order} sample(s) logged out of stamp order (played sorted)")
        return "; ".join(parts)


def _median_step_ns(stamps: list[int]) -> int:
    steps = sorted(b - a for a, b in itertools.pairwise(stamps))
    return steps[len(steps) // 2]


def _max_gap_s() -> float:
    from hev_ecms_ros.core.config import load_yaml

    return float(load_yaml("gnss")["max_gap_s"])


@dataclass(frozen=True)
class ReplayIndex:
    """A bag checked for the replay (:func:`index_replay_bag`): the stamps of the samples played,
    in stamp order, and what the loading repaired."""

    path: Path
    types: dict[str, str]  # GNSS topic -> type
    stamps: array[int]  # header stamp (ns) of each played sample, ascending
    report: LoadReport

    def __len__(self) -> int:
        return len(self.stamps)

    def position(self, stamp: int) -> int | None:
        """The index of the played sample stamped ``stamp``; None when none is."""
        import bisect

        k = bisect.bisect_left(self.stamps, stamp)
        return k if k < len(self.stamps) and self.stamps[k] == stamp else None


def _gnss_topics(path: str | Path) -> tuple[list[str], dict[str, str]]:
    """The bag's GNSS topics and their types (ValueError: none, or a wrong type)."""
    from hev_ecms_ros import topics
    from hev_ecms_ros.bag.reader import BagReader

    reader = BagReader(path)
    present = [t for t in GNSS_TOPICS if t in reader.topics]
    if not present:
        raise ValueError(
            f"{path} has none of the topics {', '.join(GNSS_TOPICS)} "
            f"(it has {', '.join(reader.topics) or 'no topics'})"
        )
    types = {t: reader.topics[t].type for t in present}
    for t in present:
        expected = topics.BY_NAME[t].type
        if types[t] != expected:
            raise ValueError(f"topic {t} has type {types[t]}, expected {expected}")
    return present, types


def _stamped(path: str | Path, present: list[str]) -> Iterator[tuple[int, BagMessage]]:
    """(header stamp ns, message) of every GNSS message, in log-time order."""
    from hev_ecms_ros.bag.reader import BagReader
    from hev_ecms_ros.bag.typesupport import deserialize
    from hev_ecms_ros.codec import header_stamp_ns, stamp_ns

    for m in BagReader(path).messages(present):
        key = header_stamp_ns(m.data)
        if key is None:
            key = stamp_ns(deserialize(m.data, m.type).header.stamp)
        yield key, m


def index_replay_bag(path: str | Path, sample_period_s: float) -> ReplayIndex:
    """The bag checked and indexed for the replay, read once without holding its messages;
    ValueError (one line) when it cannot be played (module docstring)."""
    import numpy as np

    present, types = _gnss_topics(path)
    stamp_col = array("q")
    topic_col = array("b")
    log_col = array("q")
    for key, m in _stamped(path, present):
        stamp_col.append(key)
        topic_col.append(GNSS_TOPICS.index(m.topic))
        log_col.append(m.log_time_ns)
    if not stamp_col:
        raise ValueError(f"{path} has no {' / '.join(present)} messages")
    missing = [t for t in GNSS_TOPICS if t not in types]
    if missing:
        have = ", ".join(types)
        raise ValueError(
            f"bag {path}: no {' / '.join(missing)} topic (it has {have}); the history node needs "
            f"both {' and '.join(GNSS_TOPICS)} (a fix and a velocity with the same stamp per "
            "sample)"
        )
    st = np.frombuffer(stamp_col, dtype=np.int64)
    tp = np.frombuffer(topic_col, dtype=np.int8)
    lg = np.frombuffer(log_col, dtype=np.int64)
    # the samples (distinct stamps) in stamp order, each message's sample
    uniq, sample_of = np.unique(st, return_inverse=True)
    n = uniq.size
    # out of order: a sample whose earliest message was logged before the latest message of an
    # earlier-stamped sample
    first_log = np.full(n, np.iinfo(np.int64).max)
    last_log = np.full(n, np.iinfo(np.int64).min)
    np.minimum.at(first_log, sample_of, lg)
    np.maximum.at(last_log, sample_of, lg)
    before = np.maximum.accumulate(last_log)[:-1]
    out_of_order = int(np.count_nonzero(first_log[1:] < before))
    # duplicates: messages beyond the first of each (sample, topic)
    per_topic = np.zeros((n, len(GNSS_TOPICS)), dtype=np.int64)
    np.add.at(per_topic, (sample_of, tp), 1)
    duplicates = int(np.sum(np.maximum(per_topic - 1, 0)))
    complete = np.all(per_topic > 0, axis=1)
    incomplete = int(n - np.count_nonzero(complete))
    played = uniq[complete]
    del st, tp, lg, stamp_col, topic_col, log_col, sample_of, first_log, last_log, per_topic
    if played.size < 2:
        raise ValueError(f"bag {path}: fewer than 2 complete GNSS samples ({played.size})")
    step_ns = int(np.sort(np.diff(played))[(played.size - 1) // 2])
    period = step_ns * 1e-9
    max_gap = _max_gap_s()
    if period > max_gap:
        raise ValueError(
            f"bag {path}: its fixes are {period:g} s apart (median), more than the longest gap "
            f"the history node bridges (config/gnss.yaml max_gap_s {max_gap:g} s): every "
            f"{float(sample_period_s):g} s model sample would be a dropout"
        )
    report = LoadReport(int(played.size), period, duplicates, incomplete, out_of_order)
    return ReplayIndex(Path(path), types, array("q", played.tobytes()), report)


def _played(index: ReplayIndex) -> Iterator[tuple[int, int, BagMessage]]:
    """(sample index, topic index, message) of every played message (the first message of each
    topic per played stamp, in log-time order), in log-time order."""
    seen = bytearray(len(index))  # per played sample: bit t set once topic t was played
    for key, m in _stamped(index.path, list(index.types)):
        i = index.position(key)
        if i is None:
            continue  # a stamp not played (incomplete)
        t = GNSS_TOPICS.index(m.topic)
        if seen[i] & (1 << t):
            continue  # a duplicate: the first in log order was played
        seen[i] |= 1 << t
        yield i, t, m


def iter_samples(index: ReplayIndex) -> Iterator[Sample]:
    """The played samples in stamp order (messages in GNSS_TOPICS order), read from the bag as
    they are due: the samples read ahead of the one due are held, nothing else."""
    ahead: dict[int, dict[int, tuple[str, bytes, int]]] = {}
    due = 0
    n_topics = len(GNSS_TOPICS)
    for i, t, m in _played(index):
        ahead.setdefault(i, {})[t] = (m.topic, m.data, m.log_time_ns)
        while len(ahead.get(due, ())) == n_topics:
            got = ahead.pop(due)
            s = Sample(index.stamps[due])
            s.messages = [got[k] for k in range(n_topics)]
            yield s
            due += 1
    if due != len(index):  # the bag changed between the two reads
        raise ValueError(f"bag {index.path}: changed while it was played")


def iter_timeline(index: ReplayIndex) -> Iterator[tuple[int, int, str, bytes]]:
    """The played messages as (log time, sample index, topic, data) in (log time, sample index,
    GNSS_TOPICS) order: the timed replay's timeline, read from the bag as it plays."""
    same: list[tuple[int, int, int, str, bytes]] = []  # the messages of one log time
    for i, t, m in _played(index):
        if same and same[0][0] != m.log_time_ns:
            same.sort(key=lambda x: (x[1], x[2]))
            yield from ((lt, k, topic, data) for lt, k, _, topic, data in same)
            same.clear()
        same.append((m.log_time_ns, i, t, m.topic, m.data))
    same.sort(key=lambda x: (x[1], x[2]))
    yield from ((lt, k, topic, data) for lt, k, _, topic, data in same)


class SampleWindow:
    """The played samples by index, streamed (:func:`iter_samples`): ``window[i]`` reads ahead
    to sample i and releases every sample before it. An index below the last one asked for is
    an IndexError (the lock-step replay asks in order; a resend asks for the last again)."""

    def __init__(self, index: ReplayIndex) -> None:
        self.index = index
        self._it = iter_samples(index)
        self._base = 0  # index of _held[0]
        self._held: list[Sample] = []

    def __len__(self) -> int:
        return len(self.index)

    def __getitem__(self, i: int) -> Sample:
        if i < self._base:
            raise IndexError(f"sample {i} was released (the window starts at {self._base})")
        while self._base + len(self._held) <= i:
            try:
                self._held.append(next(self._it))
            except StopIteration:
                raise IndexError(f"sample {i} of {len(self.index)}") from None
        del self._held[: i - self._base]
        self._base = i
        return self._held[0]


def load_replay_samples(
    path: str | Path, sample_period_s: float
) -> tuple[list[Sample], dict[str, str], LoadReport]:
    """The bag's samples as the replay plays them (all of them in memory), the topic types, and
    what was repaired; ValueError (one line) when the bag cannot be played (see the module
    docstring)."""
    index = index_replay_bag(path, sample_period_s)
    return list(iter_samples(index)), index.types, index.report


def replay_route_preview(
    bag: str | Path, route: str | Path | None, sample_period_s: float = 1.0
) -> RoutePreview:
    """The route preview a replay publishes (/hev/route_preview): the route file ``route``
    (GPX or CSV, ``commands.route_input.read_route_file``), else the bag's own road, as an
    offline run takes a cycle's (``RoutePreview.from_cycle`` of the cycle the bag describes,
    ``bag.gnss.cycle_from_gnss_bag``, its grid times without a fix bridged: a road, not a run).
    ValueError / FileNotFoundError naming the file and the rule."""
    if route is not None and str(route):
        from hev_ecms_ros.commands.route_input import read_route_file

        return read_route_file(route)
    return bag_road(bag, sample_period_s)[0]


def bag_road(bag: str | Path, sample_period_s: float = 1.0) -> tuple[RoutePreview, Positions]:
    """The bag's own road (``RoutePreview.from_cycle`` of the cycle the bag describes, its grid
    times without a fix bridged) and the places its samples were at."""
    from hev_ecms_ros.bag.gnss import gnss_bag_drive
    from hev_ecms_ros.core.cycles.preview import RoutePreview

    cycle, where = gnss_bag_drive(bag, sample_period_s=sample_period_s, bridge_gaps=True)
    return RoutePreview.from_cycle(cycle, f"the road of {bag}"), where
