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
At 5-10 Hz the positions the path is taken through are first smoothed over their own spans
(drive.py smoothed_positions): the noise along the track falls to sigma sqrt(2 sum l^2) / 2T
(0.19-0.27 sigma for the 0.71 sigma above) while a step in acceleration is spread over 4T, not
2T; the bound above still holds them, and the tests after it hold what the smoothing is for:
the acceleration noise and a standing car's speed.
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


@pytest.mark.parametrize("rate_hz", [1.0, 0.5])
def test_a_1_hz_log_keeps_its_two_neighbour_speeds_bit_for_bit(
    tmp_path: Path, rate_hz: float
) -> None:
    """At 1 Hz and 0.5 Hz (steps jittered by up to 2 ms as a receiver's stamps are) the span
    is the two neighbours, its positions the fixes as logged: the geodesic to each over the
    time between, the two steps' sum, one-sided at the ends (the rule before the span),
    computed here directly with pyproj."""
    t, _, lat, lon = true_track(rate_hz)
    rng = np.random.default_rng(3)
    t = t + np.concatenate([[0.0], rng.uniform(-0.002, 0.002, t.size - 2), [0.0]])
    la, lo = noisy(lat, lon, 2.0, 11)
    drive = imported(tmp_path / "one.gpx", t, la, lo)
    assert drive.n == t.size
    tn = drive.time_ns
    _, _, d = GEOD.inv(drive.lon_deg[:-1], drive.lat_deg[:-1], drive.lon_deg[1:], drive.lat_deg[1:])
    d = np.asarray(d)
    dt = np.diff(tn).astype(np.float64) / 1e9
    want = np.empty(tn.size)
    want[0] = d[0] / dt[0]
    want[-1] = d[-1] / dt[-1]
    want[1:-1] = (d[:-1] + d[1:]) / (dt[:-1] + dt[1:])
    assert np.array_equal(drive.speed_mps, want)


def level_weights(rate_hz: float, rules: ImportRules) -> np.ndarray:
    """The weights of the local line's value at a sample inside a 5-10 Hz segment (uniform
    steps, the span's ends T away): symmetric, so its slope term vanishes and the value is the
    tricube-weighted mean, w = (1 - |s / T|^3)^3 (the ends weigh 0)."""
    k = round(rules.speed_span_s / 2 * rate_hz)
    w = (1.0 - np.abs(np.arange(-k, k + 1) / k) ** 3) ** 3
    return np.asarray(w / w.sum())


def interior(t: np.ndarray, rules: ImportRules) -> np.ndarray:
    """The samples whose span and whose span ends' own spans lie inside the track (2T from
    its ends; nearer, the local line is fitted to one side)."""
    return np.asarray((t >= t[0] + rules.speed_span_s) & (t <= t[-1] - rules.speed_span_s))


@pytest.mark.parametrize("rate_hz", [10, 5])
@pytest.mark.parametrize("sigma", [1.0, 3.0])
def test_the_acceleration_noise_of_a_noisy_5_10_hz_track_is_within_its_derived_bound(
    tmp_path: Path, rules: ImportRules, rate_hz: int, sigma: float
) -> None:
    """Along the track a speed is (p(j1) - p(j0)) / 2T of the smoothed positions p, each the
    weighted mean sum l_m e_m of the noise around it; the next sample's moves both ends by one
    step, so consecutive speeds differ by two independent changes of sd sigma sqrt(sum (l_m -
    l_(m-1))^2): an acceleration noise of sd sigma sqrt(2 sum dl^2) / (2T dt) (10 Hz: 0.33
    sigma m/s^2; with the fixes as logged it was the change of two fixes' noise, sigma /
    (T dt), 10 sigma m/s^2). The estimate without noise is a positive-weighted mean of the
    true speeds, so its acceleration never exceeds the profile's largest (2.5 m/s^2); the
    p99 of |acceleration| is held within that plus 2.576 sd (the 99th percentile of a
    Gaussian's magnitude), 15 % more for the sampling of 4 seeds; the noise's part, at sigma =
    3 m, within half the tyre adhesion limit."""
    t, _, lat, lon = true_track(rate_hz)
    dl = np.diff(np.concatenate([[0.0], level_weights(rate_hz, rules), [0.0]]))
    dt = 1.0 / rate_hz
    sd = sigma * math.sqrt(2.0 * float(np.sum(dl**2))) / (rules.speed_span_s * dt)
    a_true = max(abs(a) for _, a in PHASES)
    accel = []
    for seed in SEEDS:
        la, lo = noisy(lat, lon, sigma, seed)
        drive = imported(tmp_path / f"a{seed}.gpx", t, la, lo)
        a = np.diff(drive.speed_mps) / (np.diff(drive.time_ns) / 1e9)
        inner = interior(t, rules)
        accel.append(np.abs(a[inner[:-1] & inner[1:]]))
    p99 = float(np.percentile(np.concatenate(accel), 99))
    bound = 1.15 * (a_true + 2.576 * sd)
    assert p99 <= bound
    if sigma == 3.0:
        assert 2.576 * sd <= rules.max_accel_mps2 / 2


@pytest.mark.parametrize("rate_hz", [10, 5])
def test_a_standing_cars_speed_from_noisy_5_10_hz_positions_is_its_derived_mean(
    tmp_path: Path, rules: ImportRules, rate_hz: int
) -> None:
    """A car standing 60 s, its fixes scattered by sigma per axis: each leg of the path
    j0 -> i -> j1 is the difference of two smoothed positions T apart, whose weights overlap
    by half, per axis of sd s = sigma sqrt(2 sum l^2 - 2 sum l_m l_(m+K)); its length is
    Rayleigh, mean s sqrt(pi / 2); the speed, two legs over 2T, has mean s sqrt(pi / 2) / T
    (10 Hz: 0.42 sigma; with the fixes as logged sigma sqrt(pi), 1.77 sigma). Held within 15
    % (the spans are 2T long: about 120 independent ones over 4 seeds, the Rayleigh mean's
    sampling error 0.52 / sqrt(120), 5 %, three times)."""
    sigma = 2.0
    t = np.arange(0.0, 60.0 + 1e-9, 1.0 / rate_hz)
    lat, lon = np.full(t.size, LAT0), np.full(t.size, LON0)
    weights = level_weights(rate_hz, rules)
    k = (weights.size - 1) // 2
    overlap = float(np.sum(weights[k:] * weights[: k + 1]))
    s = sigma * math.sqrt(2.0 * float(np.sum(weights**2)) - 2.0 * overlap)
    want = s * math.sqrt(math.pi / 2.0) / (rules.speed_span_s / 2.0)
    speeds = []
    for seed in SEEDS:
        la, lo = noisy(lat, lon, sigma, seed)
        drive = imported(tmp_path / f"s{seed}.gpx", t, la, lo)
        assert drive.n == t.size and not drive.summary.jumps
        speeds.append(drive.speed_mps[interior(t, rules)])
    mean = float(np.mean(np.concatenate(speeds)))
    assert 0.85 * want <= mean <= 1.15 * want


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
