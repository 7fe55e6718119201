"""Logs as real receivers and apps write them, beyond the plain ones of test_readers: u-blox
binary frames between the sentences, cut lines, dates from ZDA, a leap second, a clock stepping
back; each against times and positions worked out by hand."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.gnsslog import read_log

from .logs import T0, _dm, drive_rows, nmea

# 2020-09-13T12:26:40Z is T0 = 1 600 000 000 s after the Unix epoch (18518 days + 44800 s)
assert 18518 * 86400 + 12 * 3600 + 26 * 60 + 40 == T0


def _epoch(k: int, lat: float, date: str | None = "130920", tod0: int = 122640) -> list[str]:
    """RMC (dated unless ``date`` is None: then none) + GGA of second k after 12:26:40."""
    h, m, s = tod0 // 10000, tod0 // 100 % 100, tod0 % 100 + k
    tod = f"{h:02d}{m + s // 60:02d}{s % 60:02d}.00"
    gga = nmea(f"GPGGA,{tod},{_dm(lat, True)},{_dm(5.0, False)},1,08,1.0,10.0,M,47.0,M,,")
    if date is None:
        return [gga]
    rmc = nmea(f"GPRMC,{tod},A,{_dm(lat, True)},{_dm(5.0, False)},19.44,0.0,{date},,,A")
    return [rmc, gga]


def _ubx(payload: bytes) -> bytes:
    """A u-blox UBX frame (sync 0xB5 0x62, class, id, length, payload, Fletcher checksum)."""
    body = struct.pack("<BBH", 0x01, 0x07, len(payload)) + payload
    a = b = 0
    for x in body:
        a = (a + x) & 0xFF
        b = (b + a) & 0xFF
    return b"\xb5\x62" + body + bytes([a, b])


def test_ubx_binary_frames_between_the_sentences_are_not_nmea(tmp_path: Path) -> None:
    """A u-blox receiver's raw log: NAV-PVT frames (bytes that are not text, a '$', line feeds)
    between the sentences and glued to them; every epoch is read."""
    rows = drive_rows(10)
    blob = b""
    for k, (_, la, _, _, _) in enumerate(rows):
        junk = bytes((k * 37 + i * 11) % 256 for i in range(92)) + b"$GP\n\x85\xff"
        blob += _ubx(junk)  # glued before the RMC, no line feed in between
        blob += b"\r\n".join(s.encode() for s in _epoch(k, la)) + b"\r\n"
    p = tmp_path / "ublox.nmea"
    p.write_bytes(blob)
    track = read_log(p)
    assert track.n == 10 and not track.skipped
    assert track.time_ns.tolist() == [(T0 + k) * 10**9 for k in range(10)]
    np.testing.assert_allclose(track.lat_deg, [r[1] for r in rows], atol=2e-6)


def test_a_cut_last_line_and_nul_padding_are_skipped_and_counted(tmp_path: Path) -> None:
    """A logger that lost power: NUL bytes where the card had not been written, and a last line
    cut in the middle of an RMC (no checksum: the receiver writes one on every sentence)."""
    lines = [s for k in range(10) for s in _epoch(k, 51.0 + k * 1e-4)]
    cut = lines[0][:25]  # '$GPRMC,122640.00,A,5100.0'
    text = "\r\n".join(lines[:10]) + "\r\n" + "\x00" * 300 + "\r\n".join(lines[10:]) + "\r\n" + cut
    p = tmp_path / "cut.nmea"
    p.write_bytes(text.encode("ascii"))
    track = read_log(p)
    assert track.n == 10
    assert track.skipped == {"sentence cut short (no checksum)": 1}
    assert track.first_skipped["sentence cut short (no checksum)"] == 21


def test_a_checksummed_sentence_with_too_few_fields_is_one_error_line(tmp_path: Path) -> None:
    lines = [*_epoch(0, 51.0), nmea("GPRMC,122641.00,A,5100.0000,N"), *_epoch(2, 51.0)]
    p = tmp_path / "short.nmea"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError) as exc:
        read_log(p)
    msg = str(exc.value)
    assert msg == f"{p}: line 3: RMC sentence with 4 fields; NMEA 0183 gives it at least 9"


def test_a_gga_and_zda_log_takes_the_date_of_zda(tmp_path: Path) -> None:
    lines = []
    for k in range(5):
        gga = _epoch(k, 51.0 + k * 1e-4, date=None)[0]
        tod = gga.split(",")[1]
        lines += [gga, nmea(f"GPZDA,{tod},13,09,2020,00,00")]
    p = tmp_path / "zda.nmea"
    p.write_text("\n".join(lines) + "\n")
    track = read_log(p)
    assert track.time_ns.tolist() == [(T0 + k) * 10**9 for k in range(5)]
    assert not track.skipped


def test_a_leap_second_is_skipped_and_the_day_after_it_is_dated(tmp_path: Path) -> None:
    """2016-12-31T23:59:60Z (IERS Bulletin C 52): 23:59:58, :59, :60, 00:00:00, :01. Unix time
    has no 23:59:60; 2017-01-01T00:00:00Z is 1 483 228 800 s (17167 days)."""
    assert 17167 * 86400 == 1_483_228_800
    tods = [("235958.00", "311216"), ("235959.00", "311216"), ("235960.00", "311216")]
    tods += [("000000.00", "010117"), ("000001.00", "010117")]
    lines = [
        nmea(f"GPRMC,{tod},A,5100.0000,N,00500.0000,E,0.00,0.0,{date},,,A") for tod, date in tods
    ]
    p = tmp_path / "leap.nmea"
    p.write_text("\n".join(lines) + "\n")
    track = read_log(p)
    t = 1_483_228_800
    assert track.time_ns.tolist() == [(t + dt) * 10**9 for dt in (-2, -1, 0, 1)]
    assert track.skipped == {"leap second 23:59:60 (no Unix time)": 1}
    assert track.first_skipped["leap second 23:59:60 (no Unix time)"] == 3


def test_a_clock_stepping_back_in_an_undated_log_is_no_midnight(tmp_path: Path) -> None:
    """GGA only (no date): 12:26:40 .. :49, then a receiver reset sends 12:26:45 .. :54 again.
    Going back 5 s is not a new day: those fixes are not after the previous ones (skipped until
    the clock passes 12:26:49), not stamped a day later."""
    lines = [s for k in range(10) for s in _epoch(k, 51.0, date=None)]
    lines += [s for k in range(5, 15) for s in _epoch(k, 51.001, date=None)]
    p = tmp_path / "reset.nmea"
    p.write_text("\n".join(lines) + "\n")
    track = read_log(p)
    day0 = (12 * 3600 + 26 * 60 + 40) * 10**9  # undated: from 1970-01-01
    want = [day0 + k * 10**9 for k in range(10)] + [day0 + k * 10**9 for k in range(10, 15)]
    assert track.time_ns.tolist() == want
    assert track.skipped == {"time not after the previous fix": 5}


def _gpx_points(rows: list[tuple[float, float, float, float, float]]) -> str:
    from .logs import iso

    return "".join(
        f'<trkpt lat="{la:.8f}" lon="{lo:.8f}"><ele>{h:.2f}</ele><time>{iso(t)}</time></trkpt>'
        for t, la, lo, h, _ in rows
    )


_GPX = '<gpx version="1.1" creator="hand" xmlns="http://www.topografix.com/GPX/1/1">'


@pytest.mark.parametrize(
    ("encoding", "declared"),
    [("latin-1", "ISO-8859-1"), ("cp1252", "windows-1252"), ("utf-16", "UTF-16")],
)
def test_gpx_and_tcx_in_the_encoding_their_declaration_names(
    tmp_path: Path, encoding: str, declared: str
) -> None:
    """XML 1.0 section 4.3.3: the declaration (or a byte order mark) names the encoding; a
    Windows tool's file with an umlaut in its name is not UTF-8."""
    from .logs import iso

    rows = drive_rows(5)
    head = f'<?xml version="1.0" encoding="{declared}"?>\n'
    gpx = head + _GPX + "<trk><name>Fahrt über Köln</name><trkseg>"
    gpx += _gpx_points(rows) + "</trkseg></trk></gpx>\n"
    tcx = head + (
        '<TrainingCenterDatabase xmlns="http://www.garmin.com/xmlschemas/TrainingCenterDatabase/v2">'
        '<Activities><Activity Sport="Other"><Notes>Straße</Notes><Lap><Track>'
    )
    tcx += "".join(
        f"<Trackpoint><Time>{iso(t)}</Time><Position><LatitudeDegrees>{la}</LatitudeDegrees>"
        f"<LongitudeDegrees>{lo}</LongitudeDegrees></Position></Trackpoint>"
        for t, la, lo, _, _ in rows
    )
    tcx += "</Track></Lap></Activity></Activities></TrainingCenterDatabase>\n"
    for name, text in (("a.gpx", gpx), ("a.tcx", tcx)):
        p = tmp_path / name
        p.write_bytes(text.encode(encoding))
        track = read_log(p)
        assert track.time_ns.tolist() == [(T0 + k) * 10**9 for k in range(5)], name
        np.testing.assert_allclose(track.lat_deg, [r[1] for r in rows], atol=1e-8)


def test_gpx_tracks_listed_newest_first_are_read_in_time_order(tmp_path: Path) -> None:
    """An export with the drive's second half as its first <trk>: every point is kept (none is
    'not after the previous fix'), in time order, each named by its place in the file."""
    rows = drive_rows(20)
    body = f"<trk><trkseg>{_gpx_points(rows[10:])}</trkseg></trk>"
    body += f"<trk><trkseg>{_gpx_points(rows[:10])}</trkseg></trk>"
    p = tmp_path / "two.gpx"
    p.write_text(f'<?xml version="1.0"?>{_GPX}{body}</gpx>')
    track = read_log(p)
    assert not track.skipped
    assert track.time_ns.tolist() == [(T0 + k) * 10**9 for k in range(20)]
    assert track.line.tolist() == list(range(11, 21)) + list(range(1, 11))


def _csv(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def test_a_semicolon_csv_with_decimal_commas(tmp_path: Path) -> None:
    """A spreadsheet of a decimal-comma locale: ';' between the values, ',' in them."""
    text = "time_s;lat;lon;altitude_m;speed_kmh\n0,0;51,0;5,0;20,5;36,0\n0,5;51,00005;5,0;20,7;54\n"
    t = read_log(_csv(tmp_path, "de.csv", text))
    assert t.time_ns.tolist() == [0, 500_000_000]
    np.testing.assert_allclose(t.lat_deg, [51.0, 51.00005], rtol=0, atol=1e-12)
    np.testing.assert_allclose(t.height_m, [20.5, 20.7], rtol=0, atol=1e-12)
    np.testing.assert_allclose(t.speed_mps, [10.0, 15.0], rtol=1e-12)  # 36 and 54 km/h


def test_csv_headers_with_units_in_brackets(tmp_path: Path) -> None:
    head = "Time (s),Latitude (deg),Longitude [°],Alt [m],Speed (km/h),Course (deg)\n"
    t = read_log(_csv(tmp_path, "u.csv", head + "0,51,5,10,72,90\n1,51,5.0001,11,72,90\n"))
    np.testing.assert_allclose(t.speed_mps, 20.0, rtol=1e-12)  # 72 km/h
    np.testing.assert_allclose(t.height_m, [10.0, 11.0])
    np.testing.assert_allclose(t.course_deg, 90.0)
    p = _csv(tmp_path, "ft.csv", "time_s,lat,lon,elevation (ft)\n0,51,5,100\n1,51,5,101\n")
    with pytest.raises(ValueError) as exc:
        read_log(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: line 1, column 4: 'elevation (ft)': the unit 'ft' is not")
    assert "\n" not in msg


def test_csv_rows_without_a_position_are_skipped_and_missing_values_are_absent(
    tmp_path: Path,
) -> None:
    """Rows a logger wrote before its fix (empty or NaN latitude/longitude) are no fix; an empty,
    NaN or null speed or altitude is absent (speed then from the positions)."""
    rows = [
        "0,,,,",
        "1,nan,NaN,,",
        "2,51.0,5.0,10,10",
        "3,51.00008988,5.0,NaN,null",  # 10.0 m further north (111.25 km per degree at 51 N)
        "4,51.00017977,5.0,12,10",
    ]
    t = read_log(_csv(tmp_path, "m.csv", "time_s,lat,lon,altitude_m,speed_mps\n" + "\n".join(rows)))
    assert t.n == 3 and t.skipped == {"no position": 2} and t.first_skipped["no position"] == 2
    assert np.isnan(t.height_m[1]) and np.isnan(t.speed_mps[1])
    assert t.height_m[[0, 2]].tolist() == [10.0, 12.0]


def test_a_gpslogger_csv_with_two_time_columns_and_quoted_commas(tmp_path: Path) -> None:
    """GPSLogger for Android writes an ISO 8601 ``time`` and ``timestamp_ms`` (the same instant):
    the first time name of CSV_COLUMNS is taken; a quoted annotation holds a comma."""
    head = "time,lat,lon,elevation,accuracy,bearing,speed,annotation,timestamp_ms\n"
    rows = [
        f'2020-09-13T12:26:{40 + k}.000Z,{51.0 + k * 1e-4},5.0,20,4,0,10,"a, b",'
        f"{(1_600_000_000 + k) * 1000}"
        for k in range(3)
    ]
    t = read_log(_csv(tmp_path, "gpslogger.csv", head + "\n".join(rows) + "\n"))
    assert t.time_ns.tolist() == [(T0 + k) * 10**9 for k in range(3)]
    np.testing.assert_allclose(t.speed_mps, 10.0)


def test_gns_in_place_of_gga_gives_the_height_and_its_modes_decide_the_fix(
    tmp_path: Path,
) -> None:
    """NMEA 4.x receivers may send GNS instead of GGA: altitude 12.5 m above mean sea level +
    47.0 m geoid separation = 59.5 m above the ellipsoid; mode letters per constellation (GPS,
    GLONASS, Galileo): 'AAN' and 'DAN' are fixes, 'NNN' none, 'ENN' dead reckoning."""
    lines = []
    for k, mode in enumerate(("AAN", "DAN", "NNN", "ENN", "AAN")):
        tod = f"1226{40 + k}.00"
        lines.append(nmea(f"GNRMC,{tod},A,5100.0000,N,00500.0000,E,0.0,0.0,130920,,,A"))
        lines.append(nmea(f"GNGNS,{tod},5100.0000,N,00500.0000,E,{mode},10,0.9,12.5,47.0,,,V"))
    p = tmp_path / "gns.nmea"
    p.write_text("\n".join(lines) + "\n")
    track = read_log(p)
    assert track.time_ns.tolist() == [(T0 + k) * 10**9 for k in (0, 1, 4)]
    assert track.height_ref == "ellipsoid"
    np.testing.assert_allclose(track.height_m, 59.5)
    assert track.status.tolist() == [0, 1, 0]  # NavSatStatus FIX, SBAS_FIX (differential), FIX
    assert track.skipped == {"no fix (GGA quality 0)": 1, "dead reckoning (GGA quality 6)": 1}


def test_an_rmc_only_log_skips_dead_reckoning_as_gga_quality_6_does(tmp_path: Path) -> None:
    """NMEA 0183 2.3 RMC mode E (estimated: dead reckoning in a tunnel) is no measured fix."""
    lines = [
        nmea(f"GPRMC,1226{40 + k}.00,A,5100.0000,N,00500.0000,E,10.0,0.0,130920,,,{mode}")
        for k, mode in enumerate("AAEED")
    ]
    p = tmp_path / "dr.nmea"
    p.write_text("\n".join(lines) + "\n")
    track = read_log(p)
    assert track.time_ns.tolist() == [(T0 + k) * 10**9 for k in (0, 1, 4)]
    assert track.skipped == {"dead reckoning (RMC mode E)": 2}


def test_gpx_times_gpxpy_does_not_parse_are_read_or_refused_by_name(tmp_path: Path) -> None:
    """xsd:dateTime forms gpxpy returns None for (a decimal comma, no seconds) are the times
    they say, not points 'without <time>'; a time that is no date-time is one error line."""
    times = ("2020-09-13T12:26:40Z", "2020-09-13T12:26:41,5Z", "2020-09-13T12:27Z")
    pts = "".join(
        f'<trkpt lat="51.0" lon="{5 + k * 1e-4}"><time>{t}</time></trkpt>'
        for k, t in enumerate(times)
    )
    p = tmp_path / "t.gpx"
    p.write_text(f"{_GPX}<trk><trkseg>{pts}</trkseg></trk></gpx>")
    track = read_log(p)
    assert track.time_ns.tolist() == [T0 * 10**9, (T0 + 1) * 10**9 + 500_000_000, (T0 + 20) * 10**9]
    assert not track.skipped
    p.write_text(p.read_text().replace("2020-09-13T12:27Z", "13.09.2020 12:27:00"))
    with pytest.raises(ValueError) as exc:
        read_log(p)
    assert str(exc.value) == (
        f"{p}: trackpoint 3: <time> '13.09.2020 12:27:00' is not an ISO 8601 date-time "
        "(xsd:dateTime)"
    )


def test_an_epoch_whose_sentences_write_its_time_with_different_decimals_is_one(
    tmp_path: Path,
) -> None:
    """GGA at 12:26:40.000 and RMC at 12:26:40.00 are one epoch: its height and the RMC's 10 kn
    (5.144 m/s) are both kept, none is a second fix 'not after the previous'."""
    from hev_ecms_ros.gnsslog.readers import KNOT

    lines = []
    for k in range(5):
        lines.append(
            nmea(f"GPGGA,1226{40 + k}.000,5100.0000,N,00500.0000,E,1,08,1.0,10.0,M,47.0,M,,")
        )
        lines.append(nmea(f"GPRMC,1226{40 + k}.00,A,5100.0000,N,00500.0000,E,10.00,0.0,130920,,,A"))
    p = tmp_path / "dec.nmea"
    p.write_text("\n".join(lines) + "\n")
    track = read_log(p)
    assert track.time_ns.tolist() == [(T0 + k) * 10**9 for k in range(5)] and not track.skipped
    np.testing.assert_allclose(track.speed_mps, 10 * KNOT, rtol=1e-12)
    np.testing.assert_allclose(track.height_m, 57.0)


def test_a_csv_listing_the_newest_fix_first_is_read_from_its_last_row(tmp_path: Path) -> None:
    """Every row earlier than the one above it (an export's order): the drive, in time order,
    each fix named by its line; not one fix and 'not after the previous' for the rest."""
    rows = [f"{2 - k},{51.0 + (2 - k) * 1e-4},5.0" for k in range(3)]  # t = 2, 1, 0 s
    t = read_log(_csv(tmp_path, "desc.csv", "time_s,lat,lon\n" + "\n".join(rows) + "\n"))
    assert t.time_ns.tolist() == [0, 10**9, 2 * 10**9] and not t.skipped
    assert t.line.tolist() == [4, 3, 2]
    np.testing.assert_allclose(t.lat_deg, [51.0, 51.0001, 51.0002], rtol=0, atol=1e-12)


def test_nmea_lines_ended_by_cr_alone_are_counted_as_lines(tmp_path: Path) -> None:
    """A logger that ends each sentence with CR only: the fixes, and the line of a skipped one."""
    lines = [s for k in range(3) for s in _epoch(k, 51.0)]
    lines[2] = lines[2][:-2] + ("00" if not lines[2].endswith("00") else "01")  # bad checksum
    p = tmp_path / "cr.nmea"
    p.write_bytes("\r".join(lines).encode("ascii") + b"\r")
    track = read_log(p)
    assert track.time_ns.tolist() == [(T0 + k) * 10**9 for k in range(3)]
    assert track.skipped == {"bad checksum": 1} and track.first_skipped["bad checksum"] == 3


def test_a_csv_saved_by_a_spreadsheet_in_windows_1252(tmp_path: Path) -> None:
    """A note column with 'Straße' in Windows-1252 (byte 0xDF, no UTF-8): the fixes are read;
    a file with NUL bytes stays 'not a text file'."""
    p = tmp_path / "w.csv"
    p.write_bytes(
        "time_s;lat;lon;Bemerkung\n0;51,0;5,0;Straße\n1;51,0001;5,0;Straße\n".encode("cp1252")
    )
    t = read_log(p)
    assert t.time_ns.tolist() == [0, 10**9]
    np.testing.assert_allclose(t.lat_deg, [51.0, 51.0001], rtol=0, atol=1e-12)
    p.write_bytes(b"time_s,lat,lon\n0,51,5\n\x00\xff\n")
    with pytest.raises(ValueError, match="not a text file"):
        read_log(p)


@pytest.mark.parametrize("tod", ["12:26:{s:02d}", "1226{s:02d}", "1226{s:02d}.0"])
def test_a_csv_with_a_date_column_and_a_time_of_day(tmp_path: Path, tod: str) -> None:
    """``date,time`` (a logger's columns): 2020-09-13 + 12:26:40 is T0; '122640' is that time
    of day, not 122 640 s since the start."""
    rows = [f"2020-09-13,{tod.format(s=40 + k)},{51.0 + k * 1e-4},5.0" for k in range(3)]
    rows.append(f"2020-09-13,{tod.format(s=59)},51.0003,5.0")
    t = read_log(_csv(tmp_path, "dt.csv", "date,time,lat,lon\n" + "\n".join(rows) + "\n"))
    assert t.time_ns.tolist() == [(T0 + s) * 10**9 for s in (0, 1, 2, 19)]
    p = _csv(tmp_path, "bad.csv", "date,time,lat,lon\n13.09.2020,12:26:40,51,5\n")
    with pytest.raises(ValueError) as exc:
        read_log(p)
    assert str(exc.value) == (
        f"{p}: line 2: column 1 (date): '13.09.2020' is not a date YYYY-MM-DD (ISO 8601) or "
        "YYYY/MM/DD"
    )


def _clock_rows(first_s: int, n: int, form: str) -> str:
    """n rows one second apart from ``first_s`` s after midnight, the time as a UTC clock
    writes it (hhmmss or hh:mm:ss, no date)."""
    out = []
    for k in range(n):
        h, rest = divmod(first_s + k, 3600)
        t = f"{h:02d}{rest // 60:02d}{rest % 60:02d}"
        out.append(f"{t if form == 'hhmmss' else t[:2] + ':' + t[2:4] + ':' + t[4:]},51.0,5.0")
    return "time,lat,lon\n" + "\n".join(out) + "\n"


def test_an_undated_csv_of_clock_times_is_refused_not_read_as_seconds(tmp_path: Path) -> None:
    """12:30:00 .. 12:31:39 UTC written hhmmss without a date: read as seconds the log would
    jump 41 s from 123059 to 123100 (a gap every minute); its line 62 is where a clock's
    seconds go from 59 to 00. Written hh:mm:ss, the first row already says what is missing."""
    p = _csv(tmp_path, "clock.csv", _clock_rows(12 * 3600 + 30 * 60, 100, "hhmmss"))
    with pytest.raises(ValueError) as exc:
        read_log(p)
    assert str(exc.value).startswith(
        f"{p}: line 62: column 1 (time): 123059 then 123100: hhmmss times of day, not seconds"
    )
    assert str(exc.value).endswith("add a date column (YYYY-MM-DD), or write the time as "
                                   "seconds or as an ISO 8601 date-time")  # fmt: skip
    p = _csv(tmp_path, "colons.csv", _clock_rows(12 * 3600 + 30 * 60, 3, "colons"))
    with pytest.raises(ValueError, match=r"line 2: column 1 \(time\): '12:30:00' is a time of day"):
        read_log(p)


@pytest.mark.parametrize("step", [1, 7, 40])
def test_seconds_since_the_start_are_seconds_at_any_step(tmp_path: Path, step: int) -> None:
    """A counter from 0 at steps up to 40 s passes 100 by values that end in 60-99 (60 at 1 s
    and 7 s steps: 63, 70; 40 s: 80): never taken for clock times."""
    rows = "\n".join(f"{k * step},{51.0 + k * 1e-4},5.0" for k in range(300 // step + 1))
    t = read_log(_csv(tmp_path, "s.csv", "time,lat,lon\n" + rows + "\n"))
    assert t.time_ns[-1] == (300 // step) * step * 10**9


def test_a_csv_time_in_ms_named_with_its_unit_in_brackets(tmp_path: Path) -> None:
    """Telemetry Overlay's custom CSV (written e.g. by rkd-telemetry-extractor from a
    Race-Keeper logger): ``utc (ms)`` is the Unix time in milliseconds, beside ``lat (deg)``,
    ``speed (m/s)`` and a second speed in km/h."""
    head = "utc (ms),lat (deg),lon (deg),speed (m/s),alt (m),heading (deg),speed (km/h)\n"
    rows = [f"{(T0 * 1000 + 32 * k)},{51.0 + k * 1e-5},5.0,24.0,256.5,0.0,86.4" for k in range(3)]
    t = read_log(_csv(tmp_path, "overlay.csv", head + "\n".join(rows) + "\n"))
    # ms since the epoch as a float of seconds: to well within 1 us
    np.testing.assert_allclose(t.time_ns - int(T0) * 10**9, [0, 32e6, 64e6], rtol=0, atol=1e3)
    np.testing.assert_allclose(t.speed_mps, 24.0, rtol=1e-12)  # the m/s column, listed first
    np.testing.assert_allclose(t.height_m, 256.5)


def test_gpx_1_1_points_with_the_speed_and_course_elements_of_gpx_1_0(tmp_path: Path) -> None:
    """GPX 1.1 dropped ``<speed>`` and ``<course>``, but apps still write them in ``<trkpt>``
    (rkd-telemetry-extractor, the Cruiser app of OpenTracks' test file); gpxpy leaves them out
    of a 1.1 file. They are read: 12.5 m/s and 30 degrees, where the positions (10 m/s due
    north) would give other values."""
    from .logs import iso

    pts = "".join(
        f'<trkpt lat="{51.0 + k * 8.988e-5:.8f}" lon="5.0"><ele>10</ele><time>{iso(T0 + k)}</time>'
        f"<sat>19</sat><speed>12.5</speed><course>30</course></trkpt>"
        for k in range(4)
    )
    p = tmp_path / "s.gpx"
    p.write_text(f"{_GPX}<trk><trkseg>{pts}</trkseg></trk></gpx>", encoding="utf-8")
    t = read_log(p)
    np.testing.assert_allclose(t.speed_mps, 12.5, rtol=1e-12)
    np.testing.assert_allclose(t.course_deg, 30.0, rtol=1e-12)
    bad = pts.replace("<speed>12.5</speed>", "<speed>fast</speed>", 1)
    p.write_text(f"{_GPX}<trk><trkseg>{bad}</trkseg></trk></gpx>", encoding="utf-8")
    with pytest.raises(ValueError) as exc:
        read_log(p)
    assert str(exc.value) == f"{p}: trackpoint 1: <speed> 'fast' is not a number (GPX: a decimal)"


def test_an_opentracks_csv_export_with_its_header_after_a_hash(tmp_path: Path) -> None:
    """OpenTracks' CSV export (its CSVTrackExporter): the header line starts with '#', times are
    ISO 8601 with the phone's UTC offset, rows that mark segments have no position, and the plain
    ``speed`` column is in km/h (``TrackPoint.getSpeed().toKMH()``)."""
    head = (
        "#time,trackpoint_type,latitude,longitude,altitude,accuracy_horizontal,"
        "accuracy_vertical,speed,altitude_gain,altitude_loss,sensor_distance,heartrate,cadence,"
        "power\n"
    )
    rows = ['"2020-09-13T14:26:39+02:00","SEGMENT_START_MANUAL",,,,,,,,,,,,']
    rows += [
        f'"2020-09-13T14:26:{40 + k}+02:00","TRACKPOINT",{51.0 + k * 1.3482e-4:.7f},5.0,20.0,4,,'
        "54,0,0,,,,"
        for k in range(4)  # 15.0 m/s due north (111.25 km per degree of latitude at 51 N)
    ]
    rows += ['"2020-09-13T14:26:44+02:00","SEGMENT_END_MANUAL",,,,,,,,,,,,']
    t = read_log(_csv(tmp_path, "opentracks.csv", head + "\n".join(rows) + "\n"))
    assert t.time_ns.tolist() == [(int(T0) + k) * 10**9 for k in range(4)]  # 12:26:40Z on
    np.testing.assert_allclose(t.speed_mps, 15.0, rtol=1e-12)  # 54 km/h
    assert t.skipped == {"no position": 2}


@pytest.mark.parametrize(
    "extension",
    [
        # OsmAnd (its GPX documentation, "Details of a Track Point")
        "<extensions><heading>30</heading><speed>12.5</speed></extensions>",
        # Garmin TrackPointExtension v2
        '<extensions><gpxtpx:TrackPointExtension xmlns:gpxtpx="http://www.garmin.com/xmlschemas/'
        'TrackPointExtension/v2"><gpxtpx:speed>12.5</gpxtpx:speed><gpxtpx:course>30'
        "</gpxtpx:course></gpxtpx:TrackPointExtension></extensions>",
    ],
)
def test_gpx_course_extensions_give_the_course(tmp_path: Path, extension: str) -> None:
    """OsmAnd writes a trackpoint's course as a ``heading`` extension, Garmin's
    TrackPointExtension v2 as ``course``: 30 degrees where the positions go due north."""
    from .logs import iso

    pts = "".join(
        f'<trkpt lat="{51.0 + k * 1.1236e-4:.8f}" lon="5.0"><time>{iso(T0 + k)}</time>'
        f"{extension}</trkpt>"
        for k in range(4)
    )
    p = tmp_path / "x.gpx"
    p.write_text(f"{_GPX}<trk><trkseg>{pts}</trkseg></trk></gpx>", encoding="utf-8")
    t = read_log(p)
    np.testing.assert_allclose(t.speed_mps, 12.5, rtol=1e-12)
    np.testing.assert_allclose(t.course_deg, 30.0, rtol=1e-12)


def test_my_tracks_pause_and_resume_markers_in_a_gpx_are_skipped(tmp_path: Path) -> None:
    """Google's My Tracks and OpenTracks before its own format wrote a pause as a trackpoint at
    latitude 100, longitude 0 and a resume at latitude 200, longitude 0 (OpenTracks'
    GPXTrackImporterTest restores them to a segment break): not positions, so skipped and
    counted; any other latitude beyond 90 degrees stays an error."""
    from .logs import iso

    def pt(k: int, lat: float, lon: float = 5.0) -> str:
        return f'<trkpt lat="{lat}" lon="{lon}"><time>{iso(T0 + k)}</time></trkpt>'

    drive = [pt(k, 51.0 + k * 1e-4) for k in range(3)]
    markers = [pt(3, 100.0, 0.0), pt(4, 200.0, 0.0)]
    later = [pt(k, 51.0 + k * 1e-4) for k in range(5, 8)]
    p = tmp_path / "mytracks.gpx"
    p.write_text(f"{_GPX}<trk><trkseg>{''.join(drive + markers + later)}</trkseg></trk></gpx>")
    t = read_log(p)
    assert t.n == 6
    assert sum(t.skipped.values()) == 2 and list(t.first_skipped.values()) == [4]
    p.write_text(f"{_GPX}<trk><trkseg>{''.join([*drive, pt(3, 100.0)])}</trkseg></trk></gpx>")
    with pytest.raises(ValueError, match=r"trackpoint 4: latitude 100.0 is not a number in"):
        read_log(p)


def test_a_comment_naming_the_columns_before_the_header_is_a_comment(tmp_path: Path) -> None:
    """A '#' line that names the columns is the header only when no header follows it: a file
    whose comment describes the columns and whose next line is the header reads that header."""
    text = "# time_s,lat,lon\ntime_s,lat,lon,speed_kmh\n0,51,5,36\n1,51.0001,5,36\n"
    t = read_log(_csv(tmp_path, "c.csv", text))
    assert t.n == 2
    np.testing.assert_allclose(t.speed_mps, 10.0, rtol=1e-12)
