"""Lock-step runs of the whole node graph reproduce the offline run (issue 5 acceptance).

Each scenario is launched once (module fixture): every node its own process, isolated on an own
ROS_DOMAIN_ID with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, lock-step replay of a GNSS bag made
from the scenario, everything recorded. The reference is the offline
``scenario.run_scenario(..., "predictive", per_sample=True)`` on the cycle the bag describes
(``commands.bags.cycle_from_gnss_bag``: what the history node sees), computed in the same test
run from the same code. The recording is read with ``rosbags``, a reader independent of ours.

What "exactly" means here: β sequence and every motor torque bit-identical, fuel (float64 on
/hev/fuel) to 1e-9 relative, SoC equal to the offline SoC rounded to float32 (BatteryState's
percentage is float32) in every sample; counts of every topic equal to what the graph must have
published for the bag (one message per sample, one window/prediction/β per update).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytestmark = [pytest.mark.ros, pytest.mark.slow]

PER_SAMPLE_TOPICS = (
    "/gnss/fix",
    "/gnss/vel",
    "/hev/demand",
    "/hev/torque_split",
    "/hev/battery",
    "/hev/fuel",
)
PER_UPDATE_TOPICS = ("/hev/history", "/hev/predicted_cycle", "/hev/beta")


def _env(offset: int) -> dict[str, str]:
    env = dict(os.environ)
    # own domain per test run (pid-derived, away from 0 and from the 1..100 range of the
    # launcher's random default), discovery on this host only
    env["ROS_DOMAIN_ID"] = str(101 + (os.getpid() + offset) % 100)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    return env


def _read_with_rosbags(path: Path) -> dict[str, Any]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, Any] = {"types": {}, "log_times": {}, "msgs": {}}
    with Reader(path) as reader:
        for c in reader.connections:
            out["types"][c.topic] = c.msgtype
        keep = {"/hev/battery", "/hev/fuel", "/hev/beta", "/hev/torque_split"}
        for c, t, raw in reader.messages():
            out["log_times"].setdefault(c.topic, []).append(t)
            if c.topic in keep:
                out["msgs"].setdefault(c.topic, []).append(store.deserialize_cdr(raw, c.msgtype))
            else:
                out["msgs"].setdefault(c.topic, []).append(None)
        out["metadata_counts"] = {c.topic: c.msgcount for c in reader.connections}
    return out


def _graph_and_offline(tmp: Path, scenario: int, horizon_s: float, offset: int) -> dict[str, Any]:
    from hev_ecms_ros.commands.bags import bag_cycle, cycle_from_gnss_bag, write_gnss_bag
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario import run_scenario
    from hev_ecms_ros.launcher import launch

    bag = write_gnss_bag(bag_cycle(f"scenario{scenario}"), tmp / f"scenario{scenario}")
    result = launch(
        bag=bag,
        horizon_s=horizon_s,
        lockstep=True,
        record=tmp / "recording",
        env=_env(offset),
        log_dir=tmp / "logs",
        node_args={"replay_node": ["--lockstep-timeout-s", "120"]},
        run_timeout_s=900.0,
    )
    logs = {p.name: p.read_text(errors="replace")[-2000:] for p in (tmp / "logs").glob("*")}
    assert result.ok, f"graph run failed: {result.returncodes}; logs: {logs}"
    cycle = cycle_from_gnss_bag(bag)
    offline = run_scenario(cycle, Powertrain(), "predictive", horizon_s=horizon_s, per_sample=True)
    return {
        "cycle": cycle,
        "offline": offline,
        "bag": _read_with_rosbags(tmp / "recording"),
        "recording": tmp / "recording",
        "horizon_s": horizon_s,
    }


@pytest.fixture(scope="module")
def scenario1(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _graph_and_offline(tmp_path_factory.mktemp("graph_s1"), 1, 900.0, 0)


@pytest.fixture(scope="module")
def scenario2(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _graph_and_offline(tmp_path_factory.mktemp("graph_s2"), 2, 450.0, 1)


RUNS = ["scenario1", "scenario2"]


@pytest.mark.parametrize("name", RUNS)
def test_graph_reproduces_offline_run(name: str, request: pytest.FixtureRequest) -> None:
    run = request.getfixturevalue(name)
    off = run["offline"]
    msgs = run["bag"]["msgs"]
    n = run["cycle"].n_samples
    # β: one per update (k·H for k = 0, 1, ...), identical values in the same order
    beta_graph = np.array([m.data for m in msgs["/hev/beta"]])
    beta_off = np.array([e.beta for e in off.beta_log])
    assert beta_off.size == len(range(0, n, round(run["horizon_s"] / run["cycle"].dt)))
    np.testing.assert_array_equal(beta_graph, beta_off)
    # the split of every sample
    splits = msgs["/hev/torque_split"]
    assert len(splits) == n
    motor = np.array([m.effort[list(m.name).index("motor")] for m in splits])
    np.testing.assert_array_equal(motor, off.motor_torque)
    # SoC after every sample, at BatteryState's float32 resolution, and fuel (float64)
    soc = np.array([m.percentage for m in msgs["/hev/battery"]], dtype=np.float32)
    np.testing.assert_array_equal(soc, off.soc.astype(np.float32))
    assert abs(float(soc[-1]) - off.terminal_soc) <= 1e-7
    fuel = np.array([m.data[2] for m in msgs["/hev/fuel"]])
    np.testing.assert_allclose(fuel, off.cumulative_fuel, rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("name", RUNS)
def test_recording_holds_every_topic_with_counts_and_types(
    name: str, request: pytest.FixtureRequest
) -> None:
    from hev_ecms_ros import topics

    run = request.getfixturevalue(name)
    bag = run["bag"]
    n = run["cycle"].n_samples
    updates = len(range(0, n, round(run["horizon_s"] / run["cycle"].dt)))
    for t in topics.ALL_TOPICS:
        assert bag["types"].get(t.name) == t.type, t.name
    counts = {k: len(v) for k, v in bag["log_times"].items()}
    for t in PER_SAMPLE_TOPICS:
        assert counts[t] == n, (t, counts[t], n)
    for t in PER_UPDATE_TOPICS:
        assert counts[t] == updates, (t, counts[t], updates)
    assert counts["/clock"] >= n  # lock-step replay sets the clock once per sample
    assert counts["/diagnostics"] > 0
    # metadata.yaml agrees with the messages in the file; log times never go back
    for t, c in counts.items():
        assert bag["metadata_counts"][t] == c, t
        assert np.all(np.diff(np.array(bag["log_times"][t], dtype=np.int64)) >= 0), t
    # per-sample stamps strictly increasing and one per bag sample
    stamps = [
        m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in bag["msgs"]["/hev/battery"]
    ]
    assert np.all(np.diff(np.array(stamps, dtype=np.int64)) > 0)


def test_summary_of_the_recording_matches_offline(scenario1: dict[str, Any]) -> None:
    from hev_ecms_ros import graph_summary

    off = scenario1["offline"]
    s = graph_summary.summary(graph_summary.read_recording(scenario1["recording"]))
    assert s.complete and s.samples == scenario1["cycle"].n_samples
    assert s.beta == tuple(e.beta for e in off.beta_log)
    assert s.update_time_s == tuple(e.time for e in off.beta_log)
    assert abs(s.terminal_soc - off.terminal_soc) <= 1e-7
    assert s.fuel_l_per_100km == pytest.approx(off.fuel_l_per_100km, rel=1e-9)
    assert s.distance_km * 1000.0 == pytest.approx(off.distance_m, rel=1e-12)
