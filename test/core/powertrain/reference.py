"""Independent readings of config/vehicle.yaml and config/data/*.csv for the powertrain tests.

Nothing here imports the powertrain code: the files are read with the csv module and the
quantities are computed from their definitions (scaling rule, loss from efficiency, pack =
cells in series), so the tests compare the model against the data, not against itself.
"""

from __future__ import annotations

import csv
import itertools
import math
from functools import cache
from pathlib import Path
from typing import Any

import yaml

CONFIG = Path(__file__).resolve().parents[3] / "config"
RPM = math.pi / 30.0


@cache
def vehicle() -> dict[str, Any]:
    data = yaml.safe_load((CONFIG / "vehicle.yaml").read_text(encoding="utf-8"))
    assert isinstance(data, dict)
    return data


def rows(name: str) -> list[dict[str, float]]:
    """Data rows of config/data/<name> as floats (comment lines skipped)."""
    with (CONFIG / "data" / name).open(encoding="utf-8") as fh:
        lines = [ln for ln in fh if ln.strip() and not ln.startswith("#")]
    return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(lines)]


# --- engine: Table 1 ratings, ALPHA data, scaled as ADVISOR/ALPHA scale ---------------------
ENGINE_T, ENGINE_P = 183.0, 130e3  # Table 1
ENGINE_LHV_MAP = 41.835e6  # J/kg, test fuel of the map (vehicle.yaml)
LHV = 42.5e6  # J/kg, project fuel


def _scales(name: str, column: str, torque: float, power: float) -> tuple[float, float]:
    """(torque scale, speed scale): the curve's peak torque -> ``torque``, then its peak power
    (highest point power) -> ``power``, as ADVISOR and ALPHA scale a component."""
    curve = rows(name)
    s_t = torque / max(r[column] for r in curve)
    return s_t, power / (s_t * max(r["speed_rad_s"] * r[column] for r in curve))


@cache
def engine_scales() -> tuple[float, float]:
    """Engine: peak torque -> 183 N·m, then peak power -> 130 kW."""
    return _scales("engine_full_load.csv", "torque_nm", ENGINE_T, ENGINE_P)


@cache
def engine_points() -> list[tuple[float, float, float]]:
    """Scaled map points (speed rad/s, torque N·m, fuel power W of the map)."""
    s_t, s_w = engine_scales()
    return [
        (
            r["speed_rpm"] * RPM * s_w,
            r["torque_nm"] * s_t,
            r["fuel_g_per_s"] * 1e-3 * s_t * s_w * ENGINE_LHV_MAP,
        )
        for r in rows("engine_fuel_map.csv")
    ]


def engine_speeds() -> list[float]:
    return sorted({w for w, _, _ in engine_points()})


def full_load_scaled() -> list[tuple[float, float]]:
    s_t, s_w = engine_scales()
    return [(r["speed_rad_s"] * s_w, r["torque_nm"] * s_t) for r in rows("engine_full_load.csv")]


# --- motor: Table 1 ratings, ADVISOR MC_PM49, same scaling rule -----------------------------
MOTOR_T, MOTOR_P = 130.0, 35e3  # Table 1


@cache
def motor_scales() -> tuple[float, float]:
    """Motor: peak motoring torque -> 130 N·m, then its peak power -> 35 kW."""
    return _scales("motor_max_torque.csv", "max_motoring_torque_nm", MOTOR_T, MOTOR_P)


@cache
def motor_points() -> list[tuple[float, float, float, bool]]:
    """Scaled map points (speed, torque, loss W, inside the source envelope)."""
    s_t, s_w = motor_scales()
    out = []
    for r in rows("motor_efficiency_map.csv"):
        w, t, eta = r["speed_rad_s"], r["torque_nm"], r["efficiency"]
        loss = (1 / eta - 1) * t * w if t > 0 else (1 - eta) * abs(t * w)
        out.append((w * s_w, t * s_t, loss * s_t * s_w, r["in_envelope"] == 1.0))
    return out


def motor_zero_torque_loss(speed: float) -> float:
    """No-load loss (source rule: the loss at the lowest positive torque), linear in speed."""
    by_speed: dict[float, tuple[float, float]] = {}
    for w, t, loss, _ in motor_points():
        if t > 0 and (w not in by_speed or t < by_speed[w][0]):
            by_speed[w] = (t, loss)
    ws = sorted(by_speed)
    speed = min(max(speed, ws[0]), ws[-1])
    for a, b in itertools.pairwise(ws):
        if a <= speed <= b:
            la, lb = by_speed[a][1], by_speed[b][1]
            return la + (lb - la) * (speed - a) / (b - a)
    raise AssertionError("unreachable")


# --- battery: ADVISOR ESS_LI7_temp cell x cells in series -----------------------------------
def pack_tables() -> tuple[list[float], list[float], list[float], list[float]]:
    """(SoC, Voc V, R_dis Ω, R_chg Ω) of the pack."""
    n = vehicle()["battery"]["cells_in_series"]
    cells = rows("battery_cell.csv")
    return (
        [r["soc"] for r in cells],
        [r["open_circuit_voltage_v"] * n for r in cells],
        [r["resistance_discharge_ohm"] * n for r in cells],
        [r["resistance_charge_ohm"] * n for r in cells],
    )


def interp(x: float, xs: list[float], ys: list[float]) -> float:
    for a, b, ya, yb in zip(xs, xs[1:], ys, ys[1:], strict=False):
        if a <= x <= b:
            return ya + (yb - ya) * (x - a) / (b - a)
    raise ValueError(f"{x} outside {xs[0]}..{xs[-1]}")


def pack_at(soc: float) -> tuple[float, float, float]:
    """(Voc, R_dis, R_chg) of the pack at SoC (linear between the cell table's SoCs)."""
    s, v, rd, rc = pack_tables()
    return interp(soc, s, v), interp(soc, s, rd), interp(soc, s, rc)


def pack_window() -> tuple[float, float]:
    b = vehicle()["battery"]
    n = b["cells_in_series"]
    return b["cell_min_voltage"] * n, b["cell_max_voltage"] * n


def eq16_current(voc: float, r: float, p: float) -> float:
    return (voc - math.sqrt(voc**2 - 4 * r * p)) / (2 * r)


# --- gearbox ---------------------------------------------------------------------------------
def overall_ratios() -> list[float]:
    tr = vehicle()["transmission"]
    return [g * tr["final_drive_ratio"] for g in tr["gear_ratios"]]


# --- the measured maps at any point (independent interpolation of the CSV data) ------------
def _column_interp(ts: list[float], zs: list[float], t: float) -> float:
    """Linear in torque along one map speed, the end segments continued beyond the data."""
    if t <= ts[0]:
        return zs[0] + (zs[1] - zs[0]) * (t - ts[0]) / (ts[1] - ts[0])
    if t >= ts[-1]:
        return zs[-1] + (zs[-1] - zs[-2]) * (t - ts[-1]) / (ts[-1] - ts[-2])
    return interp(t, ts, zs)


Columns = dict[float, tuple[list[float], list[float]]]


def _speed_interp(columns: Columns, w: float, t: float) -> float:
    ws = sorted(columns)
    w = min(max(w, ws[0]), ws[-1])
    for a, b in itertools.pairwise(ws):
        if a <= w <= b:
            za = _column_interp(*columns[a], t)
            zb = _column_interp(*columns[b], t)
            return za + (zb - za) * (w - a) / (b - a)
    raise AssertionError("unreachable")


@cache
def _engine_columns() -> dict[float, tuple[list[float], list[float]]]:
    cols: dict[float, list[tuple[float, float]]] = {}
    for w, t, pf in engine_points():
        cols.setdefault(w, []).append((t, pf))
    return {w: ([t for t, _ in sorted(v)], [p for _, p in sorted(v)]) for w, v in cols.items()}


@cache
def _motor_columns() -> dict[float, tuple[list[float], list[float]]]:
    cols: dict[float, list[tuple[float, float]]] = {}
    for w, t, loss, _ in motor_points():
        cols.setdefault(w, []).append((t, loss))
    out = {}
    for w, v in cols.items():
        v = sorted(v)
        lowest_positive = min((t, loss) for t, loss in v if t > 0)
        v = sorted([*v, (0.0, lowest_positive[1])])  # the source's zero-torque rule
        out[w] = ([t for t, _ in v], [loss for _, loss in v])
    return out


def engine_map_fuel_power(w: float, t: float) -> float:
    """Fuel power (W) of the scaled measured map at any running point (>= 0)."""
    return max(0.0, _speed_interp(_engine_columns(), w, t))


def motor_map_loss(w: float, t: float) -> float:
    """Loss (W) of the scaled measured motor map at a turning point."""
    return _speed_interp(_motor_columns(), w, t)
