"""The paper's scenarios: their configuration and roads (``config``), offline runs (``run``)."""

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
from hev_ecms_ros.core.scenario.run import STRATEGIES, ScenarioResult, run_scenario
from hev_ecms_ros.core.strategies import BetaLogEntry

__all__ = [
    "ROADS",
    "STRATEGIES",
    "BetaLogEntry",
    "ScenarioConfig",
    "ScenarioResult",
    "ScenarioSpec",
    "check_road",
    "database_cycle",
    "load_scenario_config",
    "on_road",
    "prior_history",
    "run_scenario",
    "scenario",
    "scenario_cycle",
]
