"""The plant node's step: pair each demand sample with its torque split, apply it to the
``Plant`` (the plant of the offline per-sample runs), report SoC, fuel and battery state.

The shaft demand of a sample is computed when its demand arrives (``Powertrain.demand_sample``:
the plant's own model of the vehicle, the numbers of ``Powertrain.demand``), so that only the
evaluation of the split is left for when the split arrives: in the graph the plant works on the
demand while the ecms node chooses the split. The ``Plant`` evaluates the split with
``core.ems.kernels.sample_evaluator``: ``Powertrain.evaluate`` (the numpy reference) or, with
the compiled kernels selected, the kernel's evaluation of one split, which repeats its
arithmetic operation for operation (the same SoC, fuel and battery values; the tests compare
both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hev_ecms_ros.core.ems import kernels
from hev_ecms_ros.core.onboard.events import Rejected
from hev_ecms_ros.core.onboard.pairing import Paired, StampPairer
from hev_ecms_ros.core.onboard.quality import Quality
from hev_ecms_ros.core.powertrain.interface import PowertrainLike, demand_of_sample
from hev_ecms_ros.core.powertrain.plant_model import Plant
from hev_ecms_ros.core.types import scalar

# time_s and the sample's shaft speed (rad/s) and torque (N·m), or why its demand failed
DemandValues = tuple[float, float, float, str | None]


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
    simulated: bool = True  # False: the acknowledgement of a skipped sample (``acknowledge``)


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
        self.plant = Plant(pt, soc_initial, dt, kernels.sample_evaluator(pt))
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

    def warm(self) -> None:
        """Compute one shaft demand and evaluate one split, so that the compiled kernel (loaded
        from numba's cache at its first call in a process: ~0.3 s) is loaded now rather than at
        the first sample. Nothing of this step changes."""
        _, w, ts, _ = self._shaft(0.0, 10.0, 0.5, 0.0)
        self.plant.evaluate(w, ts, 0.0, self.plant.soc, self.plant.dt)

    def add_demand(
        self,
        ns: int,
        time_s: float,
        speed: float,
        accel: float,
        slope: float,
        quality: int = 0,
    ) -> list[PlantEvent]:
        """A demand sample with its ``core.onboard.Quality`` bits: one flagged ``SKIPPED`` is
        answered at once (:meth:`acknowledge`: no split comes for it), any other waits for its
        split."""
        if quality & Quality.SKIPPED:
            return [self.acknowledge(ns, time_s)]
        return self._apply(self.pairer.add_first(ns, self._shaft(time_s, speed, accel, slope)))

    def _shaft(self, time_s: float, speed: float, accel: float, slope: float) -> DemandValues:
        """The shaft demand of a sample, computed ahead of its split (its error kept for then)."""
        try:
            d = demand_of_sample(self.pt, speed, accel, slope)
            return (
                time_s,
                scalar("shaft_speed", d.shaft_speed),
                scalar("shaft_torque", d.shaft_torque),
                None,
            )
        except ValueError as exc:
            return time_s, math.nan, math.nan, str(exc)

    def add_split(self, ns: int, motor_torque: float) -> list[PlantEvent]:
        if not math.isfinite(motor_torque):
            return [Rejected(f"non-finite motor torque {motor_torque} at {ns} ns")]
        return self._apply(self.pairer.add_second(ns, float(motor_torque)))

    def _apply(self, paired: Paired[DemandValues, float]) -> list[PlantEvent]:
        out: list[PlantEvent] = [
            Rejected(d.message("input")) for d in paired.drops if d.reason != "unpaired"
        ]
        for ns, (t, w, ts, error), mt in paired.pairs:
            try:
                if error is not None:
                    raise ValueError(error)
                out.append(self._step(ns, t, w, ts, mt))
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
            simulated=False,
        )

    def step(
        self, ns: int, time_s: float, speed: float, accel: float, slope: float, mt: float
    ) -> PlantSample:
        """Apply the motor torque ``mt`` to the demand of one sample."""
        t, w, ts, error = self._shaft(time_s, speed, accel, slope)
        if error is not None:
            raise ValueError(error)
        return self._step(ns, t, w, ts, mt)

    def _step(self, ns: int, time_s: float, w: float, ts: float, mt: float) -> PlantSample:
        """Apply the motor torque ``mt`` to the shaft demand (``w``, ``ts``) of one sample."""
        p = self.plant
        r = p.step(w, ts, mt)
        return PlantSample(
            ns,
            time_s,
            scalar("fuel_rate", r.fuel_rate),
            p.fuel_mass,
            p.soc,
            scalar("battery_voltage", r.battery_voltage),
            scalar("battery_current", r.battery_current),
            self.capacity_ah,
            bool(scalar("feasible", r.feasible)),
            int(scalar("violation", r.violation)),
        )
