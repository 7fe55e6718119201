"""`hev-ecms launch --live` fed by a stand-in receiver driver (`hev-ecms play-nmea`) that plays a
real NMEA log (test/data/drives/genivi_munich_petuelring.nmea, MPL-2.0, see the README there) at
5 Hz in real time, each message stamped with the system clock when sent, with send jitter and the
velocity 10 ms after its fix (as nmea_navsat_driver stamps the GGA and the RMC of one epoch).

The counts are checked against the player's own report and an independent reader (rosbags) of
the recording: every 1 Hz model sample of the time fed has its /hev/battery, nothing is lost
between /hev/demand and /hev/battery, every node exits 0 on SIGINT, and the nodes without a
sample stamp of their own (predictor, recorder) stamp their /diagnostics on the system clock.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from benchmarks.bench_stops import node_children
from hev_ecms_ros.launch_options import BACKGROUND_NODES, LIVE_BACKGROUND_NICE
from test.conftest import REPO, VENV_BIN, Procs

NMEA = REPO / "test" / "data" / "drives" / "genivi_munich_petuelring.nmea"
NODES = ("history_node", "predictor_node", "ecms_node", "plant_node", "recorder_node")
RATE_HZ = 5.0
FED_S = 15.0  # s of the log fed: the checks are per sample (15 model samples, 75 epochs)
SKIPPED = 16  # Quality.SKIPPED of the /hev/demand quality column


def _wait_ready(logs: Path, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        ready = [
            n
            for n in NODES
            if (logs / f"{n}.log").exists()
            and "ready: every endpoint matched" in (logs / f"{n}.log").read_text(errors="replace")
        ]
        if len(ready) == len(NODES):
            return
        time.sleep(0.2)
    pytest.fail(f"live graph not ready after {timeout_s} s (logs in {logs})")


def _read(path: Path) -> dict[str, list[Any]]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    got: dict[str, list[Any]] = {}
    with Reader(path) as reader:
        for c, _, raw in reader.messages():
            got.setdefault(c.topic, []).append(store.deserialize_cdr(raw, c.msgtype))
    return got


def _ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def test_live_launch_answers_every_model_sample_of_a_clock_stamped_5hz_driver(
    procs: Procs, tmp_path: Path
) -> None:
    rec, logs = tmp_path / "rec", tmp_path / "logs"
    hev = str(VENV_BIN / "hev-ecms")
    launch = procs.start(
        [hev, "launch", "--live", "--fix", "fix", "--vel", "vel", "--record", str(rec),
         "--log-dir", str(logs)],
        name="launch",
    )  # fmt: skip
    _wait_ready(logs, 120.0)
    # the control path (history, ecms) at the launcher's priority, the rest below it
    own = os.getpriority(os.PRIO_PROCESS, 0)
    nodes = node_children(launch.pid)
    assert set(nodes) == set(NODES), nodes
    nice = {n: os.getpriority(os.PRIO_PROCESS, pid) for n, pid in nodes.items()}
    low = min(own + LIVE_BACKGROUND_NICE, 19)
    assert nice == {n: low if n in BACKGROUND_NODES else own for n in NODES}, nice
    player = procs.start(
        [hev, "play-nmea", str(NMEA), "--rate-hz", str(RATE_HZ), "--duration", str(FED_S),
         "--start", "60", "--jitter-ms", "20", "--vel-delay-ms", "10", "--seed", "1",
         "--wait-subscribers", "2"],
        name="player",
    )  # fmt: skip
    assert player.wait(FED_S + 60.0) == 0, procs.log(player)
    time.sleep(2.0)  # the last epoch through the graph
    launch.send_signal(signal.SIGINT)
    try:
        code = launch.wait(90.0)
    except subprocess.TimeoutExpired:
        pytest.fail("launch --live did not stop on SIGINT")
    out = procs.log(launch)
    assert code == 0, out
    codes = re.search(r"^exit codes: (.*)$", out, re.M)
    assert codes is not None, out
    assert dict(kv.split("=") for kv in codes.group(1).split(", ")) == {n: "0" for n in NODES}
    assert "samples:" in out and "terminal SoC:" in out and "fuel:" in out

    report = dict(line.split(": ", 1) for line in procs.log(player).splitlines() if ": " in line)
    epochs = int(report["epochs"])
    first, last = int(report["first_stamp_ns"]), int(report["last_stamp_ns"])
    assert epochs == round(FED_S * RATE_HZ)  # no dropout in this stretch of the log

    got = _read(rec)  # the driver's topics under their names (the recorder is remapped too)
    assert len(got["/fix"]) == epochs and len(got["/vel"]) == epochs
    fix_ns = [_ns(m) for m in got["/fix"]]
    vel_ns = [_ns(m) for m in got["/vel"]]
    assert all(v != f for f, v in zip(fix_ns, vel_ns, strict=True))  # stamped apart, as drivers
    # model samples: the 1 s grid from the first fix up to the last one (a fix after a grid
    # time decides it), and the grid time just after the last fix when that fix was stamped
    # within the driver's 20 ms of jitter before it (within the receiver radius: at once)
    grid = (last - first) // 1_000_000_000 + 1
    early = (first - last) % 1_000_000_000 <= 20_000_000
    battery = [_ns(m) for m in got["/hev/battery"]]
    assert grid <= len(battery) <= grid + early, (len(battery), grid, early)
    assert len(set(battery)) == len(battery)
    demand = got["/hev/demand"]
    simulated = {round(float(m.data[0]) * 1e3) for m in demand if not int(m.data[4]) & SKIPPED}
    assert {round(ns * 1e-6) for ns in battery} == simulated  # nothing lost demand -> battery
    assert len(got["/hev/torque_split"]) == len(battery)

    # wall clock: the predictor's and recorder's /diagnostics are stamped within the run
    for node in ("predictor_node", "recorder_node"):
        stamps = [
            _ns(m)
            for m in got["/diagnostics"]
            for s in m.status
            if s.name.rstrip("/").endswith(node) or node in s.name
        ]
        assert stamps, node
        assert all(first - 300 * 10**9 < t < last + 300 * 10**9 for t in stamps), node

    # the vehicle's split never waits for a prediction: the β update of drive time 0 applied
    # from the next sample (the split of sample 0 used the initial β̂)
    applied = [
        kv.value
        for m in got["/diagnostics"]
        for s in m.status
        if "ecms_node" in s.name
        for kv in s.values
        if kv.key == "applied_from"
    ]
    assert applied and set(applied) == {"next sample"}, applied
