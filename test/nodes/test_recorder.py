"""recorder_node stopped and killed: SIGINT/SIGTERM lose nothing; SIGKILL loses at most about
one flush period, leaves a bag that the project's reader reads (and says is unfinished) and that
``hev-ecms bag-repair`` makes readable by ``rosbags``; best-effort publishers (``ros2 bag
play``'s /clock, a GNSS driver's sensor-data QoS) are recorded.

References: what the test itself published (counts, and values in publication order), the
independent ``rosbags`` reader. Each case prints a ``recorder:`` line with its counts
(``pytest -s``): docs/reliability.md's table.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pytest

from hev_ecms_ros import topics
from hev_ecms_ros.bag.reader import BagReader

from ..conftest import Procs, node_cmd, run_cli

rclpy = pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

RATE_HZ = 200.0  # publication rate of the SIGKILL case
# Messages a SIGKILL may lose, in seconds of publication: the flush period (nodes.yaml) plus
# delivery and scheduling on a loaded machine; generous on purpose (no timing assertion).
KILL_LOSS_BOUND_S = 1.0


def _start(
    procs: Procs, ctx: Any, tmp_path: Path, name: str, *extra: str
) -> tuple[Path, subprocess.Popen[bytes], Any]:
    """The recorder writing tmp_path/rec (with the options ``extra``), and an in-process node
    named ``name`` to publish from (the caller destroys it)."""
    rec = tmp_path / "rec"
    recorder = procs.start([*node_cmd("recorder_node"), "--output", str(rec), *extra])
    return rec, recorder, rclpy.create_node(name, context=ctx, start_parameter_services=False)


def _publisher(node: Any, topic: topics.Topic) -> Any:
    from hev_ecms_ros.nodes.pubsub import create_publisher

    return create_publisher(node, topic)


def _demand(k: int) -> Any:
    from std_msgs.msg import Float64MultiArray

    return Float64MultiArray(data=[float(k), 1.0, 0.0, 0.0])


def _wait_matched(pubs: Sequence[Any], counts: Sequence[int] = (), timeout_s: float = 30.0) -> None:
    """Until each publisher has matched its count of subscriptions (default 1)."""
    want = list(counts) or [1] * len(pubs)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() >= c for p, c in zip(pubs, want, strict=True)):
            return
        time.sleep(0.02)
    raise AssertionError(f"the recorder did not subscribe within {timeout_s} s")


def _publish_paced(send: Callable[[int], None], rate_hz: float, duration_s: float) -> int:
    """send(k) for k = 0, 1, ... at rate_hz for duration_s of wall time; returns the count."""
    n = 0
    t0 = time.monotonic()
    while (elapsed := time.monotonic() - t0) < duration_s:
        while n < int(elapsed * rate_hz) + 1:
            send(n)
            n += 1
        time.sleep(0.002)
    return n


def _rosbags_counts(path: Path) -> dict[str, int]:
    from rosbags.highlevel import AnyReader

    counts: dict[str, int] = {}
    with AnyReader([path]) as ar:
        for c, _, _ in ar.messages():
            counts[c.topic] = counts.get(c.topic, 0) + 1
    return counts


def _rosbags_values(path: Path, topic: str, field: Callable[[Any], float]) -> list[float]:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as ar:
        conns = [c for c in ar.connections if c.topic == topic]
        return [field(ar.deserialize(raw, c.msgtype)) for c, _, raw in ar.messages(conns)]


def _offered(reader: BagReader, topic: str) -> list[str]:
    return [str(q["reliability"]) for q in reader.topics[topic].offered_qos_profiles]


def _file_order_log_times(rec: Path) -> list[int]:
    """The log times of a recording's messages in the order they are in its .mcap file."""
    from mcap.reader import make_reader

    with open(next(rec.glob("*.mcap")), "rb") as fh:
        return [m.log_time for _, _, m in make_reader(fh).iter_messages(log_time_order=False)]


# take_period_s: nodes.yaml's batched takes, and 0 (one executor callback per message)
@pytest.mark.parametrize("take_period", ["default", "0"])
@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_recorder_stops_cleanly_nothing_lost(
    procs: Procs, ctx: Any, tmp_path: Path, stop_signal: int, take_period: str
) -> None:
    from rclpy.duration import Duration
    from sensor_msgs.msg import NavSatFix

    extra = () if take_period == "default" else ("--take-period-s", take_period)
    rec, recorder, node = _start(procs, ctx, tmp_path, "burst", *extra)
    n = 500
    try:
        demand = _publisher(node, topics.DEMAND)
        fix = _publisher(node, topics.GNSS_FIX)  # reliable, like the replay
        _wait_matched([demand, fix])
        for k in range(n):
            demand.publish(_demand(k))
            fix.publish(NavSatFix(latitude=float(k) * 1e-3))
        assert demand.wait_for_all_acked(Duration(seconds=10))
        assert fix.wait_for_all_acked(Duration(seconds=10))
        recorder.send_signal(stop_signal)  # immediately: messages may still be queued
        assert recorder.wait(20) == 0, procs.log(recorder)
    finally:
        node.destroy_node()
    r = BagReader(rec)
    assert r.complete, r.problems()
    assert r.topics["/hev/demand"].message_count == n
    assert r.topics["/gnss/fix"].message_count == n
    values = [m.data[0] for _, m in r.decoded(["/hev/demand"])]
    assert values == [float(k) for k in range(n)]
    lats = [m.latitude for _, m in r.decoded(["/gnss/fix"])]
    assert lats == [float(k) * 1e-3 for k in range(n)]
    # written as they arrived: with batched takes (the default) the two topics interleaved in
    # receive-time order in the file; one executor callback per message (take period 0) keeps
    # each topic's order, but the executor picks which ready topic goes first (under load a
    # burst of one topic can be written before the other's earlier messages)
    written = _file_order_log_times(rec)
    assert len(written) >= 2 * n
    if take_period == "default":
        assert written == sorted(written)
    # the independent reader sees the same, and every topic of the graph with its type
    assert _rosbags_values(rec, "/hev/demand", lambda m: float(m.data[0])) == values
    counts = _rosbags_counts(rec)
    assert (counts["/hev/demand"], counts["/gnss/fix"]) == (n, n)
    from rosbags.highlevel import AnyReader

    with AnyReader([rec]) as ar:
        types = {c.topic: c.msgtype for c in ar.connections}
    assert {t.name: t.type for t in topics.ALL_TOPICS} == types
    print(
        f"\nrecorder: {signal.Signals(stop_signal).name}: published {2 * n}, recorded "
        f"{r.message_count}, lost {2 * n - r.message_count}, complete"
    )


@pytest.mark.parametrize(
    "split", [("--max-bag-duration", "0.5"), ("--max-bag-size", "3000")], ids=["duration", "size"]
)
def test_recorder_splits_and_keeps_every_message_once(
    procs: Procs, ctx: Any, tmp_path: Path, split: tuple[str, str]
) -> None:
    rec, recorder, node = _start(procs, ctx, tmp_path, "split", *split)
    try:
        pub = _publisher(node, topics.DEMAND)
        _wait_matched([pub])
        published = _publish_paced(lambda k: pub.publish(_demand(k)), RATE_HZ, 3.0)
        from rclpy.duration import Duration

        assert pub.wait_for_all_acked(Duration(seconds=10))
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(20) == 0, procs.log(recorder)
    finally:
        node.destroy_node()
    r = BagReader(rec)
    assert r.complete, r.problems()
    names = [f.name for f in r.files]
    # 3 s of receive times against a 0.5 s limit, or 600 messages (~30 kB of CDR) against
    # 3000 bytes, flushed every flush_period_s: several files either way
    assert len(names) >= 2 and names == [f"rec_{i}.mcap" for i in range(len(names))]
    # every message exactly once, in order, across the files: ours and the independent reader
    values = [m.data[0] for _, m in r.decoded(["/hev/demand"])]
    assert values == [float(k) for k in range(published)]
    assert _rosbags_values(rec, "/hev/demand", lambda m: float(m.data[0])) == values
    meta = r.metadata or {}
    assert meta["relative_file_paths"] == names
    assert sum(int(f["message_count"]) for f in meta["files"]) == r.message_count
    print(f"\nrecorder: split {' '.join(split)}: published {published}, {len(names)} files")


def test_recorder_stopped_after_its_publishers_left_keeps_every_message(
    procs: Procs, ctx: Any, tmp_path: Path
) -> None:
    """The end of a launch: every publisher is gone when the recorder gets its SIGINT (its
    drain then ends without the 0.3 s idle wait, process._drain); the bag still holds every
    message, in order, including those the recorder had not taken yet."""
    rec, recorder, node = _start(procs, ctx, tmp_path, "left")
    n = 800  # within the topic's keep-last depth (1000)
    try:
        demand = _publisher(node, topics.DEMAND)
        _wait_matched([demand])
        for k in range(n):
            demand.publish(_demand(k))
        from rclpy.duration import Duration

        assert demand.wait_for_all_acked(Duration(seconds=10))  # in the recorder's reader
    finally:
        node.destroy_node()  # the publisher leaves (its writer is deleted: unmatched)
    recorder.send_signal(signal.SIGINT)
    assert recorder.wait(20) == 0, procs.log(recorder)
    r = BagReader(rec)
    assert r.complete, r.problems()
    values = [m.data[0] for _, m in r.decoded(["/hev/demand"])]
    assert values == [float(k) for k in range(n)]
    assert _rosbags_values(rec, "/hev/demand", lambda m: float(m.data[0])) == values


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_recorder_stops_while_the_graph_keeps_publishing(
    procs: Procs, ctx: Any, tmp_path: Path, stop_signal: int
) -> None:
    """The drain after the signal ends although messages keep coming, and the bag holds every
    message published up to the signal (and some after it)."""

    rec, recorder, node = _start(procs, ctx, tmp_path, "busy")
    try:
        pub = _publisher(node, topics.DEMAND)
        _wait_matched([pub])
        state = {"k": 0}

        def send(k: int) -> None:
            pub.publish(_demand(state["k"]))
            state["k"] += 1

        _publish_paced(send, RATE_HZ, 1.0)
        at_signal = state["k"]
        recorder.send_signal(stop_signal)
        deadline = time.monotonic() + 20.0
        while recorder.poll() is None and time.monotonic() < deadline:
            _publish_paced(send, RATE_HZ, 0.1)
        assert recorder.wait(1) == 0, procs.log(recorder)
    finally:
        node.destroy_node()
    r = BagReader(rec)
    assert r.complete, r.problems()
    values = [m.data[0] for _, m in r.decoded(["/hev/demand"])]
    assert values == [float(k) for k in range(len(values))]
    assert len(values) >= at_signal
    print(
        f"\nrecorder: {signal.Signals(stop_signal).name} while publishing at {RATE_HZ:.0f} Hz: "
        f"published {at_signal} before the signal, recorded {len(values)} (lost 0)"
    )


@pytest.mark.parametrize("kill_after_s", [0.8, 3.0])
def test_recorder_sigkill_loses_at_most_a_flush_period(
    procs: Procs, ctx: Any, tmp_path: Path, kill_after_s: float
) -> None:

    rec, recorder, node = _start(procs, ctx, tmp_path, "steady")
    try:
        pub = _publisher(node, topics.DEMAND)
        _wait_matched([pub])

        def send(k: int) -> None:
            pub.publish(_demand(k))

        published = _publish_paced(send, RATE_HZ, kill_after_s)
        os.kill(recorder.pid, signal.SIGKILL)
        assert recorder.wait(20) == -signal.SIGKILL
    finally:
        node.destroy_node()
    # the project's reader reads every complete message and says the bag was not closed
    r = BagReader(rec)
    assert not r.complete
    assert [f.name for f in r.unfinished] == ["rec_0.mcap"]
    assert any("unfinished: no summary" in p for p in r.problems())
    # on a starved machine the first flush may not have happened by the kill: no /hev/demand
    # channel yet, which the policy allows while less than the loss bound was published
    values = [m.data[0] for _, m in r.decoded(["/hev/demand"])] if "/hev/demand" in r.topics else []
    recorded = len(values)
    assert values == [float(k) for k in range(recorded)]  # a prefix of what was published
    lost = published - recorded
    assert 0 <= recorded <= published
    assert lost <= KILL_LOSS_BOUND_S * RATE_HZ, (published, recorded)
    if recorded == 0:
        pytest.skip(f"nothing flushed before the SIGKILL at {kill_after_s} s (machine loaded)")
    info = run_cli("bag-info", str(rec))
    assert info.returncode == 0, info.stderr
    # the recorder's own 1 s heartbeat on /diagnostics is recorded too: count /hev/demand
    assert f"Topic: /hev/demand | Type: std_msgs/msg/Float64MultiArray | Count: {recorded} |" in (
        info.stdout
    )
    assert "Status:            rec_0.mcap: unfinished: no summary" in info.stdout
    assert "bag-repair" in info.stdout
    # the independent reader refuses the unfinished bag ...
    from rosbags.rosbag2 import Reader, ReaderError

    with pytest.raises(FileNotFoundError, match="metadata"), Reader(rec):
        pass
    with pytest.raises(ReaderError, match="magic"), Reader(rec / "rec_0.mcap"):
        pass
    # ... and reads the repaired one, with the same messages
    fixed = run_cli("bag-repair", str(rec))
    assert fixed.returncode == 0, fixed.stderr
    assert "repaired" in fixed.stdout and (rec / "rec_0.mcap.orig").is_file()
    assert _rosbags_values(rec, "/hev/demand", lambda m: float(m.data[0])) == values
    again = BagReader(rec)
    assert again.complete and again.topics["/hev/demand"].message_count == recorded
    assert _offered(again, "/hev/demand") == ["reliable"]
    print(
        f"\nrecorder: SIGKILL after {kill_after_s} s at {RATE_HZ:.0f} Hz: published {published}, "
        f"recorded {recorded}, lost {lost} ({lost / RATE_HZ:.2f} s); our reader: {recorded}, "
        f"rosbags before repair: refused, after: {recorded}"
    )


def test_recorder_records_best_effort_publishers(procs: Procs, ctx: Any, tmp_path: Path) -> None:
    """``ros2 bag play --clock`` publishes /clock with rclcpp's ClockQoS (best-effort, keep-last
    1) and GNSS drivers publish with qos_profile_sensor_data (best-effort): a reliable
    subscription would match neither. A reliable publisher on the same kind of topic is still
    subscribed reliable. The bag records the QoS each publisher offered."""
    from geometry_msgs.msg import TwistStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import NavSatFix

    rec, recorder, node = _start(procs, ctx, tmp_path, "players")
    n = 50
    try:
        clock_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        clock = node.create_publisher(Clock, "/clock", clock_qos)
        fix = node.create_publisher(NavSatFix, "/gnss/fix", qos_profile_sensor_data)
        vel = _publisher(node, topics.GNSS_VEL)  # reliable
        # /clock: the recording subscription only (the recorder's sim time is the /clock it
        # records: no time-source subscription of its own)
        _wait_matched([clock, fix, vel], [1, 1, 1])
        time.sleep(1.0)  # best-effort: the reader side must have matched too (no resend)

        def send(k: int) -> None:
            clock.publish(Clock())
            fix.publish(NavSatFix(latitude=float(k)))
            vel.publish(TwistStamped())

        sent = _publish_paced(send, 50.0, (n - 0.5) / 50.0)
        time.sleep(0.5)
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(20) == 0, procs.log(recorder)
    finally:
        node.destroy_node()
    assert sent == n
    r = BagReader(rec)
    got = {t: r.topics[t].message_count for t in ("/clock", "/gnss/fix", "/gnss/vel")}
    assert got == {"/clock": n, "/gnss/fix": n, "/gnss/vel": n}
    assert [m.latitude for _, m in r.decoded(["/gnss/fix"])] == [float(k) for k in range(n)]
    assert _offered(r, "/clock") == ["best_effort"]
    assert _offered(r, "/gnss/fix") == ["best_effort"]
    assert _offered(r, "/gnss/vel") == ["reliable"]
    counts = _rosbags_counts(rec)
    assert {t: counts[t] for t in got} == got
    print(f"\nrecorder: best-effort /clock and /gnss/fix, reliable /gnss/vel: {got} of {n} each")


def test_a_detached_subscription_is_taken_only_in_batches(ctx: Any) -> None:
    """HevNode.detach takes a subscription out of what the executor dispatches (rclpy's node
    list): spinning runs no callback of it, its messages stay queued, take_detached runs
    them in order, and destroy_node still destroys it."""
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    from hev_ecms_ros.nodes.pubsub import create_subscription
    from hev_ecms_ros.nodes.runtime import HevNode

    node = HevNode("detach_probe", context=ctx)
    pub_node = rclpy.create_node("detach_pub", context=ctx, start_parameter_services=False)
    executor = SingleThreadedExecutor(context=ctx)
    got: list[float] = []
    try:
        sub = create_subscription(
            node, topics.DEMAND, lambda m: got.append(float(m.data[0])), raw=False
        )
        node.detach(sub)
        assert sub not in list(node.subscriptions) and node.detached_subscriptions == [sub]
        executor.add_node(node)
        pub = _publisher(pub_node, topics.DEMAND)
        _wait_matched([pub])
        for k in range(5):
            pub.publish(Float64MultiArray(data=[float(k)]))
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert got == []  # nothing dispatched by the executor
        assert node.take_detached() == 5
        assert got == [0.0, 1.0, 2.0, 3.0, 4.0]
        handle = sub.handle
    finally:
        executor.shutdown()
        node.destroy_node()
        pub_node.destroy_node()
    from rclpy.exceptions import InvalidHandle

    with pytest.raises(InvalidHandle), handle:  # destroyed with the node
        pass


def test_the_serialized_take_gives_each_messages_publisher_gid(ctx: Any) -> None:
    """pubsub.SerializedTake (the recorder's batched takes): the same CDR bytes and timestamps as
    rclpy's own take, and the sending publisher's GID, which the graph lists for it
    (``get_publishers_info_by_topic``'s endpoint_gid: the middleware's, not the code under
    test's)."""
    from rclpy.duration import Duration
    from std_msgs.msg import Float64

    from hev_ecms_ros.nodes.pubsub import SerializedTake, create_subscription, take_queued

    node = rclpy.create_node("gid_probe", context=ctx, start_parameter_services=False)
    try:
        pubs = [_publisher(node, topics.BETA) for _ in range(2)]
        got: list[tuple[bytes, dict[str, Any]]] = []
        sub = create_subscription(node, topics.BETA, lambda d, i: got.append((d, i)), raw=True)
        _wait_matched(pubs)
        for k, pub in enumerate([*pubs, pubs[0]]):
            pub.publish(Float64(data=float(k)))
        for pub in pubs:
            assert pub.wait_for_all_acked(Duration(seconds=10))
        listed = {bytes(i.endpoint_gid) for i in node.get_publishers_info_by_topic(sub.topic_name)}
        assert len(listed) == 2
        # one by one, against rclpy's take of the same kind of message
        take = SerializedTake()
        try:
            taken = [take(sub) for _ in range(3)]
            assert take(sub) is None  # nothing left
        finally:
            take.close()
        assert all(t is not None for t in taken)
        from rclpy.serialization import deserialize_message

        values = [deserialize_message(t[0], Float64).data for t in taken if t is not None]
        assert values == [0.0, 1.0, 2.0]
        gids = [t[1]["publisher_gid"] for t in taken if t is not None]
        assert gids[0] != gids[1] and gids[2] == gids[0] and set(gids) == listed
        for _, info in (t for t in taken if t is not None):
            assert 0 < info["source_timestamp"] <= info["received_timestamp"]
        # take_queued passes the GID on to a raw subscription's callback
        pubs[1].publish(Float64(data=3.0))
        assert pubs[1].wait_for_all_acked(Duration(seconds=10))
        assert take_queued([sub]) == 1
        assert got[-1][1]["publisher_gid"] == gids[1]
    finally:
        node.destroy_node()


@pytest.mark.parametrize("publishers", [1, 2])
def test_a_second_publisher_on_a_graph_topic_is_a_foreign_graphs_data(
    procs: Procs, ctx: Any, tmp_path: Path, publishers: int
) -> None:
    """The handshake says the graph has one /hev/beta publisher (wait_writers): the latched
    message of a second one (a foreign graph's ecms node, gone before ours started) fails the
    recorder (exit 3, one error line naming the topic and the rule, ``foreign_data`` on
    /diagnostics); both messages are recorded. One publisher sending the same: exit 0."""
    from rclpy.duration import Duration
    from std_msgs.msg import Float64

    rec, recorder, node = _start(
        procs, ctx, tmp_path, "beta", "--ros-args", "-p", "wait_writers:=hev/beta:1"
    )
    seen: list[str] = []

    def on_diag(msg: Any) -> None:
        for st in msg.status:
            seen.extend(kv.value for kv in st.values if kv.key == "foreign_data")

    try:
        from hev_ecms_ros.nodes.pubsub import create_subscription

        create_subscription(node, topics.DIAGNOSTICS, on_diag)
        pubs = [_publisher(node, topics.BETA) for _ in range(publishers)]
        _wait_matched(pubs)
        for k in range(2):
            pubs[k % publishers].publish(Float64(data=float(k)))
            time.sleep(0.2)
        for pub in pubs:
            assert pub.wait_for_all_acked(Duration(seconds=10))
        from rclpy.executors import SingleThreadedExecutor

        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while publishers == 2 and not seen and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        recorder.send_signal(signal.SIGINT)
        code = recorder.wait(20)
    finally:
        node.destroy_node()
    log = procs.log(recorder)
    assert _rosbags_counts(rec).get("/hev/beta") == 2, log
    if publishers == 1:
        assert code == 0, log
        assert "foreign" not in log
        return
    assert code == 3, log
    errors = [ln for ln in log.splitlines() if "a foreign graph's data reached" in ln]
    assert len(errors) == 1, log
    assert (
        "/hev/beta at " in errors[0]
        and "a topic this graph publishes once (ecms_node)" in (errors[0])
    )
    assert seen and seen[0] in errors[0], (seen, log)
