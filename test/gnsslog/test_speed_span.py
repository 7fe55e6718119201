"""Speeds from positions (a log without speeds) at 1-10 Hz, against a synthetic drive whose
true speed is known: the speed profile below (accelerating, braking, a 90 degree bend of
60 m radius) driven on the WGS-84 ellipsoid, its fixes displaced by Gaussian noise of sigma
1-3 m per axis (seeded), written as a GPX 1.1 track without speeds and imported.

The bound the speed error's RMS is held to (config/gnss_import.yaml speed_span_s, span 2T):
the path j0 -> i -> j1 over t(j1) - t(j0) differs from the true speed by

* the noise along the track: (e(j1) - e(j0)) / 2T to first order (the middle fix's error
  cancels), variance 2 sigma^2 / (2T)^2;
* the noise across it: each leg of length c = vT gains about n^2 / 2c for a sideways error n
  of variance 2 sigma^2, two legs over 2T: a bias sigma^2 / (v T^2), largest at the lowest
  speed of the profile;
* the profile itself: exact for constant acceleration; a step in acceleration of da biases
  the samples within T of it by da (T - |s|)^2 / (4T), mean square da^2 T^2 / 80 over those
  2T; the bend's chords fall short of its arc by (vT/R)^2 / 24, 0.2 % here (left out).

The three added in quadrature give the RMS bound; the RMS of 4 seeds x 100 s (about 200
independent spans) is held within 15 % of it (3 x its sampling error, 1 / sqrt(2 x 200)).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from pyproj import Geod

from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log
from hev_ecms_ros.gnsslog.drive import ImportedDrive

from .logs import T0, nmea, write_gpx

GEOD = Geod(ellps="WGS84")
LAT0, LON0 = 48.137, 11.575
# (until t s, acceleration m/s^2), from 8 m/s at t = 0
PHASES = (
    (8.0, 2.0),
    (30.0, 0.0),
    (34.0, -2.5),
    (40.0, 0.0),
    (50.0, 0.0),
    (60.0, 1.5),
    (80.0, -1.0),
)
V0 = 8.0
BEND = (40.0, 60.0)  # starts at 40 s (at 14 m/s), radius m, 90 degrees to the left
DURATION_S = 100.0
SEEDS = (0, 1, 2, 3)


def true_speed(t: np.ndarray) -> np.ndarray:
    """The profile's speed (m/s) at times t (s): piecewise constant acceleration."""
    v = np.full(t.shape, V0)
    start = 0.0
    for end, a in PHASES:
        v += a * np.clip(t - start, 0.0, end - start)
        start = end
    return v


def accel_steps() -> list[float]:
    """The steps in acceleration (m/s^2) of the profile."""
    a = [0.0, *(a for _, a in PHASES), 0.0]
    return [abs(y - x) for x, y in itertools.pairwise(a) if y != x]


def true_track(rate_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Times, true speeds, latitudes and longitudes of the fixes: the path integrated on a
    fine grid in a local east/north plane (heading 30 degrees, then the bend), placed on the
    ellipsoid by its azimuth and distance from the start (over 2 km the plane's distances
    differ from the ellipsoid's by well under 1 mm)."""
    fine = 1000
    tf = np.linspace(0.0, DURATION_S, round(DURATION_S * fine) + 1)
    vf = true_speed(tf)
    start, radius = BEND
    arc = math.pi / 2 * radius
    sf = np.concatenate([[0.0], np.cumsum((vf[:-1] + vf[1:]) / 2 / fine)])
    s_bend = float(np.interp(start, tf, sf))
    turned = np.clip(sf - s_bend, 0.0, arc) / radius  # rad, to the left
    heading = np.radians(30.0) - turned
    ds = np.diff(sf)
    mid = (heading[:-1] + heading[1:]) / 2
    east = np.concatenate([[0.0], np.cumsum(ds * np.sin(mid))])
    north = np.concatenate([[0.0], np.cumsum(ds * np.cos(mid))])
    n = round(DURATION_S * rate_hz) + 1
    pick = np.round(np.arange(n) / rate_hz * fine).astype(np.int64)
    lon, lat, _ = GEOD.fwd(
        np.full(n, LON0),
        np.full(n, LAT0),
        np.degrees(np.arctan2(east[pick], north[pick])),
        np.hypot(east[pick], north[pick]),
    )
    return tf[pick], vf[pick], np.asarray(lat), np.asarray(lon)


def noisy(lat: np.ndarray, lon: np.ndarray, sigma: float, seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    e, n = rng.normal(0.0, sigma, lat.size), rng.normal(0.0, sigma, lat.size)
    lo, la, _ = GEOD.fwd(lon, lat, np.degrees(np.arctan2(e, n)), np.hypot(e, n))
    return np.asarray(la), np.asarray(lo)


def imported(path: Path, t: np.ndarray, lat: np.ndarray, lon: np.ndarray) -> ImportedDrive:
    rows = [
        (T0 + float(x), float(a), float(b), 500.0, 0.0) for x, a, b in zip(t, lat, lon, strict=True)
    ]
    return build_drive(read_log(write_gpx(path, rows, speed=False)), ImportRules.from_config())


@pytest.fixture(scope="module")
def rules() -> ImportRules:
    return ImportRules.from_config()


def rms_bound(sigma: float, rules: ImportRules) -> float:
    half = rules.speed_span_s / 2
    v_min = float(true_speed(np.linspace(0, DURATION_S, 10001)).min())
    along = 2 * sigma**2 / rules.speed_span_s**2
    across = (sigma**2 / (v_min * half**2)) ** 2
    profile = sum(da**2 * half**2 / 80 * 2 * half for da in accel_steps()) / DURATION_S
    return math.sqrt(along + across + profile)


@pytest.mark.parametrize("rate_hz", [10, 5])
@pytest.mark.parametrize("sigma", [1.0, 2.0, 3.0])
def test_speed_from_noisy_positions_is_within_the_bound_at_any_rate(
    tmp_path: Path, rules: ImportRules, rate_hz: int, sigma: float
) -> None:
    t, v, lat, lon = true_track(rate_hz)
    errors = []
    for seed in SEEDS:
        la, lo = noisy(lat, lon, sigma, seed)
        drive = imported(tmp_path / f"n{seed}.gpx", t, la, lo)
        assert drive.summary.speed_from == "positions"
        assert drive.n == t.size and not drive.summary.dropouts and not drive.summary.jumps
        errors.append(drive.speed_mps - v)
        # never above the true top speed by more than two fixes within the accuracy allow
        # over the span (config/gnss.yaml horizontal_accuracy_m, 95 %; sigma <= 3 m)
        limit = v.max() + 2 * rules.stop_displacement_m / rules.speed_span_s
        assert drive.summary.max_speed_mps <= limit
    rms = float(np.sqrt(np.mean(np.concatenate(errors) ** 2)))
    assert rms <= 1.15 * rms_bound(sigma, rules)


@pytest.mark.parametrize("rate_hz", [10, 5])
def test_velocity_direction_from_noisy_positions(
    tmp_path: Path, rules: ImportRules, rate_hz: int
) -> None:
    """The direction of the chord j0 -> j1, centred on the fix: a position error across the
    track turns it by (e(j1) - e(j0)) / 2vT, RMS sigma sqrt(2) / (2 v T) rad at most at the
    lowest speed; on the bend (constant speed and yaw rate) the chord is parallel to the
    tangent at the middle fix."""
    sigma = 3.0
    t, v, lat, lon = true_track(rate_hz)
    la, lo = noisy(lat, lon, sigma, 7)
    drive = imported(tmp_path / "h.gpx", t, la, lo)
    # the true heading: the azimuth along the noise-free track between its fixes 1 ms apart
    t_fine, _, lat_f, lon_f = true_track(1000.0)
    k = np.searchsorted(t_fine, t).clip(1, t_fine.size - 2)
    az_true, _, _ = GEOD.inv(lon_f[k - 1], lat_f[k - 1], lon_f[k + 1], lat_f[k + 1])
    az = np.degrees(np.arctan2(drive.east_mps, drive.north_mps))
    err = np.radians((az - np.asarray(az_true) + 180.0) % 360.0 - 180.0)
    np.testing.assert_allclose(np.hypot(drive.east_mps, drive.north_mps), drive.speed_mps)
    bound = sigma * math.sqrt(2) / (rules.speed_span_s * float(v.min()))
    assert float(np.sqrt(np.mean(err**2))) <= 1.15 * bound


def test_a_1_hz_log_keeps_its_two_neighbour_speeds_bit_for_bit(tmp_path: Path) -> None:
    """At 1 Hz (steps jittered 0.998-1.002 s as a receiver's stamps are) the span is the two
    neighbours: the geodesic to each over the time between, the two steps' sum, one-sided at
    the ends (the rule before the span), computed here directly with pyproj."""
    t, _, lat, lon = true_track(1)
    rng = np.random.default_rng(3)
    t = t + np.concatenate([[0.0], rng.uniform(-0.002, 0.002, t.size - 2), [0.0]])
    la, lo = noisy(lat, lon, 2.0, 11)
    drive = imported(tmp_path / "one.gpx", t, la, lo)
    tn = drive.time_ns
    _, _, d = GEOD.inv(drive.lon_deg[:-1], drive.lat_deg[:-1], drive.lon_deg[1:], drive.lat_deg[1:])
    d = np.asarray(d)
    dt = np.diff(tn).astype(np.float64) / 1e9
    want = np.empty(tn.size)
    want[0] = d[0] / dt[0]
    want[-1] = d[-1] / dt[-1]
    want[1:-1] = (d[:-1] + d[1:]) / (dt[:-1] + dt[1:])
    assert np.array_equal(drive.speed_mps, want)


def test_the_span_never_crosses_a_dropout(tmp_path: Path) -> None:
    """10 Hz due east at 10 m/s, a 3 s dropout, then 20 m/s (no noise): every speed is its own
    side's (the span shortened towards the dropout, one-sided at it). The gap covers 101 m, 55 m
    more than its end speeds' mean held over it, so no variable-rate step explains it."""
    t = np.concatenate([np.arange(0.0, 5.0, 0.1), np.arange(8.0, 13.0, 0.1)])
    s = np.where(t < 6.0, 10.0 * t, 150.0 + 20.0 * (t - 8.0))
    lon, lat, _ = GEOD.fwd(np.full(t.size, LON0), np.full(t.size, LAT0), np.full(t.size, 90.0), s)
    drive = imported(tmp_path / "gap.gpx", t, np.asarray(lat), np.asarray(lon))
    assert len(drive.summary.dropouts) == 1
    np.testing.assert_allclose(drive.speed_mps, np.where(t < 6.0, 10.0, 20.0), rtol=1e-3)


def test_the_distance_is_the_speeds_integrated(tmp_path: Path, rules: ImportRules) -> None:
    """The noisy 10 Hz track: the geodesic between consecutive fixes sums the noise's zig-zag
    (about sigma sqrt(2) per 1.4-2.5 m step), the summary's distance is the speeds integrated:
    within the accuracy of its two end fixes plus the across-track bias of every speed
    (sigma^2 / (v T^2), integrated over the drive at the lowest speed)."""
    sigma = 3.0
    t, v, lat, lon = true_track(10)
    la, lo = noisy(lat, lon, sigma, 5)
    drive = imported(tmp_path / "d.gpx", t, la, lo)
    true_m = float(np.sum((v[:-1] + v[1:]) / 2 * np.diff(t)))
    assert drive.summary.distance_m > 2.0 * true_m  # the zig-zag, before the rule
    half = rules.speed_span_s / 2
    bias_m = sigma**2 / (float(v.min()) * half**2) * DURATION_S
    assert abs(drive.summary.travelled_m - true_m) <= 2 * rules.stop_displacement_m + bias_m


def _gga_only(path: Path, t: np.ndarray, lat: np.ndarray, lon: np.ndarray) -> Path:
    """GGA sentences only (no speed, no date: times of day from 12:00:00), as a receiver set
    to position output alone writes them; minutes to 1e-6 (0.2 mm)."""

    def dm(x: float, width: int, hemi: str) -> str:
        d = int(abs(x))
        return f"{d:0{width}d}{(abs(x) - d) * 60:09.6f},{hemi}"

    lines = []
    for x, la, lo in zip(t, lat, lon, strict=True):
        cs = round(float(x) * 100)
        tod = f"12{cs // 6000:02d}{cs // 100 % 60:02d}.{cs % 100:02d}"
        lines.append(
            nmea(
                f"GPGGA,{tod},{dm(la, 2, 'N' if la >= 0 else 'S')},"
                f"{dm(lo, 3, 'E' if lo >= 0 else 'W')},1,08,1.0,500.0,M,47.0,M,,"
            )
        )
    path.write_text("\n".join(lines) + "\n", encoding="ascii")
    return path


def test_the_live_players_velocities_of_a_gga_only_10_hz_log(
    tmp_path: Path, rules: ImportRules
) -> None:
    """`hev-ecms play-nmea` of a GGA-only 10 Hz log plays the velocities the import's rule
    gives (the live graph's history node takes its speed from them): within the same bound."""
    from hev_ecms_ros.commands.play_nmea import drive_epochs

    sigma = 2.0
    t, v, lat, lon = true_track(10)
    la, lo = noisy(lat, lon, sigma, 9)
    epochs = drive_epochs(str(_gga_only(tmp_path / "gga.nmea", t, la, lo)), 10.0)
    assert len(epochs) == t.size
    speed = np.hypot([e.east_mps for e in epochs], [e.north_mps for e in epochs])
    np.testing.assert_allclose([e.t_s for e in epochs], t, atol=1e-6)
    rms = float(np.sqrt(np.mean((speed - v) ** 2)))
    assert rms <= 1.15 * rms_bound(sigma, rules)
