"""The GNSS bags (hev_ecms_ros.bag.gnss, `hev-ecms make-bags`).

References: the independent ``rosbags`` library (reads our bags), geometry (distance travelled
vs longitude on the WGS-84 parallel), ``cycles.observed``, and the committed bags.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.bag import gnss
from hev_ecms_ros.bag.reader import BagReader

from ..conftest import REPO

rosbags_highlevel = pytest.importorskip("rosbags.highlevel")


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
    lat = math.radians(gnss.ORIGIN_LAT_DEG)
    e2 = 0.00669437999014  # WGS-84 first eccentricity squared (published constant)
    n_radius = 6378137.0 / math.sqrt(1 - e2 * math.sin(lat) ** 2)
    east = math.radians(lons[-1] - lons[0]) * n_radius * math.cos(lat)
    expected = float(np.sum(cycle.speed[1:] * np.cos(cycle.slope[1:])))
    assert east == pytest.approx(expected, rel=1e-9)
    assert np.all(np.diff(lons) >= 0)  # due east, never backwards


@pytest.mark.slow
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

    cycle = cycles.closed_road(cycles.jn1015(), 5)  # a road, so the slope means something
    path = gnss.write_gnss_bag(cycle, tmp_path / "j")
    back = gnss.cycle_from_gnss_bag(path)
    assert back.n_samples == 661
    np.testing.assert_allclose(back.speed, cycle.speed, rtol=1e-15, atol=1e-15)
    np.testing.assert_array_equal(back.altitude, cycle.altitude)
    np.testing.assert_allclose(back.slope, cycles.observed(cycle).slope, rtol=0, atol=1e-12)


def _bag_values(path: Path) -> list[tuple[str, int, int, tuple[float, ...]]]:
    """Every message of a GNSS bag as (topic, log time, header stamp, numeric fields), read by
    the independent rosbags reader."""
    out = []
    with rosbags_highlevel.AnyReader([path]) as reader:
        for conn, log_ns, raw in reader.messages():
            m = reader.deserialize(raw, conn.msgtype)
            stamp = m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
            if conn.topic == "/gnss/fix":
                fields = (m.latitude, m.longitude, m.altitude, float(m.status.status))
                fields += tuple(m.position_covariance)
            else:
                lin, ang = m.twist.linear, m.twist.angular
                fields = (lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
            out.append((conn.topic, log_ns, stamp, tuple(float(x) for x in fields)))
    return out


@pytest.mark.slow
def test_committed_bags_match_make_bags(tmp_path: Path) -> None:
    """Every committed bag is what `make-bags` writes now: byte for byte, or, where numpy's
    vectorised sin/cos (dispatched per CPU: SIMD variants differ in the last bit) gave another
    last bit, the same messages with every value within 4 ulp (4 * 2.2e-16 relative)."""
    committed = REPO / "bags"
    gnss.make_bags(tmp_path)
    for name in gnss.BAG_NAMES:
        meta = "metadata.yaml"
        assert (tmp_path / name / meta).read_bytes() == (committed / name / meta).read_bytes(), (
            f"bags/{name}/{meta} is stale: run `hev-ecms make-bags`"
        )
        mcap = f"{name}_0.mcap"
        if (tmp_path / name / mcap).read_bytes() == (committed / name / mcap).read_bytes():
            continue
        made, kept = _bag_values(tmp_path / name), _bag_values(committed / name)
        stale = f"bags/{name}/{mcap} is stale: run `hev-ecms make-bags`"
        assert [m[:3] for m in made] == [m[:3] for m in kept], stale
        np.testing.assert_allclose(
            np.concatenate([m[3] for m in made]),
            np.concatenate([m[3] for m in kept]),
            rtol=4 * np.finfo(float).eps,
            atol=0.0,
            err_msg=stale,
        )


def test_bag_reader_rejects_what_the_history_node_rejects(tmp_path: Path) -> None:
    """The offline reader derives the samples with the history node's GnssDemand: a sample the
    node would reject (here: no fix) is an error naming it, not a silent sample."""
    from hev_ecms_ros import topics
    from hev_ecms_ros.bag.typesupport import qos_for_topic
    from hev_ecms_ros.bag.writer import BagWriter
    from hev_ecms_ros.core import cycles

    cycle = cycles.jn1015().window(0, 20)
    msgs = gnss.gnss_messages(cycle)
    msgs[7][1].status.status = -1  # NavSatStatus.STATUS_NO_FIX
    path = tmp_path / "nofix"
    with BagWriter(path) as w:
        for t in (topics.GNSS_FIX, topics.GNSS_VEL):
            w.add_topic(t.name, t.type, qos_for_topic(t))
        for ns, fix, vel in msgs:
            w.write_message(topics.GNSS_FIX.name, fix, ns)
            w.write_message(topics.GNSS_VEL.name, vel, ns)
    with pytest.raises(ValueError, match=rf"nofix: GNSS fix at {msgs[7][0]} ns has no fix"):
        gnss.cycle_from_gnss_bag(path)
    horizontal = gnss.cycle_from_gnss_bag(
        gnss.write_gnss_bag(cycle, tmp_path / "ok"), None, "horizontal"
    )
    np.testing.assert_array_equal(horizontal.speed, cycle.speed)  # flat road: no vertical part


def test_scenario_bags_flat_and_closed() -> None:
    """Read by the independent rosbags library: the paper scenarios' bags are flat (altitude 0
    throughout), the _closed bags end at their start altitude after a hilly road."""
    from hev_ecms_ros.core.scenario import scenario_cycle

    for n in (1, 2):
        for name in (f"scenario{n}", f"scenario{n}_closed"):
            with rosbags_highlevel.AnyReader([REPO / "bags" / name]) as reader:
                conns = [c for c in reader.connections if c.topic == "/gnss/fix"]
                alts = [
                    reader.deserialize(raw, c.msgtype).altitude
                    for c, _, raw in reader.messages(connections=conns)
                ]
            if name.endswith("_closed"):
                assert alts[-1] == alts[0] and np.ptp(alts) > 20.0
                np.testing.assert_array_equal(alts, scenario_cycle(n, road="closed").altitude)
            else:
                assert np.all(np.asarray(alts) == 0.0)
    assert gnss.scenario_bag_name(2, "closed") == "scenario2_closed"
    with pytest.raises(ValueError, match="road"):
        gnss.scenario_bag_name(1, "hilly")


def test_a_receiver_slower_than_the_model_grid_has_its_own_road(tmp_path: Path) -> None:
    """A bag with fixes every 2 s (a 0.5 Hz receiver): as an offline cycle it is refused (the
    history node would repair the grid times between), but its road, the route preview a
    replay publishes for ``lookahead``, bridges them: speed and altitude at the odd seconds
    halfway between the fixes around them (hand: a level ramp at 10 m/s, altitude 100 + 0.5 t)."""
    from hev_ecms_ros.bag.replay_input import replay_route_preview
    from hev_ecms_ros.core import cycles

    t = np.arange(0.0, 21.0)
    cycle = cycles.DriveCycle(
        "ramp", t, np.full(t.size, 10.0), np.full(t.size, 0.05), altitude=100.0 + 0.5 * t
    )
    path = gnss.write_gnss_messages(tmp_path / "half_hz", gnss.gnss_messages(cycle)[::2])
    with pytest.raises(ValueError, match=r"half_hz: no GNSS fix within 0.5 s of drive time 1 s"):
        gnss.cycle_from_gnss_bag(path)
    bridged = gnss.cycle_from_gnss_bag(path, bridge_gaps=True)
    np.testing.assert_allclose(bridged.time, t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(bridged.altitude, 100.0 + 0.5 * t, rtol=0, atol=1e-6)
    road = replay_route_preview(path, None)
    # 20 s at 10 m/s: the road is 200 m long (the preview's distance is along the road)
    assert road.length == pytest.approx(cycles.travelled_distance(bridged.speed, 1.0)[-1])
    assert road.length == pytest.approx(200.0, rel=0.02)
    assert float(road.altitude_at(100.0)) == pytest.approx(105.0, abs=0.1)


def test_the_road_of_a_bag_with_fixes_without_heights(tmp_path: Path) -> None:
    """A fix without a height (NaN altitude: a receiver that reports none, or not for every
    fix): the bag's road takes the altitude interpolated between the fixes with one; a bag in
    which no fix has one is a level road (as a cycle file without altitude)."""
    from hev_ecms_ros.bag.replay_input import replay_route_preview
    from hev_ecms_ros.core import cycles

    t = np.arange(0.0, 21.0)
    cycle = cycles.DriveCycle(
        "ramp", t, np.full(t.size, 10.0), np.full(t.size, 0.05), altitude=100.0 + 0.5 * t
    )

    def bag(name: str, without: range) -> Path:
        msgs = gnss.gnss_messages(cycle)
        for i in without:
            msgs[i][1].altitude = float("nan")
        return gnss.write_gnss_messages(tmp_path / name, msgs)

    some = bag("some", range(8, 12))
    with pytest.raises(ValueError, match=r"some: non-finite speed .* or altitude nan"):
        gnss.cycle_from_gnss_bag(some)
    np.testing.assert_allclose(
        gnss.cycle_from_gnss_bag(some, bridge_gaps=True).altitude, 100.0 + 0.5 * t, atol=1e-6
    )
    assert float(replay_route_preview(some, None).altitude_at(100.0)) == pytest.approx(
        105.0, abs=0.1
    )
    level = replay_route_preview(bag("none", range(t.size)), None)
    assert level.altitude.tolist() == [0.0] * level.altitude.size
    assert level.length == pytest.approx(200.0, rel=0.02)


@pytest.mark.parametrize("bag", ["scenario1", "scenario2_pass"])
def test_gnss_messages_carry_the_rep105_frame_ids(bag: str) -> None:
    """NavSatFix in the antenna frame on the vehicle (REP-105's sensor frame below base_link,
    named ``gnss_link`` as README's Topics section states), the east-north-up velocity
    (REP-103) in the world-fixed ENU frame REP-105 calls ``map``: in the committed bags (read
    by rosbags) and in what play-nmea and hev-ecms import send (``gnss_sample_cdr``)."""
    from rosbags.typesys import Stores, get_typestore

    frames: dict[str, set[str]] = {}
    with rosbags_highlevel.AnyReader([REPO / "bags" / bag]) as reader:
        for conn, _, raw in reader.messages():
            if conn.topic in ("/gnss/fix", "/gnss/vel"):
                msg = reader.deserialize(raw, conn.msgtype)
                frames.setdefault(conn.topic, set()).add(msg.header.frame_id)
    assert frames == {"/gnss/fix": {"gnss_link"}, "/gnss/vel": {"map"}}
    store = get_typestore(Stores.ROS2_JAZZY)
    fix, vel = gnss.gnss_sample_cdr(10**18, 51.0, 5.0, 10.0, 1.0, 2.0, 0.0)
    assert store.deserialize_cdr(fix, "sensor_msgs/msg/NavSatFix").header.frame_id == "gnss_link"
    assert store.deserialize_cdr(vel, "geometry_msgs/msg/TwistStamped").header.frame_id == "map"
