"""Road load (eq. 11), mass build-up (eq. 12) and vehicle.yaml validation."""

from __future__ import annotations

import copy
import math
import re
from typing import Any

import numpy as np
import pytest

from hev_ecms_ros.core.config import load_yaml
from hev_ecms_ros.core.powertrain import (
    load_vehicle_params,
    parse_vehicle_params,
    road_load_force,
    total_mass,
)


@pytest.fixture(scope="module")
def raw() -> dict[str, Any]:
    return load_yaml("vehicle")


def test_mass_build_up_gives_table1_total_mass() -> None:
    p = load_vehicle_params()
    # eq. 12 by hand with Table 1's ratings: 1380 + 1.0·130 kW + 1.0·35 kW + 7.5·6 Ah
    assert p.mass.equivalent_inertia_mass + 1.0 * 130 + 1.0 * 35 + 7.5 * 6 == 1590.0
    assert p.body.mass == pytest.approx(1590.0, abs=1e-9)
    assert total_mass(p.mass, 130e3, 35e3, 6.0) == pytest.approx(1590.0, abs=1e-9)
    # ratings enter eq. 12: a 10 kW larger engine weighs k1·10 kg more
    assert total_mass(p.mass, 140e3, 35e3, 6.0) - 1590.0 == pytest.approx(10 * p.mass.k1_kg_per_kw)


def test_table1_values_loaded() -> None:
    p = load_vehicle_params()
    assert p.engine.max_power == 130e3 and p.engine.max_torque == 183.0
    assert p.motor.max_power == 35e3 and p.motor.max_torque == 130.0
    assert p.battery.capacity_ah == 6.0
    assert (p.body.rolling_coefficient, p.body.drag_coefficient) == (0.013, 0.32)
    assert (p.body.frontal_area, p.body.wheel_radius) == (2.2, 0.3)
    assert p.transmission.ratios == (17.0, 9.6, 6.3, 4.6, 3.7, 3.5)
    assert p.engine.max_speed == pytest.approx(7000 * 2 * math.pi / 60)


def test_road_load_by_hand() -> None:
    body = load_vehicle_params().body
    assert (body.mass, body.air_density, body.gravity) == (1590.0, 1.2, 9.81)
    # 72 km/h, +0.5 m/s², 0.05 rad uphill
    f_acc = 1590 * 0.5  # 795 N
    f_grav = 1590 * 9.81 * math.sin(0.05)  # 15597.9·0.049979 = 779.57 N
    f_roll = 0.013 * 1590 * 9.81 * math.cos(0.05)  # 202.773·0.99875 = 202.52 N
    f_drag = 0.5 * 1.2 * 0.32 * 2.2 * 20.0**2  # 0.4224·400 = 168.96 N
    assert f_acc + f_grav + f_roll + f_drag == pytest.approx(1946.05, abs=0.01)
    # 36 km/h coasting down -0.5 m/s² on a 0.03 rad descent
    f2 = (
        1590 * -0.5
        + 1590 * 9.81 * math.sin(-0.03)
        + 0.013 * 1590 * 9.81 * math.cos(-0.03)
        + 0.5 * 1.2 * 0.32 * 2.2 * 10.0**2
    )
    assert f2 == pytest.approx(-795 - 467.87 + 202.68 + 42.24, abs=0.01)
    # standstill on a 0.1 rad slope: no rolling resistance (held by the brakes), no drag
    f3 = 1590 * 9.81 * math.sin(0.1)
    got = road_load_force(body, [20.0, 10.0, 0.0], [0.5, -0.5, 0.0], [0.05, -0.03, 0.1])
    np.testing.assert_allclose(got, [f_acc + f_grav + f_roll + f_drag, f2, f3], rtol=1e-12)


def _with(raw: dict[str, Any], section: str | None, key: str, value: Any) -> dict[str, Any]:
    data = copy.deepcopy(raw)
    (data if section is None else data[section])[key] = value
    return data


@pytest.mark.parametrize(
    ("section", "key", "value", "message"),
    [
        ("body", "drag_coeff", 0.3, "body: unknown key(s) drag_coeff"),
        (None, "colour", "red", "vehicle: unknown key(s) colour"),
        ("body", "rolling_coefficient", -0.01, "body.rolling_coefficient"),
        ("engine", "max_torque", "lots", "engine.max_torque: expected a number"),
        ("engine", "idle_speed", float("nan"), "engine.idle_speed: must be finite"),
        ("motor", "max_power_kw", 0.0, "motor.max_power_kw"),
        ("battery", "soc_max", 1.5, "battery.soc_max"),
        ("battery", "soc_min", 0.95, "battery.soc_max: must exceed soc_min"),
        ("battery", "open_circuit_voltage", [230.0, 240.0], "battery.open_circuit_voltage"),
        (
            "battery",
            "resistance_charge",
            [0.3, 0.3, -1.0, 0.5, 0.9, 1.75],
            "battery.resistance_charge[2]",
        ),
        ("transmission", "ratios", [17.0, 9.6, 9.6, 4.6, 3.7, 3.5], "transmission.ratios"),
        (
            "transmission",
            "upshift_speed_kmh",
            [20.0, 35.0, 50.0, 70.0],
            "transmission.upshift_speed_kmh: expected 5 values",
        ),
        # gear 1 at 50 km/h turns the engine at 787 rad/s > 733 rad/s
        (
            "transmission",
            "upshift_speed_kmh",
            [50.0, 60.0, 70.0, 80.0, 90.0],
            "transmission.upshift_speed_kmh[0]",
        ),
        # gear 2 at 5 km/h starts at 44 rad/s < idle
        (
            "transmission",
            "upshift_speed_kmh",
            [5.0, 35.0, 50.0, 70.0, 90.0],
            "transmission.upshift_speed_kmh[0]: gear 2 starts",
        ),
        ("engine", "fit_samples", 2.5, "engine.fit_samples: expected an integer"),
        (
            "engine",
            "full_load_torque",
            [120.0, 140.0, 160.0, 178.0, 183.0, 183.0, 200.0],
            "engine.full_load_torque[6]",
        ),
        (None, "converter_efficiency", 1.2, "vehicle.converter_efficiency"),
    ],
)
def test_loader_rejects_bad_values_naming_the_key(
    raw: dict[str, Any], section: str | None, key: str, value: Any, message: str
) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        parse_vehicle_params(_with(raw, section, key, value))


def test_loader_rejects_missing_key(raw: dict[str, Any]) -> None:
    data = copy.deepcopy(raw)
    del data["motor"]["loss_constant"]
    with pytest.raises(ValueError, match="motor: missing key"):
        parse_vehicle_params(data)


def test_loader_names_the_file(tmp_path: Any, raw: dict[str, Any]) -> None:
    import yaml

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_with(raw, "battery", "capacity_ah", -6)), encoding="utf-8")
    with pytest.raises(ValueError, match=r"bad.yaml: battery.capacity_ah"):
        load_vehicle_params(path)
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(raw), encoding="utf-8")
    assert load_vehicle_params(good) == load_vehicle_params()


def test_params_are_frozen() -> None:
    p = load_vehicle_params()
    with pytest.raises(AttributeError):
        p.aux_power = 0.0  # type: ignore[misc]
