"""Internal combustion engine: measured fuel map, full-load curve and eq. 18's quadratic fit.

Data (``config/data/``, sources in ``config/data/README.md``): a measured fuel map (fuel rate of
the test fuel over engine speed and brake torque) and the full-load torque curve of one engine.
They are scaled to the vehicle's ratings the way ADVISOR and ALPHA scale a component: torque
axis × ``torque_scale`` (the curve's peak becomes ``max_torque``), then speed axis ×
``speed_scale`` (the curve's peak power becomes ``max_power``), fuel rate × both, so the brake
specific fuel consumption is unchanged at corresponding points. The fuel power is
P_f = fuel rate × the test fuel's lower heating value (the efficiency the map measured); the
project's fuel mass is P_f / ``lower_heating_value``.

Two models of P_f(w, T), one chosen by ``fuel_model`` (the plant, the ECMS and DP all use it):

* ``fit`` (default, paper eq. 18): P_f = max(0, c1(w) + c2(w)·P + c3(w)·P²) with P = T·w. At
  each map speed c1..c3 are the least-squares quadratic of the measured points weighted by
  1/P_f (relative error); where that quadratic comes out concave (c3 < 0) the weighted line is
  used instead (c3 = 0), so eq. 21's form stays convex. Between map speeds the coefficients are
  linear in speed; beyond the first/last map speed they are held.
* ``map``: the measured map itself, linear in torque along each map speed (extended linearly
  beyond a speed's first and last point) and linear in speed between map speeds
  (:class:`~hev_ecms_ros.core.powertrain.tables.ColumnMap`).

A running engine turns between ``min_speed`` and ``max_speed``, the scaled lowest and highest
map speeds: outside them the map has no data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.powertrain.tables import ColumnMap, speed_columns
from hev_ecms_ros.core.types import FloatArray

FUEL_MODELS = ("fit", "map")


@dataclass(frozen=True)
class EngineParams:
    """Engine parameters (SI: W, N·m, rad/s, J/kg, kg/m³); map data as in the source."""

    max_power: float  # W, rating (Table 1): peak of the scaled full-load curve
    max_torque: float  # N·m, rating (Table 1): peak of the scaled full-load curve
    map_speed: tuple[float, ...]  # rad/s, source map points
    map_torque: tuple[float, ...]  # N·m
    map_fuel_rate: tuple[float, ...]  # g/s of the test fuel
    map_lower_heating_value: float  # J/kg of the map's test fuel
    full_load_speed: tuple[float, ...]  # rad/s, source curve
    full_load_torque: tuple[float, ...]  # N·m
    torque_scale: float  # max_torque / peak source full-load torque
    speed_scale: float  # max_power / (torque_scale · peak source full-load power)
    min_speed: float  # rad/s, lowest scaled map speed
    max_speed: float  # rad/s, highest scaled map speed
    fuel_model: str  # "fit" (eq. 18) or "map"
    lower_heating_value: float  # J/kg of the project's fuel
    fuel_density: float  # kg/m³


@dataclass(frozen=True)
class FitError:
    """Relative error of the eq. 18 fit on the measured points (scaled engine)."""

    speed: FloatArray  # rad/s per point
    torque: FloatArray  # N·m per point
    relative: FloatArray  # (fit − map) / map per point

    @property
    def max_abs(self) -> float:
        return float(np.max(np.abs(self.relative)))

    @property
    def mean_abs(self) -> float:
        return float(np.mean(np.abs(self.relative)))


def _weighted_poly(p: FloatArray, pf: FloatArray, degree: int) -> tuple[float, float, float]:
    coef = np.polyfit(p, pf, degree, w=1.0 / pf)  # relative least squares
    c = np.zeros(3)
    c[: degree + 1] = coef[::-1]
    return float(c[0]), float(c[1]), float(c[2])


class Engine:
    """The scaled engine: full load, fuel power by the chosen model, the eq. 18 fit."""

    def __init__(self, params: EngineParams) -> None:
        self.params = params
        p = params
        s_t, s_w = p.torque_scale, p.speed_scale
        self._fl_w = np.asarray(p.full_load_speed, dtype=np.float64) * s_w
        self._fl_t = np.asarray(p.full_load_torque, dtype=np.float64) * s_t
        w = np.asarray(p.map_speed, dtype=np.float64) * s_w
        t = np.asarray(p.map_torque, dtype=np.float64) * s_t
        pf = np.asarray(p.map_fuel_rate, dtype=np.float64) * (s_t * s_w * 1e-3)
        pf = pf * p.map_lower_heating_value  # W
        speeds, rows = speed_columns("engine fuel map", w, t)
        self.map = ColumnMap(speeds, [t[r] for r in rows], [pf[r] for r in rows])
        c = np.zeros((3, speeds.size))
        rel = np.empty(w.size)
        for k, r in enumerate(rows):
            pk = t[r] * speeds[k]
            c1, c2, c3 = _weighted_poly(pk, pf[r], 2)
            if c3 < 0.0:  # concave: the weighted line keeps eq. 21 convex
                c1, c2, c3 = _weighted_poly(pk, pf[r], 1)
            c[:, k] = (c1, c2, c3)
            rel[r] = (c1 + c2 * pk + c3 * pk**2) / pf[r] - 1.0
        self.fit_speed = speeds
        self.fit_c1, self.fit_c2, self.fit_c3 = c[0].copy(), c[1].copy(), c[2].copy()
        self.fit_error = FitError(speed=w, torque=t, relative=rel)
        for arr in (self.fit_speed, self.fit_c1, self.fit_c2, self.fit_c3, self._fl_w, self._fl_t):
            arr.setflags(write=False)

    def max_torque(self, speed: ArrayLike) -> FloatArray:
        """Full-load torque in N·m: min(curve(w), P_max / w); 0 outside [min, max] speed."""
        w = np.asarray(speed, dtype=np.float64)
        p = self.params
        curve = np.interp(w, self._fl_w, self._fl_t)
        power_limit = p.max_power / np.maximum(w, 1e-9)
        inside = (w >= p.min_speed - 1e-9) & (w <= p.max_speed + 1e-9)
        return np.asarray(np.where(inside, np.minimum(curve, power_limit), 0.0), dtype=np.float64)

    def fuel_coefficients(self, speed: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(c1 W, c2 -, c3 1/W) of the eq. 18 fit at engine speed (held beyond the map)."""
        w = np.asarray(speed, dtype=np.float64)
        return (
            np.interp(w, self.fit_speed, self.fit_c1),
            np.interp(w, self.fit_speed, self.fit_c2),
            np.interp(w, self.fit_speed, self.fit_c3),
        )

    def fit_fuel_power(self, speed: ArrayLike, torque: ArrayLike) -> FloatArray:
        """Eq. 18 fuel power in W of a running engine: max(0, c1 + c2·P + c3·P²), P = T·w."""
        w = np.asarray(speed, dtype=np.float64)
        c1, c2, c3 = self.fuel_coefficients(w)
        pe = np.asarray(torque, dtype=np.float64) * w
        return np.asarray(np.maximum(0.0, c1 + pe * (c2 + c3 * pe)), dtype=np.float64)

    def map_fuel_power(self, speed: ArrayLike, torque: ArrayLike) -> FloatArray:
        """Fuel power in W of a running engine from the measured map (>= 0)."""
        return np.asarray(np.maximum(0.0, self.map(speed, torque)), dtype=np.float64)

    def fuel_power(self, speed: ArrayLike, torque: ArrayLike) -> FloatArray:
        """Fuel power in W of a running engine by the configured ``fuel_model``."""
        if self.params.fuel_model == "map":
            return self.map_fuel_power(speed, torque)
        return self.fit_fuel_power(speed, torque)
