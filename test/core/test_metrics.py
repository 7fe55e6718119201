"""Tractive force, mean tractive force (eq. 8), speed statistics and validity criteria."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core.metrics import (
    CRITERIA,
    mean_tractive_force,
    mean_tractive_force_batch,
    relative_differences,
    signature_batch,
    speed_statistics,
    tractive_force,
    validity_report,
)
from hev_ecms_ros.core.powertrain.vehicle import BodyParams

# Paper Table 1 (mass, Cr, Cd, A, r); air density and gravity are textbook values.
BODY = BodyParams(
    mass=1590.0,
    rolling_coefficient=0.013,
    drag_coefficient=0.32,
    frontal_area=2.2,
    air_density=1.2,
    gravity=9.81,
    wheel_radius=0.3,
)


def _reference_mtf(speed: list[float], accel: list[float], slope: list[float], dt: float) -> float:
    """Eq. 8 written out sample by sample with scalar math (independent of the vectorised code)."""
    work = 0.0
    dist = 0.0
    for v, a, th in zip(speed, accel, slope, strict=True):
        f = BODY.mass * a + BODY.mass * BODY.gravity * math.sin(th)
        if v > 0:
            f += BODY.rolling_coefficient * BODY.mass * BODY.gravity * math.cos(th)
        f += 0.5 * BODY.air_density * BODY.drag_coefficient * BODY.frontal_area * v * v
        if f > 0:
            work += f * v * dt
            dist += v * dt
    return work / dist if dist > 0 else 0.0


def test_mtf_of_constant_speed_flat_cycle_is_rolling_plus_aero_by_hand() -> None:
    v = 20.0
    speed = np.full(100, v)
    # by hand: rolling 0.013·1590·9.81 = 202.7727 N; aero 0.5·1.2·0.32·2.2·20² = 168.96 N
    expected = 202.7727 + 168.96
    assert mean_tractive_force(BODY, speed, np.zeros(100), np.zeros(100)) == pytest.approx(
        expected, rel=1e-12
    )


def test_mtf_on_a_constant_grade_adds_the_grade_force() -> None:
    th = math.radians(3.0)
    v = 10.0
    expected = (
        1590 * 9.81 * math.sin(th)
        + 0.013 * 1590 * 9.81 * math.cos(th)
        + 0.5 * 1.2 * 0.32 * 2.2 * v * v
    )
    got = mean_tractive_force(BODY, np.full(10, v), np.zeros(10), np.full(10, th))
    assert got == pytest.approx(expected, rel=1e-12)


def test_mtf_excludes_braking_and_standstill() -> None:
    # sample 0: standstill (F = 0, excluded); 1: accelerating; 2: hard braking (F < 0, excluded)
    speed = [0.0, 2.0, 1.0]
    accel = [0.0, 2.0, -1.0]
    slope = [0.0, 0.0, 0.0]
    f1 = 1590 * 2.0 + 0.013 * 1590 * 9.81 + 0.5 * 1.2 * 0.32 * 2.2 * 4.0
    assert mean_tractive_force(BODY, speed, accel, slope) == pytest.approx(f1, rel=1e-12)


def test_mtf_is_zero_without_traction() -> None:
    assert mean_tractive_force(BODY, np.zeros(5), np.zeros(5), np.zeros(5)) == 0.0
    # steep downhill coasting: F < 0 everywhere
    assert mean_tractive_force(BODY, np.full(5, 5.0), np.zeros(5), np.full(5, -0.2)) == 0.0


def test_tractive_force_wraps_road_load() -> None:
    f = tractive_force(BODY, [0.0, 10.0], [1.0, 0.0], [0.0, 0.0])
    assert f[0] == pytest.approx(1590.0)  # at rest only the inertia term
    assert f[1] == pytest.approx(202.7727 + 0.5 * 1.2 * 0.32 * 2.2 * 100)


@settings(deadline=None, max_examples=40)
@given(
    st.lists(
        st.tuples(
            # subnormal speeds (< 2.2e-308 m/s) underflow F·v·dt to 0 in one sum and not in
            # the other: not a physical speed, so not generated
            st.floats(0, 40, allow_subnormal=False),
            st.floats(-3, 3),
            st.floats(-0.17, 0.17),
        ),
        min_size=2,
        max_size=60,
    ),
    st.sampled_from([0.5, 1.0, 2.0]),
)
def test_mtf_matches_scalar_reference(samples: list[tuple[float, float, float]], dt: float) -> None:
    speed, accel, slope = (list(x) for x in zip(*samples, strict=True))
    got = mean_tractive_force(BODY, speed, accel, slope, dt)
    ref = _reference_mtf(speed, accel, slope, dt)
    assert got == pytest.approx(ref, rel=1e-9, abs=1e-9)
    # eq. 8 is a v-weighted mean of the positive forces: between their min and max
    f = tractive_force(BODY, speed, accel, slope)
    pos = f[(f > 0) & (np.asarray(speed) > 0)]
    if pos.size:
        assert pos.min() - 1e-6 <= got <= pos.max() + 1e-6


def test_batch_equals_rows() -> None:
    rng = np.random.default_rng(3)
    v = rng.uniform(0, 30, (4, 50))
    a = rng.normal(0, 1, (4, 50))
    th = rng.uniform(-0.1, 0.1, (4, 50))
    batch = mean_tractive_force_batch(BODY, v, a, th)
    rows = [mean_tractive_force(BODY, v[i], a[i], th[i]) for i in range(4)]
    np.testing.assert_allclose(batch, rows, rtol=1e-12)
    sig = signature_batch(BODY, v, a, th)
    assert sig.shape == (4, 4)
    np.testing.assert_allclose(sig[:, 1], [statistics.fmean(r) for r in v], rtol=1e-12)
    np.testing.assert_allclose(sig[:, 2], v.max(axis=1))
    np.testing.assert_allclose(sig[:, 3], [statistics.pstdev(r) for r in v], rtol=1e-9)


def test_speed_statistics_against_statistics_module() -> None:
    v = [0.0, 1.0, 4.0, 9.0, 2.5]
    s = speed_statistics(v)
    assert s.mean == pytest.approx(statistics.fmean(v))
    assert s.max == 9.0
    assert s.std == pytest.approx(statistics.pstdev(v))
    with pytest.raises(ValueError, match="speed"):
        speed_statistics([])
    with pytest.raises(ValueError, match="NaN"):
        speed_statistics([1.0, float("nan")])


def test_relative_differences_edge_cases() -> None:
    got = relative_differences([1.1, 0.0, 2.0, 0.9], [1.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(got, [0.1, 0.0, np.inf, -0.1])


def test_validity_report_names_the_failed_criteria() -> None:
    ref = np.array([1000.0, 10.0, 30.0, 8.0])
    cand = np.array([1100.0, 10.0, 20.0, 9.5])  # +10 %, 0, -33 %, +18.75 %
    rep = validity_report(cand, ref, 0.15)
    assert not rep.valid
    assert rep.failed == ("max_speed", "std_speed")
    assert rep.worst == "max_speed"
    assert rep.relative["mtf"] == pytest.approx(0.1)
    assert rep.score == pytest.approx(1 / 3)
    assert set(rep.relative) == set(CRITERIA)
    assert validity_report(cand, ref, 0.40).valid
    with pytest.raises(ValueError, match="tolerance"):
        validity_report(cand, ref, -0.1)
    with pytest.raises(ValueError, match="shape"):
        validity_report(cand[:3], ref, 0.1)


def test_bad_dt_is_rejected() -> None:
    with pytest.raises(ValueError, match="dt"):
        mean_tractive_force(BODY, [1.0, 2.0], [0.0, 1.0], [0.0, 0.0], dt=0.0)
