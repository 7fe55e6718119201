"""Energy ledger over a whole WLTC class 3b on a hilly road closes to 1e-6 relative.

Ledger per sample (W), every term computed here from its definition, not taken from the model:
  mechanical: engine work at the shaft + motor shaft work
              = wheel work (eq. 11 by hand) + gearbox loss + friction brake
  engine:     engine work at the crankshaft = engine work at the shaft + clutch slip
  electric:   battery chemical power Voc·I (the step's ``chemical_power``)
              = terminal power + aux load + I²R (eq. 16)
              terminal power = motor electric power ± converter loss (eq. 20)
              motor electric power = motor shaft power + motor loss
  charge:     sum(I·dt) = (SoC_0 − SoC_end)·3600·Q (eq. 17)
  total:      fuel energy + battery chemical energy = wheel work + every loss.

Run twice: with the measured maps (``map`` models; motor loss and fuel power recomputed here
from config/data by ``reference``'s own interpolation) and with the default eq. 15/18 fits
(motor loss by the fit's definition P_em − T·w = eq. 15's loss).
"""

from __future__ import annotations

import numpy as np
import pytest

from hev_ecms_ros.core.cycles import wltc3b
from hev_ecms_ros.core.powertrain import Powertrain
from test.core.powertrain import reference as ref
from test.core.powertrain.models import with_maps

PT_FIT = Powertrain()
PT_MAP = with_maps(PT_FIT)
ETA_GB, ETA_MB, AUX = 0.95, 0.95, 300.0
SOC_BP, VOC, R_DIS, R_CHG = ref.pack_tables()
W_MIN = ref.engine_speeds()[0]


def _rule_based_drive(pt: Powertrain) -> dict[str, np.ndarray]:
    """WLTC3b on a sinusoidal road, a simple thermostat-like split, simulated step by step."""
    base = wltc3b()
    x = np.cumsum(base.speed) * base.dt
    cycle = base.with_slope(0.04 * np.sin(2 * np.pi * x / 2000.0))
    v, a, th = cycle.speed, cycle.accel, cycle.slope
    d = pt.demand(v, a, th)
    t_min, t_max = pt.motor_torque_limits(d.shaft_speed, 0.6)
    te_max = pt.engine_max_torque(np.maximum(d.shaft_speed, W_MIN))
    soc, charging = 0.7, False
    rows: dict[str, list[float]] = {
        k: []
        for k in (
            "te",
            "we",
            "tm",
            "w",
            "pf",
            "fuel_rate",
            "pem",
            "pb",
            "i",
            "voc",
            "v_term",
            "chem",
            "brake",
            "slip",
            "soc",
            "feasible",
        )
    }
    for k in range(v.size):
        ts, w = float(d.shaft_torque[k]), float(d.shaft_speed[k])
        charging = soc < 0.62 or (charging and soc < 0.68)
        if ts <= 0.0:
            tm = max(ts, float(t_min[k]))  # regenerate what the motor can, brake the rest
        elif charging:
            tm = max(-20.0, ts - float(te_max[k]), float(t_min[k]))  # load-point shift
        elif ts * w < 12e3:
            tm = min(ts, float(t_max[k]))  # electric driving at low power
        else:
            tm = 0.3 * min(ts, float(t_max[k]))
        r = pt.evaluate(w, ts, tm, soc)
        for key, val in (
            ("te", r.engine_torque),
            ("we", r.engine_speed),
            ("tm", r.motor_torque),
            ("w", r.motor_speed),
            ("pf", r.fuel_power),
            ("fuel_rate", r.fuel_rate),
            ("pem", r.motor_power_electric),
            ("pb", r.battery_power),
            ("i", r.battery_current),
            ("voc", r.open_circuit_voltage),
            ("v_term", r.battery_voltage),
            ("chem", r.chemical_power),
            ("brake", r.brake_power),
            ("slip", r.clutch_slip_power),
            ("feasible", r.feasible),
        ):
            rows[key].append(float(val))
        rows["soc"].append(soc)
        soc = float(r.soc_next)
    out = {k: np.asarray(val) for k, val in rows.items()}
    out["soc_end"] = np.asarray(soc)
    # eq. 11 by hand (Table 1 + vehicle.yaml: m 1590, g 9.81, rho 1.2)
    force = (
        1590 * a
        + 1590 * 9.81 * np.sin(th)
        + np.where(v > 0, 0.013 * 1590 * 9.81 * np.cos(th), 0.0)
        + 0.5 * 1.2 * 0.32 * 2.2 * v**2
    )
    out["p_wheel"] = force * v
    return out


@pytest.fixture(scope="module", params=["map", "fit"])
def run(request: pytest.FixtureRequest) -> dict[str, np.ndarray]:
    out = _rule_based_drive(PT_MAP if request.param == "map" else PT_FIT)
    w, tm, te, we = out["w"], out["tm"], out["te"], out["we"]
    if request.param == "map":  # the loss and the fuel power recomputed from the data
        out["motor_loss"] = np.array(
            [ref.motor_map_loss(a, b) if a > 0 else 0.0 for a, b in zip(w, tm, strict=True)]
        )
        out["pf_ref"] = np.array(
            [ref.engine_map_fuel_power(a, b) if b > 0 else 0.0 for a, b in zip(we, te, strict=True)]
        )
    else:  # eq. 15's loss and eq. 18 by their definitions with the fitted coefficients
        out["motor_loss"] = np.where(w > 0, PT_FIT.motor.fit_loss(w, tm), 0.0)
        c1, c2, c3 = PT_FIT.fuel_coefficients(we)
        pe = te * we
        out["pf_ref"] = np.where(te > 0, np.maximum(0.0, c1 + c2 * pe + c3 * pe**2), 0.0)
    return out


def _close(lhs: np.ndarray, rhs: np.ndarray, scale: float) -> None:
    assert abs(float(np.sum(lhs) - np.sum(rhs))) <= 1e-6 * scale


def test_mechanical_ledger(run: dict[str, np.ndarray]) -> None:
    p_shaft_engine = run["te"] * run["w"]  # engine torque at shaft speed (after the clutch)
    p_motor = run["tm"] * run["w"]
    p_src = p_shaft_engine + p_motor
    gb_loss = np.where(p_src >= 0, (1 - ETA_GB) * p_src, (1 / ETA_GB - 1) * -p_src)
    scale = float(np.sum(np.abs(p_src)))
    _close(p_src, run["p_wheel"] + gb_loss + run["brake"], scale)
    _close(run["te"] * run["we"], p_shaft_engine + run["slip"], scale)
    assert np.all(run["brake"] >= 0) and np.all(run["slip"] >= 0)
    assert np.sum(run["slip"]) > 0  # the cycle does creep below 111 rad/s with the engine on


def test_electric_ledger(run: dict[str, np.ndarray]) -> None:
    soc, i, w, tm = run["soc"], run["i"], run["w"], run["tm"]
    voc = np.interp(soc, SOC_BP, VOC)
    res = np.where(i > 0, np.interp(soc, SOC_BP, R_DIS), np.interp(soc, SOC_BP, R_CHG))
    motor_loss = run["motor_loss"]
    # converter (eq. 20): loses (1 − eta_mb) of the power on its input side
    conv_loss = (1 - ETA_MB) * np.where(run["pem"] >= 0, run["pb"], -run["pem"])
    scale = float(np.sum(np.abs(voc * i)))
    np.testing.assert_allclose(run["pem"], tm * w + motor_loss, rtol=1e-9, atol=1e-6)
    _close(run["pem"], tm * w + motor_loss, scale)
    _close(run["pb"], run["pem"] + conv_loss, scale)
    np.testing.assert_allclose(run["pb"], run["pem"] + conv_loss, rtol=1e-12, atol=1e-9)
    # the chemical power the step reports is Voc·I and closes the battery's own ledger
    np.testing.assert_allclose(run["chem"], voc * i, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(run["chem"], run["pb"] + AUX + i**2 * res, rtol=1e-9, atol=1e-6)
    _close(voc * i, run["pb"] + AUX + i**2 * res, scale)
    # charge: sum(I·dt) = (SoC_0 − SoC_end)·3600·Q
    assert float(np.sum(i)) == pytest.approx(
        (0.7 - float(run["soc_end"])) * 3600 * 6, rel=1e-9, abs=1e-6
    )


def test_terminal_voltage(run: dict[str, np.ndarray]) -> None:
    """The step's battery voltages: Voc and Voc − R·I at the SoC before the step (eq. 16)."""
    soc, i = run["soc"], run["i"]
    voc = np.interp(soc, SOC_BP, VOC)
    res = np.where(i > 0, np.interp(soc, SOC_BP, R_DIS), np.interp(soc, SOC_BP, R_CHG))
    np.testing.assert_allclose(run["voc"], voc, rtol=1e-12)
    np.testing.assert_allclose(run["v_term"], voc - res * i, rtol=1e-12)
    # terminal voltage × current = the power the battery delivers: P_b + P_aux
    np.testing.assert_allclose(run["v_term"] * i, run["pb"] + AUX, rtol=1e-9, atol=1e-6)
    assert np.any(i > 0) and np.any(i < 0)  # both tables are exercised


def test_total_ledger(run: dict[str, np.ndarray]) -> None:
    soc, i, w, tm = run["soc"], run["i"], run["w"], run["tm"]
    voc = np.interp(soc, SOC_BP, VOC)
    res = np.where(i > 0, np.interp(soc, SOC_BP, R_DIS), np.interp(soc, SOC_BP, R_CHG))
    p_src = (run["te"] + tm) * w
    gb_loss = np.where(p_src >= 0, (1 - ETA_GB) * p_src, (1 / ETA_GB - 1) * -p_src)
    engine_loss = run["pf"] - run["te"] * run["we"]
    motor_loss = run["motor_loss"]
    conv_loss = (1 - ETA_MB) * np.where(run["pem"] >= 0, run["pb"], -run["pem"])
    supplied = run["pf"] + voc * i
    used = (
        run["p_wheel"]
        + gb_loss
        + run["brake"]
        + run["slip"]
        + engine_loss
        + motor_loss
        + conv_loss
        + i**2 * res
        + AUX
    )
    total = float(np.sum(run["pf"]) + np.sum(np.abs(voc * i)))
    assert abs(float(np.sum(supplied) - np.sum(used))) <= 1e-6 * total
    # fuel: fuel_rate·LHV = fuel power; engine off ⇒ no fuel; never negative
    np.testing.assert_allclose(run["fuel_rate"] * 42.5e6, run["pf"], rtol=1e-12)
    np.testing.assert_allclose(run["pf"], run["pf_ref"], rtol=1e-9, atol=1e-6)
    assert np.all(run["fuel_rate"] >= 0)
    assert np.all(run["pf"][run["te"] == 0] == 0)
    # the rule keeps the battery in its window and the run mostly feasible
    assert 0.55 < float(run["soc_end"]) < 0.75
    assert np.mean(run["feasible"]) > 0.95
