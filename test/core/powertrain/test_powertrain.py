"""Powertrain.demand / evaluate: hand calculations, operating modes, feasibility flags."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hev_ecms_ros.core.powertrain import Powertrain, Violation

PT = Powertrain()
# 36 km/h on the flat at constant speed: third gear (ratio 6.3)
F_36 = 0.013 * 1590 * 9.81 + 0.5 * 1.2 * 0.32 * 2.2 * 10.0**2  # 202.77 + 42.24 N
W_36 = 10.0 / 0.3 * 6.3  # 210 rad/s
T_36 = F_36 * 0.3 / (6.3 * 0.95)  # 12.28 N·m at the gearbox input


def test_demand_by_hand() -> None:
    d = PT.demand([10.0, 0.0, 10.0], [0.0, 0.0, -1.0], [0.0, 0.05, 0.0])
    assert d.gear.tolist() == [3, 0, 3]
    np.testing.assert_allclose(d.shaft_speed, [W_36, 0.0, W_36])
    assert float(d.shaft_torque[0]) == pytest.approx(T_36, rel=1e-12)
    assert float(d.power_request[0]) == pytest.approx(F_36 * 10.0 / 0.95, rel=1e-12)
    # standstill on a slope: held by the brakes, nothing asked of the shaft
    assert float(d.shaft_torque[1]) == 0.0 and float(d.power_request[1]) == 0.0
    # braking at 1 m/s²: the gearbox passes 0.95 of the wheel torque to the shaft
    f_brake = F_36 - 1590 * 1.0
    assert float(d.shaft_torque[2]) == pytest.approx(f_brake * 0.3 * 0.95 / 6.3, rel=1e-12)
    assert float(d.wheel_power[2]) == pytest.approx(f_brake * 10.0)


def test_pure_ev_step_draws_eq16_current() -> None:
    r = PT.evaluate(W_36, T_36, T_36, 0.7)
    assert not bool(r.engine_on) and float(r.fuel_rate) == 0.0 and bool(r.feasible)
    # motor electric power: T·w + 200 + 2.0·w + 0.004·w² + 0.35·T²
    p_em = T_36 * W_36 + 200 + 2.0 * W_36 + 0.004 * W_36**2 + 0.35 * T_36**2
    p = p_em / 0.95 + 300.0  # converter (eq. 20) and auxiliary load
    voc, res = 251.0, 0.33  # tables at SoC 0.7 (249/253 V, 0.36/0.30 Ω discharge)
    i_hand = (voc - math.sqrt(voc**2 - 4 * res * p)) / (2 * res)
    assert float(r.battery_current) == pytest.approx(i_hand, rel=1e-12)
    assert float(r.soc_next) == pytest.approx(0.7 - i_hand / (3600 * 6), rel=1e-14)
    assert float(r.brake_power) == 0.0


def test_engine_only_step_fuel_from_eq18() -> None:
    r = PT.evaluate(W_36, T_36, 0.0, 0.7)
    assert bool(r.engine_on) and bool(r.feasible)
    c1, c2, c3 = PT.fuel_coefficients(W_36)
    pe = T_36 * W_36
    assert float(r.fuel_power) == pytest.approx(float(c1 + c2 * pe + c3 * pe**2), rel=1e-12)
    assert float(r.fuel_rate) == pytest.approx(float(r.fuel_power) / 42.5e6, rel=1e-12)
    # motor idles along: only its no-load loss plus the aux load
    assert float(r.motor_power_electric) == pytest.approx(200 + 2 * W_36 + 0.004 * W_36**2)


def test_load_point_shift_charges_battery() -> None:
    r = PT.evaluate(W_36, T_36, -30.0, 0.7)
    assert float(r.engine_torque) == pytest.approx(T_36 + 30.0)
    assert float(r.battery_current) < 0 and float(r.soc_next) > 0.7 and bool(r.feasible)


def test_standstill_stop_start() -> None:
    r = PT.evaluate(0.0, 0.0, np.array([-50.0, 0.0, 50.0]), 0.7)
    assert not np.any(r.engine_on) and np.all(r.fuel_rate == 0.0)
    assert np.all(r.motor_torque == 0.0) and np.all(r.feasible)
    # only the 300 W auxiliary load: I = (251 - sqrt(251² - 4·0.33·300)) / 0.66
    i_aux = (251.0 - math.sqrt(251.0**2 - 4 * 0.33 * 300.0)) / (2 * 0.33)
    np.testing.assert_allclose(r.battery_current, i_aux, rtol=1e-12)


def test_clutch_slip_below_idle() -> None:
    # creeping at 0.5 m/s in first gear: shaft at 0.5/0.3·17 = 28.3 rad/s, below idle
    d = PT.demand(0.5, 0.5, 0.0)
    w, ts = float(d.shaft_speed), float(d.shaft_torque)
    assert int(d.gear) == 1 and w == pytest.approx(0.5 / 0.3 * 17)
    r = PT.evaluate(w, ts, 0.0, 0.7)
    assert float(r.engine_speed) == 100.0 and float(r.engine_torque) == pytest.approx(ts)
    assert float(r.clutch_slip_power) == pytest.approx(ts * (100.0 - w))
    c1, c2, c3 = PT.fuel_coefficients(100.0)
    pe = ts * 100.0
    assert float(r.fuel_power) == pytest.approx(float(c1 + c2 * pe + c3 * pe**2))


def test_regenerative_braking_and_friction_brake() -> None:
    d = PT.demand(15.0, -2.0, 0.0)  # hard braking at 54 km/h, gear 4
    w, ts = float(d.shaft_speed), float(d.shaft_torque)
    t_min, _ = PT.motor_torque_limits(w)
    assert ts < float(t_min)  # more braking than the motor can take
    r = PT.evaluate(w, ts, t_min, 0.7)
    assert not bool(r.engine_on) and bool(r.feasible) and float(r.fuel_rate) == 0.0
    assert float(r.battery_current) < 0.0
    # friction brake at the wheels: wheel power minus what reaches the motor through the gearbox
    wheel_power = float(d.wheel_power)
    assert float(r.brake_power) == pytest.approx(float(t_min) * w / 0.95 - wheel_power)
    all_friction = PT.evaluate(w, ts, 0.0, 0.7)
    assert float(all_friction.brake_power) == pytest.approx(-wheel_power)


def test_kick_down_on_steep_climb() -> None:
    from dataclasses import replace

    v, a, slope = 94.2 / 3.6, 0.5, math.radians(9.2)  # accelerating up a 9.2° climb
    # by hand: 795 (accel) + 2494 (grade) + 200 (rolling) + 289 (drag, 0.4224·v²) = 3778 N
    f = (
        1590 * a
        + 1590 * 9.81 * math.sin(slope)
        + 0.013 * 1590 * 9.81 * math.cos(slope)
        + 0.4224 * v**2
    )
    assert f == pytest.approx(3778.0, abs=1.0)
    # sixth gear (3.5): shaft 305 rad/s needs 341 N·m > engine 178 + motor 35 kW/305 = 115
    t6 = f * 0.3 / (3.5 * 0.95)
    assert t6 > 178.3 + 35e3 / (v / 0.3 * 3.5)
    no_kick = Powertrain(
        replace(PT.params, transmission=replace(PT.params.transmission, power_downshift=False))
    )
    d6 = no_kick.demand(v, a, slope)
    assert int(d6.gear) == 6 and float(d6.shaft_torque) == pytest.approx(t6)
    r6 = no_kick.evaluate(
        d6.shaft_speed, d6.shaft_torque, no_kick.motor_torque_limits(d6.shaft_speed)[1], 0.7
    )
    assert int(r6.violation) & Violation.DEMAND
    # kick-down: fifth (3.7) needs 322 > 179 + 108 N·m. Fourth (4.6) needs 259 N·m, i.e.
    # 76 N·m = 30.6 kW from the motor, more than the battery gives at soc_min 0.3:
    # (241 V·100 A − 0.7 Ω·(100 A)² − 300 W)·0.95 = 15.9 kW. Third (6.3) needs 189 N·m at
    # 550 rad/s: 183 N·m engine + 6 N·m motor.
    d = PT.demand(v, a, slope)
    assert int(d.gear) == 3 and float(d.shaft_speed) == pytest.approx(v / 0.3 * 6.3)
    t_max = PT.motor_torque_limits(d.shaft_speed, 0.7)[1]
    r = PT.evaluate(d.shaft_speed, d.shaft_torque, t_max, 0.7)
    assert bool(r.feasible)


@pytest.mark.parametrize("max_charge_current", [125.0, 50.0])
def test_battery_aware_motor_limits(max_charge_current: float) -> None:
    from dataclasses import replace

    p = PT.params
    pt = Powertrain(replace(p, battery=replace(p.battery, max_charge_current=max_charge_current)))
    w = np.array([150.0, 300.0, 600.0])
    env_min, env_max = pt.motor_torque_limits(w)
    t_min, t_max = pt.motor_torque_limits(w, 0.7)
    assert np.all(t_max <= env_max) and np.all(t_min >= env_min)
    r_hi = pt.evaluate(w, 0.0, t_max, 0.7)
    r_lo = pt.evaluate(w, 0.0, t_min, 0.7)
    # where the battery binds, the limit sits exactly on the current limit (100 A / -I_chg)
    hi_bound = t_max < env_max - 1e-9
    lo_bound = t_min > env_min + 1e-9
    # 35 kW of motoring needs > 100 A; generating 35 kW stays below 125 A but not below 50 A
    assert hi_bound.all() and lo_bound.any() == (max_charge_current == 50.0)
    np.testing.assert_allclose(r_hi.battery_current[hi_bound], 100.0, rtol=1e-9)
    np.testing.assert_allclose(r_lo.battery_current[lo_bound], -max_charge_current, rtol=1e-9)
    # and the limits themselves carry no battery violation
    bat_flags = Violation.BATTERY_CURRENT | Violation.BATTERY_POWER
    assert not np.any(r_hi.violation & bat_flags) and not np.any(r_lo.violation & bat_flags)


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        ((W_36, T_36, 140.0, 0.7), Violation.MOTOR_TORQUE),
        ((W_36, 180.0, -20.0, 0.7), Violation.ENGINE_TORQUE),  # engine asked for 200 N·m
        ((W_36, T_36, T_36 + 5.0, 0.7), Violation.ENGINE_NEGATIVE),
        ((W_36, -20.0, 10.0, 0.7), Violation.ENGINE_NEGATIVE),  # motoring against the brake
        ((750.0, 20.0, 0.0, 0.7), Violation.ENGINE_SPEED),
        ((300.0, 116.0, 116.0, 0.31), Violation.BATTERY_CURRENT),  # ~160 A at 35 kW
        ((W_36, T_36, T_36, 0.3), Violation.SOC_LIMIT),  # discharging below soc_min
        ((W_36, -100.0, -100.0, 0.9), Violation.SOC_LIMIT),  # charging above soc_max
        ((W_36, 400.0, 100.0, 0.7), Violation.DEMAND),
    ],
)
def test_each_violation_is_flagged(
    args: tuple[float, float, float, float], flag: Violation
) -> None:
    r = PT.evaluate(*args)
    assert int(r.violation) & flag and not bool(r.feasible)


def test_battery_power_beyond_voc2_over_4r_is_flagged_not_nan() -> None:
    from dataclasses import replace

    p = PT.params
    weak = replace(p, battery=replace(p.battery, resistance_discharge=(5.0,) * 6))
    r = Powertrain(weak).evaluate(300.0, 116.0, 116.0, 0.7)  # ~42 kW > 251²/20 = 3.2 kW
    assert int(r.violation) & Violation.BATTERY_POWER
    assert np.isfinite(float(r.battery_current)) and np.isfinite(float(r.soc_next))


def test_soc_limit_allows_recovery() -> None:
    # below soc_min, a charging step is allowed (it moves back towards the window)
    r = PT.evaluate(W_36, T_36, -30.0, 0.29)
    assert bool(r.feasible)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: PT.demand([1.0, -1.0], 0.0, 0.0), "speed: negative"),
        (lambda: PT.demand([1.0, float("nan")], 0.0, 0.0), "speed: contains NaN"),
        (lambda: PT.demand([1.0, 2.0], [0.0, 0.0, 0.0], 0.0), "do not broadcast"),
        (lambda: PT.evaluate(100.0, 10.0, 0.0, 1.2), "soc: must lie in"),
        (lambda: PT.evaluate(-1.0, 10.0, 0.0, 0.5), "shaft_speed: negative"),
        (lambda: PT.evaluate(100.0, 10.0, float("inf"), 0.5), "motor_torque: contains NaN"),
        (lambda: PT.evaluate(100.0, 10.0, 0.0, 0.5, dt=0.0), "dt: must be"),
        (lambda: PT.evaluate(np.ones(3), 1.0, np.ones(4), 0.5), "do not broadcast"),
    ],
)
def test_bad_input_raises(call: object, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()  # type: ignore[operator]
