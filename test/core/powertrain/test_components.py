"""Engine (eq. 13/18), motor (eq. 14-15), battery (eq. 16-17) and gearbox against their data.

Every reference value is computed from config/data/*.csv and vehicle.yaml by
``test.core.powertrain.reference`` (csv module, definitions), not by the model.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hev_ecms_ros.core.powertrain import Engine, Motor, load_vehicle_params
from hev_ecms_ros.core.powertrain import battery as bat
from hev_ecms_ros.core.powertrain import motor as mot
from hev_ecms_ros.core.powertrain import transmission as trn
from test.core.powertrain import reference as ref

P = load_vehicle_params()
ENGINE = Engine(P.engine)
ENGINE_MAP = Engine(replace(P.engine, fuel_model="map"))
MOTOR = Motor(P.motor)
MOTOR_MAP = Motor(replace(P.motor, loss_model="map"))
W_MIN, W_MAX = ref.engine_speeds()[0], ref.engine_speeds()[-1]

# Eq. 18 fit error on the measured points, as documented in docs/design_decisions.md
ENGINE_FIT_MAX_REL, ENGINE_FIT_MEAN_REL = 0.121, 0.0206
# Eq. 15 (per quadrant) fit error on the points inside the source envelope, W
MOTOR_FIT_RMS_W, MOTOR_FIT_MAX_W = 90.0, 400.0


def test_scale_factors_follow_the_ratings() -> None:
    s_t, s_w = ref.engine_scales()
    assert (P.engine.torque_scale, P.engine.speed_scale) == pytest.approx((s_t, s_w), rel=1e-12)
    assert (s_t, s_w) == pytest.approx((183 / 200.1111, 1.22961), rel=1e-5)
    m_t, m_w = ref.motor_scales()
    assert (P.motor.torque_scale, P.motor.speed_scale) == pytest.approx((m_t, m_w), rel=1e-12)
    assert (m_t, m_w) == pytest.approx((130 / 274.4, 1.50839), rel=1e-5)
    # the engine runs over the scaled map speeds: 862..5500 rpm x 1.2296
    assert (P.engine.min_speed, P.engine.max_speed) == pytest.approx((W_MIN, W_MAX), rel=1e-12)
    assert W_MIN / ref.RPM == pytest.approx(862.09 * s_w, rel=1e-5)


def test_engine_full_load_is_the_scaled_curve() -> None:
    curve = ref.full_load_scaled()
    ws = np.array([w for w, _ in curve])
    ts = np.array([t for _, t in curve])
    inside = (ws >= W_MIN) & (ws <= W_MAX)
    np.testing.assert_allclose(ENGINE.max_torque(ws[inside]), ts[inside], rtol=1e-12)
    w = np.linspace(W_MIN, W_MAX, 20001)
    t = ENGINE.max_torque(w)
    assert t.max() <= 183.0 + 1e-12  # Table 1 peak torque, at 4100 rpm x 1.2296 (inside)
    assert float(ENGINE.max_torque(429.29928253128662 * ref.engine_scales()[1])) == pytest.approx(
        183.0, rel=1e-12
    )
    # the scaled curve reaches 130 kW only above the map (7378 rpm); at its top speed 122 kW
    assert max(a * b for a, b in curve) == pytest.approx(130e3, rel=1e-12)
    assert float(t[-1] * w[-1]) == pytest.approx(122.27e3, rel=1e-3)
    assert float(ENGINE.max_torque(W_MAX + 1.0)) == 0.0
    assert float(ENGINE.max_torque(W_MIN - 1.0)) == 0.0


def test_engine_map_model_reproduces_the_map() -> None:
    pts = ref.engine_points()
    w, t, pf = (np.array(col) for col in zip(*pts, strict=True))
    np.testing.assert_allclose(ENGINE_MAP.fuel_power(w, t), pf, rtol=1e-12)
    # between two torques of one map speed: linear (1997 rpm, 69.9 and 79.9 N·m source)
    k = [i for i, (a, b, _) in enumerate(pts) if a == w[200] and b > 60 * P.engine.torque_scale]
    i, j = k[0], k[1]
    mid = float(ENGINE_MAP.fuel_power(w[i], 0.5 * (t[i] + t[j])))
    assert mid == pytest.approx(0.5 * (pf[i] + pf[j]), rel=1e-12)


def test_engine_fit_reproduces_the_map_within_the_documented_error() -> None:
    w, t, pf = (np.array(col) for col in zip(*ref.engine_points(), strict=True))
    rel = ENGINE.fuel_power(w, t) / pf - 1.0
    assert np.max(np.abs(rel)) <= ENGINE_FIT_MAX_REL
    assert np.mean(np.abs(rel)) <= ENGINE_FIT_MEAN_REL
    # and not better than documented by a margin (the documented figure is the measured one)
    assert np.max(np.abs(rel)) > ENGINE_FIT_MAX_REL - 0.005
    c1, c2, c3 = ENGINE.fuel_coefficients(np.array(ref.engine_speeds()))
    assert np.all(c3 >= 0.0) and np.all(c2 > 0.0) and np.all(c1 > 0.0)  # eq. 21 convex


def test_engine_efficiency_of_the_map() -> None:
    # peak brake efficiency of the measured points (test-fuel LHV): 37.0 % at 3000 rpm, 130 N·m
    eff = [w * t / pf for w, t, pf in ref.engine_points()]
    assert max(eff) == pytest.approx(0.3703, abs=5e-4)
    w = np.linspace(W_MIN, W_MAX, 200)[:, None]
    t = np.linspace(1.0, 183.0, 200)[None, :]
    ok = t <= ENGINE.max_torque(w)
    assert 0.368 < (t * w / ENGINE_MAP.fuel_power(w, t))[ok].max() <= max(eff) + 1e-9
    assert 0.34 < (t * w / ENGINE.fuel_power(w, t))[ok].max() < max(eff)


def test_motor_envelope() -> None:
    m = P.motor
    w = np.array([0.0, 100.0, 269.23, 350.0, 700.0])
    np.testing.assert_allclose(
        mot.torque_limit(m, w), [130.0, 130.0, 130.0, 35e3 / 350.0, 35e3 / 700.0], rtol=1e-4
    )


def test_motor_map_model_reproduces_the_loss_map() -> None:
    w, t, loss, _ = (np.array(col) for col in zip(*ref.motor_points(), strict=True))
    np.testing.assert_allclose(MOTOR_MAP.loss(w, t), loss, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(MOTOR_MAP.electric_power(w, t), t * w + loss, rtol=1e-9)
    # the source's efficiencies at their (scaled) points, both quadrants
    eta = np.array([r["efficiency"] for r in ref.rows("motor_efficiency_map.csv")])
    np.testing.assert_allclose(MOTOR_MAP.efficiency(w, t), eta, rtol=1e-9)
    # zero torque: the loss at the lowest positive torque (the source's rule), at any speed
    for speed in (50.0, 200.0, 315.9, 500.0, 2000.0):
        assert float(MOTOR_MAP.no_load_loss(speed)) == pytest.approx(
            ref.motor_zero_torque_loss(speed), rel=1e-9
        )
        assert float(MOTOR.no_load_loss(speed)) == pytest.approx(
            ref.motor_zero_torque_loss(speed), rel=1e-9
        )
    # the no-load loss is ~0.3 kW at 300 rad/s, not the first version's 1.16 kW
    assert 250.0 < ref.motor_zero_torque_loss(300.0) < 350.0
    assert float(MOTOR.electric_power(0.0, 50.0)) == 0.0  # de-energised at standstill


def test_motor_fit_reproduces_the_map_within_the_documented_error() -> None:
    pts = [p for p in ref.motor_points() if p[3]]  # inside the source envelope
    w, t, loss, _ = (np.array(col) for col in zip(*pts, strict=True))
    err = MOTOR.loss(w, t) - loss
    assert float(np.sqrt(np.mean(err**2))) <= MOTOR_FIT_RMS_W
    assert float(np.max(np.abs(err))) <= MOTOR_FIT_MAX_W
    # eq. 15's fit passes through the zero-torque value of every map speed
    for speed in sorted(set(w.tolist())):
        assert float(MOTOR.loss(speed, 0.0)) == pytest.approx(
            ref.motor_zero_torque_loss(speed), rel=1e-12
        )
    u4, _, _ = MOTOR.quadratic_coefficients(np.array(sorted(set(w.tolist()))), 1.0)
    assert np.all(u4 >= 0.0)


def test_motor_efficiency_peak() -> None:
    w = np.linspace(5.0, W_MAX, 300)[:, None]
    t = np.linspace(-130.0, 130.0, 261)[None, :]
    ok = np.abs(t) <= mot.torque_limit(P.motor, w)
    eta = MOTOR_MAP.efficiency(w, t)
    # the source's best efficiency is 96.4 %; interpolated losses cannot beat the best point
    best = max(r["efficiency"] for r in ref.rows("motor_efficiency_map.csv"))
    assert best == pytest.approx(0.9639)
    assert 0.94 <= eta[ok].max() <= best + 1e-9


def test_battery_eq16_by_hand() -> None:
    b = P.battery
    soc_bp, voc_t, rdis_t, rchg_t = ref.pack_tables()
    assert b.open_circuit_voltage == pytest.approx(voc_t, rel=1e-12)
    voc, r_dis, r_chg = ref.pack_at(0.7)
    # 66 × the cell: halfway between 3.616 V (0.6) and 3.752 V (0.8)
    assert voc == pytest.approx(66 * (3.616 + 3.752) / 2)
    assert float(bat.open_circuit_voltage(b, 0.7)) == pytest.approx(voc, rel=1e-12)
    assert float(bat.resistance(b, 0.7, True)) == pytest.approx(r_dis, rel=1e-12)
    assert float(bat.resistance(b, 0.7, False)) == pytest.approx(r_chg, rel=1e-12)
    for p_w, r in ((10e3, r_dis), (-15e3, r_chg)):
        i_hand = ref.eq16_current(voc, r, p_w)
        i, ok = bat.current(voc, r, p_w)
        assert bool(ok) and float(i) == pytest.approx(i_hand, rel=1e-12)
        assert voc * float(i) == pytest.approx(p_w + r * float(i) ** 2, rel=1e-12)
    i, ok = bat.current(voc, r_dis, 60e3)  # beyond Voc²/(4R) = 42 kW: flagged, finite
    assert not bool(ok) and float(i) == pytest.approx(voc / (2 * r_dis))
    assert float(bat.soc_next(b, 0.7, 20.0, 1.0)) == pytest.approx(0.7 - 20 / 21600)
    assert voc_t[0] == pytest.approx(206.184) and voc_t[-1] == pytest.approx(257.268)
    assert soc_bp == [0.0, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0]
    assert (rdis_t[4], rchg_t[4]) == pytest.approx((66 * 0.00505, 66 * 0.00463))


def test_battery_voltage_window_limits_the_current() -> None:
    b = P.battery
    v_min, v_max = ref.pack_window()
    assert (b.min_voltage, b.max_voltage) == pytest.approx((132.0, 257.4))
    assert (v_min, v_max) == pytest.approx((132.0, 257.4))
    voc, r_dis, r_chg = ref.pack_at(0.7)
    i_dis, i_chg = bat.current_limits(b, voc, r_dis, r_chg)
    # discharge: (243.1 − 132)/0.35 = 318 A > 100 A, the fixed limit binds
    assert float(i_dis) == pytest.approx(min(100.0, (voc - v_min) / r_dis))
    assert float(i_dis) == 100.0
    # charge: (257.4 − 243.1)/0.345 = 41.3 A < 125 A: 3.9 V per cell binds
    assert float(i_chg) == pytest.approx((v_max - voc) / r_chg, rel=1e-12)
    assert float(i_chg) == pytest.approx(41.3, abs=0.05)


def test_gear_schedule_is_the_advisor_light_load_rule() -> None:
    tr, r = P.transmission, P.body.wheel_radius
    ratios = ref.overall_ratios()
    assert tr.ratios == pytest.approx(ratios, rel=1e-12)
    assert ratios == pytest.approx([12.15162, 7.607745, 5.193, 3.99861, 2.885, 2.22722])
    # PTC_PAR.m light-load upshift: w_min + 0.20 (w_max − w_min) of the engine map's speeds
    w_up = W_MIN + 0.20 * (W_MAX - W_MIN)
    assert w_up == pytest.approx(230.45, abs=0.01)
    expected_kmh = [w_up * r / g * 3.6 for g in ratios[:-1]]
    np.testing.assert_allclose(np.array(tr.upshift_speeds) * 3.6, expected_kmh, atol=0.005 + 1e-9)
    # sixth gear at 120 km/h: 2363 rpm
    assert 120 / 3.6 / r * ratios[-1] / ref.RPM == pytest.approx(2363.2, abs=0.1)
    v = np.linspace(0.0, 60.0, 60001)
    gear = trn.select_gear(tr, v)
    assert gear[0] == 0 and np.all(gear[1:] >= 1) and np.all(np.diff(gear) >= 0)
    w = v / r * trn.gear_ratio(tr, gear)
    assert np.all(w <= W_MAX)
    # below the engine's lowest speed only in first gear while crawling
    low = (w < W_MIN) & (v > 0)
    assert np.all(gear[low] == 1) and v[low].max() < W_MIN * r / ratios[0]
    assert int(trn.select_gear(tr, 10.0)) == 3  # 36 km/h: 32.71 <= 36 < 47.93 km/h
    assert float(trn.input_torque(tr, 95.0, 9.5)) == pytest.approx(95.0 / (9.5 * 0.95))
    assert float(trn.input_torque(tr, -100.0, 10.0)) == pytest.approx(-9.5)
    assert math.isclose(tr.efficiency, 0.95)
