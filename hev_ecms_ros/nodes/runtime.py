"""Node runtime: the :class:`HevNode` base class, the executor and the process main loop
:func:`run_node` (which sets the ament prefix the PyPI wheels do not set, ``hev_ecms_ros.ament``).

A node module (``predictor_node.py`` is the shortest) declares its ``PARAMS``, subclasses
:class:`HevNode`, builds its onboard step with :func:`step_from_config`, subscribes with a
callback that unpacks (``self.unpack(msg, topic, codec.unpack_...)``), calls the step and
publishes what it returns (``self.report`` for what the step rejected), and has
``main(argv) = run_node(TheNode, argv)``.

Shutdown: the first SIGINT or SIGTERM only sets a flag; the node finishes the callback it is
in, the loop ends (exit 0), ``on_shutdown()`` runs, the node is destroyed and the context shut
down, in that order, on the main thread. rclpy's own handlers (which shut the context down from
the signal, and raise KeyboardInterrupt wherever the main thread is) are not installed: a stop
that lands inside a callback then made the callback's publish fail on an invalid context, made
pybind11 raise "Unable to convert call argument" while it converted a message, or raced the
node's own ``try_shutdown`` ("rcl_shutdown already called"), and the node exited 1 with a
traceback (seen in CI, and 2 in 50 stressed ``--timeout`` launches here). A second signal while
the stop is pending interrupts at once (KeyboardInterrupt: a node inside a long callback, e.g.
a first kernel compile, still stops on the launcher's SIGTERM). A node that must not lose
queued messages (the recorder) sets ``drain_on_shutdown=True``: after the stop it takes
whatever is still queued before it shuts down. The clean-up after the loop is bounded: the
node's own ``on_shutdown`` (files closed) within ``SHUTDOWN_GRACE_S``, else every thread's
stack goes to stderr and the process exits 1; then rclpy's teardown within
``TEARDOWN_TIMEOUT_S``, else one warning line and the process ends with the run's own code
(rclpy's ``destroy_node`` was seen to hang under load, the node's work being done).
Signals before the node module is imported: :mod:`hev_ecms_ros.nodes.entry`.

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

import faulthandler
import gc
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import ok, try_shutdown

from hev_ecms_ros import topics
from hev_ecms_ros.ament import add_ament_prefix
from hev_ecms_ros.codec import header_stamp_ns, stamp_ns
from hev_ecms_ros.nodes.diagnostics import Diagnostics
from hev_ecms_ros.nodes.entry import trace
from hev_ecms_ros.nodes.params import (
    EXIT_BAD_PARAMETER,
    InvalidParameter,
    ParamSpec,
    declare_parameters,
    parse_topic_counts,
    resolve_defaults,
)
from hev_ecms_ros.nodes.pubsub import create_publisher, create_subscription

if TYPE_CHECKING:
    # imported where used: ``core.onboard`` loads every onboard step (scipy included), which
    # the replay and the recorder do not need (~0.4 s of CPU at their start-up)
    from hev_ecms_ros.core.onboard import Fallback, Rejected

T = TypeVar("T")

# Parameters every node declares (the start-up handshake, see the module docstring).
COMMON_PARAMS = (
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
# Wall time the node's on_shutdown may take before the stacks are dumped and the process ends
# with exit code 1 (clean exits measured <= 2.2 s on this machine).
SHUTDOWN_GRACE_S = 8.0
# Wall time rclpy's teardown (remove the node, shut the executor down, destroy the node,
# shut the context down) may take on the way out; it takes milliseconds normally.
TEARDOWN_TIMEOUT_S = 3.0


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
        """The node's sim time in ns: its clock with use_sim_time on, else the newest sample
        stamp it handled (:meth:`saw_stamp`)."""
        if bool(self.get_parameter("use_sim_time").value):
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


# Shortest wait passed to ``spin_once`` by :func:`run_node` (s). The EventsExecutor's
# spin_once is asio ``run_one_for``, which with a zero timeout returns without running even a
# ready callback; 1 us makes it "run one ready callback if there is one".
MIN_SPIN_TIMEOUT_S = 1e-6
# ``HEV_ECMS_EXECUTOR=single`` forces the SingleThreadedExecutor (default: events when available).
EXECUTOR_ENV = "HEV_ECMS_EXECUTOR"
# ``HEV_ECMS_PROFILE_DIR=DIR``: every node process profiles itself (cProfile, main thread, from
# ``rclpy.init`` to the end of its clean-up) and writes ``DIR/<node>.<pid>.prof`` at exit
# (read with ``python -m pstats``). Off when unset. ``HEV_ECMS_PROFILE_TIMER``: ``cpu`` (default:
# the main thread's CPU time, so waiting in spin_once or being preempted costs nothing) or
# ``wall``.
PROFILE_ENV = "HEV_ECMS_PROFILE_DIR"
PROFILE_TIMER_ENV = "HEV_ECMS_PROFILE_TIMER"


def _start_profile() -> Any:
    """A running cProfile.Profile when ``$HEV_ECMS_PROFILE_DIR`` is set, else None."""
    if not os.environ.get(PROFILE_ENV):
        return None
    import cProfile

    timer = os.environ.get(PROFILE_TIMER_ENV) or "cpu"
    if timer not in ("cpu", "wall"):
        raise ValueError(f"{PROFILE_TIMER_ENV}: must be 'cpu' or 'wall', got {timer!r}")
    prof = cProfile.Profile(time.thread_time) if timer == "cpu" else cProfile.Profile()
    prof.enable()
    return prof


def _write_profile(prof: Any, name: str) -> None:
    """Stop ``prof`` and write it into ``$HEV_ECMS_PROFILE_DIR`` as ``<name>.<pid>.prof``
    (best effort: a profile that cannot be written is reported on stderr, the exit code stays)."""
    if prof is None:
        return
    prof.disable()
    out = Path(os.environ[PROFILE_ENV]) / f"{name}.{os.getpid()}.prof"
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        prof.dump_stats(str(out))
    except OSError as exc:
        print(f"[WARN] [{name}]: profile not written to {out}: {exc}", file=sys.stderr, flush=True)


def _finish_start_up(node: Any) -> None:
    """What a built node does before it spins: its ``warm_up`` (a failure is logged; the first
    input meets it again and reports it), then the start-up's objects are left out of the
    garbage collector's passes (``gc.freeze``: fewer and shorter pauses per sample)."""
    warm_up = getattr(node, "warm_up", None)
    if warm_up is not None:
        try:
            warm_up()
        except ValueError as exc:
            node.get_logger().warning(f"warm-up failed: {exc}")
    gc.freeze()


def make_executor(kind: str | None = None) -> Any:
    """The executor :func:`run_node` spins: ``rclpy.experimental.EventsExecutor`` (callbacks
    dispatched from middleware events in C++, no wait-set rebuild per spin; measured here at
    about 0.7x the SingleThreadedExecutor's round-trip time) when rclpy has it, otherwise the
    SingleThreadedExecutor. ``kind`` (default ``$HEV_ECMS_EXECUTOR``, else ``events``):
    ``events`` or ``single``."""
    kind = (os.environ.get(EXECUTOR_ENV) or "events") if kind is None else kind
    if kind not in ("events", "single"):
        raise ValueError(f"{EXECUTOR_ENV}: must be 'events' or 'single', got {kind!r}")
    if kind == "events":
        try:
            from rclpy.experimental.events_executor import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor()
    return SingleThreadedExecutor()


def steady_clock() -> Any:
    """A wall (steady) clock for timers that must run independently of sim time."""
    from rclpy.clock import Clock
    from rclpy.clock_type import ClockType

    return Clock(clock_type=ClockType.STEADY_TIME)


def run_node(
    factory: Callable[[list[str]], Any],
    argv: Sequence[str] | None = None,
    *,
    drain_on_shutdown: bool = False,
    drain_idle_s: float = 0.3,
    spin_period_s: float = 0.05,
) -> int:
    """The Jazzy main pattern for one node process; returns the exit code.

    ``factory(argv)`` builds the node after ``rclpy.init`` (argv without the program name, ROS
    args included; use :func:`argv_overrides` to turn plain options into parameters). The node
    spins until SIGINT/SIGTERM (exit 0), until its ``finished()`` returns True (exit
    ``exit_code()``), or until an invalid parameter (exit 2, one error log line). In every
    case ``on_shutdown()`` runs, the node is destroyed and ``rclpy.try_shutdown()`` is called.

    A signal requests the stop, which takes effect after the current callback (a second
    signal: at once); see the module docstring. With ``drain_on_shutdown`` the executor then
    keeps taking messages until none arrived for ``drain_idle_s`` (nothing queued is lost).

    The executor is :func:`make_executor`'s (EventsExecutor when available); the SIGINT/SIGTERM
    handlers it installs are replaced by the node's.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    add_ament_prefix()
    from hev_ecms_ros.nodes.entry import stop_requested

    stop = {"flag": stop_requested()}  # a stop during the imports is not lost

    signalled: list[float] = []  # when the first signal came (the start-up trace)

    def _request(signum: int, frame: Any) -> None:
        if stop["flag"]:
            raise KeyboardInterrupt  # the second signal: stop now
        stop["flag"] = True
        signalled.append(time.time())

    def _install() -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, _request)

    # installed explicitly: a process started in the background by a non-interactive shell
    # inherits SIGINT as ignored (see entry.py)
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    _install()
    profile = _start_profile()
    try:
        rclpy.init(args=["node", *args], signal_handler_options=SignalHandlerOptions.NO)
        trace("rclpy_init")
    except KeyboardInterrupt:
        _write_profile(profile, "node")
        return 0
    node: Any = None
    node_name = "node"
    executor: Any = None
    close_waker: Callable[[], None] | None = None
    code = 0
    try:
        try:
            node = factory(args)
            _finish_start_up(node)
            trace("node_built")
            node_name = str(getattr(node, "get_name", lambda: "node")())
            executor = make_executor()
        except (InvalidParameter, KeyboardInterrupt):
            raise
        except Exception:
            if ok() and not stop["flag"]:
                raise
            # a forced stop arrived while the node was being built
            return 0
        _install()  # the EventsExecutor installs its own SIGINT/SIGTERM handlers: ours again
        close_waker = _wake_on_signal(executor)
        executor.add_node(node)
        finished = getattr(node, "finished", lambda: False)
        poll = getattr(node, "poll", lambda: spin_period_s)
        while ok() and not stop["flag"]:
            if finished():
                code = int(getattr(node, "exit_code", lambda: 0)())
                break
            # >= MIN_SPIN_TIMEOUT_S: the EventsExecutor's spin_once(0) runs nothing at all
            timeout = max(MIN_SPIN_TIMEOUT_S, min(float(poll()), spin_period_s))
            if finished():
                code = int(getattr(node, "exit_code", lambda: 0)())
                break
            try:
                executor.spin_once(timeout_sec=timeout)
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as exc:
                if not stop["flag"]:
                    raise
                _stopped_by(node, exc)  # a forced stop inside a callback
                break
            if finished():
                code = int(getattr(node, "exit_code", lambda: 0)())
                break
        if drain_on_shutdown and ok():
            _drain(node, executor, drain_idle_s)
    except InvalidParameter as exc:
        name = node.get_name() if node is not None else "node"
        print(f"[ERROR] [{name}]: invalid parameter: {exc}", file=sys.stderr, flush=True)
        code = EXIT_BAD_PARAMETER
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        # bounded clean-up: after SHUTDOWN_GRACE_S the stacks go to stderr and the process exits 1
        faulthandler.dump_traceback_later(SHUTDOWN_GRACE_S, exit=True)
        for sig in previous:  # nothing interrupts it (the recorder's flush included)
            signal.signal(sig, _ignore)
        if signalled:
            trace("signal", at=signalled[0])
        trace("stopping")
        if close_waker is not None:
            close_waker()
        try:
            if node is not None:
                hook = getattr(node, "on_shutdown", None)
                if hook is not None:
                    hook()
            trace("on_shutdown_done")
            _write_profile(profile, node_name)  # (HEV_ECMS_PROFILE_DIR only)
            # the node's own work is done (its files closed); what is left is rclpy's, bounded
            # by the thread below (the traceback timer stays as the backstop)
            faulthandler.cancel_dump_traceback_later()
            faulthandler.dump_traceback_later(TEARDOWN_TIMEOUT_S + SHUTDOWN_GRACE_S, exit=True)
            if not _teardown_bounded(node, executor, TEARDOWN_TIMEOUT_S):
                # it hangs: so would the interpreter's exit (its context finalisers); leave
                # now with the run's own code (the node's resources go with the process)
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(code)
            trace("torn_down")
            for signum, handler in previous.items():
                signal.signal(signum, handler)
        finally:
            faulthandler.cancel_dump_traceback_later()
    return code


def _teardown_bounded(node: Any, executor: Any, timeout_s: float) -> bool:
    """rclpy's teardown (the node out of the executor, the executor shut down, the node
    destroyed, the context shut down), given ``timeout_s``. True if it finished; else one
    warning line naming the step it hangs in, and False (the caller exits without it).

    Seen hanging under load: ``destroy_node``, which waits until no executor uses the node
    (1 in ~15 cold runs in an earlier session), and a cold-cache CI run in which the steps
    before it took more than 6 s."""
    import threading

    done = threading.Event()
    step = {"name": "remove_node"}

    def at(name: str) -> None:  # the step now under way (the warning and the start-up trace)
        step["name"] = name
        trace("teardown", name)

    def teardown() -> None:
        try:
            if executor is not None:
                if node is not None:
                    at("remove_node")
                    try:
                        executor.remove_node(node)
                    except Exception:  # best effort on the way out: the node may be gone
                        pass
                at("executor shutdown")
                executor.shutdown(timeout_sec=0.5)
            if node is not None:
                at("destroy_node")
                node.destroy_node()
            at("try_shutdown")
            try_shutdown()
        finally:
            done.set()

    threading.Thread(target=teardown, name="rclpy_teardown", daemon=True).start()
    if done.wait(timeout_s):
        return True
    name = node.get_name() if node is not None else "node"
    print(
        f"[WARN] [{name}]: rclpy's teardown did not finish within {timeout_s:g} s (in "
        f"{step['name']}); exiting without it",
        file=sys.stderr,
        flush=True,
    )
    return False


def _wake_on_signal(executor: Any) -> Callable[[], None]:
    """Wake ``executor`` as soon as a signal arrives; returns the function that undoes it.

    Python runs a signal handler only when the main thread executes Python code, so a
    ``spin_once`` that blocks in C++ (one node of 50 stressed ``--timeout`` launches here sat in
    it for 10 s after the stop) would never see the stop flag. ``signal.set_wakeup_fd`` has the
    C-level handler write the signal number to a socket at once; a thread waiting on it calls
    ``executor.wake()`` (rclpy's thread-safe wake-up, the one its own shutdown uses), the
    ``spin_once`` returns and the main thread runs the handler."""
    import socket
    import threading

    reader, writer = socket.socketpair()
    writer.setblocking(False)
    previous_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)

    def watch() -> None:
        while True:
            try:
                data = reader.recv(64)
            except OSError:
                return
            if not data:  # the writer was closed: done
                return
            try:
                executor.wake()
            except Exception:  # the executor is shutting down
                return

    thread = threading.Thread(target=watch, name="signal_wake", daemon=True)
    thread.start()

    def close() -> None:
        signal.set_wakeup_fd(previous_fd)
        writer.close()
        thread.join(timeout=1.0)
        reader.close()

    return close


def _ignore(signum: int, frame: Any) -> None:
    """A signal during the bounded clean-up: the stop is already under way."""


def _stopped_by(node: Any, exc: Exception) -> None:
    """A forced stop (the second signal) interrupted a callback, which raised ``exc``: one
    warning line, and the node stops as for the signal (exit 0)."""
    print(
        f"[WARN] [{node.get_name()}]: stopped inside a callback ({type(exc).__name__}: {exc})",
        file=sys.stderr,
        flush=True,
    )


def _drain(node: Any, executor: Any, idle_s: float) -> None:
    """Keep executing callbacks until no message arrived for ``idle_s`` seconds, or, once no
    publisher is left on any of the node's subscriptions (its own publishers not counted),
    for ``DRAIN_QUIET_S``.

    Without a matched publisher nothing more can arrive (a reader takes samples only from
    writers it has matched), so what is left is what is queued, taken within the quiet time.
    At the end of a launch every other node has exited before the recorder's stop, and its
    drain ends ~0.05 s after the stop instead of 0.3 s; a publisher still alive (the graph, a
    ``ros2 topic pub``) or one whose participant vanished without notice (matched until its
    lease expires) keeps the ``idle_s`` rule."""
    counter = getattr(node, "messages_received", None)
    last = counter() if callable(counter) else None
    idle_since = time.monotonic()
    while True:
        idle = time.monotonic() - idle_since
        if idle >= idle_s or (idle >= DRAIN_QUIET_S and _publishers_left(node) == 0):
            # the idle time is wall time: a process the scheduler left out for longer (a loaded
            # machine) ends up here with messages still queued, so they are taken now; only
            # when none was left is the drain over
            if _take_queued(node) == 0:
                return
            idle_since = time.monotonic()
        executor.spin_once(timeout_sec=0.02)
        take = getattr(node, "take_detached", None)
        if take is not None:
            take()
        if callable(counter):
            now = counter()
            if now != last:
                last = now
                idle_since = time.monotonic()


# The drain's quiet time once no publisher is left (s): several spins of the executor, each
# taking one ready callback, with nothing received.
DRAIN_QUIET_S = 0.05


def _subscriptions(node: Any) -> list[Any]:
    """``node``'s subscriptions, the detached ones (:meth:`HevNode.detach`) included."""
    return [*node.subscriptions, *getattr(node, "detached_subscriptions", ())]


def _take_queued(node: Any) -> int:
    """Run the callback of every message still queued on ``node``'s subscriptions (the
    detached ones included); returns how many (:func:`take_queued`)."""
    return take_queued(_subscriptions(node))


# Messages one take_queued call collects before it dispatches them (a bound on its memory and
# on how long it keeps sweeping while messages keep arriving)
TAKE_BATCH_MAX = 100000


def take_queued(subscriptions: Sequence[Any]) -> int:
    """Run the callback of every message queued on ``subscriptions``, taken from them directly
    (as rclpy's executors take one: ``handle.take_message``) until none is left; returns how
    many. The queues are swept until one sweep finds all of them empty, then everything taken
    is dispatched in the order it arrived (the middleware's receive timestamp), as the
    executor would have, one at a time: whatever arrives after that sweep arrived after every
    message taken, so successive calls keep the order too. (A subscription destroyed
    meanwhile is skipped.)"""
    from rclpy.exceptions import InvalidHandle
    from rclpy.subscription import Subscription

    batch: list[tuple[int, int, Any, Any]] = []
    more = True
    while more and len(batch) < TAKE_BATCH_MAX:
        more = False
        for sub in list(subscriptions):
            while True:
                try:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                except InvalidHandle:
                    break
                if got is None:
                    break
                more = True
                info = got[1] if len(got) > 1 and isinstance(got[1], dict) else {}
                batch.append((int(info.get("received_timestamp", 0)), len(batch), sub, got))
    batch.sort(key=lambda b: (b[0], b[1]))  # per subscription its queue order when equal
    for _, _, sub, got in batch:
        if sub._callback_type is Subscription.CallbackType.MessageOnly:
            sub.callback(got[0])
        else:
            sub.callback(*got)
    return len(batch)


def _publishers_left(node: Any) -> int:
    """Publishers matched by ``node``'s subscriptions, the node's own publishers not counted
    (a node's subscription matches its own publisher of the topic); -1 if unknown."""
    try:
        own: dict[str, int] = {}
        for pub in node.publishers:
            own[pub.topic_name] = own.get(pub.topic_name, 0) + 1
        return sum(
            max(0, int(sub.get_publisher_count()) - own.get(sub.topic_name, 0))
            for sub in _subscriptions(node)
        )
    except Exception:  # a node without rclpy's endpoint lists: keep the idle rule
        return -1
