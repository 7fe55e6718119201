"""Powertrain.demand / evaluate: hand calculations, operating modes, feasibility flags.

Hand values come from config/data and vehicle.yaml through ``reference`` (read independently).
Where a value needs the measured map itself, the test uses the ``map`` models at a map point,
so the expected number is the CSV's; the default ``fit`` models are checked for their wiring.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hev_ecms_ros.core.cycles import observed
from hev_ecms_ros.core.powertrain import Powertrain, Violation
from hev_ecms_ros.core.powertrain import transmission as trn
from hev_ecms_ros.core.scenario import scenario_cycle
from test.core.powertrain import reference as ref
from test.core.powertrain.models import with_kick_down_counting_motor, with_maps

PT = Powertrain()
PT_MAP = with_maps(PT)
PT_WITH_MOTOR = with_kick_down_counting_motor(PT)  # kick_down_counts_motor: true
R3 = ref.overall_ratios()[2]  # 36 km/h is in third gear (32.71 <= 36 < 47.93 km/h)
# 36 km/h on the flat at constant speed
F_36 = 0.013 * 1590 * 9.81 + 0.5 * 1.2 * 0.32 * 2.2 * 10.0**2  # 202.77 + 42.24 N
W_36 = 10.0 / 0.3 * R3  # 173.1 rad/s
T_36 = F_36 * 0.3 / (R3 * 0.95)  # 14.9 N·m at the gearbox input
VOC_70, RDIS_70, RCHG_70 = ref.pack_at(0.7)
W_MIN = ref.engine_speeds()[0]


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
    assert float(d.shaft_torque[2]) == pytest.approx(f_brake * 0.3 * 0.95 / R3, rel=1e-12)
    assert float(d.wheel_power[2]) == pytest.approx(f_brake * 10.0)


def test_pure_ev_step_at_a_motor_map_point_draws_eq16_current() -> None:
    # a scaled map point: 2000 rpm, 19.6 N·m of the source, inside its envelope
    w, t, loss, inside = next(
        p
        for p in ref.motor_points()
        if abs(p[0] / ref.motor_scales()[1] - 2000 * ref.RPM) < 1e-6
        and abs(p[1] / ref.motor_scales()[0] - 19.6) < 1e-9
    )
    assert inside and w == pytest.approx(315.92, abs=0.01) and t == pytest.approx(9.286, abs=1e-3)
    r = PT_MAP.evaluate(w, t, t, 0.7)
    assert not bool(r.engine_on) and float(r.fuel_rate) == 0.0 and bool(r.feasible)
    p_em = t * w + loss
    assert float(r.motor_power_electric) == pytest.approx(p_em, rel=1e-12)
    p = p_em / 0.95 + 300.0  # converter (eq. 20) and auxiliary load
    i_hand = ref.eq16_current(VOC_70, RDIS_70, p)
    assert float(r.battery_current) == pytest.approx(i_hand, rel=1e-12)
    assert float(r.chemical_power) == pytest.approx(VOC_70 * i_hand, rel=1e-12)
    assert float(r.soc_next) == pytest.approx(0.7 - i_hand / (3600 * 6), rel=1e-14)
    assert float(r.brake_power) == 0.0
    # the default (eq. 15 fit) model: the same step with the fitted loss
    rf = PT.evaluate(w, t, t, 0.7)
    assert float(rf.motor_power_electric) == pytest.approx(
        t * w + float(PT.motor.fit_loss(w, t)), rel=1e-12
    )


def test_engine_only_step_at_an_engine_map_point() -> None:
    # a scaled map point: 1997 rpm, 69.9 N·m of the source
    s_t, s_w = ref.engine_scales()
    w, t, pf = next(
        p
        for p in ref.engine_points()
        if abs(p[0] / s_w / ref.RPM - 1997.12) < 0.01 and abs(p[1] / s_t - 69.9173203) < 1e-6
    )
    r = PT_MAP.evaluate(w, t, 0.0, 0.7)
    assert bool(r.engine_on) and bool(r.feasible)
    assert float(r.fuel_power) == pytest.approx(pf, rel=1e-12)
    assert float(r.fuel_rate) == pytest.approx(pf / 42.5e6, rel=1e-12)
    # the map's efficiency: 34.3 % (the sheet's column at this point)
    assert t * w / pf == pytest.approx(0.3431, abs=1e-4)
    # the motor turns along: only its no-load loss (loss at the lowest positive torque)
    assert float(r.motor_power_electric) == pytest.approx(ref.motor_zero_torque_loss(w))
    # the default model: eq. 18 with the fitted coefficients at that speed
    rf = PT.evaluate(w, t, 0.0, 0.7)
    c1, c2, c3 = PT.fuel_coefficients(w)
    pe = t * w
    assert float(rf.fuel_power) == pytest.approx(float(c1 + c2 * pe + c3 * pe**2), rel=1e-12)
    assert float(rf.fuel_power) == pytest.approx(pf, rel=0.05)  # within the fit's error here


def test_load_point_shift_charges_battery() -> None:
    r = PT.evaluate(W_36, T_36, -30.0, 0.7)
    assert float(r.engine_torque) == pytest.approx(T_36 + 30.0)
    assert float(r.battery_current) < 0 and float(r.soc_next) > 0.7 and bool(r.feasible)


def test_standstill_stop_start() -> None:
    r = PT.evaluate(0.0, 0.0, np.array([-50.0, 0.0, 50.0]), 0.7)
    assert not np.any(r.engine_on) and np.all(r.fuel_rate == 0.0)
    assert np.all(r.motor_torque == 0.0) and np.all(r.feasible)
    i_aux = ref.eq16_current(VOC_70, RDIS_70, 300.0)  # only the auxiliary load
    np.testing.assert_allclose(r.battery_current, i_aux, rtol=1e-12)


def test_clutch_slip_below_the_engines_lowest_speed() -> None:
    # creeping at 0.5 m/s in first gear: shaft at 0.5/0.3·12.15 = 20.3 rad/s < 111 rad/s
    d = PT.demand(0.5, 0.5, 0.0)
    w, ts = float(d.shaft_speed), float(d.shaft_torque)
    assert int(d.gear) == 1 and w == pytest.approx(0.5 / 0.3 * ref.overall_ratios()[0])
    r = PT.evaluate(w, ts, 0.0, 0.7)
    assert float(r.engine_speed) == pytest.approx(W_MIN, rel=1e-12)
    assert float(r.engine_torque) == pytest.approx(ts)
    assert float(r.clutch_slip_power) == pytest.approx(ts * (W_MIN - w))
    c1, c2, c3 = PT.fuel_coefficients(W_MIN)
    pe = ts * W_MIN
    assert float(r.fuel_power) == pytest.approx(float(c1 + c2 * pe + c3 * pe**2))


def test_regenerative_braking_and_friction_brake() -> None:
    d = PT.demand(15.0, -2.0, 0.0)  # hard braking at 54 km/h, gear 4
    w, ts = float(d.shaft_speed), float(d.shaft_torque)
    assert int(d.gear) == 4
    t_min, _ = PT.motor_torque_limits(w, 0.5)  # within the battery's charge limit at 50 %
    assert ts < float(t_min)  # more braking than the motor and battery can take
    r = PT.evaluate(w, ts, t_min, 0.5)
    assert not bool(r.engine_on) and bool(r.feasible) and float(r.fuel_rate) == 0.0
    assert float(r.battery_current) < 0.0
    # friction brake at the wheels: wheel power minus what reaches the motor through the gearbox
    wheel_power = float(d.wheel_power)
    assert float(r.brake_power) == pytest.approx(float(t_min) * w / 0.95 - wheel_power)
    all_friction = PT.evaluate(w, ts, 0.0, 0.5)
    assert float(all_friction.brake_power) == pytest.approx(-wheel_power)


def _full_load(w: float) -> float:
    pts = ref.full_load_scaled()
    return ref.interp(w, [a for a, _ in pts], [b for _, b in pts])


def test_kick_down_on_steep_climb() -> None:
    v, a, slope = 94.2 / 3.6, 0.5, math.radians(9.2)  # accelerating up a 9.2° climb
    # by hand: 795 (accel) + 2494 (grade) + 200 (rolling) + 289 (drag, 0.4224·v²) = 3778 N
    f = (
        1590 * a
        + 1590 * 9.81 * math.sin(slope)
        + 0.013 * 1590 * 9.81 * math.cos(slope)
        + 0.4224 * v**2
    )
    assert f == pytest.approx(3778.0, abs=1.0)
    ratios = ref.overall_ratios()
    w = [v / 0.3 * g for g in ratios]
    t = [f * 0.3 / (g * 0.95) for g in ratios]
    # the most the battery gives the motor at soc_min 0.3: 100 A, aux load, converter
    voc, r_dis, _ = ref.pack_at(0.3)
    p_em_max = (voc * 100.0 - r_dis * 100.0**2 - 300.0) * 0.95
    # sixth (scheduled, > 86.27 km/h) to third cannot deliver even with a lossless motor at
    # that power; second can with the engine alone (and stays below 708 rad/s)
    for g in (5, 4, 3, 2):  # indices of gears 6..3
        assert t[g] > _full_load(w[g]) + min(p_em_max / w[g], 130.0), g + 1
    assert t[1] <= _full_load(w[1]) and w[1] <= ref.engine_speeds()[-1]
    no_kick = Powertrain(
        replace(PT.params, transmission=replace(PT.params.transmission, power_downshift=False))
    )
    d6 = no_kick.demand(v, a, slope)
    assert int(d6.gear) == 6 and float(d6.shaft_torque) == pytest.approx(t[5])
    r6 = no_kick.evaluate(
        d6.shaft_speed, d6.shaft_torque, no_kick.motor_torque_limits(d6.shaft_speed)[1], 0.7
    )
    assert int(r6.violation) & Violation.DEMAND
    d = PT.demand(v, a, slope)
    assert int(d.gear) == 2 and float(d.shaft_speed) == pytest.approx(w[1])
    r = PT.evaluate(d.shaft_speed, d.shaft_torque, 0.0, 0.7)
    assert bool(r.feasible)


def test_kick_down_counting_on_the_engine_alone_by_hand() -> None:
    """8 % at 75 km/h, steady: fifth is scheduled (62.24 <= 75 < 86.27 km/h); the engine alone
    falls short in fifth but not in fourth. The default rule (``kick_down_counts_motor:
    false``) takes fourth, which the engine alone meets; the engine + motor rule keeps fifth."""
    v, slope = 75.0 / 3.6, math.atan(0.08)
    f = 1590 * 9.81 * math.sin(slope) + 0.013 * 1590 * 9.81 * math.cos(slope) + 0.4224 * v**2
    ratios = ref.overall_ratios()
    w = [v / 0.3 * g for g in ratios]
    t = [f * 0.3 / (g * 0.95) for g in ratios]
    assert t[4] > _full_load(w[4])  # fifth: 178 N·m against ~144 N·m
    assert t[3] <= _full_load(w[3]) and w[3] <= ref.engine_speeds()[-1]  # fourth: within
    assert not PT.params.transmission.kick_down_counts_motor  # the default config
    d = PT.demand(v, 0.0, slope)
    assert int(d.gear) == 4
    assert float(d.shaft_speed) == pytest.approx(w[3], rel=1e-12)
    assert float(d.shaft_torque) == pytest.approx(t[3], rel=1e-12)
    # near the window's bottom the engine alone delivers there: feasible with the motor idle
    assert bool(PT.evaluate(d.shaft_speed, d.shaft_torque, 0.0, 0.31).feasible)
    d5 = PT_WITH_MOTOR.demand(v, 0.0, slope)
    assert int(d5.gear) == 5
    r5 = PT_WITH_MOTOR.evaluate(d5.shaft_speed, d5.shaft_torque, 0.0, 0.31)
    assert int(r5.violation) & Violation.ENGINE_TORQUE


@pytest.mark.parametrize(("scenario", "road"), [(1, "pass"), (2, "descent")])
def test_engine_and_motor_kick_down_is_the_all_gears_check(scenario: int, road: str) -> None:
    """The engine + motor rule's demand is the kick-down by the check over every gear on every
    sample (``kick_down_all``), bit for bit; the default (engine alone first) differs."""
    c = observed(scenario_cycle(scenario, road=road))
    d = PT_WITH_MOTOR.demand(c.speed, c.accel, c.slope)
    tr = PT_WITH_MOTOR.params.transmission
    wheel_speed = c.speed / 0.3
    wheel_torque = d.wheel_force * 0.3
    with np.errstate(invalid="ignore"):
        gear = trn.kick_down_all(
            tr,
            trn.select_gear(tr, c.speed),
            wheel_speed,
            wheel_torque,
            PT_WITH_MOTOR.drive_capability,
        )
    np.testing.assert_array_equal(d.gear, gear)
    ratio = np.concatenate(([0.0], ref.overall_ratios()))[gear]
    np.testing.assert_array_equal(d.shaft_speed, wheel_speed * ratio)
    assert np.count_nonzero(PT.demand(c.speed, c.accel, c.slope).gear != gear) > 0


@pytest.mark.parametrize(("soc", "max_charge_current"), [(0.5, 125.0), (0.7, 125.0), (0.7, 30.0)])
def test_battery_aware_motor_limits(soc: float, max_charge_current: float) -> None:
    p = PT.params
    pt = Powertrain(replace(p, battery=replace(p.battery, max_charge_current=max_charge_current)))
    w = np.array([150.0, 300.0, 600.0])
    env_min, env_max = pt.motor_torque_limits(w)
    t_min, t_max = pt.motor_torque_limits(w, soc)
    assert np.all(t_max <= env_max) and np.all(t_min >= env_min)
    r_hi = pt.evaluate(w, 0.0, t_max, soc)
    r_lo = pt.evaluate(w, 0.0, t_min, soc)
    # by hand: discharge 100 A binds; charge min(fixed, (V_max − Voc)/R_chg)
    voc, _, r_chg = ref.pack_at(soc)
    i_chg = min(max_charge_current, (ref.pack_window()[1] - voc) / r_chg)
    assert i_chg < 125.0  # at these SoCs the 3.9 V cell limit is below the fixed 125 A
    hi_bound = t_max < env_max - 1e-9
    lo_bound = t_min > env_min + 1e-9
    assert hi_bound.all() and lo_bound.any()
    np.testing.assert_allclose(r_hi.battery_current[hi_bound], 100.0, rtol=1e-9)
    np.testing.assert_allclose(r_lo.battery_current[lo_bound], -i_chg, rtol=1e-9)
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
        ((750.0, 20.0, 0.0, 0.7), Violation.ENGINE_SPEED),  # above 708 rad/s
        ((300.0, 116.0, 116.0, 0.31), Violation.BATTERY_CURRENT),  # ~160 A at 35 kW
        # charging 120 N·m at 173 rad/s: 45 A > 41.3 A, the 3.9 V cell limit at 70 %
        ((W_36, -120.0, -120.0, 0.7), Violation.BATTERY_CURRENT),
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


def test_charge_within_the_voltage_window_is_feasible() -> None:
    r = PT.evaluate(W_36, -60.0, -60.0, 0.7)  # ~29 A of charge
    assert bool(r.feasible) and -41.3 < float(r.battery_current) < 0.0
    assert float(r.battery_voltage) <= ref.pack_window()[1]


def test_battery_power_beyond_voc2_over_4r_is_flagged_not_nan() -> None:
    p = PT.params
    n = len(p.battery.soc_breakpoints)
    weak = replace(p, battery=replace(p.battery, resistance_discharge=(5.0,) * n))
    r = Powertrain(weak).evaluate(300.0, 116.0, 116.0, 0.7)  # ~42 kW > 243²/20 = 3.0 kW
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


@pytest.mark.slow
@pytest.mark.parametrize("pt", [PT, PT_WITH_MOTOR], ids=["engine-alone", "engine+motor"])
def test_kick_down_gear_is_the_rule_gear_by_gear(pt: Powertrain) -> None:
    """The gear of ``demand`` on seeded random demands (many kick-downs, standstills, coasting)
    is the documented rule worked out one sample and one gear at a time with the public maps.
    Engine + motor: the scheduled gear if its engine full load + motor share at soc_min covers
    the torque, else the highest capable gear below it, else the allowed gear that falls least
    short in power. Engine alone first (the default): the highest gear up to the scheduled one
    whose engine full load alone covers the torque, where one exists; else the engine + motor
    rule's gear."""
    from hev_ecms_ros.core.powertrain import transmission as trn

    p = pt.params
    tr, eng = p.transmission, p.engine
    rng = np.random.default_rng(11)
    n = 400
    v = rng.uniform(0.0, 45.0, n)
    v[::9] = 0.0
    a = rng.uniform(-3.0, 3.5, n)
    slope = rng.uniform(-0.15, 0.15, n)
    d = pt.demand(v, a, slope)
    sched = trn.select_gear(tr, v)
    n_alone = 0
    for k in range(n):
        one = pt.demand(v[k], a[k], slope[k])
        assert int(one.gear) == int(d.gear[k])
        g0 = int(sched[k])
        if g0 == 0:
            assert int(d.gear[k]) == 0
            continue
        wheel_w = float(d.wheel_speed[k])
        wheel_t = float(d.wheel_force[k]) * p.body.wheel_radius
        capable, margins, alone = {}, {}, {}
        for g in range(1, g0 + 1):
            ratio = float(tr.ratios[g - 1])
            w = wheel_w * ratio
            if w > eng.max_speed:
                continue
            ts = float(trn.input_torque(tr, wheel_t, ratio))
            full = float(PT.engine_max_torque(max(w, eng.min_speed)))
            cap = full + float(PT.motor_torque_limits(w, p.battery.soc_min)[1])
            capable[g] = ts <= cap
            margins[g] = (cap - ts) * w
            alone[g] = ts <= full
        if capable.get(g0):
            want = g0
        elif any(capable.values()):
            want = max(g for g, ok in capable.items() if ok)
        elif margins:
            want = max(margins, key=lambda g: (margins[g], -g))
        else:
            want = g0
        if not tr.kick_down_counts_motor and any(alone.values()):
            best_alone = max(g for g, ok in alone.items() if ok)
            n_alone += best_alone != want
            want = best_alone
        assert int(d.gear[k]) == want, (k, v[k], a[k], slope[k])
    assert np.count_nonzero(d.gear != sched) > 20  # the random demands do kick down
    if not tr.kick_down_counts_motor:
        assert n_alone > 0  # and the two rules differ on some of them


def test_kick_down_check_on_the_failing_samples_only_equals_the_check_on_all() -> None:
    # demand runs the all-gears check only where the scheduled-gear test fails; on every
    # sample of mixed random demands (some pass, some fail, standstills) the check over all
    # samples gives the same gears, for engine + motor (kick_down_counts_motor: true) and for
    # the engine alone (the default's first check)
    from hev_ecms_ros.core.powertrain import transmission as trn

    rng = np.random.default_rng(3)
    n = 600
    v = rng.uniform(0.0, 45.0, n)
    v[::7] = 0.0
    a = rng.uniform(-3.0, 3.5, n)
    slope = rng.uniform(-0.15, 0.15, n)
    d = PT_WITH_MOTOR.demand(v, a, slope)
    body = PT.params.body
    tr = PT_WITH_MOTOR.params.transmission
    gear = trn.select_gear(tr, v)
    wheel_w = v / body.wheel_radius
    wheel_t = np.asarray(d.wheel_force) * body.wheel_radius
    every = trn.kick_down_all(tr, gear, wheel_w, wheel_t, PT_WITH_MOTOR.drive_capability)
    np.testing.assert_array_equal(d.gear, every)
    assert 0 < np.count_nonzero(d.gear != gear) < n // 2  # both kinds of samples were there
    alone = trn.EngineAlone(PT.drive_capability)
    np.testing.assert_array_equal(
        trn.kick_down_with(tr, gear, wheel_w, wheel_t, alone),
        trn.kick_down_all(tr, gear, wheel_w, wheel_t, alone),
    )


@pytest.mark.parametrize("pt", [PT, PT_MAP], ids=["fit", "map"])
def test_electric_power_at_fixed_speeds_equals_electric_power(pt: Powertrain) -> None:
    # the torque inversions evaluate P_em(w, ·) at fixed speeds many times; the function they
    # use gives electric_power's numbers to the bit (standstill, both quadrants, 2-D shapes)
    rng = np.random.default_rng(8)
    w = rng.uniform(0.0, 900.0, (40, 6))
    w[::5] = 0.0
    power = pt.motor.electric_power_at(w)
    for _ in range(5):
        t = rng.uniform(-300.0, 300.0, w.shape)
        t[::3, ::2] = 0.0
        np.testing.assert_array_equal(power(t), pt.motor.electric_power(w, t))
