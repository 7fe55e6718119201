"""Random roads and altitude <-> slope (hand calculations, round trips, bit-identity)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hev_ecms_ros.core import cycles as cy
from hev_ecms_ros.core.cycles import DriveCycle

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


# --- closed road ------------------------------------------------------------------------------
CLOSED = cy.ClosedRoadParams(0.06, 2000.0, 10000.0, 3)
SIN_MAX = 0.06 / math.sqrt(1 + 0.06**2)  # sin(atan(6 %)): the bound on dh/ds along the road


@pytest.fixture(scope="module")
def closed_two_wltc():
    return cy.closed_road(cy.repeat(cy.wltc3b(), 2), 1, CLOSED)


def test_closed_road_returns_to_its_start_altitude(closed_two_wltc):
    for c in (closed_two_wltc, cy.closed_road(cy.nedc(), 5, CLOSED)):
        assert c.altitude[0] == 0.0
        assert c.altitude[-1] == c.altitude[0]  # exactly, not to rounding
        assert np.ptp(c.altitude) > 20.0  # and it is a hilly road in between
        # the altitude follows the slope (h[k] = h[k-1] + v dt sin θ) to rounding
        np.testing.assert_allclose(
            cy.altitude_from_slope(c.speed, c.slope, c.dt), c.altitude, rtol=0, atol=1e-9
        )


def test_closed_road_grade_within_the_design_maximum(closed_two_wltc):
    c = closed_two_wltc
    s = cy.travelled_distance(c.speed, c.dt)
    # what the vehicle meets: the interval grades rise/run = tan θ
    assert np.max(np.abs(np.tan(c.slope))) <= 0.06 + 1e-12
    # the continuous road, sampled every 0.5 m (independent of the sample grid), never exceeds
    # the bound and reaches it (the amplitude is set by the steepest point)
    road = cy.ClosedRoad.generate(CLOSED, 1, float(s[-1]))
    g = road.grade_at(np.arange(0.0, s[-1], 0.5))
    assert np.max(np.abs(g)) <= SIN_MAX * (1 + 1e-12)
    assert np.max(np.abs(g)) >= SIN_MAX * (1 - 1e-6)
    # the altitude's slope dh/ds (central differences over 1 m) is the grade
    x = np.arange(1.0, s[-1] - 1.0, 97.0)
    dh = (road.altitude_at(x + 0.5) - road.altitude_at(x - 0.5)) / 1.0
    np.testing.assert_allclose(dh, road.grade_at(x), rtol=0, atol=1e-7)


def test_closed_road_is_band_limited(closed_two_wltc):
    """FFT of the grade over the trip (an independent reference): all energy lies at the whole
    fractions L/m of the trip with wavelengths inside [2 km, 10 km]."""
    s_end = float(cy.travelled_distance(closed_two_wltc.speed, 1.0)[-1])
    road = cy.ClosedRoad.generate(CLOSED, 1, s_end)
    n = 8192
    spec = np.abs(np.fft.rfft(road.grade_at(s_end * np.arange(n) / n))) / n
    m = np.arange(spec.size)
    inside = (m >= s_end / 10000.0) & (m <= s_end / 2000.0)
    assert np.all(spec[~inside] < 1e-12)
    assert np.all(spec[inside] > 1e-4)  # every harmonic of the band is present (flat spectrum)


def test_closed_road_is_deterministic_per_seed():
    c = cy.jn1015()
    a, b = cy.closed_road(c, 7, CLOSED), cy.closed_road(c, 7, CLOSED)
    np.testing.assert_array_equal(a.altitude, b.altitude)
    np.testing.assert_array_equal(a.slope, b.slope)
    assert not np.allclose(cy.closed_road(c, 8, CLOSED).altitude, a.altitude)


def test_closed_road_observed_and_standing():
    c = cy.closed_road(cy.jn1015(), 2, CLOSED)
    # a moving sample's slope is the road's over its interval: asin(Δh / Δs)
    s = cy.travelled_distance(c.speed, c.dt)
    moved = np.concatenate([[False], np.diff(s) > 1e-9])
    k = np.flatnonzero(moved)
    ratio = (c.altitude[k] - c.altitude[k - 1]) / (s[k] - s[k - 1])
    np.testing.assert_allclose(c.slope[k], np.arcsin(ratio), rtol=0, atol=1e-12)
    # a standing vehicle feels the road's grade where it stands
    road = cy.ClosedRoad.generate(CLOSED, 2, float(s[-1]))
    standing = ~moved
    np.testing.assert_allclose(
        np.sin(c.slope[standing]), road.grade_at(s[standing]), rtol=0, atol=1e-15
    )


def test_closed_road_rejects_a_trip_shorter_than_the_band():
    short = DriveCycle("s", np.arange(10.0), np.full(10, 10.0))  # 90 m
    with pytest.raises(ValueError, match="shorter than the shortest wavelength"):
        cy.closed_road(short, 1, CLOSED)
    with pytest.raises(ValueError, match="wavelength_max_m"):
        cy.parse_closed_road_params(
            {"max_grade_pct": 6, "wavelength_min_m": 2000, "wavelength_max_m": 1000, "seed": 1}
        )
