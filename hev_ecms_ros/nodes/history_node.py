"""history_node: GNSS fix + velocity -> per-sample demand and the driving-history windows.

Subscribes ``/gnss/fix`` (NavSatFix: altitude, status) and ``/gnss/vel`` (TwistStamped, ENU
velocity). The core step ``core.onboard.GnssHistory`` pairs them by header stamp (a fix with the
velocity nearest its stamp within ``pair_tolerance_s``; the pair takes the fix's stamp), puts the
fixes of any rate (1-10 Hz receivers and faster, clock-stamped with jitter) onto the model grid of
``sample_period_s`` (``FixGrid``: the first fix within half the receiver's period of each grid time,
else the nearest within half a model period; the others are no model sample) and, per model sample,
derives the demand with ``GnssDemand`` (speed: the norm of the ENU velocity, ``speed_mode: norm``,
or its horizontal part; slope by the grade rule of ``core.cycles.grade``; acceleration the backward
difference: the rules the offline bag reader ``bag.gnss.cycle_from_gnss_bag`` uses too). This node
publishes what the step hands out, in that order:

* at every update (every H s of drive time; drive time = stamp − the first sample's stamp),
  before the update sample: the window of the last ``history_factor``·H s (config/ecms.yaml
  ``predictive``) on ``/hev/history`` (transient-local). Its time column is drive time: the
  window of update j covers ``[j·H − 2H, j·H)``, the prior (``scenario.prior_history``) in
  front with negative times; the predictor derives the update from it. The layout's metadata
  ``origin_ns=<n>`` is the stamp of drive time 0 (``codec.pack_cycle``), so a viewer places
  every row on the clock of the stamps without having seen the first sample;
* the sample's demand on ``/hev/demand`` ``[time_s (stamp), speed_mps, accel_mps2, slope_rad,
  quality, distance_m]`` (``distance_m``: travelled since the first sample, added per simulated
  sample by the rule of the offline run, ``cycles.distance_step``; where a route preview
  places the vehicle).

Every paired GNSS sample gets a demand, so the lock-step replay never waits for a sample the
node could not use: the step (``core.onboard.quality``) holds, interpolates or skips and flags
it in the demand's ``quality`` column; each repair is counted under its case on ``/diagnostics``
and logged. A GNSS message whose stamp the node has answered already (the replay re-sends an
unanswered sample) is answered with the same demand(s) again. Unpaired and stale messages and a
missing window go to ``/diagnostics``, and so does a GNSS message that cannot be read (the
fields are read from the serialized message, ``codec.read_nav_sat_fix`` / ``read_twist_stamped``).
The GNSS subscriptions accept best-effort publishers (sensor-data QoS, what GNSS drivers use).
"""

from __future__ import annotations

from typing import Any

from hev_ecms_ros import topics
from hev_ecms_ros.codec import (
    pack_cycle,
    pack_demand_cdr,
    unpack_fix,
    unpack_fix_position,
    unpack_velocity,
)
from hev_ecms_ros.core.onboard import (
    DemandSample,
    GnssHistory,
    HistoryEvent,
    Quality,
    Repaired,
    Window,
)
from hev_ecms_ros.nodes.params import ParamSpec, argv_overrides
from hev_ecms_ros.nodes.replies import ReplyCache
from hev_ecms_ros.nodes.runtime import HevNode, run_node, step_from_config

NAME = "history_node"

PARAMS = (
    ParamSpec("horizon_s", 900.0, "prediction horizon H in s (update period)", lo=1.0, hi=7200.0),
    ParamSpec(
        "sample_period_s", 1.0, "model sample period in s (GNSS of any rate)", lo=0.001, hi=60.0
    ),
    ParamSpec(
        "speed_mode",
        "norm",
        "speed from the ENU velocity: norm (3-D, along the road) or horizontal",
        choices=("norm", "horizontal"),
    ),
    ParamSpec("max_unpaired", 1000, "unpaired GNSS messages kept while waiting", lo=1, hi=100000),
    ParamSpec(
        "pair_tolerance_s",
        0.05,
        "a fix and a velocity stamped at most this far apart are one epoch (drivers stamp "
        "each NMEA sentence when read)",
        lo=0.0,
        hi=30.0,
    ),
)


class HistoryNode(HevNode):
    def __init__(self, argv: list[str], **kwargs: Any) -> None:
        super().__init__(NAME, PARAMS, argv_overrides(argv, PARAMS, NAME), **kwargs)
        p = self.params
        self.onboard = step_from_config(
            lambda: GnssHistory.from_config(
                float(p["horizon_s"]),
                float(p["sample_period_s"]),
                p["speed_mode"],
                int(p["max_unpaired"]),
                pair_tolerance_s=float(p["pair_tolerance_s"]),
            )
        )
        self.samples = 0
        self.windows = 0
        self.replies = ReplyCache()
        self.pub_demand = self.publisher(topics.DEMAND)
        self.pub_history = self.publisher(topics.HISTORY)
        # sensor QoS (best-effort publishers accepted, as HevNode.sensor_subscription), raw: the
        # fields are read from the CDR (HevNode.unpack), no message objects built per sample
        for topic, callback in ((topics.GNSS_FIX, self.on_fix), (topics.GNSS_VEL, self.on_vel)):
            self.subscription(topic, callback, raw=True, qos=topics.sensor_qos(topic))
        lim = self.onboard.limits
        d = self.diag
        d.set("horizon_s", self.onboard.schedule.horizon_s)
        d.set("window_s", self.onboard.history.window_s)
        d.set(
            "limits",
            f"speed <= {lim.max_speed:.2f} m/s, |accel| <= {lim.max_accel:.2f} m/s2, "
            f"grade <= {lim.max_grade:.4f} rad, gaps bridged <= {lim.max_gap_s:g} s",
        )
        d.count("duplicates", 0)
        d.count("before_ready", 0)
        d.start_timer(1.0)

    def early(self) -> bool:
        """In a live run (``wall_clock``), a GNSS message before the node is ready (a driver
        publishes from before the graph is up): dropped and counted, as its demand would reach
        no consumer yet. (The replay plays only once every node is ready.)"""
        if self.ready or not self.params["wall_clock"]:
            return False
        self.diag.count("before_ready")
        return True

    def on_fix(self, msg: Any) -> None:
        if self.early():
            return
        fix = self.unpack(msg, topics.GNSS_FIX, _unpack_fix)
        if fix is None:
            return
        ns, altitude, status, position = fix
        self.saw_stamp(ns)
        if not self.duplicate(ns):
            self.emit(ns, self.onboard.add_fix(ns, altitude, status, *position))

    def on_vel(self, msg: Any) -> None:
        if self.early():
            return
        vel = self.unpack(msg, topics.GNSS_VEL, unpack_velocity)
        if vel is None:
            return
        ns, velocity = vel
        self.saw_stamp(ns)
        if not self.duplicate(ns):
            self.emit(ns, self.onboard.add_velocity(ns, velocity))

    def duplicate(self, ns: int) -> bool:
        """A sample answered already (the replay re-sent it): the same demand(s) again."""
        if self.replies.replay(ns):
            self.diag.count("duplicates")
            return True
        return False

    def emit(self, ns: int, events: list[HistoryEvent]) -> None:
        """Publish what the message stamped ``ns`` released (the answer to that sample)."""
        for e in events:
            if isinstance(e, DemandSample):
                msg = pack_demand_cdr(e)  # serialized here: rclpy publishes the bytes
                self.pub_demand.publish(msg)
                self.replies.record(ns, self.pub_demand, msg)
                if not e.quality & Quality.SKIPPED:
                    self.samples += 1
            elif isinstance(e, Repaired):
                self.diag.note(e.kind, e.reason, e.seconds)
            elif isinstance(e, Window):
                self.pub_history.publish(pack_cycle(e.cycle, e.origin_ns))
                self.windows += 1
                self.diag.set("windows_published", self.windows)
                self.diag.set("samples", self.samples)
                self.diag.publish()
            else:
                self.report(e)


def _unpack_fix(msg: Any) -> tuple[int, float, int, tuple[float, float]]:
    """(stamp ns, altitude m, status, (latitude, longitude)) of a NavSatFix."""
    return (*unpack_fix(msg), unpack_fix_position(msg))


def main(argv: list[str] | None = None) -> int:
    return run_node(HistoryNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
