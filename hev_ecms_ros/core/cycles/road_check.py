"""A route preview against the road driven: whether a ``--route`` follows the drive's own road.

A preview says what the vehicle expects ahead; the road it drives is the cycle's own altitude.
:func:`compare_with_road` says whether a preview follows the road driven (a warning, never a
refusal): over the distance both cover, the two altitudes, aligned by their median difference (a
receiver's and a digital elevation model's datums differ by tens of metres), differ at no distance
by more than two altitudes of one road can (:func:`road_tolerance`: the vertical accuracy of each,
and the horizontal accuracy of the place of each along the road times the grade there;
config/gnss.yaml). It judges the climb and descent along distance: a flat road against a hilly
preview, a preview of another road or one that starts elsewhere on the road part from the driven
road where their altitudes do, and so can two profiles of one road whose distances run apart (a
route's length along its points against a drive's integrated speeds). When both have places (a GNSS
bag's fixes, a GPX or TCX route or a lat/lon CSV: ``RoutePreview.path``), the drive is placed on the
route's line by its fixes instead (:func:`match_to_route`: map matching, each fix's nearest point
along the line, never back along it) and the altitudes its fixes measured are compared with the
route's where the drive is on the line (:func:`compare_matched`), so neither the odometer's drift
nor the rule that leaves a receiver's altitude steps out of a road on another distance enters;
without altitudes at the fixes, or with too few on the line, the odometer comparison stays. Each
place the drive reaches within the preview's length is also compared with the route's line
(:func:`off_the_route`): a road beside the driven one at the same altitude parts there. A place past
the route's last point, on along its last segment, is past its end, not off it (a drive's odometer
runs short of a route's length along its points); places on the line that go back along the route as
the drive goes on say that the route is of the road driven the other way (a level road's altitudes
cannot tell), and a drive whose first place is on the line away from the route's start that the
route starts elsewhere (its 0 is where the drive starts); a drive whose first places are off the
line is told where it is first on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike

from hev_ecms_ros.core.config import check_range, load_yaml
from hev_ecms_ros.core.cycles.preview import Positions, RoutePreview
from hev_ecms_ros.core.cycles.routes import road_profile
from hev_ecms_ros.core.geodesy import WGS84_A, WGS84_F, geodesic
from hev_ecms_ros.core.types import FloatArray


@dataclass(frozen=True)
class RoadTolerance:
    """How far apart two altitude profiles of one road can be (config/gnss.yaml, sources
    there): each altitude within ``vertical_m`` of the road's, each place along the road within
    ``horizontal_m`` of where it is said to be (95 % bounds of a GNSS fix)."""

    vertical_m: float  # config/gnss.yaml altitude_accuracy_m
    horizontal_m: float  # config/gnss.yaml horizontal_accuracy_m

    def at(self, grade: ArrayLike) -> FloatArray:
        """m, the largest difference of the two altitudes where the road's grade (dh/ds) is
        ``grade``: 2 x vertical (one error each) + 2 x horizontal x |grade| (the altitude a
        place error of each moves along the road)."""
        g = np.abs(np.asarray(grade, dtype=np.float64))
        return np.asarray(2.0 * self.vertical_m + 2.0 * self.horizontal_m * g, dtype=np.float64)

    def text(self) -> str:
        return (
            f"2 x altitude_accuracy_m {self.vertical_m:g} m + 2 x horizontal_accuracy_m "
            f"{self.horizontal_m:g} m x the grade, config/gnss.yaml"
        )


def road_tolerance(path: str | Path | None = None) -> RoadTolerance:
    """The accuracies of config/gnss.yaml (or of ``path``) that bound :func:`compare_with_road`.

    A preview's altitudes are a receiver's (a recorded track: ``altitude_accuracy_m``, the GPS
    SPS bound cited there) or a digital elevation model's (a planned route, the files of
    config/routes/); no DEM accuracy is configured, so a DEM is held to the same bound
    (assumed: SRTM's own stated absolute height accuracy, 16 m at 90 % (Rodriguez et al., An
    assessment of the SRTM topographic products, JPL D-31639, 2005), is of that size).
    """
    data = load_yaml("gnss" if path is None else path)
    where = "gnss.yaml" if path is None else str(path)
    for key in ("altitude_accuracy_m", "horizontal_accuracy_m"):
        if key not in data:
            raise ValueError(f"{where}: missing key {key!r}")
    return RoadTolerance(
        check_range(where, "altitude_accuracy_m", data["altitude_accuracy_m"], 0.0, 1e3),
        check_range(where, "horizontal_accuracy_m", data["horizontal_accuracy_m"], 0.0, 1e3),
    )


@dataclass(frozen=True)
class RoadComparison:
    """The driven road against a preview over the distance both cover (``compare_with_road``)."""

    common_m: float  # m, the distance both cover (the shorter one's length)
    offset_m: float  # m, the median of preview - driven altitude (the datums' difference)
    worst_m: float  # m, the largest |preview - driven - offset|
    worst_at_m: float  # m along the road where it is
    parted_at_m: float | None  # m, the first distance beyond the tolerance (None: nowhere)
    parted_by_m: float  # m, the difference (preview - driven - offset) there
    tolerance_m: float  # m, the tolerance there
    # m along the route where it parts (else where the worst is) and where the worst is, when
    # the drive's altitudes were compared at its places on the route's line
    # (:func:`compare_matched`; the distances above are then the drive's travelled ones, and
    # ``common_m`` the route's length compared); None when compared along the odometer
    parted_route_m: float | None = None
    worst_route_m: float | None = None

    @property
    def matched(self) -> bool:
        return self.parted_route_m is not None


def compare_roads(
    preview: RoutePreview, driven: RoutePreview, tolerance: RoadTolerance | None = None
) -> RoadComparison:
    """``preview`` against the ``driven`` road (both along distance from the drive's start)
    over the distance both cover, on a grid of one horizontal accuracy (no place along the
    road is known closer than that): the altitudes aligned by the median of their difference,
    the first distance where they differ by more than ``tolerance.at`` the preview's grade."""
    tol = tolerance or road_tolerance()
    preview, driven = preview.as_measured, driven.as_measured
    common = min(preview.length, driven.length)
    step = tol.horizontal_m if tol.horizontal_m > 0 else 1.0
    s = np.linspace(0.0, common, max(int(np.ceil(common / step)), 1) + 1)
    diff = preview.altitude_at(s) - driven.altitude_at(s)
    return _judge(s, diff, preview.grade_at(s), tol, float(common))


def _judge(
    s: FloatArray,
    diff: FloatArray,
    grade: FloatArray,
    tol: RoadTolerance,
    common_m: float,
    route_m: FloatArray | None = None,
) -> RoadComparison:
    """The :class:`RoadComparison` of altitude differences ``diff`` (preview - driven) at
    distances ``s`` where the preview's grade is ``grade``: aligned by their median, the first
    beyond ``tol.at`` the grade; ``route_m``: the route's distance at each ``s`` when the two
    differ (a drive matched to the route's line: ``s`` is its travelled distance)."""
    offset = float(np.median(diff))
    dev = diff - offset
    allowed = tol.at(grade)
    worst = int(np.argmax(np.abs(dev)))
    beyond = np.flatnonzero(np.abs(dev) > allowed)
    k = int(beyond[0]) if beyond.size else worst
    return RoadComparison(
        common_m,
        offset,
        float(abs(dev[worst])),
        float(s[worst]),
        float(s[k]) if beyond.size else None,
        float(dev[k]),
        float(allowed[k]),
        None if route_m is None else float(route_m[k]),
        None if route_m is None else float(route_m[worst]),
    )


@dataclass(frozen=True)
class Nearest:
    """Each drive position's nearest point on a route's line (:func:`nearest_on_route`)."""

    off_m: FloatArray  # m, the position's distance from the line
    along_m: FloatArray  # m along the route (its points' distance_m) where that point is
    past_end: npt.NDArray[np.bool_]  # the position lies on past the route's last point: its
    # nearest point is the end, and it is within ``beside_m`` of the last segment carried on


def nearest_on_route(route: Positions, drive: Positions, beside_m: float = 0.0) -> Nearest:
    """Each ``drive`` position's nearest point on the ``route``'s line (its points joined by
    straight segments), in the tangent plane at that position (east = N cos φ Δλ, north =
    M Δφ, N and M the WGS-84 radii of curvature at φ: within a fraction of a per cent of the
    geodesic over the few kilometres a nearest segment is away, and exact at 0): its distance,
    where it is along the route, and whether the position lies on beyond the route's end (the
    last segment carried on, within ``beside_m`` of it)."""
    rlat, rlon = np.radians(route.latitude_deg), np.radians(route.longitude_deg)
    off, along = np.empty(drive.distance_m.size), np.empty(drive.distance_m.size)
    past = np.zeros(drive.distance_m.size, dtype=bool)
    for a in range(0, off.size, 256):  # 256 positions x every segment at a time
        lat = np.radians(drive.latitude_deg[a : a + 256])[:, None]
        lon = np.radians(drive.longitude_deg[a : a + 256])[:, None]
        x, y = _around(rlat, rlon, lat, lon)
        if x.shape[1] == 1:
            off[a : a + 256] = np.hypot(x[:, 0], y[:, 0])
            along[a : a + 256] = route.distance_m[0]
            continue
        x0, y0, dx, dy = x[:, :-1], y[:, :-1], np.diff(x, axis=1), np.diff(y, axis=1)
        length2 = dx * dx + dy * dy
        free = np.where(
            length2 > 0, -(x0 * dx + y0 * dy) / np.where(length2 > 0, length2, 1.0), 0.0
        )
        t = np.clip(free, 0.0, 1.0)
        d = np.hypot(x0 + t * dx, y0 + t * dy)
        j = np.argmin(d, axis=1)
        rows = np.arange(j.size)
        off[a : a + 256] = d[rows, j]
        s0, s1 = route.distance_m[j], route.distance_m[j + 1]
        along[a : a + 256] = s0 + t[rows, j] * (s1 - s0)
        last = length2.shape[1] - 1
        # beyond the last point along its segment, and within beside_m of that segment's line
        lx, ly, l2 = x0[:, last], y0[:, last], length2[:, last]
        across = np.abs(lx * dy[:, last] - ly * dx[:, last]) / np.sqrt(np.where(l2 > 0, l2, 1.0))
        past[a : a + 256] = (j == last) & (free[:, last] > 1.0) & (l2 > 0) & (across <= beside_m)
    return Nearest(off, along, past)


def _around(
    route_lat: FloatArray, route_lon: FloatArray, lat: FloatArray, lon: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(east, north) in m of the route's points (``route_lat``, ``route_lon``, radians, a row)
    in the tangent plane at each position (``lat``, ``lon``, radians, a column): east =
    N cos φ Δλ, north = M Δφ (:func:`nearest_on_route`)."""
    e2 = WGS84_F * (2.0 - WGS84_F)
    w = 1.0 - e2 * np.sin(lat) ** 2
    n_radius = WGS84_A / np.sqrt(w)
    m_radius = WGS84_A * (1.0 - e2) / w**1.5
    dlon = (route_lon[None, :] - lon + np.pi) % (2.0 * np.pi) - np.pi
    x = n_radius * np.cos(lat) * dlon
    y = m_radius * (route_lat[None, :] - lat)
    return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)


@dataclass(frozen=True)
class Matched:
    """A drive placed on a route's line (:func:`match_to_route`)."""

    along_m: FloatArray  # m along the route (its points' distance_m) of each drive position
    on: npt.NDArray[np.bool_]  # the position is within the bound of the line at along_m


def match_to_route(route: Positions, drive: Positions, bound_m: float) -> Matched:
    """Each ``drive`` position's place along the ``route`` as the drive goes on (map matching):
    its nearest point on the route's line (:func:`nearest_on_route`'s plane) among the
    stretch from the place before on to as far as the drive's fixes have moved since
    (the length of the path between them) plus 2 x ``bound_m`` (each place is within
    ``bound_m`` of the line), so the place along the route never goes back (a standing car's
    jittering fixes stay where they are) and a route that passes one place twice (a loop, a
    road driven out and back) is matched where the drive is on it. A position within
    ``bound_m`` of that point is ``on``. One that is not (a dropout's straight chord across a
    bend, a detour, a drive off the route) is searched for along the whole route ahead of
    the last place: the earliest point within ``bound_m`` of it, then the nearest within
    2 x ``bound_m`` on from there; with none it is not ``on`` and the place holds (before the
    first position on the line: the route's start, 0). The first position is placed the same
    way from the route's start, so a closed loop's drive from its start is at 0, not its end.
    A drive that leaves the route and crosses it farther on is placed there (the search is
    greedy, one position at a time) and is not placed back on an earlier stretch."""
    rlat, rlon = np.radians(route.latitude_deg), np.radians(route.longitude_deg)
    r_m = np.maximum.accumulate(route.distance_m)
    lat, lon = np.radians(drive.latitude_deg), np.radians(drive.longitude_deg)
    n = drive.distance_m.size
    along, on = np.zeros(n), np.zeros(n, dtype=bool)
    if r_m.size < 2:
        x, y = _around(rlat, rlon, lat[:, None], lon[:, None])
        return Matched(np.full(n, r_m[0]), np.hypot(x[:, 0], y[:, 0]) <= bound_m)
    path = np.zeros(n)
    if n > 1:  # m, the fixes' path from each position to the next
        path[1:] = geodesic(
            drive.latitude_deg[:-1],
            drive.longitude_deg[:-1],
            drive.latitude_deg[1:],
            drive.longitude_deg[1:],
        )[1]

    def nearest(i: int, lo: float, hi: float) -> tuple[FloatArray, FloatArray]:
        """(m from position i, m along the route) of the nearest point of each segment's
        part between ``lo`` and ``hi`` along the route."""
        # the segments j0 .. j1 - 1 (at least one: at the route's end, its last)
        j0 = min(max(int(np.searchsorted(r_m, lo, side="right")) - 1, 0), r_m.size - 2)
        j1 = max(min(int(np.searchsorted(r_m, hi, side="left")), r_m.size - 1), j0 + 1)
        x, y = _around(
            rlat[j0 : j1 + 1], rlon[j0 : j1 + 1], lat[i : i + 1, None], lon[i : i + 1, None]
        )
        x0, y0, dx, dy = x[0, :-1], y[0, :-1], np.diff(x[0]), np.diff(y[0])
        s0, ds = r_m[j0:j1], np.diff(r_m[j0 : j1 + 1])
        length2 = dx * dx + dy * dy
        safe = np.where(ds > 0, ds, 1.0)
        t_lo = np.where(ds > 0, np.clip((lo - s0) / safe, 0.0, 1.0), 0.0)
        t_hi = np.where(ds > 0, np.clip((hi - s0) / safe, 0.0, 1.0), 0.0)
        free = np.where(
            length2 > 0, -(x0 * dx + y0 * dy) / np.where(length2 > 0, length2, 1.0), 0.0
        )
        t = np.clip(free, t_lo, t_hi)
        return np.hypot(x0 + t * dx, y0 + t * dy), s0 + t * ds

    def ahead(i: int, lo: float) -> float | None:
        """m along the route of position i searched for from ``lo`` on (None: off the line)."""
        d, a = nearest(i, lo, float(r_m[-1]))
        within = np.flatnonzero(d <= bound_m)
        if within.size == 0:
            return None
        first = float(a[within[0]])
        d, a = nearest(i, first, first + 2.0 * bound_m)
        return float(a[int(np.argmin(d))])

    place, moved, placed = 0.0, 0.0, False
    for i in range(n):
        moved += path[i]
        found: float | None = None
        if placed:
            d, a = nearest(i, place, place + moved + 2.0 * bound_m)
            k = int(np.argmin(d))
            found = float(a[k]) if d[k] <= bound_m else None
        if found is None:
            found = ahead(i, place)
        if found is not None:
            place, moved, placed, on[i] = max(found, place), 0.0, True, True
        along[i] = place
    return Matched(along, on)


def compare_matched(
    preview: RoutePreview,
    drive: Positions,
    matched: Matched,
    tolerance: RoadTolerance | None = None,
) -> RoadComparison | None:
    """``preview`` against the altitudes the ``drive`` measured (``Positions.altitude_m``)
    where it is on the preview's line (``matched``: :func:`match_to_route` of its places),
    both along the route: the drive's first measured altitude at each place along it, taken
    as a road by the rule the preview's recorded points follow on that distance
    (``routes.road_profile``), against the preview's, on a grid of one horizontal accuracy over
    each stretch between consecutive measured places both on the line (a sample bridged
    across a dropout is not one: the stretch spans it) up to the preview's end; judged as
    :func:`compare_roads` judges, each distance reported as the drive's travelled distance
    there (and the route's). Neither the odometer's drift from the route's length along its
    points nor a stretch off the line enters (the places check says where the drive is off
    it); the same altitudes along the same distance make the same road, so a drive's own
    recorded track as its route follows it. None when fewer than two measured places on the
    line are compared (or the drive has no altitudes)."""
    if drive.altitude_m is None:
        return None
    tol = tolerance or road_tolerance()
    preview = preview.as_measured
    use = np.isfinite(drive.altitude_m)
    a, on = matched.along_m[use], matched.on[use] & (matched.along_m[use] <= preview.length)
    s, h = drive.distance_m[use], drive.altitude_m[use]
    pair = on[:-1] & on[1:] & (np.diff(a) > 0)
    if not np.any(pair):
        return None
    first = np.flatnonzero(on)
    first = first[np.append(True, np.diff(a[first]) > 0)]  # a standing drive: its first place
    road_m, road_h = road_profile(a[first] - a[first[0]], h[first])
    step = tol.horizontal_m if tol.horizontal_m > 0 else 1.0
    j = np.flatnonzero(pair)
    g = np.concatenate(
        [
            *(
                np.linspace(a[i], a[i + 1], max(int(np.ceil((a[i + 1] - a[i]) / step)), 1) + 1)[:-1]
                for i in j
            ),
            [a[j[-1] + 1]],
        ]
    )
    diff = preview.altitude_at(g) - np.interp(g - a[first[0]], road_m, road_h)
    travelled = np.interp(g, a[first], s[first])
    common = float(np.sum(np.diff(a)[pair]))
    return _judge(travelled, diff, preview.grade_at(g), tol, common, g)


def off_the_route(route: Positions, drive: Positions) -> FloatArray:
    """m, each ``drive`` position's distance from the ``route``'s line (its points joined by
    straight segments; :func:`nearest_on_route`)."""
    return nearest_on_route(route, drive).off_m


@dataclass(frozen=True)
class OffRoute:
    """A drive's places against a route's line (:func:`off_the_route`), over the places the
    drive reaches within the route's length."""

    bound_m: float  # m, 2 x horizontal_accuracy_m: the drive's and the route's places each
    worst_m: float  # m, the largest distance of a place from the line
    worst_at_m: float  # m travelled where it is
    first_at_m: float | None  # m travelled, the first place beyond ``bound_m`` (None: none)
    first_off_m: float  # m, that place's distance from the line (the worst's when none)
    # the drive runs along the route's line the other way (None: the route's way, or too few
    # places on the line to tell)
    backwards: Backwards | None = None
    # m along the route where the drive starts, when its first place judged is on the line
    # farther than ``bound_m`` from the route's start (a route's 0 is where the drive starts)
    starts_at_m: float | None = None
    # (m travelled, m along the route) of the first place on the line, when the drive's first
    # place judged is off it and a later one is on it (the drive joins the route there)
    joins_at_m: tuple[float, float] | None = None


@dataclass(frozen=True)
class Backwards:
    """A drive whose places on a route's line (within ``OffRoute.bound_m``) go back along the
    route as the drive goes on (over more of the drive's distance between consecutive such
    places the route's distance falls than rises: one jump, a loop route that starts elsewhere,
    weighs one step): the first and the last such place, each at the drive's distance and the
    route's."""

    drive_from_m: float
    route_from_m: float
    drive_to_m: float
    route_to_m: float


@dataclass(frozen=True)
class RoadCheck:
    """A route preview against the road driven (:func:`compare_with_road`); :attr:`warning`
    is the one text for a preview that parts from it, :attr:`line` what the commands print."""

    preview: str  # the preview's source
    driven: str  # the driven road's source
    altitude: RoadComparison
    tolerance: RoadTolerance
    places: OffRoute | None  # None: the preview or the drive has no places

    @property
    def warning(self) -> str | None:
        """One line: where the preview parts from the road driven, by how much, the largest
        difference, the tolerance and its rule, and what it may be; None when it follows it."""
        c, tol, why = self.altitude, self.tolerance, []
        causes = ["a preview of another road"]
        if c.parted_at_m is not None:
            side = "above" if c.parted_by_m > 0 else "below"
            parted, worst = f"km {c.parted_at_m / 1e3:.2f}", f"km {c.worst_at_m / 1e3:.2f}"
            over = f"the {c.common_m / 1e3:.2f} km both cover"
            if c.parted_route_m is not None and c.worst_route_m is not None:
                parted += f" (the route's km {c.parted_route_m / 1e3:.2f})"
                worst += f" (the route's km {c.worst_route_m / 1e3:.2f})"
                over = (
                    f"the route's {c.common_m / 1e3:.2f} km the drive's altitudes were measured "
                    "on its line, at the drive's places along it"
                )
            it = "the drive's altitude" if c.matched else "it"
            why.append(
                f"at {parted} the preview is {abs(c.parted_by_m):.1f} m {side} {it} (up to "
                f"{c.worst_m:.1f} m at {worst}), more than the {c.tolerance_m:.1f} m two "
                f"altitudes of one road differ by there ({tol.text()}), compared over {over}, "
                f"aligned by their median difference {c.offset_m:+.1f} m"
            )
            if not c.matched:
                causes.append(
                    "distances that run apart from the drive's odometer (the route's length "
                    "along its points against the drive's integrated speeds)"
                )
        p = self.places
        if p is not None and p.first_at_m is not None:
            why.append(
                f"at km {p.first_at_m / 1e3:.2f} the drive is {p.first_off_m:.1f} m off the "
                f"route's line (up to {p.worst_m:.1f} m at km {p.worst_at_m / 1e3:.2f}), more "
                f"than 2 x horizontal_accuracy_m {tol.horizontal_m:g} m (config/gnss.yaml: the "
                "drive's and the route's places each within it)"
            )
            causes.append("a route whose points cut across the road's bends")
            if p.joins_at_m is not None:
                why[-1] += (
                    f"; the drive is first on it at km {p.joins_at_m[0] / 1e3:.2f}, at the "
                    f"route's km {p.joins_at_m[1] / 1e3:.2f}"
                )
        if p is not None and (p.starts_at_m is not None or p.joins_at_m is not None):
            causes.append("a route that starts elsewhere on the road")
        if p is not None and p.starts_at_m is not None:
            why.append(
                f"the drive starts at the route's km {p.starts_at_m / 1e3:.2f}, more than 2 x "
                f"horizontal_accuracy_m {tol.horizontal_m:g} m from its start (a route's "
                "distance 0 is where the drive starts)"
            )
        b = None if p is None else p.backwards
        if b is not None:
            why.append(
                f"the drive runs the route the other way (at km {b.drive_from_m / 1e3:.2f} it "
                f"is at the route's km {b.route_from_m / 1e3:.2f}, at km "
                f"{b.drive_to_m / 1e3:.2f} at the route's km {b.route_to_m / 1e3:.2f})"
            )
            causes.append("a route of the road driven in the other direction")
        if not why:
            return None
        return (
            f"{self.preview}: may not be the road driven ({self.driven}): {'; and '.join(why)}; "
            f"it may be {', or '.join(causes)}; the run goes on with this preview"
        )

    @property
    def agreement(self) -> str:
        """How closely the preview follows the road driven (its largest differences)."""
        c, p = self.altitude, self.places
        places = "" if p is None else f"; the drive within {p.worst_m:.1f} m of the route's line"
        return (
            f"the preview follows the road driven (within {c.worst_m:.1f} m over "
            f"{c.common_m / 1e3:.2f} km{places})"
        )

    @property
    def line(self) -> str:
        """The ``route_check:`` line: the warning, else the agreement."""
        return f"route_check: {self.warning or self.agreement}"


def compare_with_road(
    preview: RoutePreview,
    driven: RoutePreview,
    tolerance: RoadTolerance | None = None,
    positions: Positions | None = None,
) -> RoadCheck:
    """``preview`` against the ``driven`` road: the altitudes (:func:`compare_roads`; with the
    drive's ``positions`` and their measured altitudes and a preview that has places
    (``RoutePreview.path``), at the drive's places along the route instead: :func:`match_to_route`
    and :func:`compare_matched`, ``driven`` then only names the road) and, with the drive's
    ``positions`` and a preview that has its own places, each position the drive reaches within the
    preview's length against 2 x ``horizontal_accuracy_m`` from the route's line
    (:func:`off_the_route`: the drive's and the route's places each within one accuracy; a lane's
    offset from a planned route's line, a few metres, is taken to be within that, assumed: no road
    width is configured). A position past the route's last point within that bound of its last
    segment carried on is past the route's end and not judged; the positions on the line (within the
    bound) whose distance along the route falls as the drive's grows (:class:`Backwards`) are a
    warning too, and so is a first position on the line farther than the bound along it from the
    route's start.

    Never an error: two profiles of one road along the drive's odometer can part by more than the
    accuracies (a route's length against the drive's integrated speeds, a receiver's altitude
    noise), a receiver's altitude can be off by more than its accuracy, a planned route's sparse
    points can cut across bends, and a preview of another road is itself an experiment;
    :attr:`RoadCheck.warning` says where they part."""
    tol = tolerance or road_tolerance()
    c = None
    places = None
    if positions is not None and preview.path is not None:
        bound = 2.0 * tol.horizontal_m
        matched = match_to_route(preview.path, positions, bound)
        c = compare_matched(preview, positions, matched, tol)
        near = nearest_on_route(preview.path, positions, bound)
        # a place the drive reaches past the route's last point, going straight on from it,
        # is past the route's end, not off its line (the drive's odometer and the route's
        # length along its points differ)
        on = (positions.distance_m <= preview.length) & ~near.past_end
        if np.any(on):
            off = near.off_m
            beyond = np.flatnonzero(on & (off > bound))
            worst = int(np.argmax(np.where(on, off, -1.0)))
            k = int(beyond[0]) if beyond.size else worst
            places = OffRoute(
                bound,
                float(off[worst]),
                float(positions.distance_m[worst]),
                float(positions.distance_m[k]) if beyond.size else None,
                float(off[k]),
                _backwards(positions.distance_m, near.along_m, on & (off <= bound)),
                _starts_at(near.along_m, on & (off <= bound), on, bound),
                _joins(positions.distance_m, near.along_m, on, off <= bound),
            )
    if c is None:
        c = compare_roads(preview, driven, tol)
    return RoadCheck(preview.source, driven.source, c, tol, places)


def _backwards(
    drive_m: FloatArray, route_m: FloatArray, on: npt.NDArray[np.bool_]
) -> Backwards | None:
    """:class:`Backwards` of the places ``on`` the route's line (at ``drive_m`` travelled and
    ``route_m`` along the route), None unless at least two go back along it."""
    k = np.flatnonzero(on)
    if k.size < 2:
        return None
    s, a = drive_m[k], route_m[k]
    ds, da = np.diff(s), np.diff(a)
    if float(np.sum(ds[da < 0.0])) <= float(np.sum(ds[da > 0.0])):
        return None
    return Backwards(float(s[0]), float(a[0]), float(s[-1]), float(a[-1]))


def _joins(
    drive_m: FloatArray, route_m: FloatArray, on: npt.NDArray[np.bool_], near: npt.NDArray[np.bool_]
) -> tuple[float, float] | None:
    """(m travelled, m along the route) of the first place judged (``on``) that is ``near`` the
    line, when the first place judged is not; None otherwise (or when none is)."""
    k = np.flatnonzero(on)
    if k.size == 0 or near[k[0]] or not np.any(near[k]):
        return None
    j = int(k[np.argmax(near[k])])
    return float(drive_m[j]), float(route_m[j])


def _starts_at(
    route_m: FloatArray, near: npt.NDArray[np.bool_], on: npt.NDArray[np.bool_], bound_m: float
) -> float | None:
    """m along the route of the drive's first place judged (``on``), when it is ``near`` the
    line farther than ``bound_m`` from the route's start; None otherwise."""
    k = np.flatnonzero(on)
    if k.size == 0 or not near[k[0]] or route_m[k[0]] <= bound_m:
        return None
    return float(route_m[k[0]])


__all__ = [
    "Backwards",
    "Matched",
    "Nearest",
    "RoadCheck",
    "RoadComparison",
    "RoadTolerance",
    "compare_matched",
    "compare_roads",
    "compare_with_road",
    "match_to_route",
    "nearest_on_route",
    "off_the_route",
    "road_tolerance",
]
