"""What the energy management and the plant need from a powertrain model.

:class:`~hev_ecms_ros.core.powertrain.powertrain.Powertrain` is the model; a test double that
provides these methods (returning objects with the fields of ``Demand`` / ``StepResult``) can
stand in for it wherever the energy management takes a ``PowertrainLike``.
"""

from __future__ import annotations

from typing import Protocol

from numpy.typing import ArrayLike

from hev_ecms_ros.core.powertrain.powertrain import Demand, Powertrain, SampleDemand, StepResult
from hev_ecms_ros.core.types import FloatArray


class PowertrainLike(Protocol):
    """The backward model: demand, motor envelope, and the outcome of a candidate split."""

    def demand(self, speed: ArrayLike, accel: ArrayLike, slope: ArrayLike, /) -> Demand: ...

    def motor_torque_limits(self, shaft_speed: ArrayLike, /) -> tuple[FloatArray, FloatArray]: ...

    def evaluate(
        self,
        shaft_speed: ArrayLike,
        shaft_torque: ArrayLike,
        motor_torque: ArrayLike,
        soc: ArrayLike,
        dt: float = 1.0,
        /,
    ) -> StepResult: ...


class ShaftDemand(Protocol):
    """The part of a :class:`Demand` a split needs: speed and torque at the gearbox input."""

    @property
    def shaft_speed(self) -> FloatArray: ...

    @property
    def shaft_torque(self) -> FloatArray: ...


def demand_of_sample(
    pt: PowertrainLike, speed: float, accel: float, slope: float
) -> Demand | SampleDemand:
    """The demand of one sample: :meth:`Powertrain.demand_sample` (Python floats, the same
    numbers and errors as ``demand``) for the model itself, ``pt.demand`` for any other
    ``PowertrainLike`` (a test double)."""
    if isinstance(pt, Powertrain):
        return pt.demand_sample(speed, accel, slope)
    return pt.demand(speed, accel, slope)
