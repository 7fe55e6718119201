"""Stack dumps of a process whose Python threads are held up, for finding the call that delays a
stop (docs/reliability.md, "Stops: the campaign"). Off unless ``$HEV_ECMS_STALL_DUMP`` is set:
nothing is started then.

``HEV_ECMS_STALL_DUMP=DIR`` (optionally ``DIR:SECONDS``, default 1 s): from the time the node
is built until its stop begins, a thread re-arms :func:`faulthandler.dump_traceback_later`
every tenth of SECONDS. Python code, on any thread, lets that thread run at least every few
milliseconds (the interpreter's switch interval), so the dump fires only when no Python thread
has run for SECONDS: a call into C that holds the GIL that long (an rclpy call blocked in the
middleware, which also keeps the signal handler from running). faulthandler's own watchdog
thread writes every thread's Python stack without the GIL, to ``DIR/<node>.<pid>.stalls``,
one dump per stall (it re-arms once the process runs again). At the stop
(:func:`stop_running`) the re-arming ends and the stop's own bound (``SHUTDOWN_GRACE_S``,
nodes/process.py) takes faulthandler's timer over.
"""

from __future__ import annotations

import faulthandler
import os
import threading
import time
from pathlib import Path
from typing import IO

STALL_DUMP_ENV = "HEV_ECMS_STALL_DUMP"
DEFAULT_STALL_S = 1.0


class StallDump:
    """The re-arming thread (see the module docstring); :meth:`stop` before the stop's own
    ``dump_traceback_later``."""

    def __init__(self, out: IO[str], stall_s: float) -> None:
        self.out, self.stall_s = out, stall_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="stall_dump", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            faulthandler.dump_traceback_later(self.stall_s, file=self.out)
            # a stall ends here: the next line marks when the process ran again
            before = time.monotonic()
            self._stop.wait(self.stall_s / 10.0)
            late = time.monotonic() - before - self.stall_s / 10.0
            if late >= self.stall_s:
                print(
                    f"stall ended after {late + self.stall_s / 10.0:.3f} s at {time.time():.6f}",
                    file=self.out,
                    flush=True,
                )

    def stop(self) -> None:
        """Stop re-arming and cancel the pending dump (before the stop arms its own bound)."""
        self._stop.set()
        self._thread.join(timeout=1.0)
        faulthandler.cancel_dump_traceback_later()


_RUNNING: list[StallDump] = []


def stop_running() -> None:
    """Stop the process's :class:`StallDump`, if one runs (the stop's first step)."""
    while _RUNNING:
        _RUNNING.pop().stop()


def start_from_env(node: str) -> StallDump | None:
    """A running :class:`StallDump` when ``$HEV_ECMS_STALL_DUMP`` is set, else None."""
    value = os.environ.get(STALL_DUMP_ENV)
    if not value:
        return None
    where, _, seconds = value.partition(":")
    stall_s = float(seconds) if seconds else DEFAULT_STALL_S
    if not stall_s > 0.0:
        raise ValueError(f"{STALL_DUMP_ENV}: the stall time must be > 0 s, got {seconds!r}")
    path = Path(where) / f"{node}.{os.getpid()}.stalls"
    path.parent.mkdir(parents=True, exist_ok=True)
    out = open(path, "a", buffering=1)
    print(f"armed {stall_s} s at {time.time():.6f}", file=out, flush=True)
    dump = StallDump(out, stall_s)
    _RUNNING.append(dump)
    return dump
