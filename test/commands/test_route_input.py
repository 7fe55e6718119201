"""Route files (``commands.route_input``): hand-made GPX and CSV files against distances and
altitudes computed by hand (the meridian arc of the WGS-84 ellipsoid, Pythagoras along the
road), and one-line errors naming the file, the line or point and the rule."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.commands.route_input import read_route_file
from hev_ecms_ros.core.cycles import load_grade_params

# WGS-84: a = 6 378 137 m, f = 1/298.257223563 (NIMA TR8350.2); the meridian radius of
# curvature M = a (1 - e²) / (1 - e² sin² φ)^1.5 at 45° N, so 0.001° of latitude is
# M·π/180·0.001 m (M varies by 2e-7 over that arc: far below the 1 mm tolerance)
A = 6378137.0
E2 = (1 / 298.257223563) * (2 - 1 / 298.257223563)
M45 = A * (1 - E2) / (1 - E2 * math.sin(math.radians(45.0)) ** 2) ** 1.5
DX = M45 * math.pi / 180 * 0.001  # ≈ 111.133 m
LATS = (45.0, 45.001, 45.002)
ALTS = (100.0, 105.0, 104.0)
# along the road: sqrt(Δx² + Δh²) per step
HAND = [0.0, math.hypot(DX, 5.0), math.hypot(DX, 5.0) + math.hypot(DX, 1.0)]


def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _gpx(points: str, kind: str = "trk") -> str:
    body = f"<trk><trkseg>{points}</trkseg></trk>" if kind == "trk" else f"<rte>{points}</rte>"
    return (
        '<?xml version="1.0"?><gpx version="1.1" creator="hand" '
        f'xmlns="http://www.topografix.com/GPX/1/1">{body}</gpx>'
    )


def _points(tag: str = "trkpt") -> str:
    return "".join(
        f'<{tag} lat="{lat}" lon="7.0"><ele>{h}</ele></{tag}>'
        for lat, h in zip(LATS, ALTS, strict=True)
    )


def test_a_lat_lon_csv_by_hand(tmp_path: Path) -> None:
    rows = "".join(f"{lat},7.0,{h},x\n" for lat, h in zip(LATS, ALTS, strict=True))
    # a repeated point (0 m from the one before) is one point
    text = "# hand-made\nLatitude,lon,altitude_m,note\n" + rows + f"{LATS[-1]},7.0,104,x\n"
    r = read_route_file(_write(tmp_path, "r.csv", text))
    np.testing.assert_allclose(r.distance, HAND, rtol=0, atol=1e-3)
    assert r.altitude.tolist() == list(ALTS)


def test_a_lat_lon_csv_with_hemisphere_columns_and_letters(tmp_path: Path) -> None:
    # across the equator: 0.002 S, 0.001 S, 0.001 N (an iBlue / Holux logger's unsigned values
    # with N/S and E/W columns; a Columbus V-900's letters after the digits); at the equator the
    # meridian radius of curvature is a (1 - e²), so the steps are 0.001° and 0.002° of it
    d = A * (1 - E2) * math.pi / 180 * 0.001
    hand = [0.0, d, 3 * d]
    rows = "".join(
        f"{la},{ns},7.0,E,100\n" for la, ns in (("0.002", "S"), ("0.001", "S"), ("0.001", "N"))
    )
    r = read_route_file(_write(tmp_path, "ns.csv", "lat,n/s,lon,e/w,altitude_m\n" + rows))
    np.testing.assert_allclose(r.distance, hand, rtol=0, atol=1e-3)
    rows = "".join(f"{la},7.0E,100\n" for la in ("0.002S", "0.001S", "0.001N"))
    r = read_route_file(
        _write(tmp_path, "v900.csv", "latitude n/s,longitude e/w,altitude_m\n" + rows)
    )
    np.testing.assert_allclose(r.distance, hand, rtol=0, atol=1e-3)


def _recorded(points: list[tuple[float, float, float, str]]) -> str:
    """A recorded GPX track: (lat, lon, ele, extra element) per point, one second apart."""
    return _gpx(
        "".join(
            f'<trkpt lat="{la}" lon="{lo}"><ele>{h}</ele>'
            f"<time>2020-09-13T12:26:{40 + k:02d}Z</time>{extra}</trkpt>"
            for k, (la, lo, h, extra) in enumerate(points)
        )
    )


def test_a_recorded_track_is_a_road_despite_a_receivers_altitude_step(tmp_path: Path) -> None:
    # a logger's altitude steps 1.5 m over the first 2.2 m (67 %: a receiver's error, not a
    # road): the road is the drive's own road would be (routes.road_profile), the point left
    # out; the first 20 m run (to 45.001) is level, so the road is [0, DX, 2 DX] at 100 m
    pts = [(45.0, 7.0, 100, ""), (45.00002, 7.0, 101.5, ""), (45.001, 7.0, 100, "")]
    r = read_route_file(_write(tmp_path, "rec.gpx", _recorded([*pts, (45.002, 7.0, 100, "")])))
    np.testing.assert_allclose(r.distance, [0.0, DX, 2 * DX], rtol=0, atol=1e-3)
    assert r.altitude.tolist() == [100.0, 100.0, 100.0]
    # the same points planned (no times: a DEM's altitudes): the step is left out as an
    # altitude off the road, the road straight from the first point to the third
    plan = _gpx(_points_of([*pts, (45.002, 7.0, 100, "")]))
    r = read_route_file(_write(tmp_path, "plan.gpx", plan))
    np.testing.assert_allclose(r.distance, [0.0, DX, 2 * DX], rtol=0, atol=1e-3)
    assert r.altitude.tolist() == [100.0, 100.0, 100.0]


def _points_of(pts: list[tuple[float, float, float, str]]) -> str:
    return "".join(f'<trkpt lat="{la}" lon="{lo}"><ele>{h}</ele></trkpt>' for la, lo, h, _ in pts)


def test_a_logger_csv_is_a_recorded_track(tmp_path: Path) -> None:
    # an iBlue 747 export: a time column, unsigned values with N/S and E/W, a plain HEIGHT in
    # whole metres stepping 1.5 m over the first 2.2 m: read as the recorded GPX track above
    rows = [
        ("10:12:47", "45.0", 100),
        ("10:12:48", "45.00002", 101.5),
        ("10:12:49", "45.001", 100),
        ("10:12:50", "45.002", 100),
    ]
    text = "INDEX,DATE,TIME,LATITUDE,N/S,LONGITUDE,E/W,HEIGHT\n" + "".join(
        f"{k},2005/05/01,{t},{la},N,7.0,E,{h}\n" for k, (t, la, h) in enumerate(rows, start=1)
    )
    r = read_route_file(_write(tmp_path, "iblue.csv", text))
    np.testing.assert_allclose(r.distance, [0.0, DX, 2 * DX], rtol=0, atol=1e-3)
    assert r.altitude.tolist() == [100.0, 100.0, 100.0]


def test_a_recorded_point_without_a_fix_is_no_place_on_the_road(tmp_path: Path) -> None:
    # <fix>none</fix>: a cold start's position, 79 m east of the road; left out
    pts = [
        (45.0, 7.0, 100, ""),
        (45.0005, 7.001, 100, "<fix>none</fix>"),
        (45.001, 7.0, 100, ""),
        (45.002, 7.0, 100, ""),
    ]
    r = read_route_file(_write(tmp_path, "cold.gpx", _recorded(pts)))
    np.testing.assert_allclose(r.distance, [0.0, DX, 2 * DX], rtol=0, atol=1e-3)


def test_a_recorded_path_steeper_than_a_road_is_refused(tmp_path: Path) -> None:
    # a hike: 5 m up every 0.0001° (11.1 m): 45 %, every step
    pts = [(45.0 + 1e-4 * k, 7.0, 100 + 5 * k, "") for k in range(10)]
    with pytest.raises(ValueError) as exc:
        read_route_file(_write(tmp_path, "hike.gpx", _recorded(pts)))
    msg = str(exc.value)
    assert msg.startswith(str(tmp_path / "hike.gpx")) and "of 10 points within" in msg, msg
    assert "the steepest road (37.45 %, config/gnss.yaml max_grade_pct)" in msg, msg
    assert "not a road (a path, a flight, or altitudes not in metres)" in msg, msg


def test_a_planned_routes_altitude_off_the_road_is_left_out_over_up_to_200_m(
    tmp_path: Path,
) -> None:
    """A route planner's altitudes come from a digital elevation model, which beside a road
    deck or a cutting steps by more than a road (Ride with GPS route 50912722, the source of
    config/routes' ``pass``: +5.5 m over 15.7 m at its trackpoint 360). A point steeper than a
    road from the last one kept is left out, as a missing altitude is, between points on the
    road over up to 200 m: here a road climbing 5 % every 0.0005° (DX / 2 = 55.6 m) with one point
    40 m too high (77 % from the one before). Three points 120 m too high (the road back within
    37.45 % of trackpoint 2 only 222 m on), or a last point 40 m too high (no point after it),
    are not a road, naming the first point off it."""

    # the bound as config/gnss.yaml gives it (max_grade_pct 37.45)
    STEEPEST = "the steepest road (37.45 %, config/gnss.yaml max_grade_pct)"

    def route(alts: list[float], kind: str = "trk") -> str:
        tag = "trkpt" if kind == "trk" else "rtept"
        return _gpx(
            "".join(
                f'<{tag} lat="{45 + 0.0005 * k:.4f}" lon="7.0"><ele>{h}</ele></{tag}>'
                for k, h in enumerate(alts)
            ),
            kind,
        )

    road = [100.0 + 0.05 * DX / 2 * k for k in range(6)]
    step = math.hypot(DX / 2, 0.05 * DX / 2)  # along the road per point
    spiked = [*road[:2], road[2] + 40.0, *road[3:]]
    for kind in ("trk", "rte"):
        r = read_route_file(_write(tmp_path, f"spike_{kind}.gpx", route(spiked, kind)))
        np.testing.assert_allclose(r.distance, [0, step, 3 * step, 4 * step, 5 * step], atol=1e-3)
        np.testing.assert_allclose(r.altitude, [road[k] for k in (0, 1, 3, 4, 5)], atol=1e-9)
    for name, alts, what in (
        (
            "off.gpx",
            [*road[:2], *(h + 120.0 for h in road[2:5]), road[5]],
            "trackpoint 3: +122.8 m of altitude over 55.6 m from trackpoint 2 is steeper than "
            f"{STEEPEST}, and the road is back within that grade of it only 222 m on (at "
            "trackpoint 6): not a road",
        ),
        (
            "end.gpx",
            [*road[:5], road[5] + 40.0],
            "trackpoint 6: +42.8 m of altitude over 55.6 m from trackpoint 5 is steeper than "
            f"{STEEPEST}, and the road is back within that grade of it nowhere after it: not a "
            "road",
        ),
    ):
        bad = _write(tmp_path, name, route(alts))
        with pytest.raises(ValueError) as exc:
            read_route_file(bad)
        assert str(exc.value).startswith(f"{bad}: {what}"), str(exc.value)


def test_a_file_of_several_planned_routes_is_refused_listing_them(tmp_path: Path) -> None:
    """GaiaGPS exports a file's routes as one <rte> each (coursepointer's cptr007.gpx: 'Second
    Route', 102 points, then 'First Route', 64 points, the first ending 1.96 km from where the
    second starts); joined end to start they were one 6.71 km road with a straight 1.96 km
    across. Several <rte>, several <trk> without times or several TCX <Course> are refused, each
    listed; a planner's
    times on route points (GaiaGPS writes them) do not make a route a recording."""

    def part(kind: str, name: str, lon: float, time: str = "") -> str:
        tag = "rtept" if kind == "rte" else "trkpt"
        pts = "".join(
            f'<{tag} lat="{lat}" lon="{lon}"><ele>{h}</ele>{time}</{tag}>'
            for lat, h in zip(LATS, ALTS, strict=True)
        )
        if kind == "rte":
            return f"<rte><name>{name}</name>{pts}</rte>"
        return f"<trk><name>{name}</name><trkseg>{pts}</trkseg></trk>"

    def two(kind: str, time: str = "") -> str:
        body = part(kind, "Second Route", 7.0, time) + part(kind, "First Route", 7.1, time)
        return _gpx("").replace("<trk><trkseg></trkseg></trk>", body)

    length = 2 * DX / 1e3
    for kind in ("rte", "trk"):
        path = _write(tmp_path, f"{kind}.gpx", two(kind))
        with pytest.raises(ValueError) as exc:
            read_route_file(path)
        msg = str(exc.value)
        head = f"{path}: 2 planned routes (<{kind}>): 1 'Second Route': 3 points, {length:.2f} km"
        assert msg.startswith(head) and "; 2 'First Route': 3 points, " in msg, msg
        assert "keep the one to drive in the file" in msg and "\n" not in msg, msg
    # a TCX of two courses likewise
    course = "".join(
        f"<Trackpoint><Position><LatitudeDegrees>{lat}</LatitudeDegrees><LongitudeDegrees>7.0"
        f"</LongitudeDegrees></Position><AltitudeMeters>{h}</AltitudeMeters></Trackpoint>"
        for lat, h in zip(LATS, ALTS, strict=True)
    )
    path = _write(
        tmp_path,
        "two.tcx",
        '<?xml version="1.0"?><TrainingCenterDatabase xmlns="http://www.garmin.com/xmlschemas/'
        f'TrainingCenterDatabase/v2"><Courses><Course><Name>Out</Name><Track>{course}</Track>'
        f"</Course><Course><Name>Back</Name><Track>{course}</Track></Course></Courses>"
        "</TrainingCenterDatabase>",
    )
    with pytest.raises(ValueError) as exc:
        read_route_file(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: 2 planned routes (<Course>): 1 'Out': 3 points, "), msg
    assert f"{length:.2f} km; 2 'Back': 3 points, {length:.2f} km" in msg, msg
    # the same two tracks recorded (every point with a time) are one drive's, read in order
    timed = _write(tmp_path, "timed.gpx", two("trk", "<time>2020-09-13T12:26:40Z</time>"))
    assert read_route_file(timed).distance.size > 3
    # a route whose points carry a planner's times is still planned: a point off the road is
    # left out by the planned route's rule (a recorded track's would keep the chain of points)
    rte = "".join(
        f'<rtept lat="{45 + 0.0005 * k:.4f}" lon="7.0"><ele>{100 + (120 if 2 <= k <= 4 else 0)}'
        f"</ele><time>2025-06-24T05:31:08Z</time></rtept>"
        for k in range(6)
    )
    path = _write(tmp_path, "gaia.gpx", _gpx(rte, "rte"))
    with pytest.raises(ValueError, match=r"routepoint 3: \+120\.0 m of altitude over 55\.6 m"):
        read_route_file(path)


def test_a_gpx_track_and_route_by_hand(tmp_path: Path) -> None:
    """The distance along the road by hand, and the route's places at that distance (the
    preview's, along the road: not the 2 x DX of the places' geodesics, which the road
    check would read as another place along the route)."""
    for kind, tag in (("trk", "trkpt"), ("rte", "rtept")):
        r = read_route_file(_write(tmp_path, f"{kind}.gpx", _gpx(_points(tag), kind)))
        np.testing.assert_allclose(r.distance, HAND, rtol=0, atol=1e-3)
        assert r.altitude.tolist() == list(ALTS)
        assert r.path is not None
        np.testing.assert_allclose(r.path.distance_m, HAND, rtol=0, atol=1e-3)


def test_a_distance_profile_csv(tmp_path: Path) -> None:
    r = read_route_file(_write(tmp_path, "p.csv", "distance_m,altitude_m\n0,10\n50,12\n80,11\n"))
    assert r.distance.tolist() == [0.0, 50.0, 80.0] and r.altitude.tolist() == [10.0, 12.0, 11.0]
    assert float(r.altitude_at(65.0)) == pytest.approx(11.5)


def test_missing_altitudes_at_the_ends_hold_the_nearest_one(tmp_path: Path) -> None:
    """A GPX without ``<ele>`` at its first point, a lat/lon CSV with an empty altitude at its
    first row, a profile CSV with one at its last: the nearest point's altitude held, the cycle
    files' rule (before: refused, no point before or after it to interpolate from)."""
    pts = "".join(
        f'<rtept lat="{lat}" lon="7.0">{"" if k == 0 else f"<ele>{h}</ele>"}</rtept>'
        for k, (lat, h) in enumerate(zip(LATS, ALTS, strict=True))
    )
    r = read_route_file(_write(tmp_path, "r.gpx", _gpx(pts, kind="rte")))
    assert r.altitude.tolist() == [105.0, 105.0, 104.0]
    rows = "".join(
        f"{lat},7.0,{'' if k == 0 else h}\n"
        for k, (lat, h) in enumerate(zip(LATS, ALTS, strict=True))
    )
    r = read_route_file(_write(tmp_path, "r.csv", "lat,lon,altitude_m\n" + rows))
    assert r.altitude.tolist() == [105.0, 105.0, 104.0]
    r = read_route_file(_write(tmp_path, "p.csv", "distance_m,altitude_m\n0,10\n50,12\n80,nan\n"))
    assert r.distance.tolist() == [0.0, 50.0, 80.0] and r.altitude.tolist() == [10.0, 12.0, 12.0]


@pytest.mark.parametrize(
    ("name", "text", "what"),
    [
        (
            "d.csv",
            "distance_m,altitude_m\n0,10\n1e308,12\n",
            r"d\.csv: line 3, column 1 \(distance_m\): distance 1e\+308 m is longer than any "
            r"road \(the Earth's equatorial circumference, 40075 km",
        ),
        (
            "k.csv",
            "distance_km,altitude_m\n-40076,10\n0,12\n",
            r"k\.csv: line 2, column 1 \(distance_m\): distance -4\.0076e\+07 m is longer",
        ),
        (
            "a.csv",
            "distance_m,altitude_m\n0,10\n50,1e308\n",
            r"a\.csv: line 3, column 2 \(altitude_m\): altitude 1e\+308 m is no road's "
            r"\(-1000 \.\. 18000 m: below the lowest land, up to the COCOM limit",
        ),
        (
            "l.csv",
            "lat,lon,ele\n45,7,1\n45.001,7,-1e308\n",
            r"l\.csv: line 3: altitude -1e\+308 m is no road's \(-1000 \.\. 18000 m",
        ),
        (
            "g.gpx",
            _gpx(
                '<rtept lat="45" lon="7"><ele>18001</ele></rtept><rtept lat="45.001" lon="7"/>',
                "rte",
            ),
            r"g\.gpx: routepoint 1: altitude 18001 m is no road's \(-1000 \.\. 18000 m",
        ),
    ],
)
def test_a_distance_or_altitude_no_road_has_is_refused(
    tmp_path: Path, name: str, text: str, what: str
) -> None:
    """A place farther along than the Earth's circumference, an altitude outside the GNSS
    readers' heights: one line naming the file, the line or point and the rule (before: 1e308
    was read, its slopes finite)."""
    with pytest.raises(ValueError, match=what):
        read_route_file(_write(tmp_path, name, text))


@pytest.mark.parametrize(
    ("name", "text", "what"),
    [
        ("a.csv", "lat,lon\n45,7\n45.001,7\n", "line 1: the header has no height column"),
        ("b.csv", "lat,lon,ele\n45,7,1\n45.001,x,2\n", "line 3, column 2"),
        ("c.csv", "lat,lon,ele\n45,7,1\n45.001,7\n", "line 3: expected 3 values"),
        ("d.csv", "lat,lon,ele\n95,7,1\n45.001,7,2\n", "line 2: latitude 95"),
        ("e.csv", "lat,lon,ele\n45,7,100\n45.0001,7,150\n", "line 3: +50.0 m of altitude"),
        ("f.csv", "lat,lon,ele\n45,7,100\n", "1 point(s); a route needs at least 2"),
        ("g.csv", "# only a comment\n", "no header line"),
        ("h.csv", "distance_m,altitude_m\n0,1\n0,2\n", "line 3: distance 0 m does not increase"),
        (
            "i.txt",
            "distance_m,altitude_m\n0,1\n5,1\n",
            "a route file is a .gpx track or route, a .tcx course or a .csv",
        ),
        ("j.gpx", "<gpx", "not a valid GPX file"),
        (
            "k.gpx",
            _gpx(
                '<trkpt lat="45" lon="7"><ele>1</ele></trkpt><trkpt lat="45.001" lon="7"/>'
                '<trkpt lat="45.002" lon="7"/>'
            ),
            "trackpoint 2: no altitude over 222 m (to trackpoint 3); gaps of up to 200 m "
            "between points with one are interpolated, and at the first or the last point held "
            "at the nearest one",
        ),
        (
            "l.gpx",
            _gpx(
                '<trkpt lat="45" lon="7"><ele>1</ele></trkpt>'
                '<trkpt lat="45.001" lon="7"><ele>inf</ele></trkpt>'
            ),
            "trackpoint 2: <ele> inf is not a finite altitude",
        ),
        (
            "q.gpx",
            _gpx(
                '<trkpt lat="45" lon="7"><ele>1</ele></trkpt>'
                '<trkpt lat="45.001" lon="7"><ele>abc</ele></trkpt>'
            ),
            "trackpoint 2: <ele> 'abc' is not a number (GPX: the altitude in m",
        ),
        (
            "r.gpx",
            _gpx(
                '<rtept lat="45" lon="7"><ele>1</ele></rtept>'
                '<rtept lat="45.001" lon="7"><ele>2</ele></rtept>'
                '<rtept lat="45.002" lon="7"><ele>3 m</ele></rtept>',
                kind="rte",
            ),
            "routepoint 3: <ele> '3 m' is not a number",
        ),
        (
            "s.gpx",
            _gpx('<trkpt lat="45" lon="7"><ele>1</ele></trkpt><trkpt lat="45,001" lon="7"/>'),
            "trackpoint 2: lat '45,001' is not a number (GPX: the latitude in decimal",
        ),
        (
            "m.gpx",
            _gpx("").replace("<trk><trkseg></trkseg></trk>", '<wpt lat="45" lon="7"/>' * 2),
            "no <trkpt> or <rtept> in the file (2 <wpt>: waypoints are places",
        ),
        (
            "n.csv",
            "distance_m,altitude (ft)\n0,1\n5,1\n",
            "column 2: 'altitude (ft)': the unit 'ft'",
        ),
        ("p.csv", "lat,lon,ele\n45,7,\n45.001,7,nan\n", "no point has an altitude"),
        (
            "o.csv",
            "distance (mi),altitude_m\n0,1\n5,1\n",
            "column 1: 'distance (mi)': a distance in m",
        ),
        # a profile in feet: it was "the header has no lat column"
        ("ft.csv", "distance_ft,elevation\n0,1\n5,1\n", "column 1: 'distance_ft': a distance in m"),
        ("mi.csv", "Distance mi;ele\n0;1\n5;1\n", "column 1: 'distance mi': a distance in m"),
    ],
)
def test_bad_route_files_name_file_line_and_rule(
    tmp_path: Path, name: str, text: str, what: str
) -> None:
    path = _write(tmp_path, name, text)
    with pytest.raises(ValueError) as exc:
        read_route_file(path)
    msg = str(exc.value)
    assert msg.startswith(str(path)) and what in msg and "\n" not in msg, msg


def test_a_missing_route_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="route file not found"):
        read_route_file(tmp_path / "none.gpx")
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(ValueError, match=r"dir\.csv: a directory, not a route file"):
        read_route_file(tmp_path / "dir.csv")


def test_a_missing_altitude_is_interpolated_over_a_short_gap(tmp_path: Path) -> None:
    """The middle point without an altitude, halfway along (DX / 2 from each neighbour): 102 m
    between 100 and 104, in a GPX (no <ele>), a TCX course (no AltitudeMeters, and a
    trackpoint without a position left out), a lat/lon CSV (an empty cell) and a profile
    (nan: 10 + 4 · 50 / 150 m); 250 m without one is too long a gap."""
    lats = (45.0, 45.0005, 45.001)
    half = [0.0, math.hypot(DX / 2, 2.0), 2 * math.hypot(DX / 2, 2.0)]
    pts = "".join(
        f'<trkpt lat="{lat}" lon="7.0">{"" if k == 1 else f"<ele>{h}</ele>"}</trkpt>'
        for k, (lat, h) in enumerate(zip(lats, (100.0, 0.0, 104.0), strict=True))
    )
    tcx = "".join(
        f"<Trackpoint><Position><LatitudeDegrees>{lat}</LatitudeDegrees><LongitudeDegrees>7"
        f"</LongitudeDegrees></Position>{'' if k == 1 else f'<AltitudeMeters>{h}</AltitudeMeters>'}"
        "</Trackpoint>"
        for k, (lat, h) in enumerate(zip(lats, (100.0, 0.0, 104.0), strict=True))
    )
    tcx = (
        '<?xml version="1.0"?><TrainingCenterDatabase xmlns="http://www.garmin.com/xmlschemas/'
        'TrainingCenterDatabase/v2"><Courses><Course><Track><Trackpoint><Time>x</Time>'
        f"</Trackpoint>{tcx}</Track></Course></Courses></TrainingCenterDatabase>"
    )
    csv = "lat,lon,ele\n" + "".join(
        f"{lat},7.0,{'' if k == 1 else h}\n"
        for k, (lat, h) in enumerate(zip(lats, (100, 0, 104), strict=True))
    )
    for name, text in (("gap.gpx", _gpx(pts)), ("gap.tcx", tcx), ("gap.csv", csv)):
        r = read_route_file(_write(tmp_path, name, text))
        np.testing.assert_allclose(r.distance, half, rtol=0, atol=1e-3)
        assert r.altitude[1] == pytest.approx(102.0, abs=1e-6), name  # M varies by 2e-7
    r = read_route_file(_write(tmp_path, "p.csv", "distance_m,altitude_m\n0,10\n50,nan\n150,14\n"))
    assert r.altitude[1] == pytest.approx(10 + 4 * 50 / 150, abs=1e-12)
    long = _write(tmp_path, "long.csv", "distance_m,altitude_m\n0,10\n100,\n250,12\n")
    with pytest.raises(ValueError, match=r"long\.csv: line 3: no altitude over 250 m"):
        read_route_file(long)


def test_a_point_repeated_three_times_is_one_point(tmp_path: Path) -> None:
    """A logger that writes a point per second while standing repeats a place many times: each
    run of equal points is one point, however long."""
    pts = "".join(
        f'<trkpt lat="{lat}" lon="7.0"><ele>{h}</ele></trkpt>' * 3
        for lat, h in zip(LATS, ALTS, strict=True)
    )
    r = read_route_file(_write(tmp_path, "stand.gpx", _gpx(pts)))
    np.testing.assert_allclose(r.distance, HAND, rtol=0, atol=1e-3)
    assert r.altitude.tolist() == list(ALTS)


def test_a_dem_profile_of_close_points_in_whole_metres(tmp_path: Path) -> None:
    """A planner's route on a DEM: a point every 0.00001° (1.111 m) of a 4.5 % road, the altitude
    in whole metres (1 m up every 20 points). Each 1 m step over 1.1 m is the rounding, not a
    90 % grade: the file is a road, and its length along the road is the smooth road's,
    sqrt(X² + 5²) for X = 100 steps of DX / 100 (to 0.1 m; point to point the five 1 m steps
    would add 5 · (sqrt(1.111² + 1) - 1.111) = 1.9 m). A real spike (2 m over 1.1 m) is still
    not a road."""
    rows = "".join(f"{45 + k * 1e-5:.5f},7.0,{100 + k // 20}\n" for k in range(101))
    r = read_route_file(_write(tmp_path, "dem.csv", "lat,lon,ele\n" + rows))
    # the preview keeps the points that make a road (routes.road_profile): a 1 m step needs
    # 1 m / sin(atan(0.3745)) = 2.85 m along the road (config/gnss.yaml's 37.45 %), 3 points
    # on (3.334 m), so the 2 points after each of the first four steps go, and the 2 before
    # the last one (the route's end is kept): 101 - 10 points
    assert r.distance.size == 91 and r.altitude[-1] == 105.0
    sin_max = load_grade_params().max_sine
    assert np.all(np.abs(np.diff(r.altitude)) <= sin_max * np.diff(r.distance))
    assert r.distance[-1] == pytest.approx(math.hypot(DX, 5.0), abs=0.1)
    # a real spike (2 m over 1.1 m) is off the road: left out, the road level across it
    spike = "lat,lon,ele\n45,7,100\n45.00001,7,102\n45.00002,7,100\n"
    r = read_route_file(_write(tmp_path, "spike.csv", spike))
    assert r.altitude.tolist() == [100.0, 100.0]
    np.testing.assert_allclose(r.distance, [0.0, DX / 50], rtol=0, atol=1e-4)


def test_a_profile_csv_by_column_names_units_and_a_trailing_separator(tmp_path: Path) -> None:
    """distance and altitude found by name in any order, units in brackets (km converted),
    other columns ignored, a separator at the end of every line (a spreadsheet's export)."""
    text = "Altitude (m),note,Distance (km),\n10,a,0,\n12,b,0.05,\n11,c,0.08,\n"
    r = read_route_file(_write(tmp_path, "p.csv", text))
    assert r.distance.tolist() == [0.0, 50.0, 80.0] and r.altitude.tolist() == [10.0, 12.0, 11.0]
    bad = _write(tmp_path, "bad.csv", "altitude_m,distance_m\n10,0\n12,x\n")
    with pytest.raises(ValueError, match=r"bad\.csv: line 3, column 2 \(distance_m\)"):
        read_route_file(bad)


def test_a_lat_lon_csv_with_the_altitude_unit_in_brackets(tmp_path: Path) -> None:
    rows = "".join(f"{lat},7.0,{h}\n" for lat, h in zip(LATS, ALTS, strict=True))
    r = read_route_file(_write(tmp_path, "u.csv", "Latitude (deg),Longitude,Altitude (m)\n" + rows))
    np.testing.assert_allclose(r.distance, HAND, rtol=0, atol=1e-3)


def _wltc_trip(tmp_path: Path, name: str = "trip.csv") -> Path:
    """The first 241 s of WLTC class 3b as a cycle file on the road of ``GOOD`` (300 m at its
    start, 5 % down along the road: the altitude 300 - 0.05 x the distance travelled, which a
    1 s cycle file's rows travel as speed x 1 s each, the first row none)."""
    from hev_ecms_ros.core import cycles

    w = cycles.wltc3b()
    v = w.speed[:241]
    s = np.concatenate(([0.0], np.cumsum(v[1:] * 1.0)))
    rows = "".join(
        f"{k},{3.6 * float(x)!r},{300.0 - 0.05 * float(d)!r}\n"
        for k, (x, d) in enumerate(zip(v, s, strict=True))
    )
    return _write(tmp_path, name, "time_s,speed_kmh,altitude_m\n" + rows)


# the route of _wltc_trip: 150 m down over 3000 m along the road
GOOD = "distance_m,altitude_m\n0,300\n3000,150\n"


def test_the_cli_route_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from hev_ecms_ros.cli import main

    trip = _wltc_trip(tmp_path)
    bad = _write(tmp_path, "bad.csv", "distance_m,altitude_m\n5,1\n5,1\n")
    for cmd in ("simulate", "evaluate"):
        args = [cmd, "--cycle", str(trip), "--strategy", "lookahead-oracle", "--route", str(bad)]
        if cmd == "evaluate":
            args += ["--out", str(tmp_path / "o")]
        assert main(args) == 2
        err = capsys.readouterr().err
        assert f"{bad}: line 3: distance 5 m does not increase" in err and "Traceback" not in err
    good = _write(tmp_path, "good.csv", GOOD)
    args = ["simulate", "--cycle", str(trip), "--strategy", "lookahead-oracle", "--horizon"]
    assert main([*args, "120", "--route", str(good)]) == 0
    out = capsys.readouterr().out
    assert f"route_preview: {good}" in out and "look-ahead plan on the TRUE future" in out
    # the trip drives that road (150 m down over 3000 m): the preview follows it
    checks = [x for x in out.splitlines() if x.startswith("route_check:")]
    assert len(checks) == 1, out
    assert checks[0].startswith("route_check: the preview follows the road driven (within "), out


def test_evaluate_marks_the_strategies_that_use_the_preview(tmp_path: Path) -> None:
    import csv

    from hev_ecms_ros.cli import main

    trip = _wltc_trip(tmp_path)
    good = _write(tmp_path, "good.csv", GOOD)
    out = tmp_path / "o"
    argv = ["evaluate", "--cycle", str(trip), "--strategy", "lookahead-oracle", "aecms"]
    assert main([*argv, "--horizon", "120", "--route", str(good), "--out", str(out)]) == 0
    with (out / "evaluate.csv").open(encoding="utf-8", newline="") as fh:
        got = [(r["strategy"], r["uses_preview"]) for r in csv.DictReader(fh)]
    assert got == [
        ("ecms-opt", "False"),
        ("dp", "False"),
        ("lookahead-oracle", "True"),
        ("aecms", "False"),
    ]
    # the results name the route file the preview came from (hypot(3000, 150) m long)
    md = (out / "evaluate.md").read_text(encoding="utf-8")
    assert f"`{good}` (`--route`, on every cycle), 3.00 km long" in md, md
    assert "route_check" not in md, md  # the trip drives that road: no warning
    assert main([*argv, "--horizon", "120", "--out", str(tmp_path / "own")]) == 0
    md = (tmp_path / "own" / "evaluate.md").read_text(encoding="utf-8")
    assert "each cycle's own road, its altitude along distance (no `--route FILE`)" in md, md


def test_a_gpx_route_in_iso_8859_1(tmp_path: Path) -> None:
    """A planner's export in the encoding its XML declaration names, with a non-ASCII name."""
    text = _gpx(_points("rtept"), "rte").replace("<rte>", "<rte><name>Straße</name>")
    text = text.replace('<?xml version="1.0"?>', '<?xml version="1.0" encoding="ISO-8859-1"?>')
    p = tmp_path / "latin1.gpx"
    p.write_bytes(text.encode("latin-1"))
    r = read_route_file(p)
    np.testing.assert_allclose(r.distance, HAND, rtol=0, atol=1e-3)


def test_a_semicolon_lat_lon_route_with_decimal_commas(tmp_path: Path) -> None:
    """A route from a spreadsheet of a decimal-comma locale, read as the GNSS CSV reader reads
    such a file."""
    rows = "".join(
        f"{str(lat).replace('.', ',')};7,0;{str(h).replace('.', ',')}\n"
        for lat, h in zip(LATS, ALTS, strict=True)
    )
    r = read_route_file(_write(tmp_path, "de.csv", "lat;lon;ele\n" + rows))
    np.testing.assert_allclose(r.distance, HAND, rtol=0, atol=1e-3)
    assert r.altitude.tolist() == list(ALTS)


def test_a_windows_1252_lat_lon_route_with_a_non_ascii_comment(tmp_path: Path) -> None:
    """A spreadsheet of a western locale saves Windows-1252: the GNSS CSV reader's decoding,
    so the comment's 'Straße' does not make the file 'not a text file'."""
    rows = "".join(f"{lat},7.0,{h}\n" for lat, h in zip(LATS, ALTS, strict=True))
    p = tmp_path / "cp1252.csv"
    p.write_bytes(("# Höhenprofil Straße\nlat,lon,ele\n" + rows).encode("cp1252"))
    r = read_route_file(p)
    np.testing.assert_allclose(r.distance, HAND, rtol=0, atol=1e-3)
    assert r.altitude.tolist() == list(ALTS)


def test_a_profile_route_with_semicolons_decimal_commas_and_a_capitalised_header(
    tmp_path: Path,
) -> None:
    """The distance_m,altitude_m form in a decimal-comma locale's CSV reads as the comma form
    (the header's case aside), with the profile's rules."""
    p = _write(
        tmp_path,
        "profile.csv",
        "Distance_m;Altitude_m\n0;100,5\n250,25;110\n600;103,25\n",
    )
    r = read_route_file(p)
    assert r.distance.tolist() == [0.0, 250.25, 600.0]
    assert r.altitude.tolist() == [100.5, 110.0, 103.25]
    bad = _write(tmp_path, "bad.csv", "distance_m;altitude_m\n0;100\n0;101\n")
    with pytest.raises(ValueError, match=r"bad\.csv: line 3: distance 0 m does not increase"):
        read_route_file(bad)


def test_simulate_says_how_much_of_the_drive_the_preview_covers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``route_coverage:`` of a drive travelled by hand: 1..10 m/s at 1 s steps (55 m), 590 s
    at 10 m/s (5900 m), 9..0 m/s (45 m): 6000 m; a 2500 m route leaves the last 3500 m on the
    level road, a 9000 m route covers it, the cycle's own road is the drive's 6000 m; a
    strategy that plans over no preview prints no coverage, and that the route is unused."""
    from hev_ecms_ros.cli import main

    speeds = [*range(11), *([10] * 590), *range(9, -1, -1)]
    rows = "".join(f"{k},{3.6 * v!r}\n" for k, v in enumerate(speeds))
    trip = _write(tmp_path, "trip.csv", "time_s,speed_kmh\n" + rows)
    short = _write(tmp_path, "short.csv", "distance_m,altitude_m\n0,300\n2500,250\n")
    long_ = _write(tmp_path, "long.csv", "distance_m,altitude_m\n0,300\n9000,250\n")
    argv = ["simulate", "--cycle", str(trip), "--horizon", "120", "--strategy"]
    expected = {
        str(short): "2.50 km (drive 6.00 km; past 2.50 km the level road)",
        str(long_): "9.00 km (drive 6.00 km)",
        None: "6.00 km (drive 6.00 km)",
    }
    for route, coverage in expected.items():
        extra = [] if route is None else ["--route", route]
        assert main([*argv, "lookahead-oracle", *extra]) == 0
        lines = capsys.readouterr().out.splitlines()
        assert f"route_preview: {route or 'the road of the cycle'}" in lines
        assert f"route_coverage: {coverage}" in lines
        assert "distance_km: 6.0" in lines  # the simulate line the drive is compared with
    assert main([*argv, "aecms", "--route", str(short)]) == 0
    out = capsys.readouterr().out
    # the route given is said to be unused (it was silently ignored)
    assert "route_coverage" not in out, out
    assert "route_preview: unused (aecms plans over no route preview)" in out.splitlines(), out


def test_a_cycle_files_own_road_with_a_35_percent_ramp_is_its_preview(tmp_path: Path) -> None:
    """A cycle file (time_s, speed_kmh, altitude_m) that climbs a 35 % ramp (rise/run: 3.3035 m
    per 10 m along the road, sin(atan(0.35)) = 0.33035) at a steady 36 km/h: a road (the
    steepest on record, config/gnss.yaml max_grade_pct, is steeper), so its own-road preview,
    what the lookahead strategies plan on, holds every point the drive passes, at the cycle's
    altitude and travelled distance: the preview is the road driven."""
    from hev_ecms_ros.commands.cycle_input import read_cycle_file
    from hev_ecms_ros.core.cycles import RoutePreview, travelled_distance

    rise = 10.0 * math.sin(math.atan(0.35))  # m per 10 m along the road
    assert 0.35 < load_grade_params().max_grade  # a road by the configured bound
    rows = []
    h = 100.0
    for k in range(91):
        v = min(4.0 * k, 36.0, 4.0 * (90 - k))  # km/h: up in 9 s, 36 km/h, down to 0
        if 20 <= k < 40:
            h += rise  # 20 s at 10 m/s: 200 m of ramp, 66.07 m up
        rows.append(f"{k},{v:g},{h:.4f}\n")
    path = _write(tmp_path, "ramp35.csv", "time_s,speed_kmh,altitude_m\n" + "".join(rows))
    c = read_cycle_file(path).cycle
    assert np.max(c.altitude) - np.min(c.altitude) == pytest.approx(20 * rise, abs=1e-3)
    s = travelled_distance(c.speed, c.dt)
    moving = np.concatenate(([True], np.diff(s) > 0))  # the first sample at each distance
    assert np.max(np.diff(c.altitude[moving]) / np.diff(s[moving])) == pytest.approx(
        0.33035, abs=1e-4
    )
    preview = RoutePreview.from_cycle(c)
    np.testing.assert_array_equal(preview.distance, s[moving])
    np.testing.assert_array_equal(preview.altitude, c.altitude[moving])


def test_a_preview_of_another_road_than_the_one_driven_warns(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A level trip (a cycle file without altitude) with the Sa Calobra descent as its
    preview: simulate and evaluate run over it (exit 0) and print one ``route_check:`` line
    naming the file, where the two part and the rule (``cycles.road_check.compare_with_road``);
    evaluate's results file says it too; a strategy that plans over no preview says the
    route is unused and compares nothing."""
    from hev_ecms_ros.cli import main
    from hev_ecms_ros.core import cycles

    w = cycles.wltc3b()
    rows = "\n".join(f"{k},{3.6 * float(v)!r}" for k, v in enumerate(w.speed[:241]))
    level = _write(tmp_path, "level.csv", "time_s,speed_kmh\n" + rows + "\n")
    descent = "config/routes/descent_sa_calobra.csv"
    start = f"route_check: {descent}: may not be the road driven (the road of level): at km 0.00"
    for cmd in ("simulate", "evaluate"):
        args = [cmd, "--cycle", str(level), "--strategy", "lookahead", "--horizon", "120"]
        args += ["--route", descent] + (["--out", str(tmp_path / "o")] if cmd == "evaluate" else [])
        assert main(args) == 0
        captured = capsys.readouterr()
        checks = [x for x in captured.out.splitlines() if x.startswith("route_check:")]
        assert len(checks) == 1 and checks[0].startswith(start), captured.out
        assert "altitude_accuracy_m 15 m" in checks[0] and "Traceback" not in captured.err
        assert "a preview of another road, or distances that run apart" in checks[0]
    md = (tmp_path / "o" / "evaluate.md").read_text(encoding="utf-8")
    assert checks[0] in md, md
    argv = ["simulate", "--cycle", str(level), "--strategy", "aecms", "--route", descent]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "route_preview: unused (aecms plans over no route preview)" in out
    assert "route_check" not in out, out


def test_report_warns_of_a_preview_of_another_road_and_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``report`` on scenario 1 (level) with the Sa Calobra descent as the lookahead's route:
    exit 0, one ``route_check:`` warning printed, and the same line in report.md's route
    preview sentence."""
    from hev_ecms_ros.cli import main

    descent = "config/routes/descent_sa_calobra.csv"
    out = tmp_path / "rep"
    argv = ["report", "--out", str(out), "--scenarios", "1", "--strategies", "lookahead"]
    assert main([*argv, "--no-sensitivity", "--route", descent]) == 0
    lines = capsys.readouterr().out.splitlines()
    checks = [x for x in lines if x.startswith("route_check:")]
    assert len(checks) == 1, lines
    assert checks[0].startswith(
        f"route_check: {descent}: may not be the road driven (the road of scenario1): at km 0.00"
    ), checks
    md = (out / "report.md").read_text(encoding="utf-8")
    assert f"Route preview of the lookahead strategies: `{descent}`" in md
    assert checks[0] in md, md


def _own_track_gpx(log: Path, out: Path, times: bool) -> Path:
    """A GPX track of a GNSS log's own fixes (latitude, longitude, altitude, with or without
    each fix's <time>), as the project's NMEA reader reads them: the road a drive recorded,
    written as a route."""
    import datetime as dt

    from hev_ecms_ros.gnsslog.readers import read_nmea

    tr = read_nmea(log)
    points = []
    for i in np.flatnonzero(np.isfinite(tr.lat_deg) & np.isfinite(tr.height_m)):
        at = dt.datetime.fromtimestamp(tr.time_ns[i] / 1e9, dt.UTC)
        stamp = f"<time>{at.strftime('%Y-%m-%dT%H:%M:%S.%fZ')}</time>" if times else ""
        points.append(
            f'<trkpt lat="{tr.lat_deg[i]:.7f}" lon="{tr.lon_deg[i]:.7f}">'
            f"<ele>{tr.height_m[i]:.2f}</ele>{stamp}</trkpt>"
        )
    return _write(out.parent, out.name, _gpx("".join(points)))


@pytest.mark.parametrize("times", [True, False])
def test_a_drives_own_recorded_track_as_its_route_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], times: bool
) -> None:
    """The Regensburg drive (test/data/drives) imported, and its own fixes written as a GPX
    track (with and without times) as its ``--route``: the same road by the same receiver.
    Its altitude along the route's length and along the drive's odometer can part by more
    than the accuracies (before: refused, exit 2, at km 11.65 / 7.08); the lookahead run goes
    on over it (exit 0, a result) with one ``route_check:`` line about the file."""
    from hev_ecms_ros.cli import main

    log = Path("test/data/drives/genivi_geko_regensburg.nmea")
    bag = tmp_path / "reg"
    assert main(["import", str(log), "--out", str(bag)]) == 0
    route = _own_track_gpx(log, tmp_path / "reg.gpx", times)
    capsys.readouterr()
    argv = ["simulate", "--cycle", str(bag / "reg.csv"), "--strategy", "lookahead"]
    assert main([*argv, "--route", str(route)]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    fuel = [x for x in lines if x.startswith("fuel_l_per_100km: ")]
    assert len(fuel) == 1 and float(fuel[0].split(": ")[1]) > 0, lines
    assert f"route_preview: {route}" in lines
    checks = [x for x in lines if x.startswith("route_check: ")]
    assert len(checks) == 1, lines
    assert checks[0].startswith(
        (
            "route_check: the preview follows the road driven (within ",
            f"route_check: {route}: may not be the road driven (the road of reg): at km ",
        )
    ), checks
    assert "Traceback" not in captured.err


@pytest.mark.parametrize(
    ("log", "name"),
    [("genivi_geko_regensburg", "reg"), ("genivi_munich_petuelring", "mun")],
)
def test_a_bags_own_recorded_track_as_its_route_follows_its_road(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], log: str, name: str
) -> None:
    """A drive of test/data/drives imported, and its own fixes written as a GPX track (with
    times: a recorded track) as the ``--route`` of a lookahead run on the bag: the bag's fixes
    placed on the route's line (each on its own point) compare the drive's altitudes with the
    route's where the drive is, and the route follows the road driven. Before, along the
    drive's odometer, both warned (Munich's fixes run 13 % farther than its speeds integrate:
    up to 86.8 m apart; Regensburg 31.0 m at km 7.00, more than the 30.7 m there)."""
    from hev_ecms_ros.cli import main

    bag = tmp_path / name
    assert main(["import", f"test/data/drives/{log}.nmea", "--out", str(bag)]) == 0
    route = _own_track_gpx(Path(f"test/data/drives/{log}.nmea"), tmp_path / f"{name}.gpx", True)
    capsys.readouterr()
    argv = ["simulate", "--cycle", str(bag), "--strategy", "lookahead", "--horizon", "900"]
    assert main([*argv, "--route", str(route)]) == 0
    checks = [x for x in capsys.readouterr().out.splitlines() if x.startswith("route_check:")]
    assert len(checks) == 1 and checks[0].startswith(
        "route_check: the preview follows the road driven (within "
    ), checks
    assert "; the drive within 0.0 m of the route's line)" in checks[0], checks


def test_a_profile_csv_that_starts_past_0_is_taken_from_its_first_row(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Distances are places along a road: a profile whose first row is at 5000 m (a stretch
    cut from a longer profile) starts the drive at that row, its distances taken from there
    (before: refused, "the first distance must be 0"); simulate says so, and the drive on
    that road passes the road check."""
    from hev_ecms_ros.cli import main

    later = _write(tmp_path, "later.csv", "distance_m,altitude_m\n5000,300\n8000,150\n")
    r = read_route_file(later)
    assert r.distance.tolist() == [0.0, 3000.0] and r.altitude.tolist() == [300.0, 150.0]
    assert r.origin_m == 5000.0 and read_route_file(_write(tmp_path, "g.csv", GOOD)).origin_m == 0
    km = read_route_file(_write(tmp_path, "km.csv", "distance_km,altitude_m\n2.5,10\n2.6,11\n"))
    np.testing.assert_allclose(km.distance, [0.0, 100.0], rtol=0, atol=1e-9)
    assert km.origin_m == 2500.0
    trip = _wltc_trip(tmp_path)
    argv = ["simulate", "--cycle", str(trip), "--strategy", "lookahead-oracle", "--horizon", "120"]
    assert main([*argv, "--route", str(later)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert (
        "route_start: the drive starts at the file's first row, distance 5000 m; the file's "
        "distances are taken from there"
    ) in lines, lines


def _parallel_route(tmp_path: Path, name: str, north_m: float) -> Path:
    """A planned route (GPX <rte>, level at 0 m) east along the parallel of the shipped
    bags' origin (bag.gnss: they drive east from it, altitude 0 m), ``north_m`` north of it,
    points every 100 m for 5 km."""
    from hev_ecms_ros.bag.gnss import ORIGIN_LAT_DEG, ORIGIN_LON_DEG, prime_vertical_radius

    e2 = (1 / 298.257223563) * (2 - 1 / 298.257223563)
    sin = math.sin(math.radians(ORIGIN_LAT_DEG))
    meridian = 6378137.0 * (1 - e2) / (1 - e2 * sin * sin) ** 1.5
    lat = ORIGIN_LAT_DEG + math.degrees(north_m / meridian)
    parallel = prime_vertical_radius(ORIGIN_LAT_DEG) * math.cos(math.radians(ORIGIN_LAT_DEG))
    points = "".join(
        f'<rtept lat="{lat!r}" lon="{ORIGIN_LON_DEG + math.degrees(100.0 * k / parallel)!r}">'
        "<ele>0</ele></rtept>"
        for k in range(51)
    )
    return _write(tmp_path, name, _gpx(points, "rte"))


def test_a_route_beside_the_road_of_a_bag_warns_by_its_places(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """bags/jn1015 (level, east along its origin's parallel): a level route along that
    parallel follows it, the same route 100 m north (another road, the same altitude) warns
    by the fixes' places, in one line (the altitudes alone cannot tell them apart); both run."""
    from hev_ecms_ros.cli import main

    argv = ["simulate", "--cycle", "bags/jn1015", "--strategy", "lookahead-oracle"]
    argv += ["--horizon", "120", "--route"]

    def check(route: Path) -> str:
        assert main([*argv, str(route)]) == 0
        found = [x for x in capsys.readouterr().out.splitlines() if x.startswith("route_check:")]
        assert len(found) == 1, found
        return found[0]

    on = check(_parallel_route(tmp_path, "on.gpx", 0.0))
    assert on.startswith("route_check: the preview follows the road driven (within "), on
    assert "of the route's line)" in on, on
    north = _parallel_route(tmp_path, "north.gpx", 100.0)
    line = check(north)
    assert line.startswith(
        f"route_check: {north}: may not be the road driven (the road of jn1015): at km 0.00 "
        "the drive is 100.0 m off"
    ), line
    assert "2 x horizontal_accuracy_m 9 m" in line


@pytest.mark.parametrize(
    "log", ["genivi_munich_petuelring", "genivi_geko_regensburg", "genivi_z205_chablais"]
)
def test_a_drives_own_recorded_track_is_no_longer_than_a_road_along_its_fixes(
    tmp_path: Path, log: str
) -> None:
    """A drive of test/data/drives (its receiver's heights) as a recorded track: its length
    along the road is at most its fixes' horizontal path (their geodesics: keeping a standing
    car's fixes as one place only shortens it) stretched by the steepest road, sqrt(1 + g²) at
    config/gnss.yaml max_grade_pct (no road along those places is steeper). Before, Munich's
    altitude noise (a receiver settling from -658 m, steps of 60 m while standing) made its
    7.68 km of geodesics 8.88 km of road, 8 % past that bound, against 6.77 km of its
    odometer; now 7.54 km."""
    from hev_ecms_ros.core.geodesy import geodesic
    from hev_ecms_ros.gnsslog.readers import read_nmea

    path = Path(f"test/data/drives/{log}.nmea")
    route = read_route_file(_own_track_gpx(path, tmp_path / f"{log}.gpx", True))
    tr = read_nmea(path)
    ok = np.isfinite(tr.lat_deg) & np.isfinite(tr.height_m)
    lat, lon = tr.lat_deg[ok], tr.lon_deg[ok]
    horizontal = float(np.sum(geodesic(lat[:-1], lon[:-1], lat[1:], lon[1:])[1]))
    stretch = math.hypot(1.0, load_grade_params().max_grade)
    length = float(route.distance[-1])
    assert length <= horizontal * stretch, (length, horizontal)


def _gauss_markov(rng: np.random.Generator, n: int, sigma: float, tau_s: float) -> np.ndarray:
    """A first-order Gauss-Markov error of ``sigma`` (standard deviation) and correlation time
    ``tau_s`` sampled every second."""
    rho = math.exp(-1.0 / tau_s)
    e = np.empty(n)
    e[0] = rng.normal(0.0, sigma)
    for k in range(1, n):
        e[k] = rho * e[k - 1] + math.sqrt(1.0 - rho * rho) * sigma * rng.normal()
    return e


@dataclass(frozen=True)
class _RecordedRoad:
    """A straight road north at 45° N, 3 km at 5 % then 3 km level, driven at 15 m/s with a
    120 s stop between (1 Hz): its true altitude per fix and its length along the road."""

    north_m: np.ndarray
    altitude_m: np.ndarray
    length_m: float


def _recorded_road() -> _RecordedRoad:
    from hev_ecms_ros.core.geodesy import geodesic

    v = np.concatenate([np.full(200, 15.0), np.zeros(120), np.full(200, 15.0)])
    north = np.concatenate([[0.0], np.cumsum(v[:-1])])
    h = 500.0 + 0.05 * np.minimum(north, 3000.0)
    n = north.size
    lat_true = 45.0 + north / DX * 0.001
    _, dx = geodesic(lat_true[:-1], np.full(n - 1, 7.0), lat_true[1:], np.full(n - 1, 7.0))
    return _RecordedRoad(north, h, float(np.sum(np.hypot(dx, np.diff(h)))))


def _recorded_road_gpx(tmp_path: Path, road: _RecordedRoad, seed: int, altitude_noise: str) -> Path:
    """The road recorded by a receiver within config/gnss.yaml's accuracies (95 %: sigma =
    horizontal_accuracy_m / 2.448 per axis, the 2-D radius; altitude_accuracy_m / 1.96): its
    positions off by a first-order Gauss-Markov error of 60 s correlation time, its altitudes
    by such an error or by white noise ("gauss-markov" / "white"), and 60 m high for 10 s while
    standing; seeded. A GPX track with times."""
    from hev_ecms_ros.core.cycles.road_check import road_tolerance

    tol = road_tolerance()
    n = road.north_m.size
    sigma_h = tol.horizontal_m / math.sqrt(-2.0 * math.log(0.05))
    sigma_v = tol.vertical_m / 1.96
    east_m = DX * math.cos(math.radians(45.0)) / 0.001  # m per degree of longitude, nearly
    rng = np.random.default_rng(seed)
    y = road.north_m + _gauss_markov(rng, n, sigma_h, 60.0)
    x = _gauss_markov(rng, n, sigma_h, 60.0)
    alt = road.altitude_m + (
        _gauss_markov(rng, n, sigma_v, 60.0)
        if altitude_noise == "gauss-markov"
        else rng.normal(0.0, sigma_v, n)
    )
    alt[250:260] += 60.0
    points = "".join(
        f'<trkpt lat="{45.0 + float(b) / DX * 0.001!r}" lon="{7.0 + float(a) / east_m!r}">'
        f"<ele>{z:.2f}</ele><time>2020-09-13T12:{k // 60:02d}:{k % 60:02d}Z</time></trkpt>"
        for k, (a, b, z) in enumerate(zip(x, y, alt, strict=True))
    )
    return _write(tmp_path, f"{seed}.gpx", _gpx(points))


@pytest.mark.parametrize("altitude_noise", ["gauss-markov", "white"])
def test_a_recorded_straight_road_with_a_receivers_noise_keeps_its_length(
    tmp_path: Path, altitude_noise: str
) -> None:
    """A straight road north at 45° N, 3 km at 5 % then 3 km level, driven at 15 m/s with a
    120 s stop between, recorded at 1 Hz by a receiver within config/gnss.yaml's accuracies
    (95 %: sigma = horizontal_accuracy_m / 2.448 per axis, the 2-D radius; altitude_accuracy_m
    / 1.96): its positions off by a first-order Gauss-Markov error of 60 s correlation time
    (config/gnss_import.yaml cites D. L. Wilson: a receiver's horizontal errors correlate over
    about a minute), its altitudes off by such an error or by white noise (every fix apart:
    the worst for a stretch from grades), and 60 m high for 10 s while standing. Seeded, five
    tracks each. The length along the road of the true road is kept within 4 x
    horizontal_accuracy_m (the first and the last place each within one of the truth, and the
    stop's place left and rejoined within one each) + the stretch of the altitude accuracy's
    grade error over grade_window_m, 2 x altitude_accuracy_m / grade_window_m (0.08 %).
    Before: 122-201 m long (Gauss-Markov), refused as not a road (white: fewer than half the
    points, the standing ones among them, within a road's grade)."""
    from hev_ecms_ros.core.cycles.road_check import road_tolerance

    tol, grade = road_tolerance(), load_grade_params()
    road = _recorded_road()
    bound = 4.0 * tol.horizontal_m + road.length_m * (
        math.hypot(1.0, 2.0 * tol.vertical_m / grade.window_m) - 1.0
    )
    for seed in range(5):
        r = read_route_file(_recorded_road_gpx(tmp_path, road, seed, altitude_noise))
        length = float(r.distance[-1])
        assert abs(length - road.length_m) <= bound, (seed, length, road.length_m)


def test_a_planned_route_of_close_points_keeps_its_length(tmp_path: Path) -> None:
    """A planned route (no times: a digital elevation model's altitudes) of points 5 m apart,
    closer than a recorded track's standing rule (horizontal_accuracy_m), over a hill 100 m up
    at 10 % and 100 m down: its length is the by-hand sqrt(Δx² + Δh²) of its 20 m runs, not
    that of one recorded track's (whose stretch is taken over grade_window_m: the hill's 1 m
    of stretch, 0.5 %, then read as level). As before."""
    k = np.arange(41)
    rise = np.minimum(k, 40 - k) * 0.5  # 10 % of 5 m per point, up then down
    pts = "".join(
        f'<rtept lat="{45.0 + 0.001 * 5.0 * i / DX!r}" lon="7.0"><ele>{z!r}</ele></rtept>'
        for i, z in zip(k.tolist(), rise.tolist(), strict=True)
    )
    r = read_route_file(_write(tmp_path, "hill.gpx", _gpx(pts, "rte")))
    np.testing.assert_allclose(r.distance[-1], 40 * math.hypot(5.0, 0.5), rtol=0, atol=1e-3)


def test_a_recorded_track_of_a_standing_car_is_refused_as_one_place(tmp_path: Path) -> None:
    """A recorded track whose fixes all jitter within horizontal_accuracy_m (9 m) of the first
    (a car standing, its receiver on) is one place, not a road: a one-line error naming the
    file, the first fix and the rule (before: a road of the jitter's 4 x 4.4 m)."""
    pts = [(45.0 + 4e-5 * (k % 2), 7.0, 100, "") for k in range(5)]  # 4.4 m north and back
    with pytest.raises(ValueError) as exc:
        read_route_file(_write(tmp_path, "stand.gpx", _recorded(pts)))
    msg = str(exc.value)
    assert msg == (
        f"{tmp_path / 'stand.gpx'}: every fix is within horizontal_accuracy_m 9 m "
        "(config/gnss.yaml) of trackpoint 1: one place (a car standing), no road; a route "
        "needs 2 or more places"
    ), msg


@pytest.mark.parametrize("altitude_noise", ["gauss-markov", "white"])
def test_a_recorded_tracks_receiver_noise_is_not_a_climb_the_plan_prices(
    tmp_path: Path, altitude_noise: str
) -> None:
    """The recorded straight road of the test above (3 km at 5 %, then 3 km level, a 120 s
    stop between, positions and altitudes off by a receiver's errors at config/gnss.yaml's
    accuracies, 60 m high for 10 s while standing; five seeded tracks each): the grade the
    look-ahead plan reads from its preview is the road's as the history node reads a drive's
    (grade_window_m), so a level road reads level and the 5 % climb 5 %, within what errors
    of one altitude accuracy can tilt a least-squares line over that window, 3 x
    altitude_accuracy_m / grade_window_m (5.9 %: the errors +a and -a on the two halves of
    the window), once the window past a change of grade has filled. Before, the plan read
    every fix's altitude error as climbs and descents: up to 35 % (white) and 27 %
    (Gauss-Markov) on the level road. The road check compares the altitudes measured."""
    from hev_ecms_ros.core.cycles.road_check import road_tolerance

    tol, grade = road_tolerance(), load_grade_params()
    road = _recorded_road()
    bound = 3.0 * tol.vertical_m / grade.window_m
    worst = {"climb": 0.0, "level": 0.0}
    reads = []
    for seed in range(5):
        r = read_route_file(_recorded_road_gpx(tmp_path, road, seed, altitude_noise))
        s = r.distance[:-1]
        g = np.diff(r.altitude) / np.diff(r.distance)
        climb = (s >= grade.window_m) & (s < 3000.0)
        level = s >= 3000.0 + grade.window_m
        worst["climb"] = max(worst["climb"], float(np.max(np.abs(g[climb] - 0.05))))
        worst["level"] = max(worst["level"], float(np.max(np.abs(g[level]))))
        reads.append(r)
    assert worst["climb"] <= bound and worst["level"] <= bound, (worst, bound)
    # the road check's altitudes are the fixes' own (the 5 % climb's 150 m, errors and all)
    assert all(r.measured is not None and r.as_measured.altitude.max() > 630.0 for r in reads)


def test_a_planned_routes_altitudes_are_the_plans_as_they_are(tmp_path: Path) -> None:
    """A planned route (no times: a digital elevation model's altitudes) is no receiver's:
    the plan reads its altitudes as they are, a 10 % hill as 10 % from its first metre (a
    receiver's road reads level until grade_window_m has been driven), and it has no measured
    altitudes apart from them."""
    k = np.arange(41)
    rise = np.minimum(k, 40 - k) * 5.0  # 10 % of 50 m per point, up then down
    pts = "".join(
        f'<rtept lat="{45.0 + 0.001 * 50.0 * i / DX!r}" lon="7.0"><ele>{z!r}</ele></rtept>'
        for i, z in zip(k.tolist(), rise.tolist(), strict=True)
    )
    r = read_route_file(_write(tmp_path, "hill.gpx", _gpx(pts, "rte")))
    assert r.measured is None and r.as_measured is r
    np.testing.assert_allclose(r.altitude, rise, rtol=0, atol=1e-12)
