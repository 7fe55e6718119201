"""The look-ahead plan: DP over the next horizon on a speed trace ahead and the route preview.

At an update the vehicle knows its SoC, the distance it has travelled and the road ahead (a
:class:`~hev_ecms_ros.core.cycles.RoutePreview`). :func:`plan_lookahead` takes a speed trace for
the next H s (the Markov prediction for ``lookahead``, the true future for ``lookahead-oracle``),
places it on the preview from the distance now (``RoutePreview.along``: the slope at the
predicted distance, as ``routes.on_route`` places a cycle on a route), and solves the project's
DP (``dp.solve_dp``: the same candidate construction, stage cost and terminal penalty as the
reference, on the SoC grid ``lookahead.soc_step`` with ``lookahead.n_candidates`` motor
torques) from the SoC now to the horizon's end condition:

    x_T = x_ref(h(d_T) − h_low(d_T)),   h_low(d_T) = min of the preview's altitude over [d_T, end]

with x_ref the terrain reference of ``aecms-terrain`` (``feedback.terrain_reference``: the share
ρ of the potential energy the powertrain brings back, from its own model) and d_T the distance
at the horizon's end: the pack ends the horizon with room for the energy the rest of the route
can still bring back, and at x_1 where nothing lies below (a level road, the route's end).
With ``lookahead.end_kinetic`` it also leaves room for the kinetic energy of the speed the plan
ends at: x_T − E_rec(v_T) / E (:func:`end_condition`; E_rec the energy a stop from v_T brings
back by the powertrain's model, ``feedback.stop_recovery``), since the vehicle stops later (at
its destination at the latest); a plan that ends at the route's end stops there. A
speed trace that would drive past the preview's end is cut there: the route ends at its
destination, and the plan reaches x_1 there. A plan from past the end (a route shorter than
the drive) is not cut: its whole horizon lies on the level road the preview holds past its
end (``RoutePreview``), with x_T = x_1.

With ``lookahead.keep_reserve`` the plan keeps aecms-terrain's reserve (the terrain
reference's floor, soc_min + ``feedback.terrain_reserve_s`` of discharge at the pack's current
limit, ``feedback.terrain_reserve_soc``): x_T never below it, and the planned SoC the feedback
tracks held at it where the plan goes lower. The plan's DP itself keeps the whole window (a
climb that needs more than the reserve can still draw on it). With
``lookahead.release_reserve_at_end``, a plan that reaches the route's end holds the floor only
up to the last sample where the engine alone cannot meet the demand (the motor's assist the
reserve is kept for, :func:`reserve_needed_until`); past it the plan is tracked as solved, down
to where it ends at x_1: the floor held there lifts the vehicle above the plan, and the plan's
own recharge on the way to x_1 (regeneration, engine charging) then ends the trip above x_1.

Before a ceiling contact of the plan (:func:`ceiling_contacts`: the plan at the window's top
throwing regeneration away) the SoC tracked follows ``lookahead.ceiling_spare``
(:func:`tracked_before_ceiling`): ``no_rise``, never above the SoC at the update before the
first contact (a vehicle below the plan there still ends the contact at the top, so charging
it up to the plan with the engine buys nothing); ``thrown_away``, the plan less what it throws
away from each sample to the end of its next contact; ``none``, the plan as solved.

The plan gives the SoC trajectory along distance (the feedback's reference,
``feedback.PlannedReference``) and β̂ from the same solve: the costate −∂J₀/∂SoC at the SoC now
over the pack's energy per unit SoC V_oc(SoC)·Q·3600 (Pontryagin's principle: the equivalence
factor of the electrochemical cost is the costate of the SoC, ``ecms.cost``), clipped to
``ecms.beta_limits``, for the whole horizon (the costate along the plan is not followed by
default: near the horizon's end it is the terminal penalty's slope, and on a predicted speed it
moves with stops that do not come; docs/design_decisions.md has both measured). The plan also
keeps that costate before each of its samples at the planned SoC (``LookaheadPlan.costate``,
``dp.costate_along``); with ``lookahead.costate: along_plan`` the feedback follows it,
β = λ_plan(s) + k_p (x_plan(s) − SoC), through the SoC it tracks, x_plan + (λ_plan − β̂)/k_p
(measured and not kept: config/ecms.yaml).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hev_ecms_ros.core.cycles import DriveCycle, RoutePreview, check_preview, travelled_distance
from hev_ecms_ros.core.ems.candidates import build_candidates, evaluate_table
from hev_ecms_ros.core.ems.dp import overload_power, solve_dp
from hev_ecms_ros.core.ems.feedback import (
    PlannedReference,
    StopRecovery,
    TerrainReference,
    stop_recovery,
    terrain_reference,
)
from hev_ecms_ros.core.ems.params import EnergyManagementParams, LookaheadParams, tracking_gain
from hev_ecms_ros.core.powertrain.interface import PowertrainLike, ShaftDemand
from hev_ecms_ros.core.powertrain.powertrain import Violation
from hev_ecms_ros.core.types import FloatArray, IntArray


@dataclass(frozen=True)
class LookaheadPlan:
    """One look-ahead plan: the SoC it plans along distance, β̂ and what it was solved for."""

    reference: PlannedReference  # planned SoC before each sample, at the sample's distance
    beta_hat: float  # nan: no finite costate (the previous β̂ is kept)
    target_soc: float  # the horizon's end condition x_T
    terminal_soc: float  # the plan's own SoC at the horizon's end
    fuel_energy: float  # J over the horizon, as planned
    slope: FloatArray  # rad, the slope the plan saw per sample (the preview at its distance)
    # β of the plan's costate at the planned SoC at each point of ``reference`` (clipped to
    # ecms.beta_limits; nan: no finite costate there); what lookahead.costate along_plan tracks
    costate: FloatArray


def reserve_needed_until(
    pt: PowertrainLike,
    params: EnergyManagementParams,
    demand: ShaftDemand,
    soc: float,
    dt: float,
    end: float,
    preview: RoutePreview,
) -> int:
    """The number of leading samples of a plan over ``demand`` (ending ``end`` m along
    ``preview``) whose tracked SoC holds the reserve: all of them, unless
    ``lookahead.release_reserve_at_end`` and the plan reaches the route's end; then those up to
    the last sample where the engine alone cannot deliver the demand (its full-load torque
    exceeded with the motor off, ``dp.overload_power``), the motor's assist the reserve is
    kept for. Past it nothing left of the trip needs the reserve."""
    n = demand.shaft_speed.size
    if not params.lookahead.release_reserve_at_end or not _at_route_end(preview, end):
        return n
    alone = pt.evaluate(demand.shaft_speed, demand.shaft_torque, np.zeros(n), soc, dt)
    need = np.flatnonzero(overload_power(pt, alone) > 0.0)
    return int(need[-1]) + 1 if need.size else 0


def _at_route_end(preview: RoutePreview, end: float) -> bool:
    """``end`` m lies at (or past) the route's end, up to the rounding of the distance sums (the
    update's distance plus the plan's own steps against the route's whole length: ~1e-16 of
    it)."""
    return end >= preview.length * (1.0 - 1e-12)


def reaches_route_end(preview: RoutePreview, start: float, end: float) -> bool:
    """Whether a plan from ``start`` m to ``end`` m along ``preview`` ends at the route's end,
    its destination. A plan from past the end (a route shorter than the drive) has no
    destination ahead."""
    return start < preview.length and _at_route_end(preview, end)


def plan_reaches_end(plan: LookaheadPlan, preview: RoutePreview) -> bool:
    """Whether ``plan`` (along ``preview``) ends at the route's end (:func:`reaches_route_end`
    over the distances of its reference)."""
    d = plan.reference.distance
    return reaches_route_end(preview, float(d[0]), float(d[-1]))


def end_condition(
    ref: TerrainReference,
    recovery: StopRecovery | None,
    preview: RoutePreview,
    start: float,
    end: float,
    speed_end: float,
) -> float:
    """x_T of a plan from ``start`` m to ``end`` m along ``preview`` that ends at ``speed_end``
    m/s: the terrain reference at the height above the lowest altitude still ahead,
    x_1 − ρ m g (h(end) − h_low(end)) / E (clipped to the reference's window and floor), less
    with a ``recovery`` (``lookahead.end_kinetic``) the stop recovery E_rec(speed_end) / E the
    vehicle's braking brings back before the trip ends (never below the reference's floor); at
    the route's end (:func:`reaches_route_end`) the vehicle stops there and nothing is left."""
    x = ref.value(float(preview.altitude_at(end)) - preview.lowest_after(end))
    if recovery is None or reaches_route_end(preview, start, end):
        return x
    return max(x - recovery.value(speed_end), ref.soc_min)


def plan_lookahead(
    pt: PowertrainLike,
    params: EnergyManagementParams,
    speed: FloatArray,
    dt: float,
    soc: float,
    soc_target: float,
    preview: RoutePreview,
    distance0: float,
) -> LookaheadPlan:
    """The plan over ``speed`` (m/s, the next samples from the update sample on) from SoC
    ``soc`` at ``distance0`` m along ``preview``; ``soc_target`` is x_1 (the run's initial SoC)."""
    check_preview(preview, "plan_lookahead: preview")
    if isinstance(speed, (RoutePreview, DriveCycle)):
        raise TypeError(
            f"plan_lookahead: speed: expected the speed samples ahead (an array), got "
            f"{type(speed).__name__}"
        )
    v = np.asarray(speed, dtype=np.float64).reshape(-1)
    if v.size < 2:
        raise ValueError(f"plan_lookahead: needs at least 2 samples ahead, got {v.size}")
    d = float(distance0) + travelled_distance(v, dt)
    # the route ends where its preview ends (a navigation system knows the destination): a
    # speed trace that would drive past it is cut at the first sample that reaches it. A
    # vehicle already past the end (a route shorter than the drive) has no destination ahead:
    # it plans its whole horizon on the level road the preview holds past its end.
    past = np.flatnonzero(d >= preview.length)
    if d[0] < preview.length and past.size and past[0] + 1 < v.size:
        n_end = max(int(past[0]) + 1, 2)
        v, d = v[:n_end], d[:n_end]
    _, slope = preview.along(d)
    cycle = DriveCycle("look-ahead", dt * np.arange(v.size, dtype=np.float64), v, slope)
    demand = pt.demand(cycle.speed, cycle.accel, cycle.slope)
    f = params.feedback
    reserve = f.terrain_reserve if params.lookahead.keep_reserve else 0.0
    ref = _terrain_reference(pt, soc_target, f.terrain_speed, f.terrain_grade, reserve)
    la = params.lookahead
    dp = replace(params.dp, soc_step=la.soc_step, n_candidates=la.n_candidates)
    end = float(d[-1])
    top = dp.soc_min + dp.soc_step * np.floor((dp.soc_max - dp.soc_min) / dp.soc_step + 1e-9)
    rec = _stop_recovery(pt, soc_target, f.stop_decel) if la.end_kinetic else None
    target = end_condition(ref, rec, preview, float(d[0]), end, float(v[-1]))
    target = float(min(max(target, dp.soc_min), top))
    s0 = float(min(max(soc, dp.soc_min), top))
    res = solve_dp(pt, demand, s0, dp, target_soc=target, dt=dt)
    pack = pt.params.battery  # type: ignore[attr-defined]
    from hev_ecms_ros.core.powertrain import battery

    energy = float(battery.open_circuit_voltage(pack, s0)) * pack.capacity_ah * 3600.0
    lo, hi = params.ecms.beta_limits
    beta_hat = -res.costate0 / energy
    beta_hat = float(min(max(beta_hat, lo), hi)) if np.isfinite(beta_hat) else float("nan")
    # β of the plan's costate before each sample at the planned SoC, in β̂'s units and limits
    soc_k = res.soc[: v.size]
    energy_k = battery.open_circuit_voltage(pack, soc_k) * pack.capacity_ah * 3600.0
    costate = np.clip(-res.costate[: v.size] / energy_k, lo, hi)
    keep = np.concatenate(([True], np.diff(d) > 0))
    planned_soc = res.soc[: v.size]
    if la.ceiling_spare != "none":  # the deficit a ceiling contact ahead erases
        planned_soc = tracked_before_ceiling(
            pt, la.ceiling_spare, demand, res.soc, s0, float(top), dp.soc_step, dp.soc_min, dt, la
        )
    planned_soc = planned_soc[keep]
    if params.lookahead.keep_reserve:  # the feedback tracks the plan, never below the floor
        held = np.arange(v.size)[keep] < reserve_needed_until(
            pt, params, demand, s0, dt, end, preview
        )
        planned_soc = np.where(held, np.maximum(planned_soc, ref.soc_min), planned_soc)
    costate = costate[keep]
    if la.costate == "along_plan" and np.isfinite(beta_hat):
        # β = β̂ + k_p (x − SoC) equals the plan's costate + k_p (x_plan − SoC) at
        # x = x_plan + (β_plan − β̂) / k_p (β̂ where the plan has no finite costate)
        shift = np.where(np.isfinite(costate), costate - beta_hat, 0.0) / tracking_gain(params)
        planned_soc = planned_soc + shift
    planned = PlannedReference(d[keep].copy(), planned_soc.copy())
    return LookaheadPlan(
        planned, beta_hat, target, res.terminal_soc, res.fuel_energy, np.asarray(slope), costate
    )


@dataclass(frozen=True)
class CeilingContacts:
    """Where a plan meets the window's top and what it throws away there, per sample k of the
    plan (the step from its SoC before k to its SoC before k + 1)."""

    thrown_away: FloatArray  # (n,) SoC the most-charging regeneration would have added beyond
    # what the plan added, at a capped sample of a contact; 0 elsewhere
    start: IntArray  # first sample of each contact (that throws something away)
    end: IntArray  # last sample of each contact, inclusive


def ceiling_contacts(
    pt: PowertrainLike,
    demand: ShaftDemand,
    soc: FloatArray,
    top: float,
    soc_step: float,
    n_candidates: int,
    dt: float,
) -> CeilingContacts:
    """The ceiling contacts of a plan with SoC ``soc`` (n + 1 values, before every sample and
    at the end, ``dp.DpResult.soc``) over ``demand`` (n samples) on a grid whose top node is
    ``top``. A contact is a run of samples that end within one grid step of the top (the plan
    pinned there, brief discharges between braking included) in which the plan throws
    regeneration away: at a sample of it, the most-charging split that burns no fuel
    (regeneration and the pack's own, ``dp.build_candidates`` on ``n_candidates`` motor
    torques, evaluated from the planned SoC) and violates nothing but the SoC window would end
    above the top; what it would have added beyond the plan's own step is thrown away."""
    n = demand.shaft_speed.size
    at_top = np.asarray(soc[1 : n + 1] >= top - soc_step * (1.0 + 1e-9))
    w = np.zeros(n)
    # only braking at the shaft can charge without fuel (else the motor drives: a discharge)
    idx = np.flatnonzero(at_top & (np.asarray(demand.shaft_torque) < 0.0))
    if idx.size:
        cands = build_candidates(
            pt, demand.shaft_speed[idx], demand.shaft_torque[idx], n_candidates
        )
        table = evaluate_table(pt, cands, soc[idx], dt)
        free = ((table.violation & ~int(Violation.SOC_LIMIT)) == 0) & (table.fuel_power == 0.0)
        best = np.max(np.where(free, table.soc_next, -np.inf), axis=1)
        capped = best > top
        w[idx] = np.where(capped, np.maximum(best - soc[idx + 1], 0.0), 0.0)
    edges = np.diff(np.concatenate(([0], at_top.astype(np.int64), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    thrown = [w[a : b + 1].sum() > 0.0 for a, b in zip(starts, ends, strict=True)]
    real = np.array(thrown, dtype=bool)
    return CeilingContacts(w, starts[real], ends[real])


def tracked_before_ceiling(
    pt: PowertrainLike,
    mode: str,
    demand: ShaftDemand,
    soc: FloatArray,
    soc_now: float,
    top: float,
    soc_step: float,
    soc_min: float,
    dt: float,
    la: LookaheadParams,
) -> FloatArray:
    """The SoC the feedback tracks before each sample of a plan (``soc``, n + 1 values) that
    meets the window's top (``lookahead.ceiling_spare``):

    - ``thrown_away``: x_plan(k) − spare(k), spare(k) the SoC the plan throws away at the top
      (:func:`ceiling_contacts`) from sample k up to the end of its next contact (the one
      that holds k, else the first after it; 0 past the last), never below ``soc_min``. A
      vehicle that far below the plan regenerates what the plan throws away and ends the
      contact at the plan's SoC: following the plan there with the engine buys nothing.
    - ``no_rise``: min(x_plan(k), SoC now) before the plan's first contact.

    The plan as solved (``soc[:n]``) where no contact lies ahead."""
    n = demand.shaft_speed.size
    x = np.asarray(soc[:n], dtype=np.float64)
    c = ceiling_contacts(pt, demand, soc, top, soc_step, la.n_candidates, dt)
    if not c.start.size:
        return x
    if mode == "no_rise":
        k = np.arange(n)
        return np.where(k < c.start[0], np.minimum(x, soc_now), x)
    spare = np.zeros(n)
    first = 0
    for b in c.end:  # samples first..b: what the contact ending at b still throws away
        spare[first : b + 1] = np.cumsum(c.thrown_away[first : b + 1][::-1])[::-1]
        first = int(b) + 1
    return np.maximum(x - spare, soc_min)


def _terrain_reference(
    pt: PowertrainLike, soc_target: float, speed: float, grade: float, reserve_s: float
) -> TerrainReference:
    """``feedback.terrain_reference``, kept on the powertrain (:func:`_kept`: ~0.6 ms of the
    model's evaluations not repeated per plan)."""
    key = (float(soc_target), float(speed), float(grade), float(reserve_s))
    ref: TerrainReference = _kept(pt, "_terrain_references", key, terrain_reference)
    return ref


def _stop_recovery(pt: PowertrainLike, soc_target: float, decel: float) -> StopRecovery:
    """``feedback.stop_recovery``, kept on the powertrain (:func:`_kept`)."""
    rec: StopRecovery = _kept(
        pt, "_stop_recoveries", (float(soc_target), float(decel)), stop_recovery
    )
    return rec


def _kept(
    pt: PowertrainLike, store_name: str, key: tuple[float, ...], build: Callable[..., Any]
) -> Any:
    """``build(pt, *key)``, kept on the powertrain object per arguments in its attribute
    ``store_name`` (a function of the powertrain's model and these numbers only, the same for
    every plan of a run); a powertrain without instance attributes builds it each time."""
    store = getattr(pt, "__dict__", None)
    if store is None:
        return build(pt, *key)
    kept = store.setdefault(store_name, {})
    if key not in kept:
        kept[key] = build(pt, *key)
    return kept[key]


__all__ = [
    "CeilingContacts",
    "LookaheadPlan",
    "ceiling_contacts",
    "end_condition",
    "plan_lookahead",
    "plan_reaches_end",
    "reaches_route_end",
    "reserve_needed_until",
    "tracked_before_ceiling",
]
