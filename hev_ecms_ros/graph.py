"""Who publishes and who consumes which topic (README "Topics"), and the
start-up handshake derived from it: one source for ``hev-ecms launch`` (hev_ecms_ros.launcher)
and ``launch/hev_graph.launch.py``. rclpy-free.

Start-up: volatile lock-step topics lose every message published before a consumer matched, so
the replay plays only when every publisher -> consumer pair has matched. A publisher's matched
count is its own (``Publisher.get_subscription_count()``), but it counts every compatible
subscription, a recorder or a ``ros2 topic echo`` included; so each node waits until each of its
publishers has matched as many subscriptions as the launcher started consumers of that topic
(``wait_readers``) and each of its subscriptions has matched the topic's publisher
(``wait_writers``), then reports ``ready: true`` on /diagnostics; the replay waits for its own
endpoints and for every started node's ready report (:func:`node_parameters`).

The Foxglove bridge (``hev-ecms launch --foxglove``), when started, is a consumer of every topic
like the recorder: each publisher also waits for its subscription, and it reports ready once it
matched every publisher. "Started" means started for the whole graph, on whichever host
(``launch --nodes`` starts part of it here, the rest elsewhere).

Foreign data: each topic of :data:`PRODUCER` has one publisher in a graph, so a second
publisher's message on it is a foreign graph's (:class:`PublisherTally`; the recorder checks
every message it records by the publisher's GID).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime

from hev_ecms_ros import topics

REPLAY = "replay_node"
RECORDER = "recorder_node"
PROCESSING_NODES = ("history_node", "predictor_node", "ecms_node", "plant_node")
ECMS = "ecms_node"  # the one whose strategy parameter picks the update law
BRIDGE = "foxglove_bridge"  # hev_ecms_ros.nodes.foxglove_bridge: only with launch --foxglove
# hev_ecms_ros.nodes.container: every node of a launch in one process (launch --compose)
CONTAINER = "container"
# Nodes that subscribe every topic that has a producer (and /clock).
OBSERVERS = (RECORDER, BRIDGE)

# topic (relative name) -> the node that publishes it
PRODUCER: dict[str, str] = {
    topics.CLOCK.relative: REPLAY,
    topics.GNSS_FIX.relative: REPLAY,
    topics.GNSS_VEL.relative: REPLAY,
    topics.DEMAND.relative: "history_node",
    topics.HISTORY.relative: "history_node",
    topics.PREDICTED_CYCLE.relative: "predictor_node",
    topics.ROUTE_PREVIEW.relative: REPLAY,
    topics.BETA.relative: "ecms_node",
    topics.TORQUE_SPLIT.relative: "ecms_node",
    topics.GEAR.relative: "ecms_node",
    topics.BATTERY.relative: "plant_node",
    topics.FUEL.relative: "plant_node",
}
# topic (relative name) -> the pipeline nodes that subscribe it (the recorder comes on top:
# it subscribes every topic). /clock is not gated: rclpy's time source subscribes it only in the
# nodes with sim time on (HevNode.USES_SIM_TIME: the Foxglove bridge); the predictor takes its
# sim time from a raw /clock subscription of its own, the recorder from the /clock it records
# (it turns the time source on only without it).
CONSUMERS: dict[str, tuple[str, ...]] = {
    topics.GNSS_FIX.relative: ("history_node",),
    topics.GNSS_VEL.relative: ("history_node",),
    topics.DEMAND.relative: ("ecms_node", "plant_node"),
    topics.HISTORY.relative: ("predictor_node",),
    topics.PREDICTED_CYCLE.relative: ("ecms_node",),
    topics.ROUTE_PREVIEW.relative: ("ecms_node",),
    topics.BETA.relative: (),
    topics.TORQUE_SPLIT.relative: ("plant_node",),
    topics.GEAR.relative: (),
    topics.BATTERY.relative: (REPLAY,),
    topics.FUEL.relative: ("ecms_node",),
}


def _counts(pairs: dict[str, int]) -> str:
    return ",".join(f"{t}:{n}" for t, n in pairs.items())


def wait_readers(node: str, started: tuple[str, ...], recorder: bool) -> dict[str, int]:
    """For each topic ``node`` publishes: the consumers started (+ the recorder, + the Foxglove
    bridge when it is among ``started``)."""
    out: dict[str, int] = {}
    observers = int(recorder) + int(BRIDGE in started)
    for topic, producer in PRODUCER.items():
        if producer != node or topic == topics.CLOCK.relative:
            continue
        n = sum(1 for c in CONSUMERS.get(topic, ()) if c in started) + observers
        if n:
            out[topic] = n
    return out


def wait_writers(node: str, started: tuple[str, ...]) -> dict[str, int]:
    """For each topic ``node`` subscribes: its publisher, if started. The recorder and the
    Foxglove bridge subscribe every topic that has a producer (and /clock)."""
    out: dict[str, int] = {}
    for topic, producer in PRODUCER.items():
        if producer not in started:
            continue
        if node in OBSERVERS or node in CONSUMERS.get(topic, ()):
            out[topic] = 1
    return out


def node_parameters(
    started: tuple[str, ...] = (REPLAY, *PROCESSING_NODES, RECORDER),
) -> dict[str, dict[str, str]]:
    """ROS parameters of the handshake per node: ``wait_readers``, ``wait_writers`` (every
    node) and the replay's ``ready_nodes`` (the other nodes started; with :data:`BRIDGE`
    among them, the bridge too)."""
    recorder = RECORDER in started
    out: dict[str, dict[str, str]] = {}
    for node in started:
        out[node] = {
            "wait_readers": _counts(wait_readers(node, started, recorder)),
            "wait_writers": _counts(wait_writers(node, started)),
        }
    if REPLAY in out:
        out[REPLAY]["ready_nodes"] = ",".join(n for n in started if n != REPLAY)
    return out


# Exit code of a run that a foreign graph joined (the replay's, and the recorder's when it
# recorded a foreign graph's data): hev-ecms launch reports "a foreign graph joined the domain".
EXIT_FOREIGN_GRAPH = 3
# How a foreign graph's data is reported (ForeignData.describe; the launcher finds it in logs).
FOREIGN_DATA = "a foreign graph's data reached"


@dataclass(frozen=True)
class ForeignData:
    """A message on a topic this graph publishes once (:data:`PRODUCER`) from a second
    publisher: a foreign graph's data (two graphs on one domain and namespace)."""

    topic: str  # the resolved name
    producer: str  # this graph's node that publishes it
    received_ns: int  # receive time, epoch ns
    publisher_gid: bytes  # the second publisher's
    first_gid: bytes  # the first one's

    def describe(self) -> str:
        at = datetime.fromtimestamp(self.received_ns / 1e9, tz=UTC)
        return (
            f"{FOREIGN_DATA} {self.topic} at "
            f"{at.isoformat(timespec='milliseconds')} (received): a second publisher (GID "
            f"{self.publisher_gid.hex()}, the first {self.first_gid.hex()}) on a topic this graph "
            f"publishes once ({self.producer}); its data is in the recording and the run fails"
        )


class PublisherTally:
    """The publishers seen per topic of this graph, by GID (rclpy-free). ``producers``: the
    resolved name of each topic whose producer this graph started -> that node. The first
    publisher a topic's messages come from is taken as the graph's (which of two is foreign
    cannot be told: both graphs run the same nodes under the same names), any other one is a
    foreign graph's: :meth:`seen` returns it."""

    def __init__(self, producers: Mapping[str, str]) -> None:
        self.producers = dict(producers)
        self.first: dict[str, bytes] = {}

    def seen(self, topic: str, gid: bytes, received_ns: int) -> ForeignData | None:
        """A message on ``topic`` from the publisher with ``gid``, received at ``received_ns``:
        None, or the :class:`ForeignData` it is."""
        producer = self.producers.get(topic)
        if producer is None:
            return None
        first = self.first.setdefault(topic, gid)
        if first == gid:
            return None
        return ForeignData(topic, producer, received_ns, gid, first)
