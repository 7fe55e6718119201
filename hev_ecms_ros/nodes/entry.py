"""The node executables' entry points (``setup.py`` console scripts, ``ros2 run``, and
``python -m hev_ecms_ros.nodes.entry <node>``): signal set-up before any heavy import.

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
from collections.abc import Callable
from typing import Any

NODES = (
    "replay_node",
    "history_node",
    "predictor_node",
    "ecms_node",
    "plant_node",
    "recorder_node",
)


class _Stop(BaseException):
    """Raised by the start-up SIGTERM handler (the node has not installed its own yet)."""


def prepare_signals() -> None:
    """SIGINT -> KeyboardInterrupt (also when inherited as ignored), SIGTERM -> a clean stop,
    SIGUSR1 -> stack dump. The node's runtime replaces the first two by rclpy's handlers."""
    signal.signal(signal.SIGINT, signal.default_int_handler)

    def _on_term(signum: int, frame: Any) -> None:
        raise _Stop()

    signal.signal(signal.SIGTERM, _on_term)
    if hasattr(signal, "SIGUSR1"):
        faulthandler.register(signal.SIGUSR1, all_threads=True)


def run(node: str, argv: list[str] | None = None) -> int:
    """Import ``hev_ecms_ros.nodes.<node>`` and run its ``main``; a stop while importing or
    starting is exit code 0."""
    if node not in NODES:
        print(f"unknown node {node!r}; nodes: {', '.join(NODES)}", file=sys.stderr)
        return 2
    prepare_signals()
    try:
        module = importlib.import_module(f"hev_ecms_ros.nodes.{node}")
        main: Callable[[list[str] | None], int] = module.main
        return int(main(argv))
    except (KeyboardInterrupt, _Stop):
        return 0


def _exit(code: int) -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _console(node: str) -> Callable[[], None]:
    def entry() -> None:
        _exit(run(node))

    entry.__name__ = node
    return entry


replay_node = _console("replay_node")
history_node = _console("history_node")
predictor_node = _console("predictor_node")
ecms_node = _console("ecms_node")
plant_node = _console("plant_node")
recorder_node = _console("recorder_node")


if __name__ == "__main__":
    if len(sys.argv) < 2:
        print(f"usage: python -m hev_ecms_ros.nodes.entry NODE [args]; nodes: {NODES}")
        _exit(2)
    _exit(run(sys.argv[1], sys.argv[2:]))
