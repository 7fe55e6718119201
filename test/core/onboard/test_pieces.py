"""The onboard step against hand calculations: schedule, pairing, history windows, GNSS demand.

test/core/scenario/test_run.py checks that a loop of these per-sample calls reproduces
``run_scenario``; here each piece is checked on its own, with expected values written out.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core import cycles
from hev_ecms_ros.core.ems import beta_from_prediction, ecms_step, load_ecms_params
from hev_ecms_ros.core.onboard import (
    Drop,
    GnssDemand,
    OnboardEms,
    OnboardHistory,
    StampPairer,
    UpdateSchedule,
    speed_from_velocity,
)
from test.core.ems.fakes import FakePowertrain, short_cycle

S = 1_000_000_000  # ns per s


# --- update schedule -------------------------------------------------------------------------
def test_update_index_every_horizon():
    s = UpdateSchedule(900.0, 1.0)
    assert s.steps == 900
    assert [s.update_index(k) for k in (0, 1, 899, 900, 1800, 3600)] == [0, None, None, 1, 2, 4]
    assert s.update_sample(3) == 2700
    half = UpdateSchedule(3.0, 0.5)  # 6 samples per horizon
    assert [half.update_index(k) for k in (0, 3, 6, 11, 12)] == [0, None, 1, None, 2]


def test_schedule_is_validated_once():
    for h, dt in ((900.5, 1.0), (1.0, 1.0), (0.0, 1.0), (900.0, 0.0), (math.nan, 1.0)):
        with pytest.raises(ValueError, match=r"horizon_s|dt"):
            UpdateSchedule(h, dt)
    with pytest.raises(ValueError, match="base_seed"):
        UpdateSchedule(900.0, 1.0, True)  # type: ignore[arg-type]
    UpdateSchedule(2.0, 1.0)  # two samples: the shortest horizon


def test_sample_index_drive_time_and_seeds():
    s = UpdateSchedule(4.0, 1.0, base_seed=1000)
    assert s.drive_time(5 + 3 * S, 5) == 3.0
    assert s.sample_index(3.0) == 3
    assert s.sample_index(3.0 + 1e-7) == 3  # within 1e-6 dt of the grid
    assert s.sample_index(2.5) is None
    assert s.sample_index(-1.0) is None
    assert [s.seed(j) for j in (0, 1, 5)] == [1000, 1001, 1005]
    assert s.segments(10) == [(0, 0, 4), (1, 4, 8), (2, 8, 10)]
    assert s.segments(8) == [(0, 0, 4), (1, 4, 8)]
    assert s.segments(1) == [(0, 0, 1)]


def test_window_time_axis_and_its_update_index():
    s = UpdateSchedule(900.0, 1.0)
    t = s.window_time(900, 1800)  # update 1: the window covers [kH - 2H, kH) = [-900, 900)
    assert t[0] == -900.0 and t[-1] == 899.0 and t.size == 1800
    np.testing.assert_array_equal(np.diff(t), 1.0)
    assert s.window_update_index(t) == 1
    assert s.window_update_index(s.window_time(0, 1800)) == 0  # the prior window: [-1800, 0)
    assert s.window_update_index(s.window_time(2700, 1800)) == 3
    with pytest.raises(ValueError, match="not at an update"):
        s.window_update_index(np.arange(-100.0, 500.0))  # ends before 500 s: no update there
    # a prediction continues the window's axis: its first sample is the update sample
    assert s.prediction_update_index(np.arange(900.0, 1800.0)) == 1
    with pytest.raises(ValueError, match="not at an update"):
        s.prediction_update_index(np.arange(450.0, 1350.0))


# --- stamp pairing ---------------------------------------------------------------------------
def test_pairs_in_stamp_order_and_drops_what_cannot_pair():
    p: StampPairer[str, str] = StampPairer(max_unpaired=10)
    assert p.add_first(1, "f1").pairs == []
    assert p.add_second(2, "v2").pairs == []
    out = p.add_first(2, "f2")
    assert out.pairs == [(2, "f2", "v2")]
    assert out.drops == [Drop(1, "unpaired")]  # f1 can never pair: stamps arrive in order
    p.processed(2)
    assert p.add_second(2, "again").drops == [Drop(2, "stale")]
    assert p.add_first(1, "late").drops == [Drop(1, "stale")]
    # the velocity of 4 arrives before that of 3; the fix of 4 pairs, 3 and its fix are gone
    p.add_first(3, "f3")
    p.add_second(4, "v4")
    p.add_second(3, "v3")  # pairs with f3 at once
    out = p.add_first(4, "f4")
    assert out.pairs == [(4, "f4", "v4")] and out.drops == []
    assert p.waiting() == 0


def test_pairing_within_a_tolerance_as_drivers_stamp_one_epoch():
    """nmea_navsat_driver stamps the GGA (fix) and the RMC/VTG (velocity) of one epoch as it
    reads each: a 5 Hz epoch's two stamps 12 ms apart, either one first."""
    ms = 1_000_000
    p: StampPairer[str, str] = StampPairer(max_unpaired=10, tolerance_ns=50 * ms)
    assert p.add_first(1000 * ms, "f0").pairs == []
    out = p.add_second(1012 * ms, "v0")  # the velocity 12 ms after its fix
    assert out.pairs == [(1000 * ms, "f0", "v0")] and out.drops == []  # the fix's stamp
    p.processed(1000 * ms)
    assert p.add_second(1190 * ms, "v1").pairs == []  # the velocity first, 10 ms early
    assert p.add_first(1200 * ms, "f1").pairs == [(1200 * ms, "f1", "v1")]
    p.processed(1200 * ms)
    # an epoch whose velocity was lost: its fix does not pair with the next epoch's velocity
    # (200 ms on), which pairs with its own fix; the lone fix goes as unpaired
    p.add_first(1400 * ms, "f2")
    assert p.add_second(1611 * ms, "v3").pairs == []
    out = p.add_first(1600 * ms, "f3")
    assert out.pairs == [(1600 * ms, "f3", "v3")] and out.drops == [Drop(1400 * ms, "unpaired")]
    # the nearest velocity wins when two are within the tolerance
    q: StampPairer[str, str] = StampPairer(max_unpaired=10, tolerance_ns=50 * ms)
    q.add_second(960 * ms, "far")
    q.add_second(990 * ms, "near")
    out = q.add_first(1000 * ms, "f")
    assert out.pairs == [(1000 * ms, "f", "near")] and out.drops == [Drop(960 * ms, "unpaired")]
    with pytest.raises(ValueError, match="tolerance_ns"):
        StampPairer(10, -1)


def test_a_fast_receiver_that_lost_a_velocity_pairs_no_two_epochs():
    """25 Hz (40 ms epochs) under the 0.05 s tolerance, the velocity 3 ms after its fix:
    epoch 2's velocity lost. Its fix must not take epoch 3's velocity (43 ms on: within the
    tolerance, but over half the 40 ms epoch); every later fix pairs with its own."""
    ms = 1_000_000
    p: StampPairer[int, int] = StampPairer(max_unpaired=10, tolerance_ns=50 * ms)
    pairs = []
    for n in range(6):
        pairs += p.add_first(n * 40 * ms, n).pairs
        if n != 2:
            pairs += p.add_second(n * 40 * ms + 3 * ms, n).pairs
    assert [(f, v) for _, f, v in pairs] == [(0, 0), (1, 1), (3, 3), (4, 4), (5, 5)]
    assert p.tolerance_now() == (40 * ms - 1) // 2  # below half the epoch
    # a 1 Hz receiver keeps the whole tolerance (half its 1 s epoch is more)
    q: StampPairer[int, int] = StampPairer(max_unpaired=10, tolerance_ns=300 * ms)
    q.add_first(0, 0)
    q.add_first(S, 1)
    assert q.tolerance_now() == 300 * ms


@settings(deadline=None, max_examples=150)
@given(
    st.sampled_from([1.0, 5.0, 10.0, 20.0, 25.0, 50.0]),
    st.integers(-4, 4),  # ms the velocity is stamped after its fix (either first)
    st.floats(0.0, 0.3),  # share of messages lost
    st.booleans(),  # the velocity published first
    st.integers(0, 2**31),
)
def test_property_any_rate_pairs_only_one_epochs_fix_and_velocity(
    hz, skew_ms, loss, vel_first, seed
):
    """Any rate up to 50 Hz, a driver's skew of a few ms between an epoch's fix and velocity,
    messages lost at random: once the pairer has seen the epoch period (two consecutive
    epochs' messages of one stream), every pair is one epoch's fix and velocity (the epoch
    numbers are the reference), and every later epoch with both messages is paired, but the
    last (it may still wait for its partner). Before that the epoch is unknown (losses make
    the first intervals multiples of it): a pair within the tolerance may be of neighbours."""
    rng = np.random.default_rng(seed)
    period = round(S / hz)
    p: StampPairer[int, int] = StampPairer(max_unpaired=100, tolerance_ns=50_000_000)
    late = []  # the pairs released once the period was seen
    both = []
    seen: list[set[int]] = [set(), set()]
    known: int | None = None  # the epoch at which the period was first seen
    for n in range(60):
        fix, vel = rng.uniform(size=2) >= loss
        if fix and vel:
            both.append(n)
        sends = [
            (0, p.add_first, n * period, fix),
            (1, p.add_second, n * period + skew_ms * 10**6, vel),
        ]
        for stream, add, ns, kept in reversed(sends) if vel_first else sends:
            if not kept:
                continue
            out = add(ns, n)
            for a, _, _ in out.pairs:
                p.processed(a)
            if known is not None:
                late += out.pairs
            seen[stream].add(n)
            if known is None and n - 1 in seen[stream]:
                known = n
    assert all(f == v for _, f, v in late), late
    if known is not None:
        paired = {f for _, f, _ in late}
        assert {n for n in both[:-1] if n > known + 1} <= paired, (known, both, late)


def test_messages_lost_alternately_from_both_streams_pair_no_two_epochs():
    """20 Hz (50 ms epochs) under the 0.05 s tolerance, the velocity 1 ms after its fix: after
    six whole epochs, ten epochs each lose one message, alternately the fix and the velocity,
    so every interval of both streams is 100 ms for ten epochs. A fix 49 ms from the previous
    epoch's velocity must still not take it (hypothesis found this at seed 316)."""
    ms = 1_000_000
    p: StampPairer[int, int] = StampPairer(max_unpaired=100, tolerance_ns=50 * ms)
    pairs = []
    for n in range(24):
        fix = n < 6 or n >= 16 or n % 2 == 1
        vel = n < 6 or n >= 16 or n % 2 == 0
        if vel:
            pairs += p.add_second(n * 50 * ms + ms, n).pairs
        if fix:
            pairs += p.add_first(n * 50 * ms, n).pairs
    assert all(f == v for _, f, v in pairs), pairs
    assert [f for _, f, _ in pairs] == [*range(6), *range(16, 24)]


def test_pairer_is_bounded_and_reports_the_overflow():
    p: StampPairer[int, int] = StampPairer(max_unpaired=2)
    p.add_first(10, 10)
    p.add_first(11, 11)
    out = p.add_first(12, 12)
    assert out.drops == [Drop(10, "overflow")]
    out = p.add_second(11, -11)
    assert out.pairs == [(11, 11, -11)] and out.drops == []
    assert p.waiting() == 1  # the fix of 12
    out = p.add_second(13, -13)
    out = p.add_first(13, 13)
    assert out.pairs == [(13, 13, -13)] and out.drops == [Drop(12, "unpaired")]
    with pytest.raises(ValueError, match="max_unpaired"):
        StampPairer(0)


# --- history windows -------------------------------------------------------------------------
def _prior(n: int) -> cycles.DriveCycle:
    return cycles.DriveCycle("prior", np.arange(float(n)), 100.0 + np.arange(float(n)))


def test_history_window_is_prior_tail_then_observed_on_the_drive_time_axis():
    s = UpdateSchedule(4.0, 1.0)
    h = OnboardHistory(s, 2.0, _prior(10))  # window: 2H = 8 samples
    assert h.ready()
    w0 = h.window(0)
    np.testing.assert_array_equal(w0.speed, 100.0 + np.arange(2.0, 10.0))
    np.testing.assert_array_equal(w0.time, np.arange(-8.0, 0.0))
    for k in range(4):
        h.append(k, float(k), 1.0, 0.0)
    w1 = h.window(4)
    np.testing.assert_array_equal(w1.speed, [106, 107, 108, 109, 0, 1, 2, 3])
    np.testing.assert_array_equal(w1.time, np.arange(-4.0, 4.0))
    assert s.window_update_index(w1.time) == 1


def test_history_without_prior_waits_for_a_full_window():
    s = UpdateSchedule(2.0, 1.0)
    h = OnboardHistory(s, 2.0, None)  # window 4 samples
    for k in range(3):
        assert not h.ready()
        h.append(k, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="requested"):
        h.window(3)
    h.append(3, 1.0, 0.0, 0.0)
    assert h.ready()
    np.testing.assert_array_equal(h.window(4).time, [0.0, 1.0, 2.0, 3.0])


# --- demand from a GNSS pair -----------------------------------------------------------------
def test_speed_from_enu_velocity():
    assert speed_from_velocity(3.0, 4.0, 12.0) == 13.0
    assert speed_from_velocity(3.0, 4.0, 12.0, "horizontal") == 5.0
    with pytest.raises(ValueError, match="speed mode"):
        speed_from_velocity(1.0, 0.0, 0.0, "3d")  # type: ignore[arg-type]


def test_gnss_demand_on_a_hand_made_sequence():
    # a grade window shorter than one sample's travel: each interval's own slope
    g = GnssDemand(UpdateSchedule(2.0, 1.0), grade=cycles.GradeParams(1e-3, 0.3745))
    t0 = 7 * S
    # (stamp, ENU velocity, altitude): 5 m/s, 10 m/s up 1 m in 10 m, standing, 5 m/s down 0.5 m
    seq = [
        (t0, (3.0, 4.0, 0.0), 100.0),
        (t0 + S, (6.0, 8.0, 0.0), 101.0),
        (t0 + 2 * S, (0.0, 0.0, 0.0), 101.0),
        (t0 + 3 * S, (5.0, 0.0, 0.0), 100.5),
    ]
    got = []
    for ns, vel, alt in seq:
        d = g.sample(ns, vel, alt)
        g.commit(d)
        got.append(d)
    assert [d.k for d in got] == [0, 1, 2, 3]
    assert [d.update for d in got] == [0, None, 1, None]
    assert [d.time_s for d in got] == [7.0, 8.0, 9.0, 10.0]
    assert [d.speed for d in got] == [5.0, 10.0, 0.0, 5.0]
    assert [d.accel for d in got] == [0.0, 5.0, -10.0, 5.0]
    up, down = math.asin(0.1), math.asin(-0.1)
    # k = 0 has no interval behind it; standing holds the last slope
    assert [d.slope for d in got] == pytest.approx([0.0, up, up, down], abs=1e-15)


def test_gnss_demand_rejects_bad_samples_and_keeps_its_state():
    g = GnssDemand(UpdateSchedule(2.0, 1.0))
    with pytest.raises(ValueError, match="no fix"):
        g.sample(0, (1.0, 0.0, 0.0), 10.0, status=-1)
    with pytest.raises(ValueError, match="non-finite"):
        g.sample(0, (math.nan, 0.0, 0.0), 10.0)
    assert g.first_ns is None  # nothing usable yet: the next sample is the first
    d0 = g.sample(S, (2.0, 0.0, 0.0), 10.0)
    g.commit(d0)
    with pytest.raises(ValueError, match=r"off the 1\.0 s grid"):
        g.sample(S + S // 2, (4.0, 0.0, 0.0), 10.0)
    d1 = g.sample(2 * S, (4.0, 0.0, 0.0), 10.0)  # differences against the last committed one
    assert (d1.k, d1.accel) == (1, 2.0)
    with pytest.raises(ValueError, match="speed mode"):
        GnssDemand(UpdateSchedule(2.0, 1.0), "3d")  # type: ignore[arg-type]


def test_gnss_demand_equals_the_batch_observation_of_a_road():
    """Per sample, bit for bit, what cycles.observed / accel_from_speed give on the whole trace."""
    base = cycles.random_slope_road(cycles.jn1015(), 5)
    g = GnssDemand(UpdateSchedule(60.0, 1.0), "horizontal")
    speeds, slopes, accels = [], [], []
    for k in range(base.n_samples):
        d = g.sample(k * S, (float(base.speed[k]), 0.0, 0.0), float(base.altitude[k]))
        g.commit(d)
        speeds.append(d.speed)
        slopes.append(d.slope)
        accels.append(d.accel)
    np.testing.assert_array_equal(speeds, base.speed)
    np.testing.assert_array_equal(slopes, cycles.observed(base).slope)
    np.testing.assert_array_equal(accels, cycles.accel_from_speed(base.speed, 1.0))


# --- the energy management of a sample -------------------------------------------------------
def _fake_params(**feedback):
    """config/ecms.yaml with the fake powertrain's limits: no kinetic term (no vehicle mass)."""
    p = load_ecms_params()
    fb = replace(p.feedback, kinetic_recovery=0.0, **feedback)
    return replace(p, predictive=replace(p.predictive, gamma=3.0), feedback=fb)


def test_onboard_ems_paper_law_is_eq25_fixed_in_the_horizon():
    pt = FakePowertrain()
    p = _fake_params()
    ems = OnboardEms(pt, p, soc_initial=0.7, dt=1.0, strategy="predictive-paper")
    assert ems.beta == p.ecms.beta_initial
    pred = short_cycle(120)
    up = ems.update(0.68, pred, True)
    expect = beta_from_prediction(
        pt,
        pred,
        0.68,
        0.7,
        3.0,
        p.ecms.beta_initial,
        valid=True,
        invalid_policy=p.predictive.invalid_prediction,
        target=p.predictive.beta_hat_target,
        params=p.ecms,
    )
    assert up == expect and ems.beta == expect.beta
    assert ems.beta == pytest.approx(expect.beta_hat + 3.0 * (0.7 - 0.68))  # eq. 25
    # β is the horizon's whatever the SoC and speed of the sample
    assert ems.beta_for(0.6, 30.0) == ems.beta_for(0.8, 0.0) == expect.beta
    keep = OnboardEms(
        pt,
        replace(p, predictive=replace(p.predictive, invalid_prediction="keep")),
        0.7,
        1.0,
        "predictive-paper",
    )
    up = keep.update(0.68, pred, False)
    assert not up.used_prediction and keep.beta == p.ecms.beta_initial
    d = pt.demand(10.0, 0.5, 0.0)
    r, beta = ems.split(d, 0.68, 10.0)
    ref = ecms_step(pt, d, 0.68, expect.beta, p.ecms.n_candidates, 1.0, p.ecms.cost)
    assert beta == expect.beta
    assert float(r.motor_torque) == float(ref.motor_torque)
    assert float(r.soc_next) == float(ref.soc_next)


def test_onboard_ems_feedback_law_by_hand():
    """predictive: β̂ from the prediction (no γ), β per sample = β̂ + kp (x_1 − SoC), clipped;
    aecms: the same law around aecms.beta0."""
    pt = FakePowertrain()
    p = _fake_params(kp=15.0)
    ems = OnboardEms(pt, p, soc_initial=0.7, dt=1.0)
    pred = short_cycle(120)
    up = ems.update(0.68, pred, True)
    expect = beta_from_prediction(
        pt, pred, 0.68, 0.7, 0.0, p.ecms.beta_initial, valid=True, params=p.ecms,
        target=p.predictive.beta_hat_target,
    )  # fmt: skip
    assert up == expect and ems.beta_hat == expect.beta_hat
    assert ems.beta_for(0.68, 12.0) == pytest.approx(expect.beta_hat + 15.0 * 0.02, abs=1e-12)
    assert ems.beta_for(0.72, 0.0) == pytest.approx(expect.beta_hat - 15.0 * 0.02, abs=1e-12)
    lo, hi = p.ecms.beta_limits
    assert ems.beta_for(0.0, 0.0) == hi and ems.beta_for(1.0, 0.0) == lo
    d = pt.demand(10.0, 0.5, 0.0)
    r, beta = ems.split(d, 0.69, 10.0)
    assert beta == pytest.approx(expect.beta_hat + 15.0 * 0.01, abs=1e-12) and ems.beta == beta
    ref = ecms_step(pt, d, 0.69, beta, p.ecms.n_candidates, 1.0, p.ecms.cost)
    assert float(r.motor_torque) == float(ref.motor_torque)
    a = OnboardEms(pt, p, soc_initial=0.7, dt=1.0, strategy="aecms")
    assert not a.uses_prediction and a.beta_hat == p.aecms.beta0
    assert a.beta_for(0.65, 5.0) == pytest.approx(p.aecms.beta0 + 15.0 * 0.05, abs=1e-12)
    with pytest.raises(ValueError, match="strategy"):
        OnboardEms(pt, p, 0.7, 1.0, "dp")


def test_feedback_reference_leaves_room_for_the_kinetic_energy():
    """SoC_ref = x_1 − η·½ m v² / (V_oc(x_1) Q 3600) with the real vehicle, by hand."""
    from hev_ecms_ros.core.ems import FeedbackLaw
    from hev_ecms_ros.core.powertrain import Powertrain, battery

    pt = Powertrain()
    p = load_ecms_params()
    law = FeedbackLaw.build(pt, replace(p.feedback, kinetic_recovery=0.6), 0.7, (1.0, 6.0))
    b = pt.params.battery
    voc = float(battery.open_circuit_voltage(b, 0.7))
    e_kin = 0.5 * pt.params.body.mass * 20.0**2  # J at 72 km/h
    expect = 0.7 - 0.6 * e_kin / (voc * b.capacity_ah * 3600.0)
    assert law.soc_reference(20.0) == pytest.approx(expect, rel=1e-12)
    assert law.soc_reference(0.0) == 0.7
    # order of magnitude: ~3.5 pp of a 6 Ah pack at 72 km/h for a 1590 kg car (Table 1)
    assert 0.02 < 0.7 - expect < 0.05
