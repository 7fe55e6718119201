"""Hilly routes: real roads' altitude along travelled distance, and a speed trace placed on one.

A route is a file ``config/routes/<name>.csv`` of ``distance_m,altitude_m`` (distance along the
road from the route's start, strictly increasing from 0; the altitude of the road there),
registered in ``config/routes.yaml`` with its title, source, licence and what lies past its
end. ``config/routes/README.md`` says where each profile comes from and how it was made
(``tools/route_profile.py``).

:func:`on_route` puts a cycle's speed trace on a route as :func:`roads.closed_road` puts it on
the closed road: the altitude of sample k is the route's altitude at the distance travelled up
to k (linear interpolation between the file's points); the slope of a moving sample is
asin(Δh / Δs) of its interval (what the altitude says, so ``roads.observed`` recovers it), a
standing sample takes the grade of the profile segment where it stands. Past the last point a
route either holds its last altitude (``past_end: hold``, a level road) or, when it ends at
its start's altitude (an out-and-back), is driven again from its start (``past_end: repeat``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.config import (
    check_choice,
    check_keys,
    check_mapping,
    config_dir,
    load_yaml,
    parse_finite,
)
from hev_ecms_ros.core.cycles.cycle import DriveCycle, altitude_from_slope, travelled_distance
from hev_ecms_ros.core.cycles.grade import (
    MIN_STEP,
    GradeParams,
    load_grade_params,
    slope_from_altitude,
)
from hev_ecms_ros.core.geodesy import (
    EARTH_CIRCUMFERENCE_M,
    HEIGHT_BOUNDS,
    HIGHEST_HEIGHT_M,
    LOWEST_HEIGHT_M,
)
from hev_ecms_ros.core.types import FloatArray

# The routes of config/routes.yaml (a test keeps them equal; the command line's --road lists
# them without reading the file).
ROUTE_NAMES = ("pass", "descent", "rolling")
PAST_END = ("hold", "repeat")
COLUMNS = ("distance_m", "altitude_m")
CLOSED_TOLERANCE_M = 0.01  # m: a "repeat" route must end within this of its start altitude
# No step of a profile is steeper than the steepest road: config/gnss.yaml ``max_grade_pct``
# (rise/run, its source there), the bound the cycles' grade from altitude is clipped to
# (``grade.GradeParams``), so a profile and a drive on it are held to one bound. Along the
# road (a profile's distance) the bound is dh/ds = sin(atan(max_grade)) (``max_sine``).
# m: the altitude step of a digital elevation model, whose heights route planners write: SRTM's
# are whole metres (NASA, SRTM v3 user guide: 16-bit signed integer metres). Between points
# closer than ALTITUDE_STEP_M / max_sine (2.85 m at 37.45 %) one such step alone reads steeper
# than a road, so a step of up to one ALTITUDE_STEP_M is taken there (see too_steep).
ALTITUDE_STEP_M = 1.0


def too_steep(rise: float, along: float, grade: GradeParams) -> bool:
    """Whether ``rise`` m of altitude over ``along`` m of road (distance along it) is steeper
    than the steepest road of ``grade`` (``load_grade_params()``): more than
    ``grade.max_sine`` · along, and more than one :data:`ALTITUDE_STEP_M` (points closer than
    2.85 m of a rounded profile)."""
    return abs(rise) > max(grade.max_sine * along, ALTITUDE_STEP_M)


def grade_pct(rise: float, along: float) -> float:
    """The grade in % (rise/run) of ``rise`` m over ``along`` m of road (inf: vertical or
    beyond, |rise| >= along)."""
    run2 = along * along - rise * rise
    return math.copysign(math.inf, rise) if run2 <= 0.0 else 100.0 * rise / math.sqrt(run2)


def steepest_text(grade: GradeParams) -> str:
    """The bound in an error message: ``the steepest road (37.45 %, config/gnss.yaml)``."""
    return f"the steepest road ({100 * grade.max_grade:g} %, config/gnss.yaml max_grade_pct)"


@dataclass(frozen=True)
class Route:
    """A road's altitude profile along distance, with where it comes from."""

    name: str
    title: str
    source: str
    licence: str
    past_end: str  # "hold" or "repeat"
    distance: FloatArray  # m along the road, strictly increasing from 0
    altitude: FloatArray  # m

    @property
    def length(self) -> float:
        """m from the first to the last point."""
        return float(self.distance[-1])

    def altitude_at(self, distance: ArrayLike) -> FloatArray:
        """Altitude in m at travelled distance(s) s ≥ 0 (past the end: held or repeated)."""
        s = self._on_profile(distance)
        return np.asarray(np.interp(s, self.distance, self.altitude), dtype=np.float64)

    def grade_at(self, distance: ArrayLike) -> FloatArray:
        """dh/ds of the profile segment at s (the later segment at a point; 0 past a held end)."""
        raw = np.asarray(distance, dtype=np.float64)
        s = self._on_profile(raw)
        seg = np.diff(self.altitude) / np.diff(self.distance)
        j = np.clip(np.searchsorted(self.distance, s, side="right") - 1, 0, seg.size - 1)
        g = seg[j]
        if self.past_end == "hold":
            g = np.where(raw >= self.length, 0.0, g)
        return np.asarray(g, dtype=np.float64)

    def _on_profile(self, distance: ArrayLike) -> FloatArray:
        s = np.asarray(distance, dtype=np.float64)
        if np.any(s < 0):
            raise ValueError(f"route {self.name}: negative distance {float(np.min(s))} m")
        if self.past_end == "repeat":
            s = np.mod(s, self.length)
        return np.asarray(np.minimum(s, self.length), dtype=np.float64)


def _forward_chain(s: FloatArray, h: FloatArray, limit: float) -> np.ndarray:
    """The first point, then each point within ``limit`` (dh/ds) of the last one kept, and the
    last point (the points before it that it is steeper from given up; never the first)."""
    keep = np.zeros(s.size, dtype=bool)
    keep[0] = True
    last = 0
    for k in range(1, s.size):
        if abs(h[k] - h[last]) <= limit * (s[k] - s[last]):
            keep[k] = True
            last = k
    while last > 0 and last < s.size - 1 and abs(h[-1] - h[last]) > limit * (s[-1] - s[last]):
        keep[last] = False
        last = int(np.flatnonzero(keep[:last])[-1])
    keep[-1] = True
    return keep


def _backward_chain(s: FloatArray, h: FloatArray, limit: float) -> np.ndarray:
    """The last point, then back to the first each point within ``limit`` (dh/ds) of the one
    kept after it."""
    keep = np.zeros(s.size, dtype=bool)
    keep[-1] = True
    last = s.size - 1
    for k in range(s.size - 2, -1, -1):
        if abs(h[last] - h[k]) <= limit * (s[last] - s[k]):
            keep[k] = True
            last = k
    return keep


def road_profile(
    distance: ArrayLike, altitude: ArrayLike, grade: GradeParams | None = None
) -> tuple[FloatArray, FloatArray]:
    """A profile (distance strictly increasing from 0) at the points that make a road: no step
    steeper than the steepest road (``grade``, default config/gnss.yaml: ``load_grade_params``,
    the bound the drive's own grade is clipped to). A measured altitude (a receiver's, while
    the vehicle creeps a few centimetres, or while it settles after a cold start) or a rounded
    one between close points steps by more than a road does. Of the two chains of points each
    within that grade of the one kept before it, from the first point on and from the last
    point back, the one that keeps more points is the road (the forward one on a tie); where
    the backward chain leaves the first points out (an altitude wrong at the start), the road
    starts level at the first altitude it keeps, from distance 0."""
    s = np.asarray(distance, dtype=np.float64)
    h = np.array(altitude, dtype=np.float64)
    limit = (grade or load_grade_params()).max_sine
    forward, backward = _forward_chain(s, h, limit), _backward_chain(s, h, limit)
    keep = forward if forward.sum() >= backward.sum() else backward
    if not keep[0]:
        h[0] = h[int(np.flatnonzero(keep)[0])]
        keep[0] = True
    return s[keep], h[keep]


def receiver_road(
    distance: ArrayLike, altitude: ArrayLike, grade: GradeParams | None = None
) -> FloatArray:
    """The altitude at ``distance`` (strictly increasing from 0, the points of a road:
    :func:`road_profile`) of a road whose ``altitude`` a receiver measured, as the history node
    reads a drive's road from its receiver's altitude (``grade.slope_from_altitude``: the
    least-squares line over the last config/gnss.yaml ``grade_window_m`` metres, clipped to the
    steepest road, held level until the window first fills): the points driven as a trace of
    1 s samples, each covering the distance from the point before, and the altitude rebuilt
    from the first point's along that slope (``cycle.altitude_from_slope``). A receiver's
    altitude errs by up to ``altitude_accuracy_m`` (15 m, 95 %) at every fix: between points
    tens of metres apart that reads as climbs of tens of percent; over the window it is at
    most 2 x 15 m / 762 m = 3.9 %, the error the drive's own grade has."""
    s = np.asarray(distance, dtype=np.float64)
    step = np.concatenate(([0.0], np.diff(s)))
    slope = slope_from_altitude(step, altitude, 1.0, 0.0, grade)
    return altitude_from_slope(step, slope, 1.0, float(np.asarray(altitude, dtype=np.float64)[0]))


def read_profile(path: str | Path) -> tuple[FloatArray, FloatArray]:
    """(distance, altitude) of a ``distance_m,altitude_m`` CSV; ValueError naming file and line.

    ``#`` lines and blank lines are skipped; the header names exactly the two columns in that
    order; the rules of the rows: :func:`profile_from_rows`.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"route file not found: {p}")
    rows: list[tuple[int, list[str]]] = []
    for number, raw in enumerate(p.read_text(encoding="utf-8-sig").splitlines(), start=1):
        text = raw.strip()
        if text and not text.startswith("#"):
            rows.append((number, [f.strip() for f in text.split(",")]))
    return profile_from_rows(p, rows)


def profile_from_rows(
    path: Path, rows: Sequence[tuple[int, Sequence[str]]], from_first_row: bool = False
) -> tuple[FloatArray, FloatArray]:
    """(distance, altitude) of a profile's lines, each (line number, its values), the header
    first: the header names exactly ``distance_m, altitude_m``; distance starts at 0 (with
    ``from_first_row``: anywhere, the distances returned taken from the first row's) and
    strictly increases, no farther from 0 than the Earth's circumference
    (``geodesy.EARTH_CIRCUMFERENCE_M``); altitudes within a road's (``geodesy.HEIGHT_BOUNDS``);
    at least 2 rows; no step steeper than a road (:func:`too_steep`).
    ValueError naming ``path`` and the line (and the file's own distances)."""
    grade = load_grade_params()
    if not rows:
        raise ValueError(f"{path}: no header line; expected {','.join(COLUMNS)}")
    number, names = rows[0]
    if tuple(names) != COLUMNS:
        raise ValueError(f"{path}: line {number}: header must be {','.join(COLUMNS)}")
    out: list[tuple[float, float]] = []
    lines: list[int] = []
    for number, fields in rows[1:]:
        if len(fields) != 2:
            raise ValueError(f"{path}: line {number}: expected 2 values, got {len(fields)}")
        s = parse_finite(fields[0], f"{path}: line {number}, column 1 (distance_m)")
        h = parse_finite(fields[1], f"{path}: line {number}, column 2 (altitude_m)")
        if not abs(s) <= EARTH_CIRCUMFERENCE_M:
            raise ValueError(
                f"{path}: line {number}, column 1 (distance_m): distance {s:g} m is longer than "
                f"any road (the Earth's equatorial circumference, {EARTH_CIRCUMFERENCE_M / 1e3:.0f}"
                " km, 2π × the WGS-84 semi-major axis)"
            )
        if not LOWEST_HEIGHT_M <= h <= HIGHEST_HEIGHT_M:
            raise ValueError(
                f"{path}: line {number}, column 2 (altitude_m): altitude {h:g} m is no road's "
                f"({HEIGHT_BOUNDS})"
            )
        if not out and s != 0.0 and not from_first_row:
            raise ValueError(f"{path}: line {number}: the first distance must be 0, got {s:g} m")
        if out:
            ds = s - out[-1][0]
            if not ds > 0:
                raise ValueError(
                    f"{path}: line {number}: distance {s:g} m does not increase "
                    f"(line {lines[-1]}: {out[-1][0]:g} m)"
                )
            if too_steep(h - out[-1][1], ds, grade):
                raise ValueError(
                    f"{path}: line {number}: grade {grade_pct(h - out[-1][1], ds):.1f} % from "
                    f"line {lines[-1]} is steeper than {steepest_text(grade)}: not a road"
                )
        out.append((s, h))
        lines.append(number)
    if len(out) < 2:
        raise ValueError(f"{path}: {len(out)} data row(s); a route needs at least 2")
    arr = np.asarray(out, dtype=np.float64)
    return arr[:, 0] - arr[0, 0], arr[:, 1].copy()


def load_route(name: str, path: str | Path | None = None) -> Route:
    """Route ``name`` of config/routes.yaml (or of ``path``), its profile read and checked."""
    data = load_yaml(path if path is not None else "routes")
    check_keys("routes", data, {"routes"})
    table = check_mapping("routes.routes", data["routes"])
    if name not in table:
        raise ValueError(f"unknown route {name!r}; configured: {', '.join(table)}")
    section = f"routes.routes.{name}"
    entry = check_mapping(section, table[name])
    check_keys(section, entry, {"file", "title", "source", "licence", "past_end"})
    for key in ("file", "title", "source", "licence"):
        if not isinstance(entry[key], str) or not entry[key].strip():
            raise ValueError(f"{section}.{key}: expected a non-empty string")
    past_end = check_choice(section, "past_end", entry["past_end"], PAST_END)
    base = Path(path).parent if path is not None else config_dir()
    distance, altitude = read_profile(base / entry["file"])
    if past_end == "repeat" and abs(altitude[-1] - altitude[0]) > CLOSED_TOLERANCE_M:
        raise ValueError(
            f"{section}.past_end: repeat needs a route that ends at its start's altitude; "
            f"{entry['file']} starts at {altitude[0]:g} m and ends at {altitude[-1]:g} m"
        )
    return Route(
        name, entry["title"], entry["source"], entry["licence"], past_end, distance, altitude
    )


def on_route(cycle: DriveCycle, route: Route, name: str | None = None) -> DriveCycle:
    """The cycle's speed trace on ``route`` (altitude = the route's at the travelled distance).

    Moving samples take asin(Δh / Δs) of their interval (the road's geometry, as
    ``roads.closed_road`` places a cycle on its road), standing samples the grade of the
    profile segment where they stand.
    """
    s = travelled_distance(cycle.speed, cycle.dt)
    h, slope = placed_on_profile(s, route.altitude_at(s), route.grade_at(s))
    return DriveCycle(name or f"{cycle.name}@{route.name}", cycle.time, cycle.speed, slope, h)


def placed_on_profile(
    distance: FloatArray, altitude: FloatArray, grade: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(altitude, slope) of samples at travelled ``distance`` on a profile whose altitude and
    grade dh/ds there are given: a moving sample takes asin(Δh / Δs) of its interval, a standing
    sample (Δs ≤ ``grade.MIN_STEP``) asin of the profile's grade where it stands."""
    slope = np.arcsin(np.clip(np.asarray(grade, dtype=np.float64), -1.0, 1.0))
    h = np.asarray(altitude, dtype=np.float64)
    step = np.diff(distance)
    moving = np.flatnonzero(step > MIN_STEP) + 1
    slope[moving] = np.arcsin(np.clip(np.diff(h)[moving - 1] / step[moving - 1], -1.0, 1.0))
    return h, slope


@dataclass(frozen=True)
class ProfileStats:
    """Figures of an altitude profile, computed point to point."""

    length_m: float
    start_m: float
    end_m: float
    min_m: float
    max_m: float
    ascent_m: float  # sum of the rises between consecutive points
    descent_m: float  # sum of the falls
    max_grade: float  # steepest rise between consecutive points (dh/ds)
    min_grade: float  # steepest fall (negative)


def profile_stats(distance: ArrayLike, altitude: ArrayLike) -> ProfileStats:
    s = np.asarray(distance, dtype=np.float64)
    h = np.asarray(altitude, dtype=np.float64)
    dh = np.diff(h)
    grade = dh / np.diff(s)
    return ProfileStats(
        length_m=float(s[-1] - s[0]),
        start_m=float(h[0]),
        end_m=float(h[-1]),
        min_m=float(np.min(h)),
        max_m=float(np.max(h)),
        ascent_m=float(np.sum(np.clip(dh, 0.0, None))),
        descent_m=float(np.sum(np.clip(-dh, 0.0, None))),
        max_grade=float(np.max(grade)),
        min_grade=float(np.min(grade)),
    )


__all__ = [
    "ALTITUDE_STEP_M",
    "PAST_END",
    "ROUTE_NAMES",
    "ProfileStats",
    "Route",
    "grade_pct",
    "load_route",
    "on_route",
    "placed_on_profile",
    "profile_from_rows",
    "profile_stats",
    "read_profile",
    "receiver_road",
    "road_profile",
    "steepest_text",
    "too_steep",
]
