"""The node executables' entry points (``setup.py`` console scripts, ``ros2 run``, and
``python -m hev_ecms_ros.nodes.entry <node>``; ``... entry container``: every node in one
process, hev_ecms_ros.nodes.container): signal set-up before any heavy import.

A process started in the background by a non-interactive shell (``cmd &``, and every child it
spawns) inherits SIGINT as *ignored*. Python then installs no SIGINT handler, and a SIGINT that
arrives while the node still imports numpy/scipy/rclpy is discarded by the kernel: the node
later spins forever (measured: 7 hangs in 60 such launches). So the very first thing here, before
the node module is imported, is to give SIGINT Python's handler back, and a stop during the
imports (KeyboardInterrupt, or SIGTERM) ends the process with exit code 0 and no traceback.

SIGUSR1 dumps every thread's stack to stderr (the node's log): the launcher asks for it before
it escalates to SIGKILL. After the node's main returns, stdio is flushed and the process ends
with ``os._exit``: interpreter finalisation (which stalled for seconds in one measured run) is
not waited for.
"""

from __future__ import annotations

import faulthandler
import importlib
import os
import signal
import sys
import time
from collections.abc import Callable
from typing import Any

# ``HEV_ECMS_STARTUP_TRACE=1``: every node writes ``startup-trace: <phase> <epoch s>`` lines to
# stderr (its log) at each start-up phase and, on the way out, at the stop (``signal``: the first
# SIGINT/SIGTERM; ``stopping``: the spin loop ended; ``on_shutdown_done``; ``exit``: the process
# ends, without rclpy's teardown, nodes/process.py). ``python -m benchmarks
# graph`` prints them as a timeline. Off when unset.
TRACE_ENV = "HEV_ECMS_STARTUP_TRACE"


class _Stop(BaseException):
    """Raised by the start-up SIGTERM handler (the node has not installed its own yet)."""


_stop_requested = {"flag": False}


def _on_int(signum: int, frame: Any) -> None:
    _stop_requested["flag"] = True
    raise KeyboardInterrupt


def _on_term(signum: int, frame: Any) -> None:
    _stop_requested["flag"] = True
    raise _Stop()


def trace(phase: str, detail: str = "", at: float | None = None) -> None:
    """One ``startup-trace: <phase> <epoch s> [detail]`` line (see ``TRACE_ENV``), the time
    ``at`` or now; nothing when the variable is unset."""
    if os.environ.get(TRACE_ENV):
        when = time.time() if at is None else at
        text = f"startup-trace: {phase} {when:.6f} {detail}".rstrip()
        print(text, file=sys.stderr, flush=True)


def _process_start_epoch() -> float | None:
    """When the kernel created this process (epoch s, clock-tick resolution), Linux only."""
    try:
        with open("/proc/self/stat") as fh:
            stat = fh.read()
        with open("/proc/uptime") as fh:
            uptime = float(fh.read().split()[0])
        ticks = int(stat[stat.rindex(")") + 2 :].split()[19])
    except (OSError, ValueError, IndexError):
        return None
    return time.time() - (uptime - ticks / os.sysconf("SC_CLK_TCK"))


def stop_requested() -> bool:
    """This process's stop was requested: a SIGINT/SIGTERM arrived, before the node's runtime
    took the signals over or after (:func:`request_stop`). Before: its KeyboardInterrupt may
    have been swallowed (Python ignores an exception raised in some import-machinery
    callbacks, "Exception ignored in ... _get_module_lock"), and the runtime then stops at once
    instead of running until the launcher's next signal. After: the nodes' reports end
    (``Diagnostics.publish``)."""
    return _stop_requested["flag"]


def request_stop() -> None:
    """Record that this process's stop was requested (the runtime's signal handlers call it):
    :func:`stop_requested` is True from then on, for every node of the process."""
    _stop_requested["flag"] = True


def prepare_signals() -> None:
    """SIGINT -> KeyboardInterrupt (also when inherited as ignored), SIGTERM -> a clean stop,
    SIGUSR1 -> stack dump. The node's runtime replaces the first two by rclpy's handlers."""
    signal.signal(signal.SIGINT, _on_int)
    signal.signal(signal.SIGTERM, _on_term)
    if hasattr(signal, "SIGUSR1"):
        faulthandler.register(signal.SIGUSR1, all_threads=True)


def run(node: str, argv: list[str] | None = None) -> int:
    """Import ``hev_ecms_ros.nodes.<node>`` and run its ``main``; a stop while importing or
    starting is exit code 0 (an interrupted C-extension import surfaces as an ImportError, so
    any error after a stop request counts as the stop)."""
    prepare_signals()  # first: nothing imported by this module so far is heavy
    if os.environ.get(TRACE_ENV):
        start = _process_start_epoch()
        if start is not None:
            trace("exec", at=start)
        trace("entry")
    try:
        from hev_ecms_ros.graph import BRIDGE, CONTAINER, PROCESSING_NODES, RECORDER, REPLAY

        nodes = (REPLAY, *PROCESSING_NODES, RECORDER, BRIDGE, CONTAINER)
        if node not in nodes:
            print(f"unknown node {node!r}; nodes: {', '.join(nodes)}", file=sys.stderr)
            return 2
        module = importlib.import_module(f"hev_ecms_ros.nodes.{node}")
        trace("imported")
    except BaseException:
        if _stop_requested["flag"]:
            return 0
        raise
    main: Callable[[list[str] | None], int] = module.main
    try:
        return int(main(argv))
    except (KeyboardInterrupt, _Stop):
        return 0


def exit_process(code: int) -> None:
    """Flush stdout and stderr, then end the process with ``code`` at once (``os._exit``: no
    interpreter teardown, no rclpy teardown)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _console(node: str) -> Callable[[], None]:
    def entry() -> None:
        exit_process(run(node))

    entry.__name__ = node
    return entry


replay_node = _console("replay_node")
history_node = _console("history_node")
predictor_node = _console("predictor_node")
ecms_node = _console("ecms_node")
plant_node = _console("plant_node")
recorder_node = _console("recorder_node")
foxglove_bridge = _console("foxglove_bridge")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        print("usage: python -m hev_ecms_ros.nodes.entry NODE [args]")
        exit_process(2)
    exit_process(run(sys.argv[1], sys.argv[2:]))
