"""The graph's nodes composed into one process (``hev-ecms launch --compose``), as a ROS 2
component container runs its components: every node in one rclpy context, spun by one
executor, so numpy, numba's kernels, scipy and rclpy are loaded once instead of once per node.

The nodes are the same classes as in the multi-process graph, built from the same argv
(``--ros-args`` included: each node gets its own ROS arguments, ``cli_args`` without the
global ones, so the handshake parameters, the namespace remaps and a params file apply per
node as they do per process). Their topics, QoS, start-up handshake (``wait_readers`` /
``wait_writers``, ``ready: true`` on /diagnostics) and messages are those of the
multi-process graph; the DDS participant is shared (one per context), so the messages between
them take Fast DDS's intra-process path.

The run (:func:`run_container`), as :func:`hev_ecms_ros.nodes.process.run_node` runs one node:
``rclpy.init`` without rclpy's signal handlers, every node built in the order given (a bad
parameter of any: one error line naming it, exit 2), warmed up, added to the executor
(:func:`~hev_ecms_ros.nodes.process.make_executor`'s). The loop calls each node's ``poll``
when the wait it asked for last time has passed (a node's ``poll`` returns the longest time
it may wait), spins once for at most the shortest of those waits and ends when a node is
``finished`` (the replay after its last sample) or at the first SIGINT/SIGTERM.

The stop: the executor is no longer spun (no node handles input or fires a timer after it,
as no process of a stopped graph does), and the nodes run their ``on_shutdown`` in the
launcher's order for the processes: the replay, the processing nodes, then the recorder, which
first takes what is still queued for it (its ``DRAIN_ON_SHUTDOWN``, run_node's
``drain_on_shutdown``: until nothing arrived for ``DRAIN_IDLE_S``) and closes its recording,
and the Foxglove bridge last. The clean-up is bounded by ``SHUTDOWN_GRACE_S`` and the
process ends without rclpy's teardown, with the run's code (``os._exit``, as a node process
does).

Exit codes (the launch reports them as ``container=<code>``): the code of the node that
finished (the replay's: 0 done, 1 stalled or start-up timeout, 2 bad bag, 3 foreign graph);
0 after SIGINT/SIGTERM, once every node's ``on_shutdown`` ran; 1 when a node's callback or
``on_shutdown`` raised (its traceback in the log; every other node's ``on_shutdown`` still
ran: the recorder took what was queued and closed its recording); 2 for an invalid parameter
of any node; 3 also when the recorder recorded a foreign graph's data (its ``failure_code``).

Run: ``python -m hev_ecms_ros.nodes.entry container --spec JSON``, JSON a list of
``[node, [argv...]]`` (what the launcher writes: :func:`hev_ecms_ros.launcher.node_arguments`'s
arguments per node).
"""

from __future__ import annotations

import argparse
import faulthandler
import importlib
import json
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import ok

from hev_ecms_ros import graph
from hev_ecms_ros.ament import add_ament_prefix
from hev_ecms_ros.nodes import stalldump
from hev_ecms_ros.nodes.entry import trace
from hev_ecms_ros.nodes.params import EXIT_BAD_PARAMETER, InvalidParameter
from hev_ecms_ros.nodes.process import (
    DRAIN_IDLE_S,
    MIN_SPIN_TIMEOUT_S,
    StopGuard,
    _finish_start_up,
    _start_profile,
    _write_profile,
    begin_stop,
    drain_alone,
    make_executor,
    stop_signal_handlers,
)

# node -> (module, class) of the nodes a container can hold (a module's DRAIN_ON_SHUTDOWN:
# its node takes what is still queued before its on_shutdown, as run_node's drain_on_shutdown)
NODE_CLASSES: dict[str, tuple[str, str]] = {
    graph.REPLAY: ("replay_node", "ReplayNode"),
    "history_node": ("history_node", "HistoryNode"),
    "predictor_node": ("predictor_node", "PredictorNode"),
    "ecms_node": ("ecms_node", "EcmsNode"),
    "plant_node": ("plant_node", "PlantNode"),
    graph.RECORDER: ("recorder_node", "RecorderNode"),
    graph.BRIDGE: ("foxglove_bridge", "FoxgloveBridge"),
}
# The longest wait of one spin (s), as run_node's spin_period_s.
SPIN_PERIOD_S = 0.05


@dataclass
class Component:
    """One node of the container: its graph name, the node, when its ``poll`` is next due."""

    name: str
    node: Any
    due: float = 0.0


def node_class(name: str) -> Callable[..., Any]:
    """The node class of graph node ``name`` (its module imported now)."""
    if name not in NODE_CLASSES:
        raise ValueError(f"container: unknown node {name!r}; nodes: {', '.join(NODE_CLASSES)}")
    module, cls = NODE_CLASSES[name]
    found: Callable[..., Any] = getattr(importlib.import_module(f"{__package__}.{module}"), cls)
    return found


def parse_spec(text: str) -> list[tuple[str, list[str]]]:
    """``[[node, [argv...]], ...]`` (JSON) -> [(node, argv)]; ValueError naming what is wrong."""
    try:
        items = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"container: --spec is not JSON: {exc}") from None
    out: list[tuple[str, list[str]]] = []
    if not isinstance(items, list) or not items:
        raise ValueError("container: --spec must be a non-empty list of [node, [argv...]]")
    for item in items:
        ok_item = (
            isinstance(item, list)
            and len(item) == 2
            and isinstance(item[0], str)
            and isinstance(item[1], list)
            and all(isinstance(a, str) for a in item[1])
        )
        if not ok_item:
            raise ValueError(f"container: --spec item {item!r} is not [node, [argv...]]")
        if item[0] not in NODE_CLASSES:
            raise ValueError(
                f"container: unknown node {item[0]!r}; nodes: {', '.join(NODE_CLASSES)}"
            )
        out.append((item[0], list(item[1])))
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise ValueError(f"container: a node is given twice: {names}")
    return out


def stop_order(names: Sequence[str]) -> list[str]:
    """The order the nodes stop in: the replay, the processing nodes, then the observers (the
    recorder, the bridge), which take what the others sent last."""
    first = [n for n in names if n not in graph.OBSERVERS]
    first.sort(key=lambda n: n != graph.REPLAY)
    return first + [n for n in graph.OBSERVERS if n in names]


def run_container(spec: Sequence[tuple[str, Sequence[str]]]) -> int:
    """Run the nodes of ``spec`` ((node, argv) in start order) in this process until one is
    finished or a signal stops them (see the module docstring); ends the process with its
    exit code (``os._exit``) and does not return."""
    from hev_ecms_ros.nodes.entry import stop_requested

    add_ament_prefix()
    stop = {"flag": stop_requested()}
    signalled: list[float] = []
    _install = stop_signal_handlers(stop, signalled)  # the node processes' stop rule

    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    _install()
    profile = _start_profile()  # HEV_ECMS_PROFILE_DIR: as a node process, as container.<pid>
    try:
        rclpy.init(args=["container"], signal_handler_options=SignalHandlerOptions.NO)
        trace("rclpy_init")
    except KeyboardInterrupt:
        _write_profile(profile, graph.CONTAINER)
        return 0
    parts: list[Component] = []
    executor: Any = None
    guard: StopGuard | None = None
    code = 0

    def finish() -> int:
        """Every node's shutdown, on whichever thread stops the process (StopGuard): 1 when
        one did not stop cleanly, else the first nonzero ``failure_code`` of a node (the
        recorder's foreign data), else 0."""
        clean = _stop_all(parts)
        trace("on_shutdown_done")
        if not clean:
            return 1
        codes = (int(getattr(p.node, "failure_code", lambda: 0)()) for p in parts)
        return next((c for c in codes if c), 0)

    building = ""
    try:
        try:
            for name, argv in spec:
                building = name
                cls = node_class(name)
                node = cls(list(argv), cli_args=list(argv), use_global_arguments=False)
                parts.append(Component(name, node))
            building = ""
            for part in parts:
                _finish_start_up(part.node)
            trace("node_built")
            stalldump.start_from_env(graph.CONTAINER)  # (HEV_ECMS_STALL_DUMP only)
            executor = make_executor()
        except (InvalidParameter, KeyboardInterrupt):
            raise
        except Exception:
            if ok() and not stop["flag"]:
                raise
            return 0  # a forced stop arrived while the nodes were being built
        _install()  # the EventsExecutor installs its own SIGINT/SIGTERM handlers: ours again
        guard = StopGuard(executor, finish, signalled)
        for part in parts:
            executor.add_node(part.node)
        code = _spin(parts, executor, stop)
    except InvalidParameter as exc:
        print(f"[ERROR] [{building or 'container'}]: invalid parameter: {exc}", file=sys.stderr)
        code = EXIT_BAD_PARAMETER
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        failure = sys.exc_info()[1]
        if guard is not None:
            guard.claim_or_wait()  # the main thread stops the process from here on
        begin_stop(previous, signalled, guard.close if guard is not None else None)
        try:
            stopped = finish()
            _write_profile(profile, graph.CONTAINER)
            trace("exit")
            if isinstance(failure, SystemExit):
                raise failure  # argparse's --help (0) or usage error (2) of a node's options
            if failure is not None:
                traceback.print_exception(failure)
                code = 1
            if stopped == 1:
                code = 1
            elif stopped:
                code = code or stopped
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        finally:
            faulthandler.cancel_dump_traceback_later()
    return code


def _spin(parts: Sequence[Component], executor: Any, stop: dict[str, bool]) -> int:
    """The spin loop: until a node is finished (its exit code) or the stop flag (0)."""
    while ok() and not stop["flag"]:
        done = _finished(parts)
        if done is not None:
            return done
        now = time.monotonic()
        wait = SPIN_PERIOD_S
        for part in parts:
            if now >= part.due:
                poll = getattr(part.node, "poll", None)
                part.due = now + (float(poll()) if poll is not None else SPIN_PERIOD_S)
            wait = min(wait, part.due - now)
        done = _finished(parts)
        if done is not None:
            return done
        try:
            executor.spin_once(timeout_sec=max(MIN_SPIN_TIMEOUT_S, wait))
        except (KeyboardInterrupt, ExternalShutdownException):
            raise
        except Exception as exc:
            if not stop["flag"]:
                raise
            # a forced stop (the second signal) inside a callback: stopped as for the signal
            print(
                f"[WARN] [container]: stopped inside a callback ({type(exc).__name__}: {exc})",
                file=sys.stderr,
                flush=True,
            )
            return 0
    return 0


def _finished(parts: Sequence[Component]) -> int | None:
    """The exit code of the first node that is finished (None: none is)."""
    for part in parts:
        finished = getattr(part.node, "finished", None)
        if finished is not None and finished():
            return int(getattr(part.node, "exit_code", lambda: 0)())
    return None


def _stop_all(parts: Sequence[Component]) -> bool:
    """Every node's ``on_shutdown`` in :func:`stop_order`, the executor no longer spun (no
    node handles input or fires a timer after the stop, as a stopped process); a node that
    drains (the recorder) first takes what is still queued for it (process.drain_alone).
    One node's failure there (its traceback on stderr) does not skip the others' shutdown;
    returns False when there was one."""
    by_name = {p.name: p.node for p in parts}
    clean = True
    for name in stop_order(list(by_name)):
        node = by_name[name]
        try:
            if _drains(name):
                drain_alone(node, DRAIN_IDLE_S)
            hook = getattr(node, "on_shutdown", None)
            if hook is not None:
                hook()
        except Exception as exc:
            print(f"[ERROR] [{name}]: on_shutdown failed:", file=sys.stderr, flush=True)
            traceback.print_exception(exc)
            clean = False
    return clean


def _drains(name: str) -> bool:
    """Whether node ``name`` drains its queues at the stop (its module's DRAIN_ON_SHUTDOWN)."""
    module = importlib.import_module(f"{__package__}.{NODE_CLASSES[name][0]}")
    return bool(getattr(module, "DRAIN_ON_SHUTDOWN", False))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="container", description="run the graph's nodes in one process (launch --compose)"
    )
    ap.add_argument("--spec", required=True, help="JSON: [[node, [argv...]], ...] in start order")
    args = ap.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        spec = parse_spec(args.spec)
    except ValueError as exc:
        print(f"[ERROR] [container]: {exc}", file=sys.stderr, flush=True)
        return EXIT_BAD_PARAMETER
    return run_container(spec)


if __name__ == "__main__":
    sys.exit(main())
