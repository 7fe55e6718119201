"""Logs written by the tests: GPX, TCX, FIT (a minimal encoder after the FIT protocol:
14-byte header, one definition and its data messages, CRC-16) and NMEA, from (t s, lat, lon,
height m, speed m/s) rows."""

from __future__ import annotations

import datetime as dt
import struct
from collections.abc import Sequence
from pathlib import Path

from hev_ecms_ros.gnsslog import ImportRules

Row = tuple[float, float, float, float, float]  # t (s since the epoch), lat, lon, h, v
T0 = 1_600_000_000.0  # 2020-09-13T12:26:40Z
# import rules fixed in the tests (config/gnss_import.yaml's gaps and stops, the tyre adhesion
# limit 0.9 g, a 200 km/h top speed), so a config change does not move a hand-built case
RULES = ImportRules(
    gap_factor=1.5,
    stop_max_gap_s=180.0,
    stop_displacement_m=9.0,
    height_bridge_s=5.0,
    max_accel_mps2=0.9 * 9.80665,
    max_speed_mps=200 / 3.6,
    drive_max_gap_s=2700.0,
)


def iso(t: float) -> str:
    return dt.datetime.fromtimestamp(t, tz=dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def drive_rows(
    n: int, v: float = 10.0, lat0: float = 51.0, lon0: float = 5.0, dt_s: float = 1.0
) -> list[Row]:
    """Due north at ``v`` m/s: 1 degree of latitude is ~111.2 km at 51 N."""
    step = v * dt_s / 111_250.0
    return [(T0 + k * dt_s, lat0 + k * step, lon0, 20.0 + 0.01 * k, v) for k in range(n)]


def write_gpx(path: Path, rows: Sequence[Row], speed: bool = True) -> Path:
    pts = "\n".join(
        f'<trkpt lat="{la:.8f}" lon="{lo:.8f}"><ele>{h:.2f}</ele><time>{iso(t)}</time>'
        + (
            f"<extensions><gpxtpx:TrackPointExtension><gpxtpx:speed>{v:.3f}</gpxtpx:speed>"
            "</gpxtpx:TrackPointExtension></extensions>"
            if speed
            else ""
        )
        + "</trkpt>"
        for t, la, lo, h, v in rows
    )
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<gpx version="1.1" creator="test" xmlns="http://www.topografix.com/GPX/1/1" '
        'xmlns:gpxtpx="http://www.garmin.com/xmlschemas/TrackPointExtension/v2">'
        f"<trk><trkseg>\n{pts}\n</trkseg></trk></gpx>\n",
        encoding="utf-8",
    )
    return path


def write_tcx(path: Path, rows: Sequence[Row]) -> Path:
    pts = "\n".join(
        f"<Trackpoint><Time>{iso(t)}</Time><Position><LatitudeDegrees>{la:.8f}</LatitudeDegrees>"
        f"<LongitudeDegrees>{lo:.8f}</LongitudeDegrees></Position>"
        f"<AltitudeMeters>{h:.2f}</AltitudeMeters><Extensions><ns3:TPX><ns3:Speed>{v:.3f}"
        "</ns3:Speed></ns3:TPX></Extensions></Trackpoint>"
        for t, la, lo, h, v in rows
    )
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<TrainingCenterDatabase '
        'xmlns="http://www.garmin.com/xmlschemas/TrainingCenterDatabase/v2" '
        'xmlns:ns3="http://www.garmin.com/xmlschemas/ActivityExtension/v2"><Activities>'
        f'<Activity Sport="Other"><Lap><Track>\n{pts}\n</Track></Lap></Activity></Activities>'
        "</TrainingCenterDatabase>\n",
        encoding="utf-8",
    )
    return path


_CRC_TABLE = (
    0x0000, 0xCC01, 0xD801, 0x1400, 0xF001, 0x3C00, 0x2800, 0xE401,
    0xA001, 0x6C00, 0x7800, 0xB401, 0x5000, 0x9C01, 0x8801, 0x4400,
)  # fmt: skip


def fit_crc(data: bytes, crc: int = 0) -> int:
    for byte in data:
        tmp = _CRC_TABLE[crc & 0xF]
        crc = ((crc >> 4) & 0x0FFF) ^ tmp ^ _CRC_TABLE[byte & 0xF]
        tmp = _CRC_TABLE[crc & 0xF]
        crc = ((crc >> 4) & 0x0FFF) ^ tmp ^ _CRC_TABLE[(byte >> 4) & 0xF]
    return crc


FIT_EPOCH = 631_065_600  # 1989-12-31T00:00:00Z in Unix seconds


def write_fit(path: Path, rows: Sequence[Row]) -> Path:
    """record messages (global 20): timestamp, position_lat/long (semicircles),
    enhanced_altitude (m, scale 5, offset 500), enhanced_speed (m/s, scale 1000)."""
    fields = ((253, 4, 0x86), (0, 4, 0x85), (1, 4, 0x85), (78, 4, 0x86), (73, 4, 0x86))
    body = struct.pack("<BBBHB", 0x40, 0, 0, 20, len(fields))
    body += b"".join(struct.pack("<BBB", *f) for f in fields)
    for t, la, lo, h, v in rows:
        body += struct.pack(
            "<BIiiII",
            0x00,
            int(t) - FIT_EPOCH,
            round(la * 2**31 / 180.0),
            round(lo * 2**31 / 180.0),
            round((h + 500.0) * 5.0),
            round(v * 1000.0),
        )
    head = struct.pack("<BBHI4s", 14, 0x10, 2093, len(body), b".FIT")
    head += struct.pack("<H", fit_crc(head))
    data = head + body
    path.write_bytes(data + struct.pack("<H", fit_crc(data)))
    return path


def nmea(sentence: str) -> str:
    """``$<body>*hh`` with the XOR checksum of the body."""
    x = 0
    for ch in sentence:
        x ^= ord(ch)
    return f"${sentence}*{x:02X}"


def _dm(x: float, lat: bool) -> str:
    d = int(abs(x))
    m = (abs(x) - d) * 60
    hemi = ("N" if x >= 0 else "S") if lat else ("E" if x >= 0 else "W")
    return (f"{d:02d}{m:07.4f}" if lat else f"{d:03d}{m:07.4f}") + f",{hemi}"


def write_nmea(
    path: Path, rows: Sequence[Row], sep: float | None = 47.0, no_fix_first: int = 0
) -> Path:
    """RMC + GGA per row; the first ``no_fix_first`` epochs without a fix (status V, quality 0)."""
    out = []
    for k, (t, la, lo, h, v) in enumerate(rows):
        when = dt.datetime.fromtimestamp(t, tz=dt.UTC)
        tod = when.strftime("%H%M%S") + f".{when.microsecond // 10000:02d}"
        date = when.strftime("%d%m%y")
        fix = k >= no_fix_first
        out.append(
            nmea(
                f"GPRMC,{tod},{'A' if fix else 'V'},{_dm(la, True)},{_dm(lo, False)},"
                f"{v / (1852 / 3600):.2f},0.0,{date},,,{'A' if fix else 'N'}"
            )
        )
        out.append(
            nmea(
                f"GPGGA,{tod},{_dm(la, True)},{_dm(lo, False)},{1 if fix else 0},08,1.0,"
                f"{h - (sep or 0.0):.1f},M,{'' if sep is None else f'{sep:.1f}'},M,,"
            )
        )
    path.write_text("\n".join(out) + "\n", encoding="ascii")
    return path
