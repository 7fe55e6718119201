"""replay_node, recorder_node, echo, node parameters: real processes on an isolated domain
(the recorder's stop and crash cases: test_recorder.py).

References: what the test itself published (counts, values), a fake plant that checks the
lock-step protocol from the outside, and the bag contents read back with ``rosbags``.
"""

from __future__ import annotations

import itertools
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from hev_ecms_ros.bag.reader import BagReader

from ..conftest import REPO, Procs, node_cmd

rclpy = pytest.importorskip("rclpy")
pytestmark = pytest.mark.ros

FAKE_PLANT = '''
import sys, time
from sensor_msgs.msg import BatteryState
from hev_ecms_ros import topics
from hev_ecms_ros.nodes.runtime import HevNode, run_node

class Fake(HevNode):
    """Answers each /gnss/vel sample after 2 ms; counts samples that arrive while one is
    still unanswered (a lock-step violation)."""
    def __init__(self, argv):
        super().__init__("fake_plant")
        self.pub = self.publisher(topics.BATTERY)
        self.subscription(topics.GNSS_VEL, self.on_vel)
        self.subscription(topics.GNSS_FIX, lambda m: None)
        self.pending = None
        self.violations = 0
        self.answered = 0
        self.create_timer(0.002, self.answer, clock=self._steady())
    def _steady(self):
        from rclpy.clock import Clock, ClockType
        return Clock(clock_type=ClockType.STEADY_TIME)
    def on_vel(self, m):
        if self.pending is not None:
            self.violations += 1
        self.pending = m.header.stamp
    def answer(self):
        if self.pending is not None:
            b = BatteryState(); b.header.stamp = self.pending; self.pending = None
            self.pub.publish(b); self.answered += 1
    def on_shutdown(self):
        print(f"RESULT answered={self.answered} violations={self.violations}", flush=True)

sys.exit(run_node(Fake))
'''


def _wait_file(path: Path, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not path.exists():
        time.sleep(0.05)


def _wait_graph(ctx: Any, topic: str, subs: int, timeout: float = 20.0) -> None:
    node = rclpy.create_node("probe_wait", context=ctx, start_parameter_services=False)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if node.count_subscribers(topic) >= subs:
                time.sleep(0.3)
                return
            time.sleep(0.05)
        raise AssertionError(f"no {subs} subscriber(s) on {topic} within {timeout} s")
    finally:
        node.destroy_node()


def test_timed_replay_rate_50_loses_nothing(procs: Procs, short_bag: Path, tmp_path: Path):
    rec = tmp_path / "rec"
    recorder = procs.start([*node_cmd("recorder_node"), "--output", str(rec)])
    replay = procs.start(
        [
            *node_cmd("replay_node"),
            "--bag",
            str(short_bag),
            "--rate",
            "50",
            "--expected-subscribers",
            "1",
        ]
    )
    assert replay.wait(60) == 0, procs.log(replay)
    time.sleep(0.5)
    recorder.send_signal(2)
    assert recorder.wait(20) == 0, procs.log(recorder)
    r = BagReader(rec)
    src = BagReader(short_bag)
    assert r.topics["/gnss/fix"].message_count == src.topics["/gnss/fix"].message_count == 60
    assert r.topics["/gnss/vel"].message_count == 60
    # received payloads are the bag's bytes, in order
    assert [m.data for m in r.messages(["/gnss/vel"])] == [
        m.data for m in src.messages(["/gnss/vel"])
    ]
    # /clock advanced monotonically across the bag's span
    clocks = [c.clock.sec * 10**9 + c.clock.nanosec for _, c in r.decoded(["/clock"])]
    assert len(clocks) >= 2
    assert all(b >= a for a, b in itertools.pairwise(clocks))
    assert clocks[0] >= src.start_ns - 10**9 and clocks[-1] <= src.end_ns + 10**9
    # 59 s of bag at 50x: about 1.2 s of wall time between first and last message
    span = (r.end_ns - r.start_ns) / 1e9
    assert 0.5 < span < 30


def _lockstep_replay(procs: Procs, bag: Path, *extra: str) -> subprocess.Popen[bytes]:
    """A lock-step replay of ``bag`` that waits for one subscription per GNSS topic."""
    argv = [*node_cmd("replay_node"), "--bag", str(bag), "--lockstep", "--expected-subscribers"]
    return procs.start([*argv, "1", *extra])


def test_lockstep_waits_for_the_plant(procs: Procs, short_bag: Path, tmp_path: Path):
    script = tmp_path / "fake_plant.py"
    script.write_text(FAKE_PLANT)
    plant = procs.start([sys.executable, str(script)], name="fake_plant")
    replay = _lockstep_replay(procs, short_bag)
    assert replay.wait(60) == 0, procs.log(replay)
    plant.send_signal(2)
    assert plant.wait(20) == 0
    out = procs.log(plant)
    assert "RESULT answered=60 violations=0" in out, out


LOSSY_PLANT = '''
import sys
from sensor_msgs.msg import BatteryState
from hev_ecms_ros import topics
from hev_ecms_ros.nodes.runtime import HevNode, run_node

MODE, K = sys.argv[1], int(sys.argv[2])

class Lossy(HevNode):
    """Answers each /gnss/vel sample at once, except sample K: "drop" loses its first arrival
    (a lost message; the replay's resend is answered), "never" never answers it (a stall)."""
    def __init__(self, argv):
        super().__init__("fake_plant")
        self.pub = self.publisher(topics.BATTERY)
        self.subscription(topics.GNSS_VEL, self.on_vel)
        self.subscription(topics.GNSS_FIX, lambda m: None)
        self.seen = []
        self.dropped = 0
    def on_vel(self, m):
        stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
        first = stamp not in self.seen
        if first:
            self.seen.append(stamp)
        if self.seen.index(stamp) == K and (MODE == "never" or first):
            self.dropped += 1
            return
        b = BatteryState(); b.header.stamp = m.header.stamp
        self.pub.publish(b)
    def on_shutdown(self):
        print(f"RESULT samples={len(self.seen)} dropped={self.dropped}", flush=True)

sys.exit(run_node(Lossy, []))
'''


@pytest.mark.parametrize("mode", ["drop", "never"])
def test_lockstep_survives_a_lost_message_and_detects_a_stall(
    procs: Procs, short_bag: Path, tmp_path: Path, mode: str
) -> None:
    """A lost answer: the replay re-sends the sample and goes on. An answer that never comes
    while the graph is idle (its heartbeats fresh): a stall, reported within seconds."""
    script = tmp_path / "lossy_plant.py"
    script.write_text(LOSSY_PLANT)
    plant = procs.start([sys.executable, str(script), mode, "10"], name="lossy_plant")
    t0 = time.monotonic()
    replay = _lockstep_replay(
        procs,
        short_bag,
        *("--ready-nodes", "fake_plant", "--resend-after-s", "0.3", "--stall-timeout-s", "3.0"),
    )
    code = replay.wait(90)
    wall = time.monotonic() - t0
    log = procs.log(replay)
    plant.send_signal(2)
    assert plant.wait(20) == 0
    out = procs.log(plant)
    if mode == "drop":
        assert code == 0, log
        assert "sample 10 unanswered" in log and "resends 1" in log, log
        assert "RESULT samples=60 dropped=1" in out, out
    else:
        assert code == 1, log
        assert "lock-step stalled: no /hev/battery for sample 10 of 60" in log, log
        assert "fake_plant:" in log  # what the node last said, and when
        assert "RESULT samples=11 dropped=" in out, out
        assert wall < 60.0  # start-up + 3 s stall timeout, generous for a shared machine


def test_lockstep_times_out_without_plant(procs: Procs, short_bag: Path):
    replay = procs.start(
        [*node_cmd("replay_node"), "--bag", str(short_bag), "--lockstep", "--wait-timeout-s", "1.0"]
    )
    assert replay.wait(30) == 1
    log = procs.log(replay)
    assert "not ready after 1 s" in log and "hev/battery 0/1 publishers (the plant)" in log


def test_echo_live_yaml(procs: Procs, ctx: Any) -> None:
    from sensor_msgs.msg import BatteryState
    from std_msgs.msg import Float64

    from hev_ecms_ros import topics
    from hev_ecms_ros.nodes.pubsub import create_publisher

    node = rclpy.create_node("echo_src", context=ctx, start_parameter_services=False)
    try:
        beta = create_publisher(node, topics.BETA)
        beta.publish(Float64(data=2.625))  # latched: a late echo still gets it
        once = subprocess.run(
            [
                sys.executable,
                "-m",
                "hev_ecms_ros.cli",
                "echo",
                "/hev/beta",
                "--once",
                "--timeout",
                "20",
            ],
            env=procs.env,
            capture_output=True,
            text=True,
            timeout=60,
            cwd=REPO,
        )
        assert once.returncode == 0, once.stderr
        docs = [d for d in once.stdout.split("---\n") if d.strip()]
        assert once.stdout.endswith("---\n")
        assert [yaml.safe_load(d) for d in docs] == [{"data": 2.625}]

        batt = create_publisher(node, topics.BATTERY)
        echo = procs.start(
            [
                sys.executable,
                "-m",
                "hev_ecms_ros.cli",
                "echo",
                "/hev/battery",
                "--count",
                "3",
                "--field",
                "percentage",
                "--timeout",
                "30",
            ],
            name="echo",
        )
        deadline = time.monotonic() + 20
        while batt.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        values = [0.75, 0.6875, 0.65625]  # exact in float32 (BatteryState is float32)
        for v in values:
            batt.publish(BatteryState(percentage=v, voltage=240.0))
            time.sleep(0.05)
        assert echo.wait(30) == 0
        out = procs.log(echo)
        docs = [d for d in out.split("---\n") if d.strip()]
        assert [yaml.safe_load(d) for d in docs] == values
    finally:
        node.destroy_node()


def test_echo_that_times_out_without_a_message_says_so(ros_env: dict[str, str]) -> None:
    # nothing publishes /hev/beta on this leased domain: it ended with exit 0 and no word
    out = subprocess.run(
        [sys.executable, "-m", "hev_ecms_ros.cli", "echo", "/hev/beta", "--timeout", "1"],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert out.returncode == 1 and out.stdout == "", out
    assert out.stderr == "echo: no message on /hev/beta within 1 s\n", out.stderr


def test_echo_from_bag(short_bag: Path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "hev_ecms_ros.cli",
            "echo",
            "/gnss/fix",
            "--bag",
            str(short_bag),
            "--count",
            "2",
        ],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
    ).stdout
    docs = [yaml.safe_load(d) for d in out.split("---\n") if d.strip()]
    assert len(docs) == 2
    fixes = [m for _, m in BagReader(short_bag).decoded(["/gnss/fix"])][:2]
    for doc, fix in zip(docs, fixes, strict=True):
        assert doc["header"]["stamp"] == {"sec": fix.header.stamp.sec, "nanosec": 0}
        assert doc["latitude"] == fix.latitude and doc["altitude"] == fix.altitude
        assert len(doc["position_covariance"]) == 9


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--rate", "0"], "rate"),
        (["--ros-args", "-p", "rate:=-1.0"], "rate"),
        (["--ros-args", "-p", "clock_hz:=abc"], "clock_hz"),
        ([], "bag"),
    ],
)
def test_invalid_parameters_exit_2(procs: Procs, args: list[str], needle: str) -> None:
    p = procs.start([*node_cmd("replay_node"), *args])
    assert p.wait(30) == 2
    log = procs.log(p)
    assert needle in log and ("invalid parameter" in log or "error" in log), log
