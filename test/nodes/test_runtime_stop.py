"""run_node's stop: a signal that lands inside a callback, in a blocked spin, or in the imports.

CI once saw the replay node exit 1 with ``RuntimeError: Unable to convert call argument '0' to
Python object`` when the launcher's SIGINT (end of a ``--timeout`` run) landed while the
executor handed a message to a callback; stressed launches here showed the same class of
failure as "publisher's context is invalid" inside a callback and as "rcl_shutdown already
called" in the node's own ``try_shutdown``. The rule (``nodes/process.py`` module docstring): the
first SIGINT/SIGTERM only requests the stop, the callback runs to its end with a valid context,
and the node exits 0 without a traceback, a repeated SIGINT included (Ctrl-C on a launch); a
SIGTERM after it stops at once; an exception in a
callback without any stop is still a failure (exit 1, traceback). Two more ways a stop was
lost in stressed launches: a ``spin_once`` that does not return (the signal must wake the
executor) and a SIGINT during the imports whose KeyboardInterrupt Python swallowed. And the
teardown after the node's work: rclpy's ``destroy_node`` can hang (holding the GIL) or
segfault after the node's work is done, so the process ends with the run's code without it.

Each case runs a probe node in its own process, with the real executor (``make_executor``)
except the blocked-spin case.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("rclpy")

PROBE = '''
import os, signal, sys, time
from std_msgs.msg import String
from hev_ecms_ros.nodes.runtime import HevNode, run_node, steady_clock

MODE, SIG = sys.argv[1], getattr(signal, sys.argv[2])


class Probe(HevNode):
    """One timer callback: signals its own process in the middle of its work, then publishes."""

    def __init__(self, argv):
        super().__init__("stop_probe")
        self.pub = self.create_publisher(String, "stop_probe_out", 10)
        self.timer = self.create_timer(0.2, self.work, clock=steady_clock())
        self.state = "not run"
        if MODE == "drain":  # a publisher of another node matched: the drain's idle rule holds
            import rclpy

            self.sub = self.create_subscription(String, "stop_probe_in", lambda m: None, 10)
            self.peer = rclpy.create_node("stop_probe_peer")
            self.peer_pub = self.peer.create_publisher(String, "stop_probe_in", 10)

    def work(self):
        self.timer.cancel()
        self.state = "started"
        if MODE == "bug":
            raise RuntimeError("a bug in a callback")
        if MODE == "cstall":  # a call into C that blocks for 30 s with the GIL released, as a
            # publish towards a dead peer's shared-memory port (pubsub.GilFreePublisher): a
            # timed wait on a condition variable, which a signal does not interrupt
            import ctypes, threading

            libc = ctypes.CDLL(None)
            mutex, cond = ctypes.create_string_buffer(64), ctypes.create_string_buffer(64)
            deadline = (ctypes.c_long * 2)(int(time.time()) + 30, 0)  # CLOCK_REALTIME
            libc.pthread_mutex_lock(mutex)
            threading.Timer(0.3, lambda: os.kill(os.getpid(), SIG)).start()
            libc.pthread_cond_timedwait(cond, mutex, deadline)
            self.state = "returned from the blocked call"
            return
        if MODE == "report":  # count what reaches the /diagnostics publisher
            sent = []
            publish = self.diag.pub.publish
            self.diag.pub.publish = lambda msg: (sent.append(msg), publish(msg))
        os.kill(os.getpid(), SIG)
        if MODE == "report":  # a heartbeat and a status report due after the stop
            self.diag.publish()
            self.diag.publish(self.diag.WARN, "a status change")
            self.state = f"reports after the stop: {len(sent)}"
            return
        if MODE == "drain":  # the timer goes on in the drain: a SIGTERM there
            self.state = "stopping"
            self.timer = self.create_timer(0.2, self.in_drain, clock=steady_clock())
            return
        if MODE == "twice":  # the launcher's escalation
            time.sleep(0.2)
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5.0)
        if MODE == "repeat":  # Ctrl-C on a launch: the terminal's SIGINT, then the launcher's
            time.sleep(0.1)
            os.kill(os.getpid(), SIG)
        time.sleep(0.3)
        self.pub.publish(String(data="after the signal"))
        self.state = "completed"

    def in_drain(self):
        if self.state == "stopping":
            os.kill(os.getpid(), signal.SIGTERM)
            self.state = "signalled again in the drain"
        else:
            self.state = "drained on after the SIGTERM"

    def on_shutdown(self):
        print(f"RESULT {self.state}", flush=True)

    def destroy_node(self):
        if MODE == "hang":  # as rclpy's destroy_node waiting for an executor that never lets go
            print("DESTROY called", flush=True)
            time.sleep(60.0)
        super().destroy_node()


class BlockedExecutor:
    """An executor whose spin_once blocks until woken (as a C++ spin_once that does not
    return): the Python handler alone cannot end the wait (PEP 475 retries it)."""

    def __init__(self):
        import threading
        self.woken = threading.Event()

    def add_node(self, node):
        pass

    def remove_node(self, node):
        pass

    def shutdown(self, timeout_sec=None):
        pass

    def wake(self):
        self.woken.set()

    def spin_once(self, timeout_sec=None):
        self.woken.wait()
        self.woken.clear()


if MODE == "early":
    # a stop during the imports whose KeyboardInterrupt was swallowed (as Python does in its
    # import machinery's callbacks): entry's handler has recorded it
    from hev_ecms_ros.nodes import entry

    entry.prepare_signals()
    try:
        os.kill(os.getpid(), SIG)
        time.sleep(1.0)
    except (KeyboardInterrupt, BaseException):
        pass

if MODE == "blocked":
    import threading
    from hev_ecms_ros.nodes import process

    process.make_executor = lambda kind=None: BlockedExecutor()
    threading.Timer(1.0, lambda: os.kill(os.getpid(), SIG)).start()

sys.exit(run_node(Probe, drain_on_shutdown=MODE == "drain", drain_idle_s=1.0))
'''


def _run(mode: str, sig: str, env: dict[str, str], tmp_path: Path) -> tuple[int, str, float]:
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    t = time.monotonic()
    p = subprocess.run(
        [sys.executable, str(script), mode, sig],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    return p.returncode, p.stdout + p.stderr, time.monotonic() - t


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_inside_a_callback_lets_it_finish(
    sig: str, ros_env: dict[str, str], tmp_path: Path
) -> None:
    rc, out, _ = _run("once", sig, ros_env, tmp_path)
    assert rc == 0, out
    assert "Traceback" not in out, out
    assert "RESULT completed" in out, out  # its publish after the signal worked


def test_a_sigterm_after_the_stop_stops_at_once(ros_env: dict[str, str], tmp_path: Path) -> None:
    rc, out, wall = _run("twice", "SIGINT", ros_env, tmp_path)
    assert rc == 0, out
    assert "RESULT started" in out, out  # the 5 s sleep was cut short
    assert wall < 5.0, (wall, out)


def test_a_repeated_sigint_lets_the_callback_finish(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    rc, out, _ = _run("repeat", "SIGINT", ros_env, tmp_path)
    assert rc == 0, out
    assert "RESULT completed" in out, out
    assert "Traceback" not in out and "FATAL" not in out, out


def test_no_signal_cuts_the_drain(ros_env: dict[str, str], tmp_path: Path) -> None:
    # the drain is bounded by its idle rule: what is queued is taken whatever comes
    rc, out, _ = _run("drain", "SIGINT", ros_env, tmp_path)
    assert rc == 0, out
    assert "RESULT drained on after the SIGTERM" in out, out


def test_an_error_in_a_callback_without_a_stop_is_a_failure(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    rc, out, _ = _run("bug", "SIGINT", ros_env, tmp_path)
    assert rc == 1, out
    assert "Traceback" in out and "RuntimeError: a bug in a callback" in out, out


def test_a_signal_wakes_a_blocked_spin(ros_env: dict[str, str], tmp_path: Path) -> None:
    rc, out, wall = _run("blocked", "SIGINT", ros_env, tmp_path)
    assert rc == 0, out
    assert "RESULT not run" in out, out  # the executor never ran the timer: it was woken
    assert wall < 30.0, (wall, out)


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_during_a_blocked_call_still_stops_the_node(
    sig: str, ros_env: dict[str, str], tmp_path: Path
) -> None:
    """The main thread is inside a C call that does not return for 30 s when the signal comes
    (so the Python handler cannot run): the signal thread runs the node's on_shutdown and ends
    the process with exit code 0 within the launcher's 2 s bound, not after the call."""
    rc, out, wall = _run("cstall", sig, ros_env, tmp_path)
    assert rc == 0, out
    assert "RESULT started" in out, out  # on_shutdown ran while the callback was blocked
    assert "the signal thread stops the node" in out, out
    assert "Traceback" not in out, out
    assert wall < 20.0, (wall, out)  # the process start-up included; not the 30 s call


def test_a_stop_during_the_imports_is_not_lost(ros_env: dict[str, str], tmp_path: Path) -> None:
    rc, out, _ = _run("early", "SIGINT", ros_env, tmp_path)
    assert rc == 0, out
    assert "RESULT not run" in out, out  # it stopped before its first callback
    assert "Traceback" not in out, out


def test_a_hanging_rclpy_teardown_ends_with_the_runs_code(
    ros_env: dict[str, str], tmp_path: Path
) -> None:
    rc, out, wall = _run("hang", "SIGINT", ros_env, tmp_path)
    assert rc == 0, out  # the run itself was stopped cleanly
    assert "RESULT completed" in out, out  # on_shutdown ran
    assert "DESTROY called" not in out, out  # rclpy's teardown is not run at all
    assert wall < 30.0, (wall, out)  # not the 60 s of the hang


def test_a_drain_left_out_by_the_scheduler_still_takes_every_queued_message() -> None:
    """The drain's idle time is wall time: a process the scheduler leaves out longer than it
    (a loaded machine), or with no publisher left longer than the quiet time, must still take
    the messages queued on its subscriptions before the drain ends. Here the executor runs
    nothing (starved) and the subscriptions hold queued messages: every one reaches its
    callback, in order, and the drain ends."""
    from rclpy.subscription import Subscription

    from hev_ecms_ros.nodes import process

    class Handle:
        def __init__(self, queue: list[int]) -> None:
            self.queue = queue

        def __enter__(self) -> Handle:
            return self

        def __exit__(self, *exc: object) -> None:
            return None

        def take_message(self, msg_type: object, raw: bool) -> tuple[int, str] | None:
            return (self.queue.pop(0), "info") if self.queue else None

    class Sub:
        msg_type, raw = object, True

        def __init__(self, name: str, queue: list[int], got: list[tuple[str, int]]) -> None:
            self.topic_name = name
            self.handle = Handle(queue)
            self._callback_type = Subscription.CallbackType.WithMessageInfo
            self.callback = lambda m, info: got.append((name, m))

        def get_publisher_count(self) -> int:
            return 0  # every publisher has left

    class Node:
        def __init__(self, subs: list[Sub], got: list[tuple[str, int]]) -> None:
            self.subscriptions, self.publishers, self.got = subs, [], got

        def messages_received(self) -> int:
            return len(self.got)

    class StarvedExecutor:
        def spin_once(self, timeout_sec: float) -> None:
            time.sleep(0.4)  # longer than the idle time: nothing runs

    got: list[tuple[str, int]] = []
    node = Node([Sub("/a", [1, 2, 3], got), Sub("/b", [10, 20], got)], got)
    process._drain(node, StarvedExecutor(), 0.3)
    assert sorted(got) == [("/a", 1), ("/a", 2), ("/a", 3), ("/b", 10), ("/b", 20)]
    assert [m for t, m in got if t == "/a"] == [1, 2, 3]  # each topic in its order


def test_batched_takes_dispatch_in_arrival_order_across_subscriptions() -> None:
    """take_queued (the recorder's batched takes, HevNode.detach) sweeps every queue until all
    are empty and dispatches in receive-time order: a message that arrives on one subscription
    while another is being taken still comes out in its place."""
    from rclpy.subscription import Subscription

    from hev_ecms_ros.nodes import pubsub

    got: list[tuple[str, int]] = []

    class Handle:
        def __init__(self, queue: list[int], on_take: Any = None) -> None:
            self.queue, self.on_take = queue, on_take

        def __enter__(self) -> Handle:
            return self

        def __exit__(self, *exc: object) -> None:
            return None

        def take_message(self, msg_type: object, raw: bool) -> Any:
            if self.on_take is not None:
                self.on_take()
            if not self.queue:
                return None
            ts = self.queue.pop(0)
            return (f"m{ts}", {"received_timestamp": ts, "source_timestamp": ts - 1})

    class Sub:
        msg_type, raw = object, True

        def __init__(self, name: str, handle: Handle, with_info: bool = True) -> None:
            self.handle = handle
            kind = Subscription.CallbackType
            self._callback_type = kind.WithMessageInfo if with_info else kind.MessageOnly
            if with_info:
                self.callback = lambda m, info: got.append((name, info["received_timestamp"]))
            else:
                self.callback = lambda m: got.append((name, int(m[1:])))

    a_queue = [1, 4, 7]
    late = {"sent": False}

    def arrives_on_a() -> None:  # while /b is taken, 8 arrives on /a (already swept)
        if not late["sent"]:
            late["sent"] = True
            a_queue.append(8)

    subs = [Sub("/a", Handle(a_queue)), Sub("/b", Handle([2, 3, 9], arrives_on_a), False)]
    assert pubsub.take_queued(subs) == 7
    assert [ts for _, ts in got] == [1, 2, 3, 4, 7, 8, 9]
    assert [t for t, _ in got] == ["/a", "/b", "/b", "/a", "/a", "/a", "/b"]
    assert pubsub.take_queued(subs) == 0


def test_a_stopping_node_publishes_no_report(ros_env: dict[str, str], tmp_path: Path) -> None:
    """Once the stop is requested, the node's /diagnostics reports end (its readers are stopping
    or gone; a publish towards a reader whose process is gone can block in Fast DDS's
    shared-memory transport, docs/reliability.md "Stops: the campaign")."""
    code, out, _ = _run("report", "SIGINT", ros_env, tmp_path)
    assert code == 0, out
    assert "RESULT reports after the stop: 0" in out, out
