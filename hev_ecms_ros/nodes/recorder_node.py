"""recorder_node: records the graph's topics as raw CDR into a rosbag2 directory.

Subscribes (``raw=True``) to every topic in ``topics.ALL_TOPICS`` (or the comma-separated
``topics`` parameter) by its relative name and writes each message into ``output`` under the
resolved name (namespace and remaps applied, as ``ros2 bag record`` stores it; metadata.yaml
version 9 + ``<name>_0.mcap``, and ``<name>_1.mcap``, … when split by ``max_bag_size`` /
``max_bag_duration`` as ``ros2 bag record --max-bag-size / --max-bag-duration`` split; see
hev_ecms_ros.bag.writer). Log time = receive time, publish
time = the publisher's source time (both system clock, as ``ros2 bag record`` stores them).
The messages are taken in batches, every ``take_period_s`` (0.01 s) of wall time, and written
in the order they arrived (HevNode.detach): the subscriptions are not dispatched by the
executor, so an arriving message wakes only the middleware's receive thread, which also stamps
its receive time. ``take_period_s: 0`` takes each one in its own executor callback instead.
With ``sim_time_log`` (``--sim-time-log``) the log time is the sim time the message belongs to
instead (hev_ecms_ros.nodes.sim_log_time), so a lock-step recording shows the driving timeline in
Foxglove; publish time stays the source time. Messages that arrive before the first sim time
(a node's diagnostics before /clock) are written at it; if none ever comes, at receipt.

QoS. The graph's own topics are subscribed with their QoS from hev_ecms_ros.topics (reliable;
transient-local when latched). The topics that publishers outside the graph may offer
best-effort (:data:`ADAPTIVE_TOPICS`: ``/clock``, which ``ros2 bag play --clock`` publishes
with rclcpp's ClockQoS, best-effort keep-last 1; the GNSS topics, which drivers publish with
``qos_profile_sensor_data``) are subscribed once a publisher shows up in the graph, as
``ros2 bag record`` does: reliable when every publisher offers reliable (a best-effort reader
gets no resend of a sample sent before it matched), best-effort as soon as one publisher
offers best-effort (a reliable subscription never matches it). A topic's channel is written at
its first message, with the QoS its publishers offer (from the graph), so
``offered_qos_profiles`` in the bag is what was offered; topics that got no message are added
at close (with the QoS in topics.py when no publisher was seen).

Crash safety. The MCAP header is written at start; every ``flush_period_s`` of wall time the
chunk in progress is written out and the file flushed (hev_ecms_ros.bag.writer), so a SIGKILL
loses at most the messages of the last period (docs/reliability.md has the measured loss); in
a split bag every file but the last is complete. The unfinished file is readable by
hev_ecms_ros.bag.reader and ``hev-ecms bag-info``; ``hev-ecms bag-repair`` completes it. On
SIGINT/SIGTERM the node keeps taking messages until none arrived for 0.3 s (at most about
DRAIN_MAX_S while the graph keeps publishing), then closes the bag (MCAP summary +
metadata.yaml): nothing that reached the process before the stop is lost.

Foreign data. Each topic whose producer this graph started (the handshake's ``wait_writers``)
has one publisher in the graph; every message taken in a batch carries its publisher's GID
(pubsub.SerializedTake), and a second publisher on such a topic (hev_ecms_ros.graph.
PublisherTally: a foreign graph on the same domain and namespace, also one that has left
already) is logged as one error line naming the topic, the time and the rule, reported on
/diagnostics (``foreign_data``; the replay ends the run on it, exit 3) and makes the
recorder's own exit code 3. The message is recorded (which of the two publishers is foreign
cannot be told). ``take_period_s: 0`` (rclpy's executor takes, no GID) has no such check.

Memory. Every ``trim_period_s`` (60 s) of wall time the free pages of malloc's heaps go back to
the kernel (glibc ``malloc_trim``): over a long recording the recorder's live data stays flat
while the heap's free space grows (the chunk buffers of every flush, the take batches, the
middleware's receive threads), and that free space stayed resident (docs/reliability.md,
"Soak"). Its time per call is on /diagnostics (``heap_trim_max_ms``).

Run: ``recorder_node --output run1`` (or ``--ros-args -p output:=run1``).
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Any

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hev_ecms_ros import graph, topics
from hev_ecms_ros.bag.typesupport import qos_dict_from_profile, qos_for_topic
from hev_ecms_ros.bag.writer import BagWriter
from hev_ecms_ros.nodes.params import (
    InvalidParameter,
    ParamSpec,
    argv_overrides,
    parse_graph_topics,
)
from hev_ecms_ros.nodes.pubsub import create_subscription
from hev_ecms_ros.nodes.runtime import HevNode, run_node
from hev_ecms_ros.nodes.sim_log_time import SimLogTime

NAME = "recorder_node"

PARAMS = (
    ParamSpec(
        "output",
        "",
        "rosbag2 directory to create (must not exist); '' = rosbag2_<time>",
        read_only=True,
    ),
    ParamSpec(
        "storage_name", "", "stem of the .mcap file; '' = the directory name", read_only=True
    ),
    ParamSpec(
        "topics",
        "",
        "comma-separated topics to record; '' = every topic in topics.py",
        read_only=True,
    ),
    ParamSpec(
        "flush_period_s",
        0.25,
        "wall-clock period of the MCAP flush in s: a SIGKILL loses at most about this much",
        lo=0.01,
        hi=3600.0,
        read_only=True,
    ),
    ParamSpec(
        "take_period_s",
        0.01,
        "wall-clock period in s at which every queued message is taken and written, in order "
        "of arrival; 0 = one executor callback per message as it arrives",
        lo=0.0,
        hi=1.0,
        read_only=True,
    ),
    ParamSpec(
        "max_bag_size",
        0,
        "split the bag when its file reaches this many bytes (ros2 bag record --max-bag-size); "
        "0 = no split by size",
        lo=0,
        read_only=True,
    ),
    ParamSpec(
        "max_bag_duration",
        0.0,
        "split the bag when a file spans more than this many s of log time (ros2 bag record "
        "--max-bag-duration); 0 = no split by duration",
        lo=0.0,
        read_only=True,
    ),
    ParamSpec(
        "trim_period_s",
        60.0,
        "wall-clock period in s at which malloc's free heap pages go back to the kernel "
        "(malloc_trim); 0 = never",
        lo=0.0,
        hi=86400.0,
        read_only=True,
    ),
    ParamSpec(
        "sim_time_log",
        False,
        "log time = sim time of the message (header stamp / time_s / newest seen), not receipt",
        read_only=True,
    ),
)

# Topics whose publishers may be best-effort (see the module docstring).
ADAPTIVE_TOPICS: tuple[str, ...] = (topics.CLOCK.name, topics.GNSS_FIX.name, topics.GNSS_VEL.name)
# Wall-clock period of the check for publishers on the adaptive topics, s.
DISCOVERY_PERIOD_S = 0.1
# The node takes what is still queued at a stop before it closes the bag (run_node's
# drain_on_shutdown; the container's too).
DRAIN_ON_SHUTDOWN = True
# Longest drain after SIGINT/SIGTERM while messages keep arriving, s (messages_received).
DRAIN_MAX_S = 2.0


class RecorderNode(HevNode):
    # Sim time (the stamp of its /diagnostics) from the /clock messages it records
    # (HevNode.saw_stamp), not from rclpy's time source, whose own /clock subscription would
    # take every /clock message a second time; only when /clock is not recorded does the time
    # source provide it (use_sim_time on, unless the user set it).
    USES_SIM_TIME = False

    def __init__(self, argv: list[str], **kwargs: Any) -> None:
        super().__init__(NAME, PARAMS, argv_overrides(argv, PARAMS, NAME), **kwargs)
        p = self.params
        self.selected: list[topics.Topic] = parse_graph_topics(str(p["topics"]))
        # Batched takes (see poll): a message arriving then wakes only the middleware's receive
        # thread, not this one as well (~9 messages per sample in a lock-step run, each woke it)
        self.take_period_s = float(p["take_period_s"])
        if topics.CLOCK not in self.selected and "use_sim_time" not in self._parameter_overrides:
            self.set_parameters([Parameter("use_sim_time", value=True)])
        out = str(p["output"]) or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
        if Path(out).exists():
            raise InvalidParameter(f"output: {out} already exists")
        self.writer = BagWriter(
            out,
            storage_name=str(p["storage_name"]) or None,
            max_bag_size=int(p["max_bag_size"]),
            max_bag_duration_s=float(p["max_bag_duration"]),
        )
        # topics.py name -> the resolved name (what is recorded)
        self.resolved = {t.name: self.resolve_topic_name(t.relative) for t in self.selected}
        self.received: dict[str, int] = {self.resolved[t.name]: 0 for t in self.selected}
        # (resolved topic, cdr, receive time, source time) of each message
        self.sim_time: SimLogTime[tuple[str, bytes, int, int]] | None = (
            SimLogTime() if bool(p["sim_time_log"]) else None
        )
        self._n_received = 0
        # the topics this graph publishes once (graph.PRODUCER, producer started): by GID
        self.tally = graph.PublisherTally(
            {
                self.resolve_topic_name(t): graph.PRODUCER[t]
                for t, _ in self.wait_writers
                if t in graph.PRODUCER
            }
        )
        self.foreign: graph.ForeignData | None = None
        # the writer's lock: a message is written, the file flushed or the recording closed by
        # one thread at a time (the stop may run on the signal thread, process.StopGuard),
        # and nothing is written once it is closed
        self._lock = threading.Lock()
        self.closed = False
        # topic -> (subscription, reliability it was created with)
        self.subs: dict[str, tuple[Any, ReliabilityPolicy]] = {}
        for topic in self.selected:
            if topic.name not in ADAPTIVE_TOPICS:
                qos = topics.qos_profile(topic)
                self.subs[topic.name] = (self._subscribe(topic, qos), qos.reliability)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(float(p["flush_period_s"]), self._flush, clock=steady)
        self.create_timer(DISCOVERY_PERIOD_S, self._adapt, clock=steady)
        self.trim_heap_every(float(p["trim_period_s"]))
        self._adapt()
        self._drain_started: float | None = None
        self._drain_count = 0
        self.diag.set("output", out)
        self.diag.refresh.append(self._diag_received)
        self.get_logger().info(
            f"recording {len(self.selected)} topics to {out} "
            f"(flushed every {float(p['flush_period_s'])} s"
            + (f", split at {int(p['max_bag_size'])} bytes" if int(p["max_bag_size"]) else "")
            + (
                f", split every {float(p['max_bag_duration'])} s"
                if float(p["max_bag_duration"])
                else ""
            )
            + ")"
        )

    def _subscribe(self, topic: topics.Topic, qos: QoSProfile) -> Any:
        sub = create_subscription(self, topic, self._callback(topic), raw=True, qos=qos)
        self.endpoints["sub"][topic.relative] = sub  # the start-up handshake's wait_writers
        if self.take_period_s > 0.0:  # taken in poll(), every take_period_s
            self.detach(sub)
        return sub

    def poll(self) -> float:
        """HevNode.poll (it takes and writes what arrived since the last call, then the idle
        report); with batched takes the next spin waits at most ``take_period_s``."""
        wait = super().poll()
        return self.take_period_s if self.take_period_s > 0.0 else wait

    def _adapt(self) -> None:
        """Subscribe the adaptive topics to the reliability their publishers offer."""
        for topic in self.selected:
            if topic.name not in ADAPTIVE_TOPICS:
                continue
            infos = self.get_publishers_info_by_topic(self.resolved[topic.name])
            offers = [i.qos_profile.reliability for i in infos]
            if not offers:
                continue
            best_effort = any(r == ReliabilityPolicy.BEST_EFFORT for r in offers)
            want = ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE
            current = self.subs.get(topic.name)
            if current is not None and (current[1] == want or not best_effort):
                continue  # a best-effort subscription also receives from reliable publishers
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=topic.depth,
                reliability=want,
                durability=DurabilityPolicy.VOLATILE,
            )
            if current is not None:
                self.destroy_subscription(current[0])
                self.get_logger().warning(
                    f"{topic.name}: a best-effort publisher appeared; resubscribed best-effort "
                    "(messages in flight during the switch may be lost)"
                )
            self.subs[topic.name] = (self._subscribe(topic, qos), want)
            self.diag.set(f"qos {topic.name}", want.name.lower())

    def offered_qos(self, topic: topics.Topic) -> list[dict[str, Any]]:
        """The QoS profiles the topic's publishers offer (topics.py's when none is seen)."""
        try:
            infos = self.get_publishers_info_by_topic(self.resolved[topic.name])
        except Exception:  # the context is already shut down: no graph to ask
            infos = []
        return [qos_dict_from_profile(i.qos_profile) for i in infos] or qos_for_topic(topic)

    def _callback(self, topic: topics.Topic) -> Any:
        name = self.resolved[topic.name]
        # /diagnostics do not count as activity: the recorder's own idle report (recorded
        # too) and the other nodes' would otherwise keep re-arming it
        counted = topic.name != topics.DIAGNOSTICS.name
        is_clock = topic.name == topics.CLOCK.name

        def on_message(data: bytes, info: Any) -> None:
            with self._lock:
                if not self.closed:
                    write(data, info)

        def write(data: bytes, info: Any) -> None:
            if not self.writer.has_topic(name):
                self.writer.add_topic(name, topic.type, self.offered_qos(topic))
            if is_clock:  # the node's sim time (see USES_SIM_TIME)
                self.saw_clock(data)
            recv = int(info.get("received_timestamp", 0)) or time.time_ns()
            sent = int(info.get("source_timestamp", 0)) or recv
            gid = info.get("publisher_gid")
            if gid is not None and self.foreign is None:
                found = self.tally.seen(name, gid, recv)
                if found is not None:
                    self._foreign_data(found)
            if self.sim_time is None:
                self.writer.write(name, data, recv, sent)
            else:
                for t, (n, d, _, s) in self.sim_time.timed(
                    topic.type, data, (name, data, recv, sent)
                ):
                    self.writer.write(n, d, t, s)
            self.received[name] += 1
            if counted:
                self._n_received += 1

        return on_message

    def _foreign_data(self, found: graph.ForeignData) -> None:
        """A foreign graph's data (module docstring): one error line, /diagnostics at once."""
        self.foreign = found
        text = found.describe()
        self.get_logger().error(text)
        self.diag.set("foreign_data", text)
        self.diag.publish(self.diag.ERROR, text)

    def failure_code(self) -> int:
        """The exit code however the recorder stops: 3 once it recorded a foreign graph's data
        (graph.EXIT_FOREIGN_GRAPH), else 0."""
        return graph.EXIT_FOREIGN_GRAPH if self.foreign is not None else 0

    def _diag_received(self) -> None:
        # messages received per resolved topic, ``topic:n,...`` (the lock-step replay confirms
        # from it that every GNSS message it published was recorded)
        self.diag.set("received", ",".join(f"{t}:{n}" for t, n in self.received.items()))

    def activity(self) -> int:
        """Messages received so far except /diagnostics (the idle report's activity)."""
        return self._n_received

    def messages_received(self) -> int:
        """The count run_node's drain watches after SIGINT/SIGTERM (its only caller): the drain
        ends once it has not changed for 0.3 s. A graph that keeps publishing would hold that
        open forever, so the count stops moving DRAIN_MAX_S after the drain's first call
        (what was queued at the stop is taken well within that)."""
        now = time.monotonic()
        if self._drain_started is None:
            self._drain_started = now
        if now - self._drain_started <= DRAIN_MAX_S:
            self._drain_count = sum(self.received.values())
        return self._drain_count

    def _flush(self) -> None:
        with self._lock:
            if not self.closed:
                self.writer.flush()

    def on_shutdown(self) -> None:
        with self._lock:
            self._close()

    def _close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.sim_time is not None:  # no sim time ever came: wall receive time (module doc)
            for name, data, recv, sent in self.sim_time.pending:
                self.writer.write(name, data, recv, sent)
        for topic in self.selected:
            name = self.resolved[topic.name]
            if not self.writer.has_topic(name):
                self.writer.add_topic(name, topic.type, self.offered_qos(topic))
        self.writer.close()
        self.get_logger().info(
            f"wrote {self.writer.message_count} messages to {self.writer.path}: {self.received}"
        )


def main(argv: list[str] | None = None) -> int:
    return run_node(RecorderNode, argv, drain_on_shutdown=DRAIN_ON_SHUTDOWN)


if __name__ == "__main__":
    sys.exit(main())
