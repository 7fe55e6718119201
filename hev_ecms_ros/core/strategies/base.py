"""A named energy-management strategy: a run over a whole cycle that a scenario or a sweep picks.

``Strategy.run(problem) -> StrategyRun``: the problem is the observed cycle with its shaft demand,
the powertrain, the start SoC and the parameters (config/ecms.yaml); the run is the chosen
motor torque and β per sample, the SoC trajectory and the log of β updates. A strategy that
follows the onboard update schedule (``uses_horizon``) gets the schedule and the prior history
in the problem. ``scenario.run_scenario`` turns a run into a ``ScenarioResult``.

A new strategy is one file in this package with a ``Strategy`` subclass, named in the registry
(``strategies/registry.py``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

from hev_ecms_ros.core.cycle_predictor import PredictorLike
from hev_ecms_ros.core.cycles import DriveCycle, RoutePreview
from hev_ecms_ros.core.ems.params import EnergyManagementParams
from hev_ecms_ros.core.onboard.schedule import UpdateSchedule
from hev_ecms_ros.core.powertrain.interface import PowertrainLike
from hev_ecms_ros.core.powertrain.powertrain import Demand
from hev_ecms_ros.core.types import FloatArray


@dataclass(frozen=True)
class BetaLogEntry:
    """One β update of a run (the time and SoC of the update sample, before it is split)."""

    time: float  # s, the update instant (time of sample k)
    soc: float  # SoC at the update (fraction)
    beta_hat: float  # the update's β̂ (nan: none was computed)
    beta: float  # the β applied to the update sample
    valid: bool  # the prediction was valid
    reason: str
    prediction: DriveCycle | None = None
    history: DriveCycle | None = None
    # diagnostic: β̂ of the same solve on the true next H s from the same SoC (nan: not run)
    beta_hat_oracle: float = float("nan")
    members: int = 1  # predicted cycles β̂ was solved on (predictive-ensemble: its N)

    @property
    def beta_hat_error(self) -> float:
        """β̂ relative to the oracle β̂ (nan without the diagnostic)."""
        return self.beta_hat / self.beta_hat_oracle - 1.0


@dataclass(frozen=True)
class Problem:
    """Everything a strategy may use to run a cycle."""

    powertrain: PowertrainLike
    cycle: DriveCycle  # the observed cycle (cycles.observed)
    demand: Demand  # powertrain.demand of the cycle
    soc_initial: float
    params: EnergyManagementParams
    schedule: UpdateSchedule | None = None  # the onboard update schedule (uses_horizon)
    prior: DriveCycle | None = None  # the history at t = 0 (uses_horizon)
    predictor: PredictorLike | None = None  # None: CyclePredictor() with predictor.yaml
    per_sample: bool = False  # run sample by sample as the node graph does (slow, same result)
    keep_predictions: bool = False  # log the history window and the prediction of each update
    oracle_diagnostic: bool | None = None  # log the oracle β̂ (None: predictive.oracle_diagnostic)
    # the road ahead as a navigation system knows it (the lookahead strategies): altitude along
    # distance, never the future drive (a different type from the cycle)
    preview: RoutePreview | None = None


@dataclass(frozen=True)
class StrategyRun:
    """A strategy's run of n samples."""

    motor_torque: FloatArray  # (n,) chosen per sample
    soc: FloatArray  # (n + 1,) SoC before every sample, soc[n] terminal
    beta: FloatArray  # (n,) β used for sample k (nan where no β applies, e.g. DP)
    log: list[BetaLogEntry] = field(default_factory=list)


class Strategy(ABC):
    """A named strategy; instances are stateless (all state lives in one ``run``)."""

    name: ClassVar[str]
    uses_horizon: ClassVar[bool] = False  # follows the onboard update schedule every H s
    uses_preview: ClassVar[bool] = False  # plans over the route preview (lookahead in its name)
    # reads the onboard history window (the Markov predictor's; its updates wait for one)
    reads_history: ClassVar[bool] = False
    description: ClassVar[str] = ""  # one line for `--strategy` help and reports

    @abstractmethod
    def run(self, problem: Problem) -> StrategyRun:
        """Run the whole cycle of ``problem``."""
