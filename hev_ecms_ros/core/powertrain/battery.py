"""Battery: internal-resistance model with SoC tables (paper eq. 16-17).

The pack is ``cells_in_series`` cells of one measured cell (``config/data/battery_cell.csv``):
open-circuit voltage and resistances are the cell's × the cell count, the capacity is the
cell's. The cell's voltage window [V_min, V_max] bounds the terminal voltage V = Voc − R·I, which
at a given SoC is a limit on the current: I <= (Voc − V_min)/R_dis while discharging and
−I <= (V_max − Voc)/R_chg while charging (:func:`current_limits`, together with the fixed
current limits).

With terminal power P (+ = discharge) the current solves R·I² − Voc·I + P = 0; the physical
root is eq. 16, I = (Voc − sqrt(Voc² − 4·R·P)) / (2R), evaluated in the algebraically equal,
cancellation-free form I = 2P / (Voc + sqrt(Voc² − 4·R·P)). R is the discharge table's value
for P > 0 and the charge table's otherwise. P > Voc²/(4R) has no solution (beyond the
battery's maximum power): it is flagged infeasible and the current is reported at the maximum
power point I = Voc/(2R) instead of NaN. SoC follows eq. 17: SoC' = SoC − dt·I / (3600·Q).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.types import BoolArray, FloatArray


@dataclass(frozen=True)
class BatteryParams:
    """Battery parameters (SI except capacity in Ah, as in the paper)."""

    capacity_ah: float
    soc_breakpoints: tuple[float, ...]
    open_circuit_voltage: tuple[float, ...]  # V
    resistance_discharge: tuple[float, ...]  # Ω
    resistance_charge: tuple[float, ...]  # Ω
    max_discharge_current: float  # A
    max_charge_current: float  # A (magnitude)
    min_voltage: float  # V, pack terminal voltage window
    max_voltage: float  # V
    soc_min: float
    soc_max: float
    cells_in_series: int


def open_circuit_voltage(params: BatteryParams, soc: ArrayLike) -> FloatArray:
    """Voc in V at SoC (linear interpolation, clamped at the table ends)."""
    return np.asarray(
        np.interp(
            np.asarray(soc, dtype=np.float64), params.soc_breakpoints, params.open_circuit_voltage
        ),
        dtype=np.float64,
    )


def resistance(params: BatteryParams, soc: ArrayLike, discharging: ArrayLike) -> FloatArray:
    """Internal resistance in Ω at SoC, from the discharge or charge table."""
    s = np.asarray(soc, dtype=np.float64)
    r_dis = np.interp(s, params.soc_breakpoints, params.resistance_discharge)
    r_chg = np.interp(s, params.soc_breakpoints, params.resistance_charge)
    return np.asarray(np.where(np.asarray(discharging, dtype=bool), r_dis, r_chg), dtype=np.float64)


def current_limits(
    params: BatteryParams, voc: ArrayLike, r_dis: ArrayLike, r_chg: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """(discharge, charge) current limits in A (magnitudes, >= 0): fixed limits and window."""
    v = np.asarray(voc, dtype=np.float64)
    rd = np.asarray(r_dis, dtype=np.float64)
    rc = np.asarray(r_chg, dtype=np.float64)
    i_dis = np.minimum(params.max_discharge_current, (v - params.min_voltage) / rd)
    i_chg = np.minimum(params.max_charge_current, (params.max_voltage - v) / rc)
    return (
        np.asarray(np.maximum(i_dis, 0.0), dtype=np.float64),
        np.asarray(np.maximum(i_chg, 0.0), dtype=np.float64),
    )


def current(voc: ArrayLike, r: ArrayLike, power: ArrayLike) -> tuple[FloatArray, BoolArray]:
    """Eq. 16 current in A (+ = discharge) and the mask P <= Voc²/(4R) (solution exists)."""
    v = np.asarray(voc, dtype=np.float64)
    rr = np.asarray(r, dtype=np.float64)
    p = np.asarray(power, dtype=np.float64)
    disc = v * v - 4.0 * rr * p
    ok = disc >= 0.0
    i = np.where(ok, 2.0 * p / (v + np.sqrt(np.maximum(disc, 0.0))), v / (2.0 * rr))
    return np.asarray(i, dtype=np.float64), np.asarray(ok, dtype=np.bool_)


def soc_next(
    params: BatteryParams, soc: ArrayLike, battery_current: ArrayLike, dt: float
) -> FloatArray:
    """Eq. 17: SoC after dt seconds of constant current."""
    s = np.asarray(soc, dtype=np.float64)
    i = np.asarray(battery_current, dtype=np.float64)
    return np.asarray(s - dt * i / (3600.0 * params.capacity_ah), dtype=np.float64)
