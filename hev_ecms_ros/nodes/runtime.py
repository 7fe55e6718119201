"""What a node module is built from: the :class:`HevNode` base class (parameters from specs,
topic endpoints, readiness, the idle report, detached subscriptions, sim time) and
:func:`step_from_config`; :func:`run_node`, the process around a node (signals, bounded
clean-up, drain, executor, profiling), is :mod:`hev_ecms_ros.nodes.process`'s and is imported
here so that a node module takes everything from one place.

A node module (``predictor_node.py`` is the shortest) declares its ``PARAMS``, subclasses
:class:`HevNode`, builds its onboard step with :func:`step_from_config`, subscribes with a
callback that unpacks (``self.unpack(msg, topic, codec.unpack_...)``), calls the step and
publishes what it returns (``self.report`` for what the step rejected), and has
``main(argv) = run_node(TheNode, argv)``.

Readiness (the lock-step start-up handshake): every node declares ``wait_readers``
(``topic:n,...``: each of its publishers of those topics must have matched n subscriptions) and
``wait_writers`` (each of its subscriptions must have matched n publishers); the launcher sets
them from :mod:`hev_ecms_ros.graph`. The node checks them every 50 ms and reports
``ready: true`` on /diagnostics (at once, again whenever a new /diagnostics reader matched
until its first input, and with every 1 s heartbeat), which the replay waits for before it
plays. With both empty a node is ready at once.

Idle report: a node whose input stopped for ``IDLE_REPORT_S`` (0.1 s) publishes /diagnostics
once (unless it did since), so its counters after the last sample of a run reach the replay
(which waits for them before it ends) and the recording without waiting for the heartbeat.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.parameter import Parameter

from hev_ecms_ros import topics
from hev_ecms_ros.codec import header_stamp_ns, stamp_ns
from hev_ecms_ros.nodes.diagnostics import Diagnostics
from hev_ecms_ros.nodes.entry import trace
from hev_ecms_ros.nodes.memtrace import trim_heap
from hev_ecms_ros.nodes.params import (
    InvalidParameter,
    ParamSpec,
    declare_parameters,
    parse_topic_counts,
    resolve_defaults,
)
from hev_ecms_ros.nodes.process import run_node as run_node
from hev_ecms_ros.nodes.pubsub import create_publisher, create_subscription, take_queued

if TYPE_CHECKING:
    # imported where used: ``core.onboard`` loads every onboard step (scipy included), which
    # the replay and the recorder do not need (~0.4 s of CPU at their start-up)
    from hev_ecms_ros.core.onboard import Fallback, Rejected

T = TypeVar("T")

# Parameters every node declares (the start-up handshake, see the module docstring).
COMMON_PARAMS = (
    ParamSpec(
        "wall_clock",
        False,
        "no /clock in the graph (launch --live): the node's time is the system clock, not the "
        "newest /clock or sample stamp (set by the launcher)",
    ),
    ParamSpec(
        "wait_readers",
        "",
        "topic:n,... this node's publisher of each topic must have matched n subscriptions "
        "before the node reports ready (set by the launcher)",
    ),
    ParamSpec(
        "wait_writers",
        "",
        "topic:n,... this node's subscription of each topic must have matched n publishers "
        "before the node reports ready (set by the launcher)",
    ),
)
# Wall time between readiness checks, and of the /diagnostics heartbeat (s).
READY_CHECK_PERIOD_S = 0.05
HEARTBEAT_PERIOD_S = 1.0
# A node whose input stopped this long (wall s) publishes its /diagnostics once, unless it did
# since (the idle report: the replay's end-of-run wait for every node's final counters then
# takes ~0.15 s instead of up to a heartbeat period; see HevNode.poll).
IDLE_REPORT_S = 0.1


def step_from_config(build: Callable[[], T]) -> T:
    """``build()``: the node's onboard step from its parameters and the config files; a
    ValueError (e.g. a horizon that is no multiple of the sample period, a bad config value)
    becomes :class:`InvalidParameter` (exit 2 with one error line)."""
    try:
        return build()
    except ValueError as exc:
        raise InvalidParameter(str(exc)) from None


class HevNode(Node):
    """rclpy Node with parameters declared from specs (defaults from nodes.yaml, overrides from
    argv/--ros-args), a Diagnostics helper (``self.diag``) and topic helpers.

    ``self.params`` holds the effective parameter values (a dict).

    Sim time: a node whose class sets ``USES_SIM_TIME`` turns ``use_sim_time`` on (rclpy's time
    source then subscribes ``/clock``: one more delivery per sample). The others leave it off:
    their logic keys on message stamps, and the node's sim time (:meth:`sim_now_ns`, the stamp
    of its /diagnostics) is the newest sample stamp it handled (:meth:`saw_stamp`; 0 before
    the first, as a sim clock before the first /clock). ``-p use_sim_time:=...`` overrides.
    """

    USES_SIM_TIME = False

    def __init__(
        self,
        name: str,
        specs: Sequence[ParamSpec] = (),
        overrides: Sequence[Parameter] = (),
        *,
        nodes_yaml: str | Path | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(name, parameter_overrides=list(overrides), **kwargs)
        # Sim time per USES_SIM_TIME unless the user set use_sim_time (``-p use_sim_time:=...``).
        if self.USES_SIM_TIME and "use_sim_time" not in getattr(self, "_parameter_overrides", {}):
            self.set_parameters([Parameter("use_sim_time", value=True)])
        self.sim_stamp_ns = 0
        self.specs = (*tuple(specs), *COMMON_PARAMS)
        defaults = resolve_defaults(name, self.specs, nodes_yaml)
        self.params: dict[str, Any] = declare_parameters(self, self.specs, defaults)
        self.endpoints: dict[str, dict[str, Any]] = {"pub": {}, "sub": {}}
        self.detached_subscriptions: list[Any] = []  # see detach()
        self.wait_readers = parse_topic_counts(str(self.params["wait_readers"]), "wait_readers")
        self.wait_writers = parse_topic_counts(str(self.params["wait_writers"]), "wait_writers")
        self.ready = False
        self._diag_readers = 0  # /diagnostics readers matched when last looked (after ready)
        self._t_created = time.monotonic()
        self.diag = Diagnostics(self)
        self.diag.set("node", self.get_fully_qualified_name())
        self.diag.refresh.append(self._diag_readiness)
        self.diag.start_timer(HEARTBEAT_PERIOD_S)
        self.inputs = 0  # messages handled (unpack, saw_stamp): the idle report's activity
        self._activity_seen = 0
        self._activity_at = 0.0
        self._ready_timer: Any = self.create_timer(
            READY_CHECK_PERIOD_S, self._check_ready, clock=steady_clock()
        )

    def trim_heap_every(self, period_s: float) -> None:
        """Every ``period_s`` of wall time (0: never) give malloc's free heap pages back to the
        kernel (``nodes.memtrace.trim_heap``, glibc ``malloc_trim``); ``heap_trims`` and
        ``heap_trim_max_ms`` on /diagnostics. For the nodes whose heap's free space was
        measured to grow on a long drive while their live data stayed flat (docs/reliability.md,
        "Soak")."""
        if period_s <= 0.0:
            return
        worst = [0.0]

        def trim() -> None:
            t0 = time.perf_counter()
            if trim_heap():
                worst[0] = max(worst[0], 1e3 * (time.perf_counter() - t0))
                self.diag.count("heap_trims")
                self.diag.set("heap_trim_max_ms", f"{worst[0]:.2f}")

        self.create_timer(float(period_s), trim, clock=steady_clock())

    def get_logger(self) -> RcutilsLogger:
        """The node's logger (rclpy's ``Node.get_logger``, with its type)."""
        logger: RcutilsLogger = Node.get_logger(self)
        return logger

    def publisher(self, topic: topics.Topic) -> Any:
        pub = create_publisher(self, topic)
        self.endpoints["pub"][topic.relative] = pub
        return pub

    def subscription(
        self,
        topic: topics.Topic,
        callback: Callable[[Any], None],
        *,
        raw: bool = False,
        qos: Any = None,
    ) -> Any:
        sub = create_subscription(self, topic, callback, raw=raw, qos=qos)
        self.endpoints["sub"][topic.relative] = sub
        return sub

    def sensor_subscription(self, topic: topics.Topic, callback: Callable[[Any], None]) -> Any:
        """A subscription of a sensor input that accepts best-effort publishers as well as
        reliable ones (``topics.sensor_qos``: what GNSS drivers publish with)."""
        return self.subscription(topic, callback, qos=topics.sensor_qos(topic))

    # --- readiness --------------------------------------------------------------------------
    def readiness_missing(self) -> list[str]:
        """What the node still waits for before it is ready ([] when ready)."""
        out = []
        for side, wanted, count in (
            ("pub", self.wait_readers, "get_subscription_count"),
            ("sub", self.wait_writers, "get_publisher_count"),
        ):
            for name, n in wanted:
                ep = self.endpoints[side].get(name)
                have = int(getattr(ep, count)()) if ep is not None else 0
                if have < n:
                    kind = "subscriptions" if side == "pub" else "publishers"
                    out.append(f"{name} {have}/{n} {kind}")
        return out

    def warm_up(self) -> None:
        """Load at start-up what the first input would load otherwise (compiled kernels, a
        first prediction); :func:`run_node` calls it once the node is built. Nothing here."""

    def _check_ready(self) -> None:
        if self.ready:
            self._report_to_new_readers()
            return
        missing = self.readiness_missing()
        if missing:
            text = "; ".join(missing)
            if text != self.diag.values.get("waiting_for"):
                trace("waiting", text)
            self.diag.set("waiting_for", text)
            return
        self.ready = True
        freeze_start_up_heap()
        trace("ready")
        self.diag.values.pop("waiting_for", None)
        if self.wait_readers or self.wait_writers:
            self.get_logger().info(
                f"ready: every endpoint matched after {time.monotonic() - self._t_created:.2f} s"
            )
        self._diag_readers = self._diag_reader_count()
        self.diag.publish()

    def _report_to_new_readers(self) -> None:
        """After ready, until the node's first input: publish /diagnostics again when a new
        reader matched it. /diagnostics is volatile, so a reader that matched after the ready
        report (the replay's, which waits for it) would otherwise get it only with the next
        1 s heartbeat (measured: the replay's start 0.3-2.8 s after the last node was ready)."""
        if self.activity():
            self._ready_timer.cancel()  # the run started: the replay had every report
            return
        n = self._diag_reader_count()
        if n > self._diag_readers:
            self.diag.publish()
        self._diag_readers = n

    def _diag_reader_count(self) -> int:
        return int(self.diag.pub.get_subscription_count())

    def _diag_readiness(self) -> None:
        self.diag.set("ready", "true" if self.ready else "false")

    def unpack(self, msg: Any, topic: topics.Topic, reader: Callable[[Any], T]) -> T | None:
        """``reader(msg)`` (a ``codec`` unpack function), or None after rejecting a malformed
        message (its ValueError, naming the topic, on /diagnostics). ``msg`` may be the
        serialized bytes of a raw subscription (``subscription(..., raw=True)``): they are read
        by ``codec.CDR_READERS`` (no message object built, ~30 us less per message here), other
        types and encodings by rclpy."""
        self.inputs += 1
        try:
            if isinstance(msg, bytes | bytearray | memoryview):
                msg = _from_cdr(bytes(msg), topic)
            return reader(msg)
        except ValueError as exc:
            self.diag.reject(f"{topic.name}: {exc}")
            return None

    def report(self, event: Rejected | Fallback) -> None:
        """An input the onboard step rejected, or a fallback it took, on /diagnostics."""
        from hev_ecms_ros.core.onboard import Rejected

        if isinstance(event, Rejected):
            self.diag.reject(event.reason)
        else:
            self.diag.fallback(event.reason)

    def saw_stamp(self, ns: int) -> None:
        """A sample stamped ``ns`` (ns) was handled: the node's sim time without /clock."""
        self.inputs += 1
        if ns > self.sim_stamp_ns:
            self.sim_stamp_ns = ns

    def saw_clock(self, data: bytes) -> None:
        """A serialized /clock message (a raw subscription's): :meth:`saw_stamp` of its time,
        read from the bytes (deserialized only when they are not plain CDR)."""
        ns = header_stamp_ns(data)  # Clock's first field is the time, as a header's
        if ns is None:
            from rclpy.serialization import deserialize_message

            ns = stamp_ns(deserialize_message(data, topics.msg_class(topics.CLOCK.type)).clock)
        self.saw_stamp(ns)

    def sim_now_ns(self) -> int:
        """The node's sim time in ns: its clock with use_sim_time on or ``wall_clock`` (a live
        run: the system clock), else the newest sample stamp it handled (:meth:`saw_stamp`)."""
        if bool(self.get_parameter("use_sim_time").value) or self.params["wall_clock"]:
            return int(self.get_clock().now().nanoseconds)
        return int(self.sim_stamp_ns)

    def sim_now_s(self) -> float:
        return float(self.sim_now_ns()) * 1e-9

    def poll(self) -> float:
        """Override: called by :func:`run_node` before every spin; returns the longest time in
        s the next ``spin_once`` may wait (work that is not triggered by a message goes here).
        The default takes what the detached subscriptions hold (:meth:`detach`), then
        publishes the idle report (:meth:`report_when_idle`); an override that wants these
        calls them too."""
        if self.detached_subscriptions:
            self.take_detached()
        self.report_when_idle()
        return 0.05

    def activity(self) -> int:
        """Override: a number that changes whenever the node handles input, 0 before any
        (default: the inputs counted by :meth:`unpack` and :meth:`saw_stamp`, plus the sim
        clock for a node with ``USES_SIM_TIME``)."""
        return self.inputs + (self.sim_now_ns() if self.USES_SIM_TIME else 0)

    def report_when_idle(self) -> None:
        """Publish /diagnostics once when :meth:`activity` has not changed for IDLE_REPORT_S
        and nothing was published since it became idle, marked ``idle: true`` (until the next
        input): the node's counters after its last input (e.g. the run's last sample) are on
        /diagnostics at once, not at the next heartbeat."""
        a = self.activity()
        now = time.monotonic()
        if a != self._activity_seen:
            self._activity_seen = a
            self._activity_at = now
            self.diag.values.pop("idle", None)
        elif a and now - self._activity_at >= IDLE_REPORT_S:
            # ``idle: true`` from here until the next input (this report and the heartbeats):
            # with a stamp at the run's last sample it is the node's final report (the replay)
            self.diag.set("idle", "true")
            if self.diag.last_publish < self._activity_at + IDLE_REPORT_S:
                self.diag.publish()

    def finished(self) -> bool:
        """Override: True ends the spin loop and the process (exit 0), e.g. replay done."""
        return False

    def exit_code(self) -> int:
        """Override: the process exit code once :meth:`finished` is True (default 0)."""
        return 0

    def failure_code(self) -> int:
        """Override: a nonzero exit code the process ends with however it stops (after its
        :meth:`on_shutdown`; a signal's stop included), e.g. the recorder's foreign data."""
        return 0

    def on_shutdown(self) -> None:
        """Override: called once before the context shuts down (flush files here)."""

    def detach(self, sub: Any) -> None:
        """Take ``sub``'s messages in batches, from :meth:`take_detached` (e.g. in
        :meth:`poll`), instead of one executor callback per message: the executor no longer
        dispatches it (it is out of the node's subscription list that executors read), so a
        message that arrives does not wake the main thread. The subscription stays matched
        and keeps its queue (its QoS depth); the drain at a stop and the teardown include it.
        Call it right after creating ``sub``, before control returns to the executor."""
        self._subscriptions.remove(sub)  # rclpy's Node: the list its executors dispatch from
        self.detached_subscriptions.append(sub)

    def take_detached(self) -> int:
        """Every message queued on the detached subscriptions, each through its callback, in
        the order they arrived (:func:`take_queued`); returns how many."""
        return take_queued(self.detached_subscriptions)

    def destroy_subscription(self, subscription: Any) -> bool:
        if subscription in self.detached_subscriptions:  # back under rclpy's, to be destroyed
            self.detached_subscriptions.remove(subscription)
            self._subscriptions.append(subscription)
        return bool(super().destroy_subscription(subscription))

    def destroy_node(self) -> None:
        while self.detached_subscriptions:
            self._subscriptions.append(self.detached_subscriptions.pop())
        super().destroy_node()  # type: ignore[no-untyped-call]


def _from_cdr(data: bytes, topic: topics.Topic) -> Any:
    """The fields of a serialized message of ``topic`` (see :meth:`HevNode.unpack`)."""
    from hev_ecms_ros import codec

    read = codec.CDR_READERS.get(topic.type)
    fields = read(data) if read is not None else None
    if fields is None:  # another type, or not plain CDR
        from rclpy.serialization import deserialize_message

        fields = deserialize_message(data, topics.msg_class(topic.type))
    return fields


def steady_clock() -> Any:
    """A wall (steady) clock for timers that must run independently of sim time."""
    from rclpy.clock import Clock
    from rclpy.clock_type import ClockType

    return Clock(clock_type=ClockType.STEADY_TIME)


def freeze_start_up_heap() -> None:
    """Collect once, then move every object alive (the modules, rclpy, numba's compiled kernels:
    ~130 000 tracked objects in a node process) out of the garbage collector's view
    (``gc.freeze``). Python's full collection walks every tracked object: 60-70 ms of CPU
    with the four processing nodes' modules loaded (measured on a shared 2-core machine), a
    pause in the middle of some sample's step; after the freeze, 0.01 ms. Frozen objects are
    never collected: start-up garbage is collected before."""
    gc.collect()
    gc.freeze()
