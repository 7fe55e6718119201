"""A real drive's bag offline as the lock-step graph sees it (``read_gnss_bag_as_history``, and
``bag.steps.run_bag_steps`` for a bag with dropouts).

The drives are the public logs of test/data/drives (sources and licences in its README), imported
as ``hev-ecms import`` does (``gnsslog.build_drive`` + ``bag.gnss.write_drive_bag``). The history
node repairs them (Munich: a reversed velocity held, the receiver's settling altitude steps;
Everland, 10 Hz: braking beyond the adhesion bound held; Delft's four short no-fix gaps the
import itself interpolates as variable-rate steps, so no repair fires there), so the strict
reading of the bag (``cycle_from_gnss_bag``) is not what the graph simulates. Regensburg
(0.5 Hz) has two dropouts longer than config/gnss.yaml max_gap_s, which the graph leaves out:
no cycle holds that run, the graph's steps in one process do. The reference of the graph tests
is the graph itself: the recording read by ``rosbags`` (an independent reader) and the launch
summary's figures.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hev_ecms_ros.bag.gnss import cycle_from_gnss_bag, write_drive_bag
from hev_ecms_ros.bag.steps import read_gnss_bag_as_history
from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log

from ..conftest import run_cli

DRIVES = Path(__file__).resolve().parents[1] / "data" / "drives"
# the shipped drives the history step simulates without a gap (no dropout, no skipped sample)
CONTIGUOUS = (
    "genivi_munich_petuelring.nmea",
    "korellas_everland_lap.csv",
)


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("drives")
    names = (*CONTIGUOUS, "genivi_geko_regensburg.nmea")
    return {
        n: write_drive_bag(build_drive(read_log(DRIVES / n), ImportRules.from_config()), out / n)
        for n in names
    }


def test_munich_holds_the_reversed_velocity_as_the_history_step_does(
    bags: dict[str, Path],
) -> None:
    """The one sample whose velocity points against the displacement carries the previous
    sample's speed (held); the strict reading has the bag's own speed there, and every other
    sample is the same in both readings."""
    bag = bags["genivi_munich_petuelring.nmea"]
    reading = read_gnss_bag_as_history(bag)
    strict = cycle_from_gnss_bag(bag)
    assert reading.repairs.get("reversed_velocity") == 1
    assert reading.repairs.get("altitude_step", 0) > 0  # the receiver settling (real_drives.md)
    assert reading.cycle.n_samples == strict.n_samples == 1198
    differ = np.flatnonzero(reading.cycle.speed != strict.speed)
    assert differ.size == 1, differ
    k = int(differ[0])
    assert reading.cycle.speed[k] == strict.speed[k - 1]  # the last good speed, held
    # the acceleration the graph's plant gets is the cycle's backward difference
    accel = np.array([d.accel for d in reading.demands])
    np.testing.assert_array_equal(accel, reading.cycle.accel)
    # the road is the fixes' heights, as the strict reading (and the replay's preview) has it
    np.testing.assert_array_equal(reading.cycle.altitude, strict.altitude)


def test_a_dropout_is_refused_as_a_cycle_naming_the_bag_and_its_time(
    bags: dict[str, Path], tmp_path: Path
) -> None:
    """Regensburg (0.5 Hz) has gaps longer than config/gnss.yaml max_gap_s, which the graph
    does not simulate: as a cycle (and for a strategy that is no update law of the ecms node)
    that is one error line naming the first one's drive time, found here from the fixes' own
    stamps."""
    from hev_ecms_ros.core.onboard import InputLimits

    bag = bags["genivi_geko_regensburg.nmea"]
    drive = build_drive(read_log(DRIVES / "genivi_geko_regensburg.nmea"), ImportRules.from_config())
    t = (drive.time_ns - drive.time_ns[0]) / 1e9
    missing = np.round(np.diff(t)) - 1.0  # 1 s samples without a fix between two fixes
    first = int(np.flatnonzero(missing > InputLimits.from_config().max_gap_s)[0]) + 1
    gap = f"{missing[first - 1]:g} s dropout before drive time {t[first]:g} s"
    with pytest.raises(ValueError, match=gap):
        read_gnss_bag_as_history(bag)
    r = run_cli("simulate", "--cycle", str(bag), "--strategy", "ecms-opt")
    lines = r.stderr.strip().splitlines()
    assert r.returncode != 0 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert str(bag) in lines[0] and gap in lines[0], lines
    # evaluate, which runs cycles only, names both ways such a bag runs
    r = run_cli("evaluate", "--cycle", str(bag), "--strategy", "lookahead", "--out", str(tmp_path))
    lines = r.stderr.strip().splitlines()
    assert r.returncode != 0 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert gap in lines[0] and "hev-ecms launch --bag" in lines[0], lines
    assert "hev-ecms simulate --cycle BAG with an update law of the ecms node" in lines[0]


def test_the_graphs_steps_equal_the_offline_run_on_a_drive_without_gaps(
    bags: dict[str, Path],
) -> None:
    """On Munich the two offline paths, the strategy's run of the cycle (``run_scenario``) and
    the node steps chained (``run_bag_steps``), give the same β, SoC and fuel per sample."""
    pytest.importorskip("rclpy")
    from hev_ecms_ros.bag.steps import run_bag_steps
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario

    bag = bags["genivi_munich_petuelring.nmea"]
    steps = run_bag_steps(bag, "predictive", 900.0)
    cycle = read_gnss_bag_as_history(bag).cycle
    off = run_scenario(cycle, Powertrain(), "predictive", horizon_s=900.0, per_sample=True)
    np.testing.assert_array_equal(steps.beta, off.beta)
    np.testing.assert_allclose(steps.soc, off.soc, rtol=1e-9, atol=0.0)
    np.testing.assert_allclose(steps.fuel_mass, off.cumulative_fuel, rtol=1e-9, atol=0.0)
    assert steps.distance_m == pytest.approx(cycle.distance, rel=1e-12)


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)  # the launcher leases a free one for the run
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    return env


def _rosbags(path: Path) -> dict[str, list[Any]]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list[Any]] = {}
    with Reader(path) as reader:
        for c, _t, raw in reader.messages():
            if c.topic in ("/hev/fuel", "/hev/beta"):
                out.setdefault(c.topic, []).append(store.deserialize_cdr(raw, c.msgtype))
    return out


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("name", CONTIGUOUS)
def test_simulate_on_a_real_drive_bag_equals_the_lockstep_graph(
    bags: dict[str, Path], tmp_path: Path, name: str
) -> None:
    """``simulate --cycle BAG`` prints the terminal SoC and fuel of the lock-step graph's
    summary (to its digits); β of every sample is the graph's, SoC and cumulative fuel after
    every sample to 1e-9 relative; the repairs are the history node's counters."""
    pytest.importorskip("rclpy")
    from hev_ecms_ros import recording
    from hev_ecms_ros.commands.cycle_input import read_cycle_file
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    bag = bags[name]
    result = launch(
        LaunchOptions(
            bag=bag,
            horizon_s=900.0,
            lockstep=True,
            record=tmp_path / "recording",
            env=_env(),
            log_dir=tmp_path / "logs",
            node_args={"replay_node": ["--lockstep-timeout-s", "120"]},
            run_timeout_s=900.0,
        )
    )
    logs = {p.name: p.read_text(errors="replace")[-1500:] for p in (tmp_path / "logs").glob("*")}
    assert result.ok, f"graph run failed: {result.returncodes} {result.failure}; logs: {logs}"
    msgs = _rosbags(tmp_path / "recording")
    soc = np.array([m.data[3] for m in msgs["/hev/fuel"]])
    fuel = np.array([m.data[2] for m in msgs["/hev/fuel"]])
    beta = np.array([m.data for m in msgs["/hev/beta"]])

    cycle = read_cycle_file(bag).cycle
    off = run_scenario(cycle, Powertrain(), "predictive", horizon_s=900.0, per_sample=True)
    assert soc.size == cycle.n_samples
    np.testing.assert_array_equal(beta, off.beta)
    np.testing.assert_allclose(soc, off.soc, rtol=1e-9, atol=0.0)
    np.testing.assert_allclose(fuel, off.cumulative_fuel, rtol=1e-9, atol=0.0)

    run = recording.read_recording(tmp_path / "recording")
    s = recording.summary(run)
    r = run_cli("simulate", "--cycle", str(bag), "--strategy", "predictive", "--horizon", "900")
    assert r.returncode == 0, r.stderr
    keys = dict(line.split(": ", 1) for line in r.stdout.splitlines() if ": " in line)
    assert f"{float(keys['terminal_soc_pct']):.3f}" == f"{100 * s.terminal_soc:.3f}"
    assert f"{float(keys['fuel_l_per_100km']):.3f}" == f"{s.fuel_l_per_100km:.3f}"
    assert int(keys["samples"]) == s.samples
    # what the offline reading repaired is what the history node counted
    counters = run.diagnostics["history_node"]
    reading = read_gnss_bag_as_history(bag)
    assert reading.repairs, "no repair fired: the test would not tell the readings apart"
    for kind, n in reading.repairs.items():
        assert int(float(counters[kind])) == n, (kind, counters)


@pytest.mark.ros
@pytest.mark.slow
def test_simulate_on_a_bag_with_dropouts_equals_the_lockstep_graph(
    bags: dict[str, Path], tmp_path: Path
) -> None:
    """Regensburg: ``simulate --cycle BAG`` runs the graph's steps (two dropouts left out, 771
    samples interpolated) and prints the graph summary's terminal SoC, fuel and samples; β,
    SoC and fuel of every sample are the recording's."""
    pytest.importorskip("rclpy")
    from hev_ecms_ros import recording
    from hev_ecms_ros.bag.steps import run_bag_steps
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    bag = bags["genivi_geko_regensburg.nmea"]
    result = launch(
        LaunchOptions(
            bag=bag,
            horizon_s=900.0,
            lockstep=True,
            record=tmp_path / "recording",
            env=_env(),
            log_dir=tmp_path / "logs",
            node_args={"replay_node": ["--lockstep-timeout-s", "120"]},
            run_timeout_s=900.0,
        )
    )
    logs = {p.name: p.read_text(errors="replace")[-1500:] for p in (tmp_path / "logs").glob("*")}
    assert result.ok, f"graph run failed: {result.returncodes} {result.failure}; logs: {logs}"
    msgs = _rosbags(tmp_path / "recording")
    run = recording.read_recording(tmp_path / "recording")
    s = recording.summary(run)
    assert float(run.diagnostics["history_node"]["dropout"]) > 0  # the case this test is for

    steps = run_bag_steps(bag, "predictive", 900.0)
    np.testing.assert_array_equal(np.array([m.data for m in msgs["/hev/beta"]]), steps.beta)
    soc = np.array([m.data[3] for m in msgs["/hev/fuel"]])
    fuel = np.array([m.data[2] for m in msgs["/hev/fuel"]])
    np.testing.assert_allclose(soc, steps.soc, rtol=1e-9, atol=0.0)
    np.testing.assert_allclose(fuel, steps.fuel_mass, rtol=1e-9, atol=0.0)
    r = run_cli("simulate", "--cycle", str(bag), "--strategy", "predictive", "--horizon", "900")
    assert r.returncode == 0, r.stderr
    keys = dict(line.split(": ", 1) for line in r.stdout.splitlines() if ": " in line)
    assert f"{float(keys['terminal_soc_pct']):.3f}" == f"{100 * s.terminal_soc:.3f}"
    assert f"{float(keys['fuel_l_per_100km']):.3f}" == f"{s.fuel_l_per_100km:.3f}"
    assert f"{float(keys['distance_km']):.3f}" == f"{s.distance_km:.3f}"
    assert int(keys["samples"]) == s.samples and int(keys["skipped_samples"]) == s.skipped


@pytest.mark.ros
@pytest.mark.slow
def test_the_graphs_steps_equal_the_graph_on_a_bag_with_skipped_samples(tmp_path: Path) -> None:
    """Every repair case of the history step on 400 s of scenario 1 (``bag.faults``): single
    bad samples held, a reversed velocity held for max_gap_s and then skipped, a no-fix stretch
    held then skipped, a 30 s dropout with the β updates in it skipped (H = 60 s). The steps'
    run equals the recorded graph's sample for sample, skipped samples included."""
    pytest.importorskip("rclpy")
    from hev_ecms_ros import recording
    from hev_ecms_ros.bag.faults import Fault, write_fault_bag
    from hev_ecms_ros.bag.gnss import bag_cycle
    from hev_ecms_ros.bag.steps import run_bag_steps
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    faults = [
        Fault("speed_nan", 20.0),
        Fault("speed_absurd", 80.0),
        Fault("altitude_step", 170.0),
        Fault("dropout", 180.0),
        Fault("reversed", 214.0, 8.0),
        Fault("dropout", 275.0, 30.0),  # the update at 300 s in it
        Fault("no_fix", 320.0, 10.0),
    ]
    bag = write_fault_bag(bag_cycle("scenario1").window(0, 400), tmp_path / "bag", faults)
    result = launch(
        LaunchOptions(
            bag=bag,
            horizon_s=60.0,
            lockstep=True,
            record=tmp_path / "recording",
            env=_env(),
            log_dir=tmp_path / "logs",
            node_args={"replay_node": ["--lockstep-timeout-s", "120"]},
            run_timeout_s=900.0,
        )
    )
    logs = {p.name: p.read_text(errors="replace")[-1500:] for p in (tmp_path / "logs").glob("*")}
    assert result.ok, f"graph run failed: {result.returncodes} {result.failure}; logs: {logs}"
    run = recording.read_recording(tmp_path / "recording")
    s = recording.summary(run)
    h = run.diagnostics["history_node"]
    assert s.skipped > 0 and float(h.get("update_skipped", 0)) > 0, h
    msgs = _rosbags(tmp_path / "recording")
    # /hev/fuel holds the acknowledgements of the skipped samples too: the simulated ones are
    # those with a split (one β each)
    steps = run_bag_steps(bag, "predictive", 60.0)
    assert (steps.soc.size, steps.skipped) == (s.samples, s.skipped)
    np.testing.assert_array_equal(np.array([m.data for m in msgs["/hev/beta"]]), steps.beta)
    simulated = np.isin(run.fuel_time, run.time)
    np.testing.assert_allclose(run.soc[simulated], steps.soc, rtol=1e-9, atol=0.0)
    np.testing.assert_allclose(run.fuel_cumulative[simulated], steps.fuel_mass, rtol=1e-9)
    for kind, n in steps.repairs.items():
        assert int(float(run.diagnostics["history_node"][kind])) == n, kind


def test_the_distance_after_a_dropout_is_the_road_driven_across_it(tmp_path: Path) -> None:
    """1200 s of scenario 1 on the pass route with a 30 s dropout at 500 s in which the car
    starts, drives 62 m and stops again (both ends stand: the end speeds' mean held says 0 m).
    The history step's travelled distance after the dropout, and the bag's own road the replay
    previews, are the cycle's own (``travelled_distance``) within the bound the bag's geometry
    gives: its fixes lie due east by the horizontal part of each step, X = sum v cos(theta) dt,
    at the route's heights (a rise dh), so the chord C = hypot(X, dh) the step adds differs from
    the road driven, P = sum v dt, by at most P - X (the climb's share) or C - X <= dh^2 / 2X."""
    from hev_ecms_ros.bag.faults import Fault, write_fault_bag
    from hev_ecms_ros.bag.gnss import bag_cycle
    from hev_ecms_ros.bag.replay_input import replay_route_preview
    from hev_ecms_ros.bag.steps import _history_events, history_step
    from hev_ecms_ros.core.cycles import travelled_distance
    from hev_ecms_ros.core.onboard import DemandSample, Quality

    source = bag_cycle("scenario1_pass").window(0, 1200)
    bag = write_fault_bag(source, tmp_path / "bag", [Fault("dropout", 500.0, 30.0)])
    s = travelled_distance(source.speed, source.dt)
    demands = [e for e in _history_events(bag, history_step(300.0)) if isinstance(e, DemandSample)]
    (after,) = [d for d in demands if d.quality & Quality.AFTER_GAP]
    k0, k1 = 499, after.k  # the last sample before the dropout, the first after it
    assert k1 == 530 and not demands[k0].quality
    v, theta = source.speed[k0 + 1 : k1 + 1], source.slope[k0 + 1 : k1 + 1]
    road = s[k1] - s[k0]
    assert road > 60.0 and source.speed[k0] == source.speed[k1] == 0.0  # the case
    horizontal = float(np.sum(v * np.cos(theta)) * source.dt)
    rise = float(source.altitude[k1] - source.altitude[k0])
    bound = (road - horizontal) + rise**2 / (2.0 * horizontal) + 1e-6
    before = np.array([d.distance - s[d.k] for d in demands if d.k <= k0])
    np.testing.assert_allclose(before, 0.0, rtol=0.0, atol=1e-9)
    assert abs(after.distance - s[k1]) <= bound
    # added once: every later sample is the cycle's distance less that same offset
    later = np.array([d.distance - s[d.k] for d in demands if d.k >= k1])
    np.testing.assert_allclose(later, after.distance - s[k1], rtol=0.0, atol=1e-6)
    # the road the replay previews carries the same distance across the dropout
    preview = replay_route_preview(bag, None)
    assert abs(preview.length - s[-1]) <= bound


@pytest.mark.ros
@pytest.mark.slow
def test_lookahead_on_a_bag_with_a_dropout_equals_the_lockstep_graph(tmp_path: Path) -> None:
    """1200 s of scenario 1 on the pass route (a 300 m climb) with a 30 s dropout (left out:
    longer than max_gap_s), H = 300 s, ``lookahead``: the graph's steps run with the route
    preview the replay publishes (the bag's own road) and equal the recorded graph, β, SoC and
    fuel of every sample; ``simulate --cycle BAG --strategy lookahead`` prints the graph
    summary's figures; and the preview matters (``predictive`` on the same bag differs)."""
    pytest.importorskip("rclpy")
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from hev_ecms_ros import recording
    from hev_ecms_ros.bag.faults import Fault, write_fault_bag
    from hev_ecms_ros.bag.gnss import bag_cycle
    from hev_ecms_ros.bag.steps import run_bag_steps
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    source = bag_cycle("scenario1_pass").window(0, 1200)
    bag = write_fault_bag(source, tmp_path / "bag", [Fault("dropout", 500.0, 30.0)])
    result = launch(
        LaunchOptions(
            bag=bag,
            horizon_s=300.0,
            lockstep=True,
            record=tmp_path / "recording",
            env=_env(),
            log_dir=tmp_path / "logs",
            node_args={"replay_node": ["--lockstep-timeout-s", "120"]},
            strategy="lookahead",
            run_timeout_s=900.0,
        )
    )
    logs = {p.name: p.read_text(errors="replace")[-1500:] for p in (tmp_path / "logs").glob("*")}
    assert result.ok, f"graph run failed: {result.returncodes} {result.failure}; logs: {logs}"
    run = recording.read_recording(tmp_path / "recording")
    s = recording.summary(run)
    assert float(run.diagnostics["history_node"]["dropout"]) > 0  # the case this test is for
    msgs = _rosbags(tmp_path / "recording")
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(tmp_path / "recording") as reader:
        conns = [c for c in reader.connections if c.topic == "/hev/route_preview"]
        (preview_msg,) = [
            store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages(conns)
        ]

    steps = run_bag_steps(bag, "lookahead", 300.0)
    assert steps.preview is not None and np.ptp(steps.preview.altitude) > 100.0
    road = np.asarray(preview_msg.data).reshape(-1, 2)
    np.testing.assert_array_equal(road[:, 0], steps.preview.distance)
    np.testing.assert_array_equal(road[:, 1], steps.preview.altitude)
    assert all(e.result.reason.startswith("look-ahead plan") for e in steps.updates)
    np.testing.assert_array_equal(np.array([m.data for m in msgs["/hev/beta"]]), steps.beta)
    soc = np.array([m.data[3] for m in msgs["/hev/fuel"]])
    fuel = np.array([m.data[2] for m in msgs["/hev/fuel"]])
    np.testing.assert_allclose(soc, steps.soc, rtol=1e-9, atol=0.0)
    np.testing.assert_allclose(fuel, steps.fuel_mass, rtol=1e-9, atol=0.0)
    assert s.beta_updates == len(steps.updates)
    predictive = run_bag_steps(bag, "predictive", 300.0)
    assert np.max(np.abs(predictive.beta - steps.beta)) > 0.1
    r = run_cli("simulate", "--cycle", str(bag), "--strategy", "lookahead", "--horizon", "300")
    assert r.returncode == 0, r.stderr
    keys = dict(line.split(": ", 1) for line in r.stdout.splitlines() if ": " in line)
    assert f"{float(keys['terminal_soc_pct']):.3f}" == f"{100 * s.terminal_soc:.3f}"
    assert f"{float(keys['fuel_l_per_100km']):.3f}" == f"{s.fuel_l_per_100km:.3f}"
    assert int(keys["samples"]) == s.samples
    assert keys["route_preview"] == "the road of the bag"


def test_simulate_on_a_bag_with_a_dropout_covers_the_road_driven_across_it(
    tmp_path: Path,
) -> None:
    """1200 s of scenario 1 on the pass route with a 30 s dropout at 500 s in which the car
    drives 62 m: ``simulate --cycle BAG --strategy lookahead`` (the graph's steps) previews the
    bag's own road, and its ``route_coverage:`` drive is the road the drive covers, the
    cycle's own travelled distance (the dropout's road included, as the ecms step looks the
    preview up), not the simulated samples' alone (62 m short)."""
    from hev_ecms_ros.bag.faults import Fault, write_fault_bag
    from hev_ecms_ros.bag.gnss import bag_cycle
    from hev_ecms_ros.core.cycles import travelled_distance

    source = bag_cycle("scenario1_pass").window(0, 1200)
    bag = write_fault_bag(source, tmp_path / "bag", [Fault("dropout", 500.0, 30.0)])
    driven_km = float(travelled_distance(source.speed, source.dt)[-1]) / 1e3
    r = run_cli("simulate", "--cycle", str(bag), "--strategy", "lookahead", "--horizon", "300")
    assert r.returncode == 0, r.stderr
    keys = dict(line.split(": ", 1) for line in r.stdout.splitlines() if ": " in line)
    assert keys["route_preview"] == "the road of the bag"
    assert float(keys["distance_km"]) < driven_km - 0.05  # the simulated samples' own
    assert f"(drive {driven_km:.2f} km)" in keys["route_coverage"], keys["route_coverage"]


def test_simulate_prints_the_history_nodes_counters_of_the_graph(bags: dict[str, Path]) -> None:
    """``simulate --cycle BAG`` prints what the history node counts on /diagnostics in the
    graph's run of the same bag (the launch summary's ``history_node:`` line, as measured in
    docs/real_drives.md: Regensburg ``interpolated 771, dropout 2, dropout_s 32, altitude_step
    1``, Munich ``reversed_velocity 1, altitude_step 28``), so that an offline run says why
    its samples and distance differ from the log's."""
    expected = {
        "genivi_geko_regensburg.nmea": "interpolated 771, dropout 2, dropout_s 32, altitude_step 1",
        "genivi_munich_petuelring.nmea": "reversed_velocity 1, altitude_step 28",
    }
    for name, line in expected.items():
        r = run_cli("simulate", "--cycle", str(bags[name]), "--strategy", "predictive")
        assert r.returncode == 0, r.stderr
        keys = dict(s.split(": ", 1) for s in r.stdout.splitlines() if ": " in s)
        assert keys.get("history_node") == line, name
