"""Real-receiver GNSS input, offline (``--cycle``) and through the graph (``launch --lockstep``):
the failures measured with public drive logs, rebuilt as small synthetic cases.

* a receiver settling 296 -> 343 -> 319 m in its first seconds at walking speed, ±30 m of
  altitude wander near sea level, the altitude changing while the car stands (each crashed the
  history node or was refused by ``--cycle`` with the per-sample asin(Δh / (v·dt)));
* 5 Hz and 10 Hz receivers (refused before), clock-stamped with jitter, the fix status left at
  STATUS_UNKNOWN (-2).

The graph runs use the launcher's isolation (a leased, verified-free ROS_DOMAIN_ID, LOCALHOST
discovery) and stop every process; the recording is read with ``rosbags``.
"""

from __future__ import annotations

import math
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from .conftest import REPO, VENV_BIN

S = 1_000_000_000
T0 = 1_700_000_000 * S
LAT, LON0 = 51.4486, 5.4907
M_PER_DEG_LON = 6_378_137.0 * math.cos(math.radians(LAT)) * math.pi / 180.0


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)
    env.pop("ROS_STATIC_PEERS", None)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["HEV_ECMS_CONFIG_DIR"] = str(REPO / "config")
    return env


def _cli(*args: str, timeout: float = 600.0) -> tuple[int, str]:
    p = subprocess.run(
        [str(VENV_BIN / "hev-ecms"), *args],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    out = p.stdout + p.stderr
    assert "Traceback" not in out, out
    return p.returncode, out


def receiver_trace(seconds: float, hz: float, seed: int) -> dict[str, np.ndarray]:
    """Time (s, jittered clock stamps), speed (m/s: a stop-and-go drive that starts at walking
    speed) and altitude (m): settling 296 -> 343 -> 319 m, then ±30 m of slow wander plus 2 m of
    noise near sea level, and the altitude moving while the car stands."""
    rng = np.random.default_rng(seed)
    n = int(seconds * hz)
    t = np.arange(n) / hz
    jitter = rng.uniform(-0.3, 0.3, n) / hz
    jitter[0] = 0.0
    t = t + jitter
    v = np.clip(8.0 + 7.0 * np.sin(2 * math.pi * t / 90.0), 0.0, None)
    v[(t % 120.0) > 100.0] = 0.0  # a 20 s stop every 2 min
    v[t < 6.0] = np.minimum(v[t < 6.0], 1.0 + 0.2 * t[t < 6.0])  # starting at walking speed
    h = 5.0 + 30.0 * np.sin(2 * math.pi * t / 240.0) + rng.normal(0.0, 2.0, n)
    h[t < 1.0 + 1e-9] = 296.0
    h[(t >= 1.0 - 0.3 / hz) & (t < 2.0)] = 343.0
    h[(t >= 2.0) & (t < 3.0)] = 319.0
    return {"t": t, "v": v, "h": h}


def write_receiver_bag(path: Path, tr: dict[str, np.ndarray], status: int) -> list[int]:
    """NavSatFix + TwistStamped per sample, as a driver records them; the stamps."""
    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import NavSatFix

    from hev_ecms_ros import topics
    from hev_ecms_ros.bag.typesupport import qos_for_topic
    from hev_ecms_ros.bag.writer import BagWriter
    from hev_ecms_ros.codec import stamp_from_ns

    x = np.concatenate([[0.0], np.cumsum(np.diff(tr["t"]) * tr["v"][1:])])
    stamps = [T0 + round(float(t) * 1e9) for t in tr["t"]]
    with BagWriter(path) as w:
        for t in (topics.GNSS_FIX, topics.GNSS_VEL):
            w.add_topic(t.name, t.type, qos_for_topic(t))
        for k, ns in enumerate(stamps):
            fix = NavSatFix()
            fix.header.stamp = stamp_from_ns(ns)
            fix.header.frame_id = "gnss"
            fix.status.status = status
            fix.latitude = LAT
            fix.longitude = LON0 + float(x[k]) / M_PER_DEG_LON
            fix.altitude = float(tr["h"][k])
            vel = TwistStamped()
            vel.header.stamp = stamp_from_ns(ns)
            vel.header.frame_id = "enu"
            vel.twist.linear.x = float(tr["v"][k])
            w.write_message(topics.GNSS_FIX.name, fix, ns)
            w.write_message(topics.GNSS_VEL.name, vel, ns)
    return stamps


def write_csv(path: Path, tr: dict[str, np.ndarray]) -> Path:
    rows = ["time_s,speed_kmh,altitude_m"]
    rows += [
        f"{t:.3f},{v * 3.6:.4f},{h:.3f}" for t, v, h in zip(tr["t"], tr["v"], tr["h"], strict=True)
    ]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return path


# --- offline: --cycle -------------------------------------------------------------------------
def test_cycle_files_of_a_noisy_receiver_run(tmp_path: Path) -> None:
    """The three measured failures of ``--cycle`` as CSV files: simulated, every slope a road's."""
    from hev_ecms_ros.core import cycles

    tr = receiver_trace(400.0, 1.0, 3)
    tr["t"] = np.round(tr["t"])  # a 1 Hz logger
    standing = write_csv(tmp_path / "standing.csv", tr)
    c = cycles.read_cycle_csv(standing)
    assert np.all(np.abs(c.slope) <= math.atan(0.3745) + 1e-12)
    stops = c.speed == 0.0
    assert stops.sum() > 40  # the altitude moves while standing; the slope holds
    k = np.flatnonzero(stops[1:] & stops[:-1]) + 1
    np.testing.assert_array_equal(c.slope[k], c.slope[k - 1])
    rc, out = _cli("simulate", "--cycle", str(standing), "--strategy", "ecms-opt")
    assert rc == 0, out
    assert "terminal_soc_pct:" in out and "fuel_l_per_100km:" in out


def test_a_bad_cycle_file_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,speed_kmh,altitude_m\n0,0,10\n1,5,x\n2,5,11\n", encoding="utf-8")
    rc, out = _cli("simulate", "--cycle", str(bad), "--strategy", "ecms-opt")
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert rc != 0 and len(lines) == 1, out
    assert str(bad) in lines[0] and "line 3" in lines[0] and "altitude_m" in lines[0], out


def test_a_5hz_bag_as_a_cycle(tmp_path: Path) -> None:
    pytest.importorskip("rclpy")
    tr = receiver_trace(120.0, 5.0, 4)
    write_receiver_bag(tmp_path / "bag5", tr, 0)
    rc, out = _cli("simulate", "--cycle", str(tmp_path / "bag5"), "--strategy", "ecms-opt")
    assert rc == 0, out
    assert "samples: 120" in out, out


# --- through the graph -------------------------------------------------------------------------
def _model_samples(stamps: list[int]) -> int:
    from hev_ecms_ros.core.onboard import grid_groups

    return sum(n for n, _ in grid_groups(stamps, 1.0))


def _launch(bag: Path, tmp: Path, horizon: float = 60.0) -> tuple[int, str, Any]:
    from hev_ecms_ros.recording import read_recording, summary

    record = tmp / "rec"
    rc, out = _cli(
        "launch",
        "--bag",
        str(bag),
        "--lockstep",
        "--horizon",
        str(horizon),
        "--record",
        str(record),
        "--log-dir",
        str(tmp / "logs"),
        timeout=600.0,
    )
    return rc, out, (summary(read_recording(record)) if rc == 0 else None)


def _counts(record: Path) -> dict[str, int]:
    from rosbags.rosbag2 import Reader

    with Reader(record) as r:
        return {c.topic: c.msgcount for c in r.connections}


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize(("hz", "status"), [(1.0, -2), (5.0, 0), (10.0, -2)])
def test_receiver_bags_play_through_the_graph(hz: float, status: int, tmp_path: Path) -> None:
    """Settling, ±30 m wander, stops, jittered clock stamps at 1, 5 and 10 Hz, status left at
    STATUS_UNKNOWN: exit 0, the summary lines, every model sample answered."""
    pytest.importorskip("rclpy")
    tr = receiver_trace(200.0, hz, 7)
    stamps = write_receiver_bag(tmp_path / "bag", tr, status)
    rc, out, s = _launch(tmp_path / "bag", tmp_path)
    assert rc == 0, out
    for line in ("samples:", "terminal SoC:", "fuel:", "wall time:", "exit codes:"):
        assert line in out, out
    expected = _model_samples(stamps)
    assert expected == 200  # one per second of the drive: the grid rule left none out
    interpolated = s.flags.get("interpolated", 0)
    assert s.samples + s.skipped == expected + interpolated, (s.samples, s.skipped, s.flags)
    assert s.skipped == 0, s.flags  # a fix with STATUS_UNKNOWN and a position is a fix
    counts = _counts(tmp_path / "rec")
    assert counts["/gnss/fix"] == len(stamps) and counts["/gnss/vel"] == len(stamps)
    for t in ("/hev/demand", "/hev/battery", "/hev/fuel"):
        assert counts[t] == expected + interpolated, (t, counts)


@pytest.mark.ros
@pytest.mark.slow
def test_a_5hz_bag_in_the_graph_equals_the_offline_run(tmp_path: Path) -> None:
    """Lock-step graph == offline core on a 5 Hz bag of the closed road (the cycle the offline
    run gets is ``cycle_from_gnss_bag``: the same grid rule and grade rule)."""
    pytest.importorskip("rclpy")
    from hev_ecms_ros.bag.faults import write_rate_bag
    from hev_ecms_ros.bag.gnss import bag_cycle, cycle_from_gnss_bag
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario
    from hev_ecms_ros.launcher import LaunchOptions, launch

    source = bag_cycle("scenario1_closed").window(0, 300)
    bag = write_rate_bag(source, tmp_path / "bag5", 5.0)
    result = launch(
        LaunchOptions(
            bag=bag,
            horizon_s=60.0,
            lockstep=True,
            record=tmp_path / "recording",
            env=_env(),
            log_dir=tmp_path / "logs",
            run_timeout_s=600.0,
        )
    )
    assert result.ok, result.returncodes
    cycle = cycle_from_gnss_bag(bag)
    assert cycle.n_samples == 300
    off = run_scenario(cycle, Powertrain(), "predictive", horizon_s=60.0, per_sample=True)
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    beta, soc = [], []
    with Reader(tmp_path / "recording") as r:
        for c, _, raw in r.messages():
            if c.topic == "/hev/beta":
                beta.append(store.deserialize_cdr(raw, c.msgtype).data)
            elif c.topic == "/hev/fuel":
                soc.append(store.deserialize_cdr(raw, c.msgtype).data[3])
    np.testing.assert_array_equal(np.array(beta), off.beta)
    np.testing.assert_allclose(np.array(soc), off.soc, rtol=1e-9, atol=0.0)
