"""HEV_ECMS_STALL_DUMP (hev_ecms_ros.nodes.stalldump): a dump names the call that held the GIL,
and a process whose Python threads keep running writes none."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

SCRIPT = """
import ctypes, sys, time
from hev_ecms_ros.nodes import stalldump

stalldump.start_from_env("probe")
def held_in_c():  # a C call that keeps the GIL (PyDLL does not release it) for 1.5 s
    ctypes.PyDLL(None).usleep(1500000)
def busy_in_python(seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass
busy_in_python(1.5) if sys.argv[1] == "python" else held_in_c()
time.sleep(0.3)
stalldump.stop_running()
"""


def _run(kind: str, tmp_path: Path) -> str:
    env = dict(os.environ, HEV_ECMS_STALL_DUMP=f"{tmp_path}:0.5")
    subprocess.run([sys.executable, "-c", SCRIPT, kind], env=env, check=True, timeout=60)
    (dump,) = tmp_path.glob("probe.*.stalls")
    return dump.read_text()


def test_a_call_holding_the_gil_is_dumped_with_its_caller(tmp_path: Path) -> None:
    text = _run("c", tmp_path)
    assert "Timeout" in text and "in held_in_c" in text, text
    assert "stall ended after" in text, text


def test_python_code_that_runs_long_is_no_stall(tmp_path: Path) -> None:
    text = _run("python", tmp_path)
    assert "Timeout" not in text, text
