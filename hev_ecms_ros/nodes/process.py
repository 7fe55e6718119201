"""The process around one node: :func:`run_node` (the Jazzy main pattern), its signals, the
bounded clean-up, the drain of what is still queued, the executor and per-process profiling.
The node itself (parameters, endpoints, readiness, diagnostics) is
:class:`hev_ecms_ros.nodes.runtime.HevNode`; a node module takes both from ``runtime``.

:func:`run_node` sets the ament prefix the PyPI wheels do not set (``hev_ecms_ros.ament``),
calls ``rclpy.init`` without rclpy's signal handlers, builds the node, warms it up and spins it.

Shutdown: the first SIGINT or SIGTERM only sets a flag; the node finishes the callback it is
in, the loop ends (exit 0), ``on_shutdown()`` runs on the main thread and the process ends.
rclpy's own handlers are not installed: they shut the
context down from the signal and raise KeyboardInterrupt wherever the main thread is, so a stop
that lands inside a callback would make the callback's publish fail on an invalid context, make
pybind11 raise "Unable to convert call argument" while it converts a message, or race the
node's own ``try_shutdown`` ("rcl_shutdown already called"), and the node would exit 1 with a
traceback (docs/reliability.md, "Stops under load"). A SIGTERM while the stop is pending
interrupts at once (KeyboardInterrupt: a node inside a long callback, e.g. a first kernel
compile, still stops on the launcher's SIGTERM); a repeated SIGINT does not: Ctrl-C on a launch
gives every node one SIGINT from the terminal and a second one from the launcher's ordered
stop, which must not cut the callback the node is finishing (docs/reliability.md, "Stops: the
campaign"). A node that must not lose queued messages
(the recorder) passes ``drain_on_shutdown=True``: after the stop it takes whatever is still
queued before it shuts down, and no further signal cuts that drain short (it ends by its idle
rule, :func:`_drain`). The clean-up after the loop is bounded: the node's own
``on_shutdown`` (files closed) within ``SHUTDOWN_GRACE_S``, else every thread's stack goes to
stderr and the process exits 1; then the process ends at once with the run's own code, without
rclpy's teardown (``destroy_node`` can hang holding the GIL, or segfault, after the node's work
is done: docs/reliability.md, "Stops under load"). Signals before the node module is imported:
:mod:`hev_ecms_ros.nodes.entry`.

A stop that the main thread cannot begin: Python runs a signal handler only when the main
thread executes Python code, and a call into the middleware can block it for whole seconds (a
publish towards a process that has just died, in Fast DDS's shared-memory transport:
docs/reliability.md, "Stops: the campaign"). The process's signal thread (:class:`StopGuard`)
sees every signal at once; if the main thread has not begun the stop within ``TAKEOVER_S`` of
the first SIGINT/SIGTERM, the signal thread does the node's own shutdown itself (the drain, then
``on_shutdown``: the recording closed) and ends the process with exit code 0 (or the node's
``failure_code``), leaving the blocked call behind. That needs the blocked call to have
released the GIL, which the nodes' publishers do
(:class:`hev_ecms_ros.nodes.pubsub.GilFreePublisher`).
"""

from __future__ import annotations

import faulthandler
import gc
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import ok

from hev_ecms_ros.ament import add_ament_prefix
from hev_ecms_ros.nodes import stalldump
from hev_ecms_ros.nodes.entry import exit_process, request_stop, trace
from hev_ecms_ros.nodes.memtrace import MemTrace, start_from_env
from hev_ecms_ros.nodes.params import EXIT_BAD_PARAMETER, InvalidParameter
from hev_ecms_ros.nodes.pubsub import take_queued

# Wall time the node's on_shutdown may take before the stacks are dumped and the process ends
# with exit code 1 (a clean exit takes a few seconds at most, docs/reliability.md).
SHUTDOWN_GRACE_S = 8.0

# The drain's idle time at a stop (s): no message arrived for this long, nothing is left.
DRAIN_IDLE_S = 0.3

# Time after the first SIGINT/SIGTERM by which the main thread must have begun the stop, else
# the signal thread stops the node (StopGuard), s. A stop begins within one spin period
# (0.05 s) plus the callback under way (milliseconds; the slowest node of a 135-run stop
# campaign was down 0.69 s after the stop, exit included); the blocking it bounds is whole
# seconds (the shared-memory health check, 1 s each, docs/reliability.md "Stops: the campaign").
TAKEOVER_S = 0.5
# Poll period of drain_alone when nothing was queued, s.
DRAIN_POLL_S = 0.01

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


def stop_signal_handlers(stop: dict[str, bool], signalled: list[float]) -> Callable[[], None]:
    """The stop rule of a node process (module docstring), for :func:`run_node` and the
    container: the first SIGINT or SIGTERM sets ``stop["flag"]`` and records its time in
    ``signalled``; a repeated SIGINT changes nothing (a Ctrl-C reaches every process of a
    launch from the terminal and again from the launcher's ordered stop); a SIGTERM while the
    stop is pending stops at once (KeyboardInterrupt). Returns the function that installs the
    handlers (again after an executor installed its own)."""

    def _request(signum: int, frame: Any) -> None:
        if stop["flag"]:
            if signum == signal.SIGTERM:
                raise KeyboardInterrupt  # SIGTERM while the stop is pending: stop now
            return  # a repeated SIGINT: the stop is under way
        stop["flag"] = True
        signalled.append(time.time())
        request_stop()  # the node's reports end here (Diagnostics.publish)

    def _install() -> None:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, _request)

    return _install


def begin_stop(
    signals: Iterable[int], signalled: Sequence[float], close_waker: Callable[[], None] | None
) -> None:
    """The first steps of a process's stop, for :func:`run_node` and the container: the
    clean-up is bounded (after SHUTDOWN_GRACE_S the stacks go to stderr and the process exits
    1), no signal interrupts it any more (the recorder's flush included), the start-up trace
    gets the first signal's time and ``stopping``, and the executor's signal waker is closed."""
    stalldump.stop_running()  # (HEV_ECMS_STALL_DUMP only) before the bound takes the timer
    faulthandler.dump_traceback_later(SHUTDOWN_GRACE_S, exit=True)
    for sig in signals:
        signal.signal(sig, _ignore)
    if signalled:
        trace("signal", at=signalled[0])
    trace("stopping")
    if close_waker is not None:
        close_waker()


def run_node(
    factory: Callable[[list[str]], Any],
    argv: Sequence[str] | None = None,
    *,
    drain_on_shutdown: bool = False,
    drain_idle_s: float = DRAIN_IDLE_S,
    spin_period_s: float = 0.05,
) -> int:
    """The Jazzy main pattern for one node process: it ends the process with its exit code.

    ``factory(argv)`` builds the node after ``rclpy.init`` (argv without the program name, ROS
    args included; use :func:`argv_overrides` to turn plain options into parameters). The node
    spins until SIGINT/SIGTERM (exit 0), until its ``finished()`` returns True (exit
    ``exit_code()``), or until an invalid parameter (exit 2, one error log line). In every
    case ``on_shutdown()`` runs and the process ends with that code, or with the node's
    ``failure_code()`` when that is nonzero and the code 0 (``os._exit``: rclpy's teardown is
    not run, see the module docstring); it does not return.

    A signal requests the stop, which takes effect after the current callback (a SIGTERM
    after it: at once); see the module docstring. With ``drain_on_shutdown`` the executor then
    keeps taking messages until none arrived for ``drain_idle_s`` (nothing queued is lost).

    The executor is :func:`make_executor`'s (EventsExecutor when available); the SIGINT/SIGTERM
    handlers it installs are replaced by the node's.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    add_ament_prefix()
    from hev_ecms_ros.nodes.entry import stop_requested

    stop = {"flag": stop_requested()}  # a stop during the imports is not lost

    signalled: list[float] = []  # when the first signal came (the start-up trace)
    _install = stop_signal_handlers(stop, signalled)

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
    memtrace: MemTrace | None = None
    executor: Any = None
    guard: StopGuard | None = None
    code = 0

    def finish() -> int:
        """The node's own shutdown, on whichever thread stops the process (StopGuard)."""
        if drain_on_shutdown and guard is not None and guard.taken_over:
            drain_alone(node, drain_idle_s)  # the executor is the blocked main thread's
        hook = getattr(node, "on_shutdown", None)
        if hook is not None:
            hook()
        trace("on_shutdown_done")
        if memtrace is not None:
            memtrace.finish()
        return int(getattr(node, "failure_code", lambda: 0)())

    try:
        try:
            node = factory(args)
            _finish_start_up(node)
            trace("node_built")
            node_name = str(getattr(node, "get_name", lambda: "node")())
            memtrace = start_from_env(node_name)  # (HEV_ECMS_MEMTRACE only)
            stalldump.start_from_env(node_name)  # (HEV_ECMS_STALL_DUMP only)
            executor = make_executor()
        except (InvalidParameter, KeyboardInterrupt):
            raise
        except Exception:
            if ok() and not stop["flag"]:
                raise
            # a forced stop arrived while the node was being built
            return 0
        _install()  # the EventsExecutor installs its own SIGINT/SIGTERM handlers: ours again
        guard = StopGuard(executor, finish, signalled)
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
        guard.claim_or_wait()  # the main thread stops the process from here on
        if drain_on_shutdown and ok():
            # no further signal cuts the drain short (it is bounded by its idle rule)
            for sig in previous:
                signal.signal(sig, _ignore)
            _drain(node, executor, drain_idle_s)
    except InvalidParameter as exc:
        name = node.get_name() if node is not None else "node"
        print(f"[ERROR] [{name}]: invalid parameter: {exc}", file=sys.stderr, flush=True)
        code = EXIT_BAD_PARAMETER
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        # an exception on its way out of the loop (a bug in a callback) is the run's failure
        failure = sys.exc_info()[1]
        if guard is not None:
            guard.claim_or_wait()
        begin_stop(previous, signalled, guard.close if guard is not None else None)
        try:
            code = finish() or code
            _write_profile(profile, node_name)  # (HEV_ECMS_PROFILE_DIR only)
            # The node's own work is done (its files closed, nothing left to publish). rclpy's
            # teardown (remove the node, shut the executor down, destroy the node, shut the
            # context down) is not run: under load it can hang holding the GIL, so no Python
            # timer can end it, and it has segfaulted in destroy_node (docs/reliability.md,
            # "Stops under load"). The process ends here with the run's own code; the kernel
            # frees its sockets and memory, and peers drop its DDS participant at the end of
            # its lease (config/fastdds_discovery.xml).
            trace("exit")
            if isinstance(failure, SystemExit):
                raise failure  # argparse's --help (0) or usage error (2): its own code
            if failure is not None:
                traceback.print_exception(failure)
                code = 1
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        finally:
            faulthandler.cancel_dump_traceback_later()
    return code


class StopGuard:
    """The process's signal thread (module docstring), from the executor's creation to the
    stop: ``signal.set_wakeup_fd`` has the C-level handler write each signal's number to a
    socket at once, whatever the main thread is doing; this thread reads it and

    * wakes the executor (``executor.wake()``, rclpy's thread-safe wake-up), so that a
      ``spin_once`` blocked in C++ returns and the main thread runs the Python handler;
    * at the first SIGINT/SIGTERM, gives the main thread ``TAKEOVER_S`` to begin the stop
      (:meth:`claim_or_wait`); if it has not, it runs ``finish`` (the node's own shutdown,
      returning the exit code) itself and ends the process with that code, without waiting
      for the main thread's blocked call. Whoever claims first does the stop; the other waits
      for the process to end.

    Signals land on this thread only when it can take the GIL: a call that blocks holding it
    blocks this thread too (the nodes' publishers release it, pubsub.GilFreePublisher)."""

    def __init__(
        self, executor: Any, finish: Callable[[], int], signalled: Sequence[float]
    ) -> None:
        self.executor, self.finish, self.signalled = executor, finish, signalled
        self.taken_over = False
        self._claim = threading.Lock()
        self._mine = False  # the main thread claimed the stop
        self._reader, self._writer = socket.socketpair()
        self._writer.setblocking(False)
        self._previous_fd = signal.set_wakeup_fd(self._writer.fileno(), warn_on_full_buffer=False)
        self._first: float | None = None
        self._thread = threading.Thread(target=self._watch, name="signal_guard", daemon=True)
        self._thread.start()

    def _watch(self) -> None:
        stops = {int(signal.SIGINT), int(signal.SIGTERM)}
        while True:
            try:
                data = self._reader.recv(64)
            except OSError:
                return
            if not data:  # the writer was closed: done
                return
            try:
                self.executor.wake()
            except Exception:  # the executor is shutting down
                pass
            if self._first is None and stops.intersection(data):
                self._first = time.time()
                threading.Thread(target=self._deadline, name="stop_deadline", daemon=True).start()

    def _deadline(self) -> None:
        time.sleep(TAKEOVER_S)
        if not self._claim.acquire(blocking=False):
            return  # the main thread is stopping the process
        self.taken_over = True
        stalldump.stop_running()
        faulthandler.dump_traceback_later(SHUTDOWN_GRACE_S, exit=True)
        request_stop()  # no report from here on (Diagnostics.publish)
        trace("signal", at=self.signalled[0] if self.signalled else self._first)
        trace("stopping", "signal thread")
        print(
            f"[WARN] [process]: the main thread did not begin the stop within {TAKEOVER_S} s of "
            "the signal (a blocked call); the signal thread stops the node",
            file=sys.stderr,
            flush=True,
        )
        code = 1
        try:
            code = self.finish()
        except BaseException:
            traceback.print_exc()
        trace("exit")
        exit_process(code)

    def claim_or_wait(self) -> None:
        """The main thread begins the stop: it claims it (again: nothing), or, when the signal
        thread has, waits for it to end the process."""
        if self._mine:
            return
        if self._claim.acquire(blocking=False):
            self._mine = True
            return
        threading.Event().wait()  # the signal thread ends the process (os._exit)

    def close(self) -> None:
        """Undo the wake-up (the main thread's stop, :func:`begin_stop`)."""
        signal.set_wakeup_fd(self._previous_fd)
        self._writer.close()
        self._thread.join(timeout=1.0)
        self._reader.close()


def drain_alone(node: Any, idle_s: float) -> None:
    """Take every message queued on ``node``'s subscriptions, through its callbacks, until none
    arrived for ``idle_s``: the drain without the executor (the container's, whose other
    nodes must not run meanwhile, and the signal thread's, whose executor is the blocked
    main thread's). The node's ``messages_received`` (the recorder's) bounds it while a
    publisher outside the process keeps sending."""
    counter = getattr(node, "messages_received", None)
    last = counter() if callable(counter) else None
    idle_since = time.monotonic()
    while time.monotonic() - idle_since < idle_s:
        taken = _take_queued(node)
        now = counter() if callable(counter) else None
        if (taken and counter is None) or now != last:
            last = now
            idle_since = time.monotonic()
        if not taken:
            time.sleep(DRAIN_POLL_S)


def _ignore(signum: int, frame: Any) -> None:
    """A signal during the bounded clean-up: the stop is already under way."""


def _stopped_by(node: Any, exc: Exception) -> None:
    """A forced stop (a SIGTERM after the stop) interrupted a callback, which raised ``exc``: one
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
