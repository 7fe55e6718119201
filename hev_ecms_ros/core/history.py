"""Onboard driving history: the samples the vehicle has observed, behind an optional prior.

The ROS history node and the offline scenario loop both append one observed sample at a time
(time, speed, acceleration, slope) and ask for the last ``length_s`` seconds as a DriveCycle to
feed the predictor. Before enough driving has been observed the window is filled from the tail
of a *prior* cycle (DESIGN.md: at t = 0 the history is the database cycle), so the window always
has the requested length once prior + observed samples suffice.

The window's time axis restarts at 0 (``time = dt·arange(n)``): the predictor uses the shape of
the history, not its clock. Its acceleration is the DriveCycle's backward difference of the
window speed (the stored accelerations are kept for inspection, :meth:`accelerations`).
"""

from __future__ import annotations

import math

import numpy as np

from hev_ecms_ros.core.cycles import DriveCycle
from hev_ecms_ros.core.types import FloatArray


class HistoryBuffer:
    """Ring of observed samples (bounded by ``capacity_s``) behind an optional prior."""

    def __init__(
        self, dt: float = 1.0, capacity_s: float = 3600.0, prior: DriveCycle | None = None
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be a positive number, got {dt}")
        if not (math.isfinite(capacity_s) and capacity_s >= dt):
            raise ValueError(f"capacity_s: must be >= dt, got {capacity_s}")
        if prior is not None and not math.isclose(prior.dt, dt, rel_tol=1e-9):
            raise ValueError(f"prior: sample period {prior.dt} s differs from dt {dt} s")
        self.dt = float(dt)
        self.capacity = round(capacity_s / dt)
        self._prior_speed = np.zeros(0) if prior is None else np.array(prior.speed)
        self._prior_slope = np.zeros(0) if prior is None else np.array(prior.slope)
        self._prior_accel = np.zeros(0) if prior is None else np.array(prior.accel)
        self._time: list[float] = []
        self._speed: list[float] = []
        self._accel: list[float] = []
        self._slope: list[float] = []
        self._dropped = 0  # observed samples discarded beyond the capacity

    def __len__(self) -> int:
        """Number of observed samples held (the prior not counted)."""
        return len(self._time)

    @property
    def last_time(self) -> float | None:
        return self._time[-1] if self._time else None

    def append(self, time: float, speed: float, accel: float, slope: float) -> None:
        """Add one observed sample; rejects non-finite values and non-increasing time."""
        t, v, a, s = float(time), float(speed), float(accel), float(slope)
        if not (math.isfinite(t) and math.isfinite(v) and math.isfinite(a) and math.isfinite(s)):
            for name, x in (("time", time), ("speed", speed), ("accel", accel), ("slope", slope)):
                if not math.isfinite(float(x)):
                    raise ValueError(f"history sample: {name} must be finite, got {x}")
        if v < 0:
            raise ValueError(f"history sample: speed must be >= 0, got {speed} m/s")
        if abs(s) >= math.pi / 2:
            raise ValueError(f"history sample: |slope| must be < pi/2 rad, got {slope}")
        times = self._time
        if times and not t > times[-1]:
            raise ValueError(
                f"history sample: time {time} s does not increase (last {times[-1]} s)"
            )
        times.append(t)
        self._speed.append(v)
        self._accel.append(a)
        self._slope.append(s)
        self._trim()

    def extend(
        self, time: FloatArray, speed: FloatArray, accel: FloatArray, slope: FloatArray
    ) -> None:
        """:meth:`append` of each sample in order (arrays of equal length), checked at once;
        with a bad sample the samples before it are appended and the same error is raised."""
        t, v, a, s = (np.asarray(x, dtype=np.float64) for x in (time, speed, accel, slope))
        if not t.shape == v.shape == a.shape == s.shape or t.ndim != 1:
            raise ValueError(
                "history samples: time, speed, accel and slope must be 1-D of one length"
            )
        if t.size == 0:
            return
        last = self._time[-1] if self._time else -math.inf
        ok = (
            np.all(np.isfinite(t) & np.isfinite(v) & np.isfinite(a) & np.isfinite(s))
            and np.all(v >= 0)
            and np.all(np.abs(s) < math.pi / 2)
            and t[0] > last
            and np.all(np.diff(t) > 0)
        )
        if not ok:  # the sample-by-sample path finds the first bad sample and says why
            for k in range(t.size):
                self.append(float(t[k]), float(v[k]), float(a[k]), float(s[k]))
            return
        self._time.extend(t.tolist())
        self._speed.extend(v.tolist())
        self._accel.extend(a.tolist())
        self._slope.extend(s.tolist())
        self._trim()

    def _trim(self) -> None:
        """Drop the oldest observed samples beyond the capacity (counted in ``_dropped``)."""
        drop = len(self._time) - self.capacity
        if drop > 0:
            del self._time[:drop], self._speed[:drop], self._accel[:drop], self._slope[:drop]
            self._dropped += drop

    def available(self) -> int:
        """Samples a window can draw from (prior + observed)."""
        return int(self._prior_speed.size) + len(self._speed)

    def window(self, length_s: float, name: str = "history") -> DriveCycle:
        """The last ``length_s`` s (prior tail first, then observed) as a DriveCycle."""
        if not (math.isfinite(length_s) and length_s > 0):
            raise ValueError(f"length_s: must be a positive number, got {length_s}")
        n = round(length_s / self.dt)
        if n < 2:
            raise ValueError(f"length_s: {length_s} s is fewer than 2 samples at dt {self.dt} s")
        if n > self.available():
            raise ValueError(
                f"history: {length_s} s requested but only {self.available() * self.dt} s "
                "(prior + observed) held"
            )
        if self._dropped and n > len(self._speed):
            raise ValueError(
                f"history: {length_s} s requested but the capacity holds only "
                f"{self.capacity * self.dt} s of observed driving"
            )
        speed = np.concatenate([self._prior_speed, np.asarray(self._speed)])[-n:]
        slope = np.concatenate([self._prior_slope, np.asarray(self._slope)])[-n:]
        return DriveCycle(name, self.dt * np.arange(n, dtype=np.float64), speed, slope)

    def accelerations(self) -> FloatArray:
        """The stored accelerations of the observed samples (m/s²)."""
        return np.asarray(self._accel, dtype=np.float64)
