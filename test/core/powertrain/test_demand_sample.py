"""Powertrain.demand_sample (Python floats) against Powertrain.demand (the numpy reference):
every field bit for bit, the same gear and the same errors, on generated samples, on the
gear-shift and kick-down boundaries and on every sample of scenarios 1 and 2."""

from __future__ import annotations

import math
import struct
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core import cycles
from hev_ecms_ros.core.powertrain import Demand, Powertrain, SampleDemand
from hev_ecms_ros.core.powertrain import transmission as trn
from hev_ecms_ros.core.scenario import scenario_cycle
from test.core.powertrain.models import with_kick_down_counting_motor, with_maps

PT = Powertrain()
PT_MAPS = with_maps(PT)
PT_NO_KICKDOWN = Powertrain(
    replace(PT.params, transmission=replace(PT.params.transmission, power_downshift=False))
)
PT_ENGINE_AND_MOTOR = with_kick_down_counting_motor(PT)
FLOATS = ("wheel_force", "wheel_speed", "wheel_power", "shaft_speed", "shaft_torque")
FLOATS += ("power_request",)
MAX_SLOPE = math.nextafter(math.pi / 2, 0.0)


def _bits(x: object) -> bytes:
    return struct.pack("<d", float(np.asarray(x, dtype=np.float64).reshape(())))


def _assert_same(fast: SampleDemand, ref: Demand, k: int | None = None) -> None:
    """``fast`` equals sample ``k`` of ``ref`` (its only sample if ``k`` is None)."""

    def at(arr: object) -> object:
        a = np.asarray(arr)
        return a if k is None else a[k]

    assert type(fast.gear) is int
    assert fast.gear == int(np.asarray(at(ref.gear)))
    for name in FLOATS:
        got, want = getattr(fast, name), at(getattr(ref, name))
        assert type(got) is float, name
        assert _bits(got) == _bits(want), f"{name}: {got!r} != {float(want)!r}"  # type: ignore[arg-type]


def _check(pt: Powertrain, v: float, a: float, th: float) -> SampleDemand:
    fast = pt.demand_sample(v, a, th)
    _assert_same(fast, pt.demand(v, a, th))  # the reference on 0-d arrays
    _assert_same(fast, pt.demand(np.array([v, 0.0]), np.array([a, 0.0]), np.array([th, 0.0])), 0)
    return fast


speeds = st.one_of(st.just(0.0), st.floats(0.0, 60.0), st.floats(0.0, 1e-300))
accels = st.floats(-5.0, 5.0)
slopes = st.one_of(st.just(0.0), st.floats(-0.3, 0.3), st.floats(-MAX_SLOPE, MAX_SLOPE))


@settings(deadline=None, max_examples=400)
@given(speeds, accels, slopes)
def test_generated_samples_equal_the_reference(v: float, a: float, th: float) -> None:
    _check(PT, v, a, th)


@settings(deadline=None, max_examples=60)
@given(speeds, accels, slopes)
def test_generated_samples_with_the_measured_maps_and_without_kick_down(
    v: float, a: float, th: float
) -> None:
    _check(PT_MAPS, v, a, th)
    _check(PT_NO_KICKDOWN, v, a, th)
    _check(PT_ENGINE_AND_MOTOR, v, a, th)


def test_gear_shift_boundaries() -> None:
    """Speeds at, just below and just above every upshift speed, and at standstill."""
    edges = [0.0, 5e-324, 1e-300]
    for u in PT.params.transmission.upshift_speeds:
        edges += [math.nextafter(u, 0.0), u, math.nextafter(u, math.inf)]
    gears = set()
    for v in edges:
        for a in (-5.0, -0.5, 0.0, 0.5, 2.5, 5.0):
            for th in (-0.2, 0.0, 0.1):
                gears.add(_check(PT, v, a, th).gear)
    assert gears == set(range(len(PT.params.transmission.ratios) + 1))


@pytest.mark.slow
@pytest.mark.parametrize("pt", [PT, PT_ENGINE_AND_MOTOR], ids=["engine-alone", "engine+motor"])
def test_kick_down_boundaries(pt: Powertrain) -> None:
    """Accelerations on both sides of where the scheduled gear stops being capable (found by
    bisection on the reference), and beyond what any gear can deliver (the least-short gear),
    so every branch of the kick-down is compared, under either rule."""
    n_kicked = 0
    for v in (6.0, 8.0, 12.0, 15.0, 20.0, 25.0, 30.0, 40.0):
        scheduled = int(trn.select_gear(pt.params.transmission, v))
        lo, hi = 0.0, 8.0
        assert int(pt.demand(v, hi, 0.0).gear) < scheduled  # the kick-down happens below hi
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if int(pt.demand(v, mid, 0.0).gear) == scheduled:
                lo = mid
            else:
                hi = mid
        for a in (lo, hi, math.nextafter(lo, -1.0), math.nextafter(hi, 9.0), 7.0, 10.0, 20.0):
            n_kicked += _check(pt, v, a, 0.0).gear != scheduled
    assert n_kicked >= 40  # hi and beyond kick down at every speed


@pytest.mark.parametrize(
    ("scenario", "road"),
    [(1, "flat"), (1, "closed"), (2, "flat"), (2, "closed"), (1, "pass"), (1, "descent")],
)
def test_every_scenario_sample_equals_the_reference(scenario: int, road: str) -> None:
    c = cycles.observed(scenario_cycle(scenario, road=road))
    ref = PT.demand(c.speed, c.accel, c.slope)
    for k in range(c.speed.size):
        fast = PT.demand_sample(float(c.speed[k]), float(c.accel[k]), float(c.slope[k]))
        _assert_same(fast, ref, k)


@pytest.mark.parametrize("road", ["pass", "descent"])
def test_engine_and_motor_kick_down_sample_equals_the_reference(road: str) -> None:
    """The kick-down that counts on engine + motor (``kick_down_counts_motor: true``), on every
    sample of scenario 1 on the hilly roads (where it picks other gears than the default)."""
    c = cycles.observed(scenario_cycle(1, road=road))
    ref = PT_ENGINE_AND_MOTOR.demand(c.speed, c.accel, c.slope)
    assert np.count_nonzero(ref.gear != PT.demand(c.speed, c.accel, c.slope).gear) > 0
    for k in range(c.speed.size):
        fast = PT_ENGINE_AND_MOTOR.demand_sample(
            float(c.speed[k]), float(c.accel[k]), float(c.slope[k])
        )
        _assert_same(fast, ref, k)


BAD = [
    (math.nan, 0.0, 0.0),
    (math.inf, 0.0, 0.0),
    (10.0, math.nan, 0.0),
    (10.0, -math.inf, 0.0),
    (10.0, 0.0, math.nan),
    (10.0, 0.0, math.inf),
    (-1e-300, 0.0, 0.0),
    (-3.0, 0.5, 0.0),
    (10.0, 0.0, math.pi / 2),
    (10.0, 0.0, -math.pi / 2),
    (10.0, 0.0, 2.0),
    (math.nan, math.nan, 2.0),
    (-1.0, 0.0, 2.0),
]


@pytest.mark.parametrize(("v", "a", "th"), BAD)
def test_bad_input_raises_the_reference_error(v: float, a: float, th: float) -> None:
    with pytest.raises(ValueError) as ref:
        PT.demand(v, a, th)
    with pytest.raises(ValueError) as fast:
        PT.demand_sample(v, a, th)
    assert str(fast.value) == str(ref.value)
