"""The vehicle side of a run: applies one split per sample and carries SoC and fuel.

The offline per-sample runs and the ROS plant node call :meth:`Plant.step` once per sample;
the physics is ``Powertrain.evaluate`` (eq. 11-20), the SoC follows eq. 17.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hev_ecms_ros.core.powertrain.interface import PowertrainLike
from hev_ecms_ros.core.powertrain.powertrain import StepResult
from hev_ecms_ros.core.types import scalar


class Plant:
    """Applies a split through ``pt.evaluate`` and carries the SoC and the cumulative fuel."""

    def __init__(
        self,
        pt: PowertrainLike,
        soc0: float,
        dt: float = 1.0,
        evaluate: Callable[..., StepResult] | None = None,
    ) -> None:
        """``evaluate``: the evaluation of one split, ``pt.evaluate`` unless given (the plant
        node passes the compiled one, ``core.ems.kernels.sample_evaluator``: the same numbers)."""
        self.pt = pt
        self.evaluate = pt.evaluate if evaluate is None else evaluate
        self.soc = scalar("soc0", soc0)
        if not 0.0 <= self.soc <= 1.0:
            raise ValueError(f"soc0: must be within [0, 1], got {self.soc}")
        if not dt > 0:
            raise ValueError(f"dt: must be > 0, got {dt}")
        self.dt = float(dt)
        self.fuel_mass = 0.0  # kg, cumulative

    def step(self, shaft_speed: float, shaft_torque: float, motor_torque: float) -> StepResult:
        """The outcome of one sample at the current SoC; then SoC and fuel advance."""
        r = self.evaluate(
            scalar("shaft_speed", shaft_speed),
            scalar("shaft_torque", shaft_torque),
            scalar("motor_torque", motor_torque),
            self.soc,
            self.dt,
        )
        self.soc = float(np.asarray(r.soc_next).reshape(-1)[0])
        self.fuel_mass += float(np.asarray(r.fuel_rate).reshape(-1)[0]) * self.dt
        return r
