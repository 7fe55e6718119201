"""The prediction of an update: the history window -> the next H s, seeded per update.

The predictive strategy (offline) and the predictor node (online) both call
:meth:`OnboardPredictor.forecast`; the node first finds the update of a window from its
drive-time column (:meth:`OnboardPredictor.predict`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hev_ecms_ros.core.cycle_predictor import Prediction, PredictorLike
from hev_ecms_ros.core.cycles import DriveCycle
from hev_ecms_ros.core.onboard.schedule import UpdateSchedule


@dataclass(frozen=True)
class Forecast:
    """The prediction of update j, made with seed ``base_seed + j``."""

    update: int
    seed: int
    prediction: Prediction


class OnboardPredictor:
    """``predictor.predict(window, H, base_seed + j)`` for the window of update j."""

    def __init__(self, predictor: PredictorLike, horizon_s: float, base_seed: int = 0) -> None:
        self.predictor = predictor
        self.horizon_s = float(horizon_s)
        self.base_seed = base_seed
        self._schedules: dict[float, UpdateSchedule] = {}

    @classmethod
    def from_config(cls, horizon_s: float, compiled_walk: bool | None = None) -> OnboardPredictor:
        """``CyclePredictor`` with config/predictor.yaml; base seed of config/ecms.yaml.
        ``compiled_walk``: see :class:`CyclePredictor` (the same predictions either way)."""
        from hev_ecms_ros.core.cycle_predictor import CyclePredictor, load_predictor_params
        from hev_ecms_ros.core.ems.params import load_ecms_params

        seed = load_ecms_params().predictive.base_seed
        predictor = CyclePredictor(load_predictor_params(), compiled_walk=compiled_walk)
        return cls(predictor, horizon_s, seed)

    def warm(self) -> None:
        """One prediction of a synthetic window, discarded, so that what a process's first
        prediction loads (the compiled Markov walk from numba's cache, scipy's sparse matrices)
        is loaded now rather than at sample 0, where the ecms node waits for the first
        prediction. Nothing of this step changes: a prediction is a function of its window and
        seed only."""
        n = round(2.0 * self.horizon_s) + 1  # a window of 2H s at 1 s
        time_s = np.arange(n, dtype=np.float64)
        speed = 10.0 + 5.0 * np.sin(time_s / 30.0)
        self.predictor.predict(DriveCycle("warm-up", time_s, speed), self.horizon_s, 0)

    def schedule(self, dt: float) -> UpdateSchedule:
        """The update schedule of samples every ``dt`` s (ValueError if H is no multiple)."""
        if dt not in self._schedules:
            self._schedules[dt] = UpdateSchedule(self.horizon_s, dt, self.base_seed)
        return self._schedules[dt]

    def forecast(self, window: DriveCycle, j: int) -> Forecast:
        """The prediction of update j from its history window."""
        seed = self.schedule(window.dt).seed(j)
        return Forecast(j, seed, self.predictor.predict(window, self.horizon_s, seed))

    def predict(self, window: DriveCycle) -> Forecast:
        """The prediction of the window's update: j from its drive-time column (the window of
        update j ends just before j·H). ValueError naming the problem."""
        j = self.schedule(window.dt).window_update_index(window.time)
        try:
            return self.forecast(window, j)
        except ValueError as exc:
            raise ValueError(f"prediction {j} failed: {exc}") from None
