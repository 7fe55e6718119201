"""The history step's plausibility checks and repairs (core.onboard.quality), case by case,
against hand-computed expectations; on clean input the step must give exactly what it gave
before the checks existed (the plain GnssDemand path, no limits)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from hev_ecms_ros.core.cycles import DriveCycle, GradeParams
from hev_ecms_ros.core.onboard import (
    DemandSample,
    Fallback,
    GnssHistory,
    InputLimits,
    Quality,
    Repaired,
    UpdateSchedule,
    Window,
)
from hev_ecms_ros.core.onboard.history import NO_LIMITS
from hev_ecms_ros.core.scenario import scenario_cycle

S = 1_000_000_000
T0 = 1_700_000_000 * S
LAT = 51.0
LON0 = 5.0
WGS84_A = 6378137.0


@pytest.fixture(scope="module")
def limits() -> InputLimits:
    return InputLimits.from_config()


def test_limits_come_from_the_vehicle_and_gnss_config(limits: InputLimits) -> None:
    # vehicle.yaml: the engine's highest map speed 708.2 rad/s (6763 rpm, the scaled EPA map),
    # 6th gear 0.772 x final drive 2.885, wheel radius 0.3 m, g 9.81: 95.4 m/s (343 km/h), a
    # loose bound that no real sample reaches
    assert limits.max_speed == pytest.approx(708.2 / (0.772 * 2.885) * 0.3, rel=1e-3)
    assert limits.max_accel == pytest.approx(0.9 * 9.81)  # tyre adhesion, Wong Table 1.3
    assert limits.max_grade == pytest.approx(math.atan(0.3745))
    assert (limits.altitude_accuracy, limits.horizontal_accuracy) == (15.0, 9.0)
    assert limits.max_gap_s == 5.0


def _track(n: int, speed: float = 15.0, slope: float = 0.02) -> dict[str, Any]:
    """A vehicle driving due east at ``speed`` m/s up a constant ``slope`` (rad)."""
    v = np.full(n, speed)
    x = np.concatenate([[0.0], np.cumsum(v[1:] * math.cos(slope))])
    h = 100.0 + np.concatenate([[0.0], np.cumsum(v[1:] * math.sin(slope))])
    lon = LON0 + np.degrees(x / (WGS84_A * math.cos(math.radians(LAT))))
    vel = [(vi * math.cos(slope), 0.0, vi * math.sin(slope)) for vi in v]
    return {"v": v, "h": h, "lon": lon, "vel": vel}


# A grade window shorter than one sample's travel: the slope of each sample's own interval, so
# these tests see the step's repair logic alone (the window rule: test/core/cycles/test_grade.py).
ONE_STEP = GradeParams(window_m=1e-3, max_grade=0.3745)


def _history(limits: InputLimits, horizon: float = 60.0) -> GnssHistory:
    prior = DriveCycle("prior", np.arange(200.0), np.full(200, 8.0))
    return GnssHistory(UpdateSchedule(horizon, 1.0), 2.0, prior, limits=limits, grade=ONE_STEP)


def _feed(h: GnssHistory, k: int, vel: Any, alt: float, lon: float, status: int = 0) -> list:
    ns = T0 + k * S
    return h.add_fix(ns, alt, status, LAT, lon) + h.add_velocity(ns, vel)


def _run(
    limits: InputLimits, track: dict[str, Any], edit: Any = None, skip: frozenset[int] = frozenset()
) -> dict[int, list[Any]]:
    """Every event the step hands out, per fed sample index."""
    h = _history(limits)
    out: dict[int, list] = {}
    for k in range(len(track["v"])):
        if k in skip:
            continue
        vel, alt, lon = track["vel"][k], float(track["h"][k]), float(track["lon"][k])
        status = 0
        if edit is not None:
            vel, alt, lon, status = edit(k, vel, alt, lon, status)
        out[k] = _feed(h, k, vel, alt, lon, status)
    return out


def _demands(events: list) -> list[DemandSample]:
    return [e for e in events if isinstance(e, DemandSample)]


def _kinds(events: list) -> list[str]:
    return [e.kind for e in events if isinstance(e, Repaired)]


def test_clean_scenario_input_is_exactly_the_unchecked_result(limits: InputLimits) -> None:
    c = scenario_cycle(1).window(300, 700)
    x = np.concatenate([[0.0], np.cumsum(c.speed[1:] * np.cos(c.slope[1:]))])
    lon = LON0 + np.degrees(x / (WGS84_A * math.cos(math.radians(LAT))))
    vel = [
        (v * math.cos(th), 0.0, v * math.sin(th)) for v, th in zip(c.speed, c.slope, strict=True)
    ]
    checked, plain = _history(limits), _history(NO_LIMITS)
    a, b = [], []
    for k in range(c.n_samples):
        a += _feed(checked, k, vel[k], float(c.altitude[k]), float(lon[k]))
        b += _feed(plain, k, vel[k], float(c.altitude[k]), float(lon[k]))
    assert not [e for e in a if isinstance(e, Repaired)]
    assert [e for e in a if isinstance(e, DemandSample)] == [
        e for e in b if isinstance(e, DemandSample)
    ]
    assert all(d.quality == 0 for d in _demands(a))


@pytest.mark.parametrize(
    ("value", "kind"),
    [
        (math.nan, "nonfinite_speed"),
        (math.inf, "nonfinite_speed"),
        (500 / 3.6, "implausible_speed"),
        (40.0, "implausible_accel"),
    ],
)
def test_a_bad_speed_is_held_and_flagged(limits: InputLimits, value: float, kind: str) -> None:
    tr = _track(60)

    def edit(k: int, vel: Any, alt: float, lon: float, st: int) -> Any:
        return ((value, 0.0, vel[2]) if k == 20 else vel), alt, lon, st

    out = _run(limits, tr, edit)
    assert _kinds(out[20]) == [kind]
    (d,) = _demands(out[20])
    held = tr["vel"][19][0] ** 2 + tr["vel"][19][2] ** 2
    assert d.speed == pytest.approx(math.sqrt(held), rel=1e-12)  # the last good speed
    assert d.quality == Quality.HELD_SPEED and d.accel == pytest.approx(0.0, abs=1e-12)
    (d21,) = _demands(out[21])
    assert d21.quality == 0  # the next good sample as measured


def test_a_velocity_against_the_displacement_is_reversed(limits: InputLimits) -> None:
    tr = _track(40)

    def edit(k: int, vel: Any, alt: float, lon: float, st: int) -> Any:
        return ((-vel[0], -vel[1], -vel[2]) if 10 <= k < 13 else vel), alt, lon, st

    out = _run(limits, tr, edit)
    assert [_kinds(out[k]) for k in (9, 10, 11, 12, 13)] == [
        [],
        ["reversed_velocity"],
        ["reversed_velocity"],
        ["reversed_velocity"],
        [],
    ]
    assert all(_demands(out[k])[0].quality == Quality.HELD_SPEED for k in (10, 11, 12))
    # standing still (no displacement beyond the horizontal accuracy): not judged
    still = _track(10, speed=0.5)
    out = _run(limits, still, lambda k, v, a, lo, st: ((-v[0], v[1], v[2]), a, lo, st))
    assert not any(_kinds(e) for e in out.values())


def test_a_turn_in_a_long_dropout_is_no_reversed_velocity(limits: InputLimits) -> None:
    """East for 20 s, then 20 s without GNSS (longer than max_gap_s) in which the car turned:
    it comes back 15 m east of where it was lost, driving west. Its velocity is not judged
    against the chord across the dropout (the road between is unknown)."""
    tr = _track(60)

    def edit(k: int, vel: Any, alt: float, lon: float, st: int) -> Any:
        if k < 40:
            return vel, alt, lon, st
        back = 60 - k  # the road of samples 20, 19, ... driven back, westwards
        return (-vel[0], vel[1], -vel[2]), float(tr["h"][back]), float(tr["lon"][back]), st

    out = _run(limits, tr, edit, skip=frozenset(range(20, 40)))
    assert limits.max_gap_s < 20.0
    assert "dropout" in _kinds(out[40]) and "reversed_velocity" not in _kinds(out[40])
    assert not any(_kinds(out[k]) for k in range(41, 46))


def test_a_no_fix_position_is_no_reference_for_the_direction(limits: InputLimits) -> None:
    """Sample 10 has no fix (status −1) and a position 300 m ahead: sample 11's velocity is
    judged against the last usable fix (sample 9), not against that position."""
    tr = _track(20)

    def edit(k: int, vel: Any, alt: float, lon: float, st: int) -> Any:
        return (vel, alt, float(tr["lon"][19]) + 0.003, -1) if k == 10 else (vel, alt, lon, st)

    out = _run(limits, tr, edit)
    assert "no_fix" in _kinds(out[10])
    assert _kinds(out[11]) == [] and _demands(out[11])[0].quality == 0


def test_an_unusable_altitude_holds_the_slope(limits: InputLimits) -> None:
    tr = _track(40, slope=0.03)

    def edit(k: int, vel: Any, alt: float, lon: float, st: int) -> Any:
        return vel, (math.nan if k == 10 else alt + (200.0 if k >= 20 else 0.0)), lon, st

    out = _run(limits, tr, edit)
    (d9,), (d10,), (d11,) = (_demands(out[k]) for k in (9, 10, 11))
    assert _kinds(out[10]) == ["nonfinite_altitude"] and d10.quality == Quality.HELD_SLOPE
    assert d10.slope == d9.slope and d10.speed == d9.speed
    # the grade window lacks sample 10's point; sample 11 is measured over the rest, as usual
    assert d11.slope == pytest.approx(0.03, rel=1e-9) and d11.quality == 0
    # a 200 m step at sample 20: slope held, the new level is the reference from then on
    (d19,), (d20,), (d21,) = (_demands(out[k]) for k in (19, 20, 21))
    assert _kinds(out[20]) == ["altitude_step"] and d20.slope == d19.slope
    assert d21.slope == pytest.approx(0.03, rel=1e-9) and d21.quality == 0


def test_short_gaps_are_interpolated_long_ones_are_dropouts(limits: InputLimits) -> None:
    tr = _track(200, speed=10.0)
    tr["v"][:] = 10.0 + 0.1 * np.arange(200)  # speeds differ, so interpolation shows
    tr["vel"] = [(float(v), 0.0, 0.0) for v in tr["v"]]
    tr["h"][:] = 100.0
    # 1 s dropout at the update sample 60 (H = 60): interpolated, the update happens
    out = _run(limits, tr, skip=frozenset({60}))
    ds = _demands(out[61])
    assert [d.k for d in ds] == [60, 61] and ds[0].quality == Quality.INTERPOLATED
    assert ds[0].speed == pytest.approx(0.5 * (tr["v"][59] + tr["v"][61]))
    assert [e.update for e in out[61] if isinstance(e, Window)] == [1]
    assert _kinds(out[61]) == ["interpolated"]
    # 30 s dropout across the update at 60 (samples 50..79 missing): not interpolated
    out = _run(limits, tr, skip=frozenset(range(50, 80)))
    (d80,) = _demands(out[80])
    assert d80.quality == Quality.AFTER_GAP and d80.accel == 0.0 and d80.k == 80
    rep = [e for e in out[80] if isinstance(e, Repaired)]
    assert [(e.kind, e.seconds) for e in rep] == [("dropout", 30.0), ("update_skipped", None)]
    assert any(isinstance(e, Fallback) and "beta update 1" in e.reason for e in out[80])
    # 120 s across updates 1 and 2 (samples 50..169 missing)
    out = _run(limits, tr, skip=frozenset(range(50, 170)))
    kinds = _kinds(out[170])
    assert kinds == ["dropout", "update_skipped", "update_skipped"]


def test_holding_is_bounded_then_samples_are_skipped(limits: InputLimits) -> None:
    tr = _track(40)

    def edit(k: int, vel: Any, alt: float, lon: float, st: int) -> Any:
        return ((math.nan, 0.0, 0.0) if 10 <= k < 17 else vel), alt, lon, st

    out = _run(limits, tr, edit)
    q = [_demands(out[k])[0].quality for k in range(9, 18)]
    held, skipped = Quality.HELD_SPEED, Quality.SKIPPED
    # the last good speed is at 9 s: held up to 5 s later (10..14), then skipped (15, 16)
    assert q == [0, held, held, held, held, held, skipped, skipped, Quality.AFTER_GAP]
    assert _kinds(out[15]) == ["nonfinite_speed", "skipped"]


def test_gaps_next_to_skipped_samples_are_counted_dropouts(limits: InputLimits) -> None:
    """NaN speed 10..19 s (last good at 9 s: held 10..14, later skipped), samples 16, 17, 20, 21
    missing. By hand: 15 skipped; 16-17 before the skipped 18 have no good sample after them,
    a 2 s dropout; 18, 19 skipped; 20-21 follow a skipped sample, more than 5 s after the last
    good speed: a 2 s dropout, 22 starts afresh. Every grid point once."""
    tr = _track(40)

    def edit(k: int, vel: Any, alt: float, lon: float, st: int) -> Any:
        return ((math.nan, 0.0, 0.0) if 10 <= k < 20 else vel), alt, lon, st

    out = _run(limits, tr, edit, skip=frozenset({16, 17, 20, 21}))
    assert _kinds(out[18]) == ["nonfinite_speed", "skipped", "dropout"]
    drop18 = [e for e in out[18] if isinstance(e, Repaired) and e.kind == "dropout"]
    drop22 = [e for e in out[22] if isinstance(e, Repaired) and e.kind == "dropout"]
    assert [e.seconds for e in drop18] == [2.0] and "before a skipped sample" in drop18[0].reason
    assert [e.seconds for e in drop22] == [2.0] and "after a skipped sample" in drop22[0].reason
    assert _kinds(out[19]) == ["nonfinite_speed", "skipped"]
    (d22,) = _demands(out[22])
    assert d22.quality == Quality.AFTER_GAP and d22.accel == 0.0
    ks = [d.k for k in sorted(out) for d in _demands(out[k])]
    assert ks == [k for k in range(40) if k not in {16, 17, 20, 21}]


def test_a_first_sample_without_speed_is_skipped_and_not_the_origin(limits: InputLimits) -> None:
    h = _history(limits)
    first = _feed(h, 0, (math.nan, 0.0, 0.0), 100.0, LON0)
    assert _kinds(first) == ["nonfinite_speed", "skipped"]
    assert _demands(first)[0].quality == Quality.SKIPPED
    (d,) = [e for e in _feed(h, 1, (5.0, 0.0, 0.0), 100.0, LON0) if isinstance(e, DemandSample)]
    assert (d.k, d.drive_time_s, d.update) == (0, 0.0, 0)  # the drive-time origin
    # a fix half a period after its grid time is that model sample, stamped on the grid
    out = h.add_fix(T0 + 2 * S + S // 2, 100.0, 0) + h.add_velocity(T0 + 2 * S + S // 2, (5, 0, 0))
    assert _kinds(out) == []
    (d,) = _demands(out)
    assert (d.k, d.time_s, d.quality) == (1, (T0 + 2 * S) * 1e-9, 0)


def test_a_dropout_adds_the_chord_between_its_fixes_else_the_end_speeds_mean() -> None:
    """A dropout from k = 1 to k = 10 (``NO_LIMITS``: every gap is one), at 0 m/s at both ends:
    the sample after it carries the distance before it plus the WGS-84 meridian arc between
    the fixes, 0.001 deg due north (M(phi) * dphi, M the meridian radius of curvature
    a (1 - e^2) / (1 - e^2 sin^2 phi)^1.5: the road is at least this long, and the end speeds'
    mean says 0 m), with the rise (hypot) when the speed is along the road; a fix without a
    position (or one beyond the pole) leaves the end speeds' mean held over the gap (10 and
    20 m/s over 9 s: 135 m)."""
    a, f = 6378137.0, 1.0 / 298.257223563  # WGS-84
    e2 = f * (2.0 - f)
    phi = math.radians(LAT + 0.0005)
    arc = a * (1.0 - e2) / (1.0 - e2 * math.sin(phi) ** 2) ** 1.5 * math.radians(0.001)

    def after_gap(speeds: tuple[float, float], lat1: float, rise: float) -> DemandSample:
        h = GnssHistory(UpdateSchedule(60.0, 1.0), 2.0, None)
        for k in (0, 1):
            ns = T0 + k * S
            h.add_fix(ns, 100.0, 0, LAT, 5.0)
            h.add_velocity(ns, (0.0, speeds[0], 0.0))
        ns = T0 + 10 * S
        h.add_fix(ns, 100.0 + rise, 0, lat1, math.nan if math.isnan(lat1) else 5.0)
        out = h.add_velocity(ns, (0.0, speeds[1], 0.0))
        (d,) = [e for e in out if isinstance(e, DemandSample)]
        assert d.k == 10 and d.quality & Quality.AFTER_GAP
        return d

    assert after_gap((0.0, 0.0), LAT + 0.001, 0.0).distance == pytest.approx(arc, abs=1e-4)
    climb = after_gap((0.0, 0.0), LAT + 0.001, 30.0).distance
    assert climb == pytest.approx(math.hypot(arc, 30.0), abs=1e-4)
    assert after_gap((10.0, 20.0), math.nan, 0.0).distance == pytest.approx(10.0 + 135.0)
    assert after_gap((10.0, 20.0), 95.0, 0.0).distance == pytest.approx(10.0 + 135.0)
