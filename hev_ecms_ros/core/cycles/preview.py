"""The route preview (an electronic horizon): the road ahead as altitude along travelled distance.

A :class:`RoutePreview` is what a navigation system knows of the road before the vehicle drives
it: a route file (``commands.route_input``), a previous drive of the same road, or a cycle's own
road (:meth:`RoutePreview.from_cycle`). It is the road only: distance and altitude, no time and
no speed, so it can never stand for the future drive (the true future of a cycle is its speed
trace, ``DriveCycle``; a preview is a different type and the functions that take one check it).

Distance is along the road from the route's start (the simulation's travelled distance,
``cycles.travelled_distance``); past the last point the road holds its last altitude.

A preview says what the vehicle expects ahead; the road it drives is the cycle's own altitude
(``cycles.road_check`` compares the two).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.cycles.cycle import DriveCycle, travelled_distance
from hev_ecms_ros.core.cycles.routes import Route, placed_on_profile, road_profile
from hev_ecms_ros.core.types import FloatArray


@dataclass(frozen=True)
class Positions:
    """Places on the WGS-84 ellipsoid in order (a route's points, a drive's samples), each at
    ``distance_m`` from the first (a drive's travelled distance; a route's along its points)."""

    distance_m: FloatArray
    latitude_deg: FloatArray
    longitude_deg: FloatArray
    # m, the altitude measured at each place (a drive's fix), NaN where none was (a sample
    # bridged across a dropout, a fix without a height); None: no altitudes given
    altitude_m: FloatArray | None = None

    def __post_init__(self) -> None:
        arrays = [
            np.array(a, dtype=np.float64).reshape(-1)
            for a in (self.distance_m, self.latitude_deg, self.longitude_deg)
        ]
        if len({a.size for a in arrays}) != 1 or arrays[0].size < 1:
            raise ValueError("positions: distance, latitude and longitude of one size >= 1")
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise ValueError("positions: distance, latitude and longitude must be finite")
        for name, a in zip(("distance_m", "latitude_deg", "longitude_deg"), arrays, strict=True):
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if self.altitude_m is not None:
            h = np.array(self.altitude_m, dtype=np.float64).reshape(-1)
            if h.size != arrays[0].size or np.any(np.isinf(h)):
                raise ValueError("positions: altitude of the places' size, finite or NaN")
            h.setflags(write=False)
            object.__setattr__(self, "altitude_m", h)


@dataclass(frozen=True)
class RoutePreview:
    """Altitude (m) at ``distance`` (m along the road, strictly increasing from 0)."""

    source: str  # where the preview comes from: a file, a route name, a cycle
    distance: FloatArray
    altitude: FloatArray
    # m: the source's own distance at the preview's 0, the drive's start (a profile CSV whose
    # first row is not at 0: its distances are taken from that row; 0 for every other source)
    origin_m: float = 0.0
    # where the road runs (a GPX/TCX route or a lat/lon CSV: its points in order), None when
    # the source has no positions (a profile, a cycle); only compare_with_road reads it
    path: Positions | None = None
    # m: the altitudes a receiver measured at ``distance`` when ``altitude`` is the road the
    # history node's grade rule reads from them (a recorded track: routes.receiver_road), None
    # for every other source; the road check compares these (:attr:`as_measured`)
    measured: FloatArray | None = None

    def __post_init__(self) -> None:
        s = np.array(self.distance, dtype=np.float64).reshape(-1)
        h = np.array(self.altitude, dtype=np.float64).reshape(-1)
        where = f"route preview {self.source}"
        if s.size < 2 or s.size != h.size:
            raise ValueError(
                f"{where}: needs at least 2 points of distance and altitude, got {s.size} "
                f"and {h.size}"
            )
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(h))):
            raise ValueError(f"{where}: distance and altitude must be finite")
        if s[0] != 0.0 or np.any(np.diff(s) <= 0):
            raise ValueError(f"{where}: distance must start at 0 and strictly increase")
        if self.measured is not None:
            m = np.array(self.measured, dtype=np.float64).reshape(-1)
            if m.size != s.size or not np.all(np.isfinite(m)):
                raise ValueError(
                    f"{where}: measured altitudes must be finite, one per point ({s.size}), "
                    f"got {m.size}"
                )
            m.setflags(write=False)
            object.__setattr__(self, "measured", m)
        for arr in (s, h):
            arr.setflags(write=False)
        object.__setattr__(self, "distance", s)
        object.__setattr__(self, "altitude", h)

    @classmethod
    def from_cycle(cls, cycle: DriveCycle, source: str | None = None) -> RoutePreview:
        """The road of a cycle: its altitude at its travelled distance (the first sample at
        each distance: a standing vehicle adds no point), at the points that make a road
        (``routes.road_profile``: none steeper from the one before than the steepest road of
        config/gnss.yaml, the bound the cycle's own grade is clipped to)."""
        s = travelled_distance(cycle.speed, cycle.dt)
        keep = np.concatenate(([True], np.diff(s) > 0))
        # a receiver's altitude while creeping or settling steps by more than a road climbs
        s, h = road_profile(s[keep], cycle.altitude[keep])
        return cls(source or f"the road of {cycle.name}", s, h)

    @classmethod
    def from_route(cls, route: Route) -> RoutePreview:
        """A configured route's profile (``routes.load_route``)."""
        return cls(f"route {route.name}", route.distance, route.altitude)

    @property
    def as_measured(self) -> RoutePreview:
        """This preview at the altitudes measured (:attr:`measured`), itself when it has none:
        the road a drive's measured altitudes are compared with (``cycles.road_check``)."""
        if self.measured is None:
            return self
        return replace(self, altitude=self.measured, measured=None)

    @property
    def length(self) -> float:
        return float(self.distance[-1])

    def coverage(self, drive_m: float) -> str:
        """How much of a drive of ``drive_m`` (m travelled) this preview covers, for a summary
        line: ``10.00 km (drive 46.50 km; past 10.00 km the level road)`` when the drive is
        longer (past the last point the road holds its last altitude), else
        ``10.00 km (drive 9.00 km)``."""
        return preview_coverage(self.length, drive_m)

    def altitude_at(self, distance: ArrayLike) -> FloatArray:
        """Altitude in m at distance(s) (linear between points; held before 0 and past the end)."""
        s = np.asarray(distance, dtype=np.float64)
        return np.asarray(np.interp(s, self.distance, self.altitude), dtype=np.float64)

    def grade_at(self, distance: ArrayLike) -> FloatArray:
        """dh/ds of the profile segment at s (the later one at a point; 0 past the end)."""
        s = np.asarray(distance, dtype=np.float64)
        seg = np.diff(self.altitude) / np.diff(self.distance)
        j = np.clip(np.searchsorted(self.distance, s, side="right") - 1, 0, seg.size - 1)
        return np.asarray(np.where(s >= self.length, 0.0, seg[j]), dtype=np.float64)

    def lowest_after(self, distance: float) -> float:
        """The lowest altitude of the road from ``distance`` to its end (m)."""
        here = float(self.altitude_at(distance))
        j = int(np.searchsorted(self.distance, distance, side="right"))
        if j >= self.distance.size:
            return here
        return min(here, float(np.min(self.altitude[j:])))

    def along(self, distance: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(altitude, slope in rad) of samples at travelled ``distance`` on this road, placed
        as ``routes.on_route`` places a cycle on a route (``routes.placed_on_profile``)."""
        s = np.asarray(distance, dtype=np.float64)
        return placed_on_profile(s, self.altitude_at(s), self.grade_at(s))


def check_preview(preview: object, what: str) -> RoutePreview:
    """``preview`` itself if it is a :class:`RoutePreview`; TypeError naming ``what`` otherwise
    (a cycle or a demand is the drive, not the road ahead)."""
    if not isinstance(preview, RoutePreview):
        raise TypeError(f"{what}: expected a RoutePreview, got {type(preview).__name__}")
    return preview


__all__ = [
    "Positions",
    "RoutePreview",
    "check_preview",
]


def preview_coverage(length_m: float, drive_m: float) -> str:
    """:meth:`RoutePreview.coverage` of a preview ``length_m`` long."""
    text = f"{length_m / 1e3:.2f} km (drive {drive_m / 1e3:.2f} km"
    if drive_m > length_m:
        text += f"; past {length_m / 1e3:.2f} km the level road"
    return text + ")"
