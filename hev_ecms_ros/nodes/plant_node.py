"""plant_node: the vehicle. Demand + torque split -> SoC, battery state and fuel.

Subscribes ``/hev/demand`` and ``/hev/torque_split``; the core step ``core.onboard.OnboardPlant``
pairs them by sample time (demand ``time_s`` = split header stamp) and, for each pair in time
order, applies the split's motor torque to the shaft demand through the core
``powertrain.plant_model.Plant`` (the plant of the offline runs; its evaluation by the compiled
kernel when the kernels are selected, bit-identical to the numpy reference). The shaft demand of a
sample is computed when its demand arrives, while the ecms node still chooses the split. The
node publishes, per sample (pre-serialized, ``codec.pack_*_cdr``):

* ``/hev/fuel`` ``[time_s, fuel_rate_kgps, fuel_cumulative_kg, soc]``: the plant's float64 state
  after the sample (``soc`` is the SoC feedback of the ecms node, in full precision);
* ``/hev/battery`` (BatteryState, stamped with the sample): ``percentage`` = SoC after the
  sample (0..1), ``voltage`` = terminal voltage V_oc − R·I at the SoC before the sample,
  ``current`` = −I (sensor_msgs convention: negative when discharging; I of eq. 16),
  ``charge`` = SoC·Q and ``capacity`` = ``design_capacity`` = Q in Ah (``percentage`` is
  float32: ~6e-8 resolution; the exact SoC is on ``/hev/fuel``).

``/hev/fuel`` goes out first: the lock-step replay paces on ``/hev/battery``, so the SoC the
ecms node needs for the next sample is already on its way when the next sample is sent.
The initial SoC is config/scenario.yaml ``initial_soc``.

A demand flagged ``SKIPPED`` (``core.onboard.Quality``) is acknowledged at once with the
unchanged state (fuel rate 0, voltage and current NaN: the step's rule,
``OnboardPlant.add_demand``), so the replay moves on; a demand or
split of a sample answered already (a re-sent sample) is answered again with the same messages.
"""

from __future__ import annotations

from typing import Any

from hev_ecms_ros import topics
from hev_ecms_ros.codec import (
    pack_battery_sample_cdr,
    pack_fuel_cdr,
    unpack_demand_sample,
    unpack_motor_torque,
)
from hev_ecms_ros.core.onboard import OnboardPlant, PlantEvent, PlantSample
from hev_ecms_ros.nodes.params import ParamSpec, argv_overrides
from hev_ecms_ros.nodes.replies import ReplyCache
from hev_ecms_ros.nodes.runtime import HevNode, run_node, step_from_config

NAME = "plant_node"

PARAMS = (
    ParamSpec(
        "sample_period_s", 1.0, "sample period in s (SoC integration step)", lo=0.001, hi=60.0
    ),
    ParamSpec(
        "max_unpaired", 100000, "unpaired demands/splits kept while waiting", lo=1, hi=10000000
    ),
)


class PlantNode(HevNode):
    def __init__(self, argv: list[str], **kwargs: Any) -> None:
        super().__init__(NAME, PARAMS, argv_overrides(argv, PARAMS, NAME), **kwargs)
        p = self.params
        self.onboard = step_from_config(
            lambda: OnboardPlant.from_config(float(p["sample_period_s"]), int(p["max_unpaired"]))
        )
        self.samples = 0
        self.shortfalls = 0
        self.skipped = 0
        self.replies = ReplyCache()
        self.pub_battery = self.publisher(topics.BATTERY)
        self.pub_fuel = self.publisher(topics.FUEL)
        self.subscription(topics.DEMAND, self.on_demand, raw=True)
        self.subscription(topics.TORQUE_SPLIT, self.on_split, raw=True)
        self.diag.set("soc", self.onboard.plant.soc)
        self.diag.refresh.append(self._diag_values)
        self.diag.start_timer(1.0)

    def warm_up(self) -> None:
        """The kernel loaded now (run_node calls this at start-up), not at the first sample."""
        self.onboard.warm()

    def on_demand(self, msg: Any) -> None:
        demand = self.unpack(msg, topics.DEMAND, unpack_demand_sample)
        if demand is None:
            return
        ns, t, v, a, th, quality = demand
        self.saw_stamp(ns)
        if self.duplicate(ns):
            return
        self.emit(self.onboard.add_demand(ns, t, v, a, th, quality))

    def on_split(self, msg: Any) -> None:
        split = self.unpack(msg, topics.TORQUE_SPLIT, unpack_motor_torque)
        if split is not None and not self.duplicate(split[0]):
            self.emit(self.onboard.add_split(*split))

    def duplicate(self, ns: int) -> bool:
        """A sample answered already: its fuel and battery messages again."""
        if self.replies.replay(ns):
            self.diag.count("duplicates")
            return True
        return False

    def emit(self, events: list[PlantEvent]) -> None:
        for e in events:
            if isinstance(e, PlantSample) and not e.simulated:
                self.skipped += 1
                self.diag.set("skipped_samples", self.skipped)
                self.answer(e)
            elif isinstance(e, PlantSample):
                self.samples += 1
                if not e.feasible:
                    self.shortfalls += 1
                    self.diag.set("shortfalls", self.shortfalls)
                    self.diag.set("last_violation", e.violation)
                self.answer(e)
            else:
                self.report(e)

    def answer(self, e: PlantSample) -> None:
        # serialized here (codec): rclpy publishes the bytes as they are
        fuel, battery = pack_fuel_cdr(e), pack_battery_sample_cdr(e)
        for pub, msg in ((self.pub_fuel, fuel), (self.pub_battery, battery)):
            pub.publish(msg)
            self.replies.record(e.stamp_ns, pub, msg)

    def _diag_values(self) -> None:
        # formatted when /diagnostics is published, not per sample
        self.diag.set("soc", f"{self.onboard.plant.soc:.6f}")
        self.diag.set("fuel_kg", f"{self.onboard.plant.fuel_mass:.6f}")
        self.diag.set("samples", self.samples)


def main(argv: list[str] | None = None) -> int:
    return run_node(PlantNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
