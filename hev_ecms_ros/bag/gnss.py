"""The GNSS bags of the cycles: writing them (``hev-ecms make-bags``), and reading a GNSS bag
back as the cycle it describes (the samples the replay node plays: ``bag.replay_input``).

:func:`make_bags` writes one rosbag2 directory per cycle into ``--out`` (default ``bags/``):
``wltp3`` (WLTC class 3b), ``nedc``, ``jn1015``, ``scenario1``, ``scenario2`` (flat, as the
paper tests them), ``scenario1_closed``, ``scenario2_closed`` (the scenarios on their closed
road, the stress case) and ``scenario<N>_pass``, ``_descent``, ``_rolling`` (on the hilly routes
of config/routes.yaml), each with

* ``/gnss/fix`` (sensor_msgs/NavSatFix, 1 Hz): the vehicle drives due east along the parallel
  of the origin (ORIGIN_LAT_DEG, ORIGIN_LON_DEG, altitude 0 m): east position
  x[k] = x[k-1] + speed[k]·dt·cos(slope[k]) (the horizontal part of the distance along the
  road), longitude = origin + x / (N(lat)·cos(lat)) on the WGS-84 ellipsoid (a parallel is a
  circle of radius N·cos(lat), N the prime-vertical radius of curvature), latitude constant;
  altitude = the cycle's altitude (h[k] = h[k-1] + speed[k]·dt·sin(slope[k]), from the seeded
  road), so the history node recovers the road slope exactly as ``cycles.observed`` does;
* ``/gnss/vel`` (geometry_msgs/TwistStamped, ENU, m/s): linear = (speed·cos(slope), 0,
  speed·sin(slope)).

Roads: ``scenario<N>`` is ``scenario.scenario_cycle(N)`` on the flat road (altitude 0 m
throughout), ``scenario<N>_closed`` is ``scenario_cycle(N, road="closed")`` (closed-road seed
from config/scenario.yaml), ``scenario<N>_<route>`` is ``scenario_cycle(N, road=<route>)``
(a real road's altitude along distance); the single-cycle bags are the standard cycles, flat.
Header stamps and log times are BAG_START_NS + cycle time: no wall clock, so the bags are
byte-identical on every run.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hev_ecms_ros import topics
from hev_ecms_ros.codec import GNSS_FIX_FRAME, GNSS_VELOCITY_FRAME

if TYPE_CHECKING:
    from collections.abc import Iterable

    from hev_ecms_ros.core.cycles import DriveCycle
    from hev_ecms_ros.core.onboard import DemandSample, SpeedMode
    from hev_ecms_ros.gnsslog import ImportedDrive

BAG_START_NS = 1_700_000_000 * 1_000_000_000  # 2023-11-14T22:13:20Z, an arbitrary fixed epoch
# Route origin: TU/e campus, Eindhoven (the paper's authors' institution); altitude 0 m so that
# the bag altitude equals the cycle altitude bit for bit.
ORIGIN_LAT_DEG = 51.4486
ORIGIN_LON_DEG = 5.4907
ORIGIN_ALT_M = 0.0
WGS84_A = 6378137.0  # m, WGS-84 semi-major axis
WGS84_F = 1.0 / 298.257223563  # WGS-84 flattening
FIX_FRAME = GNSS_FIX_FRAME  # the frame ids of the GNSS messages (REP-105 names: codec.py)
VEL_FRAME = GNSS_VELOCITY_FRAME
SERVICE_GPS = 1  # sensor_msgs/NavSatStatus.SERVICE_GPS
COVARIANCE_TYPE_UNKNOWN = 0  # sensor_msgs/NavSatFix.COVARIANCE_TYPE_UNKNOWN

ROUTE_ROADS = ("pass", "descent", "rolling")  # = core.cycles.routes.ROUTE_NAMES (tested)
BAG_NAMES = (
    "wltp3",
    "nedc",
    "jn1015",
    "scenario1",
    "scenario2",
    "scenario1_closed",
    "scenario2_closed",
    *(f"scenario{n}_{route}" for n in (1, 2) for route in ROUTE_ROADS),
)


def scenario_bag_name(scenario: int, road: str = "flat") -> str:
    """The bag of scenario N on ``road``: ``scenario<N>`` (flat) or ``scenario<N>_<road>``
    (``_closed``, ``_pass``, ``_descent``, ``_rolling``)."""
    from hev_ecms_ros.core.scenario import check_road

    return f"scenario{int(scenario)}" + ("" if check_road(road) == "flat" else f"_{road}")


def prime_vertical_radius(lat_deg: float) -> float:
    """N(φ) = a / sqrt(1 − e² sin²φ) on WGS-84, m."""
    e2 = WGS84_F * (2.0 - WGS84_F)
    s = math.sin(math.radians(lat_deg))
    return WGS84_A / math.sqrt(1.0 - e2 * s * s)


def bag_cycle(name: str, seed: int | None = None) -> DriveCycle:
    """The DriveCycle a bag is made from (``seed``: the closed road's, for ``*_closed``)."""
    from hev_ecms_ros.core import cycles
    from hev_ecms_ros.core.scenario import scenario_cycle

    if name.startswith("scenario"):
        number, _, road = name.removeprefix("scenario").partition("_")
        if not number.isdigit() or road == "flat":
            raise ValueError(f"bag {name!r}: expected scenario<N> or scenario<N>_<road>")
        return scenario_cycle(int(number), road=road or "flat", seed=seed)
    base = cycles.standard_cycle("wltc3b" if name == "wltp3" else name)
    return cycles.DriveCycle(name, base.time, base.speed)


def gnss_messages(cycle: DriveCycle, start_ns: int = BAG_START_NS) -> list[tuple[int, Any, Any]]:
    """(stamp ns, NavSatFix, TwistStamped) for every sample of ``cycle``."""
    import numpy as np

    v = np.asarray(cycle.speed)
    th = np.asarray(cycle.slope)
    east_v = v * np.cos(th)
    up_v = v * np.sin(th)
    x = np.zeros_like(v)
    x[1:] = np.cumsum(east_v[1:] * cycle.dt)
    lat = ORIGIN_LAT_DEG
    radius = prime_vertical_radius(lat) * math.cos(math.radians(lat))
    lon = ORIGIN_LON_DEG + np.degrees(x / radius)
    out = []
    for k in range(cycle.n_samples):
        ns = start_ns + round(float(cycle.time[k] - cycle.time[0]) * 1e9)
        fix, vel = gnss_sample_messages(
            ns,
            lat,
            float(lon[k]),
            ORIGIN_ALT_M + float(cycle.altitude[k]),
            float(east_v[k]),
            0.0,
            float(up_v[k]),
        )
        out.append((ns, fix, vel))
    return out


def gnss_sample_messages(
    ns: int,
    lat: float,
    lon: float,
    altitude: float,
    east: float,
    north: float,
    up: float,
    status: int = 0,
) -> tuple[Any, Any]:
    """The NavSatFix (frame FIX_FRAME, ``status``: NavSatStatus.status, service GPS, covariance
    unknown) and TwistStamped (frame VEL_FRAME, ENU m/s) of one GNSS sample stamped ``ns``."""
    from geometry_msgs.msg import TwistStamped
    from sensor_msgs.msg import NavSatFix, NavSatStatus

    from hev_ecms_ros.codec import stamp_from_ns

    stamp = stamp_from_ns(ns)
    fix = NavSatFix()
    fix.header.stamp = stamp
    fix.header.frame_id = FIX_FRAME
    fix.status.status = int(status)
    fix.status.service = NavSatStatus.SERVICE_GPS
    fix.latitude = float(lat)
    fix.longitude = float(lon)
    fix.altitude = float(altitude)
    fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
    vel = TwistStamped()
    vel.header.stamp = stamp
    vel.header.frame_id = VEL_FRAME
    vel.twist.linear.x = float(east)
    vel.twist.linear.y = float(north)
    vel.twist.linear.z = float(up)
    return fix, vel


class _Cdr:
    """Little-endian CDR (encapsulation CDR_LE), alignment relative to the end of the 4-byte
    encapsulation header, padding zero: the bytes ``bag.typesupport.serialize`` gives."""

    def __init__(self) -> None:
        self.buf = bytearray(b"\x00\x01\x00\x00")

    def put(self, fmt: str, *values: Any) -> None:
        size = struct.calcsize("<" + fmt.lstrip("0123456789")[0])
        pad = (-(len(self.buf) - 4)) % size
        self.buf += b"\x00" * pad + struct.pack("<" + fmt, *values)

    def string(self, text: str) -> None:
        data = text.encode("utf-8") + b"\x00"
        self.put("I", len(data))
        self.buf += data

    def header(self, ns: int, frame: str) -> None:
        sec, nanosec = divmod(ns, 1_000_000_000)
        if not -(2**31) <= sec < 2**31:
            raise ValueError(
                f"stamp {ns} ns: builtin_interfaces/Time holds int32 seconds "
                "(1901-12-13 .. 2038-01-19 UTC)"
            )
        self.put("iI", sec, nanosec)
        self.string(frame)


def gnss_sample_cdr(
    ns: int,
    lat: float,
    lon: float,
    altitude: float,
    east: float,
    north: float,
    up: float,
    status: int = 0,
) -> tuple[bytes, bytes]:
    """The CDR bytes of :func:`gnss_sample_messages` (the same bytes, tested), packed
    directly: a long drive serializes in a fraction of the time messages take."""
    fix = _Cdr()
    fix.header(ns, FIX_FRAME)
    fix.put("b", int(status))
    fix.put("H", SERVICE_GPS)
    fix.put("ddd", float(lat), float(lon), float(altitude))
    fix.put("9d", *([0.0] * 9))
    fix.put("B", COVARIANCE_TYPE_UNKNOWN)
    vel = _Cdr()
    vel.header(ns, VEL_FRAME)
    vel.put("ddd", float(east), float(north), float(up))
    vel.put("ddd", 0.0, 0.0, 0.0)
    return bytes(fix.buf), bytes(vel.buf)


def write_gnss_messages(
    path: str | Path,
    messages: Iterable[tuple[int, Any, Any]],
    *,
    overwrite: bool = True,
    custom_data: dict[str, str] | None = None,
) -> Path:
    """Write (stamp ns, NavSatFix, TwistStamped) samples as a GNSS rosbag2 directory at
    ``path``, each message logged at its header stamp."""
    from hev_ecms_ros.bag.typesupport import qos_for_topic
    from hev_ecms_ros.bag.writer import BagWriter

    path = Path(path)
    with BagWriter(path, overwrite=overwrite, custom_data=custom_data) as w:
        for t in (topics.GNSS_FIX, topics.GNSS_VEL):
            w.add_topic(t.name, t.type, qos_for_topic(t))
        for ns, fix, vel in messages:
            w.write_message(topics.GNSS_FIX.name, fix, ns)
            w.write_message(topics.GNSS_VEL.name, vel, ns)
    return path


def write_gnss_bag(cycle: DriveCycle, path: str | Path, *, overwrite: bool = True) -> Path:
    """Write ``cycle`` as a GNSS rosbag2 directory at ``path``."""
    return write_gnss_messages(path, gnss_messages(cycle), overwrite=overwrite)


def write_drive_bag(drive: ImportedDrive, path: str | Path, *, overwrite: bool = False) -> Path:
    """Write an imported drive (``hev-ecms import``) as a GNSS rosbag2 directory: every sample
    at the log's own time and position, its height (NaN when the fix has none, as a driver
    publishes an RMC-only fix), ENU velocity without a vertical part, each message logged at
    its header stamp (as ``ros2 bag record`` of a driver); the log, its format and the height
    reference in the bag's ``custom_data``."""
    from hev_ecms_ros.bag.typesupport import qos_for_topic
    from hev_ecms_ros.bag.writer import BagWriter

    info = {
        "hev_ecms_import_source": Path(drive.source).name,
        "hev_ecms_import_format": drive.format,
        "hev_ecms_import_heights": drive.height_ref,
    }
    path = Path(path)
    rows = zip(
        drive.time_ns.tolist(),
        drive.lat_deg.tolist(),
        drive.lon_deg.tolist(),
        drive.height_m.tolist(),
        drive.east_mps.tolist(),
        drive.north_mps.tolist(),
        drive.status.tolist(),
        strict=True,
    )
    with BagWriter(path, overwrite=overwrite, custom_data=info) as w:
        for t in (topics.GNSS_FIX, topics.GNSS_VEL):
            w.add_topic(t.name, t.type, qos_for_topic(t))
        for ns, lat, lon, h, east, north, status in rows:
            fix, vel = gnss_sample_cdr(ns, lat, lon, h, east, north, 0.0, status)
            w.write(topics.GNSS_FIX.name, fix, ns)
            w.write(topics.GNSS_VEL.name, vel, ns)
    return path


def cycle_from_gnss_bag(
    path: str | Path,
    name: str | None = None,
    speed_mode: SpeedMode = "norm",
    sample_period_s: float = 1.0,
    bridge_gaps: bool = False,
) -> DriveCycle:
    """The DriveCycle a GNSS bag describes, derived as the history node derives it: the fix and
    the velocity of each header stamp paired; fixes of any rate onto the model grid of
    ``sample_period_s`` (``core.onboard.FixGrid``: the first fix within half the receiver's period
    of each grid time, else the nearest within half a model period); then sample by sample the core
    ``core.onboard.GnssDemand`` (speed from the ENU velocity, slope by the grade rule of
    ``core.cycles.grade``); time = drive time (grid stamp − first stamp), altitude from the fix. A
    sample the history node would have to repair (no fix, non-finite, a grid time without a fix)
    raises ValueError naming the bag, the time and the rule; with ``bridge_gaps`` a grid time
    without a fix takes speed, slope and altitude linearly interpolated between the samples
    around it instead, and a fix without a height the altitude interpolated between those with
    one (all level where none has one) (what a road needs: the bag's own road of a receiver
    slower than the model grid, with dropouts or without heights; not an offline run of the
    drive)."""
    import numpy as np

    from hev_ecms_ros.bag.reader import BagReader
    from hev_ecms_ros.codec import unpack_fix, unpack_fix_position, unpack_velocity
    from hev_ecms_ros.core import cycles
    from hev_ecms_ros.core.onboard import FixGrid, GnssDemand, SampleGrid

    reader = BagReader(path)
    fixes: dict[int, tuple[float, int, float, float]] = {}
    velocities: dict[int, tuple[float, float, float]] = {}
    for m, msg in reader.decoded([topics.GNSS_FIX.name, topics.GNSS_VEL.name]):
        if m.topic == topics.GNSS_FIX.name:
            ns, altitude, status = unpack_fix(msg)
            fixes[ns] = (altitude, status, *unpack_fix_position(msg))
        else:
            ns, velocity = unpack_velocity(msg)
            velocities[ns] = velocity
    stamps = sorted(set(fixes) & set(velocities))
    if len(stamps) < 2:
        raise ValueError(f"{path}: fewer than 2 paired GNSS samples")
    grid: FixGrid[int] = FixGrid(sample_period_s)
    demand = GnssDemand(SampleGrid(sample_period_s), speed_mode)
    samples: list[DemandSample] = []
    altitudes: list[float] = []
    for ns in stamps:
        for r in grid.add(ns, ns):
            if samples and r.k != samples[-1].k + 1 and not bridge_gaps:
                gap = (r.k - samples[-1].k) * sample_period_s
                raise ValueError(
                    f"{path}: no GNSS fix within {0.5 * sample_period_s:g} s of drive time "
                    f"{(samples[-1].k + 1) * sample_period_s:g} s ({gap:g} s gap): an offline "
                    "cycle is not repaired; play the bag through the graph (the history node "
                    "interpolates or reports the gap)"
                )
            f = r.value
            fix = fixes[f]
            if bridge_gaps and not math.isfinite(fix[0]):
                # a fix without a height: the road's altitude there is bridged below, the
                # demand sample gets the last height (no step for the grade rule)
                fix = (next((a for a in reversed(altitudes) if math.isfinite(a)), 0.0), *fix[1:])
            try:
                d = demand.sample(r.ns, velocities[f], *fix)
            except ValueError as exc:
                raise ValueError(f"{path}: {exc}") from None
            demand.commit(d)
            samples.append(d)
            altitudes.append(fixes[f][0])
    k = np.array([d.k for d in samples], dtype=np.float64)
    time = np.array([d.drive_time_s for d in samples])
    speed = np.array([d.speed for d in samples])
    slope = np.array([d.slope for d in samples])
    alt = np.array(altitudes)
    known = np.isfinite(alt)  # every height when bridge_gaps is off (refused above)
    if not known.any():  # a receiver without heights: a level road, as a cycle file without one
        alt = np.zeros(alt.size)
    elif not known.all():
        alt = np.interp(k, k[known], alt[known])
    full = np.arange(k[0], k[-1] + 1.0)
    if full.size != k.size:  # gaps bridged (only with bridge_gaps: refused above otherwise)
        time, speed, slope, alt = (np.interp(full, k, x) for x in (time, speed, slope, alt))
    return cycles.DriveCycle(name or Path(path).name, time, speed, slope, alt)


@dataclass(frozen=True)
class HistoryReading:
    """A GNSS bag as the history node's step answers it (:func:`read_gnss_bag_as_history`)."""

    cycle: DriveCycle  # the simulated demand samples (drive time, speed, slope)
    demands: tuple[DemandSample, ...]  # every demand the step gave, skipped ones too
    repairs: dict[str, int]  # Repaired events by kind (the history node's /diagnostics counters)


def history_node_settings() -> dict[str, Any]:
    """The history node's ``horizon_s``, ``speed_mode``, ``sample_period_s`` and
    ``pair_tolerance_s`` of config/nodes.yaml (the graph's defaults; read here without rclpy)."""
    from hev_ecms_ros.core.config import load_yaml

    params = (load_yaml("nodes").get("history_node") or {}).get("ros__parameters") or {}
    return {
        "horizon_s": float(params.get("horizon_s", 900.0)),
        "speed_mode": str(params.get("speed_mode", "norm")),
        "sample_period_s": float(params.get("sample_period_s", 1.0)),
        "pair_tolerance_s": float(params.get("pair_tolerance_s", 0.0)),
    }


def read_gnss_bag_as_history(path: str | Path, name: str | None = None) -> HistoryReading:
    """The demand samples the lock-step graph simulates for a GNSS bag: the samples the replay
    plays (``bag.replay_input.load_replay_samples``: stamp order, fix then velocity) fed to the
    history node's own step (``core.onboard.GnssHistory.from_config`` with the history node's
    settings of config/nodes.yaml), which pairs, grids, checks and repairs them
    (``core.onboard.quality``: held speeds and slopes, short gaps interpolated). The cycle is the
    simulated samples in order: time = drive time (k·dt), speed and slope as the step gave them (the
    acceleration of a cycle, the backward difference, is the step's on contiguous samples),
    altitude the fixes' heights (bridged where a sample has none: the road the replay
    previews).

    The graph does not simulate a sample it skips nor a dropout (a gap longer than
    config/gnss.yaml ``max_gap_s``): a uniform cycle cannot leave them out as the graph does,
    so such a bag raises ValueError naming the bag, the time and the rule (a skipped fix
    before the first usable one is no sample of the drive, as in the graph)."""
    from collections import Counter

    import numpy as np

    from hev_ecms_ros.bag.replay_input import load_replay_samples
    from hev_ecms_ros.bag.typesupport import deserialize
    from hev_ecms_ros.codec import (
        CDR_READERS,
        unpack_fix,
        unpack_fix_position,
        unpack_velocity,
    )
    from hev_ecms_ros.core import cycles
    from hev_ecms_ros.core.onboard import DemandSample, GnssHistory, Quality, Repaired

    node = history_node_settings()
    dt = node["sample_period_s"]
    played, types, _report = load_replay_samples(path, dt)
    # the samples do not depend on the horizon (it places the windows, not read here)
    step = GnssHistory.from_config(
        node["horizon_s"], dt, node["speed_mode"], pair_tolerance_s=node["pair_tolerance_s"]
    )
    demands: list[DemandSample] = []
    repairs: Counter[str] = Counter()
    heights: dict[int, float] = {}  # fix stamp ns -> its altitude
    gap_s: float | None = None  # the last dropout's missing samples x dt
    for sample in played:
        for topic, data, _log_ns in sample.messages:
            read = CDR_READERS.get(types[topic])
            try:
                msg = read(data) if read is not None else None
                if msg is None:
                    msg = deserialize(data, types[topic])
                if topic == topics.GNSS_FIX.name:
                    ns, altitude, status = unpack_fix(msg)
                    heights[ns] = float(altitude)
                    events = step.add_fix(ns, altitude, status, *unpack_fix_position(msg))
                else:
                    ns, velocity = unpack_velocity(msg)
                    events = step.add_velocity(ns, velocity)
            except ValueError as exc:
                raise ValueError(f"{path}: {topic} at {sample.stamp_ns} ns: {exc}") from None
            for e in events:
                if isinstance(e, Repaired):
                    repairs[e.kind] += 1
                    if e.kind == "dropout":
                        gap_s = e.seconds
                elif isinstance(e, DemandSample):
                    demands.append(e)
                    if e.quality & Quality.SKIPPED and e.k >= 0:
                        what = f"skips the sample at drive time {e.drive_time_s:g} s"
                    elif e.quality & Quality.AFTER_GAP:
                        span = "" if gap_s is None else f"{gap_s:g} s "
                        what = (
                            f"leaves out a {span}dropout before drive time "
                            f"{e.drive_time_s:g} s (config/gnss.yaml max_gap_s exceeded)"
                        )
                    else:
                        continue
                    raise ValueError(
                        f"{path}: the history step {what}: the graph does not simulate it and "
                        "a cycle cannot leave it out; play the bag through the graph "
                        "(hev-ecms launch --bag)"
                    )
    simulated = [d for d in demands if not d.quality & Quality.SKIPPED]
    if len(simulated) < 2:
        raise ValueError(f"{path}: fewer than 2 GNSS samples the history step simulates")
    # the sample grid's drive times (k·dt; consecutive k: gaps refused above)
    time = np.array([d.k for d in simulated], dtype=np.float64) * dt
    speed = np.array([d.speed for d in simulated])
    slope = np.array([d.slope for d in simulated])
    # the road's altitude: the height of the fix each sample was made of (the nearest fix stamp
    # within half a sample), bridged linearly where a sample has none (interpolated, a fix
    # without a height), level where no fix has one: the road the replay previews
    # (cycle_from_gnss_bag with bridge_gaps)
    fix_ns = np.array(sorted(heights), dtype=np.int64)
    fix_h = np.array([heights[n] for n in fix_ns.tolist()])
    stamp = np.array([round(d.time_s * 1e9) for d in simulated], dtype=np.int64)
    i = np.clip(np.searchsorted(fix_ns, stamp), 1, fix_ns.size - 1) if fix_ns.size > 1 else 0
    near = np.where(np.abs(fix_ns[i - 1] - stamp) < np.abs(fix_ns[i] - stamp), i - 1, i)
    alt = np.where(np.abs(fix_ns[near] - stamp) <= round(0.5 * dt * 1e9), fix_h[near], np.nan)
    known = np.isfinite(alt)
    if not known.any():
        alt = np.zeros(alt.size)
    elif not known.all():
        k = np.arange(alt.size, dtype=np.float64)
        alt = np.interp(k, k[known], alt[known])
    cycle = cycles.DriveCycle(name or Path(path).name, time, speed, slope, alt)
    return HistoryReading(cycle, tuple(demands), dict(repairs))


def make_bags(out: str | Path, names: tuple[str, ...] = BAG_NAMES) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in names:
        if name not in BAG_NAMES:
            raise ValueError(f"make-bags: unknown bag {name!r}; choose from {', '.join(BAG_NAMES)}")
        paths.append(write_gnss_bag(bag_cycle(name), out / name))
    return paths


GNSS_TOPICS = (topics.GNSS_FIX.name, topics.GNSS_VEL.name)


class Sample:
    """The messages of one GNSS sample (same header stamp)."""

    __slots__ = ("messages", "stamp_ns")

    def __init__(self, stamp: int) -> None:
        self.stamp_ns = stamp
        self.messages: list[tuple[str, bytes, int]] = []  # topic, cdr, log time
