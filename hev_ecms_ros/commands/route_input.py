"""Route files: the road ahead as a :class:`~hev_ecms_ros.core.cycles.RoutePreview`.

``read_route_file(path)`` reads

* a **GPX** file (gpxpy): the points of every ``<trk>`` (``<trkpt>``, in file order), else of
  every ``<rte>`` (``<rtept>``), each with an ``<ele>``; times are not needed (a planned route
  has none);
* a **CSV** with a header line (comma separated, or ``;`` or tab separated with decimal commas
  or points, as the GNSS CSV reader takes them; ``#`` lines and blank lines skipped), either
  ``distance_m,altitude_m`` (a profile, as ``config/routes/``: ``routes.read_profile``) or a
  latitude, a longitude and an altitude column (names as the GNSS CSV reader takes them,
  case-insensitive: ``readers.CSV_COLUMNS``; other columns ignored).

Distance from points: the geodesic distance on the WGS-84 ellipsoid between consecutive points
(``drive.geodesic``; points 0 m apart are one point, the first kept), along the road
sqrt(Δx² + Δh²) (the simulation's distance is along the road, sin θ = Δh / Δs). A step steeper
than ``routes.MAX_GRADE`` is refused (not a road), as in a profile. Errors name the file, the
line or point, and the rule.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from hev_ecms_ros.core.config import parse_finite
from hev_ecms_ros.core.cycles.preview import RoutePreview
from hev_ecms_ros.core.cycles.routes import COLUMNS, MAX_GRADE, profile_from_rows
from hev_ecms_ros.gnsslog.drive import geodesic
from hev_ecms_ros.gnsslog.readers import (
    CSV_COLUMNS,
    csv_fields,
    csv_separator,
    csv_text,
    xml_text,
)

# (where: "line 12" / "trackpoint 3", latitude, longitude, altitude)
Point = tuple[str, float, float, float]


def _gpx_points(path: Path) -> list[Point]:
    import gpxpy
    import gpxpy.gpx

    try:
        gpx = gpxpy.parse(xml_text(path))
    except gpxpy.gpx.GPXException as exc:
        raise ValueError(f"{path}: not a valid GPX file ({exc})") from None
    pts: list[Any] = [p for t in gpx.tracks for seg in t.segments for p in seg.points]
    kind = "trackpoint"
    if not pts:
        pts, kind = [p for r in gpx.routes for p in r.points], "routepoint"
    out: list[Point] = []
    for k, p in enumerate(pts, start=1):
        if p.elevation is None:
            raise ValueError(f"{path}: {kind} {k}: no <ele>; a route preview needs the altitude")
        out.append((f"{kind} {k}", float(p.latitude), float(p.longitude), float(p.elevation)))
    return out


def _csv_points(path: Path, lines: list[tuple[int, list[str]]]) -> list[Point]:
    number, names = lines[0]
    lowered = [n.strip().lower() for n in names]
    cols: dict[str, int] = {}
    for key in ("lat", "lon", "height"):
        found = [i for i, n in enumerate(lowered) if n in CSV_COLUMNS[key]]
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
        lat, lon, h = (
            parse_finite(fields[cols[key]], f"{path}: line {number}, column {cols[key] + 1}")
            for key in ("lat", "lon", "height")
        )
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValueError(
                f"{path}: line {number}: latitude {lat:g} / longitude {lon:g} outside "
                "[-90, 90] / [-180, 180] degrees"
            )
        out.append((f"line {number}", lat, lon, h))
    return out


def profile_of_points(path: Path, points: list[Point]) -> tuple[np.ndarray, np.ndarray]:
    """(distance along the road, altitude) of the points (see the module docstring)."""
    if len(points) < 2:
        raise ValueError(f"{path}: {len(points)} point(s); a route needs at least 2")
    lat = np.array([p[1] for p in points])
    lon = np.array([p[2] for p in points])
    h = np.array([p[3] for p in points])
    _, dx = geodesic(lat[:-1], lon[:-1], lat[1:], lon[1:])
    s, alt, last = [0.0], [float(h[0])], 0
    for i in range(1, len(points)):
        if dx[i - 1] <= 0.0 and i - 1 == last:
            continue  # the same place again: one point
        # horizontal distance from the last kept point (those in between were 0 m apart)
        step_x = float(np.sum(dx[last:i]))
        dh = float(h[i] - h[last])
        if step_x <= 0.0 or abs(dh) > MAX_GRADE * step_x:
            raise ValueError(
                f"{path}: {points[i][0]}: {dh:+.1f} m of altitude over {step_x:.1f} m from "
                f"{points[last][0]} is steeper than {100 * MAX_GRADE:.0f} %: not a road"
            )
        s.append(s[-1] + math.hypot(step_x, dh))
        alt.append(float(h[i]))
        last = i
    if len(s) < 2:
        raise ValueError(f"{path}: every point is at the same place; a route needs 2 or more")
    return np.asarray(s), np.asarray(alt)


def read_route_file(path: str | Path) -> RoutePreview:
    """The route preview of a GPX or CSV route file; ValueError naming file, line and rule."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"route file not found: {p}")
    suffix = p.suffix.lower()
    if suffix == ".gpx":
        s, h = profile_of_points(p, _gpx_points(p))
        return RoutePreview(str(p), s, h)
    if suffix != ".csv":
        raise ValueError(
            f"{p}: a route file is a .gpx track or a .csv ({','.join(COLUMNS)}, or latitude, "
            f"longitude and altitude columns); got {suffix or 'no suffix'}"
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
    header = [n.lower() for n in lines[0][1]]
    if header == list(COLUMNS):
        s, h = profile_from_rows(p, [(lines[0][0], header), *lines[1:]])
    else:
        s, h = profile_of_points(p, _csv_points(p, lines))
    return RoutePreview(str(p), s, h)


__all__ = ["profile_of_points", "read_route_file"]
