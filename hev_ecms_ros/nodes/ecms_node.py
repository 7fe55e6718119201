"""ecms_node: predictive ECMS. Prediction + SoC -> β (eq. 25); demand + β -> torque split.

Subscribes ``/hev/demand``, ``/hev/predicted_cycle`` and ``/hev/fuel``; publishes
``/hev/beta`` (Float64, transient-local) and ``/hev/torque_split`` (JointState, names
``[engine, motor]``: ``effort`` torque N·m, ``velocity`` speed rad/s, ``position`` the gear of
both (gearbox input), stamped with the demand sample's time).

The core step ``core.onboard.EmsSequencer`` makes the per-sample calls of the offline run
(``OnboardEms``), in the same order and deterministically. Per demand sample k:

1. it waits for the SoC after sample k−1: the float64 ``soc`` of the ``/hev/fuel`` message of
   sample k−1 (for k = 0 the initial SoC of config/scenario.yaml). The SoC is the plant's;
2. at an update (drive time k·dt a multiple of H, drive time counted from the first demand)
   it waits for the prediction of that update (the ``/hev/predicted_cycle`` whose first sample
   is at drive time k·dt), then updates β (eq. 25) with the predictor's verdict carried on the
   message and the config/ecms.yaml ``predictive`` settings; the node publishes β;
3. it splits the sample (eq. 24) with that β; the node publishes the split.

Demands that cannot be processed yet are buffered, so the split never uses a β or SoC that
depends on message arrival order. A demand flagged ``SKIPPED`` (``core.onboard.Quality``: the
history node had nothing usable) is not split; the plant acknowledges it. A demand whose stamp
was split already (the replay re-sent the sample) is answered with the same split again; one
still waiting is ignored.
"""

from __future__ import annotations

from typing import Any

from hev_ecms_ros import topics
from hev_ecms_ros.codec import (
    pack_torque_split,
    unpack_demand_sample,
    unpack_fuel,
    unpack_prediction,
)
from hev_ecms_ros.core.onboard import BetaUpdated, EmsEvent, EmsSequencer, Quality, Split
from hev_ecms_ros.nodes.params import ParamSpec, argv_overrides
from hev_ecms_ros.nodes.replies import ReplyCache
from hev_ecms_ros.nodes.runtime import HevNode, run_node, step_from_config

NAME = "ecms_node"

PARAMS = (
    ParamSpec("horizon_s", 900.0, "prediction horizon H in s (β update period)", lo=1.0, hi=7200.0),
    ParamSpec("sample_period_s", 1.0, "demand sample period in s", lo=0.001, hi=60.0),
    ParamSpec("predictive", True, "update β from predictions (false: keep the initial β)"),
    ParamSpec("max_buffered", 100000, "demand samples buffered while waiting", lo=1, hi=10000000),
)


class EcmsNode(HevNode):
    def __init__(self, argv: list[str], **kwargs: Any) -> None:
        super().__init__(NAME, PARAMS, argv_overrides(argv, PARAMS, NAME), **kwargs)
        p = self.params
        self.onboard = step_from_config(
            lambda: EmsSequencer.from_config(
                float(p["horizon_s"]),
                float(p["sample_period_s"]),
                bool(p["predictive"]),
                int(p["max_buffered"]),
            )
        )
        self.samples = 0
        self.updates = 0
        self.shortfalls = 0
        self.replies = ReplyCache()
        self.last_demand_ns: int | None = None
        self.pub_beta = self.publisher(topics.BETA)
        self.pub_split = self.publisher(topics.TORQUE_SPLIT)
        self.subscription(topics.DEMAND, self.on_demand)
        self.subscription(topics.PREDICTED_CYCLE, self.on_prediction)
        self.subscription(topics.FUEL, self.on_plant_state)
        self.diag.set("beta", self.onboard.ems.beta)
        self.diag.start_timer(1.0)

    def on_demand(self, msg: Any) -> None:
        demand = self.unpack(msg, topics.DEMAND, unpack_demand_sample)
        if demand is None:
            return
        ns, t, v, a, th, quality = demand
        if self.replies.replay(ns):
            self.diag.count("duplicates")
            return
        if self.last_demand_ns is not None and ns <= self.last_demand_ns:
            self.diag.count("duplicates")  # still waiting for its SoC or prediction
            return
        self.last_demand_ns = ns
        if quality & Quality.SKIPPED:
            self.diag.count("skipped_samples")
            return
        self.emit(self.onboard.add_demand(ns, t, v, a, th))

    def on_prediction(self, msg: Any) -> None:
        prediction = self.unpack(msg, topics.PREDICTED_CYCLE, unpack_prediction)
        if prediction is not None:
            self.emit(self.onboard.add_prediction(*prediction))

    def on_plant_state(self, msg: Any) -> None:
        state = self.unpack(msg, topics.FUEL, unpack_fuel)
        if state is not None:
            self.emit(self.onboard.add_soc(*state))

    def emit(self, events: list[EmsEvent]) -> None:
        for e in events:
            if isinstance(e, Split):
                if not e.feasible:
                    self.shortfalls += 1
                    self.diag.set("shortfalls", self.shortfalls)
                msg = pack_torque_split(e.split)
                self.pub_split.publish(msg)
                self.replies.record(e.split.stamp_ns, self.pub_split, msg)
                self.samples += 1
            elif isinstance(e, BetaUpdated):
                self.publish_beta(e)
            else:
                self.report(e)

    def publish_beta(self, e: BetaUpdated) -> None:
        up, beta = e.result, float(e.result.beta)
        self.updates += 1
        self.pub_beta.publish(topics.msg_class(topics.BETA.type)(data=beta))
        d = self.diag
        d.record_time(e.compute_s)
        d.set("beta", beta)
        d.set("beta_hat", up.beta_hat)
        d.set("beta_updates", self.updates)
        d.set("update_index", e.update)
        d.set("soc_at_update", e.soc)
        d.set("prediction_valid", e.valid)
        d.set("prediction_tries", e.tries)
        d.set("update_note", up.reason or "ok")
        if up.used_prediction:
            d.status(d.OK, f"beta {beta:.5f} from prediction {e.update}")
        else:
            d.fallback(f"previous beta kept at update {e.update}: {up.reason}")
        d.publish()


def main(argv: list[str] | None = None) -> int:
    return run_node(EcmsNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
