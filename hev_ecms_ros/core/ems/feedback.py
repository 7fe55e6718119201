"""Continuous SoC feedback on β: the per-sample law of ``predictive``, ``oracle``,
``predictive-ensemble`` and ``aecms`` (config/ecms.yaml ``feedback``).

    β(t) = β̂_j + k_p (SoC_ref(t) − SoC(t)),   clipped to ``ecms.beta_limits``
    SoC_ref(t) = x_1 − η · ½ m v(t)² / (V_oc(x_1) · Q · 3600)

β̂_j is the base of horizon j (from a prediction, the true future, or a fixed β₀ for A-ECMS),
x_1 the run's initial SoC (the charge-sustaining target; no knowledge of the trip's end), v(t)
the vehicle speed of the sample. The second term of SoC_ref leaves room to regenerate the
kinetic energy the vehicle has now: a moving vehicle is allowed to sit η·E_kin below the target
because braking will bring it back. η = ``feedback.kinetic_recovery``; m is the vehicle mass of
config/vehicle.yaml, V_oc(x_1) and Q the pack's. k_p is in β per unit SoC.

:func:`stop_recovery` tabulates E_rec(v), the energy a stop from v brings back into the pack by
the powertrain's own model (the look-ahead plan's end condition, ``lookahead.end_kinetic``).

:func:`feedback_beta` is the whole per-sample computation (a small pure function, what the
offline run and the ecms node call for every sample).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol, cast

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.ems.params import FeedbackParams
from hev_ecms_ros.core.powertrain.interface import PowertrainLike
from hev_ecms_ros.core.types import FloatArray

G = 9.80665  # m/s², standard gravity


def feedback_beta(
    beta_hat: float,
    soc: float,
    speed: float,
    soc_target: float,
    kp: float,
    kinetic_soc_per_v2: float,
    beta_min: float,
    beta_max: float,
) -> float:
    """β for one sample: β̂ + k_p (SoC_ref − SoC), SoC_ref = target − c·v², clipped.

    ``kinetic_soc_per_v2`` is c = η·½ m / (V_oc Q 3600) in SoC per (m/s)².
    """
    soc_ref = soc_target - kinetic_soc_per_v2 * speed * speed
    beta = beta_hat + kp * (soc_ref - soc)
    return min(max(beta, beta_min), beta_max)


def _body_and_pack(pt: PowertrainLike, what: str) -> tuple[Any, Any]:
    """The vehicle body (its mass) and the battery pack of ``pt`` (``params.body``,
    ``params.battery``, as ``Powertrain`` has them); ValueError naming ``what`` needs them."""
    params = getattr(pt, "params", None)
    body = getattr(params, "body", None)
    pack = getattr(params, "battery", None)
    if body is None or pack is None:
        raise ValueError(
            f"{what} needs the vehicle mass and the battery of the powertrain "
            "(params.body, params.battery)"
        )
    return body, pack


def kinetic_soc_per_v2(pt: PowertrainLike, recovery: float, soc_target: float) -> float:
    """c = η·½ m / (V_oc(x_1)·Q·3600): SoC per (m/s)² of speed the reference leaves free.

    0 when η = 0; otherwise the powertrain must expose ``params.body.mass`` and the battery
    (``params.battery``: capacity and V_oc table), as ``Powertrain`` does.
    """
    if recovery == 0.0:
        return 0.0
    from hev_ecms_ros.core.powertrain import battery

    body, pack = _body_and_pack(pt, "feedback.kinetic_recovery > 0")
    voc = float(battery.open_circuit_voltage(pack, soc_target))
    return float(recovery * 0.5 * body.mass / (voc * pack.capacity_ah * 3600.0))


@dataclass(frozen=True)
class FeedbackLaw:
    """:func:`feedback_beta` with the gains and the run's constants bound."""

    soc_target: float
    kp: float
    kinetic_soc_per_v2: float
    beta_min: float
    beta_max: float

    @classmethod
    def build(
        cls,
        pt: PowertrainLike,
        params: FeedbackParams,
        soc_target: float,
        limits: tuple[float, float],
    ) -> FeedbackLaw:
        c = kinetic_soc_per_v2(pt, params.kinetic_recovery, soc_target)
        return cls(float(soc_target), params.kp, c, float(limits[0]), float(limits[1]))

    def beta(
        self, beta_hat: float, soc: float, speed: float, reference: float | None = None
    ) -> float:
        """β of one sample; ``reference`` x_ref of the sample (None: the constant target)."""
        return feedback_beta(
            beta_hat,
            soc,
            speed,
            self.soc_target if reference is None else reference,
            self.kp,
            self.kinetic_soc_per_v2,
            self.beta_min,
            self.beta_max,
        )

    def soc_reference(self, speed: float) -> float:
        return self.soc_target - self.kinetic_soc_per_v2 * speed * speed


# --- the SoC reference: the target the feedback holds, per sample ------------------------------
class SocReference(Protocol):
    """x_ref(t), the SoC the feedback holds before the kinetic term: SoC_ref(t) = x_ref(t) −
    c·v(t)². Evaluated per segment into an array the kernels read (:meth:`values`) and per
    sample (:meth:`value`) with the same arithmetic, from the altitude the vehicle measured
    relative to the start of the trip (:func:`relative_altitude`), or from the distance it has
    travelled (a planned trajectory, :class:`PlannedReference`)."""

    def values(self, altitude: FloatArray, distance: FloatArray | None = None) -> FloatArray: ...

    def value(self, altitude: float, distance: float | None = None) -> float: ...


@dataclass(frozen=True)
class ConstantReference:
    """x_ref(t) = x_1, the run's initial SoC (``aecms``, the predictive family)."""

    soc_target: float

    def values(self, altitude: FloatArray, distance: FloatArray | None = None) -> FloatArray:
        return np.full(np.shape(altitude), self.soc_target)

    def value(self, altitude: float, distance: float | None = None) -> float:
        return self.soc_target


@dataclass(frozen=True)
class TerrainReference:
    """x_ref(t) = clip(x_1 − ρ·m·g·max(h(t) − h_ref, 0) / E, soc_min, soc_max): the potential
    energy the vehicle holds above its reference altitude, the share ρ of it the powertrain
    would bring back into the battery on the way down (:func:`recoverable_share`), is room left
    free below the target. E = V_oc(x_1)·Q·3600 as in the kinetic term. ``altitude`` is h(t) −
    h_ref, h_ref the lowest altitude reached so far (:func:`height_above_lowest`): causal, and
    the level a descent back brings the energy above it from; never below it, so the reference
    never rises above x_1 (raising it would store energy for a climb that nothing the vehicle
    has measured announces). ``soc_per_m`` = ρ·m·g / E. ``soc_min`` is the floor of the
    reference: the window's bottom plus the reserve the motor needs where the engine alone
    cannot meet the demand (:func:`terrain_reserve_soc`), at most x_1."""

    soc_target: float
    soc_per_m: float
    soc_min: float
    soc_max: float

    def values(self, altitude: FloatArray, distance: FloatArray | None = None) -> FloatArray:
        above = np.maximum(np.asarray(altitude, dtype=np.float64), 0.0)
        r = self.soc_target - self.soc_per_m * above
        return np.minimum(np.maximum(r, self.soc_min), self.soc_max)

    def value(self, altitude: float, distance: float | None = None) -> float:
        r = self.soc_target - self.soc_per_m * max(altitude, 0.0)
        return min(max(r, self.soc_min), self.soc_max)


@dataclass(frozen=True)
class PlannedReference:
    """x_ref(t) = the SoC a plan has at the distance the vehicle has travelled (linear between
    the plan's points, held before its first and past its last): the look-ahead plan's SoC
    trajectory (``ems.lookahead``), tied to the road rather than to the clock, so a vehicle
    slower or faster than the speed planned on still meets the plan's SoC where the road
    asks for it. ``distance`` strictly increasing (m, along the road from the trip's start)."""

    distance: FloatArray
    soc: FloatArray

    def values(self, altitude: FloatArray, distance: FloatArray | None = None) -> FloatArray:
        if distance is None:
            raise ValueError("a planned SoC reference needs the distance travelled")
        return np.asarray(np.interp(distance, self.distance, self.soc), dtype=np.float64)

    def value(self, altitude: float, distance: float | None = None) -> float:
        if distance is None:
            raise ValueError("a planned SoC reference needs the distance travelled")
        return float(np.interp(distance, self.distance, self.soc))


def relative_altitude(speed: FloatArray, slope: FloatArray, dt: float) -> FloatArray:
    """h(t) − h(0) from what the vehicle measures, the cycle's altitude recursion
    h[k] = h[k−1] + v[k]·dt·sin(θ[k]) (θ the slope the vehicle derives from its GNSS altitude)
    from h[0] = 0, sample by sample with :func:`altitude_step` (the ecms node's step makes the
    same calls, so both give the same numbers)."""
    v = np.asarray(speed, dtype=np.float64)
    th = np.asarray(slope, dtype=np.float64)
    h = np.zeros(v.size)
    for k in range(1, v.size):
        h[k] = altitude_step(float(h[k - 1]), float(v[k]), float(th[k]), dt)
    return h


def altitude_step(h: float, speed: float, slope: float, dt: float) -> float:
    """One step of :func:`relative_altitude`."""
    return h + speed * dt * math.sin(slope)


def height_above_lowest(altitude: FloatArray) -> FloatArray:
    """h(t) − min over s ≤ t of h(s): the reference altitude h_ref of the terrain reference is
    the lowest altitude reached so far (the ecms node's step keeps the same running minimum)."""
    h = np.asarray(altitude, dtype=np.float64)
    return h - np.minimum.accumulate(h) if h.size else h.copy()


def recoverable_share(pt: PowertrainLike, speed: float, grade: float, soc: float) -> float:
    """ρ: the share of the potential energy released on a steady descent (speed in m/s, grade
    = −tan θ > 0, at SoC ``soc``) that reaches the battery as chemical energy, from the
    powertrain's own model: the shaft torque of the descent net of the road load (rolling,
    aero), all of it through the motor (engine off), then gearbox, motor loss, converter and
    the battery's charge resistance (``Powertrain.evaluate``); ρ = −V_oc·I / (m·g·v·sin θ),
    clipped to [0, 1]. The powertrain must expose ``params.body.mass``."""
    params = getattr(pt, "params", None)
    body = getattr(params, "body", None)
    if body is None:
        raise ValueError("a terrain reference needs the vehicle mass (params.body)")
    theta = -math.atan(grade)
    d = pt.demand(speed, 0.0, theta)
    r = pt.evaluate(d.shaft_speed, d.shaft_torque, d.shaft_torque, soc, 1.0)
    released = body.mass * G * speed * math.sin(-theta)
    chem = float(np.asarray(r.chemical_power).reshape(-1)[0])
    return float(min(max(-chem / released, 0.0), 1.0))


def terrain_reserve_soc(pt: PowertrainLike, seconds: float) -> float:
    """The SoC the pack gives in ``seconds`` of discharge at its current limit:
    I_max·t / (3600·Q), I_max = ``battery.max_discharge_current`` (the most the motor can draw).

    A pack held at the window's bottom cannot give what the drive still needs from it: the
    auxiliary load, and the motor's assist where the gear the kick-down takes leaves the engine
    alone short of the demand (``transmission.kick_down``). The terrain reference keeps this
    much above ``soc_min`` for it."""
    _, pack = _body_and_pack(pt, "a terrain reserve")
    return float(pack.max_discharge_current * seconds / (3600.0 * pack.capacity_ah))


def terrain_reference(
    pt: PowertrainLike, soc_target: float, speed: float, grade: float, reserve_s: float = 0.0
) -> TerrainReference:
    """The :class:`TerrainReference` of the powertrain around ``soc_target``: ρ of
    :func:`recoverable_share` at the reference descent (``speed`` m/s, ``grade``), the pack's
    energy and SoC window, its floor raised by the reserve of ``reserve_s`` s of discharge at
    the pack's current limit (:func:`terrain_reserve_soc`; never above ``soc_target``)."""
    from hev_ecms_ros.core.powertrain import battery

    body, pack = _body_and_pack(pt, "a terrain reference")
    rho = recoverable_share(pt, speed, grade, soc_target)
    energy = float(battery.open_circuit_voltage(pack, soc_target)) * pack.capacity_ah * 3600.0
    floor = min(float(pack.soc_min) + terrain_reserve_soc(pt, reserve_s), float(soc_target))
    return TerrainReference(
        float(soc_target),
        float(rho * body.mass * G / energy),
        max(floor, float(pack.soc_min)),
        float(pack.soc_max),
    )


# --- the stop recovery: the energy a stop from a speed brings back, by the powertrain's model --
# the speed step of the reference stop's integration and of its table (m/s)
STOP_SPEED_STEP = 0.05


@dataclass(frozen=True)
class StopRecovery:
    """The SoC a stop from speed v brings back into the pack, E_rec(v) / (V_oc(x_1)·Q·3600),
    tabulated on a speed grid (:func:`stop_recovery`) and read by linear interpolation (held
    above the grid's top). ``speed`` (m/s) strictly increasing from 0."""

    speed: FloatArray
    soc: FloatArray

    def value(self, speed: float) -> float:
        return float(np.interp(speed, self.speed, self.soc))


class _ChargeLimited(Protocol):
    """A powertrain whose motor torque limits include the battery's at an SoC
    (``Powertrain.motor_torque_limits``)."""

    def motor_torque_limits(
        self, shaft_speed: ArrayLike, soc: ArrayLike | None = None, /
    ) -> tuple[FloatArray, FloatArray]: ...


def stop_energy(
    pt: PowertrainLike, soc: float, decel: float, top_speed: float, step: float = STOP_SPEED_STEP
) -> tuple[FloatArray, FloatArray]:
    """E_rec(v) in J on the grid v = 0, step, …, ≥ ``top_speed`` (m/s): the chemical energy a
    stop from v at the constant deceleration ``decel`` (m/s²) on a level road brings into the
    battery, from the powertrain's own model. At each speed u of the stop the shaft demand of
    (u, −decel, 0) (road load, gear schedule, gearbox), the motor taking as much of the braking
    torque as its envelope and the battery's charge limits at ``soc`` allow
    (``motor_torque_limits``), the friction brake the rest, the engine off; the battery's
    chemical power −V_oc·I (converter, charge resistance and the auxiliary load included,
    ``Powertrain.evaluate``). With dt = du / decel, E_rec(v) = ∫₀^v −V_oc I(u) du / decel
    (trapezoidal on the grid), at least 0. A speed whose road load alone decelerates the
    vehicle faster than ``decel`` (the demand there is traction) adds nothing: the vehicle
    coasts there."""
    if not (math.isfinite(decel) and decel > 0.0):
        raise ValueError(f"stop recovery: the deceleration must be > 0 m/s², got {decel}")
    n = math.ceil(top_speed / step) + 1
    u = step * np.arange(n, dtype=np.float64)
    d = pt.demand(u, np.full(n, -decel), np.zeros(n))
    try:
        t_min, _ = cast(_ChargeLimited, pt).motor_torque_limits(d.shaft_speed, np.full(n, soc))
    except TypeError:
        raise ValueError(
            "a stop recovery needs the motor's torque limits at an SoC (the battery's charge "
            "limits included: Powertrain.motor_torque_limits(shaft_speed, soc))"
        ) from None
    ts = np.asarray(d.shaft_torque, dtype=np.float64)
    braking = ts < 0.0
    tm = np.where(braking, np.maximum(ts, t_min), 0.0)
    r = pt.evaluate(d.shaft_speed, ts, tm, np.full(n, soc))
    p_in = np.where(braking, -np.asarray(r.chemical_power, dtype=np.float64), 0.0)
    e = np.concatenate(([0.0], np.cumsum(0.5 * (p_in[1:] + p_in[:-1]) * step))) / decel
    return u, np.maximum(e, 0.0)


def top_speed(pt: PowertrainLike) -> float:
    """The vehicle's top speed by its gearing (m/s): the engine's highest speed in the top gear
    (``params.engine.max_speed``, ``params.transmission.ratios``, ``params.body.wheel_radius``)."""
    p = getattr(pt, "params", None)
    try:
        w = float(p.engine.max_speed)  # type: ignore[union-attr]
        ratio = float(p.transmission.ratios[-1])  # type: ignore[union-attr]
        radius = float(p.body.wheel_radius)  # type: ignore[union-attr]
    except AttributeError:
        raise ValueError(
            "a stop recovery needs the engine's highest speed, the gear ratios and the wheel "
            "radius of the powertrain (params.engine, params.transmission, params.body)"
        ) from None
    return w * radius / ratio


def stop_recovery(pt: PowertrainLike, soc_target: float, decel: float) -> StopRecovery:
    """The :class:`StopRecovery` of the powertrain around ``soc_target``: :func:`stop_energy`
    at SoC ``soc_target`` up to the vehicle's :func:`top_speed`, over E = V_oc(x_1)·Q·3600 as
    in the kinetic and terrain terms."""
    from hev_ecms_ros.core.powertrain import battery

    _, pack = _body_and_pack(pt, "a stop recovery")
    u, e = stop_energy(pt, soc_target, decel, top_speed(pt))
    energy = float(battery.open_circuit_voltage(pack, soc_target)) * pack.capacity_ah * 3600.0
    return StopRecovery(u, e / energy)
