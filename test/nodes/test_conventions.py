"""ROS conventions of the nodes, in this process on the module's leased domain: the endpoints
every node creates are the producer/consumer table the start-up handshake is derived from
(hev_ecms_ros.graph), names are relative (a namespace moves them), GNSS subscriptions accept a
best-effort publisher, parameters cannot be changed at runtime."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

rclpy = pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros


@pytest.fixture(scope="module", autouse=True)
def ros_context(ros_domain: int) -> Iterator[None]:
    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()


def _build(name: str, short_bag: Path, tmp: Path, **kwargs: Any) -> Any:
    import importlib

    cls = {
        "replay_node": "ReplayNode",
        "history_node": "HistoryNode",
        "predictor_node": "PredictorNode",
        "ecms_node": "EcmsNode",
        "plant_node": "PlantNode",
        "recorder_node": "RecorderNode",
    }[name]
    module = importlib.import_module(f"hev_ecms_ros.nodes.{name}")
    argv = {"replay_node": ["--bag", str(short_bag)], "recorder_node": ["--output", str(tmp)]}
    node = getattr(module, cls)(argv.get(name, []), **kwargs)
    return node


@pytest.mark.parametrize(
    "name",
    ["replay_node", "history_node", "predictor_node", "ecms_node", "plant_node"],
)
def test_each_node_creates_the_endpoints_of_the_graph_table(
    name: str, short_bag: Path, tmp_path: Path
) -> None:
    from hev_ecms_ros import graph, topics

    node = _build(name, short_bag, tmp_path / "rec")
    try:
        pubs = set(node.endpoints["pub"]) - {topics.DIAGNOSTICS.relative}
        subs = set(node.endpoints["sub"]) - {topics.DIAGNOSTICS.relative}
        assert pubs == {t for t, p in graph.PRODUCER.items() if p == name}
        assert subs == {t for t, c in graph.CONSUMERS.items() if name in c}
        # the handshake asks exactly for these endpoints
        started = (graph.REPLAY, *graph.PROCESSING_NODES, graph.RECORDER)
        assert set(graph.wait_readers(name, started, True)) <= pubs
        assert set(graph.wait_writers(name, started)) == subs
    finally:
        node.destroy_node()


def test_the_recorder_subscribes_every_produced_topic(short_bag: Path, tmp_path: Path) -> None:
    from hev_ecms_ros import graph, topics
    from hev_ecms_ros.nodes.recorder_node import ADAPTIVE_TOPICS

    node = _build("recorder_node", short_bag, tmp_path / "rec")
    try:
        # /clock and the GNSS topics are subscribed once their publisher shows (its QoS decides
        # reliable or best effort); every other produced topic at once
        adaptive = {topics.BY_NAME[n].relative for n in ADAPTIVE_TOPICS}
        assert set(graph.PRODUCER) - adaptive <= set(node.endpoints["sub"])
        assert set(graph.wait_writers(graph.RECORDER, (graph.REPLAY, *graph.PROCESSING_NODES)))
    finally:
        node.on_shutdown()
        node.destroy_node()


def test_a_namespace_moves_every_topic_and_the_names_are_relative(
    short_bag: Path, tmp_path: Path
) -> None:
    node = _build("plant_node", short_bag, tmp_path, namespace="/car7")
    try:
        names = {ep.topic_name for side in node.endpoints.values() for ep in side.values()}
        names.add(node.diag.pub.topic_name)
        assert names == {
            "/car7/hev/demand",
            "/car7/hev/torque_split",
            "/car7/hev/battery",
            "/car7/hev/fuel",
            "/car7/diagnostics",
        }
        assert node.get_fully_qualified_name() == "/car7/plant_node"
    finally:
        node.destroy_node()


def _spin_until(ex: Any, cond: Callable[[], bool], timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        ex.spin_once(timeout_sec=0.01)
    return cond()


def test_gnss_subscriptions_accept_a_best_effort_driver(short_bag: Path, tmp_path: Path) -> None:
    """A GNSS driver publishing with the sensor-data profile (best effort): the history node
    matches it and answers every sample; a reliable subscription (what the nodes had before)
    never matches such a publisher."""
    from geometry_msgs.msg import TwistStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import NavSatFix

    from hev_ecms_ros import topics
    from hev_ecms_ros.bag.gnss import gnss_messages
    from hev_ecms_ros.core.scenario import scenario_cycle

    node = _build("history_node", short_bag, tmp_path)
    driver = Node("gnss_driver")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(driver)
    got: list[Any] = []
    try:
        fix_pub = driver.create_publisher(NavSatFix, "gnss/fix", qos_profile_sensor_data)
        vel_pub = driver.create_publisher(TwistStamped, "gnss/vel", qos_profile_sensor_data)
        driver.create_subscription(
            topics.msg_class(topics.DEMAND.type),
            "hev/demand",
            got.append,
            topics.qos_profile(topics.DEMAND),
        )
        reliable = driver.create_subscription(
            NavSatFix, "gnss/fix", lambda m: None, topics.qos_profile(topics.GNSS_FIX)
        )
        assert _spin_until(
            ex,
            lambda: fix_pub.get_subscription_count() >= 1 and vel_pub.get_subscription_count() >= 1,
        )
        _spin_until(ex, lambda: False, 0.5)
        assert reliable.get_publisher_count() == 0  # reliable never matches best effort
        msgs = gnss_messages(scenario_cycle(1).window(300, 320))
        for _, fix, vel in msgs:
            fix_pub.publish(fix)
            vel_pub.publish(vel)
            _spin_until(ex, lambda: False, 0.02)  # a driver's pace, not a burst
        assert _spin_until(ex, lambda: len(got) >= len(msgs)), len(got)
        assert len(got) == len(msgs)
    finally:
        ex.shutdown(timeout_sec=0.5)
        driver.destroy_node()
        node.destroy_node()


def test_parameters_are_read_only_at_runtime(short_bag: Path, tmp_path: Path) -> None:
    from rclpy.parameter import Parameter

    node = _build("ecms_node", short_bag, tmp_path)
    try:
        (res,) = node.set_parameters([Parameter("horizon_s", value=450.0)])
        assert not res.successful and "read-only" in res.reason
        assert node.get_parameter("horizon_s").value == 900.0
    finally:
        node.destroy_node()


# No node turns use_sim_time on (no /clock subscription by rclpy's time source): the nodes whose
# logic keys on message stamps take their sim time from those; the predictor (its input has no
# sample stamp) and the recorder read it from a raw /clock subscription of their own (the
# recorder's is made once /clock has a publisher: none here).
CLOCK_SUBSCRIPTIONS = {
    "replay_node": 0,
    "history_node": 0,
    "predictor_node": 1,
    "ecms_node": 0,
    "plant_node": 0,
    "recorder_node": 0,
}


@pytest.mark.parametrize("name", sorted(CLOCK_SUBSCRIPTIONS))
def test_only_the_nodes_that_need_sim_time_subscribe_clock(
    name: str, short_bag: Path, tmp_path: Path
) -> None:
    from hev_ecms_ros import topics

    node = _build(name, short_bag, tmp_path / "rec")
    try:
        assert node.get_parameter("use_sim_time").value is False
        # every subscription of the node, rclpy's time source and the detached ones included
        subs = [*node.subscriptions, *node.detached_subscriptions]
        clock_subs = [s for s in subs if s.topic_name == topics.CLOCK.name]
        assert len(clock_subs) == CLOCK_SUBSCRIPTIONS[name]
        if clock_subs:  # raw: the stamp is read from the CDR bytes
            assert clock_subs[0].raw
    finally:
        if name == "recorder_node":
            node.on_shutdown()
        node.destroy_node()


def test_predictor_sim_time_is_the_newest_clock(short_bag: Path, tmp_path: Path) -> None:
    """The predictor's sim time (its /diagnostics stamp, and the idle report's activity, which
    the replay's end-of-run wait reads) follows the /clock it takes, as rclpy's time source
    did: 0 before the first, then the newest stamp; the activity moves with every /clock."""
    from hev_ecms_ros import codec

    node = _build("predictor_node", short_bag, tmp_path)
    try:
        assert node.sim_now_ns() == 0
        assert node.activity() == 0
        seen = []
        for ns in (5_000_000_123, 7_000_000_456):
            node.saw_clock(codec.pack_clock_cdr(ns))
            seen.append(node.activity())
        assert node.sim_now_ns() == 7_000_000_456
        assert codec.stamp_ns(node.diag.message_now().header.stamp) == 7_000_000_456
        assert 0 < seen[0] < seen[1]
        # rclpy's own serialization of a Clock message reads the same
        from rclpy.serialization import serialize_message

        node.saw_clock(serialize_message(codec.pack_clock(9_000_000_000)))
        assert node.sim_now_ns() == 9_000_000_000
    finally:
        node.destroy_node()


def test_predictor_takes_its_clock_without_a_callback_per_sample(
    short_bag: Path, tmp_path: Path
) -> None:
    """The predictor's /clock subscription is detached (no executor callback per sample): with
    nothing spinning, its sim time is still the newest /clock published, taken when asked."""
    import rclpy

    from hev_ecms_ros import codec, topics
    from hev_ecms_ros.nodes.predictor_node import _clock_qos

    node = _build("predictor_node", short_bag, tmp_path)
    peer = rclpy.create_node("clock_peer", start_parameter_services=False)
    try:
        assert node.clock_sub in node.detached_subscriptions
        assert node.clock_sub not in list(node.subscriptions)
        pub = peer.create_publisher(
            topics.msg_class(topics.CLOCK.type), topics.CLOCK.name, _clock_qos()
        )
        deadline = time.monotonic() + 20.0
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        for ns in (1_000_000_000, 2_000_000_000, 3_000_000_007):
            pub.publish(codec.pack_clock_cdr(ns))
        while node.sim_now_ns() != 3_000_000_007 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert node.sim_now_ns() == 3_000_000_007
    finally:
        peer.destroy_node()
        node.destroy_node()


def test_diagnostics_without_sim_time_carry_the_newest_sample_stamp(
    short_bag: Path, tmp_path: Path
) -> None:
    """Without /clock a node's /diagnostics stamp is the newest sample stamp it handled (0
    before any), so a sim-time recording logs them on the drive's timeline."""
    from hev_ecms_ros.codec import stamp_ns

    node = _build("plant_node", short_bag, tmp_path)
    try:
        assert stamp_ns(node.diag.message_now().header.stamp) == 0
        node.saw_stamp(1_700_000_000_123_456_789)
        node.saw_stamp(1_700_000_000_000_000_000)  # an older one does not move it back
        assert stamp_ns(node.diag.message_now().header.stamp) == 1_700_000_000_123_456_789
    finally:
        node.destroy_node()


def test_rejected_inputs_are_all_counted_and_logged_once_a_second(
    short_bag: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from hev_ecms_ros.nodes import diagnostics

    node = _build("plant_node", short_bag, tmp_path)
    logged: list[str] = []

    class Logger:
        def warning(self, message: str, **kwargs: Any) -> None:
            assert not kwargs  # no rclpy throttle (it inspects the caller on every call)
            logged.append(message)

    now = {"t": 100.0}
    monkeypatch.setattr(diagnostics.time, "monotonic", lambda: now["t"])
    monkeypatch.setattr(node, "get_logger", lambda: Logger())
    try:
        for k in range(5):  # five within 0.4 s: one log line
            now["t"] = 100.0 + 0.1 * k
            node.diag.reject(f"bad {k}")
        now["t"] = 101.0  # a second after the logged one
        node.diag.reject("bad 5")
        assert node.diag.counters["rejected_inputs"] == 6
        assert logged == ["rejected input: bad 0", "rejected input: bad 5"]
        assert node.diag.message == "rejected input: bad 5"
    finally:
        node.destroy_node()


def test_the_replay_knows_the_recorder_by_its_name() -> None:
    """The replay reads the recorder's ``received`` counts from its /diagnostics by name."""
    from hev_ecms_ros.nodes import recorder_node, replay_node

    assert replay_node.RECORDER_NAME == recorder_node.NAME


def test_recorder_sim_time_is_the_clock_it_records(short_bag: Path, tmp_path: Path) -> None:
    """The recorder's sim time (its /diagnostics stamp) is the newest /clock it recorded, without
    a time source of its own; recording no /clock, it turns the time source on instead."""
    from hev_ecms_ros import codec, topics

    node = _build("recorder_node", short_bag, tmp_path / "rec")
    try:
        on_clock = node._callback(topics.CLOCK)
        for ns in (5_000_000_123, 7_000_000_456, 6_000_000_000):
            on_clock(codec.pack_clock_cdr(ns), {"received_timestamp": 1, "source_timestamp": 1})
        assert node.sim_now_ns() == 7_000_000_456
        assert codec.stamp_ns(node.diag.message_now().header.stamp) == 7_000_000_456
        assert node.received[topics.CLOCK.name] == 3
    finally:
        node.on_shutdown()
        node.destroy_node()
    argv = ["--output", str(tmp_path / "rec2"), "--topics", topics.DEMAND.name]
    from hev_ecms_ros.nodes.recorder_node import RecorderNode

    node = RecorderNode(argv)
    try:
        assert node.get_parameter("use_sim_time").value is True
        clock_subs = [s for s in node.subscriptions if s.topic_name == topics.CLOCK.name]
        assert len(clock_subs) == 1  # the time source's
    finally:
        node.on_shutdown()
        node.destroy_node()
