"""The scenarios of config/scenario.yaml: the paper's test cycles and the predictor's database.

Scenario 1 = WLTC3b x 2 (3600 s), scenario 2 = WLTC3b + NEDC + JN1015 (3640 s), on a flat road
by default (the paper's test scenarios, section 5.1) or on their seeded closed road
(``road="closed"``, the stress case: ``cycles.ClosedRoad``) or on a hilly route of
config/routes.yaml (``road="pass"|"descent"|"rolling"``: a real road's altitude along distance,
``cycles.routes``); the database (the Markov prior) is
WLTC3b on the ±10° random road with its own seed (paper section 2.1.1). :func:`scenario` is a
scenario as the onboard history observes it; :func:`on_road` puts any cycle on a road.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hev_ecms_ros.core.config import check_int, check_keys, check_mapping, check_range, load_yaml
from hev_ecms_ros.core.cycles import (
    ROUTE_NAMES,
    STANDARD_CYCLES,
    ClosedRoadParams,
    DriveCycle,
    RoadParams,
    closed_road,
    concatenate,
    load_route,
    observed,
    on_route,
    parse_closed_road_params,
    parse_road_params,
    random_slope_road,
    standard_cycle,
)
from hev_ecms_ros.core.ems.params import EnergyManagementParams, load_ecms_params

# the roads a scenario or a standard cycle runs on (default flat): the flat road, the seeded
# closed road, and the hilly routes of config/routes.yaml
ROADS = ("flat", "closed", *ROUTE_NAMES)


@dataclass(frozen=True)
class ScenarioSpec:
    cycles: tuple[str, ...]  # standard cycle names joined with concatenate()
    seed: int  # closed-road seed


@dataclass(frozen=True)
class ScenarioConfig:
    road: RoadParams  # the database's random road
    closed_road: ClosedRoadParams  # the road stress case
    database_cycle: str
    database_seed: int
    scenarios: dict[int, ScenarioSpec]
    initial_soc: float  # 0..1


def _cycle_name(section: str, value: Any) -> str:
    if not isinstance(value, str) or value.lower() not in STANDARD_CYCLES:
        raise ValueError(f"{section}: unknown cycle {value!r}; use one of {STANDARD_CYCLES}")
    return value.lower()


def load_scenario_config(path: str | Path | None = None) -> ScenarioConfig:
    """Parse config/scenario.yaml (or ``path``), rejecting unknown keys and bad values."""
    data = load_yaml(path if path is not None else "scenario")
    check_keys("scenario", data, {"road", "closed_road", "database", "scenarios", "initial_soc"})
    road = parse_road_params(check_mapping("scenario.road", data["road"]), "scenario.road")
    closed = check_mapping("scenario.closed_road", data["closed_road"])
    db = check_mapping("scenario.database", data["database"])
    check_keys("scenario.database", db, {"cycle", "seed"})
    scenarios: dict[int, ScenarioSpec] = {}
    for number, spec in check_mapping("scenario.scenarios", data["scenarios"]).items():
        section = f"scenario.scenarios.{number}"
        if isinstance(number, bool) or not isinstance(number, int):
            raise ValueError(f"{section}: scenario numbers must be integers")
        check_keys(section, check_mapping(section, spec), {"cycles", "seed"})
        if not isinstance(spec["cycles"], list) or not spec["cycles"]:
            raise ValueError(f"{section}.cycles: expected a non-empty list of cycle names")
        names = tuple(_cycle_name(f"{section}.cycles", c) for c in spec["cycles"])
        scenarios[number] = ScenarioSpec(names, check_int(section, "seed", spec["seed"], 0))
    return ScenarioConfig(
        road=road,
        closed_road=parse_closed_road_params(closed, "scenario.closed_road"),
        database_cycle=_cycle_name("scenario.database.cycle", db["cycle"]),
        database_seed=check_int("scenario.database", "seed", db["seed"], 0),
        scenarios=scenarios,
        initial_soc=check_range("scenario", "initial_soc", data["initial_soc"], 0.0, 1.0),
    )


def database_cycle(seed: int | None = None, config: ScenarioConfig | None = None) -> DriveCycle:
    """The predictor's prior and the compression study's database: WLTC3b on a random road.

    ``seed`` defaults to scenario.yaml ``database.seed``.
    """
    cfg = config if config is not None else load_scenario_config()
    s = cfg.database_seed if seed is None else int(seed)
    base = standard_cycle(cfg.database_cycle)
    return random_slope_road(base, s, cfg.road, name=f"database_{base.name}@road{s}")


def check_road(road: str) -> str:
    """``road`` if it is one of :data:`ROADS`, else ValueError naming them."""
    if road not in ROADS:
        raise ValueError(f"road: must be one of {', '.join(ROADS)}, got {road!r}")
    return road


def on_road(
    cycle: DriveCycle,
    road: str = "flat",
    seed: int | None = None,
    config: ScenarioConfig | None = None,
) -> DriveCycle:
    """``cycle``'s speed trace on the flat road (slope 0, altitude 0), on its closed road or on
    a route of config/routes.yaml.

    ``seed`` is the closed road's (default scenario.yaml ``closed_road.seed``); the closed
    road's name says it: ``<name>@closed<seed>``; a route's: ``<name>@<route>`` (a route has no
    seed: ``seed`` is ignored).
    """
    if check_road(road) == "flat":
        return DriveCycle(cycle.name, cycle.time, cycle.speed)
    if road in ROUTE_NAMES:
        return on_route(cycle, load_route(road), name=f"{cycle.name}@{road}")
    cfg = config if config is not None else load_scenario_config()
    s = cfg.closed_road.seed if seed is None else int(seed)
    return closed_road(cycle, s, cfg.closed_road, name=f"{cycle.name}@closed{s}")


def scenario_cycle(
    number: int,
    road: str = "flat",
    seed: int | None = None,
    config: ScenarioConfig | None = None,
) -> DriveCycle:
    """Scenario 1 = WLTC3b x 2 (3600 s), 2 = WLTC3b + NEDC + JN1015 (3640 s).

    ``road="flat"`` (default): the standard cycles without slope, as the paper tests them.
    ``road="closed"``: one closed road over the whole scenario (its altitude returns to the
    start, grade within the design maximum; seed from scenario.yaml unless given).
    ``road="pass"|"descent"|"rolling"``: the route of config/routes.yaml along the scenario's
    travelled distance.
    """
    cfg = config if config is not None else load_scenario_config()
    if number not in cfg.scenarios:
        raise ValueError(f"unknown scenario {number}; configured: {sorted(cfg.scenarios)}")
    spec = cfg.scenarios[number]
    base = concatenate([standard_cycle(c) for c in spec.cycles], name=f"scenario{number}")
    return on_road(base, road, spec.seed if seed is None else int(seed), cfg)


def scenario(number: int, road: str = "flat", seed: int | None = None) -> DriveCycle:
    """The observed cycle of scenario ``number`` (what the onboard history sees)."""
    return observed(scenario_cycle(number, road=road, seed=seed))


def prior_history(
    horizon_s: float, params: EnergyManagementParams | None = None
) -> DriveCycle | None:
    """The history at t = 0 (docs/design_decisions.md): the last history_factor·H s of the
    database cycle.

    None when ``predictive.prior`` is "none". The ROS history node seeds its buffer with this.
    """
    p = params or load_ecms_params()
    if p.predictive.prior == "none":
        return None
    db = database_cycle()
    m = round(p.predictive.history_factor * horizon_s / db.dt)
    return db.window(max(0, db.n_samples - m), db.n_samples)
