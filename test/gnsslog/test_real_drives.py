"""The real car drives of test/data/drives (README there: sources, licences, trimming) through
the readers and the drive rules, against an independent reading of each file: the fixes counted
by a plain parser of the sentences or rows, the duration, the distance on a sphere (haversine,
IUGG mean radius: within 0.5 % of the WGS-84 geodesic at these latitudes) and the distance the
log's own speeds give. And each is a car drive by its speeds."""

from __future__ import annotations

import csv
import datetime as dt
import math
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log

DRIVES = Path(__file__).resolve().parents[1] / "data" / "drives"
NMEA_DRIVES = (
    "genivi_z205_chablais.nmea",
    "genivi_munich_petuelring.nmea",
    "genivi_geko_regensburg.nmea",
    "dotmorten_mount_rose.nmea",
)
ALL_DRIVES = (
    *NMEA_DRIVES,
    "nrel_gradeit_sample_trip_1.csv",
    "gpsbabel_sbn_delft.gpx",
    "korellas_everland_lap.csv",
)
# Laps of a race circuit: driven at the tyres' grip in every corner and braking zone, never
# cruising, so the median-acceleration rule of a road drive does not describe them (the lap
# below: median |acceleration| 2.5 m/s^2); the speed rules do.
RACE_LAPS = ("korellas_everland_lap.csv",)
R_MEAN = 6_371_008.8  # m, IUGG mean Earth radius


def haversine(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    p, q = np.radians(lat), np.radians(lon)
    a = np.sin(np.diff(p) / 2) ** 2 + np.cos(p[:-1]) * np.cos(p[1:]) * np.sin(np.diff(q) / 2) ** 2
    return 2 * R_MEAN * np.arcsin(np.sqrt(a))


def _deg(text: str, hemi: str) -> float:
    d = 2 if hemi in "NS" else 3
    x = float(text[:d]) + float(text[d:]) / 60
    return -x if hemi in "SW" else x


def plain_nmea(path: Path) -> dict[str, np.ndarray]:
    """Epochs: consecutive RMC/GGA sentences of one time; a fix when RMC says A (its mode not
    N, E, M or S) and GGA quality is 1-5, kept when its time is after the last kept one. The
    day of an epoch is its RMC's date (ddmmyy), else that of the RMC before it (else after it:
    a log starting with GGA), as days since the first."""
    epochs: list[tuple[str, dict[str, list[str]]]] = []
    for line in path.read_text().splitlines():
        f = line.split("*")[0].split(",")
        kind = f[0][3:]
        if kind not in ("RMC", "GGA") or not f[1]:
            continue
        if not epochs or epochs[-1][0] != f[1]:
            epochs.append((f[1], {}))
        epochs[-1][1][kind] = f
    dates = [e["RMC"][9] if "RMC" in e and e["RMC"][9] else None for _, e in epochs]
    known = [d for d in dates if d]
    days, last = [], known[0]
    for d in dates:
        last = d or last
        days.append(dt.datetime.strptime(last, "%d%m%y").date().toordinal())
    t, lat, lon, v = [], [], [], []
    for (tod, e), day in zip(epochs, days, strict=True):
        if "RMC" in e and e["RMC"][2] != "A":
            continue
        # NMEA 0183 2.3 mode: N no fix, E estimated (dead reckoning), M manual, S simulator
        if "RMC" in e and len(e["RMC"]) > 12 and e["RMC"][12] in ("N", "E", "M", "S"):
            continue
        if "GGA" in e and e["GGA"][6] not in ("1", "2", "3", "4", "5"):
            continue
        secs = (day - days[0]) * 86400 + int(tod[:2]) * 3600 + int(tod[2:4]) * 60 + float(tod[4:])
        if t and secs <= t[-1]:
            continue
        src = e.get("GGA", e.get("RMC"))
        assert src is not None
        i = 2 if src[0].endswith("GGA") else 3
        t.append(secs)
        lat.append(_deg(src[i], src[i + 1]))
        lon.append(_deg(src[i + 2], src[i + 3]))
        v.append(float(e["RMC"][7]) * 1852 / 3600 if "RMC" in e and e["RMC"][7] else math.nan)
    return {"t": np.array(t), "lat": np.array(lat), "lon": np.array(lon), "v": np.array(v)}


def plain_csv(path: Path) -> dict[str, np.ndarray]:
    """Rows after the ``#`` lines: time in s (``time_seconds``) or ms (``time_ms``), speed in
    km/h (``speed_kph`` or ``speed_kmh``)."""
    with path.open() as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    if "time_ms" in rows[0]:
        t = np.array([int(r["time_ms"]) / 1000 for r in rows])
    else:
        t = np.array([float(r["time_seconds"]) for r in rows])
    kmh = "speed_kmh" if "speed_kmh" in rows[0] else "speed_kph"
    return {
        "t": t,
        "lat": np.array([float(r["latitude"]) for r in rows]),
        "lon": np.array([float(r["longitude"]) for r in rows]),
        "v": np.array([float(r[kmh]) / 3.6 for r in rows]),
    }


def plain_gpx(path: Path) -> dict[str, np.ndarray]:
    """Every <trkpt> whose <fix> is not "none", with its <time> and GPX 1.0 <speed> (m/s)."""
    import xml.etree.ElementTree as ET

    ns = {"g": "http://www.topografix.com/GPX/1/0"}
    t, lat, lon, v = [], [], [], []
    for p in ET.parse(path).getroot().iterfind(".//g:trkpt", ns):
        if p.findtext("g:fix", namespaces=ns) == "none":
            continue
        when = dt.datetime.fromisoformat(p.findtext("g:time", namespaces=ns) or "")
        t.append(when.timestamp())
        lat.append(float(p.attrib["lat"]))
        lon.append(float(p.attrib["lon"]))
        v.append(float(p.findtext("g:speed", namespaces=ns) or "nan"))
    return {"t": np.array(t), "lat": np.array(lat), "lon": np.array(lon), "v": np.array(v)}


def plain_fit(path: Path) -> dict[str, np.ndarray]:
    """The gps_metadata messages (fitdecode), their system times (timestamp + timestamp_ms, s
    since power-on) put on UTC by the timestamp_correlation message; utc: the receiver's own
    whole-second UTC field of each."""
    import fitdecode

    rows, corr = [], None
    with fitdecode.FitReader(str(path)) as fit:
        for m in fit:
            if not isinstance(m, fitdecode.FitDataMessage):
                continue
            if m.name == "timestamp_correlation":
                corr = m.get_value("timestamp").timestamp() - (
                    m.get_value("system_timestamp") + m.get_value("system_timestamp_ms") / 1000
                )
            elif m.name == "gps_metadata":
                rows.append(
                    (
                        m.get_value("timestamp") + m.get_value("timestamp_ms") / 1000,
                        m.get_value("position_lat") * 180 / 2**31,
                        m.get_value("position_long") * 180 / 2**31,
                        m.get_value("enhanced_speed"),
                        m.get_value("utc_timestamp").timestamp(),
                    )
                )
    assert corr is not None
    a = np.array(rows, dtype=float)
    return {"t": a[:, 0] + corr, "lat": a[:, 1], "lon": a[:, 2], "v": a[:, 3], "utc": a[:, 4]}


def plain(name: str) -> dict[str, np.ndarray]:
    p = DRIVES / name
    readers = {".nmea": plain_nmea, ".csv": plain_csv, ".gpx": plain_gpx, ".fit": plain_fit}
    return readers[p.suffix](p)


@pytest.fixture(scope="module")
def rules() -> ImportRules:
    return ImportRules.from_config()


@pytest.mark.parametrize("name", ALL_DRIVES)
def test_fixes_duration_and_distance_match_an_independent_reading(
    name: str, rules: ImportRules
) -> None:
    ref = plain(name)
    track = read_log(DRIVES / name)
    drive = build_drive(track, rules)
    assert track.n == ref["t"].size
    assert drive.summary.duration_s == pytest.approx(ref["t"][-1] - ref["t"][0], abs=1e-6)
    np.testing.assert_allclose(track.lat_deg, ref["lat"], atol=1e-9)
    np.testing.assert_allclose(track.lon_deg, ref["lon"], atol=1e-9)
    sphere = haversine(ref["lat"], ref["lon"]).sum()
    assert drive.summary.distance_m == pytest.approx(sphere, rel=5e-3)


# measured: distance of the positions / distance of the speeds, steps above 8 m/s: Chablais
# 1.003, Regensburg 1.003, gradeit 1.017, Munich 1.073 (a 2009 receiver in the city, 5-7
# satellites, HDOP up to 2.8: its positions zig-zag). A unit mistake is a factor (1.94 for
# knots as m/s, 3.6 for km/h).
SPEED_TOLERANCE = {"genivi_munich_petuelring.nmea": 0.10}


@pytest.mark.parametrize("name", ALL_DRIVES)
def test_positions_agree_with_the_logs_own_speeds(name: str, rules: ImportRules) -> None:
    """Over consecutive steps of at most 2 s between fixes above 8 m/s, the distance between
    the positions and the log's speeds integrated (trapezoid) agree within 3 % (10 % for the
    noisy Munich receiver): positions and speeds are read with the right units."""
    ref = plain(name)
    drive = build_drive(read_log(DRIVES / name), rules)
    fixes = ~drive.filled
    t = (drive.time_ns[fixes] - drive.time_ns[0]) / 1e9
    d = haversine(drive.lat_deg[fixes], drive.lon_deg[fixes])
    dt_s = np.diff(t)
    v = ref["v"]
    ok = (dt_s <= 2.0) & (v[:-1] > 8.0) & (v[1:] > 8.0)
    integrated = float(np.sum((v[:-1] + v[1:])[ok] / 2 * dt_s[ok]))
    assert float(d[ok].sum()) == pytest.approx(integrated, rel=SPEED_TOLERANCE.get(name, 0.03))


@pytest.mark.parametrize("name", ALL_DRIVES)
def test_each_drive_is_a_car_drive(name: str, rules: ImportRules) -> None:
    """At least 60 s above 50 km/h (no walker or cyclist in traffic holds that), a top speed
    below 200 km/h and a median |acceleration| while moving below 1 m/s² (a car cruising); a
    race lap (RACE_LAPS) is held to the speed rules and is asserted to be one (median at or
    above 1 m/s²), so that a road drive cannot hide in the list."""
    drive = build_drive(read_log(DRIVES / name), rules)
    t = drive.time_ns / 1e9
    v = drive.speed_mps
    dt_s = np.diff(t)
    assert float(dt_s[(v[:-1] > 50 / 3.6) & (dt_s <= 5)].sum()) >= 60.0
    assert v.max() < 200 / 3.6
    a = np.abs(np.diff(v)) / dt_s
    median = float(np.median(a[(dt_s <= 2.5) & (v[:-1] > 5)]))
    assert (median >= 1.0) if name in RACE_LAPS else (median < 1.0)


def test_chablais_a_12_s_logger_gap_at_a_stop_is_filled(rules: ImportRules) -> None:
    """Lines 597-598: 13:10:21.000 and 13:10:32.877, both at 0.00 kn, 4618.9415N 00656.1365E
    and 4618.9395N 00656.1347E: 0.0020' north (3.70 m) and 0.0018' east (x cos 46.316 deg:
    2.30 m), 4.36 m apart, within the 9 m accuracy: a stop, 11 samples at 1 s filled."""
    drive = build_drive(read_log(DRIVES / "genivi_z205_chablais.nmea"), rules)
    (stop,) = drive.summary.stops
    assert stop.start_ns == int(
        dt.datetime(2010, 4, 3, 13, 10, 21, tzinfo=dt.UTC).timestamp() * 1e9
    )
    assert stop.duration_s == pytest.approx(11.877)
    assert stop.displacement_m == pytest.approx(4.36, abs=0.02)
    assert stop.filled == 11
    # the receiver off for 208 s (13:14:16 -> 13:17:43.621 after a status-V epoch) and 12 m
    # of restart wander: not a stop (longer than stop_max_gap_s), a dropout
    longest = max(drive.summary.dropouts, key=lambda d: d.duration_s)
    assert longest.duration_s == pytest.approx(207.621)
    assert drive.summary.skipped["no fix (RMC status V)"] == 38


def test_munich_heights_are_ellipsoidal_with_the_settling_receiver(rules: ImportRules) -> None:
    """Line 2: GGA altitude -704.5 m above mean sea level, geoid separation 46.3 m:
    ellipsoidal height -658.2 m, the receiver's first (4 satellites, HDOP 23.9) fix kept."""
    track = read_log(DRIVES / "genivi_munich_petuelring.nmea")
    assert track.height_ref == "ellipsoid"
    assert track.height_m[0] == pytest.approx(-704.5 + 46.3)
    assert track.skipped == {"time not after the previous fix": 2}


def test_delft_gpx_no_fix_points_are_skipped(rules: ImportRules) -> None:
    """73 points say <fix>none</fix>: the first 62 (12:31:38.545 to 12:34:03, 3-4 satellites:
    a cold start) and 11 more in four runs of 1-4 (12:34:15, 12:37:55, 12:39:43, 12:40:03),
    each a step of 2-5 s over which the fixes around say the car went straight at speeds
    linear between them: interpolated (a variable-rate step), not a dropout; the first fix is
    2010-02-01T12:34:04.537Z."""
    track = read_log(DRIVES / "gpsbabel_sbn_delft.gpx")
    assert track.skipped == {"<fix>none</fix>": 73}
    first = dt.datetime(2010, 2, 1, 12, 34, 4, tzinfo=dt.UTC)
    assert track.time_ns[0] == int(first.timestamp()) * 10**9 + 537_000_000
    drive = build_drive(track, rules)
    assert not drive.summary.dropouts
    starts = sorted(d.start_ns for d in drive.summary.bridged)
    at = [dt.datetime.fromtimestamp(s // 10**9, dt.UTC).strftime("%H:%M:%S") for s in starts]
    assert at == ["12:34:14", "12:37:53", "12:39:42", "12:40:02"]


def test_everland_is_one_closed_lap_at_10_hz(rules: ImportRules) -> None:
    """The source header gives the lap 151 518 ms (ref_lap_boundaries) and its 1514 points at
    50 ms to 151 350 ms, 99-101 ms apart. From the last point the car needs the 0.218 s left of
    the lap to the first point's place (the next lap's 50 ms) at 147.5-150.2 km/h, its speeds
    there: 8.9-9.1 m, so the two points lie that far apart on a closed circuit."""
    track = read_log(DRIVES / "korellas_everland_lap.csv")
    drive = build_drive(track, rules)
    assert track.n == 1514
    assert track.time_ns[0] == 50_000_000 and track.time_ns[-1] == 151_350_000_000
    steps = np.diff(track.time_ns)
    assert steps.min() == 99_000_000 and steps.max() == 101_000_000
    assert drive.summary.stops == () and drive.summary.dropouts == ()
    left_s = (151_518 - 151_350 + 50) / 1000
    closing = float(haversine(track.lat_deg[[-1, 0]], track.lon_deg[[-1, 0]])[0])
    assert 147.5 / 3.6 * left_s <= closing + 0.1 and closing - 0.1 <= 150.2 / 3.6 * left_s


@pytest.mark.parametrize(
    ("name", "steps", "samples", "dropouts"),
    [
        # NREL: 1 Hz with points left out (1-12 s steps); the two dropouts left are the two
        # steps of its stray fix (position jumps); 5 of them crawls at 1-10 km/h that the stop
        # rule alone took as stops
        ("nrel_gradeit_sample_trip_1.csv", 705, 1388, 2),
        # Chablais: the two dead-reckoning stretches (18 s, 49 s); the 207.6 s gap at a stop
        # (12 m of restart wander, longer than a stop) stays a dropout
        ("genivi_z205_chablais.nmea", 2, 65, 1),
        # Delft: the four no-fix runs of 2-5 s
        ("gpsbabel_sbn_delft.gpx", 4, 11, 0),
    ],
)
def test_variable_rate_steps_of_the_shipped_drives_change_no_1_s_cycle_sample(
    rules: ImportRules, name: str, steps: int, samples: int, dropouts: int
) -> None:
    """The steps whose fixes say the car went straight at speeds linear between them are
    interpolated at 1 s; the cycle the cycle reader resamples from the drive (linear in time
    across every gap, core.cycles.files.resample) is the one it resamples from the fixes and
    stop samples alone: the interpolated rows add nothing it did not already read."""
    from hev_ecms_ros.core.cycles.files import resample

    drive = build_drive(read_log(DRIVES / name), rules)
    s = drive.summary
    assert (len(s.bridged), s.interpolated, len(s.dropouts)) == (steps, samples, dropouts)
    if name.startswith("nrel"):
        assert {d.start_ns for d in s.dropouts} == {j.start_ns for j in s.jumps}
    t, v, h = drive.cycle_columns()
    inside = np.zeros(drive.n, dtype=bool)
    for b in s.bridged:
        inside |= (drive.time_ns > b.start_ns) & (drive.time_ns < b.start_ns + b.duration_s * 1e9)
    assert inside.sum() == samples
    a = resample(name, t, v / 3.6, h)
    b = resample(name, t[~inside], v[~inside] / 3.6, None if h is None else h[~inside])
    np.testing.assert_allclose(a.speed, b.speed, atol=1e-9)
    if h is not None:
        np.testing.assert_allclose(a.altitude, b.altitude, atol=1e-9)


def test_mount_rose_crosses_midnight_dated_by_rmc_alone(rules: ImportRules) -> None:
    """Lines 2 and 3602 of the file: RMC 235234 on 250905 and 002234 on 260905, 901 RMC at
    2 s; line 890 the last fix of 25 September (235958) at 39.5 kn, line 894 the first of the
    26th (000000). The track runs on across midnight at the 2 s step (no drive split, no
    dropout, no fix skipped), its speeds the RMC knots (at most 48.9 kn)."""
    track = read_log(DRIVES / "dotmorten_mount_rose.nmea")
    start = dt.datetime(2005, 9, 25, 23, 52, 34, tzinfo=dt.UTC)
    assert track.n == 901 and track.skipped == {}
    assert track.time_ns[0] == int(start.timestamp()) * 10**9
    assert track.time_ns[-1] == int((start + dt.timedelta(minutes=30)).timestamp()) * 10**9
    assert set(np.diff(track.time_ns).tolist()) == {2 * 10**9}
    midnight = int(dt.datetime(2005, 9, 26, tzinfo=dt.UTC).timestamp()) * 10**9
    k = int(np.searchsorted(track.time_ns, midnight))
    assert track.speed_mps[k - 1] == pytest.approx(39.5 * 1852 / 3600)
    assert track.speed_mps.max() == pytest.approx(48.9 * 1852 / 3600)
    drive = build_drive(track, rules)
    assert drive.summary.dropouts == () and drive.summary.stops == ()
