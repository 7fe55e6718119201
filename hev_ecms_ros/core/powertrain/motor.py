"""Electric motor/generator with inverter: measured efficiency map and eq. 15's fit (eq. 14-15).

Data (``config/data/``, sources in ``config/data/README.md``): the efficiency of motor +
inverter over speed and torque, motoring (T > 0) and generating (T < 0), and the source's torque
envelope. The loss of a map point is (1/η − 1)·T·w motoring and (1 − η)·|T·w| generating. The map
has no point at zero torque or zero speed; the source's own rule fills them: the loss at T = 0 is
the loss at the lowest positive torque, the loss below the lowest speed is that of the lowest
speed. Scaling as for the engine (ADVISOR practice): torque axis × ``torque_scale`` (the source's
peak torque becomes ``max_torque``), speed axis × ``speed_scale`` (its peak power becomes
``max_power``), losses × both (efficiency unchanged at corresponding points).

Electric power at the terminals: P_em = T·w + P_loss(w, T) while the shaft turns (the motor sits
on the gearbox input shaft and spins with it, so its no-load loss P_loss(w, 0) applies even at
zero torque); 0 at standstill (de-energised). Two models of P_loss, one chosen by
``loss_model``:

* ``fit`` (default, paper eq. 15 per quadrant): at each map speed
  P_loss = u6 + u5±·T + u4±·T² for T >= 0 (+) and T < 0 (−), through the zero-torque value u6
  of the map, least squares over the map points inside the source's envelope of that quadrant;
  a concave quadrant (u4 < 0) gets the least-squares line instead. Coefficients linear in speed
  between map speeds, held beyond the first/last.
* ``map``: the loss map itself, linear in torque along each map speed (extended linearly beyond
  the data, e.g. regeneration stronger than the source's grid) and linear in speed.

The usable envelope is the vehicle's rating, min(``max_torque``, ``max_power`` / w) in both
directions.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.powertrain.tables import ColumnMap, speed_columns
from hev_ecms_ros.core.types import FloatArray

LOSS_MODELS = ("fit", "map")


@dataclass(frozen=True)
class MotorParams:
    """Motor parameters (SI: W, N·m, rad/s); map data as in the source."""

    max_power: float  # W, rating (Table 1)
    max_torque: float  # N·m, rating (Table 1), both directions
    map_speed: tuple[float, ...]  # rad/s, source map points (no zero speed)
    map_torque: tuple[float, ...]  # N·m (no zero torque)
    map_efficiency: tuple[float, ...]  # motor + inverter, (0, 1]
    map_in_envelope: tuple[bool, ...]  # point inside the source's torque envelope
    torque_scale: float  # max_torque / peak source motoring torque
    speed_scale: float  # max_power / (torque_scale · peak source motoring power)
    loss_model: str  # "fit" (eq. 15 per quadrant) or "map"


@dataclass(frozen=True)
class LossFitError:
    """Error of the eq. 15 fit on the map points inside the source envelope (scaled motor)."""

    speed: FloatArray  # rad/s per point
    torque: FloatArray  # N·m
    loss: FloatArray  # W, map
    error: FloatArray  # W, fit − map

    def rms(self) -> float:
        return float(np.sqrt(np.mean(self.error**2)))

    def relative_to_electric_power(self) -> FloatArray:
        """Error relative to the map's |electric power| T·w + loss at each point."""
        return np.asarray(self.error / np.abs(self.torque * self.speed + self.loss))


def torque_limit(params: MotorParams, speed: ArrayLike) -> FloatArray:
    """Envelope magnitude in N·m: min(T_max, P_max / w) (same for motoring and generating)."""
    w = np.abs(np.asarray(speed, dtype=np.float64))
    return np.asarray(
        np.minimum(params.max_torque, params.max_power / np.maximum(w, 1e-12)), dtype=np.float64
    )


def _quadrant_fit(t: FloatArray, y: FloatArray) -> tuple[float, float]:
    """Least-squares (u5, u4) of y = u5·t + u4·t² (through 0); the line if u4 < 0."""
    a = np.stack([t, t * t], axis=1)
    (u5, u4), *_ = np.linalg.lstsq(a, y, rcond=None)
    if u4 < 0.0:
        return float(np.dot(t, y) / np.dot(t, t)), 0.0
    return float(u5), float(u4)


class Motor:
    """The scaled motor + inverter: loss by the chosen model, electric power, the eq. 15 fit."""

    def __init__(self, params: MotorParams) -> None:
        self.params = params
        p = params
        s_t, s_w = p.torque_scale, p.speed_scale
        w = np.asarray(p.map_speed, dtype=np.float64)
        t = np.asarray(p.map_torque, dtype=np.float64)
        eta = np.asarray(p.map_efficiency, dtype=np.float64)
        inside = np.asarray(p.map_in_envelope, dtype=np.bool_)
        mech = t * w
        loss = np.where(t > 0.0, (1.0 / eta - 1.0) * mech, (1.0 - eta) * np.abs(mech))
        w, t, loss = w * s_w, t * s_t, loss * (s_t * s_w)
        speeds, rows = speed_columns("motor efficiency map", w, t)
        cols_t, cols_l = [], []
        u = np.zeros((5, speeds.size))  # u6, u5+, u4+, u5-, u4-
        for k, r in enumerate(rows):
            tk, lk, ik = t[r], loss[r], inside[r]
            pos = tk > 0.0
            if not (np.any(pos) and np.any(~pos)):
                raise ValueError(f"motor efficiency map: speed {speeds[k]:g} lacks a quadrant")
            u6 = float(lk[pos][0])  # the source's rule: T = 0 as the lowest positive torque
            cols_t.append(np.concatenate([tk[~pos], [0.0], tk[pos]]))
            cols_l.append(np.concatenate([lk[~pos], [u6], lk[pos]]))
            u[0, k] = u6
            for sel, rows_u in ((pos & ik, (1, 2)), (~pos & ik, (3, 4))):
                if np.count_nonzero(sel) < 2:
                    raise ValueError(
                        f"motor efficiency map: speed {speeds[k]:g} has fewer than 2 points "
                        "inside the envelope in a quadrant"
                    )
                u[rows_u[0], k], u[rows_u[1], k] = _quadrant_fit(tk[sel], lk[sel] - u6)
        self.map = ColumnMap(speeds, cols_t, cols_l)
        self.fit_speed = speeds
        self.fit_u = u
        self.fit_speed.setflags(write=False)
        self.fit_u.setflags(write=False)
        fit_at = self.fit_loss(w[inside], t[inside])
        self.fit_error = LossFitError(
            speed=w[inside], torque=t[inside], loss=loss[inside], error=fit_at - loss[inside]
        )

    def quadratic_coefficients(
        self, speed: ArrayLike, torque_sign: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(u4, u5, u6) of eq. 15's loss at shaft speed for the quadrant of ``torque_sign``."""
        w = np.asarray(speed, dtype=np.float64)
        motoring = np.asarray(torque_sign, dtype=np.float64) >= 0.0
        u6, u5p, u4p, u5m, u4m = (np.interp(w, self.fit_speed, row) for row in self.fit_u)
        return (
            np.asarray(np.where(motoring, u4p, u4m), dtype=np.float64),
            np.asarray(np.where(motoring, u5p, u5m), dtype=np.float64),
            np.asarray(u6, dtype=np.float64),
        )

    def fit_loss(self, speed: ArrayLike, torque: ArrayLike) -> FloatArray:
        """Eq. 15 loss in W of a turning motor (see the module doc)."""
        t = np.asarray(torque, dtype=np.float64)
        u4, u5, u6 = self.quadratic_coefficients(speed, t)
        return np.asarray(u6 + t * (u5 + u4 * t), dtype=np.float64)

    def map_loss(self, speed: ArrayLike, torque: ArrayLike) -> FloatArray:
        """Loss in W of a turning motor from the measured map."""
        return self.map(speed, torque)

    def loss(self, speed: ArrayLike, torque: ArrayLike) -> FloatArray:
        """Loss in W of a turning motor by the configured ``loss_model``."""
        if self.params.loss_model == "map":
            return self.map_loss(speed, torque)
        return self.fit_loss(speed, torque)

    def no_load_loss(self, speed: ArrayLike) -> FloatArray:
        """Loss at zero torque in W (u6 of eq. 15); 0 at standstill."""
        w = np.asarray(speed, dtype=np.float64)
        return np.asarray(np.where(w > 0.0, self.loss(w, np.zeros_like(w)), 0.0))

    def electric_power(self, speed: ArrayLike, torque: ArrayLike) -> FloatArray:
        """Electric power in W at the motor terminals (+ = consumed, − = generated)."""
        w = np.asarray(speed, dtype=np.float64)
        t = np.asarray(torque, dtype=np.float64)
        p = t * w + self.loss(w, t)
        return np.asarray(np.where(w > 0.0, p, 0.0), dtype=np.float64)

    def electric_power_at(self, speed: ArrayLike) -> Callable[[FloatArray], FloatArray]:
        """``torque -> electric_power(speed, torque)`` at fixed speeds (broadcast with the
        torques), the same numbers; with the fit the speed interpolations are done once, not per
        call (the torque inversions call it some 60 times)."""
        w = np.asarray(speed, dtype=np.float64)
        if self.params.loss_model == "map":
            return lambda t: self.electric_power(w, t)
        u6, u5p, u4p, u5m, u4m = (np.interp(w, self.fit_speed, row) for row in self.fit_u)
        moving = w > 0.0

        def power(torque: FloatArray) -> FloatArray:
            t = np.asarray(torque, dtype=np.float64)
            motoring = t >= 0.0
            u4 = np.where(motoring, u4p, u4m)
            u5 = np.where(motoring, u5p, u5m)
            p = t * w + (u6 + t * (u5 + u4 * t))
            return np.asarray(np.where(moving, p, 0.0), dtype=np.float64)

        return power

    def efficiency(self, speed: ArrayLike, torque: ArrayLike) -> FloatArray:
        """Efficiency (eq. 14) in [0, 1): mechanical/electric motoring, inverse generating.

        0 where the machine does no useful work (zero mechanical power, or generating less than
        its losses).
        """
        w = np.asarray(speed, dtype=np.float64)
        t = np.asarray(torque, dtype=np.float64)
        p_mech = t * w
        p_el = self.electric_power(w, t)
        with np.errstate(divide="ignore", invalid="ignore"):
            motoring = np.where(p_el > 0.0, p_mech / p_el, 0.0)
            generating = np.where(p_mech < 0.0, p_el / p_mech, 0.0)
        eta = np.where(p_mech > 0.0, motoring, np.where(p_el < 0.0, generating, 0.0))
        return np.asarray(np.clip(eta, 0.0, 1.0), dtype=np.float64)
