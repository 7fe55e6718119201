"""The per-sample demand (speed, acceleration, slope) of a paired GNSS fix and velocity.

The history step of the node graph and the offline GNSS bag reader
(``bag.gnss.cycle_from_gnss_bag``) both derive their samples with :class:`GnssDemand`, so the
graph and an offline run of a bag agree by construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from hev_ecms_ros.core.cycles import GradeEstimator, GradeParams, distance_step
from hev_ecms_ros.core.onboard.quality import fix_usable
from hev_ecms_ros.core.onboard.schedule import NS, SampleGrid, UpdateSchedule

SpeedMode = Literal["norm", "horizontal"]


def speed_from_velocity(vx: float, vy: float, vz: float, mode: SpeedMode = "norm") -> float:
    """Speed in m/s from an ENU velocity: its norm (along the road) or its horizontal part."""
    x, y, z = float(vx), float(vy), float(vz)
    if mode == "horizontal":
        return math.sqrt(x * x + y * y)
    if mode == "norm":
        return math.sqrt(x * x + y * y + z * z)
    raise ValueError(f"speed mode: must be norm or horizontal, got {mode!r}")


@dataclass(frozen=True)
class DemandSample:
    """One observed sample: the per-sample demand and where it stands in the schedule."""

    k: int  # sample index: drive time k·dt
    time_s: float  # the stamp in s (the /hev/demand time column)
    drive_time_s: float  # s since the first sample's stamp
    speed: float  # m/s
    accel: float  # m/s², backward difference (cycles.accel_from_speed)
    slope: float  # rad, from altitude over travelled distance (cycles.GradeEstimator)
    update: int | None  # j if sample k starts horizon j (None without an update schedule)
    quality: int = 0  # core.onboard.quality.Quality bits (0: as measured)
    # m travelled since the first sample (cycles.travelled_distance of the simulated samples;
    # a skipped sample holds the last one's, the first simulated one after a dropout adds the
    # distance across it: quality.distance_across_gap)
    distance: float = 0.0


class GnssDemand:
    """Per-sample demand from paired GNSS messages, in stamp order.

    :meth:`sample` turns (stamp, ENU velocity, altitude, fix status) into a
    :class:`DemandSample`: drive time from the first sample's stamp, sample index on the dt grid,
    speed (:func:`speed_from_velocity`), slope (``GradeEstimator``: the grade rule of
    ``cycles.grade``, the per-sample form of ``cycles.observed``), acceleration
    (v[k] − v[k−1]) / dt, 0 for the first sample: the same
    IEEE operations as ``cycles.accel_from_speed``; the distance travelled
    (:meth:`next_distance`, the steps of ``cycles.travelled_distance``). A sample that cannot
    be used raises ``ValueError`` with the reason. :meth:`commit` makes it the previous
    sample of the next.

    ``schedule``: the update schedule (the sample's ``update`` is filled in), or only the
    sample grid (an offline reader of a bag: ``update`` is None).
    """

    def __init__(
        self,
        schedule: UpdateSchedule | SampleGrid,
        speed_mode: SpeedMode = "norm",
        initial_slope: float = 0.0,
        grade: GradeParams | None = None,
    ) -> None:
        speed_from_velocity(0.0, 0.0, 0.0, speed_mode)  # rejects an unknown mode now
        self.schedule = schedule
        self.speed_mode: SpeedMode = speed_mode
        self.slope_estimator = GradeEstimator(schedule.dt, initial_slope, grade)
        self.first_ns: int | None = None
        self.last_speed: float | None = None
        self.last_distance: float | None = None  # m, of the last sample committed

    def sample(
        self,
        ns: int,
        velocity: tuple[float, float, float],
        altitude: float,
        status: int = 0,
        latitude: float = math.nan,
        longitude: float = math.nan,
    ) -> DemandSample:
        """The demand of the sample stamped ``ns``; a fix without a position
        (``quality.fix_usable``: NO_FIX, STATUS_UNKNOWN without latitude/longitude) raises."""
        speed = speed_from_velocity(*velocity, self.speed_mode)
        h = float(altitude)
        if not fix_usable(status, latitude, longitude):
            raise ValueError(f"GNSS fix at {ns} ns has no fix (status {status})")
        if not (math.isfinite(speed) and math.isfinite(h)):
            raise ValueError(f"non-finite speed {speed} or altitude {h} at {ns} ns")
        if self.first_ns is None:
            self.first_ns = ns
        drive_time = self.schedule.drive_time(ns, self.first_ns)
        k = self.schedule.sample_index(drive_time)
        if k is None:
            raise ValueError(
                f"sample at drive time {drive_time} s off the {self.schedule.dt} s grid"
            )
        slope = self.slope_estimator.update(speed, h)
        accel = 0.0 if self.last_speed is None else (speed - self.last_speed) / self.schedule.dt
        s = self.schedule
        update = s.update_index(k) if isinstance(s, UpdateSchedule) else None
        distance = self.next_distance(speed)
        return DemandSample(k, ns * NS, drive_time, speed, accel, slope, update, 0, distance)

    def next_distance(self, speed: float) -> float:
        """The distance travelled at a sample at ``speed`` that follows the last committed
        one (0 for the first sample): ``cycles.distance_step``."""
        if self.last_distance is None:
            return 0.0
        return distance_step(self.last_distance, speed, self.schedule.dt)

    def commit(self, sample: DemandSample) -> None:
        """``sample`` was used: the next acceleration differences against its speed, the next
        distance adds to its distance."""
        self.last_speed = sample.speed
        self.last_distance = sample.distance
