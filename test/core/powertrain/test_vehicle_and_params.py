"""Road load (eq. 11), mass build-up (eq. 12) and vehicle.yaml validation."""

from __future__ import annotations

import copy
import math
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hev_ecms_ros.core.config import config_dir, load_yaml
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
    # A6MF2 gears x 2.885 final drive; the engine's speed range is the scaled map's
    ratios = (12.15162, 7.607745, 5.193, 3.99861, 2.885, 2.22722)
    assert p.transmission.ratios == pytest.approx(ratios)
    assert p.engine.max_speed == pytest.approx(5500 * 2 * math.pi / 60 * p.engine.speed_scale)
    assert (p.engine.fuel_model, p.motor.loss_model) == ("fit", "fit")
    assert p.battery.cells_in_series == 66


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
        ("engine", "max_power_kw", float("nan"), "engine.max_power_kw: must be finite"),
        ("engine", "fuel_model", "willans", "engine.fuel_model: must be one of fit, map"),
        ("motor", "loss_model", 1, "motor.loss_model: must be one of fit, map"),
        ("engine", "fuel_map", "data/missing.csv", "engine.fuel_map: data file not found"),
        ("motor", "efficiency_map", 3, "motor.efficiency_map: expected a file name"),
        ("battery", "cells_in_series", 66.0, "battery.cells_in_series: expected an integer"),
        ("battery", "cell_max_voltage", 3.0, "battery.cell_min_voltage: the window"),
        ("motor", "max_power_kw", 0.0, "motor.max_power_kw"),
        ("battery", "soc_max", 1.5, "battery.soc_max"),
        ("battery", "soc_min", 0.95, "battery.soc_max: must exceed soc_min"),
        (
            "transmission",
            "gear_ratios",
            [4.2, 2.6, 2.6, 1.4, 1.0, 0.8],
            "transmission.gear_ratios: must be strictly decreasing",
        ),
        ("transmission", "final_drive_ratio", 0.0, "transmission.final_drive_ratio"),
        (
            "transmission",
            "upshift_speed_kmh",
            [20.0, 35.0, 50.0, 70.0],
            "transmission.upshift_speed_kmh: expected 5 values",
        ),
        # gear 1 at 50 km/h turns the engine at 563 rad/s, fine; at 70 km/h 788 > 708 rad/s
        (
            "transmission",
            "upshift_speed_kmh",
            [70.0, 75.0, 80.0, 85.0, 90.0],
            "transmission.upshift_speed_kmh[0]: gear 1 reaches",
        ),
        # gear 2 at 5 km/h starts at 35 rad/s < the engine's lowest speed 111 rad/s
        (
            "transmission",
            "upshift_speed_kmh",
            [5.0, 35.0, 50.0, 70.0, 90.0],
            "transmission.upshift_speed_kmh[0]: gear 2 starts",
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
    del data["motor"]["loss_model"]
    with pytest.raises(ValueError, match="motor: missing key"):
        parse_vehicle_params(data)


def test_loader_names_the_file(tmp_path: Any, raw: dict[str, Any]) -> None:
    import yaml

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(_with(raw, "battery", "capacity_ah", -6)), encoding="utf-8")
    shutil.copytree(config_dir() / "data", tmp_path / "data")  # data files next to the yaml
    with pytest.raises(ValueError, match=r"bad.yaml: battery.capacity_ah"):
        load_vehicle_params(path)
    good = tmp_path / "good.yaml"
    good.write_text(yaml.safe_dump(raw), encoding="utf-8")
    assert load_vehicle_params(good) == load_vehicle_params()


def test_params_are_frozen() -> None:
    p = load_vehicle_params()
    with pytest.raises(AttributeError):
        p.aux_power = 0.0  # type: ignore[misc]


def _data_copy(tmp_path: Path, name: str, edit: Any) -> Path:
    """config/data copied to tmp_path with ``name`` rewritten by ``edit(lines) -> lines``."""
    shutil.copytree(config_dir() / "data", tmp_path / "data")
    path = tmp_path / "data" / name
    lines = path.read_text(encoding="utf-8").splitlines()
    path.write_text("\n".join(edit(lines)) + "\n", encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("name", "edit", "message"),
    [
        # line 3 is the first data row (comment line, header line)
        (
            "engine_fuel_map.csv",
            lambda ls: [*ls[:2], "862.09,abc,0.1", *ls[3:]],
            "engine_fuel_map.csv:3: column torque_nm: not a number: 'abc'",
        ),
        (
            "engine_fuel_map.csv",
            lambda ls: [*ls[:4], "862.09,12.0", *ls[5:]],
            "engine_fuel_map.csv:5: expected 3 values",
        ),
        (
            "engine_fuel_map.csv",
            lambda ls: [*ls[:2], "862.09,1.0,-0.1", *ls[3:]],
            "engine_fuel_map.csv:3: column fuel_g_per_s: -0.1 outside (0, 1000]",
        ),
        (
            "engine_fuel_map.csv",
            lambda ls: [ls[0], "speed_rpm,torque,fuel_g_per_s", *ls[2:]],
            "engine_fuel_map.csv:2: missing column(s) torque_nm",
        ),
        (
            "engine_fuel_map.csv",
            lambda ls: [*ls[:3], ls[2], *ls[3:]],
            "engine_fuel_map.csv: speed 862.095 repeats a torque",
        ),
        (
            "motor_efficiency_map.csv",
            lambda ls: [*ls[:2], ls[2].replace(",0.5417,", ",1.2,"), *ls[3:]],
            "motor_efficiency_map.csv:3: column efficiency: 1.2 outside (0, 1]",
        ),
        (
            "battery_cell.csv",
            lambda ls: [*ls[:3], "0.05,nan,0.01,0.01", *ls[3:]],
            "battery_cell.csv:4: column open_circuit_voltage_v: must be finite",
        ),
        ("battery_cell.csv", lambda ls: ls[:2], "battery_cell.csv: no data rows"),
        (
            "engine_full_load.csv",
            lambda ls: [*ls[:2], *ls[3:]],
            "must cover the fuel map's speeds",
        ),
    ],
)
def test_bad_data_files_are_named_by_line_and_column(
    tmp_path: Path, raw: dict[str, Any], name: str, edit: Any, message: str
) -> None:
    _data_copy(tmp_path, name, edit)
    with pytest.raises(ValueError, match=re.escape(message)):
        parse_vehicle_params(raw, tmp_path)


def test_the_default_config_resolves_its_data_from_the_config_dir(raw: dict[str, Any]) -> None:
    assert parse_vehicle_params(raw) == load_vehicle_params()
    assert parse_vehicle_params(raw, config_dir()) == load_vehicle_params()
