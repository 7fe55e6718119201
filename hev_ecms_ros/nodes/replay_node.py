"""replay_node: plays the GNSS topics of a rosbag2 MCAP bag into the graph.

Two modes:
  * timed (default): like ``ros2 bag play --rate R --clock``: sim time runs at R × wall time
    from the first message's log time; each message is published when sim time reaches its
    log time; /clock is published at ``clock_hz`` (wall). When a plant is in the graph (a
    /hev/battery publisher), the replay ends only once the plant reported the last sample, or
    after ``lockstep_timeout_s`` with a warning: a graph lagging behind is not cut off.
  * ``--lockstep``: the GNSS samples (fix + velocity per header stamp, any rate) are grouped
    per model sample by the history node's grid rule, and paced by the ROS-free
    ``core.onboard.pacer.LockstepPacer`` (this node only drives it): /clock is set to each
    sample's stamp, the samples of a group are published, and the next group follows only once
    /hev/battery reported the group's model sample (its grid stamp: the plant's answer). A 1 Hz
    bag on the grid is one sample per group; a 5 Hz bag five. As fast as the graph allows,
    and deterministic.

Route preview: with ``route`` (a GPX or CSV route file) or ``route_preview`` (the bag's own
road, as an offline run of the bag takes it), the replay publishes the road ahead once on the
latched ``/hev/route_preview`` (``bag.replay_input.replay_route_preview``) before it plays; a
route file that cannot be read is refused (exit 2, one line).

The bag is checked when it loads (``bag.replay_input``): a missing GNSS topic or fixes further
apart than the history node bridges are refused (exit 2, one line); duplicate messages,
incomplete samples and out-of-order stamps are dropped/sorted and counted on /diagnostics.
It is then read again as it plays (streamed: the messages of the samples due, not the bag, are
in memory; the index of played stamps is 8 bytes per sample).

Start-up: the replay plays only when its own endpoints matched (``wait_readers``,
``wait_writers``, ``expected_subscribers`` per GNSS topic) and every node of ``ready_nodes``
reported ``ready: true`` on /diagnostics (``hev_ecms_ros.graph``: each of them has matched all
its publishers and subscriptions), after ``start_delay_s``.

Lock-step robustness (the pacer's rules): a group unanswered for ``resend_after_s`` is sent
again, its last sample (every node answers a duplicate stamp with the answer it gave, or
ignores it while it is still working);
the nodes of ``ready_nodes`` publish /diagnostics every second while their executor is free,
so a node whose heartbeat is older than ``heartbeat_timeout_s`` is busy (a β update). A sample
unanswered for ``stall_timeout_s`` while no node was busy is a stall: the replay ends with
exit 1 and names what each node last reported; a busy graph gets ``lockstep_timeout_s``.
When the last sample is answered, the replay waits (at most 3 s) for the final /diagnostics of
every node, so the recording holds their final counters: each node publishes one ~0.1 s after
its input stopped (the idle report, ``runtime.HevNode.report_when_idle``, ``idle: true``); a
report after the answer counts, and so does an idle report stamped at the last sample that came
before it; else the node's next 1 s heartbeat counts.

Foreign graphs: every second the replay lists the nodes of the domain; a second node with the
name of one of ours in our namespace (a second graph) ends the run (exit 3) before or while it
plays; other unknown nodes in our namespace are warned about and counted. ``graph_settle_s``
holds the start until the node list has been watched that long (the launcher sets 3.5 s when
it shares a domain: DDS discovery can take ~3 s to show an existing node). A second graph that
has left again is no longer in the node list, but its data may have reached ours (a latched
message, or one sent while both ran): the recorder reports it on /diagnostics
(``foreign_data``, recorder_node's "Foreign data"), and the run ends on that report too (exit
3), in every state until the replay is done.

Exit codes: 0 done, 1 timed out / stalled, 2 bad parameter or bag, 3 foreign graph.

Run: ``replay_node --bag bags/scenario1 --rate 50`` or ``--lockstep``; every option is also a
ROS parameter (``--ros-args -p bag:=...``), defaults in config/nodes.yaml ``replay_node``.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from typing import Any

from hev_ecms_ros import graph, topics
from hev_ecms_ros.bag.gnss import Sample
from hev_ecms_ros.bag.replay_input import (
    SampleWindow,
    index_replay_bag,
    iter_timeline,
    replay_route_preview,
)
from hev_ecms_ros.codec import header_stamp_ns, pack_clock_cdr, pack_route_preview, stamp_ns
from hev_ecms_ros.core.onboard.pacer import (
    ACK_TOLERANCE_NS,
    Done,
    LockstepPacer,
    PacerTiming,
    Send,
    Stalled,
    make_group_table,
)
from hev_ecms_ros.nodes.entry import trace
from hev_ecms_ros.nodes.params import InvalidParameter, ParamSpec, argv_overrides
from hev_ecms_ros.nodes.pubsub import wait_for_acks
from hev_ecms_ros.nodes.runtime import HevNode, run_node

NAME = "replay_node"
EXIT_FAILED = 1
EXIT_FOREIGN_GRAPH = graph.EXIT_FOREIGN_GRAPH

PARAMS = (
    ParamSpec("bag", "", "rosbag2 directory (metadata.yaml + .mcap) or a bare .mcap file"),
    ParamSpec("rate", 1.0, "timed playback speed factor", lo=0.01, hi=10000.0),
    ParamSpec("lockstep", False, "publish sample k+1 only after /hev/battery reported sample k"),
    ParamSpec("clock_hz", 40.0, "/clock rate of timed playback (wall Hz)", lo=1.0, hi=10000.0),
    ParamSpec(
        "sample_period_s",
        1.0,
        "the graph's sample period: the bag must match it",
        lo=0.001,
        hi=60.0,
    ),
    ParamSpec(
        "expected_subscribers", 0, "wait for this many subscriptions per GNSS topic", lo=0, hi=100
    ),
    ParamSpec("wait_timeout_s", 30.0, "wall time allowed for the start-up wait", lo=0.0, hi=3600.0),
    ParamSpec("ready_nodes", "", "node,...: wait for their ready report on /diagnostics"),
    ParamSpec(
        "lockstep_timeout_s",
        120.0,
        "wall time allowed per lock-step sample while a node is busy (and for the timed "
        "end-of-replay drain)",
        lo=0.01,
        hi=3600.0,
    ),
    ParamSpec(
        "resend_after_s", 1.0, "send an unanswered lock-step sample again after", lo=0.05, hi=600.0
    ),
    ParamSpec(
        "stall_timeout_s",
        5.0,
        "a lock-step sample unanswered this long while no node is busy is a stall",
        lo=0.1,
        hi=3600.0,
    ),
    ParamSpec(
        "heartbeat_timeout_s",
        2.5,
        "a node of ready_nodes silent this long on /diagnostics is busy",
        lo=0.1,
        hi=600.0,
    ),
    ParamSpec(
        "horizon_s",
        0.0,
        "the graph's update period H (0: unknown); an update sample (a β update takes seconds) "
        "is first re-sent after resend_after_s + heartbeat_timeout_s",
        lo=0.0,
        hi=7200.0,
    ),
    ParamSpec(
        "graph_check",
        True,
        "end the run when a second graph joins our namespace or the recorder reports its data",
    ),
    ParamSpec(
        "graph_settle_s", 0.0, "watch the node list this long before playing", lo=0.0, hi=60.0
    ),
    ParamSpec("start_delay_s", 0.2, "wall time between matching and playback", lo=0.0, hi=60.0),
    ParamSpec("route", "", "route file (GPX, CSV) published once on /hev/route_preview"),
    ParamSpec(
        "route_preview", False, "publish the bag's own road on /hev/route_preview (no route)"
    ),
    ParamSpec(
        "trim_period_s",
        60.0,
        "wall-clock period in s at which malloc's free heap pages go back to the kernel "
        "(malloc_trim; the chunks read from the bag as it plays); 0 = never",
        lo=0.0,
        hi=86400.0,
    ),
)


# Wall time the replay waits at the end for one more /diagnostics of every node (s).
FINAL_HEARTBEAT_S = 3.0
GRAPH_CHECK_PERIOD_S = 1.0
# The recorder's node name (its /diagnostics report what it received).
RECORDER_NAME = graph.RECORDER


class ReplayNode(HevNode):
    def __init__(self, argv: list[str], **kwargs: Any) -> None:
        super().__init__(NAME, PARAMS, argv_overrides(argv, PARAMS, NAME), **kwargs)
        p = self.params
        if not p["bag"]:
            raise InvalidParameter("bag: no bag given (--bag DIR or -p bag:=DIR)")
        try:
            self.index = index_replay_bag(p["bag"], float(p["sample_period_s"]))
        except (ValueError, FileNotFoundError) as exc:
            raise InvalidParameter(f"bag: {exc}") from None
        types, self.load = self.index.types, self.index.report
        self.stamps = self.index.stamps  # of the played samples, in order
        # the samples, read from the bag as they are played (bag.replay_input: streamed)
        self.samples = SampleWindow(self.index)
        self.pubs: dict[str, Any] = {t: self.publisher(topics.BY_NAME[t]) for t in types}
        self.trim_heap_every(float(p["trim_period_s"]))
        self.clock_pub = self.publisher(topics.CLOCK)
        # latched: published once, each consumer gets it when it matches
        self.preview_pub = self.publisher(topics.ROUTE_PREVIEW)
        self.preview_sent = False
        if p["route"] or p["route_preview"]:
            try:
                preview = replay_route_preview(
                    p["bag"], p["route"] or None, float(p["sample_period_s"])
                )
            except (ValueError, FileNotFoundError) as exc:
                raise InvalidParameter(f"route: {exc}") from None
            self.preview_pub.publish(pack_route_preview(preview))
            self.preview_sent = True
            self.diag.set("route_preview", f"{preview.source}: {preview.length:.1f} m")
        self.lockstep = bool(p["lockstep"])
        self.ready_nodes = [n.strip() for n in str(p["ready_nodes"]).split(",") if n.strip()]
        # what the other nodes last said on /diagnostics: wall receive time and key/values
        self.heard: dict[str, float] = {}
        self.reports: dict[str, dict[str, str]] = {}
        self.report_stamps: dict[str, int] = {}  # the header stamp (sim time) of each report
        self.status_text: dict[str, str] = {}
        self.subscription(topics.DIAGNOSTICS, self.on_diagnostics)
        # The plant's answers: lock-step pacing, and in timed mode the end-of-replay drain.
        # Raw CDR: only the header stamp is read (no BatteryState built per sample).
        self.battery_sub = self.subscription(topics.BATTERY, self.on_battery, raw=True)
        self.state = "waiting"
        self.t_wait0 = time.monotonic()
        self.t_created = self.t_wait0
        self.acked_stamp = -1  # newest /hev/battery stamp
        self.sent_at = 0.0
        # lock-step: the GNSS samples grouped per model sample (core.onboard.pacer), paced on
        # the monotonic clock; its answers are grid stamps, so the last answer expected is the
        # last group's (also in timed mode: the end-of-replay drain)
        try:
            groups = make_group_table(
                self.stamps,
                float(p["sample_period_s"]),
                float(p["horizon_s"]),
            )
        except ValueError as exc:
            raise InvalidParameter(str(exc)) from None
        n_answers = 0
        last_answer: int | None = None
        for g in groups:
            if g.answer_ns is not None:
                n_answers += 1
                last_answer = g.answer_ns
        self.last_answer_ns = last_answer if last_answer is not None else self.stamps[-1]
        timing = PacerTiming(
            float(p["resend_after_s"]),
            float(p["stall_timeout_s"]),
            float(p["heartbeat_timeout_s"]),
            float(p["lockstep_timeout_s"]),
            watch_nodes=bool(self.ready_nodes),
        )
        self.pacer = LockstepPacer(groups, timing, time.monotonic)
        self.code = 0
        self.published = {t: 0 for t in types}
        self.foreign: set[str] = set()
        self.next_graph_check = 0.0
        self.t_final = 0.0
        self.final_message = ""
        # timed mode: the played messages in (log time, sample index) order, read from the bag
        # as they are due (bag.replay_input.iter_timeline); ``due`` is the next one. A lock-step
        # replay plays the samples themselves.
        self.timeline: Iterator[tuple[int, int, str, bytes]] = (
            iter(()) if self.lockstep else iter_timeline(self.index)
        )
        self.due = next(self.timeline, None)
        d = self.diag
        d.set("bag", p["bag"])
        d.set("samples", len(self.stamps))
        d.set("mode", "lockstep" if self.lockstep else f"rate {p['rate']}")
        d.count("bag_duplicates", self.load.duplicates)
        d.count("bag_incomplete_samples", self.load.incomplete)
        d.count("bag_out_of_order", self.load.out_of_order)
        d.count("resends", 0)
        d.set("model_samples_expected", n_answers)
        text = (
            f"{len(self.stamps)} samples from {p['bag']} "
            f"({'lockstep' if self.lockstep else 'rate ' + str(p['rate'])}): {self.load.describe()}"
        )
        if self.load.repaired:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    # --- the other nodes' reports ----------------------------------------------------------
    def on_diagnostics(self, msg: Any) -> None:
        now = time.monotonic()
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            name = str(st.name)
            if name not in self.ready_nodes:
                continue
            fqn = values.get("node")
            if fqn is not None and fqn != self._fqn(name):
                continue  # another namespace's node of that name (a shared /diagnostics)
            self.heard[name] = now
            self.reports[name] = values
            self.report_stamps[name] = stamp_ns(msg.header.stamp)
            self.status_text[name] = str(st.message)

    def _fqn(self, name: str) -> str:
        ns = self.get_namespace()
        return f"{ns.rstrip('/')}/{name}"

    def _nodes_not_ready(self) -> list[str]:
        out = []
        for n in self.ready_nodes:
            r = self.reports.get(n)
            if r is None:
                out.append(f"{n} (not heard from)")
            elif r.get("ready") != "true":
                out.append(f"{n} (waiting for {r.get('waiting_for', '?')})")
        return out

    def _busy(self, now: float) -> list[str]:
        limit = float(self.params["heartbeat_timeout_s"])
        return [n for n in self.ready_nodes if now - self.heard.get(n, now) > limit]

    def _graph_report(self) -> str:
        parts = []
        for n in self.ready_nodes:
            if n not in self.heard:
                parts.append(f"{n}: never heard")
                continue
            age = time.monotonic() - self.heard[n]
            parts.append(f"{n}: {self.status_text.get(n, '')!r} ({age:.1f} s ago)")
        return "; ".join(parts)

    # --- foreign graphs ---------------------------------------------------------------------
    def _check_graph(self, now: float) -> bool:
        """False (and the run ended) when a second graph is in our namespace."""
        if not bool(self.params["graph_check"]) or now < self.next_graph_check:
            return True
        self.next_graph_check = now + GRAPH_CHECK_PERIOD_S
        ns = self.get_namespace()
        ours = {*self.ready_nodes, self.get_name()}
        seen: dict[str, int] = {}
        for name, node_ns in self.get_node_names_and_namespaces():
            if node_ns == ns and not name.startswith("_"):
                seen[name] = seen.get(name, 0) + 1
        twice = sorted(n for n, c in seen.items() if n in ours and c > 1)
        if twice:
            domain = self._domain()
            self._finish(
                EXIT_FOREIGN_GRAPH,
                f"a second graph is on ROS_DOMAIN_ID {domain} in namespace {ns}: node(s) "
                f"{', '.join(twice)} appear twice; its data would mix with ours",
            )
            return False
        for n in sorted(set(seen) - ours - self.foreign):
            self.foreign.add(n)
            self.diag.count("foreign_nodes")
            self.get_logger().warning(f"a node this graph did not start is in {ns}: {n}")
        return True

    def _foreign_data(self) -> bool:
        """True (and the run ended) when the recorder reported a foreign graph's data."""
        if not bool(self.params["graph_check"]):
            return False
        text = self.reports.get(RECORDER_NAME, {}).get("foreign_data")
        if not text:
            return False
        self._finish(EXIT_FOREIGN_GRAPH, text)
        return True

    def _domain(self) -> str:
        import os

        return os.environ.get("ROS_DOMAIN_ID", "0")

    # --- lock-step ------------------------------------------------------------------------
    def on_battery(self, data: bytes) -> None:
        stamp = header_stamp_ns(data)
        if stamp is None:  # not plain CDR: deserialize
            from rclpy.serialization import deserialize_message

            msg = deserialize_message(data, topics.msg_class(topics.BATTERY.type))
            stamp = stamp_ns(msg.header.stamp)
        self.acked_stamp = max(self.acked_stamp, stamp)
        if self.state == "playing" and self.lockstep:
            self._act(self.pacer.answered(stamp))
        elif self.state == "draining" and self._acked(self.last_answer_ns):
            self._start_closing("timed replay finished, the plant reported the last sample")

    def _acked(self, stamp: int) -> bool:
        # The plant's stamp has passed through float64 seconds (/hev/demand time_s), which at
        # epoch magnitude resolves ~0.24 us: accept an answer within ACK_TOLERANCE_NS.
        return self.acked_stamp >= stamp - ACK_TOLERANCE_NS

    def _act(self, actions: list[Any]) -> None:
        """Carry out what the pacer decided."""
        for a in actions:
            if isinstance(a, Send):
                for i in range(a.first, a.last + 1):
                    self._publish_sample(self.samples[i])
                if a.resend:
                    self.diag.count("resends")
                    self.get_logger().warning(
                        f"sample {a.last} unanswered for "
                        f"{time.monotonic() - self.pacer.sent_at:.1f} s: sent again "
                        f"({a.resend}x)",
                        throttle_duration_sec=1.0,
                    )
            elif isinstance(a, Done):
                self._start_closing("lock-step replay finished")
            elif isinstance(a, Stalled):
                self._stalled(a)

    def _publish_sample(self, sample: Sample) -> None:
        self.clock_pub.publish(pack_clock_cdr(sample.stamp_ns))  # serialized (codec)
        self.saw_stamp(sample.stamp_ns)
        for topic, data, _ in sample.messages:
            self.pubs[topic].publish(data)
            self.published[topic] += 1

    def _stalled(self, a: Stalled) -> None:
        # a second graph in our namespace answers our samples with its own (the stall's usual
        # cause then): look at the node list now, not at the next period
        self.next_graph_check = 0.0
        if not self._check_graph(time.monotonic()):
            return
        g = self.pacer.groups[a.group]
        what = "stalled" if a.reason == "stalled" else "no answer"
        stamp = g.answer_ns if g.answer_ns is not None else self.stamps[g.last]
        self._finish(
            EXIT_FAILED,
            f"lock-step {what}: no /hev/battery for sample {g.last} of {len(self.stamps)} "
            f"(stamp {stamp} ns) after {a.age_s:.1f} s and {a.resends} resend(s); "
            f"nodes: {self._graph_report() or 'none known'}",
        )

    # --- timed ----------------------------------------------------------------------------
    def _timed_step(self) -> float:
        rate = float(self.params["rate"])
        now = time.monotonic()
        sim = self.sim_start + round((now - self.wall_start) * rate * 1e9)
        if now >= self.next_clock:
            self.clock_pub.publish(pack_clock_cdr(sim))
            self.saw_stamp(sim)
            self.next_clock += 1.0 / float(self.params["clock_hz"])
        while self.due is not None and self.due[0] <= sim:
            _, _, topic, data = self.due
            self.pubs[topic].publish(data)
            self.published[topic] += 1
            self.due = next(self.timeline, None)
        if self.due is None:
            self._start_drain()
            return 0.0
        next_msg = self.wall_start + (self.due[0] - self.sim_start) / (rate * 1e9)
        return max(0.0, min(next_msg, self.next_clock) - time.monotonic())

    # --- run loop -------------------------------------------------------------------------
    def _waiting_for(self) -> list[str]:
        out = [f"own {m}" for m in self.readiness_missing()]
        want = int(self.params["expected_subscribers"])
        for t, pub in self.pubs.items():
            if pub.get_subscription_count() < want:
                out.append(f"own {t} {pub.get_subscription_count()}/{want} subscriptions")
        if self.lockstep and self.battery_sub.get_publisher_count() < 1:
            out.append(f"own {topics.BATTERY.relative} 0/1 publishers (the plant)")
        out += self._nodes_not_ready()
        settle = float(self.params["graph_settle_s"])
        if time.monotonic() - self.t_created < settle:
            out.append(f"the node list watched {settle:g} s")
        return out

    def poll(self) -> float:
        now = time.monotonic()
        if self.state not in ("done", "closing") and not self._check_graph(now):
            return 0.0
        if self.state != "done" and self._foreign_data():
            return 0.0
        if self.state == "waiting":
            missing = self._waiting_for()
            if not missing:
                self.get_logger().info(
                    f"graph ready after {now - self.t_wait0:.2f} s (wall); playing in "
                    f"{float(self.params['start_delay_s']):.2f} s"
                )
                self.state = "delay"
                self.t_wait0 = now
                trace("graph_ready")
            elif now - self.t_wait0 > float(self.params["wait_timeout_s"]):
                self._finish(
                    EXIT_FAILED,
                    f"start-up: the graph was not ready after "
                    f"{float(self.params['wait_timeout_s']):g} s, waiting for "
                    f"{'; '.join(missing)}",
                )
            if self.state != "delay":
                return 0.01
        if self.state == "delay":  # (at once when start_delay_s is 0)
            if now - self.t_wait0 >= float(self.params["start_delay_s"]):
                self.state = "playing"
                trace("playing")
                self.wall_start = time.monotonic()
                self.next_clock = self.wall_start
                self.sim_start = self.due[0] if self.due is not None else 0
                self.sent_at = self.wall_start
                if self.lockstep:
                    self._act(self.pacer.start())
            return 0.01
        if self.state == "playing":
            if self.lockstep:
                self._act(self.pacer.tick(bool(self._busy(now))))
                return 0.05
            return self._timed_step()
        if self.state == "draining":
            if self._acked(self.last_answer_ns):
                self._start_closing("timed replay finished, the plant reported the last sample")
            elif now - self.sent_at > float(self.params["lockstep_timeout_s"]):
                self._start_closing(
                    "timed replay finished; WARNING: the plant did not report the last sample "
                    f"within {self.params['lockstep_timeout_s']} s"
                )
            return 0.05
        if self.state == "closing":
            fresh = all(self._final_report(n) for n in self.ready_nodes)
            if fresh or now - self.t_final > FINAL_HEARTBEAT_S:
                self._finish(0, self.final_message)
            return 0.05
        return 0.0

    def _final_report(self, name: str) -> bool:
        """Node ``name``'s last report holds its final counters: it came after the last sample
        was answered, or it is an idle report (``idle: true``: no input for the idle time,
        runtime.HevNode.report_when_idle) stamped at the last sample or later. (At an update
        sample the history node's input ends long before the answer: its idle report then
        comes before it, and waiting for a later report meant its next 1 s heartbeat.)"""
        if self.heard.get(name, 0.0) > self.t_final:
            return True
        report = self.reports.get(name, {})
        last = self.last_answer_ns
        stamp = self.report_stamps.get(name, -1)
        return report.get("idle") == "true" and stamp >= last - ACK_TOLERANCE_NS

    def _start_drain(self) -> None:
        """Timed mode, all published: with a plant in the graph, wait until it has answered the
        last sample (a graph lagging behind after a slow beta update is not cut off)."""
        if self.battery_sub.get_publisher_count() == 0:
            self._start_closing("timed replay finished")
            return
        self.state = "draining"
        self.sent_at = time.monotonic()

    def _start_closing(self, message: str) -> None:
        """Every sample answered: wait for one more /diagnostics of every node (final counters)."""
        self.state = "closing"
        self.final_message = message
        self.t_final = time.monotonic()
        trace("last_answered")

    def _recorded(self, topic: str, pub: Any) -> bool:
        """Every message published on ``topic`` is in the recorder's last report, and the
        topic has no reader beyond the ones the handshake expects (``wait_readers``)."""
        expected = dict(self.wait_readers).get(topics.BY_NAME[topic].relative)
        report = self.reports.get(RECORDER_NAME)
        if expected is None or report is None or pub.get_subscription_count() > expected:
            return False
        counts: dict[str, str] = {}
        for item in report.get("received", "").split(","):
            name, _, n = item.rpartition(":")
            counts[name] = n
        n = counts.get(self.resolve_topic_name(topics.BY_NAME[topic].relative), "")
        return n.isdigit() and int(n) >= self.published[topic]

    def _finish(self, code: int, message: str) -> None:
        if self.state == "done":
            return
        # Reliable delivery of all published. A reliable writer learns of the acks only at its
        # next heartbeat (Fast DDS: up to 3 s, ros2/rmw_fastrtps#844): a topic whose readers
        # are the graph's and whose every message the recorder reported received (its
        # /diagnostics ``received``) needs no wait.
        pending = [pub for t, pub in self.pubs.items() if not self._recorded(t, pub)]
        if self.preview_sent:
            pending.append(self.preview_pub)
        wait_for_acks(pending, 2.0)
        self.state = "done"
        trace("done")
        self.code = code
        d = self.diag
        d.set("published", sum(self.published.values()))
        d.set("max_answer_s", f"{self.pacer.max_answer_s:.3f}")
        d.publish(d.OK if code == 0 else d.ERROR, message)
        text = f"{message}: published {self.published}, resends {self.pacer.resends}"
        if code == 0:
            self.get_logger().info(text)
        else:
            self.get_logger().error(text)

    def finished(self) -> bool:
        return self.state == "done"

    def exit_code(self) -> int:
        return self.code


def main(argv: list[str] | None = None) -> int:
    return run_node(ReplayNode, argv)


if __name__ == "__main__":
    sys.exit(main())
