"""The grade-from-altitude rule (core/cycles/grade.py): hand cases, an independent reference
(numpy.polyfit over the window, selected here from the distance column), receiver noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core import cycles as cy

P = cy.GradeParams(window_m=100.0, max_grade=0.3745)
SIN_MAX = 0.3745 / math.sqrt(1 + 0.3745**2)


def reference(speed: np.ndarray, altitude: np.ndarray, dt: float, initial: float) -> np.ndarray:
    """Independent form of the rule: distance by cumulative sum of the moving steps, window =
    the moving points from the newest one at least window_m behind, polyfit degree 1."""
    out = np.empty(speed.size)
    slope = initial
    s_all = [0.0]
    h_all = [float(altitude[0])]
    s = 0.0
    for k in range(speed.size):
        if k > 0 and speed[k] * dt > cy.MIN_STEP:
            s += speed[k] * dt
            s_all.append(s)
            h_all.append(float(altitude[k]))
            ss = np.array(s_all)
            behind = np.flatnonzero(s - ss >= P.window_m)
            if behind.size:
                j = int(behind[-1])
                g = np.polyfit(ss[j:] - ss[j], np.array(h_all[j:]) - h_all[j], 1)[0]
                slope = math.asin(min(SIN_MAX, max(-SIN_MAX, g)))
        out[k] = slope
    return out


def test_constant_grade_is_exact_once_the_window_is_full():
    v = np.full(40, 10.0)  # 10 m per sample: the 100 m window is full at sample 10
    h = 50.0 + 0.05 * 10.0 * np.arange(40)  # dh/ds = 0.05
    th = cy.slope_from_altitude(v, h, 1.0, initial_slope=0.01, params=P)
    assert np.all(th[:10] == 0.01)  # held until the fit spans 100 m
    np.testing.assert_allclose(th[10:], math.asin(0.05), rtol=0, atol=1e-12)


def test_flat_road_is_exactly_zero_and_standing_holds():
    v = np.array([5.0, 0.0, 0.0, 20.0, 5.0] * 20)
    th = cy.slope_from_altitude(v, np.full(v.size, 312.5), 1.0, params=P)
    assert np.all(th == 0.0)
    # altitude moving while the car stands (after the first sample) changes nothing
    h = np.where(v == 0.0, 400.0, 312.5)
    th = cy.slope_from_altitude(v, h, 1.0, params=P)
    assert np.all(th == 0.0)


def test_settling_at_low_speed_is_clipped_not_impossible():
    # a receiver settling 296 -> 343 -> 319 m in its first seconds at 1-2 m/s
    v = np.array([0.0, 1.0, 2.0, 2.0] + [2.0] * 60)
    h = np.array([296.0, 343.0, 319.0] + [319.0] * 61)
    th = cy.slope_from_altitude(v, h, 1.0, params=P)
    assert np.all(np.abs(th) <= math.atan(0.3745) + 1e-15)
    np.testing.assert_allclose(th, reference(v, h, 1.0, 0.0), rtol=0, atol=1e-12)
    assert abs(th[-1]) < 1e-12  # once the window has passed the settling: the level road


@settings(deadline=None, max_examples=80)
@given(
    st.lists(
        st.tuples(st.one_of(st.just(0.0), st.floats(0.05, 40.0)), st.floats(-30.0, 30.0)),
        min_size=2,
        max_size=200,
    ),
    st.floats(-0.2, 0.2),
    st.sampled_from([0.1, 1.0]),
)
def test_property_against_polyfit_and_per_sample(samples, initial, dt):
    """Noise of ±30 m at any speed: always a road angle, equal to the independent reference,
    and the per-sample estimator bit-identical to the batch function."""
    v = np.array([x[0] for x in samples])
    h = 100.0 + np.array([x[1] for x in samples])
    th = cy.slope_from_altitude(v, h, dt, initial, P)
    assert np.all(np.abs(th) <= max(abs(initial), math.atan(0.3745)) + 1e-15)
    np.testing.assert_allclose(th, reference(v, h, dt, initial), rtol=0, atol=1e-9)
    est = cy.GradeEstimator(dt, initial, P)
    inc = np.array([est.update(a, b) for a, b in zip(v.tolist(), h.tolist(), strict=True)])
    assert np.array_equal(inc, th)


def test_rebase_starts_a_new_window_and_holds():
    est = cy.GradeEstimator(1.0, 0.0, P)
    for k in range(20):
        est.update(10.0, 0.1 * 10.0 * k)
    held = est.slope
    assert held == pytest.approx(math.asin(0.1))
    est.rebase(500.0)  # an altitude step: the old points say nothing
    for k in range(1, 10):  # 90 m: not yet a full window
        assert est.update(10.0, 500.0 - 0.2 * 10.0 * k) == held
    assert est.update(10.0, 500.0 - 0.2 * 100.0) == pytest.approx(math.asin(-0.2))


def test_long_drive_recentres_without_drift():
    """200 km at constant grade: the running sums stay exact enough (re-centred)."""
    v = np.full(10000, 20.0)
    h = 0.03 * 20.0 * np.arange(10000)
    th = cy.slope_from_altitude(v, h, 1.0, params=P)
    np.testing.assert_allclose(th[10:], math.asin(0.03), rtol=0, atol=1e-9)


def test_bad_input():
    with pytest.raises(ValueError, match="mismatched lengths"):
        cy.slope_from_altitude([0, 1, 2], [0, 1], 1.0, params=P)
    with pytest.raises(ValueError, match="altitude: contains NaN"):
        cy.slope_from_altitude([0, 1], [0, float("nan")], 1.0, params=P)
    with pytest.raises(ValueError, match="dt: must be > 0"):
        cy.slope_from_altitude([0, 1], [0, 0], 0.0, params=P)
    with pytest.raises(ValueError, match="dt: must be > 0"):
        cy.GradeEstimator(-1.0, params=P)
    est = cy.GradeEstimator(1.0, params=P)
    with pytest.raises(ValueError, match="negative speed"):
        est.update(-1.0, 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        est.update(float("nan"), 0.0)


def test_config_rule():
    p = cy.load_grade_params()
    assert p.window_m == 762.0 and p.max_grade == pytest.approx(0.3745)
    with pytest.raises(ValueError, match="grade_window_m"):
        cy.parse_grade_params({"max_grade_pct": 10.0})


def test_skip_advances_the_distance_without_a_point():
    """A sample with an unusable altitude: the same estimate as a trace without that point."""
    v, h = 10.0, [0.1 * 10.0 * k for k in range(30)]
    a, b = cy.GradeEstimator(1.0, 0.0, P), cy.GradeEstimator(1.0, 0.0, P)
    for k in range(30):
        sa = a.skip(v) if k == 15 else a.update(v, h[k])
        sb = b.update(v, h[k])
        if k != 15:
            assert sa == pytest.approx(sb, abs=1e-12)
    assert a.distance == b.distance


def test_a_receiver_settling_jump_is_not_a_climb() -> None:
    """A fix that starts 658 m too low and settles onto a flat road at 10 m/s (the Munich log's
    receiver): the step of 658 m in 1 s is beyond any road (37.45 % of 10 m plus the 15 m
    accuracy), so the slope is held (0) and a new window starts at the settled altitude; the
    flat road then reads exactly 0. Without the check the window would see a climb."""
    params = cy.load_grade_params()
    assert params.altitude_accuracy_m == 15.0  # config/gnss.yaml
    v = np.full(200, 10.0)
    h = np.where(np.arange(200) < 5, -658.0, 0.0)
    np.testing.assert_array_equal(cy.slope_from_altitude(v, h, 1.0, 0.0, params), 0.0)
    no_check = cy.GradeParams(params.window_m, params.max_grade)  # accuracy inf: no check
    assert np.max(cy.slope_from_altitude(v, h, 1.0, 0.0, no_check)) > 0.1


def test_the_offline_altitude_step_is_the_history_nodes() -> None:
    """One rule: the offline check (grade.altitude_step) and the history node's
    (quality.altitude_step with config/gnss.yaml's limits) agree on steps around the bound."""
    from hev_ecms_ros.core.onboard.quality import InputLimits
    from hev_ecms_ros.core.onboard.quality import altitude_step as node_step

    limits = InputLimits.from_config()
    params = cy.load_grade_params()
    for dh in np.linspace(0.0, 30.0, 301):
        for speed in (0.0, 5.0, 20.0):
            offline = cy.grade.altitude_step(
                dh, 0.0, speed, 1.0, params.max_sine, params.altitude_accuracy_m
            )
            assert offline == node_step(limits, dh, 0.0, speed, 1.0), (dh, speed)
