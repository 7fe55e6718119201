"""Route files: the road ahead as a :class:`~hev_ecms_ros.core.cycles.RoutePreview`.

``read_route_file(path)`` reads

* a **GPX** file (gpxpy): the points of every ``<trk>`` (``<trkpt>``, in file order), else of
  every ``<rte>`` (``<rtept>``), with their ``<ele>`` (metres, as the GPX schema defines it);
  times are not needed (a planned route has none). A planned route is one road to its
  destination: a file of several ``<rte>``, or of several ``<trk>`` without times, is refused,
  listing them. A recorded track's ``<trk>`` and segments are read as ``hev-ecms import``
  reads them, in the order of their first time; one whose times step back (an export holding
  a climb, then an earlier descent) is refused naming the point: its file order is not the
  order driven, and the import skips the fixes that step back;
* a **TCX** file (a Garmin course): its positioned ``<Trackpoint>``, with ``<AltitudeMeters>``
  (a file of several ``<Course>`` is refused as a GPX of several routes is; a recorded
  activity whose times step back is refused as a GPX track is);
* a **CSV** with a header line (comma separated, or ``;`` or tab separated with decimal commas
  or points, as the GNSS CSV reader takes them; ``#`` lines and blank lines skipped; a
  separator ending every line ignored), either a profile, a distance and an altitude column
  (``distance_m``, ``distance``, ``distance_km``; the altitude names of ``readers.CSV_COLUMNS``;
  in any order, other columns ignored, read by the rules of ``routes.profile_from_rows``: as
  ``config/routes/``, except that the first row may be at any distance: distances are places
  along a road, the drive starts at the first row and the distances are taken from it
  (``RoutePreview.origin_m``; simulate's ``route_start:`` line and the results files say so)),
  or a latitude, a longitude and an altitude column (names as the GNSS CSV
  reader takes them, case-insensitive, a unit in brackets or not: ``altitude (m)``; a file
  with both reads the positions; one with a time column is a logger's export, its rows read in
  the import's order: as they are, or from the last when all are newest first, and refused
  where a time steps back, as a recorded GPX track).

A point or row without an altitude (no ``<ele>``, an empty or ``nan`` cell) takes the altitude
interpolated along distance between the points around it, over a gap of up to
:data:`MAX_ALTITUDE_GAP_M`, and at the first or the last points the altitude of the nearest
point with one, held over up to as far from the first point (to the last); a longer gap,
inside or at an end, is an error (``cycles.gaps.fill_altitude``, the rule a cycle file's
missing altitudes follow too). An altitude outside a road's heights
(``geodesy.HEIGHT_BOUNDS``, the GNSS readers' bound) and a profile's distance farther from 0
than the Earth's circumference (``geodesy.EARTH_CIRCUMFERENCE_M``, longer than any road) are
errors naming the point or line.

Distance from points: the geodesic distance on the WGS-84 ellipsoid between consecutive points
(``core.geodesy.geodesic``; points 0 m apart are one point, the first kept), along the road
sqrt(Δx² + Δh²) (the simulation's distance is along the road, sin θ = Δh / Δs), the grade of
points closer than :data:`GRADE_BASE_M` taken over runs that long (:func:`along_the_road`). A
planned route's altitudes are a digital elevation model's, which beside a road deck or a
cutting step by more than a road: a point steeper than a road (``routes.too_steep``) from the
last one kept is left out as a missing altitude is, between points on the road over up to
:data:`MAX_ALTITUDE_GAP_M` (longer, or at the route's end, it is refused); a profile CSV's step
steeper than a road is refused (``routes.profile_from_rows``). A recorded
track (a GPX track whose every point has a ``<time>``, a TCX activity) holds a receiver's
measured altitude, which steps by more than a road between close points: its road is taken as
a drive's own road is (``routes.road_profile``), and it is refused only when fewer than half its
points are within a road's grade (a path, a flight); so is a CSV with a time column (a logger's
export). Its distance along the road is that of a road, not of its receiver's noise: a fix
within config/gnss.yaml ``horizontal_accuracy_m`` of the place kept before it is that place
(the import's standing rule: a standing car's jitter adds no road), and the stretch
sqrt(1 + g²) is that of the grade of its road (the steps steeper than a road left out) over
runs of config/gnss.yaml ``grade_window_m``, where the altitude accuracy's grade error is at
most 3.9 % (over 20 m a noisy altitude's grades lengthened a recorded road by up to 16 %).
The plan reads its road as the history node reads a drive's (``routes.receiver_road``: the
grade of the least-squares line over the last ``grade_window_m``, level until that much road
is behind), not each fix's altitude error as a climb (a receiver's altitude 15 m off at every
fix reads as grades of tens of percent between fixes tens of metres apart); the road check
compares the altitudes measured (``RoutePreview.measured``).
A GPX point with ``<fix>none</fix>`` (no fix) is left out; a point out of range, or at
latitude 0, longitude 0 (a logger's placeholder for no fix, which the import skips), is
refused naming it. Errors name the file, the line or
point, and the rule.

The preview is compared with the road driven, never refused: a command whose strategy plans
over it (simulate, evaluate, report, launch) prints a ``route_check:`` warning when the route's
altitude along distance parts from the cycle's own road (its altitude; level for a cycle
without one) by more than two altitudes of one road can differ, over the distance both cover,
aligned by their median difference (``cycles.road_check.compare_with_road``: 2 x config/gnss.yaml
``altitude_accuracy_m`` + 2 x ``horizontal_accuracy_m`` x the grade; one line naming the file,
the km where they part, by how much, and the rule), or, for a route with places (GPX, TCX,
lat/lon CSV: kept as ``RoutePreview.path``), when a GNSS bag's fixes run more than 2 x
``horizontal_accuracy_m`` off its line (a fix past its end is not judged) or go back along
it (the route runs the other way), or the drive starts on it away from its start; the run
goes on (another road, or the same road whose
distances run apart from the drive's odometer). Distance 0 of a route is where the drive
starts.
"""

from __future__ import annotations

import datetime as dt
import itertools
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hev_ecms_ros.core.config import parse_finite
from hev_ecms_ros.core.cycles.gaps import MAX_ALTITUDE_GAP_M, fill_altitude
from hev_ecms_ros.core.cycles.grade import load_grade_params
from hev_ecms_ros.core.cycles.preview import Positions, RoutePreview
from hev_ecms_ros.core.cycles.road_check import road_tolerance
from hev_ecms_ros.core.cycles.routes import (
    COLUMNS,
    profile_from_rows,
    receiver_road,
    road_profile,
    steepest_text,
    too_steep,
)
from hev_ecms_ros.core.geodesy import HEIGHT_BOUNDS, HIGHEST_HEIGHT_M, LOWEST_HEIGHT_M, geodesic
from hev_ecms_ros.gnsslog.readers import (
    CSV_COLUMNS,
    CSV_MISSING,
    csv_coordinate,
    csv_fields,
    csv_header,
    csv_roles,
    csv_separator,
    csv_text,
    csv_time,
    gpx_bad_number,
    gpx_misplaced,
    gpx_segment_start,
    utc_ns,
    xml_text,
)
from hev_ecms_ros.gnsslog.track import NULL_ISLAND, TrackBuilder, iso_time

# the distance column of a profile CSV: name -> factor to m (a unit in brackets as the GNSS CSV
# reader takes one: ``distance (km)`` reads as ``distance_km``)
# m: the shortest stretch whose grade lengthens the road (along_the_road): the point spacing of
# the configured profiles (config/routes/README.md: resampled every 10 m, written every 20 m)
GRADE_BASE_M = 20.0
DISTANCE_COLUMNS = {"distance_m": 1.0, "distance": 1.0, "distance_km": 1000.0}
# a distance column named with a unit not taken, as a suffix (``distance_ft``): refused by name
# rather than read as some other column (a profile in feet then lacked "a lat column")
IMPERIAL_DISTANCE = ("ft", "feet", "mi", "miles", "yd", "yards", "nmi")

# (where: "line 12" / "trackpoint 3", latitude, longitude, altitude)
Point = tuple[str, float, float, float]


def _gpx_points(path: Path) -> tuple[list[Point], bool]:
    """The points of a GPX file, and whether it is a recorded track (every point has a
    ``<time>``: its altitudes are a receiver's measurement)."""
    import gpxpy
    import gpxpy.gpx

    text = xml_text(path)
    try:
        gpx = gpxpy.parse(text)
    except gpxpy.gpx.GPXException as exc:
        bad = gpx_bad_number(text)  # gpxpy names the value, not the point
        raise ValueError(f"{path}: {bad or f'not a valid GPX file ({exc})'}") from None
    misplaced = gpx_misplaced(text)
    if misplaced:
        raise ValueError(f"{path}: {misplaced}")
    parts: list[Any] = [t for t in gpx.tracks if any(seg.points for seg in t.segments)]
    pts: list[Any] = [p for t in parts for seg in t.segments for p in seg.points]
    kind = "trackpoint"
    if not pts:
        parts = [r for r in gpx.routes if r.points]
        pts, kind = [p for r in parts for p in r.points], "routepoint"
    if not pts:
        raise ValueError(
            f"{path}: no <trkpt> or <rtept> in the file ({len(gpx.waypoints)} <wpt>: waypoints "
            "are places, not a road in order); a route is a <trk> or an <rte>"
        )
    # a recorded track: a receiver's, every point with a time (a <rte> is planned, GPX 1.1:
    # "turn points leading to a destination", whatever times a planner writes on its points)
    measured = kind == "trackpoint" and all(p.time is not None for p in pts)
    if len(parts) > 1 and not measured:
        _several_routes(
            path,
            "<rte>" if kind == "routepoint" else "<trk>",
            [
                (
                    part.name or "",
                    [
                        (p.latitude, p.longitude)
                        for p in (
                            part.points
                            if kind == "routepoint"
                            else [q for seg in part.segments for q in seg.points]
                        )
                    ],
                )
                for part in parts
            ],
        )
    numbered = list(enumerate(pts, start=1))
    if measured:
        k = 0
        segments: list[list[tuple[int, Any]]] = []
        for t in parts:
            for seg in t.segments:
                segments.append([(k + i, q) for i, q in enumerate(seg.points, start=1)])
                k += len(seg.points)
        numbered = _recorded_order(path, segments)
    out: list[Point] = []
    for k, p in numbered:
        if p.type_of_gpx_fix == "none":
            continue  # the receiver had no fix (GPX <fix>none</fix>): no place on the road
        h = math.nan if p.elevation is None else float(p.elevation)  # nan: none (filled later)
        if math.isinf(h):
            raise ValueError(f"{path}: {kind} {k}: <ele> {h} is not a finite altitude")
        out.append((f"{kind} {k}", float(p.latitude), float(p.longitude), h))
    return out, measured


def _recorded_order(path: Path, segments: list[list[tuple[int, Any]]]) -> list[tuple[int, Any]]:
    """The points of a recorded GPX track, each (its number in the file, the gpxpy point), in
    the order ``hev-ecms import`` reads them: its segments in the order of their first time (an
    export may list the newest first: ``readers.gpx_segment_start``), a segment's points in file
    order. ValueError naming the first point whose time is before the one before it: such a
    track steps back in time (an export that holds a climb, then an earlier descent; a
    receiver's clock reset), its file order is not the order driven, and the import skips the
    fixes that step back: read in file order as a road it would be another road than the
    drive's. Points of the same time (a logger's whole-second stamps) keep their order."""
    ordered = [x for seg in sorted(segments, key=gpx_segment_start) for x in seg]
    _no_step_back(path, "<time>", [(k, utc_ns(p.time)) for k, p in ordered])
    return ordered


def _no_step_back(
    path: Path, tag: str, times: list[tuple[int, int]], where: str = "trackpoint"
) -> None:
    """ValueError naming the first point (``where`` and its number) of a recorded track, each
    (its number, its time in ns) in the order read, whose time is before the one before it (see
    :func:`_recorded_order`)."""
    for (k0, t0), (k1, t1) in itertools.pairwise(times):
        if t1 < t0:
            raise ValueError(
                f"{path}: {where} {k1}: {tag} {iso_time(t1)} is {(t0 - t1) / 1e9:g} s before "
                f"{where} {k0}'s ({iso_time(t0)}): the recorded track steps back in time (two "
                "drives in one export, or a receiver's clock reset), so its points are not in "
                "the order driven, and hev-ecms import skips the fixes that step back; a route is "
                "one road in the order driven: keep one drive's points, in time order"
            )


def _several_routes(
    path: Path, tag: str, parts: list[tuple[str, list[tuple[float, float]]]]
) -> None:
    """ValueError listing the planned routes of a file that holds more than one (``tag``: GPX
    ``<rte>``, ``<trk>`` without times, TCX ``<Course>``), each (its name, its points' latitude
    and longitude): each leads to its own destination (a planner's alternatives, or sections),
    and the road ahead is one of them, not all joined end to start."""
    listed = []
    for k, (name, points) in enumerate(parts, start=1):
        lat, lon = (np.array(c, dtype=np.float64) for c in zip(*points, strict=True))
        length = float(np.sum(geodesic(lat[:-1], lon[:-1], lat[1:], lon[1:])[1]))
        label = f" {name!r}" if name else ""
        listed.append(f"{k}{label}: {len(points)} points, {length / 1e3:.2f} km")
    raise ValueError(
        f"{path}: {len(parts)} planned routes ({tag}): {'; '.join(listed)}; a route preview is "
        f"one road to its destination: keep the one to drive in the file"
    )


def _tcx_points(path: Path) -> tuple[list[Point], bool]:
    """The positioned ``<Trackpoint>`` of a TCX file (a Garmin course or activity), in file
    order, each with its ``<AltitudeMeters>``; a trackpoint without ``<Position>`` is no place on
    the road (a pause) and is left out. And whether it is a recorded activity (under
    ``<Activities>``: its altitudes are a receiver's or a barometer's measurement)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(xml_text(path))
    except ET.ParseError as exc:
        raise ValueError(f"{path}: line {exc.position[0]}: not well-formed XML ({exc})") from None

    def child(e: ET.Element, name: str) -> ET.Element | None:
        return next((c for c in e if str(c.tag).rsplit("}", 1)[-1] == name), None)

    out: list[Point] = []
    times: list[tuple[int, int]] = []  # (trackpoint, its <Time> in ns) where it has one
    k = 0
    for tp in root.iter():
        if str(tp.tag).rsplit("}", 1)[-1] != "Trackpoint":
            continue
        k += 1
        pos = child(tp, "Position")
        if pos is None:
            continue
        when = child(tp, "Time")
        try:
            text = (when.text or "") if when is not None else ""
            times.append((k, utc_ns(dt.datetime.fromisoformat(text.strip()))))
        except ValueError:
            pass  # no time, or none that reads: a route needs none
        values = []
        for e, name in (
            (child(pos, "LatitudeDegrees"), "LatitudeDegrees"),
            (child(pos, "LongitudeDegrees"), "LongitudeDegrees"),
            (child(tp, "AltitudeMeters"), "AltitudeMeters"),
        ):
            text = (e.text or "").strip() if e is not None else ""
            if not text and name == "AltitudeMeters":
                values.append(math.nan)  # none (filled later)
                continue
            values.append(parse_finite(text, f"{path}: trackpoint {k}: {name}"))
        out.append((f"trackpoint {k}", values[0], values[1], values[2]))
    if k == 0:
        raise ValueError(f"{path}: no <Trackpoint> in the file; a route is a course's track")
    measured = child(root, "Activities") is not None
    if measured:
        _no_step_back(path, "<Time>", times)  # hev-ecms import reads them in file order
    courses: list[tuple[str, list[tuple[float, float]]]] = []
    for course in root.iter():
        if str(course.tag).rsplit("}", 1)[-1] != "Course":
            continue
        where = []
        for tp in course.iter():
            pos = child(tp, "Position") if str(tp.tag).endswith("Trackpoint") else None
            lat, lon = (
                (None, None)
                if pos is None
                else (child(pos, "LatitudeDegrees"), child(pos, "LongitudeDegrees"))
            )
            if lat is not None and lon is not None:
                where.append((float(lat.text or "nan"), float(lon.text or "nan")))
        title = child(course, "Name")
        if where:
            courses.append(((title.text or "").strip() if title is not None else "", where))
    if len(courses) > 1 and not measured:
        _several_routes(path, "<Course>", courses)
    return out, measured


def _roles(path: Path, number: int, names: list[str]) -> dict[str, list[int]]:
    """role -> the columns that name it (``readers.csv_roles``: ``altitude (m)`` is
    ``altitude_m``, ``altitude (ft)`` a ValueError naming the unit)."""
    found: dict[str, list[int]] = {}
    for i, name in enumerate(names):
        for role, _, _ in csv_roles(path, number, i, name):
            found.setdefault(role, []).append(i)
    return found


def _coordinate(
    path: Path, number: int, fields: list[str], roles: dict[str, list[int]], i: int, role: str
) -> float:
    """A latitude or longitude cell, its hemisphere letter or column read as the GNSS CSV
    reader reads them (``readers.csv_coordinate``)."""
    side = roles.get(f"{role}_hemisphere")
    try:
        return csv_coordinate(fields[i], role, None if not side else fields[side[0]])
    except ValueError as exc:
        raise ValueError(f"{path}: line {number}, column {i + 1}: {exc}") from None


def _csv_points(path: Path, lines: list[tuple[int, list[str]]]) -> list[Point]:
    number, names = lines[0]
    roles = _roles(path, number, names)
    cols: dict[str, int] = {}
    for key in ("lat", "lon", "height"):
        # a plain ``height`` (reference unsaid) is as good as any for a profile's differences
        found = roles.get(key, []) or (roles.get("other_height", []) if key == "height" else [])
        if not found:
            names_ok = ", ".join(CSV_COLUMNS[key])
            raise ValueError(
                f"{path}: line {number}: the header has no {key} column ({names_ok}); a route "
                f"CSV is {','.join(COLUMNS)} or latitude,longitude,altitude_m"
            )
        cols[key] = found[0]
    out: list[Point] = []
    for number, fields in lines[1:]:
        if len(fields) != len(names):
            raise ValueError(
                f"{path}: line {number}: expected {len(names)} values (the header's), got "
                f"{len(fields)}"
            )
        h = (
            math.nan
            if fields[cols["height"]].lower() in CSV_MISSING
            else parse_finite(
                fields[cols["height"]], f"{path}: line {number}, column {cols['height'] + 1}"
            )
        )
        lat, lon = (
            _coordinate(path, number, fields, roles, cols[key], key) for key in ("lat", "lon")
        )
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValueError(
                f"{path}: line {number}: latitude {lat:g} / longitude {lon:g} outside "
                "[-90, 90] / [-180, 180] degrees"
            )
        out.append((f"line {number}", lat, lon, h))
    if "time" in roles:
        out = _csv_time_order(path, lines, out)
    return out


def _csv_time_order(
    path: Path, lines: list[tuple[int, list[str]]], points: list[Point]
) -> list[Point]:
    """The points of a recorded CSV (one with a time column: a logger's export) in the order
    ``hev-ecms import`` reads its rows: as they are, or all from the last when every time is
    newest first; ValueError naming the first row whose time is before the one before it, as
    a recorded GPX track's (:func:`_no_step_back`). A time the import would refuse is left
    out of the comparison: a route needs none."""
    number, names = lines[0]
    cols = csv_header(path, number, names)
    b = TrackBuilder(str(path), "csv")
    times: list[tuple[int, int]] = []
    for number, fields in lines[1:]:
        date = (cols["date"], fields[cols["date"][0]]) if "date" in cols else None
        try:
            times.append((number, csv_time(b, number, cols["time"], fields[cols["time"][0]], date)))
        except ValueError:
            pass
    steps = [t1 - t0 for (_, t0), (_, t1) in itertools.pairwise(times)]
    if steps and max(steps) <= 0 < -min(steps):
        return points[::-1]  # an export that lists the newest fix first
    _no_step_back(path, "time", times, "line")
    return points


def profile_of_points(
    path: Path, points: list[Point], measured: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(distance along the road, altitude) of the points (see the module docstring). A step
    steeper than a road is refused, unless the altitudes are ``measured`` (a recorded track):
    then it is kept here and the road is taken as a drive's own road is
    (``routes.road_profile``, in :func:`_preview`)."""
    p = _points_profile(path, points, measured)
    return p.distance_m, p.altitude_m


@dataclass(frozen=True)
class _PointsProfile:
    """The points kept of a route's (:func:`profile_of_points`): each one's horizontal distance
    from the first point (the geodesics between the points), its distance along the road and
    its altitude."""

    horizontal_m: np.ndarray
    distance_m: np.ndarray
    altitude_m: np.ndarray
    # each of the route's points (every one, kept or not) at its horizontal distance on the
    # line of the points kept: a point kept at its own, a recorded fix taken as the place kept
    # before it at that place's, a planned point left out at its own geodesics' sum
    place_m: np.ndarray


def _points_profile(path: Path, points: list[Point], measured: bool) -> _PointsProfile:
    """:func:`profile_of_points` with the horizontal distance of each point kept."""
    if len(points) < 2:
        raise ValueError(f"{path}: {len(points)} point(s); a route needs at least 2")
    for where, la, lo, height in points:
        if not (-90.0 <= la <= 90.0 and -180.0 <= lo <= 180.0):  # NaN too
            raise ValueError(
                f"{path}: {where}: latitude {la:g} / longitude {lo:g} outside [-90, 90] / "
                "[-180, 180] degrees"
            )
        if la == 0.0 and lo == 0.0:
            raise ValueError(
                f"{path}: {where}: {NULL_ISLAND}; hev-ecms import skips such fixes, a route "
                "has no place there: remove the point"
            )
        if not (math.isnan(height) or LOWEST_HEIGHT_M <= height <= HIGHEST_HEIGHT_M):
            raise ValueError(
                f"{path}: {where}: altitude {height:g} m is no road's ({HEIGHT_BOUNDS})"
            )
    lat = np.array([p[1] for p in points])
    lon = np.array([p[2] for p in points])
    _, dx = geodesic(lat[:-1], lon[:-1], lat[1:], lon[1:])
    x_all = np.concatenate(([0.0], np.cumsum(dx)))
    h = fill_altitude(path, [p[0] for p in points], np.array([p[3] for p in points]), x_all)
    grade = load_grade_params()
    # m: a recorded fix no farther than this from the place kept before it is that place (the
    # import's standing rule, config/gnss_import.yaml: two fixes within one fix's horizontal
    # accuracy, config/gnss.yaml horizontal_accuracy_m, are a car that could have stood): a
    # standing car's jitter is no road, and over a crawl (or between the close fixes of a 10 Hz
    # log) the road runs straight from the place kept to the first fix beyond that accuracy
    same_place_m = road_tolerance().horizontal_m if measured else 0.0
    x, alt, last = [0.0], [float(h[0])], 0
    place = x_all.copy()
    off = 0  # the first point of a run steeper than a road from the last kept one (0: none)
    for i in range(1, len(points)):
        if measured:
            place[i] = x[-1]
        if dx[i - 1] <= 0.0:
            continue  # the same place as the point before (hence as the last kept one): one point
        if measured:
            # straight from the place kept: the fixes in between are that place
            step_x = float(geodesic(lat[last], lon[last], lat[i], lon[i])[1])
            if step_x <= same_place_m:
                continue
        else:
            # horizontal distance from the last kept point (those in between were 0 m apart,
            # or altitudes off the road: the road runs through their places)
            step_x = float(np.sum(dx[last:i]))
        dh = float(h[i] - h[last])
        # the bound is along the road: sqrt(Δx² + Δh²) of the horizontal step
        if too_steep(dh, math.hypot(step_x, dh), grade) and not measured:
            off = off or i  # an altitude off the road: left out, the road straight across it
            continue
        if off:
            _off_the_road(path, points, h, dx, last, off, i)
            off = 0
        x.append(x[-1] + step_x)
        alt.append(float(h[i]))
        last = i
        if measured:
            place[i] = x[-1]
    if off:
        _off_the_road(path, points, h, dx, last, off, len(points))
    if len(x) < 2 and measured and np.any(dx > 0.0):
        raise ValueError(
            f"{path}: every fix is within horizontal_accuracy_m {same_place_m:g} m "
            f"(config/gnss.yaml) of {points[0][0]}: one place (a car standing), no road; a "
            "route needs 2 or more places"
        )
    if len(x) < 2:
        raise ValueError(f"{path}: every point is at the same place; a route needs 2 or more")
    x_m, alt_m = np.asarray(x), np.asarray(alt)
    if not measured:
        return _PointsProfile(x_m, along_the_road(x_m, alt_m), alt_m, place)
    # a receiver's altitude: the road's stretch sqrt(1 + g^2) is that of the road it makes
    # (routes.road_profile on the horizontal distance: its steps steeper than a road, a
    # settling receiver's or a jump's, left out), its grade taken over runs of the window the
    # grade from a GNSS altitude is taken over (config/gnss.yaml grade_window_m, 762 m): there
    # two altitudes each off by altitude_accuracy_m (15 m, 95 %) the opposite ways read a grade
    # of at most 30 m / 762 m = 3.9 %, a stretch of 0.08 %; over the 20 m of GRADE_BASE_M they
    # read 150 % (a stretch of 80 %), and a receiver's noise lengthened the road by that much
    road_x, road_h = road_profile(x_m, alt_m, grade)
    road_s = along_the_road(road_x, road_h, grade.window_m)
    return _PointsProfile(x_m, np.interp(x_m, road_x, road_s), alt_m, place)


def _off_the_road(
    path: Path, points: list[Point], h: np.ndarray, dx: np.ndarray, last: int, off: int, back: int
) -> None:
    """Points ``off`` .. ``back`` - 1 of a planned route each steeper than a road from point
    ``last``, the last one kept (``back``: the next point within a road's grade of it, or the
    number of points when none is): a digital elevation model's altitude beside the road (a
    bridge, a cutting, a road deck above a valley), left out as a missing altitude is, between
    points on the road over up to :data:`MAX_ALTITUDE_GAP_M`; ValueError naming the first of
    them over a longer stretch or at the route's end (no point after them to go on from)."""
    span = float(np.sum(dx[last:back]))
    if back < len(points) and span <= MAX_ALTITUDE_GAP_M:
        return
    back_at = (
        f"only {span:.0f} m on (at {points[back][0]})" if back < len(points) else "nowhere after it"
    )
    raise ValueError(
        f"{path}: {points[off][0]}: {h[off] - h[last]:+.1f} m of altitude over "
        f"{float(np.sum(dx[last:off])):.1f} m from {points[last][0]} is steeper than "
        f"{steepest_text(load_grade_params())}, and the road is back within that grade of it "
        f"{back_at}: "
        f"not a road (an altitude off the road is left out between points on it over up to "
        f"{MAX_ALTITUDE_GAP_M:.0f} m)"
    )


def along_the_road(x: np.ndarray, h: np.ndarray, base_m: float = GRADE_BASE_M) -> np.ndarray:
    """Distance along the road at points of horizontal distance ``x`` (strictly increasing) and
    altitude ``h``: sqrt(Δx² + Δh²) between points ``base_m`` (:data:`GRADE_BASE_M`) or more
    apart; points closer than that are taken in runs of at least that length, each at the run's
    mean grade (the grade between two close points of a rounded altitude, a step of one unit
    over a few metres, is the rounding's, and sqrt(1 + g²) of it lengthens the road: 2 % on a
    5 % road written to 0.1 m every 0.1 m)."""
    s = np.zeros_like(x)
    a = 0
    while a < x.size - 1:
        b = int(np.searchsorted(x, x[a] + base_m, side="left"))
        b = min(max(b, a + 1), x.size - 1)
        if x.size - 1 - b > 0 and x[-1] - x[b] < base_m:
            b = x.size - 1  # the last run takes the remainder rather than leave one too short
        stretch = math.hypot(x[b] - x[a], h[b] - h[a]) / (x[b] - x[a])
        s[a + 1 : b + 1] = s[a] + (x[a + 1 : b + 1] - x[a]) * stretch
        a = b
    return s


def read_route_file(path: str | Path) -> RoutePreview:
    """The route preview of a GPX or CSV route file; ValueError naming file, line and rule."""
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{p}: a directory, not a route file")
    if not p.is_file():
        raise FileNotFoundError(f"route file not found: {p}")
    suffix = p.suffix.lower()
    if suffix in (".gpx", ".tcx"):
        points, measured = _gpx_points(p) if suffix == ".gpx" else _tcx_points(p)
        return _track_preview(p, points, measured)
    if suffix != ".csv":
        raise ValueError(
            f"{p}: a route file is a .gpx track or route, a .tcx course or a .csv "
            f"({','.join(COLUMNS)}, or latitude, longitude and altitude columns); got "
            f"{suffix or 'no suffix'}"
        )
    lines: list[tuple[int, list[str]]] = []
    sep = ","
    for number, raw in enumerate(csv_text(p).splitlines(), start=1):
        text = raw.strip()
        if text and not text.startswith("#"):
            if not lines:
                sep = csv_separator(text)  # as the GNSS CSV reader: ',', ';' or tab
            lines.append((number, csv_fields(text, sep)))
    if not lines:
        raise ValueError(f"{p}: no header line; expected {','.join(COLUMNS)} or lat/lon/altitude")
    if lines[0][1] and not lines[0][1][-1]:
        # a separator at the end of every line (a spreadsheet's empty last column)
        lines = [(n, f[:-1] if f and not f[-1] else f) for n, f in lines]
    names = [n.lower() for n in lines[0][1]]
    distance = [i for i, n in enumerate(names) if _distance_factor(p, lines[0][0], i, n)]
    roles = _roles(p, lines[0][0], names)
    if distance and not ("lat" in roles and "lon" in roles):
        s, h, origin = _profile(p, lines, distance)
        return _preview(p, s, h, origin)
    else:
        # a CSV with a time column is a recorded track (a logger's export)
        points = _csv_points(p, [(lines[0][0], names), *lines[1:]])
        return _track_preview(p, points, "time" in roles)


def _track_preview(path: Path, points: list[Point], measured: bool) -> RoutePreview:
    """The preview of a track's points; a recorded one (``measured``) is refused when fewer
    than half its points are within a road's grade of the one kept before."""
    profile = _points_profile(path, points, measured)
    s, h = profile.distance_m, profile.altitude_m
    lat = np.array([p[1] for p in points])
    lon = np.array([p[2] for p in points])
    # where the road runs, for the check that it is the road driven (cycles.road_check): each
    # point at the preview's distance, along the road (a point left out, straight across; a
    # recorded fix taken as the place before it, at that place's)
    along = np.interp(profile.place_m, profile.horizontal_m, s)
    preview = replace(_preview(path, s, h), path=Positions(along, lat, lon))
    if measured and 2 * preview.distance.size < s.size:
        # the road keeps the points within a road's grade of the one before: a receiver's
        # altitude errors give up a few, a path or a flight most
        raise ValueError(
            f"{path}: {preview.distance.size} of {s.size} points within the grade of "
            f"{steepest_text(load_grade_params())} of the one before: not a road (a "
            "path, a flight, or altitudes not in metres)"
        )
    if measured:
        # the plan reads a receiver's road as the history node reads the drive's: its grade
        # over grade_window_m (routes.receiver_road), not the steps of each fix's altitude
        # error; the road check compares the altitudes measured (RoutePreview.as_measured)
        road = receiver_road(preview.distance, preview.altitude)
        preview = replace(preview, altitude=road, measured=preview.altitude)
    return preview


def _preview(path: Path, s: np.ndarray, h: np.ndarray, origin_m: float = 0.0) -> RoutePreview:
    """The preview of a profile read, at the points that make a road (``routes.road_profile``:
    the close points of a rounded altitude, taken above, step steeper than the road);
    ``origin_m``: the file's distance at its 0 (``RoutePreview.origin_m``)."""
    return RoutePreview(str(path), *road_profile(s, h), origin_m=origin_m)


def _distance_factor(path: Path, number: int, column: int, name: str) -> float:
    """The factor to m of a distance column's name (``distance (km)``: 1000), 0 for another
    column; ValueError for a distance in a unit not taken."""
    m = re.match(r"^(distance)\s*[\(\[]\s*([^\)\]]*?)\s*[\)\]]$", name) or re.match(
        r"^(distance)[_ ]?(" + "|".join(IMPERIAL_DISTANCE) + r")$", name
    )
    key = f"distance_{m.group(2)}" if m else name
    if m and key not in DISTANCE_COLUMNS:
        raise ValueError(
            f"{path}: line {number}, column {column + 1}: {name!r}: a distance in m or km "
            f"(names: {', '.join(DISTANCE_COLUMNS)})"
        )
    return DISTANCE_COLUMNS.get(key, 0.0)


def _profile(
    path: Path, lines: list[tuple[int, list[str]]], distance: list[int]
) -> tuple[np.ndarray, np.ndarray, float]:
    """A profile CSV whose columns are found by name (any order, other columns ignored, units
    in brackets), read by the profile's rules (``routes.profile_from_rows``) with its distances
    taken from its first row (the drive starts there): (distance, altitude, the first row's
    distance in m)."""
    number, names = lines[0]
    heights = _roles(path, number, [n.lower() for n in names]).get("height", [])
    if len(distance) > 1 or len(heights) != 1:
        raise ValueError(
            f"{path}: line {number}: a profile has one distance and one altitude column "
            f"({', '.join(DISTANCE_COLUMNS)}; {', '.join(CSV_COLUMNS['height'])}); the header "
            f"has {', '.join(names)}"
        )
    d, a = distance[0], heights[0]
    factor = _distance_factor(path, number, d, names[d].lower())
    values: list[tuple[int, float, float]] = []
    for k, fields in lines[1:]:
        if len(fields) != len(names):
            raise ValueError(
                f"{path}: line {k}: expected {len(names)} values (the header's), got {len(fields)}"
            )
        s = factor * parse_finite(fields[d], f"{path}: line {k}, column {d + 1} ({names[d]})")
        h = (
            math.nan
            if fields[a].lower() in CSV_MISSING
            else parse_finite(fields[a], f"{path}: line {k}, column {a + 1} ({names[a]})")
        )
        values.append((k, s, h))
    filled = fill_altitude(
        path,
        [f"line {k}" for k, _, _ in values],
        np.array([h for _, _, h in values]),
        np.array([s for _, s, _ in values]),
    )
    rows: list[tuple[int, list[str]]] = [(number, list(COLUMNS))]
    rows += [(k, [repr(s), repr(float(h))]) for (k, s, _), h in zip(values, filled, strict=True)]
    distance_m, altitude = profile_from_rows(path, rows, from_first_row=True)
    return distance_m, altitude, values[0][1]


__all__ = ["profile_of_points", "read_route_file"]
