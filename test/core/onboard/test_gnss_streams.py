"""The history node's step (core.onboard.GnssHistory) under real-receiver streams, property-based:
altitude noise of ±30 m, a settling jump after the fix, dropouts, jittered stamps at 1-10 Hz,
NaN values, statuses -2/-1/0 with and without a position, and (live) duplicate and
out-of-order messages. Nothing may raise; in lock-step terms (the replay's sorted, complete
samples) every model sample the pacer waits for is answered by the message it waits on; every
demand that is not as measured comes with the repair that made it; every slope is a road's;
every point of the model's grid from the first usable sample to the last answered one is
answered (simulated, interpolated or skipped) or counted in a dropout, exactly once."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core.onboard import (
    DemandSample,
    GnssHistory,
    InputLimits,
    Quality,
    Repaired,
    UpdateSchedule,
)
from hev_ecms_ros.core.onboard.pacer import ACK_TOLERANCE_NS, make_groups

S = 1_000_000_000
T0 = 1_700_000_000 * S
LAT, LON0 = 51.4486, 5.4907
M_PER_DEG_LON = 6_378_137.0 * math.cos(math.radians(LAT)) * math.pi / 180.0


@pytest.fixture(scope="module")
def limits() -> InputLimits:
    return InputLimits.from_config()


def stream(seed: int, hz: float, seconds: int, status: int, faults: float) -> list[dict[str, Any]]:
    """A receiver's samples: stamp, ENU velocity, altitude, status, latitude, longitude."""
    rng = np.random.default_rng(seed)
    n = int(seconds * hz)
    t = np.arange(n) / hz + rng.uniform(-0.4, 0.4, n) / hz  # clock stamps, jittered
    t[0] = 0.0
    t = np.sort(t)
    a = rng.normal(0.0, 0.8, n)
    v = np.clip(np.cumsum(a / hz), 0.0, 30.0)
    v[rng.uniform(size=n) < 0.1] = 0.0  # standing stretches (and absurd jumps to 0)
    x = np.cumsum(v / hz)
    h = 10.0 + 30.0 * np.sin(2 * math.pi * t / rng.uniform(60, 600)) + rng.normal(0, 3, n)
    h[: int(3 * hz)] += rng.choice([47.0, -23.0, 0.0])  # settling after the fix
    out = []
    for i in range(n):
        bad = rng.uniform()
        vel = (float(v[i]), 0.0, 0.0)
        alt = float(h[i])
        st_i = status
        lat, lon = LAT, LON0 + float(x[i]) / M_PER_DEG_LON
        if bad < faults * 0.2:
            vel = (math.nan, 0.0, 0.0)
        elif bad < faults * 0.4:
            alt = math.nan
        elif bad < faults * 0.6:
            st_i = -1
        elif bad < faults * 0.8:
            lat = lon = math.nan
        elif bad < faults:
            continue  # dropout
        ns = T0 + round(float(t[i]) * 1e9)
        out.append({"ns": ns, "vel": vel, "alt": alt, "status": st_i, "lat": lat, "lon": lon})
    # dropouts of several seconds
    if len(out) > 10 and rng.uniform() < 0.5:
        k = int(rng.integers(1, len(out) - 5))
        del out[k : k + int(rng.integers(1, int(8 * hz) + 2))]
    return out


class Checker:
    """Every demand a road's, in time order; a demand not as measured comes after a repair
    (since the last demand that was as measured: a skip is counted once, the first sample
    after it is flagged AFTER_GAP)."""

    def __init__(self, limits: InputLimits) -> None:
        self.limits = limits
        self.last_time = -math.inf
        self.repaired = False
        self.repairs = 0

    def __call__(self, events: list[Any]) -> list[DemandSample]:
        ds = []
        for e in events:
            if isinstance(e, Repaired):
                self.repaired = True
                self.repairs += 1
            elif isinstance(e, DemandSample):
                assert math.isfinite(e.speed) and e.speed >= 0.0
                assert math.isfinite(e.accel) and math.isfinite(e.slope)
                assert abs(e.slope) <= self.limits.max_grade + 1e-12
                assert e.time_s > self.last_time
                self.last_time = e.time_s
                if e.quality:
                    assert self.repaired, (e, events)
                else:
                    self.repaired = False
                ds.append(e)
        return ds


@settings(deadline=None, max_examples=60)
@given(
    st.integers(0, 2**31),
    st.sampled_from([1.0, 2.0, 5.0, 10.0]),
    st.sampled_from([-2, 0]),
    st.floats(0.0, 0.3),
)
def test_lockstep_every_model_sample_answered(limits, seed, hz, status, faults):
    samples = stream(seed, hz, 90, status, faults)
    if len(samples) < 2:
        return
    h = GnssHistory(UpdateSchedule(30.0, 1.0), 2.0, None, limits=limits)
    groups = make_groups([s["ns"] for s in samples], 1.0, 30.0)
    check = Checker(limits)
    for g in groups:
        events: list[Any] = []
        for s in samples[g.first : g.last + 1]:
            events += h.add_fix(s["ns"], s["alt"], s["status"], s["lat"], s["lon"])
            events += h.add_velocity(s["ns"], s["vel"])
        ds = check(events)
        if g.answer_ns is not None:  # the pacer waits for this grid stamp: it is answered
            assert ds, (g, events)
            assert abs(ds[-1].time_s * 1e9 - g.answer_ns) <= ACK_TOLERANCE_NS, (g, ds[-1])


@settings(deadline=None, max_examples=60)
@given(
    st.integers(0, 2**31),
    st.sampled_from([1.0, 5.0, 10.0]),
    st.sampled_from([-2, -1, 0]),
    st.floats(0.0, 0.3),
    st.floats(0.0, 0.3),
)
def test_live_streams_never_raise(limits, seed, hz, status, faults, shuffle):
    """Live: messages duplicated, swapped, the velocity before or after its fix."""
    rng = np.random.default_rng(seed + 1)
    msgs: list[tuple[str, dict[str, Any]]] = []
    for s in stream(seed, hz, 60, status, faults):
        pair = [("fix", s), ("vel", s)]
        if rng.uniform() < 0.5:
            pair.reverse()
        msgs += pair
        if rng.uniform() < shuffle:
            msgs.append(pair[int(rng.integers(0, 2))])  # a duplicate
    for i in range(len(msgs) - 1):
        if rng.uniform() < shuffle:
            msgs[i], msgs[i + 1] = msgs[i + 1], msgs[i]  # out of order
    h = GnssHistory(UpdateSchedule(30.0, 1.0), 2.0, None, limits=limits)
    check = Checker(limits)
    for kind, s in msgs:
        if kind == "fix":
            check(h.add_fix(s["ns"], s["alt"], s["status"], s["lat"], s["lon"]))
        else:
            check(h.add_velocity(s["ns"], s["vel"]))


def test_status_unknown_with_a_position_is_a_fix(limits):
    h = GnssHistory(UpdateSchedule(30.0, 1.0), 2.0, None, limits=limits)
    out = h.add_fix(T0, 10.0, -2, LAT, LON0) + h.add_velocity(T0, (5.0, 0.0, 0.0))
    (d,) = [e for e in out if isinstance(e, DemandSample)]
    assert d.quality == 0 and d.speed == 5.0
    # without a position it says nothing: no fix (skipped: nothing to hold yet)
    h = GnssHistory(UpdateSchedule(30.0, 1.0), 2.0, None, limits=limits)
    out = h.add_fix(T0, 10.0, -2) + h.add_velocity(T0, (5.0, 0.0, 0.0))
    assert [e.kind for e in out if isinstance(e, Repaired)] == ["no_fix", "skipped"]


def test_settling_at_low_speed_does_not_raise_and_is_repaired(limits):
    """296 -> 343 -> 319 m in the first seconds at 1-2 m/s (a measured receiver)."""
    h = GnssHistory(UpdateSchedule(30.0, 1.0), 2.0, None, limits=limits)
    kinds: list[str] = []
    slopes = []
    for k, (alt, v) in enumerate([(296.0, 1.0), (343.0, 1.5), (319.0, 2.0)] + [(319.0, 2.0)] * 40):
        ns = T0 + k * S
        out = h.add_fix(ns, alt, 0, LAT, LON0 + 2.0 * k / M_PER_DEG_LON)
        out += h.add_velocity(ns, (v, 0.0, 0.0))
        kinds += [e.kind for e in out if isinstance(e, Repaired)]
        slopes += [e.slope for e in out if isinstance(e, DemandSample)]
    assert kinds.count("altitude_step") == 2  # the jump up and the jump back
    assert len(slopes) == 43 and all(s == 0.0 for s in slopes)


@pytest.mark.parametrize("hz", [1.0, 5.0, 10.0])
def test_clock_stamped_driver_every_model_sample_simulated(limits, hz):
    """A live driver stamping with the clock's now: an arbitrary phase, ±5 ms of jitter and a
    50 ppm drift, 600 s at 1/5/10 Hz, best-effort order. Every 1 s model sample is simulated."""
    rng = np.random.default_rng(int(hz))
    n = int(600 * hz)
    t = 0.37 + np.arange(n) / hz * (1 + 50e-6) + rng.uniform(-0.005, 0.005, n)
    h = GnssHistory(UpdateSchedule(60.0, 1.0), 2.0, None, limits=limits)
    check = Checker(limits)
    ds: list[DemandSample] = []
    for ti in t:
        ns = T0 + round(float(ti) * 1e9)
        x = 10.0 * ti
        ds += check(h.add_fix(ns, 20.0, -2, LAT, LON0 + x / M_PER_DEG_LON))
        ds += check(h.add_velocity(ns, (10.0, 0.0, 0.0)))
    assert [d.k for d in ds] == list(range(len(ds)))
    assert len(ds) >= 599 and all(d.quality == 0 for d in ds)
    assert check.repairs == 0


def faulty_stream(seed: int, hz: float, seconds: int) -> list[dict[str, Any]]:
    """A drive east with runs of 1-12 bad samples (NaN, implausible or reversed velocity, no
    fix, NaN altitude: runs longer than max_gap_s are skipped) and gaps of 1-12 s, some of them
    next to a bad run, stamps jittered by up to 30 % of a period."""
    rng = np.random.default_rng(seed)
    n = int(seconds * hz)
    t = np.arange(n) / hz + rng.uniform(-0.3, 0.3, n) / hz
    t[0] = 0.0
    v = np.clip(8.0 + np.cumsum(rng.normal(0.0, 0.5, n) / hz), 0.5, 30.0)
    x = np.cumsum(v / hz)
    fault = ["" for _ in range(n)]
    i = int(rng.integers(0, 3 * hz))
    while i < n:
        run = int(rng.integers(1, 13) * hz)
        kind = str(rng.choice(["nan", "fast", "reversed", "no_fix", "nan_alt", "gap"]))
        fault[i : i + run] = [kind] * len(fault[i : i + run])
        if rng.uniform() < 0.5 and i + run < n:  # a gap right after the run
            end = min(n, i + run + int(rng.integers(1, 13) * hz))
            fault[i + run : end] = ["gap"] * (end - i - run)
        i += run + int(rng.integers(1, 20) * hz)
    out = []
    for i in range(n):
        if fault[i] == "gap":
            continue
        speed = float(v[i])
        bad = {"nan": math.nan, "fast": 200.0, "reversed": -speed}  # m/s east
        out.append(
            {
                "ns": T0 + round(float(t[i]) * 1e9),
                "vel": (bad.get(fault[i], speed), 0.0, 0.0),
                "alt": math.nan if fault[i] == "nan_alt" else 10.0 + 0.01 * float(x[i]),
                "status": -1 if fault[i] == "no_fix" else 0,
                "lat": LAT,
                "lon": LON0 + float(x[i]) / M_PER_DEG_LON,
            }
        )
    return out


@settings(deadline=None, max_examples=80)
@given(st.integers(0, 2**31), st.sampled_from([1.0, 2.0, 5.0]))
def test_every_grid_point_answered_or_counted_once(limits, seed, hz):
    """Conservation of the model's grid: walking the step's events in order, the points between
    two answered samples (simulated, interpolated or skipped) are exactly the seconds of the
    dropouts reported between them, so answered + dropout samples = the grid from the first
    usable sample to the last answered one, none counted twice."""
    h = GnssHistory(UpdateSchedule(30.0, 1.0), 2.0, None, limits=limits)
    dt = h.schedule.dt
    answered: list[int] = []
    skipped = 0
    dropout_s = 0.0  # reported since the last answered sample
    total_dropout_s = 0.0
    for s in faulty_stream(seed, hz, 240):
        events = h.add_fix(s["ns"], s["alt"], s["status"], s["lat"], s["lon"])
        events += h.add_velocity(s["ns"], s["vel"])
        for e in events:
            if isinstance(e, Repaired) and e.kind == "dropout":
                assert e.seconds is not None and e.seconds > 0.0
                dropout_s += e.seconds
            elif isinstance(e, DemandSample) and e.k >= 0:  # k -1: before the drive-time origin
                missing = e.k - (answered[-1] if answered else -1) - 1
                assert missing >= 0, (e, answered[-3:])  # each grid point answered once
                assert dropout_s == pytest.approx(missing * dt), (e, answered[-3:], events)
                total_dropout_s += dropout_s
                dropout_s = 0.0
                answered.append(e.k)
                skipped += bool(e.quality & Quality.SKIPPED)
            else:
                assert not (isinstance(e, DemandSample) and answered), e  # no origin after k 0
    assert dropout_s == 0.0  # nothing counted after the last answered sample
    if answered:
        assert answered[0] == 0
        assert len(answered) + round(total_dropout_s / dt) == answered[-1] + 1
