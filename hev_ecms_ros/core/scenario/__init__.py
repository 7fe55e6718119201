"""The paper's scenarios: their configuration and roads (``config``, re-exported here); their
offline runs are :mod:`hev_ecms_ros.core.scenario.run` (``run_scenario``), which this package
does not import: the onboard step's ``from_config`` factories read the configuration from here,
and the runs are built on the onboard step."""

from hev_ecms_ros.core.scenario.config import (
    ROADS,
    ScenarioConfig,
    ScenarioSpec,
    check_road,
    database_cycle,
    load_scenario_config,
    on_road,
    prior_history,
    scenario,
    scenario_cycle,
)

__all__ = [
    "ROADS",
    "ScenarioConfig",
    "ScenarioSpec",
    "check_road",
    "database_cycle",
    "load_scenario_config",
    "on_road",
    "prior_history",
    "scenario",
    "scenario_cycle",
]
