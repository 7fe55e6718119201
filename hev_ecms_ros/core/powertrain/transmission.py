"""Gearbox with final drive: gear selection, ratios and a constant efficiency.

The scheduled gear depends on vehicle speed only (no hysteresis, no dependence on the torque
split), so the gearbox input speed of every sample is known before the energy management
decides: gear g >= 1 is used for vehicle speeds in [upshift[g-2], upshift[g-1]) and gear 0
(neutral) at standstill (:func:`select_gear`). With ``power_downshift`` (kick-down,
:func:`kick_down`), where the scheduled gear's engine + motor cannot deliver the traction
torque, the highest lower gear that can is used, without exceeding the engine's maximum speed;
what engine and motor can deliver comes from the powertrain (:class:`DriveCapability`), so the
gear then depends on (speed, accel, slope) but still not on the split. With
``kick_down_counts_motor`` false (the default) the kick-down first looks for the highest such
gear in which the engine alone delivers (the pack need not assist, so a pack at the window's
bottom does not leave the demand short) and counts on the motor only where no gear lets the
engine alone deliver.
The efficiency acts in the direction of the power flow: traction loses (1 - eta) of the input
power, recuperation delivers eta times the wheel power to the shaft.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.types import BoolArray, FloatArray, IntArray


@dataclass(frozen=True)
class TransmissionParams:
    """Overall ratios (gearbox x final drive, first gear first), efficiency, schedule (SI)."""

    ratios: tuple[float, ...]
    efficiency: float
    upshift_speeds: tuple[float, ...]  # m/s, len(ratios) - 1 thresholds
    power_downshift: bool = True  # kick-down when the scheduled gear cannot deliver
    kick_down_counts_motor: bool = False  # False: the engine alone first (:func:`kick_down`)


def select_gear(params: TransmissionParams, speed: ArrayLike) -> IntArray:
    """Gear number per sample: 0 at standstill (speed <= 0), else 1..len(ratios)."""
    v = np.asarray(speed, dtype=np.float64)
    gear = 1 + np.searchsorted(np.asarray(params.upshift_speeds), v, side="right")
    return np.asarray(np.where(v > 0.0, gear, 0), dtype=np.int64)


def select_gear_sample(upshift_speeds: Sequence[float], speed: float) -> int:
    """:func:`select_gear` of one speed (m/s, a Python float; ``upshift_speeds`` as floats)."""
    return 1 + bisect.bisect_right(upshift_speeds, speed) if speed > 0.0 else 0


def gear_ratio(params: TransmissionParams, gear: ArrayLike) -> FloatArray:
    """Overall ratio per sample; 0 for gear 0 (neutral)."""
    g = np.asarray(gear, dtype=np.int64)
    table = np.concatenate(([0.0], np.asarray(params.ratios, dtype=np.float64)))
    return np.asarray(table[g], dtype=np.float64)


def input_torque(
    params: TransmissionParams, wheel_torque: ArrayLike, ratio: ArrayLike
) -> FloatArray:
    """Torque at the gearbox input for a wheel torque (0 in neutral).

    Traction (T_wheel > 0): T_in = T_wheel / (ratio·eta); recuperation: T_in = T_wheel·eta / ratio.
    """
    tw = np.asarray(wheel_torque, dtype=np.float64)
    r = np.asarray(ratio, dtype=np.float64)
    eta = params.efficiency
    safe = np.where(r > 0.0, r, 1.0)
    t_in = np.where(tw > 0.0, tw / (safe * eta), tw * eta / safe)
    return np.asarray(np.where(r > 0.0, t_in, 0.0), dtype=np.float64)


def output_power(params: TransmissionParams, input_power: ArrayLike) -> FloatArray:
    """Power reaching the wheels for a given gearbox input power (signed, + = traction)."""
    p = np.asarray(input_power, dtype=np.float64)
    eta = params.efficiency
    return np.asarray(np.where(p >= 0.0, eta * p, p / eta), dtype=np.float64)


# --------------------------------------------------------------------------------------------
# kick-down
# --------------------------------------------------------------------------------------------
class DriveCapability(Protocol):
    """What engine and motor can put on the gearbox input, as the kick-down counts it (the
    powertrain supplies it; its motor share is the one at the battery's worst case, so the
    chosen gear does not depend on the SoC). The array functions take gearbox input speeds
    (rad/s) of any shape; the ``_at`` functions one Python float, with the same operations."""

    @property
    def engine_min_speed(self) -> float: ...

    @property
    def engine_max_speed(self) -> float: ...

    def engine_max_torque(self, speed: FloatArray) -> FloatArray:
        """Full-load engine torque (N·m)."""
        ...

    def motor_max_torque(self, speed: FloatArray) -> FloatArray:
        """The motor's largest torque (N·m; -inf where it cannot even cover its losses)."""
        ...

    def motor_share_ok(self, speed: FloatArray) -> BoolArray:
        """True where the motor's largest share is >= 0 (a sufficient test)."""
        ...

    def engine_max_torque_at(self, speed: float) -> float: ...

    def motor_max_torque_at(self, speed: float) -> float: ...

    def motor_share_ok_at(self, speed: float) -> bool: ...


class EngineAlone:
    """The :class:`DriveCapability` of ``drive``'s engine alone: the motor's share is 0."""

    def __init__(self, drive: DriveCapability) -> None:
        self._drive = drive

    @property
    def engine_min_speed(self) -> float:
        return self._drive.engine_min_speed

    @property
    def engine_max_speed(self) -> float:
        return self._drive.engine_max_speed

    def engine_max_torque(self, speed: FloatArray) -> FloatArray:
        return self._drive.engine_max_torque(speed)

    def motor_max_torque(self, speed: FloatArray) -> FloatArray:
        return np.zeros_like(speed, dtype=np.float64)

    def motor_share_ok(self, speed: FloatArray) -> BoolArray:
        return np.ones_like(speed, dtype=np.bool_)

    def engine_max_torque_at(self, speed: float) -> float:
        return self._drive.engine_max_torque_at(speed)

    def motor_max_torque_at(self, speed: float) -> float:
        return 0.0

    def motor_share_ok_at(self, speed: float) -> bool:
        return True


def kick_down(
    params: TransmissionParams,
    gear: IntArray,
    wheel_speed: FloatArray,
    wheel_torque: FloatArray,
    drive: DriveCapability,
) -> IntArray:
    """The kicked-down gear of the scheduled ``gear`` (:func:`kick_down_with`). Without
    ``params.kick_down_counts_motor`` (the default), the gear the rule picks for the engine
    alone (:class:`EngineAlone`) wherever the engine alone delivers in that gear, else the gear
    of engine + motor (``drive``); with it, the rule counts on engine + motor everywhere.
    Engine + motor's gear is computed only for the samples that need it (sample by sample the
    same arithmetic as over the whole array)."""
    if params.kick_down_counts_motor:
        return kick_down_with(params, gear, wheel_speed, wheel_torque, drive)
    alone = kick_down_with(params, gear, wheel_speed, wheel_torque, EngineAlone(drive))
    met = engine_alone_delivers(params, alone, wheel_speed, wheel_torque, drive)
    if np.all(met):
        return np.asarray(alone, dtype=np.int64)
    if np.ndim(met) == 0:
        return kick_down_with(params, gear, wheel_speed, wheel_torque, drive)
    g, w, t = np.broadcast_arrays(gear, wheel_speed, wheel_torque)
    out = np.array(alone, dtype=np.int64)
    miss = ~met
    out[miss] = kick_down_with(params, g[miss], w[miss], t[miss], drive)
    return out


def engine_alone_delivers(
    params: TransmissionParams,
    gear: IntArray,
    wheel_speed: FloatArray,
    wheel_torque: FloatArray,
    drive: DriveCapability,
) -> BoolArray:
    """True where ``gear`` is neutral, or turns the engine no faster than its highest speed with
    the gearbox input torque within the engine's full load (a slipping clutch below its lowest
    speed, as the kick-down counts it)."""
    ratio = gear_ratio(params, gear)
    w = wheel_speed * ratio
    ts = input_torque(params, wheel_torque, ratio)
    full = drive.engine_max_torque(np.maximum(w, drive.engine_min_speed))
    return np.asarray((gear == 0) | ((w <= drive.engine_max_speed) & (ts <= full)), dtype=np.bool_)


def kick_down_with(
    params: TransmissionParams,
    gear: IntArray,
    wheel_speed: FloatArray,
    wheel_torque: FloatArray,
    drive: DriveCapability,
) -> IntArray:
    """Kick-down of the scheduled ``gear``: the highest gear <= the scheduled one whose engine
    + motor can deliver (``drive``). Where no gear suffices, the allowed gear that falls least
    short in power is used (the powertrain's evaluation then flags the demand if the envelope
    cannot deliver either). Applied only where the scheduled gear cannot supply the traction
    torque; gears that would turn the engine above its maximum speed are never chosen.
    """
    ratios = np.asarray(params.ratios, dtype=np.float64)
    n_gears = ratios.size
    # First a sufficient test on the scheduled gear alone: where the engine's full-load
    # torque covers the demand and the motor's share is >= 0, the all-gears check below finds
    # that gear capable (capability = engine + motor share >= the engine's), so the gear
    # stays. Only the samples where the test fails (few: hard accelerations) go through the
    # check over every gear; the result is the same as checking every sample.
    sched_ratio = ratios[np.clip(gear - 1, 0, n_gears - 1)]
    w_s = wheel_speed * sched_ratio
    ts_s = input_torque(params, wheel_torque, sched_ratio)
    eng_s = drive.engine_max_torque(np.maximum(w_s, drive.engine_min_speed))
    share_ok = (w_s <= 0.0) | drive.motor_share_ok(w_s)
    surely_ok = (w_s <= drive.engine_max_speed) & (ts_s <= eng_s) & share_ok
    check = (gear > 0) & ~surely_ok
    if not np.any(check):
        return np.asarray(gear, dtype=np.int64)
    if np.ndim(check) > 0 and not np.all(check):
        # the all-gears check only where the sufficient test failed (sample by sample the
        # same arithmetic: every other sample keeps its gear, as the check would find)
        out = np.array(gear, dtype=np.int64)
        out[check] = kick_down_all(
            params, gear[check], wheel_speed[check], wheel_torque[check], drive
        )
        return out
    return kick_down_all(params, gear, wheel_speed, wheel_torque, drive)


def kick_down_all(
    params: TransmissionParams,
    gear: IntArray,
    wheel_speed: FloatArray,
    wheel_torque: FloatArray,
    drive: DriveCapability,
) -> IntArray:
    """The gear of :func:`kick_down_with` by the check over every gear."""
    ratios = np.asarray(params.ratios, dtype=np.float64)
    n_gears = ratios.size
    w_all = wheel_speed[..., None] * ratios  # (..., G)
    ts_all = input_torque(params, wheel_torque[..., None], ratios)
    motor_max = drive.motor_max_torque(w_all)
    capability = drive.engine_max_torque(np.maximum(w_all, drive.engine_min_speed)) + motor_max
    numbers = np.arange(1, n_gears + 1)
    allowed = (w_all <= drive.engine_max_speed) & (numbers <= gear[..., None])
    ok = allowed & (ts_all <= capability)
    # highest capable gear number <= scheduled gear (0 if none)
    best = np.max(np.where(ok, numbers, 0), axis=-1)
    # if no gear is capable: the allowed gear with the largest power margin (least short)
    margin = np.where(allowed, (capability - ts_all) * w_all, -np.inf)
    least_short = np.argmax(margin, axis=-1) + 1
    best = np.where((best == 0) & np.any(allowed, axis=-1), least_short, best)
    sched_ok = np.take_along_axis(ok, np.maximum(gear - 1, 0)[..., None], axis=-1)[..., 0]
    need = (gear > 0) & ~sched_ok & (best > 0)
    return np.asarray(np.where(need, best, gear), dtype=np.int64)


def kick_down_sample(
    params: TransmissionParams,
    ratios: Sequence[float],
    gear: int,
    wheel_speed: float,
    wheel_torque: float,
    drive: DriveCapability,
) -> int:
    """:func:`kick_down` of one sample in Python floats (``ratios``: ``params.ratios`` as
    floats), the same operations: the sufficient test, then the check over every gear."""
    if params.kick_down_counts_motor:
        return _kick_down_with_sample(params, ratios, gear, wheel_speed, wheel_torque, drive)
    alone = _kick_down_with_sample(
        params, ratios, gear, wheel_speed, wheel_torque, EngineAlone(drive)
    )
    if alone == 0:
        return alone
    if _engine_carries_sample(params, ratios[alone - 1], wheel_speed, wheel_torque, drive):
        return alone
    return _kick_down_with_sample(params, ratios, gear, wheel_speed, wheel_torque, drive)


def _engine_carries_sample(
    params: TransmissionParams,
    ratio: float,
    wheel_speed: float,
    wheel_torque: float,
    drive: DriveCapability,
) -> bool:
    """True where the gear of ``ratio`` turns the engine no faster than its highest speed and
    its full load (at its lowest speed below it: a slipping clutch) covers the gearbox input
    torque of one sample (:func:`engine_alone_delivers`, the operations of ``input_torque``)."""
    w = wheel_speed * ratio
    eta = params.efficiency
    ts = wheel_torque / (ratio * eta) if wheel_torque > 0.0 else wheel_torque * eta / ratio
    return w <= drive.engine_max_speed and ts <= drive.engine_max_torque_at(
        max(w, drive.engine_min_speed)
    )


def _kick_down_with_sample(
    params: TransmissionParams,
    ratios: Sequence[float],
    gear: int,
    wheel_speed: float,
    wheel_torque: float,
    drive: DriveCapability,
) -> int:
    """:func:`kick_down_with` of one sample (the same operations)."""
    if _gear_surely_ok_sample(params, ratios, gear, wheel_speed, wheel_torque, drive):
        return gear
    return _kick_down_all_sample(params, ratios, gear, wheel_speed, wheel_torque, drive)


def _gear_surely_ok_sample(
    params: TransmissionParams,
    ratios: Sequence[float],
    gear: int,
    wheel_speed: float,
    wheel_torque: float,
    drive: DriveCapability,
) -> bool:
    """The sufficient test of :func:`kick_down` on the scheduled gear, for one sample."""
    ratio = ratios[min(max(gear - 1, 0), len(ratios) - 1)]
    if not _engine_carries_sample(params, ratio, wheel_speed, wheel_torque, drive):
        return False
    w_s = wheel_speed * ratio
    if w_s <= 0.0:
        return True
    return drive.motor_share_ok_at(w_s)


def _kick_down_all_sample(
    params: TransmissionParams,
    ratios: Sequence[float],
    gear: int,
    wheel_speed: float,
    wheel_torque: float,
    drive: DriveCapability,
) -> int:
    """:func:`kick_down_all` of one sample (the same operations, gear by gear)."""
    eta = params.efficiency
    ok: list[bool] = []
    allowed: list[bool] = []
    margin: list[float] = []
    for number, ratio in enumerate(ratios, start=1):
        w = wheel_speed * ratio
        allow = w <= drive.engine_max_speed and number <= gear
        allowed.append(allow)
        if not allow:  # neither capable nor a candidate: its capability does not matter
            ok.append(False)
            margin.append(-math.inf)
            continue
        ts = wheel_torque / (ratio * eta) if wheel_torque > 0.0 else wheel_torque * eta / ratio
        motor_max = drive.motor_max_torque_at(w)
        capability = drive.engine_max_torque_at(max(w, drive.engine_min_speed)) + motor_max
        ok.append(ts <= capability)
        margin.append((capability - ts) * w)
    best = max((k + 1 for k, o in enumerate(ok) if o), default=0)
    arg = 0  # numpy.argmax: the first maximum, a NaN counting as the maximum
    for k, m in enumerate(margin):
        if math.isnan(m):
            arg = k
            break
        if m > margin[arg]:
            arg = k
    if best == 0 and any(allowed):
        best = arg + 1
    sched_ok = ok[max(gear - 1, 0)]
    return best if (gear > 0 and not sched_ok and best > 0) else gear
