"""The plant node's step: pair each demand sample with its torque split, apply it to the
``Plant`` (the plant of the offline per-sample runs), report SoC, fuel and battery state."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hev_ecms_ros.core.onboard.events import Rejected
from hev_ecms_ros.core.onboard.pairing import Paired, StampPairer
from hev_ecms_ros.core.powertrain.interface import PowertrainLike
from hev_ecms_ros.core.powertrain.plant import Plant
from hev_ecms_ros.core.types import scalar

DemandValues = tuple[float, float, float, float]  # time_s, speed m/s, accel m/s², slope rad


@dataclass(frozen=True)
class PlantSample:
    """The plant after one sample (``soc``, ``fuel_mass``) and what the sample drew."""

    stamp_ns: int
    time_s: float
    fuel_rate: float  # kg/s
    fuel_mass: float  # kg, cumulative
    soc: float  # after the sample, 0..1
    battery_voltage: float  # V at the terminals, at the SoC before the sample
    battery_current: float  # A, + = discharge (eq. 16)
    capacity_ah: float
    feasible: bool
    violation: int  # bitmask of powertrain.Violation


PlantEvent = Rejected | PlantSample


class OnboardPlant:
    """Demand + torque split -> :class:`PlantSample`, paired by stamp, in stamp order.

    A demand or split that can no longer be paired (a later pair formed) is dropped silently:
    the ecms node sends no split for a demand it rejected.
    """

    def __init__(
        self,
        pt: PowertrainLike,
        soc_initial: float,
        dt: float,
        capacity_ah: float,
        max_unpaired: int = 100000,
    ) -> None:
        self.pt = pt
        self.plant = Plant(pt, soc_initial, dt)
        self.capacity_ah = float(capacity_ah)
        self.pairer: StampPairer[DemandValues, float] = StampPairer(max_unpaired)

    @classmethod
    def from_config(cls, dt: float, max_unpaired: int = 100000) -> OnboardPlant:
        """The vehicle of config/vehicle.yaml from the initial SoC of config/scenario.yaml."""
        from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
        from hev_ecms_ros.core.scenario import load_scenario_config

        pt = Powertrain(load_vehicle_params())
        soc = load_scenario_config().initial_soc
        return cls(pt, soc, dt, pt.params.battery.capacity_ah, max_unpaired)

    def add_demand(
        self, ns: int, time_s: float, speed: float, accel: float, slope: float
    ) -> list[PlantEvent]:
        return self._apply(self.pairer.add_first(ns, (time_s, speed, accel, slope)))

    def add_split(self, ns: int, motor_torque: float) -> list[PlantEvent]:
        if not math.isfinite(motor_torque):
            return [Rejected(f"non-finite motor torque {motor_torque} at {ns} ns")]
        return self._apply(self.pairer.add_second(ns, float(motor_torque)))

    def _apply(self, paired: Paired[DemandValues, float]) -> list[PlantEvent]:
        out: list[PlantEvent] = [
            Rejected(d.message("input")) for d in paired.drops if d.reason != "unpaired"
        ]
        for ns, (t, v, a, th), mt in paired.pairs:
            try:
                out.append(self.step(ns, t, v, a, th, mt))
            except ValueError as exc:
                out.append(Rejected(f"sample at {t} s: {exc}"))
                continue
            self.pairer.processed(ns)
        return out

    def acknowledge(self, ns: int, time_s: float) -> PlantSample:
        """The answer to a sample the history step skipped (``Quality.SKIPPED``): nothing is
        simulated, the unchanged state is reported (fuel rate 0; voltage and current unknown,
        NaN as sensor_msgs/BatteryState defines an unmeasured value)."""
        return PlantSample(
            ns,
            time_s,
            0.0,
            self.plant.fuel_mass,
            self.plant.soc,
            math.nan,
            math.nan,
            self.capacity_ah,
            True,
            0,
        )

    def step(
        self, ns: int, time_s: float, speed: float, accel: float, slope: float, mt: float
    ) -> PlantSample:
        """Apply the motor torque ``mt`` to the demand of one sample."""
        d = self.pt.demand(speed, accel, slope)
        r = self.plant.step(
            scalar("shaft_speed", d.shaft_speed), scalar("shaft_torque", d.shaft_torque), mt
        )
        return PlantSample(
            ns,
            time_s,
            scalar("fuel_rate", r.fuel_rate),
            self.plant.fuel_mass,
            self.plant.soc,
            scalar("battery_voltage", r.battery_voltage),
            scalar("battery_current", r.battery_current),
            self.capacity_ah,
            bool(scalar("feasible", r.feasible)),
            int(scalar("violation", r.violation)),
        )
