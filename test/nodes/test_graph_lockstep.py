"""Lock-step runs of the whole node graph reproduce the offline run.

Each scenario is launched once (module fixture): every node its own process, isolated on an own
ROS_DOMAIN_ID (leased by the launcher for the run) with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST,
lock-step replay of a GNSS bag made from the scenario, everything recorded. The reference is the
offline ``scenario.run_scenario(..., "predictive", per_sample=True)`` on the cycle the bag describes
(``bag.gnss.cycle_from_gnss_bag``: what the history node sees), computed in the same test
run from the same code. The recording is read with ``rosbags``, a reader independent of ours.

What "exactly" means here: β of every sample (/hev/beta, one per split: the SoC feedback of the
default ``predictive`` makes β per sample) and every motor torque bit-identical; the SoC after
every sample (the plant's float64 state on /hev/fuel) and the cumulative fuel to 1e-9 relative;
BatteryState.percentage equal to the offline SoC rounded to float32; counts of every topic equal
to what the graph must have published for the bag (one message per sample, one
window/prediction/β per update).

A fourth, short run plays 1200 s of scenario 1 on the pass route with the ecms node's
``strategy`` parameter set to ``predictive-terrain`` (the terrain-aware SoC reference, read from
the altitude the node integrates from the demand samples).

A fifth run plays the same 1200 s with ``hev-ecms launch --strategy lookahead``: the replay
publishes the bag's own road on the latched /hev/route_preview (what the offline run takes as
the preview of a cycle with altitude), the history node puts the distance travelled on every
/hev/demand sample, and the ecms node plans on the prediction over that preview at each update;
the graph equals the offline ``lookahead`` run (which differs from aecms on that window).

A sixth run plays 1900 s of scenario 1 with H = 1800 s: the prior cannot fill the window of
update 0, the history node publishes none, and the ecms node keeps β̂ there as the offline run
does (it does not wait for a prediction that never comes); update 1 uses its prediction.

A third, short run (1200 s of scenario 1, H = 300) uses a config directory whose only change is
``predictive.invalid_prediction: keep`` (HEV_ECMS_CONFIG_DIR for the graph and the offline run):
the predictor's validity must reach the ecms node so that the graph keeps β exactly where the
offline run does.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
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
    "/hev/gear",
    "/hev/battery",
    "/hev/fuel",
    "/hev/beta",
)
PER_UPDATE_TOPICS = ("/hev/history", "/hev/predicted_cycle")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    # no ROS_DOMAIN_ID: the launcher leases a free one for the run (hev_ecms_ros.domain), so a
    # concurrent suite's graph never shares it; discovery on this host only
    env.pop("ROS_DOMAIN_ID", None)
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
        keep = {
            "/hev/battery",
            "/hev/fuel",
            "/hev/beta",
            "/hev/torque_split",
            "/hev/gear",
            "/hev/demand",
            "/hev/route_preview",
        }
        for c, t, raw in reader.messages():
            out["log_times"].setdefault(c.topic, []).append(t)
            if c.topic in keep:
                out["msgs"].setdefault(c.topic, []).append(store.deserialize_cdr(raw, c.msgtype))
            else:
                out["msgs"].setdefault(c.topic, []).append(None)
        out["metadata_counts"] = {c.topic: c.msgcount for c in reader.connections}
    return out


def _graph_and_offline(
    tmp: Path,
    scenario: int,
    horizon_s: float,
    n_samples: int | None = None,
    config: Path | None = None,
    road: str = "flat",
    strategy: str = "predictive",
) -> dict[str, Any]:
    from hev_ecms_ros.bag.gnss import bag_cycle, cycle_from_gnss_bag, write_gnss_bag
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    source = bag_cycle(f"scenario{scenario}{'' if road == 'flat' else '_' + road}")
    if n_samples is not None:
        source = source.window(0, n_samples)
    bag = write_gnss_bag(source, tmp / f"scenario{scenario}")
    env = _env()
    if config is not None:
        env["HEV_ECMS_CONFIG_DIR"] = str(config)
    result = launch(
        LaunchOptions(
            bag=bag,
            horizon_s=horizon_s,
            lockstep=True,
            record=tmp / "recording",
            env=env,
            log_dir=tmp / "logs",
            node_args={"replay_node": ["--lockstep-timeout-s", "120"]},
            strategy=None if strategy == "predictive" else strategy,
            run_timeout_s=900.0,
        )
    )
    logs = {p.name: p.read_text(errors="replace")[-2000:] for p in (tmp / "logs").glob("*")}
    assert result.ok, f"graph run failed: {result.returncodes}; logs: {logs}"
    cycle = cycle_from_gnss_bag(bag)
    with _config_dir(config):
        offline = run_scenario(cycle, Powertrain(), strategy, horizon_s=horizon_s, per_sample=True)
    return {
        "cycle": cycle,
        "offline": offline,
        "bag": _read_with_rosbags(tmp / "recording"),
        "recording": tmp / "recording",
        "horizon_s": horizon_s,
    }


@pytest.fixture(scope="module")
def scenario1(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _graph_and_offline(tmp_path_factory.mktemp("graph_s1"), 1, 900.0)


@pytest.fixture(scope="module")
def scenario2(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _graph_and_offline(tmp_path_factory.mktemp("graph_s2"), 2, 450.0)


@pytest.fixture(scope="module")
def keep_invalid(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """1200 s of scenario 1, H = 300, with ``invalid_prediction: keep``."""
    tmp = tmp_path_factory.mktemp("graph_keep")
    config = _config_with_keep(tmp / "config")
    return _graph_and_offline(tmp, 1, 300.0, n_samples=1200, config=config)


@pytest.fixture(scope="module")
def terrain(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """1200 s of scenario 1 on the pass route (a 300 m climb in it), H = 300, the ecms node's
    ``strategy`` = ``predictive-terrain``: the altitude the node integrates from the demand
    samples moves the SoC reference exactly as offline."""
    tmp = tmp_path_factory.mktemp("graph_terrain")
    return _graph_and_offline(
        tmp, 1, 300.0, n_samples=1200, road="pass", strategy="predictive-terrain"
    )


@pytest.fixture(scope="module")
def lookahead(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The window of ``terrain`` (1200 s of scenario 1 on the pass route, H = 300) with
    ``launch --strategy lookahead``: the replay publishes the bag's road as the route preview."""
    tmp = tmp_path_factory.mktemp("graph_lookahead")
    return _graph_and_offline(tmp, 1, 300.0, n_samples=1200, road="pass", strategy="lookahead")


@pytest.fixture(scope="module")
def past_prior(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """1900 s of scenario 1, H = 1800: the prior (the database cycle's 1801 s) cannot fill the
    3600 s window of update 0, so the history node publishes no window then; the ecms node
    keeps β̂ at update 0 as the offline run does (instead of waiting for a prediction that
    never comes) and uses the prediction of update 1 (1801 + 1800 s held)."""
    tmp = tmp_path_factory.mktemp("graph_past_prior")
    run = _graph_and_offline(tmp, 1, 1800.0, n_samples=1900)
    run["windows"] = 1  # by hand: update 0 has 1801 of 3600 s, update 1 has 3601 s
    return run


RUNS = ["scenario1", "scenario2", "keep_invalid", "terrain", "lookahead", "past_prior"]


def _config_with_keep(dest: Path) -> Path:
    """A copy of config/ whose only change is ``predictive.invalid_prediction: keep``."""
    import shutil

    from hev_ecms_ros.core.config import config_dir

    shutil.copytree(config_dir(), dest)
    path = dest / "ecms.yaml"
    text = path.read_text(encoding="utf-8")
    assert text.count("invalid_prediction: use") == 1
    path.write_text(text.replace("invalid_prediction: use", "invalid_prediction: keep"), "utf-8")
    return dest


@contextlib.contextmanager
def _config_dir(path: Path | None) -> Iterator[None]:
    old = os.environ.get("HEV_ECMS_CONFIG_DIR")
    if path is not None:
        os.environ["HEV_ECMS_CONFIG_DIR"] = str(path)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("HEV_ECMS_CONFIG_DIR", None)
        else:
            os.environ["HEV_ECMS_CONFIG_DIR"] = old


@pytest.mark.parametrize("name", RUNS)
def test_graph_reproduces_offline_run(name: str, request: pytest.FixtureRequest) -> None:
    run = request.getfixturevalue(name)
    off = run["offline"]
    msgs = run["bag"]["msgs"]
    n = run["cycle"].n_samples
    # β: one per sample (published with its split), identical values in the same order
    beta_graph = np.array([m.data for m in msgs["/hev/beta"]])
    assert len(off.beta_log) == len(range(0, n, round(run["horizon_s"] / run["cycle"].dt)))
    assert off.beta.size == n
    np.testing.assert_array_equal(beta_graph, off.beta)
    # the split of every sample
    splits = msgs["/hev/torque_split"]
    assert len(splits) == n
    motor = np.array([m.effort[list(m.name).index("motor")] for m in splits])
    np.testing.assert_array_equal(motor, off.motor_torque)
    # the gear of every sample, on /hev/gear (JointState.position stays empty)
    assert all(len(m.position) == 0 for m in splits)
    gears = msgs["/hev/gear"]
    assert [str(m.layout.dim[0].label) for m in gears[:1]] == ["time_s,gear"]
    np.testing.assert_array_equal(np.array([m.data[1] for m in gears]), off.gear)
    # the plant's float64 state after every sample (/hev/fuel): SoC and fuel to 1e-9 relative
    state = msgs["/hev/fuel"]
    assert [str(m.layout.dim[0].label) for m in state[:1]] == [
        "time_s,fuel_rate_kgps,fuel_cumulative_kg,soc"
    ]
    soc = np.array([m.data[3] for m in state])
    assert soc.size == n and off.soc.size == n  # off.soc[k]: after sample k
    np.testing.assert_allclose(soc, off.soc, rtol=1e-9, atol=0.0)
    assert abs(float(soc[-1]) - off.terminal_soc) <= 1e-9 * off.terminal_soc
    fuel = np.array([m.data[2] for m in state])
    np.testing.assert_allclose(fuel, off.cumulative_fuel, rtol=1e-9, atol=0.0)
    # BatteryState carries the same SoC at its float32 resolution
    pct = np.array([m.percentage for m in msgs["/hev/battery"]], dtype=np.float32)
    np.testing.assert_array_equal(pct, off.soc.astype(np.float32))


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
    windows = run.get("windows", updates)  # an update without a window has no prediction
    for t in PER_UPDATE_TOPICS:
        assert counts.get(t, 0) == windows, (t, counts.get(t, 0), windows)
    assert counts["/clock"] >= n  # lock-step replay sets the clock once per sample
    # the route preview: once, latched, when the strategy plans over one
    assert counts.get("/hev/route_preview", 0) == (1 if name == "lookahead" else 0)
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
    from hev_ecms_ros import recording

    off = scenario1["offline"]
    s = recording.summary(recording.read_recording(scenario1["recording"]))
    assert s.complete and s.samples == scenario1["cycle"].n_samples
    assert s.beta == tuple(e.beta for e in off.beta_log)
    assert s.update_time_s == tuple(e.time for e in off.beta_log)
    assert abs(s.terminal_soc - off.terminal_soc) <= 1e-7
    assert s.fuel_l_per_100km == pytest.approx(off.fuel_l_per_100km, rel=1e-9)
    assert s.distance_km * 1000.0 == pytest.approx(off.distance_m, rel=1e-12)


def test_summary_counts_the_kept_update_without_a_window(past_prior: dict[str, Any]) -> None:
    """H = 1800: update 0 has no window (β̂ kept), update 1 has one. The summary counts the β
    updates of the offline log, both (it counted the one window), each with its time and β."""
    from hev_ecms_ros import recording

    off = past_prior["offline"]
    assert [e.time for e in off.beta_log] == [0.0, 1800.0]
    s = recording.summary(recording.read_recording(past_prior["recording"]))
    assert s.beta_updates == len(off.beta_log) == 2
    assert s.update_time_s == tuple(e.time for e in off.beta_log)
    assert s.beta == tuple(e.beta for e in off.beta_log)
    text = recording.format_summary(s)
    assert "beta updates:  2 (beta at each update sample)" in text


def test_invalid_prediction_keep_is_exercised(keep_invalid: dict[str, Any]) -> None:
    """The keep run must contain an invalid prediction whose β the offline run kept (otherwise
    the equality above would not show that validity reaches the ecms node); the kept β differs
    from what the same prediction gives under the default ``use``."""
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario

    log = keep_invalid["offline"].beta_log
    kept = [i for i, e in enumerate(log) if e.reason == "prediction not valid: previous beta kept"]
    assert kept, [(e.time, e.valid, e.reason) for e in log]
    use = run_scenario(
        keep_invalid["cycle"],
        Powertrain(),
        "predictive",
        horizon_s=keep_invalid["horizon_s"],
        per_sample=True,
    ).beta_log
    assert any(use[i].beta != log[i].beta for i in kept)
    # the graph's β at the kept updates is the keep run's, not what "use" would have given
    graph_beta = np.array([m.data for m in keep_invalid["bag"]["msgs"]["/hev/beta"]])
    steps = round(keep_invalid["horizon_s"] / keep_invalid["cycle"].dt)
    at = [i * steps for i in kept]
    np.testing.assert_array_equal(graph_beta[at], [log[i].beta for i in kept])
    assert any(graph_beta[i * steps] != use[i].beta for i in kept)


def test_lookahead_plans_over_the_replayed_preview_and_the_demand_distance(
    lookahead: dict[str, Any],
) -> None:
    """The preview the replay published is the bag's own road (the offline run's preview of
    that cycle), bit for bit, and the ecms node reports its length on /diagnostics; every
    demand sample carries the offline travelled distance; and
    the offline lookahead run differs from aecms on this window, so the equality above shows
    the plan reached the ecms node."""
    from hev_ecms_ros import recording
    from hev_ecms_ros.core.cycles import RoutePreview, travelled_distance
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario

    cycle = lookahead["cycle"]
    msgs = lookahead["bag"]["msgs"]
    (msg,) = msgs["/hev/route_preview"]
    assert [(d.label, d.size) for d in msg.layout.dim][1] == ("distance_m,altitude_m", 2)
    data = np.asarray(msg.data).reshape(-1, 2)
    road = RoutePreview.from_cycle(cycle)
    np.testing.assert_array_equal(data[:, 0], road.distance)
    np.testing.assert_array_equal(data[:, 1], road.altitude)
    assert np.ptp(road.altitude) > 100.0
    # what launch's "route preview:" line reads: the ecms node's received length, the
    # replay's source (the bag's own road of the offline run, the same length)
    diag = recording.read_recording(lookahead["recording"]).diagnostics
    assert float(diag["ecms_node"]["route_preview_m"]) == road.length
    assert diag["replay_node"]["route_preview"].endswith(f": {road.length:.1f} m")
    demand = msgs["/hev/demand"]
    labels = str(demand[0].layout.dim[0].label).split(",")
    distance = np.array([m.data[labels.index("distance_m")] for m in demand])
    np.testing.assert_array_equal(distance, travelled_distance(cycle.speed, cycle.dt))
    off = lookahead["offline"]
    assert all(e.reason.startswith("look-ahead plan on the predicted speed") for e in off.beta_log)
    aecms = run_scenario(cycle, Powertrain(), "aecms", horizon_s=300.0, per_sample=True)
    assert np.max(np.abs(off.beta - aecms.beta)) > 0.1
    assert np.max(np.abs(off.motor_torque - aecms.motor_torque)) > 1.0
