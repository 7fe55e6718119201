"""Backward (quasi-static) model of the parallel pre-transmission HEV (paper section 3).

Power flow per sample, from the road back to the fuel tank and the battery:

    wheels <- gearbox (ratio, eta_gb) <- shaft  = engine (via clutch)  +  motor
                                                                          ^ converter eta_mb
                                                                          battery (+ aux load)

* :meth:`Powertrain.demand` turns (speed, acceleration, slope) into the torque and speed the
  gearbox input shaft must deliver. It does not depend on the torque split.
* :meth:`Powertrain.evaluate` takes the shaft demand, a candidate motor torque and the SoC
  and returns everything that follows (fuel, battery current, next SoC, friction brake,
  feasibility). It is the single place the physics lives; all arguments broadcast, so ECMS
  can pass (n, 1) demands with (n, c) candidates and DP an SoC grid.

Rules, in the order evaluate applies them:

* Standstill (shaft speed 0, gear 0): stop-start, the engine is off and burns nothing; the
  motor is de-energised (its torque is forced to 0); only the auxiliary load drains the battery.
* Engine torque T_e = T_shaft − T_motor. If T_e > ``ENGINE_ON_TORQUE`` the engine runs and
  delivers it, otherwise the engine is off (clutch open, no drag, zero fuel).
* Clutch slip: a running engine never turns slower than its lowest speed (the fuel map's lowest
  speed: below it there are no fuel data). Below that shaft speed it runs at its lowest speed
  with a slipping clutch that passes its torque; fuel is evaluated at that speed and the slip
  power T_e·(w_min − w_shaft) is dissipated in the clutch.
* Braking: with the engine off, any shaft torque the motor does not absorb (T_motor > T_shaft)
  is taken by the friction brake at the wheels. Motor torque above max(T_shaft, 0) means the
  motor pushes against the brake (or, under traction, that the engine would have to absorb
  torque): flagged ``Violation.ENGINE_NEGATIVE``.
* Fuel: the engine's fuel power by its configured model (eq. 18 fit or the measured map).
* Electric path: P_motor,el (motor loss by its configured model: eq. 15 fit or the measured
  map) -> converter (eq. 20: P_b = P_m / eta_mb when motoring, P_b = eta_mb·P_m when
  generating) -> battery terminal power P_b; the battery supplies P_b + P_aux (eq. 16), its
  chemical power is Voc·I (= P_b + P_aux + I²R) and its SoC follows eq. 17. The current limits
  are the fixed ones and the cell voltage window at the SoC (``battery.current_limits``).

Energy ledger (closes exactly, see test/core/powertrain/test_energy_balance.py):
  engine shaft work + motor shaft work = wheel work + gearbox loss + friction brake + clutch slip
  battery chemical energy Voc·I = P_b + P_aux + I²·R; P_b = P_motor,el ± converter loss;
  P_motor,el = motor shaft power + motor loss; fuel power = engine work / engine efficiency.
"""

from __future__ import annotations

import bisect
import enum
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.powertrain import battery as bat
from hev_ecms_ros.core.powertrain import motor as mot
from hev_ecms_ros.core.powertrain import transmission as trn
from hev_ecms_ros.core.powertrain.engine import Engine
from hev_ecms_ros.core.powertrain.motor import Motor
from hev_ecms_ros.core.powertrain.params import VehicleParams, load_vehicle_params
from hev_ecms_ros.core.powertrain.vehicle import road_load_force
from hev_ecms_ros.core.types import BoolArray, FloatArray, IntArray

ENGINE_ON_TORQUE = 1e-6  # N·m: engine torque requests at or below this leave the engine off
TORQUE_TOL = 1e-7  # N·m slack on torque limits (rounding of candidates computed from power)
CURRENT_TOL = 1e-9  # A slack on current limits
BISECTION_STEPS = 60  # torque inversion of the motor's electric power (interval / 2^60)


class Violation(enum.IntFlag):
    """Bits of :attr:`StepResult.violation` (0 = feasible)."""

    MOTOR_TORQUE = 1  # |T_motor| above the motor envelope min(T_max, P_max / w)
    ENGINE_TORQUE = 2  # running engine above its full-load torque at its speed
    ENGINE_NEGATIVE = 4  # T_motor > max(T_shaft, 0): engine would have to absorb torque
    ENGINE_SPEED = 8  # running engine above its maximum speed
    BATTERY_CURRENT = 16  # current beyond the discharge/charge limit (fixed or voltage window)
    BATTERY_POWER = 32  # P_b + P_aux > Voc² / (4R): no solution of eq. 16
    SOC_LIMIT = 64  # next SoC outside [soc_min, soc_max] and moving further out
    DEMAND = 128  # shaft torque beyond engine + motor capability (independent of the split)


@dataclass(frozen=True)
class Demand:
    """What the wheels ask of the powertrain per sample (arrays of the input shape)."""

    wheel_force: FloatArray  # N, eq. 11
    wheel_speed: FloatArray  # rad/s
    wheel_power: FloatArray  # W, wheel_force·speed (+ = traction)
    gear: IntArray  # 0 at standstill, else 1..n_gears
    shaft_speed: FloatArray  # rad/s at the gearbox input (= motor speed = engine speed if on)
    shaft_torque: FloatArray  # N·m required at the gearbox input (gearbox losses included)
    power_request: FloatArray  # W, shaft_torque·shaft_speed (P_r of eq. 19)


@dataclass(frozen=True)
class SampleDemand:
    """:class:`Demand` of one sample as Python numbers (:meth:`Powertrain.demand_sample`)."""

    wheel_force: float
    wheel_speed: float
    wheel_power: float
    gear: int
    shaft_speed: float
    shaft_torque: float
    power_request: float


@dataclass(frozen=True)
class StepResult:
    """Outcome of one candidate split (arrays of the broadcast input shape)."""

    engine_torque: FloatArray  # N·m (0 when off)
    engine_speed: FloatArray  # rad/s (0 when off; its lowest speed when the clutch slips)
    engine_on: BoolArray
    engine_power: FloatArray  # W, engine_torque·engine_speed
    fuel_rate: FloatArray  # kg/s, >= 0, 0 when the engine is off
    fuel_power: FloatArray  # W, fuel_rate·LHV (eq. 18)
    motor_torque: FloatArray  # N·m actually applied (0 at standstill)
    motor_speed: FloatArray  # rad/s
    motor_power_electric: FloatArray  # W at the motor terminals (+ = consumed)
    battery_power: FloatArray  # W at the battery terminals for the motor (+ = discharge)
    battery_current: FloatArray  # A, eq. 16 with P_b + P_aux (+ = discharge)
    chemical_power: FloatArray  # W, Voc·I (+ = discharge): P_b + P_aux + I²R
    open_circuit_voltage: FloatArray  # V, Voc at the SoC before the step
    battery_voltage: FloatArray  # V at the terminals: Voc − R·I at the SoC before the step
    soc_next: FloatArray  # eq. 17
    brake_power: FloatArray  # W dissipated by the friction brake (>= 0)
    clutch_slip_power: FloatArray  # W dissipated by the slipping clutch (>= 0)
    feasible: BoolArray
    violation: IntArray  # bitmask of Violation


def _finite(name: str, arr: FloatArray) -> None:
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or infinite values")


def _interp(x: float, xp: list[float], fp: list[float]) -> float:
    """numpy.interp of one finite x on increasing breakpoints xp, the same operations (ends
    held, a breakpoint's own value at a breakpoint, else slope·(x − xp[j]) + fp[j])."""
    if x > xp[-1]:
        return fp[-1]
    if x < xp[0]:
        return fp[0]
    j = bisect.bisect_right(xp, x) - 1  # xp[j] <= x < xp[j + 1], or j = n - 1 at x == xp[-1]
    if j == len(xp) - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    return slope * (x - xp[j]) + fp[j]


class Powertrain:
    """Vectorised backward model built from :class:`VehicleParams` (default: vehicle.yaml)."""

    def __init__(self, params: VehicleParams | None = None) -> None:
        self.params = params if params is not None else load_vehicle_params()
        self.engine = Engine(self.params.engine)
        self.motor = Motor(self.params.motor)
        b = self.params.battery
        self._soc_bp = np.asarray(b.soc_breakpoints, dtype=np.float64)
        self._voc = np.asarray(b.open_circuit_voltage, dtype=np.float64)
        self._r_dis = np.asarray(b.resistance_discharge, dtype=np.float64)
        self._r_chg = np.asarray(b.resistance_charge, dtype=np.float64)
        # tables of demand_sample (Python floats)
        self._ratios = [float(r) for r in self.params.transmission.ratios]
        self._upshift = [float(v) for v in self.params.transmission.upshift_speeds]
        self._fl_w = [float(x) for x in self.engine._fl_w]
        self._fl_t = [float(x) for x in self.engine._fl_t]
        self._fit_w = [float(x) for x in self.motor.fit_speed]
        self._fit_u = [[float(x) for x in row] for row in self.motor.fit_u]
        soc_min = np.asarray(float(b.soc_min), dtype=np.float64)
        self._p_em_max_soc_min = float(self._motor_electric_power_range(soc_min)[1])
        self._drive = _KickDownDrive(self)  # what the gear selection may count on

    @property
    def drive_capability(self) -> trn.DriveCapability:
        """What engine and motor can put on the gearbox input as the kick-down counts it
        (``transmission.kick_down``): the motor's share at the battery's ``soc_min`` limit."""
        return self._drive

    # --- demand ---------------------------------------------------------------------------
    def demand(self, speed: ArrayLike, accel: ArrayLike, slope: ArrayLike) -> Demand:
        """Shaft demand for vehicle speed (m/s), acceleration (m/s²) and slope (rad)."""
        v, a, th = (np.asarray(x, dtype=np.float64) for x in (speed, accel, slope))
        for name, arr in (("speed", v), ("accel", a), ("slope", th)):
            _finite(name, arr)
        if np.any(v < 0.0):
            raise ValueError("speed: negative values are not allowed")
        if np.any(np.abs(th) >= np.pi / 2):
            raise ValueError("slope: |slope| must be < pi/2 rad")
        try:
            v, a, th = np.broadcast_arrays(v, a, th)
        except ValueError:
            raise ValueError(
                f"speed, accel, slope: shapes {v.shape}, {a.shape}, {th.shape} do not broadcast"
            ) from None
        body, tr = self.params.body, self.params.transmission
        force = road_load_force(body, v, a, th)
        wheel_speed = v / body.wheel_radius
        wheel_torque = force * body.wheel_radius
        gear = trn.select_gear(tr, v)
        if tr.power_downshift:
            gear = trn.kick_down(tr, gear, wheel_speed, wheel_torque, self._drive)
        ratio = trn.gear_ratio(tr, gear)
        shaft_speed = wheel_speed * ratio
        shaft_torque = trn.input_torque(tr, wheel_torque, ratio)
        return Demand(
            wheel_force=force,
            wheel_speed=wheel_speed,
            wheel_power=np.asarray(force * v, dtype=np.float64),
            gear=gear,
            shaft_speed=shaft_speed,
            shaft_torque=shaft_torque,
            power_request=np.asarray(shaft_torque * shaft_speed, dtype=np.float64),
        )

    def demand_sample(self, speed: float, accel: float, slope: float) -> SampleDemand:
        """:meth:`demand` of one sample in Python floats: the same operations in the same order
        (bit-identical results and the same errors, see test_demand_sample.py), without numpy's
        per-call overhead on 0-d arrays. With the motor's measured loss map (``loss_model:
        map``) the kick-down check is the array code's."""
        v, a, th = float(speed), float(accel), float(slope)
        for name, x in (("speed", v), ("accel", a), ("slope", th)):
            if not math.isfinite(x):
                raise ValueError(f"{name}: contains NaN or infinite values")
        if v < 0.0:
            raise ValueError("speed: negative values are not allowed")
        if abs(th) >= np.pi / 2:
            raise ValueError("slope: |slope| must be < pi/2 rad")
        p = self.params
        body, tr = p.body, p.transmission
        # vehicle.road_load_force. sin and cos are numpy's (on a scalar, the same loop as on the
        # array path): math.sin and numpy's SIMD sin may round differently on another CPU
        m, g = body.mass, body.gravity
        f_acc = m * a
        f_grav = m * g * float(np.sin(th))
        f_roll = body.rolling_coefficient * m * g * float(np.cos(th)) if v > 0.0 else 0.0
        f_drag = 0.5 * body.air_density * body.drag_coefficient * body.frontal_area * (v * v)
        force = f_acc + f_grav + f_roll + f_drag
        wheel_speed = v / body.wheel_radius
        wheel_torque = force * body.wheel_radius
        gear = trn.select_gear_sample(self._upshift, v)
        if tr.power_downshift and gear > 0:
            if p.motor.loss_model != "fit":  # the measured loss map: the array code
                gear = int(
                    trn.kick_down(
                        tr,
                        np.asarray(gear, dtype=np.int64),
                        np.asarray(wheel_speed, dtype=np.float64),
                        np.asarray(wheel_torque, dtype=np.float64),
                        self._drive,
                    )
                )
            else:
                gear = trn.kick_down_sample(
                    tr, self._ratios, gear, wheel_speed, wheel_torque, self._drive
                )
        eta = tr.efficiency
        if gear > 0:
            ratio = self._ratios[gear - 1]
            shaft_speed = wheel_speed * ratio
            if wheel_torque > 0.0:
                shaft_torque = wheel_torque / (ratio * eta)
            else:
                shaft_torque = wheel_torque * eta / ratio
        else:
            shaft_speed = wheel_speed * 0.0
            shaft_torque = 0.0
        return SampleDemand(
            wheel_force=force,
            wheel_speed=wheel_speed,
            wheel_power=force * v,
            gear=gear,
            shaft_speed=shaft_speed,
            shaft_torque=shaft_torque,
            power_request=shaft_torque * shaft_speed,
        )

    def _engine_max_torque_sample(self, w: float) -> float:
        """Engine.max_torque of one speed (the same operations)."""
        eng = self.params.engine
        curve = _interp(w, self._fl_w, self._fl_t)
        power_limit = eng.max_power / max(w, 1e-9)
        if (w >= eng.min_speed - 1e-9) and (w <= eng.max_speed + 1e-9):
            return min(curve, power_limit)
        return 0.0

    def _motor_power_fit(self, w: float) -> Callable[[float], float]:
        """Motor.electric_power_at of one speed with the eq. 15 fit (the same operations)."""
        u6, u5p, u4p, u5m, u4m = (_interp(w, self._fit_w, row) for row in self._fit_u)
        moving = w > 0.0

        def power(t: float) -> float:
            if t >= 0.0:
                u4, u5 = u4p, u5p
            else:
                u4, u5 = u4m, u5m
            p = t * w + (u6 + t * (u5 + u4 * t))
            return p if moving else 0.0

        return power

    def _motor_limit_sample(self, w: float) -> float:
        """motor.torque_limit of one speed, 0 at standstill (the same operations)."""
        mp = self.params.motor
        return min(mp.max_torque, mp.max_power / max(abs(w), 1e-12)) if w > 0.0 else 0.0

    def _motor_max_torque_sample(self, w: float) -> float:
        """:meth:`_motor_max_torque` of one speed at the battery's ``soc_min`` limit, with the
        eq. 15 fit (the same operations)."""
        p_em = self._p_em_max_soc_min
        lim = self._motor_limit_sample(w)
        lo_t, hi_t = -lim, lim
        power = self._motor_power_fit(w)
        p_hi = power(hi_t)
        p_lo = power(lo_t)
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo_t + hi_t)
            if power(mid) <= p_em:
                lo_t = mid
            else:
                hi_t = mid
        root = hi_t if p_hi <= p_em else lo_t
        t_hi = -math.inf if p_lo > p_em else root
        return min(lim, t_hi) if w > 0.0 else 0.0

    # --- component maps exposed for the energy management -----------------------------------
    def motor_torque_limits(
        self, shaft_speed: ArrayLike, soc: ArrayLike | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """(t_min, t_max) in N·m of the motor at shaft speed (generating negative); 0 at rest.

        Without ``soc``: the motor envelope min(T_max, P_max / w). With ``soc`` (broadcast with
        the speed): also the torques whose battery current stays within the discharge/charge
        current limits (fixed and voltage window) and below the maximum power Voc²/(4R),
        auxiliary load included (the SoC window itself is not applied: it depends on dt and is
        flagged by evaluate).
        """
        w = np.asarray(shaft_speed, dtype=np.float64)
        lim = np.where(w > 0.0, mot.torque_limit(self.params.motor, w), 0.0)
        if soc is None:
            return np.asarray(-lim, dtype=np.float64), np.asarray(lim, dtype=np.float64)
        p_em_min, p_em_max = self._motor_electric_power_range(np.asarray(soc, dtype=np.float64))
        t_lo = self._motor_torque_for_power(w, lim, p_em_min)
        t_hi = self._motor_torque_for_power(w, lim, p_em_max)
        t_min = np.where(w > 0.0, np.maximum(-lim, t_lo), 0.0)
        t_max = np.where(w > 0.0, np.minimum(lim, t_hi), 0.0)
        return np.asarray(t_min, dtype=np.float64), np.asarray(t_max, dtype=np.float64)

    def _motor_max_torque(self, w: FloatArray, soc: float) -> FloatArray:
        """t_max of :meth:`motor_torque_limits` alone (the same arithmetic, without t_min's
        bisection)."""
        lim = np.where(w > 0.0, mot.torque_limit(self.params.motor, w), 0.0)
        _, p_em_max = self._motor_electric_power_range(np.asarray(soc, dtype=np.float64))
        t_hi = self._motor_torque_for_power(w, lim, p_em_max)
        return np.asarray(np.where(w > 0.0, np.minimum(lim, t_hi), 0.0), dtype=np.float64)

    def _motor_electric_power_range(self, soc: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Motor electric power range (W) the battery allows at SoC (current and power limits)."""
        p = self.params
        voc = np.interp(soc, self._soc_bp, self._voc)
        r_dis = np.interp(soc, self._soc_bp, self._r_dis)
        r_chg = np.interp(soc, self._soc_bp, self._r_chg)
        i_dis, i_chg = bat.current_limits(p.battery, voc, r_dis, r_chg)
        i_dis = np.minimum(i_dis, voc / (2.0 * r_dis))  # P(I) peaks at Voc/2R
        p_tot_max = voc * i_dis - r_dis * i_dis**2
        p_tot_min = -voc * i_chg - r_chg * i_chg**2
        p_b_max = p_tot_max - p.aux_power
        p_b_min = p_tot_min - p.aux_power
        eta = p.converter_efficiency
        p_em_max = np.where(p_b_max >= 0.0, eta * p_b_max, p_b_max / eta)
        p_em_min = np.where(p_b_min >= 0.0, eta * p_b_min, p_b_min / eta)
        return np.asarray(p_em_min, dtype=np.float64), np.asarray(p_em_max, dtype=np.float64)

    def _motor_torque_for_power(
        self, w: FloatArray, lim: FloatArray, p_em: FloatArray
    ) -> FloatArray:
        """Torque in [-lim, lim] whose electric power is ``p_em`` (bisection; P_em rises with T).

        ``lim`` where even +lim needs no more than ``p_em``; ``-inf`` where even -lim needs more
        (the battery cannot supply the no-load loss); else the crossing, from below (its power
        is at most ``p_em``, within 2^-60 of the torque interval).
        """
        lo_t = np.broadcast_to(-lim, np.broadcast_shapes(w.shape, lim.shape, p_em.shape)).copy()
        hi_t = np.broadcast_to(lim, lo_t.shape).copy()
        power = self.motor.electric_power_at(w)  # P_em(w, ·): w fixed through the bisection
        p_hi = power(hi_t)
        p_lo = power(lo_t)
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (lo_t + hi_t)
            below = power(mid) <= p_em
            lo_t = np.where(below, mid, lo_t)
            hi_t = np.where(below, hi_t, mid)
        root = np.where(p_hi <= p_em, hi_t, lo_t)
        return np.asarray(np.where(p_lo > p_em, -np.inf, root), dtype=np.float64)

    def engine_max_torque(self, engine_speed: ArrayLike) -> FloatArray:
        """Full-load engine torque in N·m at engine speed (0 outside idle..max speed)."""
        return self.engine.max_torque(engine_speed)

    def fuel_coefficients(
        self, engine_speed: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(c1, c2, c3) of eq. 18 at engine speed: P_f = max(0, c1 + c2·P + c3·P²), P in W."""
        return self.engine.fuel_coefficients(engine_speed)

    # --- the physics ------------------------------------------------------------------------
    def evaluate(
        self,
        shaft_speed: ArrayLike,
        shaft_torque: ArrayLike,
        motor_torque: ArrayLike,
        soc: ArrayLike,
        dt: float = 1.0,
    ) -> StepResult:
        """Everything that follows from a motor torque for a shaft demand (see module doc)."""
        p = self.params
        w = np.asarray(shaft_speed, dtype=np.float64)
        ts = np.asarray(shaft_torque, dtype=np.float64)
        tm_in = np.asarray(motor_torque, dtype=np.float64)
        s = np.asarray(soc, dtype=np.float64)
        for name, arr in (
            ("shaft_speed", w),
            ("shaft_torque", ts),
            ("motor_torque", tm_in),
            ("soc", s),
        ):
            _finite(name, arr)
        if np.any(w < 0.0):
            raise ValueError("shaft_speed: negative values are not allowed")
        if np.any((s < 0.0) | (s > 1.0)):
            raise ValueError("soc: must lie in [0, 1]")
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt: must be a positive finite number of seconds, got {dt}")
        try:
            shape = np.broadcast_shapes(w.shape, ts.shape, tm_in.shape, s.shape)
        except ValueError:
            raise ValueError(
                f"shaft_speed, shaft_torque, motor_torque, soc: shapes {w.shape}, {ts.shape}, "
                f"{tm_in.shape}, {s.shape} do not broadcast"
            ) from None

        eng, mp, bp = p.engine, p.motor, p.battery
        eta_gb, eta_mb = p.transmission.efficiency, p.converter_efficiency
        # Quantities of the shaft speed alone (small arrays, computed before broadcasting).
        moving = w > 0.0
        w_run = np.maximum(w, eng.min_speed)  # engine speed if it runs (clutch slip below it)
        te_max = self.engine.max_torque(w_run)
        t_lim = np.where(moving, mot.torque_limit(mp, w), 0.0)
        over_speed = w > eng.max_speed + 1e-9
        capability = np.where(over_speed, 0.0, te_max) + t_lim
        demand_bad = (ts > capability + TORQUE_TOL) | (~moving & (np.abs(ts) > TORQUE_TOL))
        p_wheel = np.where(ts > 0.0, eta_gb * ts * w, ts * w / eta_gb)

        # Split.
        tm = np.where(moving, tm_in, 0.0)
        te_req = ts - tm
        on = moving & (te_req > ENGINE_ON_TORQUE)
        te = np.where(on, te_req, 0.0)
        we = np.where(on, w_run, 0.0)
        pe = te * we
        pf = np.where(on, self.engine.fuel_power(w_run, te), 0.0)

        # Mechanical balance at the shaft and the wheels.
        p_src = (te + tm) * w
        p_through = np.where(p_src >= 0.0, eta_gb * p_src, p_src / eta_gb)
        brake = np.maximum(0.0, p_through - p_wheel)
        slip = te * (we - w)

        # Electric path.
        p_em = self.motor.electric_power(w, tm)
        p_b = np.where(p_em >= 0.0, p_em / eta_mb, p_em * eta_mb)
        p_tot = p_b + p.aux_power
        voc = np.interp(s, self._soc_bp, self._voc)
        r_dis = np.interp(s, self._soc_bp, self._r_dis)
        r_chg = np.interp(s, self._soc_bp, self._r_chg)
        r = np.where(p_tot > 0.0, r_dis, r_chg)
        i_bat, power_ok = bat.current(voc, r, p_tot)
        i_dis_max, i_chg_max = bat.current_limits(bp, voc, r_dis, r_chg)
        soc_n = s - dt * i_bat / (3600.0 * bp.capacity_ah)

        viol = (
            (np.abs(tm) > t_lim + TORQUE_TOL) * int(Violation.MOTOR_TORQUE)
            + (on & (te > te_max + TORQUE_TOL)) * int(Violation.ENGINE_TORQUE)
            + (moving & (tm > np.maximum(ts, 0.0) + TORQUE_TOL)) * int(Violation.ENGINE_NEGATIVE)
            + (on & over_speed) * int(Violation.ENGINE_SPEED)
            + ((i_bat > i_dis_max + CURRENT_TOL) | (i_bat < -i_chg_max - CURRENT_TOL))
            * int(Violation.BATTERY_CURRENT)
            + (~power_ok) * int(Violation.BATTERY_POWER)
            + (((soc_n < bp.soc_min) & (soc_n < s)) | ((soc_n > bp.soc_max) & (soc_n > s)))
            * int(Violation.SOC_LIMIT)
            + demand_bad * int(Violation.DEMAND)
        )

        def full(x: ArrayLike) -> FloatArray:
            a = np.asarray(x, dtype=np.float64)
            return a if a.shape == shape else np.broadcast_to(a, shape)

        viol_full = np.asarray(viol, dtype=np.int64)
        if viol_full.shape != shape:
            viol_full = np.broadcast_to(viol_full, shape)
        on_full = on if on.shape == shape else np.broadcast_to(on, shape)
        return StepResult(
            engine_torque=full(te),
            engine_speed=full(we),
            engine_on=on_full,
            engine_power=full(pe),
            fuel_rate=full(pf / eng.lower_heating_value),
            fuel_power=full(pf),
            motor_torque=full(tm),
            motor_speed=full(np.array(w, dtype=np.float64)),
            motor_power_electric=full(p_em),
            battery_power=full(p_b),
            battery_current=full(i_bat),
            chemical_power=full(voc * i_bat),
            open_circuit_voltage=full(voc),
            battery_voltage=full(voc - r * i_bat),
            soc_next=full(soc_n),
            brake_power=full(brake),
            clutch_slip_power=full(slip),
            feasible=viol_full == 0,
            violation=viol_full,
        )

    def step(
        self, demand: Demand, motor_torque: ArrayLike, soc: ArrayLike, dt: float = 1.0
    ) -> StepResult:
        """Convenience: :meth:`evaluate` on a :class:`Demand`."""
        return self.evaluate(demand.shaft_speed, demand.shaft_torque, motor_torque, soc, dt)


class _KickDownDrive:
    """:class:`~hev_ecms_ros.core.powertrain.transmission.DriveCapability` of a powertrain:
    the engine's full-load torque, and the motor's share within its envelope and the battery's
    discharge limits at ``soc_min`` (the worst case of the SoC window, so the chosen gear does
    not depend on the SoC). The ``_at`` functions use the eq. 15 fit (``loss_model: fit``)."""

    def __init__(self, pt: Powertrain) -> None:
        self._pt = pt
        self._soc_min = float(pt.params.battery.soc_min)

    @property
    def engine_min_speed(self) -> float:
        return float(self._pt.params.engine.min_speed)

    @property
    def engine_max_speed(self) -> float:
        return float(self._pt.params.engine.max_speed)

    def engine_max_torque(self, speed: FloatArray) -> FloatArray:
        return self._pt.engine.max_torque(speed)

    def motor_max_torque(self, speed: FloatArray) -> FloatArray:
        return self._pt._motor_max_torque(speed, self._soc_min)

    def motor_share_ok(self, speed: FloatArray) -> BoolArray:
        """The motor's largest share is >= 0 exactly when its bisection keeps the first
        midpoint, torque 0 (P_em(0) <= the limit), and does not end at -inf (P_em(-lim) <= the
        limit)."""
        pt = self._pt
        _, p_em_max = pt._motor_electric_power_range(np.asarray(self._soc_min, dtype=np.float64))
        lim = np.where(speed > 0.0, mot.torque_limit(pt.params.motor, speed), 0.0)
        return np.asarray(
            (pt.motor.electric_power(speed, np.zeros_like(speed)) <= p_em_max)
            & (pt.motor.electric_power(speed, -lim) <= p_em_max),
            dtype=np.bool_,
        )

    def engine_max_torque_at(self, speed: float) -> float:
        return self._pt._engine_max_torque_sample(speed)

    def motor_max_torque_at(self, speed: float) -> float:
        return self._pt._motor_max_torque_sample(speed)

    def motor_share_ok_at(self, speed: float) -> bool:
        p_max = self._pt._p_em_max_soc_min
        power = self._pt._motor_power_fit(speed)
        return power(0.0) <= p_max and power(-self._pt._motor_limit_sample(speed)) <= p_max
