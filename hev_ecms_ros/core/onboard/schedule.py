"""The onboard update schedule: every H s of drive time, a prediction and a β update.

Drive time is counted from the first sample's stamp; sample k sits at drive time k·dt and
starts horizon j when k = j·H/dt (see :mod:`hev_ecms_ros.core.onboard` for the ordering rule).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.types import FloatArray

NS = 1e-9  # s per stamp nanosecond
GRID_TOLERANCE = 1e-6  # a sample may sit this fraction of dt off the grid


@dataclass(frozen=True)
class SampleGrid:
    """Samples every ``dt`` s of drive time (drive time: stamps minus the first sample's)."""

    dt: float

    def __post_init__(self) -> None:
        check_seconds("dt", self.dt)

    @staticmethod
    def drive_time(ns: int, first_ns: int) -> float:
        """Drive time in s of the stamp ``ns``: stamps minus the first sample's stamp."""
        return (ns - first_ns) * NS

    def nearest_sample(self, drive_time_s: float) -> int:
        """k of the grid point nearest ``drive_time_s`` (for a stamp that has passed through
        float seconds, e.g. the ``time_s`` column of /hev/demand: ~0.24 us at epoch magnitude)."""
        return round(drive_time_s / self.dt)

    def sample_index(self, drive_time_s: float) -> int | None:
        """k of the sample at ``drive_time_s`` (k·dt), None if it lies off the dt grid."""
        k = self.nearest_sample(drive_time_s)
        if k < 0 or abs(drive_time_s - k * self.dt) > GRID_TOLERANCE * self.dt:
            return None
        return k


def check_seconds(name: str, x: object) -> float:
    """``x`` as a positive, finite number of seconds; ValueError naming ``name`` otherwise."""
    if isinstance(x, bool) or not (isinstance(x, int | float) and math.isfinite(x) and x > 0):
        raise ValueError(f"{name}: must be a positive number of seconds, got {x!r}")
    return float(x)


@dataclass(frozen=True)
class UpdateSchedule:
    """Every H s of drive time, β is updated from a prediction of the next H s.

    ``horizon_s`` H must be a multiple of the sample period ``dt`` of at least ``min_steps``
    samples (checked once, here): 2 where H is also the length of a prediction (the shortest
    cycle); the ecms step, which takes its predictions as they come and only updates β every
    H s, accepts 1. ``base_seed`` is the seed of the prediction of update 0; update j uses
    ``base_seed + j``.
    """

    horizon_s: float
    dt: float
    base_seed: int = 0
    min_steps: int = field(default=2, kw_only=True)
    grid: SampleGrid = field(init=False, repr=False, compare=False)  # the dt grid

    def __post_init__(self) -> None:
        for name in ("horizon_s", "dt"):
            check_seconds(name, getattr(self, name))
        if isinstance(self.min_steps, bool) or not isinstance(self.min_steps, int):
            raise ValueError(f"min_steps: expected an integer, got {self.min_steps!r}")
        steps, least = round(self.horizon_s / self.dt), self.min_steps
        if steps < least or abs(steps * self.dt - self.horizon_s) > 1e-9 * self.horizon_s:
            raise ValueError(
                f"horizon_s: must be a multiple of dt ({self.dt} s) of at least {least} "
                f"sample{'s' if least > 1 else ''}, got {self.horizon_s}"
            )
        if isinstance(self.base_seed, bool) or not isinstance(self.base_seed, int):
            raise ValueError(f"base_seed: expected an integer, got {self.base_seed!r}")
        object.__setattr__(self, "grid", SampleGrid(self.dt))

    @property
    def steps(self) -> int:
        """Samples per horizon, H/dt."""
        return round(self.horizon_s / self.dt)

    def drive_time(self, ns: int, first_ns: int) -> float:
        """Drive time in s of the stamp ``ns`` (:meth:`SampleGrid.drive_time`)."""
        return self.grid.drive_time(ns, first_ns)

    def sample_index(self, drive_time_s: float) -> int | None:
        """k of the sample at ``drive_time_s`` (:meth:`SampleGrid.sample_index`)."""
        return self.grid.sample_index(drive_time_s)

    def update_index(self, k: int) -> int | None:
        """j if sample k starts horizon j (k = j·H/dt: predict, update β), else None."""
        return k // self.steps if k % self.steps == 0 else None

    def update_sample(self, j: int) -> int:
        """The sample index k at which update j happens."""
        return j * self.steps

    def seed(self, j: int) -> int:
        """Seed of the prediction of update j."""
        return self.base_seed + j

    def segments(self, n: int) -> list[tuple[int, int, int]]:
        """(j, k0, k1) for a run of n samples: update j at sample k0, β fixed for [k0, k1)."""
        starts = [(j, k) for k in range(n) if (j := self.update_index(k)) is not None]
        ends = [k for _, k in starts[1:]] + [n]
        return [(j, k0, k1) for (j, k0), k1 in zip(starts, ends, strict=True)]

    def window_time(self, k: int, n: int) -> FloatArray:
        """Drive-time column of the n-sample history window of update sample k: [k − n, k)·dt."""
        return (k - n) * self.dt + self.dt * np.arange(n, dtype=np.float64)

    def window_update_index(self, time: ArrayLike) -> int:
        """Update index j of a history window from its time column (it ends just before j·H)."""
        t = np.asarray(time, dtype=np.float64).reshape(-1)
        if t.size == 0:
            raise ValueError("history window: empty time column")
        return self._update_at(float(t[-1]) + self.dt, "history window ending at", float(t[-1]))

    def prediction_update_index(self, time: ArrayLike) -> int:
        """Update index j of a predicted cycle from its time column (it starts at j·H)."""
        t = np.asarray(time, dtype=np.float64).reshape(-1)
        if t.size == 0:
            raise ValueError("prediction: empty time column")
        return self._update_at(float(t[0]), "prediction starting at", float(t[0]))

    def _update_at(self, drive_time_s: float, what: str, shown: float) -> int:
        k = self.sample_index(drive_time_s)
        j = None if k is None else self.update_index(k)
        if j is None:
            raise ValueError(
                f"{what} drive time {shown} s is not at an update (every {self.horizon_s} s)"
            )
        return j


# --- GNSS fixes of any rate onto the model's sample grid -----------------------------------
_V = TypeVar("_V")


@dataclass(frozen=True)
class GridRelease(Generic[_V]):
    """Model sample ``k`` (grid stamp ``ns``: the origin + k·dt) is the fix stamped ``fix_ns``
    (its ``value``)."""

    k: int
    ns: int
    fix_ns: int
    value: _V


# fix intervals the receiver period is observed over (:class:`FixGrid`): a rate change or one
# glitch of two close stamps ages out within this many fixes
PERIOD_WINDOW = 8
# The receiver radius before PERIOD_WINDOW intervals are observed (:class:`FixGrid`), s: half
# the shortest fix interval a 10 Hz receiver gives, whatever its cold start looks like (0.1 s
# epochs, a driver's stamps jittering by at most 10 ms: 10 % of the epoch, the jitter the grid
# tests hold the nearest-fix rule to; two fixes >= 0.1 - 2 * 0.01 = 0.08 s apart), so for
# receivers up to 10 Hz a fix within 0.04 s of a grid time is the nearest that can come. A
# faster receiver's intervals (< 0.08 s) make r = P/2 smaller than this from its first
# interval on; for it, and for any rate and jitter, the fix taken is at most 4x the stamp
# jitter farther from t_k than the nearest (docs/design_decisions.md, "GNSS of any rate")
COLD_RADIUS_S = 0.5 * (0.1 - 2 * 0.01)


class FixGrid(Generic[_V]):
    """GNSS fixes at any rate (1-10 Hz, 20-50 Hz and faster receivers, irregular, clock-stamped
    with jitter) onto the model's
    grid t_k = t_0 + k·dt, t_0 the first fix's stamp; in stamp order, causal.

    The rule (docs/design_decisions.md, "GNSS of any rate"), for grid time t_k and a fix at τ
    with the receiver radius r = min(dt/2, P/2), P the smallest of the last
    :data:`PERIOD_WINDOW` fix intervals up to and including this fix's (before that many
    intervals, r = min(dt/2, :data:`COLD_RADIUS_S`, P/2) over the intervals so far: a cold
    start's first intervals need not be the receiver's period, but no accepted receiver gives
    two fixes closer than 2·COLD_RADIUS_S):

    * the first fix with |τ − t_k| ≤ r is model sample k, at once. No closer fix can still come
      while the receiver keeps its observed period: the next one is ≥ P later, so at least as far
      from t_k. A fix on the grid time is sample k at once (the 1 Hz bags: every fix, as before);
      a 1 Hz driver's early fix (stamped a few ms before t_k) too;
    * without such a fix, sample k is the fix **nearest** t_k among those within ±dt/2 of it,
      decided by the first fix after t_k + r (an early fix beyond r is held as the candidate);
    * a grid time with no fix within dt/2 is a missing sample: nothing is released for it (the
      history step's gap rule interpolates or reports it).

    Fixes taken as measured (speed, altitude, status; no interpolation). Fixes between (a 5 Hz
    receiver's four of five) are no model sample.

    :meth:`add` returns the model samples a fix releases (none, one, or two: a held candidate
    and the fix itself); a stamp not after the last one releases nothing (the caller refuses
    it).
    """

    def __init__(self, dt: float) -> None:
        self.dt = check_seconds("dt", dt)
        self.origin_ns: int | None = None
        self.last_ns: int | None = None
        self.next_k = 0  # the first grid sample not yet released
        self._candidate: tuple[int, _V] | None = None  # (ns, value) early fix for next_k
        self._intervals: deque[int] = deque(maxlen=PERIOD_WINDOW)  # ns between fixes
        self.between = 0  # fixes that were no model sample

    def grid_ns(self, k: int) -> int:
        assert self.origin_ns is not None
        return self.origin_ns + round(k * self.dt * 1e9)

    def radius(self) -> float:
        """r in s: half the observed receiver period, at most dt/2 (at most
        :data:`COLD_RADIUS_S` until :data:`PERIOD_WINDOW` intervals are observed: a cold
        start's first intervals need not be the receiver's period)."""
        if not self._intervals:
            return 0.0
        r = min(0.5 * self.dt, 0.5 * min(self._intervals) * NS)
        return r if len(self._intervals) >= PERIOD_WINDOW else min(r, COLD_RADIUS_S)

    def add(self, ns: int, value: _V) -> list[GridRelease[_V]]:
        if self.origin_ns is None:
            self.origin_ns = self.last_ns = ns
            self.next_k = 1
            return [GridRelease(0, ns, ns, value)]
        assert self.last_ns is not None
        if ns <= self.last_ns:
            return []
        self._intervals.append(ns - self.last_ns)
        self.last_ns = ns
        dt, half, tol = self.dt, 0.5 * self.dt, GRID_TOLERANCE * self.dt
        r = self.radius()
        tau = (ns - self.origin_ns) * NS
        out: list[GridRelease[_V]] = []
        # grid times whose ±dt/2 window this fix has passed: their candidate (if any) is theirs
        while tau > self.next_k * dt + half + tol:
            if self._candidate is not None:
                out.append(self._release(*self._candidate))
            else:
                self.next_k += 1
        t_k = self.next_k * dt
        cand = self._candidate
        if abs(tau - t_k) <= r + tol:  # within the receiver radius: the sample, at once
            if cand is not None:
                self.between += 1
            out.append(self._release(ns, value))
        elif tau > t_k:  # after the radius: the nearer of the candidate and this fix
            if cand is not None and t_k - (cand[0] - self.origin_ns) * NS <= tau - t_k:
                out.append(self._release(*cand))  # the early fix is nearer
                if tau >= self.next_k * dt - half - tol:
                    self._candidate = (ns, value)  # and this one may be the next sample's
                else:
                    self.between += 1
            else:
                if cand is not None:
                    self.between += 1
                out.append(self._release(ns, value))
        elif tau >= t_k - half - tol:  # early, beyond the radius: held
            if cand is not None:
                self.between += 1  # a later early fix is nearer
            self._candidate = (ns, value)
        else:
            self.between += 1
        return out

    def _release(self, fix_ns: int, value: _V) -> GridRelease[_V]:
        k = self.next_k
        self._candidate = None
        self.next_k += 1
        return GridRelease(k, self.grid_ns(k), fix_ns, value)


def grid_groups(stamps: Iterable[int], dt: float) -> list[tuple[int, int | None]]:
    """Per fix stamp (in order): the number of model samples it releases under :class:`FixGrid`
    and the grid stamp of the last of them (None if none): what a lock-step pacer waits for."""
    return list(iter_grid_groups(stamps, dt))


def iter_grid_groups(stamps: Iterable[int], dt: float) -> Iterator[tuple[int, int | None]]:
    """:func:`grid_groups` one stamp at a time."""
    grid: FixGrid[None] = FixGrid(dt)
    for ns in stamps:
        rel = grid.add(ns, None)
        yield len(rel), (rel[-1].ns if rel else None)
