"""`hev-ecms play-nmea FILE [--rate-hz 5] [--fix TOPIC] [--vel TOPIC] [--duration S]
[--start S] [--jitter-ms MS] [--vel-delay-ms MS] [--seed N] [--wait-subscribers N]`: a stand-in
GNSS receiver driver for ``hev-ecms launch --live``.

It plays a real NMEA 0183 log (read by the project's reader, ``gnsslog.read_log``; the drive
``gnsslog.build_drive`` makes of it, logger gaps that hide a stop filled in) in real time as
NavSatFix on ``--fix`` and TwistStamped on ``--vel`` (default ``fix`` and ``vel``, the topics of
nmea_navsat_driver), best-effort as drivers publish, at ``--rate-hz`` epochs a second: each
epoch's position, height and ENU velocity linear in time between the log's fixes at the epoch's
drive time (the log's own speeds, not faster: a 1 Hz log played at 5 Hz is the same drive
sampled five times as often; no height, NaN, where either fix has none); inside a dropout of
the log (no fix) nothing is published. The epochs are on the log's drive time from its first
fix, every 1/``--rate-hz`` s, not at the log's own fix times: a log whose fixes are not on that
grid (an irregular receiver) gives the live graph speeds interpolated between its fixes where
the offline run (``hev-ecms import``, then ``simulate --cycle``) takes the log's own fix that
the grid rule (``core.onboard.FixGrid``) picks for each 1 s grid time, so their figures differ
by that interpolation; for a log whose fixes all fall on that grid (a regular receiver played
at its own rate) they are the same. As a
driver does, each message is stamped with the system clock when it is sent: epoch k is sent at
k/rate s after the start plus a uniform delay of up to ``--jitter-ms`` (the serial line and the
driver's read loop), and its velocity ``--vel-delay-ms`` after its fix (nmea_navsat_driver stamps
the GGA that gives the fix and the RMC/VTG that gives the velocity as it reads each), so the
two stamps of one epoch differ; ``--vel-delay-ms 0`` stamps both with the fix's time, as the
driver does with ``useRMC`` (one RMC sentence gives both). ``--wait-subscribers N``: start once
both publishers have matched N subscriptions (a test's way to count what it fed; a driver does
not wait).

It stops after ``--duration`` s of playing (default: the whole log) or on SIGINT, and prints
``epochs: N`` (epochs published), ``first_stamp_ns:`` and ``last_stamp_ns:`` (their fixes'
stamps).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Any

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class Epoch:
    """What one epoch publishes (drive time ``t_s`` from the log's first fix)."""

    t_s: float
    lat_deg: float
    lon_deg: float
    height_m: float
    east_mps: float
    north_mps: float
    status: int


def drive_epochs(
    path: str, rate_hz: float, start_s: float = 0.0, drive_number: int | None = None
) -> list[Epoch]:
    """The epochs of the log (its ``drive_number``-th drive, from 1, when it holds several) at
    ``rate_hz`` from ``start_s`` s of drive time on (see the module docstring); ValueError
    (naming the file) for a log the reader refuses."""
    import numpy as np

    from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log

    # an NMEA log whatever its name ends in (.nmea, .log, .txt, a u-blox .ubx)
    drive = build_drive(read_log(path, "nmea"), ImportRules.from_config(), drive_number)
    t = (drive.time_ns - drive.time_ns[0]).astype(np.float64) / NS_PER_S
    tau = np.arange(start_s, t[-1] + 1e-9, 1.0 / rate_hz)
    gaps = [
        (float((d.start_ns - drive.time_ns[0]) / NS_PER_S), d.duration_s)
        for d in drive.summary.dropouts
    ]
    keep = np.ones(tau.size, dtype=bool)
    for t0, length in gaps:
        keep &= ~((tau > t0) & (tau < t0 + length))
    tau = tau[keep]
    cols = [np.interp(tau, t, c) for c in (drive.lat_deg, drive.lon_deg)]
    vel = [np.interp(tau, t, c) for c in (drive.east_mps, drive.north_mps)]
    k = np.clip(np.searchsorted(t, tau, side="right") - 1, 0, t.size - 1)
    status = drive.status[k]
    # the height linear between the drive's two samples around the epoch (the drive already
    # bridges short runs without one, ImportRules.height_bridge_s); none (NaN, as a driver
    # publishes a fix without one) where either has none: no height is held or extrapolated
    # from a sample that has one, so the graph sees the heights the offline run of the log does
    h = drive.height_m
    k1 = np.minimum(k + 1, t.size - 1)
    span = t[k1] - t[k]
    w = np.divide(tau - t[k], span, out=np.zeros(tau.size), where=span > 0)
    with np.errstate(invalid="ignore"):
        height = np.where(w == 0.0, h[k], h[k] + (h[k1] - h[k]) * w)
    return [
        Epoch(float(a), float(b), float(c), float(d), float(e), float(f), int(g))
        for a, b, c, d, e, f, g in zip(
            tau, cols[0], cols[1], height, vel[0], vel[1], status, strict=True
        )
    ]


def play(args: argparse.Namespace) -> int:
    import random

    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from rclpy.utilities import try_shutdown

    from hev_ecms_ros.bag.gnss import gnss_sample_cdr
    from hev_ecms_ros.topics import GNSS_FIX, GNSS_VEL, msg_class

    epochs = drive_epochs(args.file, args.rate_hz, args.start, args.drive)
    if args.duration is not None:
        epochs = [e for e in epochs if e.t_s - args.start < args.duration]
    rng = random.Random(args.seed)
    rclpy.init()
    node = rclpy.create_node("nmea_player")
    fix_pub = node.create_publisher(msg_class(GNSS_FIX.type), args.fix, qos_profile_sensor_data)
    vel_pub = node.create_publisher(msg_class(GNSS_VEL.type), args.vel, qos_profile_sensor_data)
    sent: list[int] = []
    try:
        while min(fix_pub.get_subscription_count(), vel_pub.get_subscription_count()) < int(
            args.wait_subscribers
        ):
            time.sleep(0.05)
        wall0 = time.monotonic()
        t0 = epochs[0].t_s if epochs else 0.0
        for e in epochs:
            due = wall0 + (e.t_s - t0) + rng.uniform(0.0, args.jitter_ms * 1e-3)
            _sleep_until(due)
            ns = time.time_ns()
            fix, _ = gnss_sample_cdr(
                ns, e.lat_deg, e.lon_deg, e.height_m, e.east_mps, e.north_mps, 0.0, e.status
            )
            fix_pub.publish(fix)
            vns = ns
            if args.vel_delay_ms > 0:
                _sleep_until(time.monotonic() + args.vel_delay_ms * 1e-3)
                vns = time.time_ns()
            _, vel = gnss_sample_cdr(
                vns, e.lat_deg, e.lon_deg, e.height_m, e.east_mps, e.north_mps, 0.0, e.status
            )
            vel_pub.publish(vel)
            sent.append(ns)
        # a receiver keeps running after its last epoch: the node stays until the subscribers
        # had one epoch's time to take it (a best-effort message sent just before the writer
        # is destroyed can be dropped with the writer)
        time.sleep(max(1.0 / float(args.rate_hz), 0.2))
    except KeyboardInterrupt:
        pass
    finally:
        _report(sent)
        node.destroy_node()
        try_shutdown()
    return 0


def _sleep_until(due: float) -> None:
    left = due - time.monotonic()
    if left > 0:
        time.sleep(left)


def _report(sent: list[int]) -> None:
    print(f"epochs: {len(sent)}")
    if sent:
        print(f"first_stamp_ns: {sent[0]}")
        print(f"last_stamp_ns: {sent[-1]}")


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "play-nmea", help="play an NMEA log as a GNSS driver's topics in real time (live tests)"
    )
    p.add_argument("file", help="an NMEA 0183 log (RMC/GGA/VTG)")
    p.add_argument("--rate-hz", type=_positive, default=5.0, help="epochs per second (default 5)")
    p.add_argument("--fix", default="fix", help="NavSatFix topic (nmea_navsat_driver's: fix)")
    p.add_argument("--vel", default="vel", help="TwistStamped topic (nmea_navsat_driver's: vel)")
    p.add_argument("--duration", type=_positive, default=None, help="stop after S s")
    p.add_argument("--start", type=_non_negative, default=0.0, help="from S s into the drive")
    p.add_argument(
        "--drive",
        type=int,
        metavar="N",
        help="of a log that holds several drives (as hev-ecms import --drive), the N-th",
    )
    p.add_argument(
        "--jitter-ms",
        type=_non_negative,
        default=5.0,
        help="each epoch sent up to J ms late, uniform (default 5)",
    )
    p.add_argument(
        "--vel-delay-ms",
        type=_non_negative,
        default=10.0,
        help="ms from an epoch's fix to its vel (default 10)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the jitter")
    p.add_argument(
        "--wait-subscribers", type=int, default=0, help="start once N subscriptions matched"
    )
    p.set_defaults(func=play)
