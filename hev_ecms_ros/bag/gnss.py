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
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hev_ecms_ros import topics
from hev_ecms_ros.codec import GNSS_FIX_FRAME, GNSS_VELOCITY_FRAME
from hev_ecms_ros.core.cycles.preview import Positions
from hev_ecms_ros.core.geodesy import WGS84_A, WGS84_F

if TYPE_CHECKING:
    from collections.abc import Iterable

    from hev_ecms_ros.core.cycles import DriveCycle
    from hev_ecms_ros.core.onboard import SpeedMode
    from hev_ecms_ros.gnsslog import ImportedDrive

BAG_START_NS = 1_700_000_000 * 1_000_000_000  # 2023-11-14T22:13:20Z, an arbitrary fixed epoch
# Route origin: TU/e campus, Eindhoven (the paper's authors' institution); altitude 0 m so that
# the bag altitude equals the cycle altitude bit for bit.
ORIGIN_LAT_DEG = 51.4486
ORIGIN_LON_DEG = 5.4907
ORIGIN_ALT_M = 0.0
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
    """:func:`gnss_bag_drive`'s cycle."""
    return gnss_bag_drive(path, name, speed_mode, sample_period_s, bridge_gaps)[0]


def gnss_bag_drive(
    path: str | Path,
    name: str | None = None,
    speed_mode: SpeedMode = "norm",
    sample_period_s: float = 1.0,
    bridge_gaps: bool = False,
) -> tuple[DriveCycle, Positions]:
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
    drive). Across a gap longer than config/gnss.yaml ``max_gap_s`` (a dropout of the history
    step) the bridged samples' speed is instead the one constant speed that makes the cycle's
    travelled distance at the sample after the gap the history step's there
    (``core.onboard.quality.distance_across_gap``: the chord between the fixes around it), so
    the road's distance is the one the demand samples carry. And the fix's place of each sample
    (bridged as the altitude) at its travelled distance (``cycles.travelled_distance``), with
    the height its fix measured (NaN for a sample bridged or a fix without one)."""
    import numpy as np

    from hev_ecms_ros.bag.reader import BagReader
    from hev_ecms_ros.codec import unpack_fix, unpack_fix_position, unpack_velocity
    from hev_ecms_ros.core import cycles
    from hev_ecms_ros.core.onboard import DemandSample, FixGrid, GnssDemand, SampleGrid
    from hev_ecms_ros.core.onboard.quality import InputLimits, RoadPoint, distance_across_gap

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
    places: list[tuple[float, float]] = []
    points: list[RoadPoint | None] = []  # where each sample was (None: no position)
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
            places.append(fixes[f][2:])
            at_lat, at_lon = fixes[f][2], fixes[f][3]
            points.append(
                RoadPoint(at_lat, at_lon, fixes[f][0]) if math.isfinite(at_lat + at_lon) else None
            )
    k = np.array([d.k for d in samples], dtype=np.float64)
    time = np.array([d.drive_time_s for d in samples])
    speed = np.array([d.speed for d in samples])
    slope = np.array([d.slope for d in samples])
    alt = np.array(altitudes)
    # the heights the fixes measured, on the full grid (NaN: bridged, or a fix without one)
    measured = np.full(int(k[-1] - k[0]) + 1, np.nan)
    measured[(k - k[0]).astype(np.int64)] = alt
    known = np.isfinite(alt)  # every height when bridge_gaps is off (refused above)
    if not known.any():  # a receiver without heights: a level road, as a cycle file without one
        alt = np.zeros(alt.size)
    elif not known.all():
        alt = np.interp(k, k[known], alt[known])
    lat, lon = (np.array([p[i] for p in places]) for i in (0, 1))
    full = np.arange(k[0], k[-1] + 1.0)
    if full.size != k.size:  # gaps bridged (only with bridge_gaps: refused above otherwise)
        bridged_speed = np.interp(full, k, speed)
        max_gap_s = InputLimits.from_config().max_gap_s
        dt = sample_period_s
        for i in np.flatnonzero(np.diff(k) > 1).tolist():
            missing = int(k[i + 1] - k[i]) - 1
            if missing * dt <= max_gap_s + 1e-9:
                continue  # the history step interpolates it: speeds linear, as bridged
            held = 0.5 * (speed[i] + speed[i + 1]) * (missing + 1) * dt
            along = speed_mode == "norm"
            across = distance_across_gap(points[i], points[i + 1], held, along)
            # the samples of the gap, then the one after it at its own speed: the distance
            inner = max(across - speed[i + 1] * dt, 0.0) / (missing * dt)
            j0 = int(k[i] - k[0]) + 1
            bridged_speed[j0 : j0 + missing] = inner
        time, slope, alt, lat, lon = (np.interp(full, k, x) for x in (time, slope, alt, lat, lon))
        speed = bridged_speed
    cycle = cycles.DriveCycle(name or Path(path).name, time, speed, slope, alt)
    where = Positions(cycles.travelled_distance(cycle.speed, cycle.dt), lat, lon, measured)
    return cycle, where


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
