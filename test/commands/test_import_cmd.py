"""``hev-ecms import`` end to end on the real drives of test/data/drives: the bag read back by
an independent reader (rosbags), the cycle file by the cycle reader, ``bag-info``,
``simulate --cycle`` and the graph in lock-step; bad logs are one error line with exit 2."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log
from hev_ecms_ros.recording import read_recording

from ..conftest import run_cli

DRIVES = Path(__file__).resolve().parents[1] / "data" / "drives"
ALL_DRIVES = (
    "genivi_z205_chablais.nmea",
    "genivi_munich_petuelring.nmea",
    "genivi_geko_regensburg.nmea",
    "nrel_gradeit_sample_trip_1.csv",
    "gpsbabel_sbn_delft.gpx",
    "korellas_everland_lap.csv",
)


@pytest.fixture(scope="module")
def imported(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("imported")
    bags = {}
    for name in ALL_DRIVES:
        bag = out / Path(name).stem
        r = run_cli("import", str(DRIVES / name), "--out", str(bag))
        assert r.returncode == 0, r.stderr
        assert "Samples:" in r.stdout and "Distance:" in r.stdout and "Dropouts:" in r.stdout
        bags[name] = bag
    return bags


def _rosbags(path: Path) -> dict[str, list[Any]]:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list[Any]] = {}
    with Reader(path) as reader:
        for c, t, raw in reader.messages():
            out.setdefault(c.topic, []).append((t, store.deserialize_cdr(raw, c.msgtype)))
    return out


@pytest.mark.parametrize("name", ALL_DRIVES)
def test_the_bag_holds_the_logs_fixes_as_a_driver_publishes_them(
    imported: dict[str, Path], name: str
) -> None:
    drive = build_drive(read_log(DRIVES / name), ImportRules.from_config())
    msgs = _rosbags(imported[name])
    fixes, vels = msgs["/gnss/fix"], msgs["/gnss/vel"]
    assert len(fixes) == len(vels) == drive.n
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in fixes]
    assert stamps == drive.time_ns.tolist()
    assert [t for t, _ in fixes] == stamps  # logged at the stamp, as a recording of a driver
    assert {m.header.frame_id for _, m in fixes} == {"gnss_link"}
    assert {m.header.frame_id for _, m in vels} == {"map"}
    lat = np.array([m.latitude for _, m in fixes])
    np.testing.assert_array_equal(lat, drive.lat_deg)
    speed = np.hypot([m.twist.linear.x for _, m in vels], [m.twist.linear.y for _, m in vels])
    np.testing.assert_allclose(speed, drive.speed_mps, atol=1e-9)
    assert all(m.twist.linear.z == 0.0 for _, m in vels)


def test_the_first_fix_of_munich_is_the_logs(imported: dict[str, Path]) -> None:
    """Line 1-2: 124022.00 on 010409, 4810.8509N 01133.9095E, GGA altitude -704.5 m + geoid
    separation 46.3 m; RMC 8.5 kn towards 171.1 deg."""
    import datetime as dt

    fix = _rosbags(imported["genivi_munich_petuelring.nmea"])["/gnss/fix"][0][1]
    vel = _rosbags(imported["genivi_munich_petuelring.nmea"])["/gnss/vel"][0][1]
    when = dt.datetime(2009, 4, 1, 12, 40, 22, tzinfo=dt.UTC).timestamp()
    assert fix.header.stamp.sec == int(when) and fix.header.stamp.nanosec == 0
    assert fix.latitude == pytest.approx(48 + 10.8509 / 60, abs=1e-12)
    assert fix.longitude == pytest.approx(11 + 33.9095 / 60, abs=1e-12)
    assert fix.altitude == pytest.approx(-704.5 + 46.3)
    assert fix.status.status == 0
    v = 8.5 * 1852 / 3600
    assert vel.twist.linear.x == pytest.approx(v * np.sin(np.radians(171.1)))
    assert vel.twist.linear.y == pytest.approx(v * np.cos(np.radians(171.1)))


@pytest.mark.parametrize("name", ALL_DRIVES)
def test_the_cycle_file_is_read_by_the_cycle_reader(imported: dict[str, Path], name: str) -> None:
    from hev_ecms_ros.core.cycles.files import read_csv_rows

    drive = build_drive(read_log(DRIVES / name), ImportRules.from_config())
    bag = imported[name]
    cols, _ = read_csv_rows(bag / f"{bag.name}.csv")
    assert cols["time_s"][0] == 0.0
    assert cols["time_s"].size == drive.n
    np.testing.assert_allclose(cols["speed_kmh"], drive.speed_mps * 3.6, rtol=1e-15)
    assert ("altitude_m" in cols) == bool(np.isfinite(drive.height_m).any())


def test_bag_info_reads_the_imported_bag(imported: dict[str, Path]) -> None:
    # 1634 fixes + 11 filled in a stop + 65 interpolated in the two dead-reckoning stretches
    # (18 s and 49 s), whose end fixes say the car went straight at speeds linear between them
    r = run_cli("bag-info", str(imported["genivi_z205_chablais.nmea"]))
    assert r.returncode == 0, r.stderr
    assert "Topic: /gnss/fix | Type: sensor_msgs/msg/NavSatFix | Count: 1710" in r.stdout
    assert "Topic: /gnss/vel | Type: geometry_msgs/msg/TwistStamped | Count: 1710" in r.stdout


@pytest.mark.parametrize("name", ALL_DRIVES)
def test_simulate_runs_the_imported_cycle(imported: dict[str, Path], name: str) -> None:
    bag = imported[name]
    r = run_cli("simulate", "--cycle", str(bag / f"{bag.name}.csv"), "--strategy", "aecms")
    assert r.returncode == 0, r.stderr
    values = dict(line.split(": ", 1) for line in r.stdout.splitlines() if ": " in line)
    assert 30.0 <= float(values["terminal_soc_pct"]) <= 90.0  # config/ecms.yaml soc window
    assert float(values["fuel_l_per_100km"]) > 0


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "short"), [("genivi_munich_petuelring.nmea", 8), ("genivi_geko_regensburg.nmea", 2)]
)
def test_dp_is_not_above_beta_opt_on_the_drives_with_shortfall(
    imported: dict[str, Path], name: str, short: int, tmp_path: Path
) -> None:
    """The two real drives with samples that no split delivers, the same ones for DP and
    ecms-opt: DP's SoC-corrected fuel is at most β_opt's (``gap_to_dp_pct`` of ecms-opt >= 0;
    with DP pricing those samples' overload at 1000 J per J, ``dp.price_shortfall: every``,
    β_opt came out 3.5 % below DP)."""
    import csv

    bag = imported[name]
    r = run_cli(
        "evaluate", "--cycle", str(bag / f"{bag.name}.csv"), "--strategy", "ecms-opt",
        "--out", str(tmp_path / "eval"),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    with open(tmp_path / "eval" / "evaluate.csv", newline="") as f:
        rows = {row["strategy"]: row for row in csv.DictReader(f)}
    assert int(rows["dp"]["shortfall_samples"]) == int(rows["ecms-opt"]["shortfall_samples"])
    assert int(rows["dp"]["shortfall_samples"]) == short
    assert abs(float(rows["dp"]["terminal_soc_pct"]) - 70.0) <= 0.05  # dp.soc_step: 0.05 pp
    assert float(rows["ecms-opt"]["gap_to_dp_pct"]) >= 0.0


def test_an_existing_output_is_refused_unless_overwrite(tmp_path: Path) -> None:
    src = DRIVES / "nrel_gradeit_sample_trip_1.csv"
    out = tmp_path / "bag"
    assert run_cli("import", str(src), "--out", str(out)).returncode == 0
    r = run_cli("import", str(src), "--out", str(out))
    assert r.returncode == 2 and "already exists" in r.stderr
    assert run_cli("import", str(src), "--out", str(out), "--overwrite").returncode == 0


@pytest.mark.parametrize(
    ("name", "text", "expect"),
    [
        ("bad.csv", "time_s,lat,lon\n0,51,5\n1,51,five\n", "line 3: column 3 (lon)"),
        ("bad.nmea", "not nmea at all\n", "line 1: no NMEA 0183"),
        ("bad.gpx", "<gpx", "not a valid GPX file"),
        ("bad.fit", "\x00\x01", "not a valid FIT file"),
    ],
)
def test_a_bad_log_is_one_error_line_and_exit_2(
    tmp_path: Path, name: str, text: str, expect: str
) -> None:
    p = tmp_path / name
    p.write_text(text)
    r = run_cli("import", str(p), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(f"hev-ecms import: error: {p}") and expect in lines[0]
    assert not (tmp_path / "out").exists()


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)  # the launcher leases a free one for the run
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    return env


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("name", ALL_DRIVES)
def test_the_graph_runs_the_imported_bag(
    imported: dict[str, Path], tmp_path: Path, name: str
) -> None:
    pytest.importorskip("rclpy")
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    result = launch(
        LaunchOptions(
            bag=imported[name],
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
    # Every model sample answered or counted: each point of the 1 s grid from the log's first
    # fix to its last (from the cycle file's own times) is either answered on /hev/battery
    # (simulated or skipped) or lies in a dropout the history node counted (dropout_s).
    bag = imported[name]
    rows = [r for r in (bag / f"{bag.name}.csv").read_text().splitlines() if not r.startswith("#")]
    t = np.array([float(r.split(",")[0]) for r in rows[1:]])
    grid_points = int(np.floor(t[-1] - t[0] + 1e-9)) + 1
    run = read_recording(tmp_path / "recording")
    dropout_s = float(run.diagnostics.get("history_node", {}).get("dropout_s", "0"))
    battery = _rosbags(tmp_path / "recording")["/hev/battery"]
    # a sample the replay re-sent (a slow answer on a loaded machine) is answered again: one
    # grid point, one stamp
    answered = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for _, m in battery}
    assert len(answered) + round(dropout_s) == grid_points, run.diagnostics.get("history_node")


@pytest.mark.parametrize("name", ALL_DRIVES)
def test_every_imported_bag_has_its_own_road(imported: dict[str, Path], name: str) -> None:
    """The route preview a replay publishes for ``lookahead`` without --route: the bag's own
    road, on every real drive (a 0.5 Hz receiver, dropouts, fixes without heights, a receiver
    settling): as long as the cycle file's drive (its trapezoidal distance, within 0.5 %) but
    across each dropout the history step does not bridge (longer than config/gnss.yaml
    max_gap_s), where the road runs the chord between the fixes around it (with their rise)
    in place of the end speeds' trapezoid; no step steeper than a road, level where the log
    has no heights."""
    from pyproj import Geod

    from hev_ecms_ros.bag.replay_input import replay_route_preview
    from hev_ecms_ros.core.config import load_yaml
    from hev_ecms_ros.core.cycles import load_grade_params
    from hev_ecms_ros.core.cycles.files import read_csv_rows

    bag = imported[name]
    road = replay_route_preview(bag, None)
    cols, _ = read_csv_rows(bag / f"{bag.name}.csv")
    t, v = cols["time_s"], cols["speed_kmh"] / 3.6
    steps = 0.5 * (v[1:] + v[:-1]) * np.diff(t)
    drive = build_drive(read_log(DRIVES / name), ImportRules.from_config())
    gaps = np.flatnonzero(np.diff(t) > float(load_yaml("gnss")["max_gap_s"]) + 1e-9)
    _, _, chord = Geod(ellps="WGS84").inv(
        drive.lon_deg[gaps], drive.lat_deg[gaps], drive.lon_deg[gaps + 1], drive.lat_deg[gaps + 1]
    )
    rise = np.nan_to_num(drive.height_m[gaps + 1] - drive.height_m[gaps])
    steps[gaps] = np.hypot(chord, rise)
    assert road.length == pytest.approx(float(np.sum(steps)), rel=5e-3)
    # dh/ds along the road: sin θ of config/gnss.yaml's steepest road
    limit = load_grade_params().max_sine
    assert np.all(np.abs(np.diff(road.altitude)) <= limit * np.diff(road.distance) + 1e-9)
    if "altitude_m" not in cols:
        assert not np.any(road.altitude)
