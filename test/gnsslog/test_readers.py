"""The log readers and the drive rules of ``hev-ecms import`` on logs the tests write: every
format gives the same fixes; logger gaps that hide a stop are filled, dropouts are not; no fix
is skipped and counted; speeds from positions; bad files are one error naming the place."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log
from hev_ecms_ros.gnsslog.drive import summary_text
from hev_ecms_ros.gnsslog.readers import KNOT

from .logs import T0, Row, drive_rows, nmea, write_fit, write_gpx, write_nmea, write_tcx

RULES = ImportRules(
    gap_factor=1.5, stop_max_gap_s=180.0, stop_displacement_m=9.0, height_bridge_s=5.0
)
WRITERS = {"gpx": write_gpx, "tcx": write_tcx, "fit": write_fit, "nmea": write_nmea}


# every writer at 1 Hz; the sub-second rates in the formats whose times carry fractions (the
# test's FIT writer stamps records in whole seconds, the uint32 timestamp)
@pytest.mark.parametrize(
    ("fmt", "rate_hz"),
    [(f, 1) for f in sorted(WRITERS)] + [(f, r) for f in ("gpx", "nmea", "tcx") for r in (5, 10)],
)
def test_every_format_gives_the_fixes_it_holds(tmp_path: Path, fmt: str, rate_hz: int) -> None:
    step_ns = 1_000_000_000 // rate_hz
    rows = drive_rows(30, v=12.5, dt_s=step_ns * 1e-9)
    track = read_log(WRITERS[fmt](tmp_path / f"d.{fmt}", rows))
    assert track.n == 30
    assert track.time_ns[0] == round(T0 * 1e9)
    np.testing.assert_array_equal(np.diff(track.time_ns), step_ns)
    # NMEA keeps 4 decimals of a minute (1.9e-6 deg), FIT a semicircle (8.4e-8 deg)
    np.testing.assert_allclose(track.lat_deg, [r[1] for r in rows], atol=2e-6)
    np.testing.assert_allclose(track.lon_deg, [r[2] for r in rows], atol=2e-6)
    # FIT altitude: 0.2 m steps; NMEA: 0.1 m; knots with 2 decimals: 0.005 kn
    np.testing.assert_allclose(track.height_m, [r[3] for r in rows], atol=0.21)
    np.testing.assert_allclose(track.speed_mps, 12.5, atol=0.005 * KNOT + 1e-9)


def test_nmea_heights_are_ellipsoidal_when_gga_gives_the_geoid_separation(
    tmp_path: Path,
) -> None:
    rows = drive_rows(5)
    with_sep = read_log(write_nmea(tmp_path / "a.nmea", rows, sep=47.0))
    without = read_log(write_nmea(tmp_path / "b.nmea", rows, sep=None))
    assert with_sep.height_ref == "ellipsoid" and without.height_ref == "msl"
    # written as MSL altitude h - 47 and separation 47: the ellipsoidal height is h again
    np.testing.assert_allclose(with_sep.height_m, [r[3] for r in rows], atol=0.051)
    np.testing.assert_allclose(without.height_m, [r[3] for r in rows], atol=0.051)


def test_a_cold_start_without_fix_is_skipped_and_counted(tmp_path: Path) -> None:
    track = read_log(write_nmea(tmp_path / "c.nmea", drive_rows(20), no_fix_first=6))
    assert track.n == 14
    assert track.skipped == {"no fix (RMC status V)": 6}
    assert track.first_skipped["no fix (RMC status V)"] == 1


def test_a_sentence_with_a_bad_checksum_is_skipped(tmp_path: Path) -> None:
    p = write_nmea(tmp_path / "d.nmea", drive_rows(10))
    lines = p.read_text().splitlines()
    lines[4] = lines[4][:-2] + ("00" if not lines[4].endswith("00") else "01")
    p.write_text("\n".join(lines) + "\n")
    track = read_log(p)
    assert track.skipped == {"bad checksum": 1}
    assert track.n == 10  # the epoch still has its GGA


def _with_gap(rows: list[Row], at: int, gap_s: float, move_m: float) -> list[Row]:
    """The rows after index ``at`` shifted ``gap_s`` later and ``move_m`` further north."""
    out = rows[: at + 1]
    dlat = move_m / 111_250.0
    for t, la, lo, h, v in rows[at + 1 :]:
        out.append((t + gap_s, la + dlat, lo, h, v))
    return out


def test_a_logger_gap_without_displacement_becomes_a_stop(tmp_path: Path) -> None:
    rows = [
        (t, la, lo, h, 0.0 if 10 <= k <= 11 else v)
        for k, (t, la, lo, h, v) in enumerate(drive_rows(20))
    ]
    # the logger wrote nothing for 30 s while the car stood (2 m of receiver wander)
    rows = _with_gap(rows, 10, 30.0 - 1.0, 2.0 - 10.0)
    drive = build_drive(read_log(write_gpx(tmp_path / "s.gpx", rows)), RULES)
    s = drive.summary
    assert len(s.stops) == 1 and not s.dropouts
    assert s.stops[0].duration_s == pytest.approx(30.0)
    assert s.filled == 29 and drive.n == 20 + 29
    filled = np.flatnonzero(drive.filled)
    assert filled.tolist() == list(range(11, 40))
    assert (drive.speed_mps[filled] == 0).all()
    assert (drive.east_mps[filled] == 0).all() and (drive.north_mps[filled] == 0).all()
    np.testing.assert_array_equal(np.diff(drive.time_ns), 1_000_000_000)
    assert (drive.lat_deg[filled] == drive.lat_deg[10]).all()


@pytest.mark.parametrize(
    ("gap_s", "move_m", "why"),
    [(30.0, 400.0, "moved too far"), (200.0, 0.0, "longer than stop_max_gap_s")],
)
def test_a_gap_the_car_cannot_have_stood_in_is_a_dropout(
    tmp_path: Path, gap_s: float, move_m: float, why: str
) -> None:
    rows = _with_gap(drive_rows(20), 10, gap_s - 1.0, move_m - 10.0)
    drive = build_drive(read_log(write_gpx(tmp_path / "g.gpx", rows)), RULES)
    assert not drive.summary.stops, why
    assert len(drive.summary.dropouts) == 1
    assert drive.summary.dropouts[0].duration_s == pytest.approx(gap_s)
    assert drive.n == 20 and not drive.filled.any()  # nothing invented


def test_a_crawl_the_stop_rule_also_allows_is_driven_when_its_speeds_fit_better(
    tmp_path: Path,
) -> None:
    """10 km/h (2.76 m/s, as NREL's trip at 00:24:07) with one fix left out: 5.5 m in 2 s,
    within the 9 m accuracy, its end speeds held cover 5.5 m, and braking to 0 and back takes
    0.6 s: the stop rule allows a stand, but the distance is the end speeds' to the cm, a stop
    and go's (v0^2 + v1^2) / 2a = 0.9 m: driven, the sample between at 2.76 m/s, not 0."""
    rows = drive_rows(20, v=2.76)
    del rows[10]
    drive = build_drive(read_log(write_gpx(tmp_path / "crawl.gpx", rows)), RULES)
    assert not drive.summary.stops and not drive.summary.dropouts
    assert len(drive.summary.bridged) == 1 and drive.n == 20
    np.testing.assert_allclose(drive.speed_mps, 2.76, atol=1e-3)


def test_a_short_gap_at_a_crawl_is_not_a_stop(tmp_path: Path) -> None:
    """7 m in 2 s (within the 9 m accuracy) but the log says 10 and 20 km/h at its ends: held
    over the gap those speeds cover 11 m, more than the accuracy: the car rolled, no stop. The
    mean of the end speeds held over it, 8.3 m, is within the fixes' accuracy of the 7 m: a
    variable-rate step, its second interpolated at 15 km/h."""
    rows = [
        (t, la, lo, h, 10 / 3.6 if k <= 10 else 20 / 3.6)
        for k, (t, la, lo, h, _) in enumerate(drive_rows(20, v=3.5))
    ]
    rows = _with_gap(rows, 10, 1.0, 0.0)  # 2 s, 7 m
    drive = build_drive(read_log(write_gpx(tmp_path / "c.gpx", rows)), RULES)
    assert not drive.summary.stops and not drive.summary.dropouts
    assert len(drive.summary.bridged) == 1 and drive.summary.interpolated == 1
    (k,) = np.flatnonzero(drive.filled)
    assert drive.speed_mps[k] == pytest.approx(15 / 3.6, abs=1e-3)


def test_speed_from_positions_when_the_log_has_none(tmp_path: Path) -> None:
    rows = drive_rows(40, v=15.0)
    drive = build_drive(read_log(write_gpx(tmp_path / "p.gpx", rows, speed=False)), RULES)
    assert drive.summary.speed_from == "positions"
    # due north at 15 m/s (the rows use 111.25 km per degree; the ellipsoid's meridian
    # degree at 51 N is 111.25 km to 0.05 %)
    np.testing.assert_allclose(drive.speed_mps, 15.0, rtol=1e-3)
    np.testing.assert_allclose(drive.north_mps, 15.0, rtol=1e-3)
    np.testing.assert_allclose(drive.east_mps, 0.0, atol=1e-6)
    assert drive.summary.distance_m == pytest.approx(39 * 15.0, rel=1e-3)


def test_log_speed_and_course_give_the_enu_velocity(tmp_path: Path) -> None:
    lines = []
    for k in range(5):
        # 20 kn towards 030 deg: east 20 kn * sin 30, north 20 kn * cos 30
        lines.append(nmea(f"GPRMC,1200{k:02d}.00,A,5100.0000,N,00500.0000,E,20.00,30.0,010120,,,A"))
    p = tmp_path / "v.nmea"
    p.write_text("\n".join(lines) + "\n")
    drive = build_drive(read_log(p), RULES)
    np.testing.assert_allclose(drive.east_mps, 20 * KNOT * 0.5, rtol=1e-12)
    np.testing.assert_allclose(drive.north_mps, 20 * KNOT * math.sqrt(3) / 2, rtol=1e-12)
    assert drive.height_ref == "msl" and np.isnan(drive.height_m).all()


def test_csv_columns_and_units(tmp_path: Path) -> None:
    p = tmp_path / "c.csv"
    p.write_text(
        "# a comment\nTimestamp;Latitude;Longitude;Ele;Speed_kmh\n"
        "2020-01-01T12:00:00Z;51.0;5.0;10;36\n2020-01-01T12:00:01Z;51.0001;5.0;10.5;36\n"
    )
    t = read_log(p)
    assert t.n == 2 and t.time_ns[1] - t.time_ns[0] == 1_000_000_000
    np.testing.assert_allclose(t.speed_mps, 10.0)
    np.testing.assert_allclose(t.height_m, [10.0, 10.5])


@pytest.mark.parametrize(
    ("name", "text", "where"),
    [
        (
            "a.csv",
            "time_s,lat,lon\n0,51,5\n1,51,x\n",
            "line 3: column 3 (lon): 'x' is not a number",
        ),
        ("b.csv", "time_s,lat\n0,51\n", "line 1: no lon column"),
        ("c.csv", "time_s,lat,lon\n0,95,5\n1,51,5\n", "line 2: latitude 95.0 is not a number"),
        (
            "d.nmea",
            nmea("GPRMC,120000.00,A,51xx.0000,N,00500.0000,E,1.0,0.0,010120,,,A") + "\n",
            "malformed field (position, speed, course, height) 1 (first at line 1)",
        ),
        ("e.nmea", "hello\n", "line 1: no NMEA 0183 RMC, GGA, GLL or VTG sentence"),
        ("f.gpx", "<gpx><trk>", "not a valid GPX file"),
        (
            "k.gpx",
            '<gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg>'
            '<trkpt lat="51" lon="5"><time>2020-01-01T12:00:00Z</time></trkpt>'
            '<trkpt lat="51.001" lon="5"><ele>abc</ele><time>2020-01-01T12:00:01Z</time>'
            "</trkpt></trkseg></trk></gpx>",
            "trackpoint 2: <ele> 'abc' is not a number (GPX: the altitude in m",
        ),
        ("g.tcx", "<a><b></a>", "line 1: not well-formed XML"),
        ("h.fit", "not a fit file", "not a valid FIT file"),
        ("i.txt", "x", "unknown log format '.txt'"),
        (
            "j.gpx",
            '<gpx version="1.1" xmlns="http://www.topografix.com/GPX/1/1"></gpx>',
            "trackpoint 0: no <trkpt>",
        ),
    ],
)
def test_bad_logs_are_one_error_naming_the_file_and_the_place(
    tmp_path: Path, name: str, text: str, where: str
) -> None:
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(ValueError) as exc:
        read_log(p)
    msg = str(exc.value)
    assert msg.startswith(str(p)) and where in msg, msg
    assert "\n" not in msg


def test_a_fix_alone_between_left_out_fixes_points_along_the_track(tmp_path: Path) -> None:
    """Due east at 20 m/s with the log's speed but no course (GPX): fixes 9 and 11 left out
    leave fix 10 with a 2 s step on each side, each 40 m at 20 m/s: variable-rate steps, a
    sample interpolated in each. Every velocity points along the track, not north: the
    direction a heading of 0 would invent."""
    deg_per_m = 1 / (111_320.0 * math.cos(math.radians(51.0)))  # ~ east at 51 N
    rows = [(T0 + k, 51.0, 5.0 + 20.0 * k * deg_per_m, 20.0, 20.0) for k in range(20)]
    rows = [r for k, r in enumerate(rows) if k not in (9, 11)]
    drive = build_drive(read_log(write_gpx(tmp_path / "e.gpx", rows)), RULES)
    assert not drive.summary.dropouts and len(drive.summary.bridged) == 2 and drive.n == 20
    np.testing.assert_allclose(drive.speed_mps, 20.0, atol=1e-3)
    # every fix, the lone one (index 9 of the drive) too: east at 20 m/s, the geodesic azimuth
    # of an east-going parallel bending 0.01 deg over 40 m
    np.testing.assert_allclose(drive.east_mps, 20.0, rtol=1e-6)
    np.testing.assert_allclose(drive.north_mps, 0.0, atol=0.01)


def test_a_missing_epoch_of_a_10_hz_log_at_speed_is_not_a_stop(tmp_path: Path) -> None:
    """10 Hz at 15 m/s, one epoch missing: 0.2 s and 3 m between the fixes, within the 9 m
    accuracy, and 15 m/s held over 0.2 s covers 3 m; but braking from 15 m/s to 0 and back at
    0.9 g (8.83 m/s^2) takes 30 / 8.83 = 3.4 s: the car cannot have stood. It went on at 15
    m/s (3 m in 0.2 s): the missing epoch is interpolated, no dropout."""
    rules = ImportRules(
        gap_factor=1.5,
        stop_max_gap_s=180.0,
        stop_displacement_m=9.0,
        height_bridge_s=5.0,
        max_accel_mps2=0.9 * 9.80665,
    )
    rows = drive_rows(40, v=15.0, dt_s=0.1)
    del rows[20]
    drive = build_drive(read_log(write_gpx(tmp_path / "r.gpx", rows)), rules)
    assert not drive.summary.stops and not drive.summary.dropouts
    (gap,) = drive.summary.bridged
    assert gap.duration_s == pytest.approx(0.2) and drive.n == 40
    np.testing.assert_allclose(drive.speed_mps, 15.0)


def test_fit_system_times_without_a_correlation_are_refused_in_one_line(tmp_path: Path) -> None:
    """FIT SDK date_time: a value below 0x10000000 is seconds since the device powered on;
    without a timestamp_correlation message it cannot be put on UTC."""
    from .logs import FIT_EPOCH

    rows = [
        (FIT_EPOCH + 100.0 + k, la, lo, h, v) for k, (_, la, lo, h, v) in enumerate(drive_rows(5))
    ]
    p = write_fit(tmp_path / "sys.fit", rows)
    with pytest.raises(ValueError) as exc:
        read_log(p)
    msg = str(exc.value)
    assert msg.startswith(str(p)) and "\n" not in msg
    assert "system time without a timestamp_correlation message 5" in msg


def test_a_fit_message_cut_short_is_one_error_line(tmp_path: Path) -> None:
    """A record definition (timestamp, lat, lon: 12 bytes) followed by 6 bytes of its data
    message, the header and CRCs consistent: the file ends inside message 1."""
    import struct

    from .logs import fit_crc

    fields = ((253, 4, 0x86), (0, 4, 0x85), (1, 4, 0x85))
    body = struct.pack("<BBBHB", 0x40, 0, 0, 20, len(fields))
    body += b"".join(struct.pack("<BBB", *f) for f in fields)
    body += struct.pack("<BIi", 0, 1_000_000_000, 0)[:7]
    head = struct.pack("<BBHI4s", 14, 0x10, 2093, len(body), b".FIT")
    head += struct.pack("<H", fit_crc(head))
    p = tmp_path / "cut.fit"
    p.write_bytes(head + body + struct.pack("<H", fit_crc(head + body)))
    with pytest.raises(ValueError) as exc:
        read_log(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: message 1: not a valid FIT file") and "\n" not in msg


def _gga(tod: str) -> str:
    return nmea(f"GPGGA,{tod},5100.0000,N,00500.0000,E,1,08,1.0,10.0,M,47.0,M,,")


def _rmc(tod: str, date: str) -> str:
    return nmea(f"GPRMC,{tod},A,5100.0000,N,00500.0000,E,0.00,0.0,{date},,,A")


def test_nmea_epochs_before_the_first_dated_rmc_take_its_date_across_midnight(
    tmp_path: Path,
) -> None:
    # a log that starts mid-epoch, GGA only until the first RMC after midnight (2 May 2026)
    lines = [_gga("235958.00"), _gga("235959.00"), _gga("000000.00"), _rmc("000000.00", "020526")]
    lines += [_gga("000001.00"), _rmc("000001.00", "020526")]
    p = tmp_path / "m.nmea"
    p.write_text("\n".join(lines) + "\n")
    track = read_log(p)
    # 2026-05-01T23:59:58Z is 1777679998 s after the Unix epoch (20574 days + 86398 s)
    assert 20574 * 86400 + 86398 == 1777679998
    assert track.time_ns.tolist() == [(1777679998 + k) * 10**9 for k in range(4)]


def test_an_undated_nmea_log_is_said_to_count_from_1970(tmp_path: Path) -> None:
    p = tmp_path / "g.nmea"
    p.write_text("\n".join(_gga(f"1200{k:02d}.00") for k in range(5)) + "\n")
    drive = build_drive(read_log(p), RULES)
    assert int(drive.time_ns[0]) == 12 * 3600 * 10**9
    text = summary_text(drive)
    assert "the log gives no date: UTC times of day from 1970-01-01" in text
    p2 = write_nmea(tmp_path / "d.nmea", drive_rows(5))
    assert "no date" not in summary_text(build_drive(read_log(p2), RULES))
