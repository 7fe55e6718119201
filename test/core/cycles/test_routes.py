"""Hilly routes (core.cycles.routes): the shipped profiles against figures computed here from
the files with plain Python, the scenarios' altitude against the profile, bad files, and a
simulate run on each route.

The profiles are config/routes/*.csv (sources and licences in their headers and in
config/routes/README.md: MIT-licensed GPX files of mshroyer/coursepointer and mmllr/GPXKit).
"""

from __future__ import annotations

import csv
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.core.cycles import routes
from hev_ecms_ros.core.cycles.grade import load_grade_params
from hev_ecms_ros.core.cycles.roads import observed

REPO = Path(__file__).resolve().parents[3]
FILES = {
    "pass": "pass_santa_cruz_mountains.csv",
    "descent": "descent_sa_calobra.csv",
    "rolling": "rolling_ragbrai_iowa.csv",
}
# Hand check: figures of each shipped file computed with awk (a third implementation beside
# this file's loop and core.cycles.routes.profile_stats): points, length, start, end, min,
# max altitude, total ascent, total descent (m), steepest rise and fall between points (-).
HAND = {
    "pass": (2414, 48314.7, 93.02, 102.18, 93.02, 810.54, 1060.45, 1051.29, 0.1327, -0.1169),
    "descent": (1005, 20132.2, 718.21, 718.21, 39.38, 718.21, 678.83, 678.83, 0.1381, -0.1381),
    "rolling": (2501, 50014.5, 345.18, 291.91, 253.11, 345.24, 383.52, 436.79, 0.0891, -0.1144),
}


def _read(name: str) -> tuple[list[float], list[float]]:
    """The file's rows with the csv module (independent of routes.read_profile)."""
    s: list[float] = []
    h: list[float] = []
    with (REPO / "config" / "routes" / FILES[name]).open(encoding="utf-8") as f:
        for row in csv.reader(line for line in f if not line.startswith("#")):
            if row[0] == "distance_m":
                continue
            s.append(float(row[0]))
            h.append(float(row[1]))
    return s, h


def _swings(h: list[float], threshold: float) -> list[float]:
    """Altitude differences between successive turning points that differ by >= threshold."""
    turns = [h[0]]
    hi = lo = h[0]
    direction = 0
    for x in h:
        hi, lo = max(hi, x), min(lo, x)
        if direction >= 0 and hi - x >= threshold:
            turns.append(hi)
            direction, lo = -1, x
        elif direction <= 0 and x - lo >= threshold:
            turns.append(lo)
            direction, hi = 1, x
    turns.append(h[-1])
    return [b - a for a, b in itertools.pairwise(turns) if b != a]


def test_route_names_are_the_configured_routes_and_the_bag_and_cli_lists() -> None:
    from hev_ecms_ros.bag.gnss import ROUTE_ROADS
    from hev_ecms_ros.commands.options import ROADS
    from hev_ecms_ros.core.config import load_yaml

    assert tuple(load_yaml("routes")["routes"]) == routes.ROUTE_NAMES == ROUTE_ROADS
    assert ROADS[2:] == routes.ROUTE_NAMES


@pytest.mark.parametrize("name", routes.ROUTE_NAMES)
def test_profile_figures_match_the_hand_check(name: str) -> None:
    s, h = _read(name)
    n, length, start, end, lo, hi, ascent, descent, gmax, gmin = HAND[name]
    rises = [b - a for a, b in itertools.pairwise(h)]
    grades = [d / (b - a) for d, a, b in zip(rises, s, s[1:], strict=False)]
    assert len(s) == n and s[0] == 0.0
    assert s[-1] == pytest.approx(length, abs=0.05)
    assert (h[0], h[-1], min(h), max(h)) == pytest.approx((start, end, lo, hi), abs=0.005)
    assert sum(d for d in rises if d > 0) == pytest.approx(ascent, abs=0.01)
    assert -sum(d for d in rises if d < 0) == pytest.approx(descent, abs=0.01)
    assert (max(grades), min(grades)) == pytest.approx((gmax, gmin), abs=5e-5)
    route = routes.load_route(name)
    st = routes.profile_stats(route.distance, route.altitude)
    assert (st.ascent_m, st.descent_m) == pytest.approx((ascent, descent), abs=0.01)
    assert (st.max_grade, st.min_grade) == pytest.approx((gmax, gmin), abs=5e-5)
    # a road a car drives: no stretch of 100 m steeper than 15 %
    for a in np.arange(0.0, s[-1] - 100.0, 10.0):
        rise = np.interp(a + 100.0, s, h) - np.interp(a, s, h)
        assert abs(rise) <= 15.0, (name, a, rise)


def test_the_routes_are_what_they_are_named() -> None:
    # pass: climbed >= 400 m from the start to its top, then descended >= 400 m to the end
    s, h = _read("pass")
    top = h.index(max(h))
    assert max(h) - h[0] >= 400 and max(h) - h[-1] >= 400 and 0.4 < s[top] / s[-1] < 0.9
    # descent: the first swing of >= 20 m goes down >= 400 m, from the start
    _, h = _read("descent")
    swings = _swings(h, 20.0)
    assert h[0] == max(h) and swings[0] <= -400 and swings[1] >= 400
    # rolling: at least 4 swings of 50-150 m and none larger
    _, h = _read("rolling")
    swings = _swings(h, 20.0)
    assert sum(50 <= abs(d) <= 150 for d in swings) >= 4
    assert max(abs(d) for d in swings) <= 150 and max(h) - min(h) <= 150


@pytest.mark.parametrize("name", routes.ROUTE_NAMES)
@pytest.mark.parametrize("number", [1, 2])
def test_scenario_altitude_at_distance_is_the_profile(name: str, number: int) -> None:
    from hev_ecms_ros.core.scenario import scenario_cycle

    c = scenario_cycle(number, road=name)
    assert c.name == f"scenario{number}@{name}"
    s_file, h_file = _read(name)
    dist = np.concatenate([[0.0], np.cumsum(c.speed[1:]) * c.dt])
    length = s_file[-1]
    if name == "descent":  # out-and-back, driven again past its end (past_end: repeat)
        assert dist[-1] > length
        on = np.mod(dist, length)
    else:  # past_end: hold; the scenarios end before the route does
        assert dist[-1] < length
        on = dist
    expected = np.interp(on, s_file, h_file)
    np.testing.assert_allclose(c.altitude, expected, rtol=0, atol=1e-9)
    # What the onboard history derives from that altitude (a least-squares line over the
    # grade window behind the vehicle) is a positively weighted mean of the pairwise slopes of
    # the window's points, so once the window is full its grade lies within the range of the
    # road's grades over that stretch (and the window spans at most one sample step more).
    window = load_grade_params().window_m
    grade_obs = np.tan(observed(c).slope)
    grade_road = np.tan(c.slope)
    moving = np.concatenate([[False], np.diff(dist) > 1e-9])
    step = float(np.max(np.diff(dist)))
    checked = 0
    for k in np.flatnonzero(moving & (dist >= dist[np.argmax(moving)] + window + step)):
        behind = moving & (dist > dist[k] - window - step) & (dist <= dist[k])
        lo, hi = grade_road[behind].min(), grade_road[behind].max()
        assert lo - 1e-9 <= grade_obs[k] <= hi + 1e-9, (k, lo, grade_obs[k], hi)
        checked += 1
    assert checked > 0.5 * c.n_samples


def test_past_the_end_held_or_repeated() -> None:
    held = routes.load_route("pass")
    far = held.length + np.array([0.0, 1.0, 5000.0])
    np.testing.assert_array_equal(held.altitude_at(far), np.full(3, held.altitude[-1]))
    np.testing.assert_array_equal(held.grade_at(far[1:]), 0.0)
    rep = routes.load_route("descent")
    s = np.array([0.0, 1234.5, 9000.0])
    np.testing.assert_allclose(rep.altitude_at(s + rep.length), rep.altitude_at(s), atol=1e-9)
    with pytest.raises(ValueError, match="negative distance"):
        held.altitude_at(-1.0)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("distance_m,altitude_m\n0,10\n", "1 data row"),
        ("s,h\n0,10\n10,11\n", "line 1: header must be distance_m,altitude_m"),
        ("# c\ndistance_m,altitude_m\n5,10\n10,11\n", "line 3: the first distance must be 0"),
        ("distance_m,altitude_m\n0,10\n10,11\n10,12\n", "line 4: distance 10 m does not increase"),
        # 4 m up over 10 m along the road: rise/run 4 / sqrt(10² - 4²) = 43.6 %
        ("distance_m,altitude_m\n0,10\n10,14\n", "line 3: grade 43.6 % .* not a road"),
        ("distance_m,altitude_m\n0,10\n10,x\n", "line 3, column 2"),
        ("distance_m,altitude_m\n0,10\n10\n", "line 3: expected 2 values"),
    ],
)
def test_bad_profile_is_a_one_line_error_naming_file_and_line(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "r.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ValueError, match=message) as exc:
        routes.read_profile(path)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_a_profile_of_close_points_rounded_to_whole_metres(tmp_path: Path) -> None:
    """1 m up over 2 m (a DEM's whole metres on a 10 % road, points every 2 m) is the rounding,
    not a 57.7 % grade (rise/run: 1 / sqrt(2² - 1²)); 1.5 m over 2 m (113.4 %: 1.5 / sqrt(2² -
    1.5²)), or 4 m over 10 m (43.6 %), is steeper than a road."""
    path = tmp_path / "dem.csv"
    path.write_text("distance_m,altitude_m\n0,10\n2,10\n4,11\n6,11\n8,12\n", encoding="utf-8")
    s, h = routes.read_profile(path)
    assert s.tolist() == [0.0, 2.0, 4.0, 6.0, 8.0] and h.tolist() == [10.0, 10.0, 11.0, 11.0, 12.0]
    path.write_text("distance_m,altitude_m\n0,10\n2,11.5\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"line 3: grade 113\.4 %"):
        routes.read_profile(path)


def test_repeat_needs_a_route_back_at_its_start(tmp_path: Path) -> None:
    (tmp_path / "open.csv").write_text("distance_m,altitude_m\n0,10\n100,12\n", encoding="utf-8")
    entry = "file: open.csv\n    title: t\n    source: s\n    licence: l\n    past_end: repeat\n"
    (tmp_path / "routes.yaml").write_text(f"routes:\n  x:\n    {entry}", encoding="utf-8")
    with pytest.raises(ValueError, match=r"routes\.routes\.x\.past_end: repeat needs"):
        routes.load_route("x", tmp_path / "routes.yaml")
    with pytest.raises(ValueError, match="unknown route 'y'"):
        routes.load_route("y", tmp_path / "routes.yaml")


@pytest.mark.parametrize("name", routes.ROUTE_NAMES)
def test_simulate_on_each_route_exits_0(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    from hev_ecms_ros.cli import main

    assert main(["simulate", "--scenario", "1", "--road", name, "--strategy", "predictive"]) == 0
    out = capsys.readouterr().out
    keys = dict(line.split(": ", 1) for line in out.splitlines() if ": " in line[:40])
    assert keys["road"] == name and keys["cycle"] == f"scenario1@{name}"
    assert math.isfinite(float(keys["fuel_l_per_100km"]))
    assert math.isfinite(float(keys["terminal_soc_pct"]))


@pytest.mark.parametrize("name", routes.ROUTE_NAMES)
def test_route_bags_carry_the_route_altitude(name: str) -> None:
    """Read by the independent rosbags library: bags/scenario1_<route> is the scenario on the
    route (its /gnss/fix altitude is the scenario cycle's, sample for sample)."""
    from rosbags import highlevel

    from hev_ecms_ros.bag.gnss import scenario_bag_name
    from hev_ecms_ros.core.scenario import scenario_cycle

    assert scenario_bag_name(1, name) == f"scenario1_{name}"
    with highlevel.AnyReader([REPO / "bags" / f"scenario1_{name}"]) as reader:
        conns = [c for c in reader.connections if c.topic == "/gnss/fix"]
        alts = [
            reader.deserialize(raw, c.msgtype).altitude
            for c, _, raw in reader.messages(connections=conns)
        ]
    np.testing.assert_array_equal(alts, scenario_cycle(1, road=name).altitude)


def test_flat_and_a_route_exclude_each_other(capsys: pytest.CaptureFixture[str]) -> None:
    from hev_ecms_ros.cli import main

    argv = ["simulate", "--scenario", "1", "--flat", "--road", "pass", "--strategy", "aecms"]
    assert main(argv) == 2
    assert "--flat and --road pass exclude each other" in capsys.readouterr().err


def test_the_road_of_a_receiver_settling_after_a_cold_start() -> None:
    """A receiver's first altitudes far from the road (-600 m, -100 m, then the road at 500 m
    rising 0.5 m per 10 m): the chain from the last point back keeps the road from 500 m on
    (more points than the chain from the first one, which would climb 30 % for 3.7 km), and
    the road starts level at 500 m from distance 0."""
    s = np.arange(0.0, 100.0, 10.0)
    h = np.concatenate(([-600.0, -100.0], 500.0 + 0.05 * (s[2:] - 20.0)))
    rs, rh = routes.road_profile(s, h)
    assert rs.tolist() == [0.0, *s[2:].tolist()]
    np.testing.assert_allclose(rh, [500.0, *(500.0 + 0.05 * (s[2:] - 20.0)).tolist()])
    # a road without such points is kept whole; a spike in the middle goes
    spike = 500.0 + 0.05 * s
    spike[5] += 40.0
    rs, rh = routes.road_profile(s, spike)
    assert rs.tolist() == np.delete(s, 5).tolist()
    assert rh.tolist() == np.delete(spike, 5).tolist()
