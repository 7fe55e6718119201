"""Classes of input found in other projects' test data (GPSBabel's reference files: Columbus
V-900, iBlue 747 and unicsv CSVs, spreadsheets' day-number times, a logger left on for days,
synthetic tracks that jump across a continent): each against hand-worked values, or one error
line naming the file and the line or time and the rule."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log
from hev_ecms_ros.gnsslog.drive import summary_text

from .logs import T0, _dm, drive_rows, nmea, write_gpx

RULES = ImportRules(
    gap_factor=1.5,
    stop_max_gap_s=180.0,
    stop_displacement_m=9.0,
    height_bridge_s=5.0,
    max_accel_mps2=0.9 * 9.80665,
    max_speed_mps=95.0,  # 342 km/h, about config/vehicle.yaml's top speed
    drive_max_gap_s=2700.0,
)


def _csv(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _one_line_error(p: Path, *parts: str) -> str:
    with pytest.raises(ValueError) as exc:
        build_drive(read_log(p), RULES)
    msg = str(exc.value)
    assert msg.startswith(str(p)) and "\n" not in msg, msg
    for part in parts:
        assert part in msg, msg
    return msg


def test_hemisphere_letters_after_the_value_give_its_sign(tmp_path: Path) -> None:
    # Columbus V-900: LATITUDE N/S and LONGITUDE E/W with the letter after the digits, the
    # date YYMMDD is not taken (ambiguous), so the time is given as ISO 8601 here
    p = _csv(
        tmp_path,
        "v900.csv",
        "INDEX,TAG,TIME,LATITUDE N/S,LONGITUDE E/W,HEIGHT,SPEED\n"
        "1,T,2009-04-04T06:35:10Z,31.765973S,035.206901W,827,12\n"
        "2,T,2009-04-04T06:35:11Z,31.766016S,035.206889W,827,14\n",
    )
    t = read_log(p)
    np.testing.assert_array_equal(t.height_m, [827.0, 827.0])  # HEIGHT: m, reference unsaid
    assert t.height_ref == "unknown"
    np.testing.assert_array_equal(t.lat_deg, [-31.765973, -31.766016])
    np.testing.assert_array_equal(t.lon_deg, [-35.206901, -35.206889])


def test_hemisphere_columns_and_a_separator_ending_the_header(tmp_path: Path) -> None:
    # iBlue 747: unsigned values with N/S and E/W columns, a header that ends in a comma,
    # the date year first with slashes; 2005-05-01 is day 12904 after 1970-01-01
    p = _csv(
        tmp_path,
        "iblue.csv",
        "INDEX,RCR,DATE,TIME,VALID,LATITUDE,N/S,LONGITUDE,E/W,HEIGHT,SPEED,DISTANCE,\n"
        "1,T,2005/05/01,10:12:47,Unknown,51.311770,S,12.413179,W,146,0.0,0.000000\n"
        "2,T,2005/05/01,10:13:04,Unknown,51.311807,N,12.412898,E,146,4.2,0.019979\n",
    )
    t = read_log(p)
    np.testing.assert_array_equal(t.lat_deg, [-51.311770, 51.311807])
    np.testing.assert_array_equal(t.lon_deg, [-12.413179, 12.412898])
    day = 12904 * 86400
    assert t.time_ns.tolist() == [
        (day + 10 * 3600 + 12 * 60 + 47) * 10**9,
        (day + 10 * 3600 + 13 * 60 + 4) * 10**9,
    ]
    np.testing.assert_allclose(t.speed_mps, [0.0, 4.2])  # plain ``speed``: m/s


@pytest.mark.parametrize(
    ("cells", "rule"),
    [
        ("51.3E,12.4E", "hemisphere 'E' is not one of a latitude (N/S)"),
        ("-51.3S,12.4E", "signed and has a hemisphere S"),
        ("51.3,12.4Q", "'12.4Q' is not a number"),
    ],
)
def test_a_wrong_hemisphere_is_one_error_line(tmp_path: Path, cells: str, rule: str) -> None:
    p = _csv(
        tmp_path,
        "bad.csv",
        f"time_s,latitude,longitude\n0,51.0,12.0\n1,{cells}\n",
    )
    _one_line_error(p, "line 3", rule)


def test_a_day_first_or_month_first_date_is_refused(tmp_path: Path) -> None:
    p = _csv(tmp_path, "us.csv", "date,time,lat,lon\n05/01/2005,10:12:47,51.0,12.0\n")
    _one_line_error(p, "line 2", "'05/01/2005' is not a date YYYY-MM-DD (ISO 8601) or YYYY/MM/DD")


@pytest.mark.parametrize(
    ("first", "rule"),
    [
        # a time in ms read as seconds: 2002-05-25T17:06:00Z in ms
        ("1022346360000", "(read as ms it is 2002-05-25T17:06:00.000Z)"),
        ("-3", "time -3 s since 1970-01-01 UTC is outside what a GNSS bag holds"),
        ("2147483648", "outside what a GNSS bag holds (1970-01-01 .. 2038-01-19 UTC"),
    ],
)
def test_a_time_a_bag_cannot_hold_is_one_error_line(tmp_path: Path, first: str, rule: str) -> None:
    p = _csv(tmp_path, "t.csv", f"time,lat,lon\n{first},51.0,5.0\n")
    with pytest.raises(ValueError) as exc:
        read_log(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: line 2: ") and rule in msg and "\n" not in msg, msg


def test_times_in_days_are_refused_not_imported(tmp_path: Path) -> None:
    # a spreadsheet's day numbers (days since 1899-12-30) in a column read as seconds: 1 s is
    # 1/86400 = 1.16e-5 "s", under the 1 ms the summary's steps are counted in
    rows = "".join(f"{38542.5 + k / 86400:.8f},{48.0 + k * 1e-4:.6f},9.0\n" for k in range(5))
    p = _csv(tmp_path, "days.csv", "time,lat,lon\n" + rows)
    _one_line_error(p, "at 1970-01-01T", "under 1 ms", "its times are not seconds")
    # with 3 decimals the steps are 1 ms (86 s of day numbers), and the positions move 111 m
    # per step: 111 km/s, beyond the top speed at every step
    rows = "".join(f"{38542.5 + k * 0.001:.3f},{48.0 + k * 1e-3:.6f},9.0\n" for k in range(5))
    p = _csv(tmp_path, "days4.csv", "time,lat,lon\n" + rows)
    _one_line_error(p, "4 of 4 steps between fixes move faster than the vehicle's top speed")


def test_one_position_jump_is_kept_and_listed(tmp_path: Path) -> None:
    # 20 fixes at 10 m/s due north, the 11th 5 km east of the road: two steps (there and
    # back) of ~5 km in 1 s, beyond 95 m/s + the 2 x 9 m position accuracy
    rows = drive_rows(20)
    t, la, lo, h, v = rows[10]
    rows[10] = (t, la, lo + 5000.0 / (111_320.0 * np.cos(np.radians(la))), h, v)
    p = write_gpx(tmp_path / "jump.gpx", rows)
    drive = build_drive(read_log(p), RULES)
    assert [j.start_ns for j in drive.summary.jumps] == [
        round((T0 + 9) * 1e9),
        round((T0 + 10) * 1e9),
    ]
    assert all(4900 < j.displacement_m < 5100 for j in drive.summary.jumps)
    assert "Jumps:             2 step(s)" in summary_text(drive)
    assert drive.n == 20  # nothing dropped


def test_a_jump_gives_no_speed_from_the_positions(tmp_path: Path) -> None:
    # positions only, 10 m/s due north (drive_rows): the 11th fix 5 km east of the road, a
    # position error (gpsbabel's kalman_complex_zinger_in.gpx: 103 869 km/h in the cycle). The
    # jump fix gets the speed linear in time between the fixes around it (10 m/s), each of those
    # its speed from its other neighbour (10 m/s), as at a dropout; the fixes stay as logged.
    rows = drive_rows(20)
    t, la, lo, h, v = rows[10]
    rows[10] = (t, la, lo + 5000.0 / (111_320.0 * np.cos(np.radians(la))), h, v)
    p = write_gpx(tmp_path / "zinger.gpx", rows, speed=False)
    drive = build_drive(read_log(p), RULES)
    assert len(drive.summary.jumps) == 2
    np.testing.assert_allclose(drive.speed_mps, 10.0, rtol=2e-3)
    assert drive.lon_deg[10] == pytest.approx(rows[10][2], abs=1e-6)  # kept as logged
    east = drive.east_mps[9:12]
    np.testing.assert_allclose(east, 0.0, atol=0.05)  # no velocity towards the jump
    text = summary_text(drive)
    assert "no speed from them; the speed of 1 sample(s) between two jumps linear in time" in text
    # a jump that does not come back (a position offset): each end fix's speed from its other
    # neighbour, nothing interpolated
    rows = drive_rows(20)
    rows[10:] = [(t, la, lo + 0.1, h, v) for t, la, lo, h, v in rows[10:]]
    p = write_gpx(tmp_path / "offset.gpx", rows, speed=False)
    drive = build_drive(read_log(p), RULES)
    assert len(drive.summary.jumps) == 1
    np.testing.assert_allclose(drive.speed_mps, 10.0, rtol=2e-3)
    assert "between two jumps" not in summary_text(drive)


M_PER_DEG_LAT = 111_250.0  # at 51 N, as drive_rows takes it


def _east(la: float, m: float) -> float:
    return m / (111_320.0 * np.cos(np.radians(la)))


def test_a_stray_fix_at_10_hz_is_a_jump(tmp_path: Path) -> None:
    # 10 Hz, 30 m/s due north, the 26th fix 22 m east of the road: each of its steps is
    # sqrt(22^2 + 3^2) = 22.2 m in 0.1 s, within 95 m/s x 0.1 s + 2 x 9 m = 27.5 m, but the fix
    # is 22 m off the line between its neighbours, beyond 2 x 9 m + 8.83 m/s^2 x 0.1 s x 0.1 s
    # / 2 = 18.04 m: both its steps are jumps, its speed linear in time between its neighbours
    rows = drive_rows(50, v=30.0, dt_s=0.1)
    t, la, lo, h, v = rows[25]
    rows[25] = (t, la, lo + _east(la, 22.0), h, v)
    drive = build_drive(read_log(write_gpx(tmp_path / "stray.gpx", rows, speed=False)), RULES)
    assert [j.start_ns for j in drive.summary.jumps] == [
        round((T0 + 2.4) * 1e9),
        round((T0 + 2.5) * 1e9),
    ]
    assert all(22.0 < j.displacement_m < 22.5 for j in drive.summary.jumps)
    np.testing.assert_allclose(drive.speed_mps, 30.0, rtol=2e-3)
    assert drive.lon_deg[25] == pytest.approx(rows[25][2], abs=1e-7)  # kept as logged
    # 17 m off stays a fix of the road: within the 18.04 m the accuracy and the tyres allow
    rows[25] = (t, la, lo + _east(la, 17.0), h, v)
    drive = build_drive(read_log(write_gpx(tmp_path / "near.gpx", rows, speed=False)), RULES)
    assert drive.summary.jumps == ()


def test_stray_fixes_are_no_reason_to_refuse_a_log(tmp_path: Path) -> None:
    # 8 fixes at 1 Hz, 10 m/s due north, the 3rd and 6th 50 m east (GPSBabel's zinger and
    # ozitracks files, a few fixes with several astray): 4 of the 7 steps lead to or from a
    # stray fix (50 m off the line, beyond 2 x 9 m + 8.83 m/s^2 x 1 s x 1 s / 2 = 22.4 m), none
    # faster than 95 m/s + 18 m: jumps, but not "most steps faster than the top speed"
    rows = drive_rows(8)
    for k in (2, 5):
        t, la, lo, h, v = rows[k]
        rows[k] = (t, la, lo + _east(la, 50.0), h, v)
    drive = build_drive(read_log(write_gpx(tmp_path / "zingers.gpx", rows, speed=False)), RULES)
    assert [j.start_ns for j in drive.summary.jumps] == [
        round((T0 + k) * 1e9) for k in (1, 2, 4, 5)
    ]
    np.testing.assert_allclose(drive.speed_mps, 10.0, rtol=2e-3)


def test_positions_faster_than_the_top_speed_at_10_hz_are_jumps(tmp_path: Path) -> None:
    # 10 Hz due north: 6 s at 30 m/s, 2 s at 150 m/s (540 km/h, GPSBabel's synthetic 4 Hz
    # simint250m.csv tops 523 km/h), 6 s at 30 m/s. Each 150 m/s step is 15 m in 0.1 s, within
    # 95 m/s x 0.1 s + 2 x 9 m = 27.5 m; over 1 s the positions move 150 m, beyond 95 m + 18 m:
    # the 20 steps faster than 95 m/s (9.5 m in 0.1 s) are jumps, none of the 30 m/s steps
    speeds = [30.0] * 60 + [150.0] * 20 + [30.0] * 60
    north = np.concatenate([[0.0], np.cumsum(np.array(speeds) * 0.1)])
    rows = [(T0 + 0.1 * k, 51.0 + y / M_PER_DEG_LAT, 5.0, 20.0, 0.0) for k, y in enumerate(north)]
    drive = build_drive(read_log(write_gpx(tmp_path / "fast.gpx", rows, speed=False)), RULES)
    assert [j.start_ns for j in drive.summary.jumps] == [
        round((T0 + 0.1 * k) * 1e9) for k in range(60, 80)
    ]
    assert all(14.9 < j.displacement_m < 15.1 for j in drive.summary.jumps)


@pytest.mark.parametrize("seed", range(5))
def test_a_clean_10_hz_track_with_metre_noise_has_no_jump(tmp_path: Path, seed: int) -> None:
    # 10 Hz at 190 km/h: 10 s straight, then a 400 m radius bend (6.97 m/s^2 lateral, within
    # the 8.83 m/s^2 tyre limit) for 20 s; every fix 1-3 m off in a random direction. A step
    # moves at most 5.3 m + 2 x 3 m < 27.5 m, no fix leaves the line between its neighbours by
    # more than 2 x 3 m + 0.04 m < 18 m, and 1 s moves at most 52.8 m + 6 m < 113 m: no jump
    rng = np.random.default_rng(seed)
    v, r = 190 / 3.6, 400.0
    s = v * 0.1 * np.arange(301)
    bend = np.maximum(s - 10 * v, 0.0) / r  # heading change, rad
    x = np.where(bend > 0, r * (1 - np.cos(bend)), 0.0)
    y = np.where(bend > 0, 10 * v + r * np.sin(bend), s)
    off = rng.uniform(1.0, 3.0, s.size)
    ang = rng.uniform(0.0, 2 * np.pi, s.size)
    x, y = x + off * np.cos(ang), y + off * np.sin(ang)
    rows = [
        (T0 + 0.1 * k, 51.0 + y[k] / M_PER_DEG_LAT, 5.0 + _east(51.0, x[k]), 20.0, v)
        for k in range(s.size)
    ]
    drive = build_drive(read_log(write_gpx(tmp_path / "lap.gpx", rows, speed=False)), RULES)
    assert drive.summary.jumps == ()
    assert drive.n == s.size


def test_a_log_of_several_drives_is_refused_listing_them(tmp_path: Path) -> None:
    # a logger left on: 10 fixes, 10 h parked, 12 fixes
    rows = drive_rows(10) + [(t + 36_000.0, la, lo, h, v) for t, la, lo, h, v in drive_rows(12)]
    p = write_gpx(tmp_path / "days.gpx", rows)
    _one_line_error(
        p,
        "the log holds 2 drives, fixes more than a driver's break apart (45 min",
        "1: 2020-09-13T12:26:40.000Z, 0:00:09, 10 fix(es); "
        "2: 2020-09-13T22:26:40.000Z, 0:00:11, 12 fix(es); choose one with --drive N",
    )
    second = build_drive(read_log(p), RULES, drive=2)
    assert second.n == 12 and second.time_ns[0] == round((T0 + 36_000) * 1e9)
    assert second.summary.drive_of == (2, 2) and not second.summary.dropouts
    assert "(gpx, 12 fixes; drive 2 of 2)" in summary_text(second)
    with pytest.raises(ValueError, match="--drive 3: the log holds 2 drive"):
        build_drive(read_log(p), RULES, drive=3)
    # a 44 min gap is a dropout of one drive
    rows = drive_rows(10) + [(t + 2640.0, la, lo, h, v) for t, la, lo, h, v in drive_rows(10)]
    drive = build_drive(read_log(write_gpx(tmp_path / "one.gpx", rows)), RULES)
    assert [round(d.duration_s) for d in drive.summary.dropouts] == [2631]


def test_gpsbabel_speed_in_km_per_hr(tmp_path: Path) -> None:
    # GPSBabel's CSV header ``speed(km/hr)``: 36 km/hr is 10 m/s
    p = _csv(tmp_path, "s.csv", "time,lat,lon,speed(km/hr)\n0,51.0,5.0,36\n1,51.0001,5.0,72\n")
    np.testing.assert_allclose(read_log(p).speed_mps, [10.0, 20.0])


def test_the_import_command_takes_the_drive_asked_for(tmp_path: Path) -> None:
    from hev_ecms_ros.cli import main

    rows = drive_rows(10) + [(t + 36_000.0, la, lo, h, v) for t, la, lo, h, v in drive_rows(12)]
    p = write_gpx(tmp_path / "days.gpx", rows)
    assert main(["import", str(p), "--out", str(tmp_path / "all")]) == 2
    assert not (tmp_path / "all").exists()
    assert main(["import", str(p), "--out", str(tmp_path / "d2"), "--drive", "2"]) == 0
    cycle = (tmp_path / "d2" / "d2.csv").read_text().splitlines()
    assert "drive 2" in cycle[0]
    body = [r for r in cycle if r and not r.startswith("#")][1:]
    assert [float(r.split(",")[0]) for r in body] == [float(k) for k in range(12)]


def test_gpsbabel_unicsv_utc_date_and_time(tmp_path: Path) -> None:
    # GPSBabel's unicsv: utc_d + utc_t; 2011-07-02 is day 15157 after 1970-01-01
    p = _csv(
        tmp_path,
        "u.csv",
        "No,Latitude,Longitude,Altitude,Speed,utc_d,utc_t\n"
        "1,49.794688,9.834015,289.2,13.82,2011/07/02,17:47:25.200\n"
        "2,49.794714,9.833948,289.3,13.55,2011/07/02,17:47:25.400\n",
    )
    t = read_log(p)
    s0 = 15157 * 86400 + 17 * 3600 + 47 * 60 + 25
    assert t.time_ns.tolist() == [s0 * 10**9 + 200_000_000, s0 * 10**9 + 400_000_000]
    np.testing.assert_array_equal(t.height_m, [289.2, 289.3])


@pytest.mark.parametrize(
    ("bad", "reason"),
    [
        # gpsd's april6_2019.log: a receiver's RMC date '2208-1', its checksum right
        ("GPRMC,122642.00,A,{lat},{lon},19.44,0.0,2208-1,,,A", "date not ddmmyy (RMC)"),
        # gpsd's tcp-torture.log: a time of day broken by the transport, re-checksummed
        ("GPRMC,|122642|.00,A,{lat},{lon},19.44,0.0,130920,,,A", "time of day not hhmmss"),
        # pynmeagps's nmeafoo2.log: a speed 'X.138'
        ("GPRMC,122642.00,A,{lat},{lon},X.138,0.0,130920,,,A", "malformed field"),
    ],
)
def test_one_corrupt_nmea_sentence_is_skipped_and_counted(
    tmp_path: Path, bad: str, reason: str
) -> None:
    # 5 epochs of RMC 1 s apart from 12:26:40 on 2020-09-13 (T0), the third corrupt
    lines = []
    for k in range(5):
        lat, lon = _dm(51.0 + k * 1e-4, True), _dm(5.0, False)
        body = f"GPRMC,1226{40 + k:02d}.00,A,{lat},{lon},19.44,0.0,130920,,,A"
        lines.append(nmea(bad.format(lat=lat, lon=lon) if k == 2 else body))
    p = tmp_path / "one_bad.nmea"
    p.write_text("\n".join(lines) + "\n")
    t = read_log(p)
    assert t.time_ns.tolist() == [round((T0 + k) * 1e9) for k in (0, 1, 3, 4)]
    ((why, count),) = t.skipped.items()
    assert why.startswith(reason) and count == 1 and t.first_skipped[why] == 3


@pytest.mark.parametrize(
    ("column", "factor", "guess"),
    [
        ("speed", 3.6, "km/h read as m/s gives 3.6"),  # iBlue 747 / MTK loggers' SPEED
        ("speed", 2.23694, "mph read as m/s gives 2.24"),
        ("speed_kmh", 1.0, "m/s read as km/h gives 0.278"),
    ],
)
def test_a_speed_in_another_unit_than_the_one_read_is_refused(
    tmp_path: Path, column: str, factor: float, guess: str
) -> None:
    # 30 fixes at 10 m/s due north (drive_rows), the speed column written in another unit
    rows = "".join(
        f"{t - T0:g},{la:.8f},{lo},{v * factor:.4f}\n" for t, la, lo, _, v in drive_rows(30)
    )
    p = _csv(tmp_path, "v.csv", f"time_s,lat,lon,{column}\n" + rows)
    _one_line_error(p, "the log's speeds are", guess, "a speed in another unit than the one read")
    # written in the unit its name says, it is read
    ok = "".join(f"{t - T0:g},{la:.8f},{lo},{v * 3.6:.4f}\n" for t, la, lo, _, v in drive_rows(30))
    drive = build_drive(read_log(_csv(tmp_path, "k.csv", "time_s,lat,lon,speed_kmh\n" + ok)), RULES)
    np.testing.assert_allclose(drive.speed_mps, 10.0)


def test_a_variable_rate_logs_speed_in_another_unit_is_refused(tmp_path: Path) -> None:
    """A logger that writes a point every 5 s, now and then 1 s after the last (whole seconds:
    the samples are built at 1 s), at 3 m/s with its speed column in km/h under a plain name
    (iBlue 747 / MTK loggers' SPEED, GPSBabel's iblue747.csv): its 1 s sample spans move under
    the fixes' accuracy, its fixes' own steps 30 m; the unit is judged on the fixes."""
    gaps = [1.0 if k % 7 == 3 else 5.0 for k in range(40)]
    t = np.concatenate([[0.0], np.cumsum(gaps)])
    lat = 51.0 + 3.0 * t / 111_250.0
    rows = "".join(f"{tk:g},{la:.8f},5.0,{3.0 * 3.6:.4f}\n" for tk, la in zip(t, lat, strict=True))
    p = _csv(tmp_path, "vr.csv", "time_s,lat,lon,speed\n" + rows)
    _one_line_error(p, "the log's speeds are", "km/h read as m/s gives 3.6", "another unit")


def test_play_nmea_takes_the_drive_asked_for(tmp_path: Path) -> None:
    from hev_ecms_ros.commands.play_nmea import drive_epochs

    from .logs import write_nmea

    rows = drive_rows(10) + [(t + 36_000.0, la, lo, h, v) for t, la, lo, h, v in drive_rows(12)]
    p = write_nmea(tmp_path / "days.nmea", rows)
    with pytest.raises(ValueError, match="the log holds 2 drives"):
        drive_epochs(str(p), 1.0)
    assert [e.t_s for e in drive_epochs(str(p), 1.0, drive_number=2)] == [
        float(k) for k in range(12)
    ]


def test_a_fix_alone_between_left_out_fixes_takes_the_speed_across_them(tmp_path: Path) -> None:
    # positions only, 10 m/s due north: 3 fixes 1 s apart, 10 s left out, a fix alone, 10 s
    # left out, 3 fixes (a logger's "smart recording" leaves such fixes); 100 m in each 10 s,
    # the 10 m/s of the steps around: variable-rate steps, interpolated at 1 s, 10 m/s
    rows = drive_rows(25)
    keep = [0, 1, 2, 12, 22, 23, 24]
    p = write_gpx(tmp_path / "lone.gpx", [rows[k] for k in keep], speed=False)
    drive = build_drive(read_log(p), RULES)
    assert not drive.summary.dropouts and drive.n == 25
    assert [round(d.duration_s) for d in drive.summary.bridged] == [10, 10]
    np.testing.assert_allclose(drive.speed_mps, 10.0, rtol=1e-3)


def test_a_fix_alone_between_dropouts_takes_the_speed_across_them(tmp_path: Path) -> None:
    # positions only: 3 fixes 1 s apart at 20 m/s, 10 s in which the car covered only 100 m
    # (the 20 m/s around say 200 m: it slowed, something is missing), a fix alone, the same
    # again, 3 fixes at 20 m/s: two dropouts; the lone fix moved 100 m in each 10 s around it:
    # 10 m/s, not the standstill 0
    deg = 1 / 111_250.0  # drive_rows' degrees per metre of latitude
    t = [0, 1, 2, 12, 22, 23, 24]
    y = [0, 20, 40, 140, 240, 260, 280]
    rows = [(T0 + tk, 51.0 + yk * deg, 5.0, 20.0, 0.0) for tk, yk in zip(t, y, strict=True)]
    p = write_gpx(tmp_path / "lone.gpx", rows, speed=False)
    drive = build_drive(read_log(p), RULES)
    assert [round(d.duration_s) for d in drive.summary.dropouts] == [10, 10]
    assert drive.speed_mps[3] == pytest.approx(10.0, rel=1e-2)


def test_an_mtk_logger_export_with_units_in_its_values(tmp_path: Path) -> None:
    # Holux M-241 / Qstarz BT-Q1000XT (BT747's CSV): VALID (No fix rows skipped), N/S and E/W
    # columns, HEIGHT and SPEED written with their units, a header that ends in a comma
    p = _csv(
        tmp_path,
        "mtk.csv",
        "INDEX,RCR,DATE,TIME,VALID,LATITUDE,N/S,LONGITUDE,E/W,HEIGHT,SPEED,DISTANCE,\n"
        "1,T,2008/05/04,12:52:46.000,No fix,41.805592,N,12.679832,E,374.812 m,0.865 km/h,0 m,\n"
        "2,T,2008/05/04,12:52:47.000,SPS,41.805592,N,12.679832,E,374.812 m,0.865 km/h,0 m,\n"
        "3,T,2008/05/04,12:52:52.000,DGPS,41.805626,S,12.679758,W,-1.5 m,36 km/h,7 m,\n",
    )
    t = read_log(p)
    np.testing.assert_array_equal(t.lat_deg, [41.805592, -41.805626])
    np.testing.assert_array_equal(t.lon_deg, [12.679832, -12.679758])
    np.testing.assert_array_equal(t.height_m, [374.812, -1.5])
    np.testing.assert_allclose(t.speed_mps, [0.865 / 3.6, 10.0])
    assert t.skipped == {"no fix (No fix)": 1} and t.first_skipped["no fix (No fix)"] == 2
    bad = _csv(tmp_path, "bad.csv", "time_s,lat,lon,speed,valid\n0,41.8,12.6,3 furlongs,SPS\n")
    _one_line_error(bad, "line 2", "'3 furlongs': the unit 'furlongs' is not one the reader")
    bad = _csv(tmp_path, "bad2.csv", "time_s,lat,lon,valid\n0,41.8,12.6,maybe\n")
    _one_line_error(bad, "line 2", "'maybe' is not a fix kind the reader knows")


def _gll(tod: str, lat_min: float, status: str = "A", mode: str | None = "A") -> str:
    tail = "" if mode is None else f",{mode}"
    return nmea(f"GPGLL,51{lat_min:07.4f},N,00500.0000,E,{tod},{status}{tail}")


def test_an_nmea_log_of_gll_sentences_only(tmp_path: Path) -> None:
    # GLL alone (gpsd's sounder.log, receivers set to send it only): time of day and position,
    # no date, no speed. Due north 0.0054 arc minutes a second: 0.0054 / 60 deg x 111 254 m/deg
    # (the WGS-84 meridian degree at 51 deg N) = 10.01 m/s. Status V, mode N (no fix), E (dead
    # reckoning) and S (simulator) are no fixes; NMEA 2.0's GLL has no mode field.
    lines = [_gll(f"1200{k:02d}.00", k * 0.0054) for k in range(6)]
    lines.insert(2, _gll("120001.50", 0.0081, status="V"))
    lines += [_gll("120006.00", 6 * 0.0054, mode="N"), _gll("120007.00", 7 * 0.0054, mode="E")]
    lines += [_gll("120008.00", 8 * 0.0054, mode="S")]
    lines += [_gll(f"1200{k:02d}.00", k * 0.0054, mode=None) for k in (9, 10)]
    p = tmp_path / "gll.nmea"
    p.write_text("\n".join(lines) + "\n")
    track = read_log(p)
    assert track.time_ns.tolist() == [(12 * 3600 + k) * 10**9 for k in (0, 1, 2, 3, 4, 5, 9, 10)]
    np.testing.assert_allclose(track.lat_deg[:6], 51 + np.arange(6) * 0.0054 / 60, atol=1e-9)
    np.testing.assert_array_equal(track.lon_deg, 5.0)
    assert track.skipped == {
        "no fix (GLL status V)": 1,
        "no fix (GLL mode N)": 1,
        "dead reckoning (GLL mode E)": 1,
        "not a measured fix (GLL mode S)": 1,
    }
    drive = build_drive(track, RULES)
    np.testing.assert_allclose(drive.speed_mps[:6], 10.01, atol=0.01)
    text = summary_text(drive)
    assert "the log gives no date: UTC times of day from 1970-01-01" in text
    assert "Speed:             from the positions" in text
    # NMEA 0183 1.x's GLL (position only) is no fix; beside RMC, GLL is not read (a GLL between
    # two RMC epochs would be a fix of its own)
    p2 = tmp_path / "gll1.nmea"
    p2.write_text(nmea("GPGLL,5100.0000,N,00500.0000,E") + "\n" + "\n".join(lines) + "\n")
    assert read_log(p2).skipped["GLL without time (NMEA 0183 1.x)"] == 1
    rmc = [
        nmea(f"GPRMC,1200{k:02d}.00,A,5100.0000,N,00500.0000,E,0.00,0.0,010120,,,A") for k in (0, 2)
    ]
    p3 = tmp_path / "rmc_gll.nmea"
    p3.write_text("\n".join([rmc[0], _gll("120001.00", 0.0), rmc[1]]) + "\n")
    mixed = read_log(p3)
    assert mixed.n == 2 and not mixed.skipped


def test_a_tcx_course_with_generated_times_is_named_a_course(tmp_path: Path) -> None:
    """A course exported with a planner's times (1 s a point, 0.002° apart: 222 m/s, beyond the
    top speed) is refused as no vehicle's track, saying that the file is a course (planned)
    and to use it as --route; the same points in an <Activities> file are not called one."""
    points = "".join(
        f"<Trackpoint><Time>2024-05-01T08:00:0{k}Z</Time><Position><LatitudeDegrees>"
        f"{45 + 0.002 * k:.3f}</LatitudeDegrees><LongitudeDegrees>7.0</LongitudeDegrees>"
        "</Position><AltitudeMeters>100</AltitudeMeters></Trackpoint>"
        for k in range(5)
    )
    head = (
        '<?xml version="1.0"?><TrainingCenterDatabase xmlns="http://www.garmin.com/xmlschemas/'
        'TrainingCenterDatabase/v2">'
    )
    course = _csv(
        tmp_path,
        "course.tcx",
        f"{head}<Courses><Course><Name>Loop</Name><Track>{points}</Track></Course></Courses>"
        "</TrainingCenterDatabase>",
    )
    msg = _one_line_error(course, "4 of 4 steps", "not one vehicle's track")
    assert msg.endswith(
        "; the file is a TCX course (<Courses>, no <Activities>): a planned route, its times "
        "generated, not a drive: use it as --route FILE"
    ), msg
    activity = _csv(
        tmp_path,
        "activity.tcx",
        f'{head}<Activities><Activity Sport="Other"><Id>2024-05-01T08:00:00Z</Id><Lap '
        f'StartTime="2024-05-01T08:00:00Z"><Track>{points}</Track></Lap></Activity></Activities>'
        "</TrainingCenterDatabase>",
    )
    msg = _one_line_error(activity, "not one vehicle's track")
    assert "TCX course" not in msg and "--route" not in msg, msg
