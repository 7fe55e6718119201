"""A tiny, hand-checkable parallel hybrid for testing the energy management apart from the real
powertrain: ``FakePowertrain`` has the ``PowertrainLike`` method signatures (single gear,
quadratic engine fuel power, constant-efficiency motor, Voc/R battery with eq. 16-17).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core import cycles

F = np.float64


@dataclass(frozen=True)
class FakeDemand:
    wheel_force: Any
    wheel_speed: Any
    gear: Any
    shaft_speed: Any
    shaft_torque: Any
    power_request: Any


@dataclass(frozen=True)
class FakeResult:
    engine_torque: Any
    engine_speed: Any
    engine_on: Any
    fuel_rate: Any
    fuel_power: Any
    motor_torque: Any
    motor_speed: Any
    motor_power_electric: Any
    battery_power: Any
    battery_current: Any
    chemical_power: Any
    soc_next: Any
    brake_power: Any
    feasible: Any
    violation: Any


ENGINE_TORQUE = 1


MOTOR_TORQUE = 2


BATTERY_CURRENT = 4


SOC_RANGE = 8


DIRECTION = 16


class FakePowertrain:
    """Hand-checkable stand-in: ratio 10, r 0.3 m, 1500 kg, engine 150 N·m, motor ±60 N·m."""

    mass, r, ratio = 1500.0, 0.3, 10.0
    lhv = 42.5e6
    c1, c2, c3 = 1500.0, 2.6, 3.0e-5  # fuel power W = c1 + c2 P + c3 P²
    eta_m, eta_c, aux = 0.9, 0.95, 300.0
    q_ah = 6.0
    soc_dependent_violations = BATTERY_CURRENT | SOC_RANGE

    def __init__(self, motor_max: float = 60.0, engine_max: float = 150.0) -> None:
        self.motor_max = motor_max
        self.engine_max = engine_max

    def demand(self, speed: ArrayLike, accel: ArrayLike, slope: ArrayLike) -> FakeDemand:
        v, a, th = (np.asarray(x, dtype=F) for x in (speed, accel, slope))
        force = self.mass * a + self.mass * 9.81 * np.sin(th)
        force = force + np.where(v > 0, 0.012 * self.mass * 9.81 + 0.35 * v**2, 0.0)
        wheel_speed = v / self.r
        moving = v > 0
        gear = np.where(moving, 1, 0)
        shaft_speed = wheel_speed * self.ratio
        shaft_torque = np.where(moving, force * self.r / self.ratio, 0.0)
        return FakeDemand(
            force, wheel_speed, gear, shaft_speed, shaft_torque, shaft_torque * shaft_speed
        )

    def motor_torque_limits(self, shaft_speed: ArrayLike) -> tuple[Any, Any]:
        w = np.asarray(shaft_speed, dtype=F)
        t = np.minimum(self.motor_max, 20000.0 / np.maximum(w, 1.0))
        return -t, t

    def voc(self, soc: Any) -> Any:
        return 230.0 + 27.0 * np.asarray(soc)

    def evaluate(
        self,
        shaft_speed: ArrayLike,
        shaft_torque: ArrayLike,
        motor_torque: ArrayLike,
        soc: ArrayLike,
        dt: float = 1.0,
    ) -> FakeResult:
        w, t, m, s = np.broadcast_arrays(
            *(np.asarray(x, dtype=F) for x in (shaft_speed, shaft_torque, motor_torque, soc))
        )
        viol = np.zeros(w.shape, dtype=np.int64)
        traction = t > 0
        te = np.where(traction, t - m, 0.0)
        te = np.where(np.abs(te) < 1e-9, 0.0, te)
        viol |= np.where(traction & (te < 0), DIRECTION, 0)
        viol |= np.where(te > self.engine_max, ENGINE_TORQUE, 0)
        viol |= np.where(~traction & ((m < t - 1e-9) | (m > 1e-9)), DIRECTION, 0)
        t_lim = np.minimum(self.motor_max, 20000.0 / np.maximum(w, 1.0))
        viol |= np.where(np.abs(m) > t_lim + 1e-9, MOTOR_TORQUE, 0)
        on = te > 0
        pe = te * w
        fuel_power = np.where(on, self.c1 + self.c2 * pe + self.c3 * pe**2, 0.0)
        pm = m * w
        p_el = np.where(pm > 0, pm / self.eta_m, pm * self.eta_m)
        pb = np.where(p_el > 0, p_el / self.eta_c, p_el * self.eta_c) + self.aux
        voc = self.voc(s)
        rr = 0.5
        disc = np.maximum(voc**2 - 4 * rr * pb, 0.0)
        cur = 2 * pb / (voc + np.sqrt(disc))
        viol |= np.where((cur > 100.0) | (cur < -125.0), BATTERY_CURRENT, 0)
        s_next = s - dt * cur / (3600.0 * self.q_ah)
        viol |= np.where((s_next < 0.3) | (s_next > 0.9), SOC_RANGE, 0)
        brake = np.where(traction, 0.0, -(t - np.minimum(m, 0.0)) * w)
        return FakeResult(
            te,
            np.where(on, w, 0.0),
            on,
            fuel_power / self.lhv,
            fuel_power,
            m,
            w,
            p_el,
            pb,
            cur,
            voc * cur,
            s_next,
            np.maximum(brake, 0.0),
            viol == 0,
            viol,
        )


def short_cycle(n: int = 400) -> cycles.DriveCycle:
    c = cycles.wltc3b().window(0, n)
    # a gentle hill so that both propulsion and regeneration with slope occur
    slope = np.deg2rad(3.0) * np.sin(np.arange(n) / 60.0)
    return cycles.DriveCycle("short", c.time, c.speed, slope)
