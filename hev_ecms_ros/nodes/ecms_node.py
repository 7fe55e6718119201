"""ecms_node: predictive ECMS. Prediction + SoC -> β̂ per update; SoC + speed -> β per sample
(SoC feedback); demand + β -> torque split.

Subscribes ``/hev/demand``, ``/hev/predicted_cycle``, ``/hev/fuel`` and ``/hev/route_preview``
(latched: the road ahead, read by a strategy that plans over it); publishes, per demand
sample, ``/hev/torque_split`` (JointState, names ``[engine, motor]``: ``effort`` torque N·m,
``velocity`` speed rad/s at the gearbox input, stamped with the demand sample's time; first, so
that the plant, which waits for it, gets it first), then ``/hev/beta`` (Float64,
transient-local: the β that sample's split used) and ``/hev/gear`` (the sample's gear,
``time_s,gear``): the i-th β belongs to the i-th split. β̂ of each update
(and the update's index and drive time, validity, reason, compute time) goes to
``/diagnostics``, one status published at each update (a kept β̂ included: what a recording
counts as the run's β updates, ``recording.read_recording``). The update law is
the ``strategy`` parameter (``core.onboard.ONBOARD_STRATEGIES``, default ``predictive``).

The core step ``core.onboard.EmsSequencer`` makes the per-sample calls of the offline run
(``OnboardEms``), in the same order and deterministically. Per demand sample k:

1. it waits for the SoC after sample k−1: the float64 ``soc`` of the ``/hev/fuel`` message of
   sample k−1 (for k = 0 the initial SoC of config/scenario.yaml). The SoC is the plant's;
2. at an update (drive time k·dt a multiple of H, drive time counted from the first demand)
   it waits for the prediction of that update (the ``/hev/predicted_cycle`` whose first sample
   is at drive time k·dt), then updates β̂ with the predictor's verdict carried on the
   message and the config/ecms.yaml ``predictive`` settings. With ``wait_for_prediction``
   false (``hev-ecms launch --live``) the update sample is split at once with the previous
   β̂, and β̂ of that update (from the same SoC) applies from the next sample on. An update
   whose history cannot fill a window yet (the prior + the samples split so far, e.g. H > 900 s
   before 2H s are held: the history node publishes none) waits for nothing: β̂ is kept, as
   offline;
3. it computes β of the sample (``predictive``: β̂ + k_p (SoC_ref − SoC), config/ecms.yaml
   ``feedback``) and splits the sample (eq. 24) with it; the node publishes β and the split.

A strategy that plans over a route preview (``lookahead``) splits nothing before the preview
arrived; at an update it plans on the prediction's speed from the demand's ``distance_m``.

Demands that cannot be processed yet are buffered, so the split never uses a β or SoC that
depends on message arrival order. A demand the step rejects (its buffer full, no distance for
a preview law) is not split, but its sample is counted in the step's history as the history
node counts it, so both agree on which updates have a window (``EmsSequencer._hold``).
A demand flagged ``SKIPPED`` (``core.onboard.Quality``: the
history node had nothing usable) is not split (the step's rule, ``EmsSequencer.add_demand``);
the plant acknowledges it. A demand whose stamp
was split already (the replay re-sent the sample) is answered with the same split again; one
still waiting is ignored.
"""

from __future__ import annotations

from typing import Any

from hev_ecms_ros import topics
from hev_ecms_ros.codec import (
    pack_float64_cdr,
    pack_gear_cdr,
    pack_torque_split_cdr,
    unpack_demand_travelled,
    unpack_fuel,
    unpack_prediction,
    unpack_route_preview,
)
from hev_ecms_ros.core.onboard import (
    ONBOARD_STRATEGIES,
    BetaUpdated,
    EmsEvent,
    EmsSequencer,
    Skipped,
    Split,
)
from hev_ecms_ros.nodes.params import ParamSpec, argv_overrides
from hev_ecms_ros.nodes.replies import ReplyCache
from hev_ecms_ros.nodes.runtime import HevNode, run_node, step_from_config

NAME = "ecms_node"

PARAMS = (
    ParamSpec("horizon_s", 900.0, "prediction horizon H in s (β update period)", lo=1.0, hi=7200.0),
    ParamSpec("sample_period_s", 1.0, "demand sample period in s", lo=0.001, hi=60.0),
    ParamSpec(
        "strategy",
        "predictive",
        "update law, one of " + ", ".join(ONBOARD_STRATEGIES) + " (core.onboard.ems)",
        choices=ONBOARD_STRATEGIES,
    ),
    ParamSpec("predictive", True, "update beta_hat from predictions (false: keep the initial)"),
    ParamSpec("max_buffered", 100000, "demand samples buffered while waiting", lo=1, hi=10000000),
    ParamSpec(
        "wait_for_prediction",
        True,
        "an update sample waits for its prediction (false, live: split at once, the new "
        "beta_hat applies from the next sample)",
    ),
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
                str(p["strategy"]),
                bool(p["wait_for_prediction"]),
            )
        )
        self.samples = 0
        self.updates = 0
        self.shortfalls = 0
        self.replies = ReplyCache()
        self.last_demand_ns: int | None = None
        self.pub_beta = self.publisher(topics.BETA)
        self.pub_split = self.publisher(topics.TORQUE_SPLIT)
        self.pub_gear = self.publisher(topics.GEAR)
        self.subscription(topics.DEMAND, self.on_demand, raw=True)
        self.subscription(topics.PREDICTED_CYCLE, self.on_prediction)
        self.subscription(topics.FUEL, self.on_plant_state, raw=True)
        self.subscription(topics.ROUTE_PREVIEW, self.on_preview)
        self.last_beta = self.onboard.ems.beta
        self.diag.refresh.append(self._diag_values)
        self.diag.start_timer(1.0)

    def warm_up(self) -> None:
        """The kernels loaded now (run_node calls this at start-up), not at the first sample."""
        self.onboard.warm()

    def on_demand(self, msg: Any) -> None:
        demand = self.unpack(msg, topics.DEMAND, unpack_demand_travelled)
        if demand is None:
            return
        ns, t, v, a, th, quality, distance = demand
        self.saw_stamp(ns)
        if self.replies.replay(ns):
            self.diag.count("duplicates")
            return
        if self.last_demand_ns is not None and ns <= self.last_demand_ns:
            self.diag.count("duplicates")  # still waiting for its SoC or prediction
            return
        self.last_demand_ns = ns
        self.emit(self.onboard.add_demand(ns, t, v, a, th, distance, quality))

    def on_prediction(self, msg: Any) -> None:
        prediction = self.unpack(msg, topics.PREDICTED_CYCLE, unpack_prediction)
        if prediction is not None:
            self.emit(self.onboard.add_prediction(*prediction))

    def on_preview(self, msg: Any) -> None:
        preview = self.unpack(msg, topics.ROUTE_PREVIEW, unpack_route_preview)
        if preview is not None:
            self.diag.set("route_preview_m", preview.length)
            self.emit(self.onboard.add_preview(preview))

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
                # serialized here (codec): rclpy publishes the bytes as they are; the split
                # first (the plant waits for it)
                msg = pack_torque_split_cdr(e.split)
                self.pub_split.publish(msg)
                beta = pack_float64_cdr(e.beta)
                self.pub_beta.publish(beta)
                self.last_beta = e.beta
                gear = pack_gear_cdr(e.split)
                self.pub_gear.publish(gear)
                # a re-sent sample gets all three again, in the same order (a recording pairs
                # the i-th beta with the i-th split, then keeps one per stamp)
                for pub, m in ((self.pub_split, msg), (self.pub_beta, beta), (self.pub_gear, gear)):
                    self.replies.record(e.split.stamp_ns, pub, m)
                self.samples += 1
            elif isinstance(e, BetaUpdated):
                self.report_update(e)
            elif isinstance(e, Skipped):
                self.diag.count("skipped_samples")
            else:
                self.report(e)

    def _diag_values(self) -> None:
        # formatted when /diagnostics is published, not per sample
        self.diag.set("beta", self.last_beta)

    def report_update(self, e: BetaUpdated) -> None:
        up = e.result
        self.updates += 1
        d = self.diag
        d.record_time(e.compute_s)
        d.set("beta_hat", up.beta_hat)
        d.set("beta_after_update", up.beta)
        d.set("beta_updates", self.updates)
        d.set("update_index", e.update)
        # the update's drive time (k·H): the recording's list of updates (recording.py)
        schedule = self.onboard.schedule
        d.set("update_time_s", schedule.update_sample(e.update) * schedule.dt)
        d.set("soc_at_update", e.soc)
        d.set("prediction_valid", e.valid)
        d.set("prediction_tries", e.tries)
        d.set("update_note", up.reason or "ok")
        d.set("applied_from", "next sample" if e.late else "update sample")
        if up.used_prediction:
            d.status(d.OK, f"beta_hat {up.beta_hat:.5f} from prediction {e.update}")
        else:
            d.fallback(f"previous beta kept at update {e.update}: {up.reason}")
        d.publish()


def main(argv: list[str] | None = None) -> int:
    return run_node(EcmsNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
