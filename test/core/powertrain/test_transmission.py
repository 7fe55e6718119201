"""The kick-down rule (``transmission.kick_down``) on a hand-made drive capability, so the
expected gears are worked out by hand, independently of the powertrain's maps; and its
one-sample form equals the array form."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hev_ecms_ros.core.powertrain import transmission as trn
from hev_ecms_ros.core.types import BoolArray, FloatArray

# three gears, overall ratios 10, 5, 2.5; eta 0.8 (traction: T_in = T_wheel / (ratio·0.8))
TR = trn.TransmissionParams(
    ratios=(10.0, 5.0, 2.5),
    efficiency=0.8,
    upshift_speeds=(5.0, 10.0),
    kick_down_counts_motor=True,
)


class Flat:
    """Engine: 100 N·m from 0 to 400 rad/s; motor: a constant share ``motor`` N·m."""

    engine_min_speed = 0.0
    engine_max_speed = 400.0

    def __init__(self, motor: float) -> None:
        self.motor = motor

    def engine_max_torque(self, speed: FloatArray) -> FloatArray:
        return np.where(speed <= 400.0, 100.0, 0.0)

    def motor_max_torque(self, speed: FloatArray) -> FloatArray:
        return np.full(np.shape(speed), self.motor)

    def motor_share_ok(self, speed: FloatArray) -> BoolArray:
        return np.full(np.shape(speed), self.motor >= 0.0)

    def engine_max_torque_at(self, speed: float) -> float:
        return 100.0 if speed <= 400.0 else 0.0

    def motor_max_torque_at(self, speed: float) -> float:
        return self.motor

    def motor_share_ok_at(self, speed: float) -> bool:
        return self.motor >= 0.0


def _gear(gear: int, wheel_speed: float, wheel_torque: float, drive: Flat) -> int:
    out = trn.kick_down(
        TR, np.array([gear]), np.array([wheel_speed]), np.array([wheel_torque]), drive
    )
    return int(out[0])


def test_kick_down_by_hand() -> None:
    drive = Flat(motor=20.0)  # capability 120 N·m at the gearbox input in every allowed gear
    # wheel 10 rad/s: shaft 100, 50, 25 rad/s (all below 400). Gear 3 needs
    # T_wheel / (2.5·0.8) <= 120, i.e. T_wheel <= 240 N·m; gear 2: <= 480; gear 1: <= 960
    assert _gear(3, 10.0, 240.0, drive) == 3
    assert _gear(3, 10.0, 241.0, drive) == 2
    assert _gear(3, 10.0, 480.0, drive) == 2
    assert _gear(3, 10.0, 481.0, drive) == 1
    # beyond every gear: the least short in power (capability − T_in)·w: gear 1 at 2000 N·m
    # is (120 − 250)·100 = −13000, gear 2 (120 − 500)·50 = −19000, gear 3 −25000
    assert _gear(3, 10.0, 2000.0, drive) == 1
    # never a gear that turns the engine above 400 rad/s: at wheel 50 rad/s gear 1 is 500
    # rad/s, so a demand only gear 1 could carry stays in the least-short allowed gear, 2
    assert _gear(3, 50.0, 900.0, drive) == 2
    # the scheduled gear is the highest allowed: gear 2 never goes up to 3
    assert _gear(2, 10.0, 100.0, drive) == 2
    # recuperation and standstill keep the scheduled gear
    assert _gear(3, 10.0, -5000.0, drive) == 3
    assert _gear(0, 0.0, 300.0, drive) == 0
    # a motor that cannot even cover its losses lowers the capability: 100 − 30 = 70 N·m,
    # gear 3 then carries T_wheel <= 140 only
    weak = Flat(motor=-30.0)
    assert _gear(3, 10.0, 140.0, weak) == 3
    assert _gear(3, 10.0, 141.0, weak) == 2


def _random_samples(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """400 (scheduled gear, wheel speed, wheel torque) samples, every ninth at standstill."""
    rng = np.random.default_rng(seed)
    n = 400
    wheel_speed = rng.uniform(0.0, 60.0, n)
    wheel_speed[::9] = 0.0
    wheel_torque = rng.uniform(-3000.0, 3000.0, n)
    gear = np.where(wheel_speed > 0.0, rng.integers(1, 4, n), 0)
    return gear, wheel_speed, wheel_torque


def _sample_by_sample(
    params: trn.TransmissionParams,
    gear: np.ndarray,
    wheel_speed: np.ndarray,
    wheel_torque: np.ndarray,
    drive: Flat,
) -> list[int]:
    ratios = [float(r) for r in params.ratios]
    return [
        trn.kick_down_sample(params, ratios, int(g), float(w), float(t), drive) if g > 0 else 0
        for g, w, t in zip(gear, wheel_speed, wheel_torque, strict=True)
    ]


@pytest.mark.parametrize("motor", [20.0, -30.0, -math.inf])
def test_one_sample_equals_the_arrays(motor: float) -> None:
    drive = Flat(motor)
    gear, wheel_speed, wheel_torque = _random_samples(5)
    with np.errstate(invalid="ignore"):  # -inf·0 at standstill: a NaN margin, as numpy ranks it
        arrays = trn.kick_down(TR, gear, wheel_speed, wheel_torque, drive)
        every = trn.kick_down_all(TR, gear, wheel_speed, wheel_torque, drive)
    np.testing.assert_array_equal(arrays, every)
    one = _sample_by_sample(TR, gear, wheel_speed, wheel_torque, drive)
    np.testing.assert_array_equal(arrays, one)
    assert np.count_nonzero(arrays != gear) > 0


def test_select_gear_sample_equals_select_gear() -> None:
    v = np.linspace(0.0, 15.0, 1501)
    got = [trn.select_gear_sample(list(TR.upshift_speeds), float(x)) for x in v]
    np.testing.assert_array_equal(trn.select_gear(TR, v), got)
    assert got[0] == 0 and trn.select_gear_sample([5.0, 10.0], 5.0) == 2


ALONE = replace(TR, kick_down_counts_motor=False)


def _gear_alone(gear: int, wheel_speed: float, wheel_torque: float, drive: Flat) -> int:
    out = trn.kick_down(
        ALONE, np.array([gear]), np.array([wheel_speed]), np.array([wheel_torque]), drive
    )
    return int(out[0])


def test_engine_alone_kick_down_by_hand() -> None:
    drive = Flat(motor=20.0)
    # wheel 10 rad/s; the engine alone (100 N·m) carries T_wheel <= 100·ratio·0.8: gear 3
    # <= 200 N·m, gear 2 <= 400, gear 1 <= 800 (engine + motor: 240, 480, 960, above)
    assert _gear_alone(3, 10.0, 200.0, drive) == 3
    assert _gear(3, 10.0, 220.0, drive) == 3 and _gear_alone(3, 10.0, 220.0, drive) == 2
    assert _gear(3, 10.0, 450.0, drive) == 2 and _gear_alone(3, 10.0, 450.0, drive) == 1
    # no gear lets the engine alone deliver 850 N·m: engine + motor, gear 1 (<= 960)
    assert _gear_alone(3, 10.0, 850.0, drive) == 1
    # nor engine + motor 2000 N·m: their least-short gear, 1 (the hand case above)
    assert _gear_alone(3, 10.0, 2000.0, drive) == 1
    # the engine's highest speed still binds: at wheel 50 rad/s gear 1 turns 500 rad/s, so
    # 450 N·m (engine alone in gear 2: <= 400) falls back to engine + motor in gear 2 (<= 480)
    assert _gear_alone(3, 50.0, 450.0, drive) == 2
    assert _gear_alone(3, 50.0, 230.0, drive) == 2  # engine + motor: 3 (230 <= 240)
    assert _gear(3, 50.0, 230.0, drive) == 3
    # recuperation and standstill keep the scheduled gear
    assert _gear_alone(3, 10.0, -5000.0, drive) == 3
    assert _gear_alone(0, 0.0, 300.0, drive) == 0
    # a motor that cannot cover its losses does not lower what the engine alone carries
    weak = Flat(motor=-30.0)
    assert _gear(3, 10.0, 150.0, weak) == 2 and _gear_alone(3, 10.0, 150.0, weak) == 3


@pytest.mark.parametrize("motor", [20.0, -30.0, -math.inf])
def test_engine_alone_one_sample_equals_the_arrays(motor: float) -> None:
    drive = Flat(motor)
    gear, wheel_speed, wheel_torque = _random_samples(7)
    with np.errstate(invalid="ignore"):  # -inf·0 at standstill, as above
        arrays = trn.kick_down(ALONE, gear, wheel_speed, wheel_torque, drive)
        with_motor = trn.kick_down(TR, gear, wheel_speed, wheel_torque, drive)
    one = _sample_by_sample(ALONE, gear, wheel_speed, wheel_torque, drive)
    np.testing.assert_array_equal(arrays, one)
    assert np.count_nonzero(arrays != with_motor) > 0


@pytest.mark.parametrize("motor", [20.0, -30.0])
def test_engine_alone_arrays_are_the_rule_applied_to_every_sample(motor: float) -> None:
    # the rule as the docstring states it, both gears over the whole array, then the choice
    drive = Flat(motor)
    gear, wheel_speed, wheel_torque = _random_samples(11)
    alone = trn.kick_down_with(ALONE, gear, wheel_speed, wheel_torque, trn.EngineAlone(drive))
    met = trn.engine_alone_delivers(ALONE, alone, wheel_speed, wheel_torque, drive)
    with_motor = trn.kick_down_with(ALONE, gear, wheel_speed, wheel_torque, drive)
    assert met.any() and not met.all()  # both kinds of sample in one array
    np.testing.assert_array_equal(
        trn.kick_down(ALONE, gear, wheel_speed, wheel_torque, drive),
        np.where(met, alone, with_motor),
    )
