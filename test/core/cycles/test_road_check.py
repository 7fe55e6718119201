"""``cycles.road_check.compare_with_road``: a route preview against the road driven (a warning where
they part, never an error)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hev_ecms_ros.commands import cycle_input
from hev_ecms_ros.commands.route_input import read_route_file
from hev_ecms_ros.core.cycles.preview import Positions, RoutePreview
from hev_ecms_ros.core.cycles.road_check import (
    compare_roads,
    compare_with_road,
    match_to_route,
    off_the_route,
    road_tolerance,
)

FILES = {
    "pass": "config/routes/pass_santa_cruz_mountains.csv",
    "descent": "config/routes/descent_sa_calobra.csv",
    "rolling": "config/routes/rolling_ragbrai_iowa.csv",
}


def test_the_tolerance_is_the_configured_accuracies() -> None:
    """config/gnss.yaml: altitude_accuracy_m 15, horizontal_accuracy_m 9: two altitudes of one
    road differ by up to 2 x 15 = 30 m on the level, 30 + 2 x 9 x 0.1 = 31.8 m on a 10 % road
    (dh/ds 0.1)."""
    tol = road_tolerance()
    assert (tol.vertical_m, tol.horizontal_m) == (15.0, 9.0)
    np.testing.assert_allclose(tol.at([0.0, 0.1, -0.1]), [30.0, 31.8, 31.8], rtol=0, atol=1e-12)


def _flat(length: float) -> RoutePreview:
    return RoutePreview("flat", np.array([0.0, length]), np.array([0.0, 0.0]))


@pytest.mark.parametrize(("bump_m", "parts"), [(29.0, False), (31.0, True)])
def test_a_datum_offset_is_aligned_and_a_bump_beyond_the_tolerance_parts(
    bump_m: float, parts: bool
) -> None:
    """A preview 40 m above a level 5000 m road everywhere (another datum) with a plateau
    ``bump_m`` higher from 2010 to 2500 m (10 m ramps on each side): the median difference is
    the 40 m (the plateau is a tenth of the road), the plateau is ``bump_m`` off the road
    where the grade is 0, beyond the 30 m tolerance at 31 m (a warning naming where), within
    it at 29 m (the line says it follows the road, by how much)."""
    s = np.array([0.0, 2000.0, 2010.0, 2500.0, 2510.0, 5000.0])
    h = 40.0 + np.array([0.0, 0.0, bump_m, bump_m, 0.0, 0.0])
    preview = RoutePreview("bump.csv", s, h)
    c = compare_roads(preview, _flat(5000.0))
    assert c.offset_m == pytest.approx(40.0)
    assert c.worst_m == pytest.approx(bump_m)
    check = compare_with_road(preview, _flat(5000.0))
    if not parts:
        assert c.parted_at_m is None and check.warning is None
        assert check.line == (
            "route_check: the preview follows the road driven (within 29.0 m over 5.00 km)"
        )
        return
    assert c.parted_at_m is not None and 2010.0 <= c.parted_at_m < 2010.0 + 9.0
    msg = check.warning
    assert msg is not None and check.line == f"route_check: {msg}"
    assert msg.startswith("bump.csv: may not be the road driven (flat): at km 2.01 the preview is ")
    assert "31.0 m above it" in msg and "more than the 30.0 m" in msg
    assert "altitude_accuracy_m 15 m" in msg and "horizontal_accuracy_m 9 m" in msg
    assert "aligned by their median difference +40.0 m" in msg and "\n" not in msg
    assert "a preview of another road, or distances that run apart from the drive's odometer" in msg


def test_a_flat_standard_cycle_is_not_the_sa_calobra_descent() -> None:
    """NEDC without altitude (a level road) against the descent's profile: parts at its
    start (718 m, the top of 679 m of descent over the 11.01 km NEDC travels)."""
    nedc = cycle_input.standard_input("nedc", "flat").cycle
    check = compare_with_road(read_route_file(FILES["descent"]), RoutePreview.from_cycle(nedc))
    assert check.warning is not None
    assert check.warning.startswith(
        f"{FILES['descent']}: may not be the road driven (the road of nedc): at km 0.00"
    ), check.warning


@pytest.mark.parametrize("road", sorted(FILES))
def test_each_shipped_route_is_the_road_of_a_cycle_placed_on_it(road: str) -> None:
    """Scenario 1 and NEDC placed on a route (``--road``) drive that route's file: the file
    follows it (to 0.5 m, the interpolation of its 20 m points against the cycle's 1 s ones),
    and each other route's file warns."""
    for case in (cycle_input.scenario_input(1, road), cycle_input.standard_input("nedc", road)):
        driven = RoutePreview.from_cycle(case.cycle)
        check = compare_with_road(read_route_file(FILES[road]), driven)
        assert check.warning is None and check.altitude.worst_m < 0.5, (case.label, check)
        for other in sorted(set(FILES) - {road}):
            warning = compare_with_road(read_route_file(FILES[other]), driven).warning
            assert warning is not None and "may not be the road driven" in warning


# a meridian near 45 deg N and the WGS-84 radii there, for places worked by hand
LAT0, LON0 = 45.0, 7.0
E2 = (1 / 298.257223563) * (2 - 1 / 298.257223563)
N45 = 6378137.0 / math.sqrt(1 - E2 * math.sin(math.radians(LAT0)) ** 2)
M45 = 6378137.0 * (1 - E2) / (1 - E2 * math.sin(math.radians(LAT0)) ** 2) ** 1.5


def _north(m: float) -> float:
    """The latitude ``m`` metres north of LAT0 (to first order, exact enough for 1 km)."""
    return LAT0 + math.degrees(m / M45)


def _east(m: float) -> float:
    return LON0 + math.degrees(m / (N45 * math.cos(math.radians(LAT0))))


def test_a_drive_beside_the_route_is_off_it_by_its_distance_east() -> None:
    """A route north along a meridian (0 to 1000 m in two segments): a place 20 m east of its
    middle is 20 m off it, one 30 m north of its end 30 m off (the nearest point: the end)."""
    route = Positions(
        np.array([0.0, 500.0, 1000.0]),
        np.array([_north(0), _north(500), _north(1000)]),
        np.array([LON0, LON0, LON0]),
    )
    drive = Positions(
        np.array([0.0, 1.0]), np.array([LAT0, _north(1030)]), np.array([_east(20), LON0])
    )
    np.testing.assert_allclose(off_the_route(route, drive), [20.0, 30.0], rtol=1e-4)


@pytest.mark.parametrize(("east_m", "parts"), [(17.0, False), (19.0, True)])
def test_a_drive_more_than_two_horizontal_accuracies_off_the_route_warns(
    east_m: float, parts: bool
) -> None:
    """The same altitude (level) on both, a drive 1000 m north along the route whose second
    half runs ``east_m`` east of it: within 2 x 9 m at 17 m, a warning at 19 m, at the km where
    it leaves the line; without the route's places the altitude alone is judged (follows)."""
    s = np.linspace(0.0, 1000.0, 101)
    east = np.where(s > 500.0, east_m, 0.0)
    drive = Positions(s, np.array([_north(x) for x in s]), np.array([_east(e) for e in east]))
    route = Positions(
        np.array([0.0, 1000.0]), np.array([_north(0), _north(1000)]), np.array([LON0] * 2)
    )
    flat = _flat(1000.0)
    preview = RoutePreview("r.gpx", np.array([0.0, 1000.0]), np.zeros(2), path=route)
    alone = compare_with_road(
        RoutePreview("r.csv", np.array([0.0, 1000.0]), np.zeros(2)), flat, positions=drive
    )
    assert alone.warning is None and alone.places is None
    check = compare_with_road(preview, flat, positions=drive)
    assert check.places is not None
    assert check.places.worst_m == pytest.approx(east_m, rel=1e-3)
    if not parts:
        assert check.warning is None
        assert check.line == (
            "route_check: the preview follows the road driven (within 0.0 m over 1.00 km; "
            f"the drive within {east_m:.1f} m of the route's line)"
        )
        return
    msg = check.warning
    assert msg is not None
    assert msg.startswith(
        "r.gpx: may not be the road driven (flat): at km 0.51 the drive is 19.0 m off"
    )
    assert "more than 2 x horizontal_accuracy_m 9 m" in msg and "\n" not in msg
    assert "a route whose points cut across the road's bends" in msg


def _meridian(s: np.ndarray, east_m: float = 0.0) -> Positions:
    """Places ``s`` m north of LAT0 along the meridian (``east_m`` east of it), each at ``s``."""
    return Positions(s, np.array([_north(x) for x in s]), np.array([_east(east_m)] * s.size))


def test_a_drive_on_past_the_routes_end_is_not_off_its_line() -> None:
    """A drive 1000 m north whose odometer reads 3 % short (it says 970 m at the 1000 m place)
    on a route of 0 to 970 m: its last 30 m run on past the route's end along its line, which
    is past the end, not off it (the places check judges no place there); one 30 m east of the
    route's end instead is off it, as before."""
    route = _meridian(np.array([0.0, 970.0]))
    preview = RoutePreview("r.gpx", np.array([0.0, 970.0]), np.zeros(2), path=route)
    truth = np.linspace(0.0, 1000.0, 101)
    on = Positions(truth * 0.97, _meridian(truth).latitude_deg, _meridian(truth).longitude_deg)
    check = compare_with_road(preview, _flat(970.0), positions=on)
    assert check.warning is None
    assert check.places is not None and check.places.worst_m < 1.0
    beside = Positions(
        np.append(on.distance_m[:-1], 970.0),
        np.append(on.latitude_deg[:-1], _north(970.0)),
        np.append(on.longitude_deg[:-1], _east(30.0)),
    )
    check = compare_with_road(preview, _flat(970.0), positions=beside)
    assert check.places is not None and check.places.first_at_m == pytest.approx(970.0)
    assert check.places.first_off_m == pytest.approx(30.0, rel=1e-3)


def test_a_route_of_the_road_driven_the_other_way_warns() -> None:
    """The drive north along the meridian on a level road, the route's points the same places
    from north to south: every place on the line, and the warning says the drive runs the
    route the other way (at its km 0 it is at the route's km 1.00, so it also starts there);
    the route's way is no warning."""
    s = np.linspace(0.0, 1000.0, 101)
    drive = _meridian(s)
    north = _meridian(np.array([0.0, 500.0, 1000.0]))
    south = Positions(north.distance_m, north.latitude_deg[::-1], north.longitude_deg[::-1])
    for path, backwards in ((north, False), (south, True)):
        preview = RoutePreview("r.gpx", np.array([0.0, 1000.0]), np.zeros(2), path=path)
        check = compare_with_road(preview, _flat(1000.0), positions=drive)
        assert check.places is not None and check.places.first_at_m is None
        if not backwards:
            assert check.warning is None and check.places.backwards is None
            continue
        assert check.warning is not None
        assert (
            "the drive runs the route the other way (at km 0.00 it is at the route's km 1.00, "
            "at km 1.00 at the route's km 0.00)" in check.warning
        )
        assert "a route of the road driven in the other direction" in check.warning
        assert "the drive starts at the route's km 1.00" in check.warning


def _square(start: int) -> Positions:
    """The corners of a 250 m square north then east then south then west of LAT0, LON0,
    from its corner ``start`` round to it again (a closed loop, 1000 m), each at its distance."""
    corners = [(0.0, 0.0), (250.0, 0.0), (250.0, 250.0), (0.0, 250.0)]
    ring = [corners[(start + i) % 4] for i in range(5)]
    return Positions(
        np.arange(5) * 250.0,
        np.array([_north(n) for n, _ in ring]),
        np.array([_east(e) for _, e in ring]),
    )


def test_a_loop_route_that_starts_elsewhere_is_not_run_the_other_way() -> None:
    """One lap of the square from corner 0 (every 10 m) on the same loop as a route from
    corner 2: the drive runs the route's way all round but one jump (its end to its start), so
    it does not run it the other way; it starts at the route's km 0.50, more than 2 x 9 m from
    the route's start, which the warning says (a route's 0 is where the drive starts). The
    route from corner 0 is no warning."""
    s = np.linspace(0.0, 1000.0, 101)
    lap = _square(0)
    north = np.interp(s, lap.distance_m, [0.0, 250.0, 250.0, 0.0, 0.0])
    east = np.interp(s, lap.distance_m, [0.0, 0.0, 250.0, 250.0, 0.0])
    drive = Positions(s, np.array([_north(n) for n in north]), np.array([_east(e) for e in east]))
    for start, warns in ((0, False), (2, True)):
        preview = RoutePreview("r.gpx", np.array([0.0, 1000.0]), np.zeros(2), path=_square(start))
        check = compare_with_road(preview, _flat(1000.0), positions=drive)
        assert check.places is not None and check.places.backwards is None
        assert check.places.first_at_m is None
        if not warns:
            assert check.warning is None and check.places.starts_at_m is None
            continue
        assert check.places.starts_at_m == pytest.approx(500.0, abs=1e-6)
        assert check.warning is not None and (
            "the drive starts at the route's km 0.50, more than 2 x horizontal_accuracy_m 9 m "
            "from its start" in check.warning
        )
        assert "other way" not in check.warning


def test_a_drive_that_joins_the_route_later_says_where() -> None:
    """The drive north along the meridian from 0 to 1000 m, the route its stretch from 300 m:
    the drive's first places are off the route's line (short of its start) and the warning says
    where the drive is first on it (the first place within 2 x 9 m of the route's start, at
    km 0.29 of the drive, the route's km 0.00)."""
    s = np.linspace(0.0, 1000.0, 101)
    route = _meridian(np.array([300.0, 1000.0]))
    route = Positions(np.array([0.0, 700.0]), route.latitude_deg, route.longitude_deg)
    preview = RoutePreview("r.gpx", np.array([0.0, 700.0]), np.zeros(2), path=route)
    check = compare_with_road(preview, _flat(1000.0), positions=_meridian(s))
    assert check.places is not None and check.places.joins_at_m is not None
    assert check.places.joins_at_m == pytest.approx((290.0, 0.0), abs=1e-6)
    assert check.warning is not None
    assert check.warning.startswith(
        "r.gpx: may not be the road driven (flat): at km 0.00 the drive is 300.0 m off the "
        "route's line"
    )
    assert "; the drive is first on it at km 0.29, at the route's km 0.00" in check.warning
    assert "a route that starts elsewhere on the road" in check.warning


def _hill(x: np.ndarray) -> np.ndarray:
    """m, a 300 m hill over 5 km: up at 12 % to 2500 m, down at 12 % to 5000 m."""
    return np.interp(x, [0.0, 2500.0, 5000.0], [0.0, 300.0, 0.0])


def test_a_drive_whose_odometer_runs_short_follows_its_road_at_its_places() -> None:
    """A route north along the meridian over the 5 km hill (points every 100 m) and a drive
    on it whose fixes (every 10 m) are 5 m east of the line, each with the hill's altitude
    there, and whose odometer reads 13 % short (it says 4350 m at the route's end): placed
    by its fixes each is at its own distance along the route (to 1 cm) and the preview follows
    it (worst < 1 m, over the route's 5 km); along its odometer the hill is out of step (at
    the drive's 4350 m the preview is at 78 m, the drive at 0 m), which the drive without
    altitudes (the odometer comparison) warns of."""
    points = np.linspace(0.0, 5000.0, 51)
    preview = RoutePreview("r.gpx", points, _hill(points), path=_meridian(points))
    truth = np.linspace(0.0, 5000.0, 501)
    fixes = _meridian(truth, east_m=5.0)
    odometer = 0.87 * truth
    driven = RoutePreview("drive", odometer, _hill(truth))
    drive = Positions(odometer, fixes.latitude_deg, fixes.longitude_deg, _hill(truth))
    matched = match_to_route(preview.path, drive, 18.0)
    assert matched.on.all()
    np.testing.assert_allclose(matched.along_m, truth, rtol=0, atol=0.01)
    check = compare_with_road(preview, driven, positions=drive)
    assert check.warning is None, check.warning
    assert check.altitude.matched and check.altitude.worst_m < 1.0
    assert check.altitude.common_m == pytest.approx(5000.0)
    blind = Positions(odometer, fixes.latitude_deg, fixes.longitude_deg)
    odo = compare_with_road(preview, driven, positions=blind)
    assert not odo.altitude.matched and odo.warning is not None
    assert odo.altitude.worst_m > odo.altitude.tolerance_m
    assert "distances that run apart from the drive's odometer" in odo.warning


def test_a_stretch_the_drive_climbs_not_as_the_route_warns_at_its_places() -> None:
    """The same route and places, the drive's altitudes the hill's but level at 240 m from
    the route's 3000 m to 3500 m (a road on a viaduct where the route descends at 12 %), then
    down at 30 % back to the hill: compared at the drive's places the two part where the
    route is more than 30 + 2 x 9 x 0.12 = 32.16 m below (the median difference 0: they differ
    over a sixth of the route), at its km 3.27 (the first point of the 5 m grid past
    3268 m: 32.4 m), which the warning names with the drive's odometer km there (0.87 x
    3270 m)."""
    points = np.linspace(0.0, 5000.0, 51)
    preview = RoutePreview("r.gpx", points, _hill(points), path=_meridian(points))
    truth = np.linspace(0.0, 5000.0, 501)
    fixes = _meridian(truth)
    rejoin = 690.0 / 0.18  # 240 - 0.3 (x - 3500) = the hill's 600 - 0.12 x
    viaduct = np.interp(
        truth, [0, 2500, 3000, 3500, rejoin, 5000], [0, 300, 240, 240, 600 - 0.12 * rejoin, 0]
    )
    drive = Positions(0.87 * truth, fixes.latitude_deg, fixes.longitude_deg, viaduct)
    check = compare_with_road(preview, _flat(0.87 * 5000.0), positions=drive)
    c = check.altitude
    assert c.matched and c.offset_m == pytest.approx(0.0, abs=1e-9)
    assert c.worst_m == pytest.approx(60.0) and c.worst_route_m == pytest.approx(3500.0)
    assert c.parted_route_m == pytest.approx(3270.0)
    assert c.parted_at_m == pytest.approx(0.87 * 3270.0)
    assert c.parted_by_m == pytest.approx(-32.4) and c.tolerance_m == pytest.approx(32.16)
    assert check.warning is not None
    assert (
        "at km 2.84 (the route's km 3.27) the preview is 32.4 m below the drive's altitude"
        in check.warning
    ), check.warning
    assert "distances that run apart" not in check.warning


def test_an_out_and_back_route_is_matched_each_way_in_turn() -> None:
    """A route north 1000 m along the meridian and back south on the same line (2000 m: every
    place passed twice) over a 60 m hill at its far end, and a drive out and back on it, its
    odometer 10 % short: its place along the route runs from 0 to 2000 m with the drive (to
    1 cm; the nearest point of the whole line, the way out, for every place on the way back),
    and its own altitudes follow the preview; the way out only (a route of 1000 m) follows it
    too, up to its end."""
    north = np.linspace(0.0, 1000.0, 11)
    route_m = np.concatenate((north, 2000.0 - north[-2::-1]))
    there = np.concatenate((north, north[-2::-1]))
    height = 60.0 * there / 1000.0
    path = _meridian(there)
    path = Positions(route_m, path.latitude_deg, path.longitude_deg)
    preview = RoutePreview("r.gpx", route_m, height, path=path)
    truth = np.linspace(0.0, 2000.0, 201)
    out = np.where(truth <= 1000.0, truth, 2000.0 - truth)
    fixes = _meridian(out)
    drive = Positions(0.9 * truth, fixes.latitude_deg, fixes.longitude_deg, 60.0 * out / 1e3)
    matched = match_to_route(path, drive, 18.0)
    assert matched.on.all()
    np.testing.assert_allclose(matched.along_m, truth, rtol=0, atol=0.01)
    nearest = off_the_route(path, drive)
    assert np.all(nearest < 1e-6)  # each way is on the line: the way alone cannot tell them
    check = compare_with_road(preview, RoutePreview("d", 0.9 * truth, 0.06 * out), positions=drive)
    assert check.altitude.matched and check.altitude.worst_m < 1e-6
    assert check.warning is None or "other way" in check.warning


def test_a_standing_drives_jittering_fixes_hold_its_place() -> None:
    """A drive north along the meridian that stands at 500 m for 60 samples, its fixes
    jittering 5 m north and south about the place (numpy seed 1): its place along the route
    never goes back, stays within the jitter of 500 m while it stands, and is its own place
    again when it drives on."""
    rng = np.random.default_rng(1)
    truth = np.concatenate(
        (np.linspace(0.0, 500.0, 51), np.full(60, 500.0), np.linspace(510.0, 1000.0, 50))
    )
    jitter = np.zeros(truth.size)
    jitter[51:111] = rng.uniform(-5.0, 5.0, 60)
    fixes = _meridian(truth + jitter)
    drive = Positions(truth, fixes.latitude_deg, fixes.longitude_deg)
    matched = match_to_route(_meridian(np.array([0.0, 1000.0])), drive, 18.0)
    assert matched.on.all() and np.all(np.diff(matched.along_m) >= 0.0)
    assert np.all(np.abs(matched.along_m[51:111] - 500.0) <= 5.0)
    assert np.max(matched.along_m[51:111]) == pytest.approx(500.0 + np.max(jitter))
    np.testing.assert_allclose(matched.along_m[111:], truth[111:], rtol=0, atol=0.01)


def _lap_places(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m north, m east) of places ``s`` m round the 250 m square from its corner 0."""
    corners = np.arange(5) * 250.0
    return (
        np.interp(s % 1000.0, corners, [0.0, 250.0, 250.0, 0.0, 0.0]),
        np.interp(s % 1000.0, corners, [0.0, 0.0, 250.0, 250.0, 0.0]),
    )


def test_a_dropout_across_a_bend_and_a_detour_off_the_route_are_found_again() -> None:
    """Two laps of the 250 m square as the route (2000 m, every place twice): a drive of two
    laps (a place every 10 m) whose fixes drop out from 150 to 350 m (its places bridged
    straight across the corner at 250 m, up to 70.7 m off the line, their altitudes unknown)
    and that leaves the route at 1100 m for a 200 m detour 100 m west of it and back: the
    bridged places and the detour are not on the line, the drive's place along the route
    holds there, and each place after them is its own (to 1 cm, the second lap's, not the
    first's) and the comparison of altitudes (the route level, the drive's too) follows."""
    corners = np.arange(9) * 250.0
    n, e = _lap_places(corners)
    route = Positions(corners, np.array([_north(x) for x in n]), np.array([_east(x) for x in e]))
    preview = RoutePreview("r.gpx", corners, np.zeros(9), path=route)
    truth = np.linspace(0.0, 2000.0, 201)
    north, east = _lap_places(truth)
    gap = (truth > 150.0) & (truth < 350.0)
    north[gap] = np.interp(truth[gap], [150.0, 350.0], [150.0, 250.0])
    east[gap] = np.interp(truth[gap], [150.0, 350.0], [0.0, 100.0])
    away = (truth > 1100.0) & (truth < 1300.0)
    east[away] = -100.0  # the square's first side runs north along east 0: a road beside it
    height = np.where(gap, np.nan, 0.0)
    drive = Positions(
        truth, np.array([_north(x) for x in north]), np.array([_east(x) for x in east]), height
    )
    matched = match_to_route(route, drive, 18.0)
    off = ~matched.on
    assert off[away].all() and not off[~(gap | away)].any()
    assert np.all(np.diff(matched.along_m) >= 0.0)
    after = ~(gap | away)
    np.testing.assert_allclose(matched.along_m[after], truth[after], rtol=0, atol=0.01)
    np.testing.assert_allclose(matched.along_m[away], 1100.0, rtol=0, atol=0.01)
    check = compare_with_road(preview, _flat(2000.0), positions=drive)
    assert check.altitude.matched and check.altitude.worst_m == 0.0
