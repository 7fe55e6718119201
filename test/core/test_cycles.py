"""Standard cycles, composition, random roads, altitude <-> slope and statistics.

Expected values come from outside the code under test: the regulation figures quoted in issue 2
(UNECE GTR 15 for WLTC3b, UNECE R83 for NEDC, the 10-15 mode segment list), JRC's ``wltp``
package tables, and hand calculations written out below.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core import cycles as cy
from hev_ecms_ros.core.cycles import DriveCycle
from hev_ecms_ros.core.powertrain.vehicle import BodyParams

KMH = 1 / 3.6
DATA = Path(cy.__file__).parent / "data"

# A hand-made body (values of the paper's Table 1 order of magnitude; only used in formulas
# written out in the tests, so the exact numbers do not matter).
BODY = BodyParams(
    mass=1590.0,
    rolling_coefficient=0.009,
    drag_coefficient=0.32,
    frontal_area=2.2,
    air_density=1.2,
    gravity=9.81,
    wheel_radius=0.3,
)


def _csv_kmh(name: str) -> tuple[str, np.ndarray]:
    lines = (DATA / f"{name}.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("#")
    assert lines[1] == "time_s,speed_kmh"
    rows = np.array([[float(x) for x in line.split(",")] for line in lines[2:]])
    np.testing.assert_array_equal(rows[:, 0], np.arange(rows.shape[0]))
    return lines[0], rows[:, 1]


# --- published figures ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "samples", "duration", "km", "km_tol", "vmax_kmh", "vmean_kmh"),
    [
        ("wltc3b", 1801, 1800.0, 23.27, 0.01, 131.3, 46.5),
        ("nedc", 1181, 1180.0, 11.01, 0.02, 120.0, 33.6),
        ("jn1015", 661, 660.0, 4.16, 0.01, 70.0, 22.7),
    ],
)
def test_published_figures(name, samples, duration, km, km_tol, vmax_kmh, vmean_kmh):
    c = cy.standard_cycle(name)
    assert c.n_samples == samples
    assert c.time[0] == 0.0 and c.dt == 1.0
    assert c.duration == duration
    assert c.speed[0] == 0.0 and c.speed[-1] == 0.0
    assert np.all(c.slope == 0.0) and np.all(c.altitude == 0.0)
    assert abs(c.distance / 1000 - km) <= km_tol
    assert c.speed.max() / KMH == pytest.approx(vmax_kmh, abs=1e-9)
    stats = cy.cycle_statistics(c, BODY)
    assert stats.duration == duration
    # published means are rounded to 0.1 km/h
    assert abs(stats.mean_speed / KMH - vmean_kmh) < 0.05
    assert stats.max_speed / KMH == pytest.approx(vmax_kmh, abs=1e-9)


def test_wltc3b_checksum():
    # GTR 15 / wltp 'checksum': sum of the 1 Hz speeds in km/h
    assert np.sum(cy.wltc3b().speed) / KMH == pytest.approx(83758.6, abs=1e-6)


def test_jn1015_structure_and_hand_distance():
    c = cy.jn1015()
    v = c.speed / KMH
    # 44 s idle, then the 10-mode body (115 s) three times with idles 20, 20, 65
    assert np.all(v[:45] == 0.0)
    starts = [44, 44 + 115 + 20, 44 + 2 * (115 + 20)]
    for s in starts:
        np.testing.assert_allclose(v[s : s + 116], v[44:160], atol=1e-12)
    assert np.all(v[159:179] == 0) and np.all(v[429:494] == 0)
    # hand-picked points of the segment list
    assert v[44 + 7] == pytest.approx(20.0)  # end of first accel
    assert v[44 + 3] == pytest.approx(20.0 * 3 / 7)  # linear ramp
    assert v[44 + 7 + 15 + 7 + 16 + 14] == pytest.approx(40.0)
    assert v[494 + 18] == pytest.approx(50.0)  # 15-mode first accel end
    assert v[494 + 18 + 12 + 4 + 4 + 16 + 10 + 11] == pytest.approx(70.0)
    assert np.all(v[650:] == 0)
    # trapezoid areas by hand (km/h·s): 10-mode body 2390, 15-mode 7825
    body_m = 2390 / 3.6
    assert c.window(44, 160).distance == pytest.approx(body_m, abs=1e-9)
    assert round(body_m / 1000, 3) == 0.664  # the published one-body figure
    assert abs(c.window(44, 160).distance / 1000 - 0.664) < 0.0005
    assert c.distance == pytest.approx((3 * 2390 + 7825) / 3.6, abs=1e-9)


def test_csv_matches_wltp_package_sample_by_sample():
    wltp = pytest.importorskip(
        "wltp", reason="JRC wltp package not installed (pip install --no-deps wltp==0.1.2a0)"
    )
    from wltp.cycles import class3, nedc

    header, w = _csv_kmh("wltc3b")
    assert "wltp" in header and "GTR" in header
    ref = np.array(class3.class_data_b()["cycle"], dtype=float)
    assert w.size == ref.size == 1801
    np.testing.assert_array_equal(w, ref)
    header, n = _csv_kmh("nedc")
    assert "wltp" in header
    ref = np.array(nedc.cycle_data()["cycle"], dtype=float)
    # the package lists t = 1..1180 s; the CSV prepends the t = 0 standstill
    assert ref.size == 1180 and n.size == 1181
    assert n[0] == 0.0
    np.testing.assert_array_equal(n[1:], ref)
    # and the core converts exactly to m/s
    np.testing.assert_allclose(cy.wltc3b().speed, w / 3.6, rtol=1e-15, atol=0)
    np.testing.assert_allclose(cy.nedc().speed, n / 3.6, rtol=1e-15, atol=0)
    assert wltp is not None


def test_nedc_regulation_timing():
    # UNECE R83 ECE-15: idle 0-11 s, accelerate to 15 km/h at t = 15 s, 15 km/h until 23 s,
    # standstill again at 28 s; EUDC tops at 120 km/h.
    v = cy.nedc().speed / KMH
    assert np.all(v[:12] == 0.0)
    assert v[15] == pytest.approx(15.0) and v[23] == pytest.approx(15.0)
    assert v[28] == 0.0 and v[27] > 0.0
    # four identical ECE-15 elementary cycles of 195 s
    for k in range(1, 4):
        np.testing.assert_array_equal(v[195 * k : 195 * (k + 1)], v[:195])


def test_standard_cycle_unknown_name():
    with pytest.raises(ValueError, match="unknown standard cycle 'ftp75'"):
        cy.standard_cycle("ftp75")
    assert cy.standard_cycle("WLTC3B") is cy.wltc3b()


# --- composition and scenarios --------------------------------------------------------------
def test_concatenate_and_scenarios():
    two = cy.repeat(cy.wltc3b(), 2)
    assert two.n_samples == 3601 and two.duration == 3600.0
    assert two.distance == pytest.approx(2 * cy.wltc3b().distance, rel=1e-12)
    s1 = cy.scenario_cycle(1)
    s2 = cy.scenario_cycle(2)
    assert (s1.n_samples, s1.duration) == (3601, 3600.0)
    assert (s2.n_samples, s2.duration) == (3641, 3640.0)
    np.testing.assert_array_equal(s1.speed, two.speed)
    joined = np.concatenate([cy.wltc3b().speed, cy.nedc().speed[1:], cy.jn1015().speed[1:]])
    np.testing.assert_array_equal(s2.speed, joined)
    for s in (s1, s2):
        assert np.all(np.abs(s.slope) <= math.radians(10.0) + 1e-15)
        assert np.ptp(s.slope) > math.radians(5.0)  # a real hilly road, not flat
    flat = cy.scenario_cycle(2, flat=True)
    assert np.all(flat.slope == 0.0) and np.array_equal(flat.speed, s2.speed)
    assert not np.array_equal(cy.scenario_cycle(1, seed=99).slope, s1.slope)
    with pytest.raises(ValueError, match="unknown scenario 3"):
        cy.scenario_cycle(3)


def test_database_cycle_is_wltc3b_on_its_own_road():
    db = cy.database_cycle()
    np.testing.assert_array_equal(db.speed, cy.wltc3b().speed)
    assert np.all(np.abs(db.slope) <= math.radians(10.0) + 1e-15)
    # the scenario's road is not the prior's road
    s1 = cy.scenario_cycle(1)
    assert not np.allclose(db.slope, s1.slope[: db.n_samples])
    np.testing.assert_array_equal(cy.database_cycle(7).slope, cy.database_cycle(7).slope)


# --- random road ------------------------------------------------------------------------------
PARAMS = cy.RoadParams(100.0, 500.0, math.radians(-10), math.radians(10), 50.0)


def test_random_road_bounds_and_seed():
    c = cy.wltc3b()
    a = cy.random_slope_road(c, 3, PARAMS)
    b = cy.random_slope_road(c, 3, PARAMS)
    d = cy.random_slope_road(c, 4, PARAMS)
    np.testing.assert_array_equal(a.slope, b.slope)
    assert not np.allclose(a.slope, d.slope)
    assert np.all(a.slope >= PARAMS.slope_min) and np.all(a.slope <= PARAMS.slope_max)
    np.testing.assert_array_equal(a.speed, c.speed)
    # standing still keeps the slope (slope is a function of distance)
    standing = np.flatnonzero(c.speed[1:] == 0.0) + 1
    np.testing.assert_array_equal(a.slope[standing], a.slope[standing - 1])
    # a longer cycle on the same seed extends the same road
    longer = cy.random_slope_road(cy.repeat(c, 2), 3, PARAMS)
    np.testing.assert_array_equal(longer.slope[: c.n_samples], a.slope)


def test_random_road_segments_and_blend():
    road = cy.RandomRoad.generate(PARAMS, seed=11, length=200_000.0)
    seg = np.diff(np.concatenate([[0.0], road.boundaries]))
    assert np.all(seg >= 100.0) and np.all(seg <= 500.0)
    assert road.boundaries[-1] > 200_000.0
    assert np.all(np.abs(road.values) <= math.radians(10.0))
    # uniform on [-10, 10] deg: mean ~ 0, std ~ 20/sqrt(12) deg (600+ segments)
    deg = np.degrees(road.values)
    assert abs(deg.mean()) < 1.0 and abs(deg.std() - 20 / math.sqrt(12)) < 0.6
    # in the middle of each segment (away from blends) the slope is the segment's value
    edges = np.concatenate([[0.0], road.boundaries])
    mids = 0.5 * (edges[:-1] + edges[1:])
    np.testing.assert_array_equal(road.slope_at(mids), road.values[:-1])
    # smooth: raised cosine over w metres has max slope |dθ| π / (2 w)
    s = np.arange(0.0, 20_000.0, 0.25)
    th = road.slope_at(s)
    max_rate = math.pi / (2 * 50.0) * math.radians(20.0)
    assert np.max(np.abs(np.diff(th))) <= max_rate * 0.25 * (1 + 1e-9)
    # at a boundary the blend is halfway
    b0 = road.boundaries[0]
    assert road.slope_at(b0) == pytest.approx(0.5 * (road.values[0] + road.values[1]), abs=1e-15)
    # blend 0: piecewise constant
    step = cy.RandomRoad.generate(cy.RoadParams(100, 500, -0.1, 0.1, 0.0), 11, 5000.0)
    assert step.slope_at(step.boundaries[0] - 1e-9) == step.values[0]
    assert step.slope_at(step.boundaries[0]) == step.values[1]


# --- slope from altitude ----------------------------------------------------------------------
def test_slope_from_altitude_hand_example():
    speed = [0.0, 10.0, 10.0, 0.0, 0.0, 5.0]
    altitude = [0.0, 1.0, 1.0, 1.0, 1.0, 0.5]
    th = cy.slope_from_altitude(speed, altitude, 1.0, initial_slope=0.02)
    expected = [0.02, math.asin(0.1), 0.0, 0.0, 0.0, math.asin(-0.1)]
    np.testing.assert_allclose(th, expected, rtol=0, atol=1e-15)
    # before the first movement the initial slope is held
    th = cy.slope_from_altitude([0.0, 0.0, 2.0], [5.0, 5.0, 6.0], 1.0, initial_slope=-0.05)
    np.testing.assert_allclose(th, [-0.05, -0.05, math.asin(0.5)], atol=1e-15)
    # an altitude step larger than the travelled distance is clipped to ±90°
    th = cy.slope_from_altitude([0.0, 1.0], [0.0, 3.0], 1.0)
    assert th[1] == pytest.approx(math.pi / 2)


def test_observed_round_trip_on_road():
    road = cy.random_slope_road(cy.wltc3b(), 5, PARAMS)
    obs = cy.observed(road)
    moved = road.speed * road.dt > 1e-9
    moved[0] = False
    np.testing.assert_allclose(obs.slope[moved], road.slope[moved], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(obs.altitude, road.altitude)
    np.testing.assert_array_equal(obs.speed, road.speed)
    # standstill: held value of the last moving sample; before any motion: initial slope 0
    first = int(np.flatnonzero(moved)[0])
    assert np.all(obs.slope[:first] == 0.0)
    idx = np.flatnonzero(~moved[first:]) + first
    np.testing.assert_array_equal(obs.slope[idx], obs.slope[idx - 1])


def test_slope_estimator_bit_identical_to_batch():
    road = cy.random_slope_road(cy.nedc(), 8, PARAMS)
    batch = cy.slope_from_altitude(road.speed, road.altitude, road.dt, 0.01)
    est = cy.SlopeEstimator(road.dt, initial_slope=0.01)
    inc = np.array([est.update(v, h) for v, h in zip(road.speed, road.altitude, strict=True)])
    assert np.array_equal(inc, batch)
    est.reset()
    assert est.update(3.0, 100.0) == 0.01
    with pytest.raises(ValueError, match="negative speed"):
        est.update(-1.0, 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        est.update(float("nan"), 0.0)


@settings(deadline=None, max_examples=60)
@given(
    st.lists(
        st.tuples(
            st.one_of(st.just(0.0), st.floats(0.1, 40.0)),
            st.floats(-0.35, 0.35),
        ),
        min_size=2,
        max_size=300,
    ),
    st.floats(-0.2, 0.2),
    st.sampled_from([0.1, 0.5, 1.0]),
)
def test_property_altitude_slope_round_trip(samples, initial, dt):
    speed = np.array([s[0] for s in samples])
    slope = np.array([s[1] for s in samples])
    c = DriveCycle("p", dt * np.arange(speed.size), speed, slope)
    th = cy.slope_from_altitude(c.speed, c.altitude, dt, initial)
    moved = speed > 0
    moved[0] = False
    np.testing.assert_allclose(th[moved], slope[moved], rtol=0, atol=1e-9)
    # standstill holds the previous estimate; never moved yet -> initial slope
    for k in np.flatnonzero(~moved):
        assert th[k] == (th[k - 1] if k > 0 else initial)
    est = cy.SlopeEstimator(dt, initial)
    inc = np.array([est.update(v, h) for v, h in zip(c.speed, c.altitude, strict=True)])
    assert np.array_equal(inc, th)


# --- statistics -------------------------------------------------------------------------------
def test_cycle_statistics_hand_calculation():
    c = DriveCycle("hand", np.arange(5.0), np.array([0.0, 2.0, 4.0, 4.0, 0.0]))
    s = cy.cycle_statistics(c, BODY)
    assert s.duration == 4.0 and s.distance == 10.0
    assert s.mean_speed == 2.5  # distance / duration
    assert s.max_speed == 4.0
    assert s.std_speed == pytest.approx(math.sqrt(16 / 5))  # samples 0,2,4,4,0: mean 2
    assert s.idle_share == pytest.approx(2 / 5)
    assert s.mean_positive_accel == pytest.approx(2.0)  # accel 0, 2, 2, 0, -4
    # eq. 8 by hand: traction F > 0 at samples 1 (a=2, v=2), 2 (a=2, v=4), 3 (a=0, v=4)
    m, g = BODY.mass, BODY.gravity
    k = 0.5 * BODY.air_density * BODY.drag_coefficient * BODY.frontal_area
    f1 = m * 2 + BODY.rolling_coefficient * m * g + k * 4
    f2 = m * 2 + BODY.rolling_coefficient * m * g + k * 16
    f3 = BODY.rolling_coefficient * m * g + k * 16
    mtf = (f1 * 2 + f2 * 4 + f3 * 4) / (2 + 4 + 4)
    assert s.mean_tractive_force == pytest.approx(mtf, rel=1e-12)


def test_uphill_raises_mean_tractive_force():
    flat = cy.cycle_statistics(cy.jn1015(), BODY)
    up = cy.cycle_statistics(cy.jn1015().with_slope(np.full(661, 0.02)), BODY)
    assert up.mean_tractive_force > flat.mean_tractive_force
    assert up.mean_speed == flat.mean_speed


# --- bad input ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("time", "speed", "slope", "match"),
    [
        ([0, 1, 2], [0, float("nan"), 1], None, "speed: contains NaN"),
        ([0, 1, 2], [0, -1, 1], None, "speed: negative"),
        ([0, 1, 3], [0, 1, 1], None, "time: non-uniform"),
        ([0, 2, 1], [0, 1, 1], None, "time: not strictly increasing"),
        ([0, 1, 1], [0, 1, 1], None, "time: not strictly increasing"),
        ([0, 1, 2], [0, 1], None, "mismatched lengths"),
        ([0, 1, 2], [0, 1, 1], [0, 0], "mismatched lengths"),
        ([0, 1, 2], [0, 1, 1], [0, float("inf"), 0], "slope: contains NaN or infinite"),
        ([0, float("nan"), 2], [0, 1, 1], None, "time: contains NaN"),
    ],
)
def test_bad_cycle_input(time, speed, slope, match):
    kwargs = {} if slope is None else {"slope": np.array(slope, dtype=float)}
    with pytest.raises(ValueError, match=match):
        DriveCycle("bad", np.array(time, dtype=float), np.array(speed, dtype=float), **kwargs)


def test_bad_slope_from_altitude_input():
    with pytest.raises(ValueError, match="mismatched lengths"):
        cy.slope_from_altitude([0, 1, 2], [0, 1], 1.0)
    with pytest.raises(ValueError, match="altitude: contains NaN"):
        cy.slope_from_altitude([0, 1], [0, float("nan")], 1.0)
    with pytest.raises(ValueError, match="dt: must be > 0"):
        cy.slope_from_altitude([0, 1], [0, 0], 0.0)
    with pytest.raises(ValueError, match="dt: must be > 0"):
        cy.SlopeEstimator(-1.0)


def test_concatenate_rejects_jump():
    moving = DriveCycle("m", np.arange(3.0), np.array([1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="jump"):
        cy.concatenate([cy.jn1015(), moving])
    with pytest.raises(ValueError, match="times must be >= 1"):
        cy.repeat(moving, 0)


def _write_config(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scenario.yaml"
    p.write_text(text, encoding="utf-8")
    return p


GOOD = """
road: {segment_length_min: 100, segment_length_max: 500, slope_min_deg: -10,
       slope_max_deg: 10, blend_length: 50}
database: {cycle: wltc3b, seed: 3}
scenarios:
  1: {cycles: [wltc3b, wltc3b], seed: 1}
initial_soc: 0.7
"""


def test_scenario_config_loader(tmp_path):
    cfg = cy.load_scenario_config(_write_config(tmp_path, GOOD))
    assert cfg.road.slope_max == pytest.approx(math.radians(10))
    assert cfg.scenarios[1].cycles == ("wltc3b", "wltc3b") and cfg.database_seed == 3
    shipped = cy.load_scenario_config()
    assert shipped.initial_soc == 0.70
    assert shipped.scenarios[1].cycles == ("wltc3b", "wltc3b")
    assert shipped.scenarios[2].cycles == ("wltc3b", "nedc", "jn1015")
    assert shipped.road.slope_min == pytest.approx(math.radians(-10))
    bad = [
        (GOOD.replace("initial_soc: 0.7", "initial_soc: 1.7"), "initial_soc: must be <= 1"),
        (GOOD + "extra: 1\n", "unknown key.*extra"),
        (GOOD.replace("blend_length: 50", "blend_length: 150"), "blend_length"),
        (GOOD.replace("slope_max_deg: 10", "slope_max_deg: 60"), "slope_max_deg"),
        (GOOD.replace("cycle: wltc3b", "cycle: udds"), "database.cycle: unknown cycle"),
        (GOOD.replace("seed: 3", "seed: -3"), "database.seed"),
        (GOOD.replace(", seed: 1}", ", sede: 1}"), r"scenarios\.1: unknown key.*sede"),
    ]
    for text, match in bad:
        with pytest.raises(ValueError, match=match):
            cy.load_scenario_config(_write_config(tmp_path, text))
