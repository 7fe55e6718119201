"""Pairing two stamped streams by integer-nanosecond stamps, in stamp order, bounded: equal
stamps, or stamps within a tolerance.

The history step pairs the GNSS fix and velocity (within a tolerance: a receiver driver may
stamp the fix and the velocity of one epoch apart, nmea_navsat_driver stamps each NMEA sentence
with the clock when it reads it, and the GGA that gives the fix and the RMC or VTG that gives
the velocity arrive one after the other); the plant step pairs the demand and the torque split
(equal stamps: the split carries the demand's) (:mod:`hev_ecms_ros.core.onboard`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Generic, Literal, TypeVar

A = TypeVar("A")
B = TypeVar("B")
_V = TypeVar("_V")

# Intervals (of either stream) the epoch period is observed over (StampPairer's tolerance cap):
# a rate change or one glitch of two close stamps ages out within this many messages. A lost
# message only lengthens an interval, so the window must also hold one interval of an unbroken
# stream: where each epoch loses one message, alternately the fix and the velocity, every
# interval of both streams is two epochs, and a window of 8 (4 epochs of each) then took 2 P as
# the epoch and paired neighbours at a 20 Hz receiver with 25 % of its messages lost. 32 needs 16
# epochs in a row to lose one message each, alternately: at 30 % loss per message a chance of
# (2 x 0.3 x 0.7 / 2)^16 ~ 1e-11 per epoch.
EPOCH_WINDOW = 32


@dataclass(frozen=True)
class Drop:
    """A message the pairer discarded: why and its stamp.

    ``stale``: its stamp is not after the last processed sample; ``overflow``: more than
    ``max_unpaired`` messages of its stream were waiting (the oldest goes); ``unpaired``: a
    later pair was formed, so it can no longer be paired (stamps arrive in order).
    """

    ns: int
    reason: Literal["stale", "overflow", "unpaired"]

    def message(self, what: str) -> str:
        """The diagnostic text of the drop of a ``what`` message (e.g. "GNSS message")."""
        if self.reason == "stale":
            return f"{what} at {self.ns} ns not after the last processed sample"
        return f"unpaired {what} at {self.ns} ns dropped ({self.reason})"


@dataclass(frozen=True)
class Paired(Generic[A, B]):
    """What one message released: the pairs in stamp order and the messages dropped."""

    pairs: list[tuple[int, A, B]] = field(default_factory=list)
    drops: list[Drop] = field(default_factory=list)


class StampPairer(Generic[A, B]):
    """Pairs two streams by integer-nanosecond stamps, in stamp order, bounded.

    ``add_first`` / ``add_second`` store a message and return every pair it completes (oldest
    first) and what was dropped. A pair is a first-stream message and the second-stream
    message nearest to its stamp within ``tolerance_ns`` (0: equal stamps only), taken as
    soon as both are there, the oldest first-stream message first; the pair carries the
    first-stream stamp. The caller reports a processed pair with :meth:`processed`: later
    messages whose stamp is not after it are refused as stale.

    Two epochs are never paired, whatever the rate: the tolerance is also held below half the
    smallest of the last :data:`EPOCH_WINDOW` intervals of either stream (the epoch period P),
    so a message, a few ms from its own epoch's partner, is never within it of a neighbouring
    epoch's (P away). Without that cap a 20-50 Hz receiver (P 20-50 ms, under a 0.05 s
    tolerance) that lost one velocity paired every later fix with the next epoch's. Before
    either stream has shown an interval (one message each) the epoch is unknown: the first
    pair may then be of neighbouring epochs, when one of them lost a message and the
    tolerance exceeds half the epoch.
    """

    def __init__(self, max_unpaired: int, tolerance_ns: int = 0) -> None:
        if isinstance(max_unpaired, bool) or not isinstance(max_unpaired, int) or max_unpaired < 1:
            raise ValueError(f"max_unpaired: must be an integer >= 1, got {max_unpaired!r}")
        if isinstance(tolerance_ns, bool) or not isinstance(tolerance_ns, int) or tolerance_ns < 0:
            raise ValueError(f"tolerance_ns: must be an integer >= 0, got {tolerance_ns!r}")
        self.max_unpaired = max_unpaired
        self.tolerance_ns = tolerance_ns
        self.first: dict[int, A] = {}
        self.second: dict[int, B] = {}
        self.last_ns: int | None = None
        # the newest stamp of each stream, and the intervals between the stamps of each
        self._newest: dict[int, int] = {}
        self._intervals: deque[int] = deque(maxlen=EPOCH_WINDOW)

    def tolerance_now(self) -> int:
        """The tolerance in force, ns: ``tolerance_ns``, below half the observed epoch."""
        if not self._intervals:
            return self.tolerance_ns
        return min(self.tolerance_ns, (min(self._intervals) - 1) // 2)

    def add_first(self, ns: int, value: A) -> Paired[A, B]:
        out: Paired[A, B] = Paired()
        if self._store(self.first, ns, value, out):
            self._observe(0, ns)
            self._drain(out)
        return out

    def add_second(self, ns: int, value: B) -> Paired[A, B]:
        out: Paired[A, B] = Paired()
        if self._store(self.second, ns, value, out):
            self._observe(1, ns)
            self._drain(out)
        return out

    def _observe(self, stream: int, ns: int) -> None:
        last = self._newest.get(stream)
        if last is None or ns > last:
            if last is not None:
                self._intervals.append(ns - last)
            self._newest[stream] = ns

    def processed(self, ns: int) -> None:
        """The pair at ``ns`` was processed: refuse stamps up to it (and up to every stamp
        processed before) from now on."""
        self.last_ns = ns if self.last_ns is None else max(self.last_ns, ns)

    def waiting(self) -> int:
        """Messages held without a partner."""
        return len(self.first) + len(self.second)

    def _store(self, box: dict[int, _V], ns: int, value: _V, out: Paired[A, B]) -> bool:
        if self.last_ns is not None and ns <= self.last_ns:
            out.drops.append(Drop(ns, "stale"))
            return False
        box[ns] = value
        if len(box) > self.max_unpaired:
            oldest = min(box)
            del box[oldest]
            out.drops.append(Drop(oldest, "overflow"))
        return True

    def _drain(self, out: Paired[A, B]) -> None:
        while True:
            match = self._match()
            if match is None:
                return
            a, b = match
            for box, cut in ((self.first, a), (self.second, b)):
                for old in sorted(k for k in box if k < cut):
                    del box[old]
                    out.drops.append(Drop(old, "unpaired"))
            out.pairs.append((a, self.first.pop(a), self.second.pop(b)))

    def _match(self) -> tuple[int, int] | None:
        """(first stamp, second stamp) of the oldest pair there is, or None."""
        if self.tolerance_ns == 0:
            both = self.first.keys() & self.second.keys()
            return (min(both), min(both)) if both else None
        if not self.second:
            return None
        tolerance = self.tolerance_now()
        for a in sorted(self.first):
            b = min(self.second, key=lambda k: (abs(k - a), k))
            if abs(b - a) <= tolerance:
                return a, b
        return None
