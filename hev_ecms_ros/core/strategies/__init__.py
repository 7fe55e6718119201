"""Named energy-management strategies: ``ecms-opt``, ``predictive`` (the default),
``predictive-paper``, ``predictive-ensemble``, ``oracle`` (a diagnostic bound), ``aecms``,
``dp``.

``base`` (the Strategy interface), one module per strategy, ``onboard_run`` (the run of an
onboard update law shared by the predictive family and aecms), ``registry`` (the names).
"""

from hev_ecms_ros.core.cycle_predictor import PredictorLike
from hev_ecms_ros.core.strategies.base import BetaLogEntry, Problem, Strategy, StrategyRun
from hev_ecms_ros.core.strategies.registry import (
    DEFAULT_STRATEGY,
    STRATEGIES,
    get_strategy,
    strategy_names,
)

__all__ = [
    "DEFAULT_STRATEGY",
    "STRATEGIES",
    "BetaLogEntry",
    "PredictorLike",
    "Problem",
    "Strategy",
    "StrategyRun",
    "get_strategy",
    "strategy_names",
]
