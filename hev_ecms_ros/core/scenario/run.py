"""Offline scenario runs: ``run_scenario(cycle, vehicle, strategy, ...) -> ScenarioResult``.

``strategy`` names one of ``core.strategies`` (``ecms-opt``: β_opt solved on the full known
cycle, the paper's conventional ECMS; ``predictive``: β̂ from the Markov prediction every H s
(section 4.2) with continuous SoC feedback inside the horizon; ``predictive-paper``: eq. 25's
once-per-horizon update instead; ``aecms``: the same SoC feedback without prediction; ``dp``:
the global optimum with SoC_T = SoC_0; the registry lists the others).
The cycle is the *observed* one (``cycles.observed``: slope re-derived from altitude as the
history node does). A strategy that follows the onboard schedule runs the onboard step of
``core.onboard`` (update schedule, history windows, β update, split, in the nodes' order); its
horizon is validated once (``UpdateSchedule``) and its prior history defaults to
``scenario.prior_history``.

Fuel in L/100 km uses the fuel density of config/vehicle.yaml (one place).
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.cycles import DriveCycle, RoutePreview
from hev_ecms_ros.core.ems.params import EnergyManagementParams, load_ecms_params
from hev_ecms_ros.core.onboard import UpdateSchedule
from hev_ecms_ros.core.powertrain import Demand, Powertrain, StepResult
from hev_ecms_ros.core.scenario.config import load_scenario_config, prior_history
from hev_ecms_ros.core.strategies import (
    BetaLogEntry,
    PredictorLike,
    Problem,
    StrategyRun,
    get_strategy,
    strategy_names,
)
from hev_ecms_ros.core.types import FloatArray

STRATEGIES = strategy_names()


def litres_per_100km(fuel_kg: float, fuel_density: float, distance_m: float) -> float:
    """``fuel_kg`` of fuel of ``fuel_density`` kg/m³ over ``distance_m`` m in L/100 km."""
    return fuel_kg / fuel_density * 1e3 / (distance_m / 1e5)


@dataclass(frozen=True)
class ScenarioResult:
    strategy: str
    cycle_name: str
    horizon_s: float | None
    time: FloatArray
    speed: FloatArray
    soc: FloatArray  # SoC at time[k], after sample k
    beta: FloatArray  # β used for sample k (nan for dp)
    fuel_rate: FloatArray  # kg/s
    cumulative_fuel: FloatArray  # kg at time[k]
    engine_torque: FloatArray
    engine_speed: FloatArray
    motor_torque: FloatArray
    motor_speed: FloatArray
    gear: FloatArray
    brake_power: FloatArray
    battery_power: FloatArray
    battery_current: FloatArray
    shortfall: FloatArray  # 1.0 where no feasible split existed
    soc_initial: float
    distance_m: float
    fuel_density: float  # kg/m³
    beta_log: list[BetaLogEntry] = field(default_factory=list)
    compute_time_s: float = 0.0
    raw: StepResult | None = None  # the chosen splits

    @property
    def terminal_soc(self) -> float:
        return float(self.soc[-1])

    @property
    def fuel_kg(self) -> float:
        return float(self.cumulative_fuel[-1])

    @property
    def fuel_l_per_100km(self) -> float:
        return litres_per_100km(self.fuel_kg, self.fuel_density, self.distance_m)

    @property
    def shortfall_count(self) -> int:
        return int(np.sum(self.shortfall))

    def gap_percent(self, reference: ScenarioResult) -> float:
        """Fuel relative to ``reference`` (e.g. DP) in %."""
        return 100.0 * (self.fuel_kg / reference.fuel_kg - 1.0)

    def summary(self, dp: ScenarioResult | None = None) -> dict[str, Any]:
        out: dict[str, Any] = {
            "strategy": self.strategy,
            "cycle": self.cycle_name,
            "horizon_s": self.horizon_s,
            "terminal_soc_pct": 100.0 * self.terminal_soc,
            "fuel_l_per_100km": self.fuel_l_per_100km,
            "fuel_kg": self.fuel_kg,
            "shortfall_count": self.shortfall_count,
            "compute_time_s": self.compute_time_s,
        }
        if dp is not None:
            out["gap_to_dp_pct"] = self.gap_percent(dp)
        return out


def _result(
    strategy: str,
    cycle: DriveCycle,
    horizon: float | None,
    pt: Powertrain,
    demand: Demand,
    run: StrategyRun,
    t0: float,
) -> ScenarioResult:
    n = cycle.n_samples
    soc = run.soc
    r = pt.evaluate(demand.shaft_speed, demand.shaft_torque, run.motor_torque, soc[:n], cycle.dt)

    def arr(x: ArrayLike) -> FloatArray:
        return np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)).copy()

    fuel = arr(r.fuel_rate)
    return ScenarioResult(
        strategy=strategy,
        cycle_name=cycle.name,
        horizon_s=horizon,
        time=cycle.time.copy(),
        speed=cycle.speed.copy(),
        soc=soc[1:].copy(),
        beta=run.beta,
        fuel_rate=fuel,
        cumulative_fuel=np.cumsum(fuel * cycle.dt),
        engine_torque=arr(r.engine_torque),
        engine_speed=arr(r.engine_speed),
        motor_torque=arr(r.motor_torque),
        motor_speed=arr(r.motor_speed),
        gear=arr(demand.gear),
        brake_power=arr(r.brake_power),
        battery_power=arr(r.battery_power),
        battery_current=arr(r.battery_current),
        shortfall=(~np.asarray(r.feasible, dtype=np.bool_)).astype(np.float64).reshape(n),
        soc_initial=float(soc[0]),
        distance_m=cycle.distance,
        fuel_density=float(pt.params.engine.fuel_density),
        beta_log=run.log,
        compute_time_s=_time.perf_counter() - t0,
        raw=r,
    )


def road_ahead(cycle: DriveCycle, preview: RoutePreview | None = None) -> RoutePreview:
    """The route preview a run of ``cycle`` plans over: ``preview`` (a route file's, a
    configured route's), else the cycle's own road (``RoutePreview.from_cycle``)."""
    return preview if preview is not None else RoutePreview.from_cycle(cycle)


def run_scenario(
    cycle: DriveCycle,
    vehicle: Powertrain,
    strategy: str,
    *,
    soc_initial: float | None = None,
    horizon_s: float = 900.0,
    params: EnergyManagementParams | None = None,
    predictor: PredictorLike | None = None,
    prior: DriveCycle | None = None,
    per_sample: bool = False,
    keep_predictions: bool = False,
    preview: RoutePreview | None = None,
) -> ScenarioResult:
    """Run the strategy named ``strategy`` on ``cycle`` (already observed: ``cycles.observed``).

    ``vehicle`` is a Powertrain. ``per_sample=True`` runs sample by sample as the node graph
    does (slow), else fixed-β segments are vectorised (same choices). ``horizon_s``,
    ``predictor`` and ``prior`` (default: ``prior_history(horizon_s)``) matter to the
    strategies that follow the onboard update schedule (``predictive``). ``preview`` is the
    route preview of the strategies that plan over one (``lookahead``); None: the cycle's own
    road (``RoutePreview.from_cycle``: its altitude along its distance).
    """
    strat = get_strategy(strategy)
    t0 = _time.perf_counter()
    p = params or load_ecms_params()
    s0 = float(load_scenario_config().initial_soc if soc_initial is None else soc_initial)
    schedule = None
    if strat.uses_horizon:
        schedule = UpdateSchedule(horizon_s, cycle.dt, p.predictive.base_seed)
        if prior is None:
            prior = prior_history(horizon_s, p)
    demand = vehicle.demand(cycle.speed, cycle.accel, cycle.slope)
    problem = Problem(
        powertrain=vehicle,
        cycle=cycle,
        demand=demand,
        soc_initial=s0,
        params=p,
        schedule=schedule,
        prior=prior,
        predictor=predictor,
        per_sample=per_sample,
        keep_predictions=keep_predictions,
        preview=road_ahead(cycle, preview),
    )
    run = strat.run(problem)
    horizon = horizon_s if strat.uses_horizon else None
    return _result(strat.name, cycle, horizon, vehicle, demand, run, t0)
