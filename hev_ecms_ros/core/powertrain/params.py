"""Loading and validating ``config/vehicle.yaml`` into frozen, SI-unit parameter dataclasses.

Every section rejects unknown or missing keys and out-of-range values with a message naming
``section.key``; the measured data files it names (``config/data/*.csv``) are checked row by
row (a bad value is named by file, line and column). The scale factors of the engine and the
motor follow from the ratings and the data (see ``engine.py``, ``motor.py``).

YAML keys with a unit suffix (``_kw``, ``_kmh``, ``_rpm``, ``_mj_per_kg``, ``_kg_per_l``) and
data columns with one (``speed_rpm``) are converted to SI here; the dataclasses hold SI values
only (except the battery capacity in Ah, the paper's unit, named ``capacity_ah``).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hev_ecms_ros.core.config import (
    check_bool,
    check_choice,
    check_int,
    check_keys,
    check_mapping,
    check_range,
    check_table,
    config_dir,
    load_yaml,
)
from hev_ecms_ros.core.powertrain.battery import BatteryParams
from hev_ecms_ros.core.powertrain.engine import FUEL_MODELS, EngineParams
from hev_ecms_ros.core.powertrain.motor import LOSS_MODELS, MotorParams
from hev_ecms_ros.core.powertrain.tables import read_csv_table, speed_columns
from hev_ecms_ros.core.powertrain.transmission import TransmissionParams
from hev_ecms_ros.core.powertrain.vehicle import BodyParams, MassBuildUp, total_mass
from hev_ecms_ros.core.types import FloatArray

RPM = 2.0 * math.pi / 60.0  # 1 rpm in rad/s
KMH = 1.0 / 3.6  # 1 km/h in m/s


@dataclass(frozen=True)
class VehicleParams:
    """All powertrain parameters. ``body.mass`` is the eq. 12 build-up of ``mass``."""

    body: BodyParams
    mass: MassBuildUp
    transmission: TransmissionParams
    engine: EngineParams
    motor: MotorParams
    battery: BatteryParams
    aux_power: float  # W, drawn from the battery bus
    converter_efficiency: float  # eta_mb of eq. 20


def _body(sec: dict[str, Any], mass: float) -> BodyParams:
    s = "body"
    check_keys(
        s,
        sec,
        {
            "rolling_coefficient",
            "drag_coefficient",
            "frontal_area",
            "wheel_radius",
            "air_density",
            "gravity",
        },
    )
    return BodyParams(
        mass=mass,
        rolling_coefficient=check_range(
            s, "rolling_coefficient", sec["rolling_coefficient"], 0, 0.1
        ),
        drag_coefficient=check_range(s, "drag_coefficient", sec["drag_coefficient"], 0, 2.0),
        frontal_area=check_range(s, "frontal_area", sec["frontal_area"], 0, 20, lo_open=True),
        air_density=check_range(s, "air_density", sec["air_density"], 0.5, 1.5),
        gravity=check_range(s, "gravity", sec["gravity"], 9.7, 9.9),
        wheel_radius=check_range(s, "wheel_radius", sec["wheel_radius"], 0.1, 1.0),
    )


def _mass(sec: dict[str, Any]) -> MassBuildUp:
    s = "mass"
    check_keys(s, sec, {"equivalent_inertia_mass", "k1_kg_per_kw", "k2_kg_per_kw", "k3_kg_per_ah"})
    return MassBuildUp(
        equivalent_inertia_mass=check_range(
            s, "equivalent_inertia_mass", sec["equivalent_inertia_mass"], 100, 50000, lo_open=True
        ),
        k1_kg_per_kw=check_range(s, "k1_kg_per_kw", sec["k1_kg_per_kw"], 0, 20),
        k2_kg_per_kw=check_range(s, "k2_kg_per_kw", sec["k2_kg_per_kw"], 0, 20),
        k3_kg_per_ah=check_range(s, "k3_kg_per_ah", sec["k3_kg_per_ah"], 0, 100),
    )


def _data_file(section: str, key: str, value: Any, base_dir: Path) -> Path:
    """A data file named in the config: relative paths resolve against ``base_dir``."""
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"{section}.{key}: expected a file name, got {value!r}")
    path = Path(value)
    path = path if path.is_absolute() else base_dir / path
    if not path.is_file():
        raise ValueError(f"{section}.{key}: data file not found: {path}")
    return path


def _increasing(path: Path, name: str, x: FloatArray) -> None:
    if np.any(np.diff(x) <= 0.0):
        raise ValueError(f"{path}: column {name} must be strictly increasing")


def _engine(sec: dict[str, Any], base_dir: Path) -> EngineParams:
    s = "engine"
    check_keys(
        s,
        sec,
        {
            "fuel_map",
            "full_load",
            "map_lower_heating_value_mj_per_kg",
            "fuel_model",
            "max_power_kw",
            "max_torque",
            "lower_heating_value_mj_per_kg",
            "fuel_density_kg_per_l",
        },
    )
    max_power = check_range(s, "max_power_kw", sec["max_power_kw"], 0, 2000, lo_open=True) * 1e3
    max_torque = check_range(s, "max_torque", sec["max_torque"], 0, 5000, lo_open=True)
    fm = read_csv_table(
        _data_file(s, "fuel_map", sec["fuel_map"], base_dir),
        ("speed_rpm", "torque_nm", "fuel_g_per_s"),
    )
    map_w = fm.column("speed_rpm", 0, 20000, lo_open=True) * RPM
    map_t = fm.column("torque_nm", 0, 5000, lo_open=True)
    map_f = fm.column("fuel_g_per_s", 0, 1000, lo_open=True)
    speed_columns(str(fm.path), fm.columns["speed_rpm"], map_t)  # >= 2 torques per speed
    fl = read_csv_table(
        _data_file(s, "full_load", sec["full_load"], base_dir), ("speed_rad_s", "torque_nm")
    )
    fl_w = fl.column("speed_rad_s", 0, 5000)
    fl_t = fl.column("torque_nm", 0, 5000)
    _increasing(fl.path, "speed_rad_s", fl_w)
    if fl_w[0] > map_w.min() or fl_w[-1] < map_w.max():
        raise ValueError(
            f"{fl.path}: the full-load curve ({fl_w[0]:.1f}..{fl_w[-1]:.1f} rad/s) must cover "
            f"the fuel map's speeds ({map_w.min():.1f}..{map_w.max():.1f} rad/s)"
        )
    torque_scale = max_torque / float(fl_t.max())
    speed_scale = max_power / (torque_scale * float(np.max(fl_w * fl_t)))
    return EngineParams(
        max_power=max_power,
        max_torque=max_torque,
        map_speed=tuple(map_w.tolist()),
        map_torque=tuple(map_t.tolist()),
        map_fuel_rate=tuple(map_f.tolist()),
        map_lower_heating_value=check_range(
            s,
            "map_lower_heating_value_mj_per_kg",
            sec["map_lower_heating_value_mj_per_kg"],
            10,
            150,
        )
        * 1e6,
        full_load_speed=tuple(fl_w.tolist()),
        full_load_torque=tuple(fl_t.tolist()),
        torque_scale=torque_scale,
        speed_scale=speed_scale,
        min_speed=float(map_w.min()) * speed_scale,
        max_speed=float(map_w.max()) * speed_scale,
        fuel_model=check_choice(s, "fuel_model", sec["fuel_model"], FUEL_MODELS),
        lower_heating_value=check_range(
            s, "lower_heating_value_mj_per_kg", sec["lower_heating_value_mj_per_kg"], 10, 150
        )
        * 1e6,
        fuel_density=check_range(s, "fuel_density_kg_per_l", sec["fuel_density_kg_per_l"], 0.1, 2.0)
        * 1e3,
    )


def _motor(sec: dict[str, Any], base_dir: Path) -> MotorParams:
    s = "motor"
    check_keys(
        s,
        sec,
        {"efficiency_map", "max_torque_curve", "loss_model", "max_power_kw", "max_torque"},
    )
    em = read_csv_table(
        _data_file(s, "efficiency_map", sec["efficiency_map"], base_dir),
        ("speed_rad_s", "torque_nm", "efficiency", "in_envelope"),
    )
    w = em.column("speed_rad_s", 0, 5000, lo_open=True)
    t = em.column("torque_nm", -5000, 5000)
    if np.any(t == 0.0):
        k = int(np.flatnonzero(t == 0.0)[0])
        raise ValueError(
            f"{em.path}:{em.lines[k]}: column torque_nm: zero torque (the zero-torque loss "
            "follows from the lowest positive torque)"
        )
    eta = em.column("efficiency", 0, 1, lo_open=True)
    inside = em.column("in_envelope", 0, 1)
    if np.any((inside != 0.0) & (inside != 1.0)):
        k = int(np.flatnonzero((inside != 0.0) & (inside != 1.0))[0])
        raise ValueError(f"{em.path}:{em.lines[k]}: column in_envelope: must be 0 or 1")
    speed_columns(str(em.path), w, t)
    env = read_csv_table(
        _data_file(s, "max_torque_curve", sec["max_torque_curve"], base_dir),
        ("speed_rad_s", "max_motoring_torque_nm"),
    )
    env_w = env.column("speed_rad_s", 0, 5000)
    env_t = env.column("max_motoring_torque_nm", 0, 5000, lo_open=True)
    _increasing(env.path, "speed_rad_s", env_w)
    max_power = check_range(s, "max_power_kw", sec["max_power_kw"], 0, 2000, lo_open=True) * 1e3
    max_torque = check_range(s, "max_torque", sec["max_torque"], 0, 5000, lo_open=True)
    torque_scale = max_torque / float(env_t.max())
    speed_scale = max_power / (torque_scale * float(np.max(env_w * env_t)))
    return MotorParams(
        max_power=max_power,
        max_torque=max_torque,
        map_speed=tuple(w.tolist()),
        map_torque=tuple(t.tolist()),
        map_efficiency=tuple(eta.tolist()),
        map_in_envelope=tuple(bool(x) for x in inside),
        torque_scale=torque_scale,
        speed_scale=speed_scale,
        loss_model=check_choice(s, "loss_model", sec["loss_model"], LOSS_MODELS),
    )


def _battery(sec: dict[str, Any], base_dir: Path) -> BatteryParams:
    s = "battery"
    check_keys(
        s,
        sec,
        {
            "cell_data",
            "cells_in_series",
            "capacity_ah",
            "cell_min_voltage",
            "cell_max_voltage",
            "max_discharge_current",
            "max_charge_current",
            "soc_min",
            "soc_max",
        },
    )
    cells = read_csv_table(
        _data_file(s, "cell_data", sec["cell_data"], base_dir),
        ("soc", "open_circuit_voltage_v", "resistance_discharge_ohm", "resistance_charge_ohm"),
    )
    socs = cells.column("soc", 0, 1)
    _increasing(cells.path, "soc", socs)
    if socs[0] != 0.0 or socs[-1] != 1.0:
        raise ValueError(f"{cells.path}: column soc must run from 0 to 1")
    voc = cells.column("open_circuit_voltage_v", 0, 100, lo_open=True)
    r_dis = cells.column("resistance_discharge_ohm", 0, 100, lo_open=True)
    r_chg = cells.column("resistance_charge_ohm", 0, 100, lo_open=True)
    n = check_int(s, "cells_in_series", sec["cells_in_series"], 1, 10000)
    v_min = check_range(s, "cell_min_voltage", sec["cell_min_voltage"], 0, 100, lo_open=True)
    v_max = check_range(s, "cell_max_voltage", sec["cell_max_voltage"], 0, 100, lo_open=True)
    if not (v_min < float(voc.min()) and float(voc.min()) < v_max):
        raise ValueError(
            f"{s}.cell_min_voltage: the window [{v_min}, {v_max}] V must contain the cell's "
            f"open-circuit voltages ({voc.min():.3f}..{voc.max():.3f} V in {cells.path})"
        )
    soc_min = check_range(s, "soc_min", sec["soc_min"], 0, 1)
    soc_max = check_range(s, "soc_max", sec["soc_max"], 0, 1)
    if soc_max <= soc_min:
        raise ValueError(f"{s}.soc_max: must exceed soc_min ({soc_min}), got {soc_max}")
    return BatteryParams(
        capacity_ah=check_range(s, "capacity_ah", sec["capacity_ah"], 0, 1000, lo_open=True),
        soc_breakpoints=tuple(socs.tolist()),
        open_circuit_voltage=tuple((voc * n).tolist()),
        resistance_discharge=tuple((r_dis * n).tolist()),
        resistance_charge=tuple((r_chg * n).tolist()),
        max_discharge_current=check_range(
            s, "max_discharge_current", sec["max_discharge_current"], 0, 5000, lo_open=True
        ),
        max_charge_current=check_range(
            s, "max_charge_current", sec["max_charge_current"], 0, 5000, lo_open=True
        ),
        min_voltage=v_min * n,
        max_voltage=v_max * n,
        soc_min=soc_min,
        soc_max=soc_max,
        cells_in_series=n,
    )


def _transmission(
    sec: dict[str, Any], engine: EngineParams, wheel_radius: float
) -> TransmissionParams:
    s = "transmission"
    check_keys(
        s,
        sec,
        {
            "gear_ratios",
            "final_drive_ratio",
            "efficiency",
            "upshift_speed_kmh",
            "power_downshift",
            "kick_down_counts_motor",
        },
    )
    power_downshift = check_bool(s, "power_downshift", sec["power_downshift"])
    counts_motor = check_bool(s, "kick_down_counts_motor", sec["kick_down_counts_motor"])
    gears = check_table(s, "gear_ratios", sec["gear_ratios"], 0, 100, lo_open=True)
    if any(b >= a for a, b in itertools.pairwise(gears)):
        raise ValueError(
            f"{s}.gear_ratios: must be strictly decreasing (first gear first), got {list(gears)}"
        )
    final = check_range(s, "final_drive_ratio", sec["final_drive_ratio"], 0, 100, lo_open=True)
    ratios = tuple(g * final for g in gears)
    ups = (
        check_table(
            s,
            "upshift_speed_kmh",
            sec["upshift_speed_kmh"],
            0,
            400,
            lo_open=True,
            increasing=True,
            length=len(ratios) - 1,
        )
        if len(ratios) > 1
        else ()
    )
    if len(ratios) == 1 and sec["upshift_speed_kmh"]:
        raise ValueError(f"{s}.upshift_speed_kmh: must be empty for a single gear")
    upshift = tuple(u * KMH for u in ups)
    for g, v in enumerate(upshift):  # g: index of the lower gear
        w_low = v / wheel_radius * ratios[g]
        w_high = v / wheel_radius * ratios[g + 1]
        if w_low > engine.max_speed:
            raise ValueError(
                f"{s}.upshift_speed_kmh[{g}]: gear {g + 1} reaches {w_low:.0f} rad/s at "
                f"{ups[g]} km/h, above the engine's highest speed ({engine.max_speed:.0f} rad/s)"
            )
        if w_high < engine.min_speed:
            raise ValueError(
                f"{s}.upshift_speed_kmh[{g}]: gear {g + 2} starts at {w_high:.0f} rad/s at "
                f"{ups[g]} km/h, below the engine's lowest speed ({engine.min_speed:.0f} rad/s)"
            )
    return TransmissionParams(
        ratios=ratios,
        efficiency=check_range(s, "efficiency", sec["efficiency"], 0.5, 1.0),
        upshift_speeds=upshift,
        power_downshift=power_downshift,
        kick_down_counts_motor=counts_motor,
    )


TOP_LEVEL = {
    "body",
    "mass",
    "transmission",
    "engine",
    "motor",
    "battery",
    "converter_efficiency",
    "aux_power",
}


def parse_vehicle_params(data: dict[str, Any], base_dir: str | Path | None = None) -> VehicleParams:
    """Validate a vehicle.yaml mapping (already loaded) into :class:`VehicleParams`.

    Data files named with a relative path resolve against ``base_dir`` (default: the config
    directory, :func:`~hev_ecms_ros.core.config.config_dir`).
    """
    base = config_dir() if base_dir is None else Path(base_dir)
    check_keys("vehicle", data, TOP_LEVEL)
    mass = _mass(check_mapping("mass", data["mass"]))
    engine = _engine(check_mapping("engine", data["engine"]), base)
    motor = _motor(check_mapping("motor", data["motor"]), base)
    battery = _battery(check_mapping("battery", data["battery"]), base)
    m_all = total_mass(mass, engine.max_power, motor.max_power, battery.capacity_ah)
    body = _body(check_mapping("body", data["body"]), m_all)
    transmission = _transmission(
        check_mapping("transmission", data["transmission"]), engine, body.wheel_radius
    )
    return VehicleParams(
        body=body,
        mass=mass,
        transmission=transmission,
        engine=engine,
        motor=motor,
        battery=battery,
        aux_power=check_range("vehicle", "aux_power", data["aux_power"], 0, 1e5),
        converter_efficiency=check_range(
            "vehicle", "converter_efficiency", data["converter_efficiency"], 0.5, 1.0
        ),
    )


def load_vehicle_params(path: str | Path | None = None) -> VehicleParams:
    """Load ``config/vehicle.yaml`` (or ``path``; its data files relative to its directory)."""
    data = load_yaml("vehicle" if path is None else path)
    try:
        return parse_vehicle_params(data, None if path is None else Path(path).parent)
    except ValueError as exc:
        where = "vehicle.yaml" if path is None else str(path)
        raise ValueError(f"{where}: {exc}") from None
