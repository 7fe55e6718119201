"""Engine (eq. 13/18), motor (eq. 14-15), battery (eq. 16-17) and gearbox maps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hev_ecms_ros.core.powertrain import Engine, load_vehicle_params
from hev_ecms_ros.core.powertrain import battery as bat
from hev_ecms_ros.core.powertrain import motor as mot
from hev_ecms_ros.core.powertrain import transmission as trn

P = load_vehicle_params()
ENGINE = Engine(P.engine)
W_IDLE, W_MAX = 100.0, 7000 * 2 * math.pi / 60  # rad/s


def test_engine_full_load_matches_table1() -> None:
    w = np.linspace(W_IDLE, W_MAX, 20001)
    t = ENGINE.max_torque(w)
    assert t.max() == pytest.approx(183.0, abs=1e-9)  # Table 1 peak torque
    assert (t * w).max() == pytest.approx(130e3, rel=1e-4)  # Table 1 power, at 130e3/183 rad/s
    assert np.all(t * w <= 130e3 * (1 + 1e-12))
    assert float(ENGINE.max_torque(W_MAX + 1.0)) == 0.0 and float(ENGINE.max_torque(50.0)) == 0.0


def test_engine_quadratic_fits_willans_description() -> None:
    # Willans by hand at 300 rad/s, 100 N·m: e0 = 0.45, T_fric = 24.5 N·m, T_max = 178 + ...
    t_max = float(ENGINE.max_torque(300.0))
    assert t_max == pytest.approx(178.0)  # on the curve's 300 rad/s breakpoint
    e = 0.45 * (1 - 0.08 * (100.0 / 178.0) ** 2)
    pf_ref = (100.0 + 24.5) * 300.0 / e
    assert float(ENGINE.reference_fuel_power(300.0, 100.0)) == pytest.approx(pf_ref, rel=1e-12)
    # the eq. 18 quadratic stays within 1 % of the reference over the whole operating range
    for w in np.linspace(W_IDLE, W_MAX, 23):
        t = np.linspace(0.0, float(ENGINE.max_torque(w)), 37)
        ref = ENGINE.reference_fuel_power(w, t)
        np.testing.assert_allclose(ENGINE.fuel_power(w, t * w), ref, rtol=0.01)
    c1, c2, c3 = ENGINE.fuel_coefficients(np.linspace(W_IDLE, W_MAX, 50))
    assert np.all(c1 > 0) and np.all(c2 > 0) and np.all(c3 > 0)  # strictly convex (eq. 21)


def test_engine_efficiency_plausible() -> None:
    w = np.linspace(W_IDLE, W_MAX, 200)[:, None]
    t = np.linspace(1.0, 183.0, 200)[None, :]
    ok = t <= ENGINE.max_torque(w)
    eta = t * w / ENGINE.fuel_power(w, t * w)
    # brake efficiency of a gasoline engine: best ~0.35-0.38, never above indicated 0.45
    assert 0.34 < eta[ok].max() < 0.40


def test_motor_envelope_and_eq15() -> None:
    m = P.motor
    w = np.array([0.0, 100.0, 269.23, 350.0, 700.0])
    np.testing.assert_allclose(
        mot.torque_limit(m, w), [130.0, 130.0, 130.0, 35e3 / 350.0, 35e3 / 700.0], rtol=1e-4
    )
    # eq. 15 at 300 rad/s: u4 = 0.35, u5 = 300, u6 = 200 + 2.0·300 + 0.004·300² = 1160 W
    u4, u5, u6 = mot.quadratic_coefficients(m, 300.0)
    assert (float(u4), float(u5), float(u6)) == pytest.approx((0.35, 300.0, 1160.0))
    tq = np.linspace(-116.0, 116.0, 9)
    np.testing.assert_allclose(
        mot.electric_power(m, 300.0, tq), 0.35 * tq**2 + 300.0 * tq + 1160.0, rtol=1e-12
    )
    assert float(mot.electric_power(m, 0.0, 50.0)) == 0.0  # de-energised at standstill


def test_motor_efficiency_peaks_near_0p9() -> None:
    w = np.linspace(5.0, W_MAX, 300)[:, None]
    t = np.linspace(-130.0, 130.0, 261)[None, :]
    ok = np.abs(t) <= mot.torque_limit(P.motor, w)
    eta = mot.efficiency(P.motor, w, t)
    assert 0.88 <= eta[ok].max() <= 0.92
    # generating at 300 rad/s, -60 N·m: P_mech = -18 kW, losses 0.35·3600 + 1160 = 2420 W
    assert float(mot.efficiency(P.motor, 300.0, -60.0)) == pytest.approx((18000 - 2420) / 18000)


def test_battery_eq16_by_hand() -> None:
    b = P.battery
    assert b.open_circuit_voltage == (230.0, 238.0, 244.0, 249.0, 253.0, 257.0)
    voc = float(bat.open_circuit_voltage(b, 0.7))
    assert voc == pytest.approx(251.0)  # halfway between 249 V (0.6) and 253 V (0.8)
    r_dis = float(bat.resistance(b, 0.7, True))
    r_chg = float(bat.resistance(b, 0.7, False))
    assert (r_dis, r_chg) == pytest.approx((0.33, 0.725))
    for p_w, r in ((10e3, 0.33), (-15e3, 0.725)):
        i_hand = (251.0 - math.sqrt(251.0**2 - 4 * r * p_w)) / (2 * r)
        i, ok = bat.current(voc, r, p_w)
        assert bool(ok) and float(i) == pytest.approx(i_hand, rel=1e-12)
        # the root satisfies Voc·I = P + I²R
        assert 251.0 * float(i) == pytest.approx(p_w + r * float(i) ** 2, rel=1e-12)
    # beyond the maximum power Voc²/(4R) = 47.7 kW: flagged, finite, at the max-power current
    i, ok = bat.current(voc, r_dis, 60e3)
    assert not bool(ok) and float(i) == pytest.approx(251.0 / (2 * 0.33))
    # eq. 17: 20 A for 1 s from a 6 Ah battery
    assert float(bat.soc_next(b, 0.7, 20.0, 1.0)) == pytest.approx(0.7 - 20 / 21600)


def test_gear_schedule_keeps_engine_between_idle_and_max() -> None:
    tr, r = P.transmission, P.body.wheel_radius
    v = np.linspace(0.0, 60.0, 60001)
    gear = trn.select_gear(tr, v)
    assert gear[0] == 0 and np.all(gear[1:] >= 1)
    assert np.all(np.diff(gear) >= 0)  # monotone in speed
    w = v / r * trn.gear_ratio(tr, gear)
    assert np.all(w <= W_MAX)
    # below idle only in first gear at crawling speed (< 100·0.3/17 = 1.765 m/s)
    low = (w < W_IDLE) & (v > 0)
    assert np.all(gear[low] == 1) and v[low].max() < 100 * 0.3 / 17
    # 36 km/h: third gear (35 <= 36 < 50 km/h), 10/0.3·6.3 = 210 rad/s
    assert int(trn.select_gear(tr, 10.0)) == 3
    # gearbox: 0.95 each way
    assert float(trn.input_torque(tr, 95.0, 9.5)) == pytest.approx(95.0 / (9.5 * 0.95))
    assert float(trn.input_torque(tr, -100.0, 10.0)) == pytest.approx(-9.5)
