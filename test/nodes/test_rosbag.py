"""rosbag2 writer/reader (hev_ecms_ros.rosbag) and the GNSS bags (make-bags, bag-info).

References: the independent ``rosbags`` library (reads our bags; writes bags in the layout of
``ros2 bag record``), the ``mcap`` library directly, rclpy's own deserializer, and geometry
(distance travelled vs longitude on the WGS-84 parallel).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from hev_ecms_ros.commands import bags
from hev_ecms_ros.rosbag import BagReader, BagWriter, deserialize, info_text, serialize

from .conftest import REPO, short_cycle

rosbags_highlevel = pytest.importorskip("rosbags.highlevel")


@pytest.fixture(scope="module")
def gnss_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    cycle = short_cycle(120)
    return bags.write_gnss_bag(cycle, tmp_path_factory.mktemp("g") / "gnss"), cycle


def test_layout_and_metadata(gnss_bag: tuple[Path, object]) -> None:
    path, _ = gnss_bag
    assert sorted(p.name for p in path.iterdir()) == ["gnss_0.mcap", "metadata.yaml"]
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["gnss_0.mcap"]
    assert info["message_count"] == 2 * 120
    assert info["duration"]["nanoseconds"] == 119 * 10**9
    names = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert names["/gnss/fix"]["topic_metadata"]["type"] == "sensor_msgs/msg/NavSatFix"
    assert names["/gnss/fix"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    assert names["/gnss/vel"]["message_count"] == 120


def test_mcap_profile_schema_and_channels(gnss_bag: tuple[Path, object]) -> None:
    from mcap.reader import make_reader

    path, _ = gnss_bag
    with (path / "gnss_0.mcap").open("rb") as fh:
        r = make_reader(fh)
        assert r.get_header().profile == "ros2"
        summary = r.get_summary()
        assert summary is not None
        schemas = {s.name: s for s in summary.schemas.values()}
        fix = schemas["sensor_msgs/msg/NavSatFix"]
        assert fix.encoding == "ros2msg"
        text = fix.data.decode()
        # dependencies appended after the separator line
        assert "\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in text
        assert "MSG: sensor_msgs/NavSatStatus" in text
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert qos[0]["reliability"] == "reliable"
        meta = list(r.iter_metadata())
        assert meta and meta[0].name == "rosbag2"


def test_rosbags_reads_our_bag(gnss_bag: tuple[Path, object]) -> None:
    path, cycle = gnss_bag
    with rosbags_highlevel.AnyReader([path]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns["/gnss/fix"].msgtype == "sensor_msgs/msg/NavSatFix"
        assert conns["/gnss/vel"].msgtype == "geometry_msgs/msg/TwistStamped"
        assert conns["/gnss/fix"].msgcount == 120
        last = {}
        alts = []
        speeds = []
        for conn, stamp, raw in reader.messages():
            assert stamp >= last.get(conn.topic, -1)  # monotonic per topic
            last[conn.topic] = stamp
            msg = reader.deserialize(raw, conn.msgtype)
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
            if conn.topic == "/gnss/fix":
                alts.append(msg.altitude)
            else:
                lin = msg.twist.linear
                speeds.append(math.sqrt(lin.x**2 + lin.y**2 + lin.z**2))
    np.testing.assert_array_equal(alts, cycle.altitude)
    np.testing.assert_allclose(speeds, cycle.speed, rtol=1e-15, atol=1e-15)


def test_route_is_consistent_with_distance(gnss_bag: tuple[Path, object]) -> None:
    """Independent geodesy: the east distance along the parallel from the longitudes
    (spherical-earth check with the WGS-84 radius of curvature) equals sum(v·cosθ·dt)."""
    path, cycle = gnss_bag
    lons = [m.longitude for _, m in BagReader(path).decoded(["/gnss/fix"])]
    lat = math.radians(bags.ORIGIN_LAT_DEG)
    e2 = 0.00669437999014  # WGS-84 first eccentricity squared (published constant)
    n_radius = 6378137.0 / math.sqrt(1 - e2 * math.sin(lat) ** 2)
    east = math.radians(lons[-1] - lons[0]) * n_radius * math.cos(lat)
    expected = float(np.sum(cycle.speed[1:] * np.cos(cycle.slope[1:])))
    assert east == pytest.approx(expected, rel=1e-9)
    assert np.all(np.diff(lons) >= 0)  # due east, never backwards


def test_reader_matches_rclpy_and_writer_roundtrip(tmp_path: Path) -> None:
    from std_msgs.msg import Float64MultiArray

    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/x", "std_msgs/msg/Float64MultiArray")
        for k in range(5):
            m = Float64MultiArray(data=[float(k), 2.5 * k])
            w.write_message("/x", m, 1000 + k, publish_time_ns=900 + k)
    r = BagReader(tmp_path / "b")
    got = list(r.decoded())
    assert [list(m.data) for _, m in got] == [[float(k), 2.5 * k] for k in range(5)]
    assert [b.publish_time_ns for b, _ in got] == [900 + k for k in range(5)]
    assert r.topics["/x"].message_count == 5
    assert r.duration_ns == 4


def test_serialize_is_rclpy_compatible() -> None:
    """Our deterministic CDR encoder decodes with rclpy to the same message."""
    from sensor_msgs.msg import JointState, NavSatFix

    fix = NavSatFix(latitude=51.0, longitude=5.5, altitude=-3.25)
    fix.header.frame_id = "gnss"
    fix.position_covariance[4] = 2.0
    js = JointState(name=["engine", "motor"], effort=[10.0, -3.0], velocity=[100.0, 100.0])
    assert deserialize(serialize(fix), "sensor_msgs/msg/NavSatFix") == fix
    assert deserialize(serialize(js), "sensor_msgs/msg/JointState") == js


def _record_like_ros2(tmp_path: Path, split: bool) -> Path:
    """A bag as `ros2 bag record -s mcap` lays it out, written by rosbags (independent):
    metadata.yaml v9, <dir>_0.mcap (and _1.mcap when split), log time = receive time."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    nav = ts.types["sensor_msgs/msg/NavSatFix"]
    hdr = ts.types["std_msgs/msg/Header"]
    tm = ts.types["builtin_interfaces/msg/Time"]
    st = ts.types["sensor_msgs/msg/NavSatStatus"]
    out = tmp_path / "rosbag2_2024_01_01-00_00_00"
    paths = []
    parts = 2 if split else 1
    for part in range(parts):
        sub = tmp_path / f"part{part}"
        with Writer(sub, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            conn = w.add_connection("/gnss/fix", nav.__msgtype__, typestore=ts)
            for k in range(part * 5, part * 5 + 5):
                msg = nav(
                    header=hdr(stamp=tm(sec=100 + k, nanosec=0), frame_id="gnss"),
                    status=st(status=0, service=1),
                    latitude=51.0,
                    longitude=5.0 + k,
                    altitude=float(k),
                    position_covariance=np.zeros(9),
                    position_covariance_type=0,
                )
                recv = (100 + k) * 10**9 + 1234  # receive time a bit after the stamp
                w.write(conn, recv, ts.serialize_cdr(msg, nav.__msgtype__))
        paths.append(sub)
    out.mkdir()
    files = []
    for part, sub in enumerate(paths):
        src = next(sub.glob("*.mcap"))
        dst = out / f"{out.name}_{part}.mcap"
        src.rename(dst)
        files.append(dst.name)
    meta = yaml.safe_load((paths[0] / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    info["relative_file_paths"] = files
    info["message_count"] = 5 * parts
    info["topics_with_message_count"][0]["message_count"] = 5 * parts
    info["ros_distro"] = "jazzy"
    (out / "metadata.yaml").write_text(yaml.safe_dump(meta))
    return out


@pytest.mark.parametrize("split", [False, True])
def test_reads_ros2_bag_record_layout(tmp_path: Path, split: bool) -> None:
    path = _record_like_ros2(tmp_path, split)
    r = BagReader(path)
    n = 10 if split else 5
    assert r.topics["/gnss/fix"].message_count == n
    assert r.topics["/gnss/fix"].type == "sensor_msgs/msg/NavSatFix"
    msgs = list(r.decoded())
    assert [m.longitude for _, m in msgs] == [5.0 + k for k in range(n)]
    assert [b.log_time_ns for b, _ in msgs] == [(100 + k) * 10**9 + 1234 for k in range(n)]


def test_bare_mcap_and_directory_without_metadata(gnss_bag: tuple[Path, object], tmp_path: Path):
    path, _ = gnss_bag
    bare = BagReader(path / "gnss_0.mcap")
    assert bare.topics["/gnss/vel"].message_count == 120
    d = tmp_path / "nometa"
    d.mkdir()
    (d / "x_0.mcap").write_bytes((path / "gnss_0.mcap").read_bytes())
    assert BagReader(d).message_count == 240


def test_bad_inputs_give_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        BagReader(tmp_path / "missing")
    (tmp_path / "db").mkdir()
    (tmp_path / "db" / "x.db3").write_bytes(b"")
    with pytest.raises(ValueError, match="SQLite3"):
        BagReader(tmp_path / "db")
    (tmp_path / "w").mkdir()
    with pytest.raises(ValueError, match="already exists"):
        BagWriter(tmp_path / "w")
    with BagWriter(tmp_path / "ok") as w, pytest.raises(ValueError, match="not registered"):
        w.write("/nope", b"", 0)


def test_make_bags_deterministic_and_small(tmp_path: Path) -> None:
    """Two runs in separate processes give byte-identical bags; sizes stay commit-sized."""
    outs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        subprocess.run(
            [
                sys.executable,
                "-m",
                "hev_ecms_ros.cli",
                "make-bags",
                "--out",
                str(out),
                "--only",
                "jn1015",
                "nedc",
            ],
            check=True,
            capture_output=True,
            cwd=REPO,
        )
        outs.append(out)
    for name in ("jn1015", "nedc"):
        for f in ("metadata.yaml", f"{name}_0.mcap"):
            a = (outs[0] / name / f).read_bytes()
            b = (outs[1] / name / f).read_bytes()
            assert a == b, f"{name}/{f} differs between runs"
        assert (outs[0] / name / f"{name}_0.mcap").stat().st_size < 400 * 1024


def test_bag_cycle_recovered_like_observed(tmp_path: Path) -> None:
    """Reading a made bag back gives the cycle's speed and the slope cycles.observed sees."""
    from hev_ecms_ros.core import cycles

    cycle = bags.bag_cycle("jn1015")
    path = bags.write_gnss_bag(cycle, tmp_path / "j")
    back = bags.cycle_from_gnss_bag(path)
    assert back.n_samples == 661
    np.testing.assert_allclose(back.speed, cycle.speed, rtol=1e-15, atol=1e-15)
    np.testing.assert_array_equal(back.altitude, cycle.altitude)
    np.testing.assert_allclose(back.slope, cycles.observed(cycle).slope, rtol=0, atol=1e-12)


def test_committed_bags_match_make_bags(tmp_path: Path) -> None:
    committed = REPO / "bags"
    if not (committed / "jn1015" / "metadata.yaml").is_file():
        pytest.skip("bags/ not generated yet")
    bags.make_bags(tmp_path, ("jn1015",))
    assert (tmp_path / "jn1015" / "jn1015_0.mcap").read_bytes() == (
        committed / "jn1015" / "jn1015_0.mcap"
    ).read_bytes()


def test_bag_info_like_ros2(gnss_bag: tuple[Path, object]) -> None:
    path, _ = gnss_bag
    out = subprocess.run(
        [sys.executable, "-m", "hev_ecms_ros.cli", "bag-info", str(path)],
        check=True,
        capture_output=True,
        text=True,
        cwd=REPO,
    ).stdout
    assert "Duration:          119.000000000s" in out
    assert "Messages:          240" in out
    assert "Topic: /gnss/fix | Type: sensor_msgs/msg/NavSatFix | Count: 120" in out
    assert info_text(BagReader(path)) == out.rstrip("\n")
