"""One reader per log format, each giving a :class:`~hev_ecms_ros.gnsslog.track.GnssTrack`.

* **GPX** 1.0/1.1 (gpxpy): every ``<trkpt>`` of every track and segment (segments in the order
  of their first time, a segment's points in file order), with its
  ``<time>`` (UTC; a point without one is skipped and counted, a file without any is refused),
  ``<ele>`` (orthometric: the GPX schema's "elevation", which receivers write above mean sea
  level), ``<speed>`` (GPX 1.0; also in a 1.1 file, where apps still write it) or a ``speed``
  extension (Garmin TrackPointExtension, OsmAnd), m/s, and ``<course>`` (degrees; the same) or
  a ``course`` (TrackPointExtension v2) or ``heading`` (OsmAnd) extension;
  ``<fix>none</fix>`` points and My Tracks' pause/resume markers (latitude 100 or 200,
  longitude 0) are skipped. GPX and TCX files are decoded as their byte
  order mark or XML declaration says (ISO-8859-1, UTF-16, ...).
* **NMEA 0183** (pynmea2): the sentences of one epoch (same UTC time) are merged: RMC (status,
  position, speed in knots, course, date), GGA (fix quality, position, altitude above mean sea
  level + geoid separation; a GNS sentence where an epoch has no GGA), ZDA (date), VTG (speed
  km/h, course; it carries no time and belongs to the epoch of the sentence before it). An
  epoch is a fix when its RMC status is A (and its mode not N, E dead reckoning, M or S) and
  its GGA quality is 1-5; otherwise it is skipped with the reason (cold start, dead reckoning,
  ...). A log with none of RMC, GGA and GNS is read from its GLL sentences (time of day and
  position: a fix when the status is A and the mode, NMEA 0183 2.3 on, is none or A, D, P, R,
  F; an undated log, its speeds from the positions). Sentences are found anywhere in a line (a
  logger's time stamp before them, u-blox UBX binary frames or NUL bytes between them are not
  NMEA); one whose checksum is wrong is skipped
  and counted, as is one cut short (no checksum in a log that has them, or too few fields
  without one) and an epoch with a corrupt field under a right checksum (a time of day, a date
  or a number that is none; a position, its minutes or a height out of range); other
  sentences (GSV, GSA, proprietary) are ignored. The date comes from RMC, else ZDA (a day is
  added when the time of day goes back by more than half a day; the epochs before the first
  date take it); a log without a date counts from 1970-01-01 (the import
  summary says so). A leap second (23:59:60) has no Unix time: skipped and counted. Heights are
  ellipsoidal (altitude + geoid separation, as sensor_msgs/NavSatFix wants) when every GGA gives
  the separation, otherwise the altitudes as logged (mean sea level).
* **FIT** (fitdecode): ``gps_metadata`` messages (the receiver's fixes at its own rate, e.g.
  10 Hz in an action camera's file) when the file has any with a position, else ``record``
  messages (a sport device's once-a-second summary): timestamp (+ ``timestamp_ms``), position
  (semicircles), ``enhanced_altitude``/``altitude`` (m), ``enhanced_speed``/``speed`` (m/s),
  ``heading`` (degrees). A timestamp below 0x10000000 is the device's system time (seconds since
  power-on, FIT SDK type date_time), mapped to UTC by the file's ``timestamp_correlation``.
  A damaged file (cut short by a device that lost power or crashed, a corrupt byte, a header
  whose data size its device never wrote) gives every complete message before the damage; the
  import summary says what was lost and where (:func:`read_fit`).
* **TCX** (ElementTree): ``Trackpoint`` with ``Time`` and ``Position``; ``AltitudeMeters``;
  the ``Speed`` of the ActivityExtension TPX (m/s).
* **CSV**: a header line, then one fix per line (comma, semicolon or tab separated, quoted
  values as the csv module reads them; in a ``;`` or tab separated file ``3,5`` is 3.5, a
  decimal-comma spreadsheet's number; ``#`` lines and blank lines skipped, but a ``#`` line
  that names a time, a latitude and a longitude column is the header when the line after it
  is none: OpenTracks' export, whose plain ``speed`` is in km/h). A row without a
  time or position (empty, ``nan``, ``null``: :data:`CSV_MISSING`) is no fix, skipped and
  counted; such an optional value is absent. Column names, case-insensitive
  (:data:`CSV_COLUMNS`), may carry a unit in brackets (``speed (km/h)`` is ``speed_kmh``,
  ``latitude [deg]`` is ``latitude``; a unit the reader does not take is refused); a role
  with several columns takes the name listed first. Rows in time order, or all newest first
  (an export's order: read from the last). With a ``date`` column (ISO 8601 YYYY-MM-DD) the
  time may be a time of day, hh:mm:ss[.f] or hhmmss[.f] UTC (without one such clock times
  are refused, not read as seconds: ``_refuse_undated_hhmmss``). A time (seconds
  since the Unix epoch or since the start, ``*_ms``/``unixtimemillis`` in milliseconds, or an
  ISO 8601 date-time), latitude and longitude (degrees), optionally altitude (m above mean sea
  level; ``ellipsoid_height_m`` for WGS-84 ellipsoidal heights), speed (unit from the name:
  ``_kmh``/``_kph`` km/h, ``_mph``, ``_knots``, ``_mps``/``_ms``, plain ``speed`` m/s) and course
  (degrees from north). Other columns are ignored.
"""

from __future__ import annotations

import datetime as dt
import itertools
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hev_ecms_ros.core.cycles.gaps import MISSING
from hev_ecms_ros.core.geodesy import HIGHEST_HEIGHT_M, LOWEST_HEIGHT_M
from hev_ecms_ros.gnsslog.track import (
    LAST_TIME_NS,
    STATUS_FIX,
    STATUS_GBAS_FIX,
    STATUS_SBAS_FIX,
    GnssTrack,
    HeightReference,
    TrackBuilder,
    iso_time,
)

KNOT = 1852.0 / 3600.0  # m/s
KMH = 1.0 / 3.6  # m/s
MPH = 1609.344 / 3600.0  # m/s
NS_PER_S = 1_000_000_000
FIT_EPOCH = dt.datetime(1989, 12, 31, tzinfo=dt.UTC)  # FIT SDK: date_time counts from here


def _ns(t: dt.datetime) -> int:
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.UTC)
    delta = t - dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
    return (delta.days * 86400 + delta.seconds) * NS_PER_S + delta.microseconds * 1000


utc_ns = _ns  # a datetime (naive: UTC) as ns since the Unix epoch


def csv_text(path: Path) -> str:
    """A CSV file's text: UTF-8, else Windows-1252 (what a spreadsheet in a western locale saves;
    the values the reader takes are ASCII either way, only other text differs); a file with NUL
    bytes or bytes neither encoding has is not a text file."""
    if not path.is_file():
        raise FileNotFoundError(f"log file not found: {path}")
    data = path.read_bytes()
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        where = f"{exc.reason} at byte {exc.start}"
    if b"\x00" not in data:
        try:
            return data.decode("cp1252")
        except UnicodeDecodeError:
            pass
    raise ValueError(f"{path}: not a text file ({where})")


# XML 1.0 (section 4.3.3, appendix F): a byte order mark, else the declaration's encoding, names
# the encoding; without either the file is UTF-8
_XML_BOMS = (
    (b"\xef\xbb\xbf", "utf-8-sig"),
    (b"\xff\xfe\x00\x00", "utf-32"),
    (b"\x00\x00\xfe\xff", "utf-32"),
    (b"\xff\xfe", "utf-16"),
    (b"\xfe\xff", "utf-16"),
)
_XML_ENCODING = re.compile(rb"""\s*<\?xml[^>]*?encoding\s*=\s*["']([A-Za-z0-9._-]+)["']""")


def xml_text(path: Path) -> str:
    """An XML file's text, decoded as its byte order mark or declaration says (GPX and TCX files
    of Windows tools are often ISO-8859-1 or UTF-16)."""
    import codecs

    if not path.is_file():
        raise FileNotFoundError(f"log file not found: {path}")
    data = path.read_bytes()
    encoding = next((codec for bom, codec in _XML_BOMS if data.startswith(bom)), None)
    if encoding is None:
        m = _XML_ENCODING.match(data[:1024])
        encoding = m.group(1).decode("ascii") if m else "utf-8"
        try:
            codecs.lookup(encoding)
        except LookupError:
            raise ValueError(
                f"{path}: line 1: the XML declaration names an unknown encoding {encoding!r}"
            ) from None
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"{path}: not {encoding} text as its XML declaration (or its absence) says "
            f"({exc.reason} at byte {exc.start})"
        ) from None


# --- GPX -----------------------------------------------------------------------------------------
# the decimals of a GPX point (wptType of https://www.topografix.com/GPX/1/1/gpx.xsd: the
# attributes lat and lon, the elements below; speed and course of GPX 1.0), as gpxpy reads them
GPX_POINTS = {"trkpt": "trackpoint", "rtept": "routepoint", "wpt": "waypoint"}
GPX_DECIMALS = (
    "ele",
    "magvar",
    "geoidheight",
    "hdop",
    "vdop",
    "pdop",
    "ageofdgpsdata",
    "speed",
    "course",
)
GPX_INTEGERS = ("sat", "dgpsid")  # xsd:nonNegativeInteger, dgpsStationType
GPX_UNITS = {
    "lat": "the latitude in decimal degrees",
    "lon": "the longitude in decimal degrees",
    "<ele>": "the altitude in m, a decimal",
}


def gpx_bad_number(text: str) -> str | None:
    """``trackpoint 3: <ele> 'abc' is not a number ...`` for the first point (trackpoints,
    routepoints and waypoints counted apart, in file order) whose lat, lon or a decimal element
    is not a number (gpxpy's error names the value, not the point); None when every one is a
    number or the XML is not well-formed."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return None
    count = dict.fromkeys(GPX_POINTS, 0)
    for e in root.iter():
        tag = str(e.tag).rsplit("}", 1)[-1]
        if tag not in GPX_POINTS:
            continue
        count[tag] += 1
        values = [(name, e.get(name, "")) for name in ("lat", "lon")]
        values += [
            (f"<{t}>", c.text or "")
            for c in e
            if (t := str(c.tag).rsplit("}", 1)[-1]) in GPX_DECIMALS + GPX_INTEGERS
        ]
        for name, value in values:
            if not value and name.startswith("<"):
                continue  # an empty element: no value, as gpxpy reads it (blanks are an error)
            try:
                (int if name.strip("<>") in GPX_INTEGERS else float)(value)
            except ValueError:
                unit = GPX_UNITS.get(
                    name, "an integer" if name.strip("<>") in GPX_INTEGERS else "a decimal"
                )
                return (
                    f"{GPX_POINTS[tag]} {count[tag]}: {name} {value.strip()!r} is not a number "
                    f"(GPX: {unit})"
                )
    return None


# Google's My Tracks (and OpenTracks' exports before its own format) marked a pause as a
# trackpoint at latitude 100, longitude 0 and a resume at latitude 200, longitude 0: not
# positions (OpenTracks' GPXTrackImporterTest, legacy_gpx_pause_resume.gpx, restores them to a
# segment break)
MY_TRACKS_MARKERS = ((100.0, 0.0), (200.0, 0.0))


# where each element of a track or route is in a GPX file (https://www.topografix.com/GPX/1/1/
# gpx.xsd: gpx > trk > trkseg > trkpt, gpx > rte > rtept); gpxpy reads nothing elsewhere
GPX_PARENTS = {"trk": "gpx", "trkseg": "trk", "trkpt": "trkseg", "rte": "gpx", "rtept": "rte"}


def gpx_misplaced(text: str) -> str | None:
    """``trackpoint 140: a <trkpt> inside a <trkpt> ...`` for the first track or route element
    (trackpoints and routepoints counted in file order, as the readers number them) that is not
    where GPX puts it: gpxpy leaves such an element out, with every point under it (a line
    swapped or a closing tag lost in an edit nests one point inside another); None when each is
    in its place or the XML is not well-formed."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError:
        return None

    def local(e: ET.Element) -> str:
        return str(e.tag).rsplit("}", 1)[-1]

    parent = {c: p for p in root.iter() for c in p}
    count = dict.fromkeys(GPX_PARENTS, 0)
    for e in root.iter():
        tag = local(e)
        if tag not in GPX_PARENTS:
            continue
        count[tag] += 1
        where = local(parent[e]) if e in parent else None
        if where != GPX_PARENTS[tag]:
            name = GPX_POINTS.get(tag, f"<{tag}>")
            return (
                f"{name} {count[tag]}: a <{tag}> "
                + (f"inside a <{where}>" if where else "as the root element")
                + f", not in a <{GPX_PARENTS[tag]}>: no GPX reader takes it or the points in it "
                "(GPX 1.1: gpx > trk > trkseg > trkpt, gpx > rte > rtept; a line swapped or a "
                "closing tag lost?)"
            )
    return None


def read_gpx(path: Path) -> GnssTrack:
    import gpxpy
    import gpxpy.gpx

    text = xml_text(path)
    try:
        gpx = gpxpy.parse(text)
    except gpxpy.gpx.GPXException as exc:
        bad = gpx_bad_number(text)  # gpxpy names the value, not the point
        raise ValueError(f"{path}: {bad or f'not a valid GPX file ({exc})'}") from None
    misplaced = gpx_misplaced(text)
    if misplaced:
        raise ValueError(f"{path}: {misplaced}")
    b = TrackBuilder(str(path), "gpx", "trackpoint")
    # the segments of every track, each point with its number in the file; GPX does not order
    # tracks in time (an export may list the newest first): segments go in the order of their
    # first time, the points of a segment as they are
    segments: list[list[tuple[int, Any]]] = []
    k = 0
    for track in gpx.tracks:
        for segment in track.segments:
            segments.append([(k + i, p) for i, p in enumerate(segment.points, start=1)])
            k += len(segment.points)
    _gpx_times_gpxpy_left_out(b, text, segments)
    plain = _gpx_speed_course_gpxpy_left_out(b, text, segments)
    segments.sort(key=gpx_segment_start)
    for number, p in (x for seg in segments for x in seg):
        if p.time is None:
            b.skip("no <time>", number)
            continue
        if (p.type_of_gpx_fix or "").lower() == "none":
            b.skip("<fix>none</fix>", number)
            continue
        if (float(p.latitude), float(p.longitude)) in MY_TRACKS_MARKERS:
            b.skip("pause/resume marker (My Tracks: latitude 100 or 200, longitude 0)", number)
            continue
        left_out = plain.get(number, GpxSpeedCourse())
        speed = next(
            (x for x in (p.speed, left_out.speed_mps) if x is not None),
            _extension_speed(p.extensions),
        )
        course = next(
            (x for x in (p.course, left_out.course_deg) if x is not None),
            _extension_course(p.extensions),
        )
        b.add(
            number,
            _ns(p.time),
            float(p.latitude),
            float(p.longitude),
            math.nan if p.elevation is None else float(p.elevation),
            math.nan if speed is None else float(speed),
            math.nan if course is None else float(course),
        )
    if k == 0:
        raise ValueError(
            f"{path}: trackpoint 0: no <trkpt> in the file (a route or waypoints "
            "only?); a drive needs a track"
        )
    return b.build("msl")


def _gpx_times_gpxpy_left_out(
    b: TrackBuilder, text: str, segments: list[list[tuple[int, Any]]]
) -> None:
    """gpxpy leaves a ``<time>`` it cannot parse out (None, as if there were none): such a time
    is read as ISO 8601 (``12:26:40,5Z``, ``12:26Z``: xsd:dateTime's forms), else it is one
    error naming the trackpoint."""
    if all(p.time is not None for seg in segments for _, p in seg):
        return
    points = _gpx_trkpts(b, text, segments)
    if points is None:
        return  # not the points gpxpy read: leave its reading as it is
    raw = [next((c.text for c in pt if _local(c) == "time"), None) for pt in points]
    for number, p in (x for seg in segments for x in seg):
        t = (raw[number - 1] or "").strip()
        if p.time is None and t:
            try:
                p.time = dt.datetime.fromisoformat(t)
            except ValueError:
                raise b.error(
                    number, f"<time> {t!r} is not an ISO 8601 date-time (xsd:dateTime)"
                ) from None


def _local(e: Any) -> str:
    """An XML element's name without its namespace."""
    return str(e.tag).rsplit("}", 1)[-1]


def _gpx_trkpts(
    b: TrackBuilder, text: str, segments: list[list[tuple[int, Any]]]
) -> list[Any] | None:
    """The ``<trkpt>`` elements of the file in file order (trackpoint k is element k - 1), or
    None when they are not the points gpxpy read; XML gpxpy took (it drops the default namespace
    first) that is not well-formed is one error naming its line."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ValueError(
            f"{b.source}: line {exc.position[0]}: not well-formed XML ({exc})"
        ) from None
    points = [
        pt
        for trk in root
        if _local(trk) == "trk"
        for seg in trk
        if _local(seg) == "trkseg"
        for pt in seg
        if _local(pt) == "trkpt"
    ]
    return points if len(points) == sum(len(seg) for seg in segments) else None


@dataclass(frozen=True)
class GpxSpeedCourse:
    """A trackpoint's ``<speed>`` (m/s) and ``<course>`` (degrees) elements; None: none."""

    speed_mps: float | None = None
    course_deg: float | None = None


_GPX_PLAIN_SPEED = re.compile(r"<(speed|course)[\s>]")


def _gpx_speed_course_gpxpy_left_out(
    b: TrackBuilder, text: str, segments: list[list[tuple[int, Any]]]
) -> dict[int, GpxSpeedCourse]:
    """GPX 1.1 has no ``<speed>`` or ``<course>`` in ``<trkpt>`` (GPX 1.0 had them, in m/s and
    degrees), but apps write them there in 1.1 files too, and gpxpy then leaves them out: they
    are read from the XML, trackpoint number -> values; a value that is not a number is one
    error naming the trackpoint."""
    if all(p.speed is not None for seg in segments for _, p in seg):
        return {}
    if _GPX_PLAIN_SPEED.search(text) is None:
        return {}  # none in the file (an unprefixed element of the GPX namespace)
    points = _gpx_trkpts(b, text, segments)
    if points is None:
        return {}
    out: dict[int, GpxSpeedCourse] = {}
    for number, pt in enumerate(points, start=1):
        values: dict[str, float] = {}
        for c in pt:
            name = _local(c)
            if name not in ("speed", "course") or not (c.text or "").strip():
                continue
            try:
                values[name] = float(c.text or "")
            except ValueError:
                raise b.error(
                    number, f"<{name}> {(c.text or '').strip()!r} is not a number (GPX: a decimal)"
                ) from None
        if values:
            out[number] = GpxSpeedCourse(values.get("speed"), values.get("course"))
    return out


def gpx_segment_start(segment: list[tuple[int, Any]]) -> int:
    """A segment's first time (ns; a segment without any time sorts last); ``segment``: its
    (number in the file, gpxpy point)."""
    return next((_ns(p.time) for _, p in segment if p.time is not None), 2**63 - 1)


def _extension_value(elements: list[Any], names: tuple[str, ...]) -> float | None:
    """The first extension element (at any depth) named one of ``names`` (case-insensitive,
    any namespace) that holds text, as a number (None: none, or not a number)."""
    for e in elements:
        for sub in e.iter():
            if _local(sub).lower() in names and sub.text:
                try:
                    return float(sub.text)
                except ValueError:
                    return None
    return None


def _extension_speed(elements: list[Any]) -> float | None:
    """A trackpoint's speed extension, m/s (Garmin TrackPointExtension, OsmAnd)."""
    return _extension_value(elements, ("speed",))


def _extension_course(elements: list[Any]) -> float | None:
    """A trackpoint's course extension, degrees (Garmin TrackPointExtension v2 ``course``,
    OsmAnd ``heading``)."""
    return _extension_value(elements, ("course", "heading"))


# --- NMEA 0183 ---------------------------------------------------------------------------------
# A sentence: ``$`` + talker (2 letters) + type (3) + its fields, up to ``*hh`` (the XOR checksum,
# hex) or the end of the line. Found anywhere in a line of bytes: what lies around a sentence (a
# logger's time stamp, a u-blox receiver's binary UBX frames, NUL padding) is not NMEA.
_SENTENCE = re.compile(
    rb"\$([A-Z]{2})([A-Z]{3}),([\x20-\x23\x25-\x29\x2B-\x7E]*)(\*[0-9A-Fa-f]{2})?"
)
# the fewest fields of each sentence the reader uses (NMEA 0183 2.0; later versions add more):
# RMC time .. date, GGA time .. geoid separation, VTG course .. km/h, ZDA time .. year
# (GNS, NMEA 4.x's fix data, in place of GGA: time .. geoid separation; GLL latitude .. status)
_NMEA_FIELDS = {"RMC": 9, "GGA": 11, "VTG": 7, "ZDA": 4, "GNS": 10, "GLL": 6}
# the field that holds the time of day (GLL writes it after the position)
_NMEA_TIME_FIELD = {"GLL": 4}
# GNS gives a mode letter per constellation; as GGA's fix quality (NMEA 0183 4.10): the best
# letter of the sentence counts (R RTK, F float RTK, P precise, D differential, A autonomous,
# E estimated = dead reckoning, M manual, S simulator, N no fix)
_GNS_QUALITY = {"R": "4", "F": "5", "P": "3", "D": "2", "A": "1", "E": "6", "M": "7", "S": "8"}
SECONDS_PER_DAY = 86_400
_LINE_BREAK = re.compile(rb"\r\n|\r|\n")  # NMEA 0183 ends a sentence with CR LF; loggers, either


class _Epoch:
    __slots__ = ("gga", "gga_line", "gll", "line", "rmc", "tod", "vtg", "zda")

    def __init__(self, tod: str, line: int) -> None:
        self.tod = tod
        self.line = line
        self.rmc: Any = None
        self.gga: Any = None
        self.gga_line = 0
        self.gll: Any = None
        self.vtg: Any = None
        self.zda: Any = None


def _checksum_ok(sentence: str) -> bool | None:
    """True/False when the sentence carries a checksum, None when it has none."""
    star = sentence.rfind("*")
    if star < 0:
        return None
    want = sentence[star + 1 : star + 3]
    got = 0
    for ch in sentence[1:star]:
        got ^= ord(ch)
    return want.upper() == f"{got:02X}"


def _nmea_sentences(path: Path) -> list[tuple[int, str, str]]:
    """(line, type, sentence) of every RMC, GGA, VTG, ZDA, GNS and GLL sentence of the file, in
    order."""
    if not path.is_file():
        raise FileNotFoundError(f"log file not found: {path}")
    out: list[tuple[int, str, str]] = []
    for number, raw in enumerate(_LINE_BREAK.split(path.read_bytes()), start=1):
        for m in _SENTENCE.finditer(raw):
            kind = m.group(2).decode("ascii")
            if kind in _NMEA_FIELDS:
                out.append((number, kind, m.group(0).decode("ascii")))
    return out


def read_nmea(path: Path) -> GnssTrack:
    import pynmea2

    found = _nmea_sentences(path)
    # GLL (position and time of day) is read in a log that has no RMC, GGA or GNS (a receiver
    # set to send GLL alone); beside those it adds nothing they do not give
    if any(kind in ("RMC", "GGA", "GNS") for _, kind, _ in found):
        found = [f for f in found if f[1] != "GLL"]
    b = TrackBuilder(str(path), "nmea")
    # a log whose receiver writes checksums: a sentence without one is a line cut short (a power
    # cut, a full card); a log without any checksum is read as it is
    checksummed = any("*" in s for _, _, s in found)
    epochs: list[_Epoch] = []
    current: _Epoch | None = None
    for number, kind, s in found:
        ok = _checksum_ok(s)
        if ok is False:
            b.skip("bad checksum", number)
            continue
        if ok is None and checksummed:
            b.skip("sentence cut short (no checksum)", number)
            continue
        n_fields = s.split("*", 1)[0].count(",")
        if n_fields < _NMEA_FIELDS[kind]:
            if kind == "GLL":  # NMEA 0183 1.x: position only, no time or status
                b.skip("GLL without time (NMEA 0183 1.x)", number)
                continue
            if ok is None:
                b.skip("sentence cut short (too few fields)", number)
                continue
            raise b.error(
                number,
                f"{kind} sentence with {n_fields} fields; NMEA 0183 gives it at least "
                f"{_NMEA_FIELDS[kind]}",
            )
        try:
            msg = pynmea2.parse(s, check=False)
        except (pynmea2.ParseError, ValueError):
            # a field the receiver wrote wrong (its checksum right): the sentence is skipped
            # and counted, the rest of the log read
            b.skip(f"malformed {kind} sentence", number)
            continue
        if kind == "VTG":
            if current is not None:
                current.vtg = msg
            continue
        tod = msg.data[_NMEA_TIME_FIELD.get(kind, 0)]
        if not tod:
            b.skip(f"{kind} without time", number)
            continue
        # one epoch: the same time, however many decimals each sentence writes it with
        if current is None or not _same_time(current.tod, tod):
            current = _Epoch(tod, number)
            epochs.append(current)
        if kind == "RMC":
            current.rmc = msg
        elif kind == "GNS":
            if current.gga is None:  # a GGA of the epoch is read before its GNS
                current.gga, current.gga_line = _gns_as_gga(msg), number
        elif kind == "ZDA":
            current.zda = msg
        elif kind == "GLL":
            current.gll = msg
        else:
            current.gga, current.gga_line = msg, number
    if not found:
        raise ValueError(f"{path}: line 1: no NMEA 0183 RMC, GGA, GLL or VTG sentence in the file")
    epochs, tods, dates = _nmea_times(b, epochs)
    # the epochs before the first dated RMC or ZDA (a log that starts mid-epoch, or before the
    # receiver had a date) take its date, a day earlier for each midnight passed between them
    first = next((i for i, d in enumerate(dates) if d is not None), None)
    date = dt.date(1970, 1, 1)
    if first is not None:
        midnights = sum(_midnight(tods[i - 1], tods[i]) for i in range(1, first + 1))
        date = (dates[first] or date) - dt.timedelta(days=midnights)
    last_tod: int | None = None
    day_offset = 0
    ellipsoidal = True
    seps: list[float] = []
    for e, tod, new_date in zip(epochs, tods, dates, strict=True):
        frac = float("0." + e.tod.split(".")[1]) if "." in e.tod else 0.0
        if new_date is not None:
            if new_date != date:
                day_offset = 0
            date = new_date
        elif last_tod is not None and _midnight(last_tod, tod):
            day_offset += 1
        last_tod = tod
        if e.rmc is None and e.gga is None and e.gll is None:
            continue  # a ZDA alone: the date, no fix
        if tod == SECONDS_PER_DAY:
            # 23:59:60, a leap second (UTC): Unix time, and so a ROS stamp, has no such second
            b.skip("leap second 23:59:60 (no Unix time)", e.line)
            continue
        days = (date - dt.date(1970, 1, 1)).days + day_offset
        ns = (days * SECONDS_PER_DAY + tod) * NS_PER_S + round(frac * NS_PER_S)
        reason = _nmea_no_fix(e)
        if reason is not None:
            b.skip(reason, e.line)
            continue
        try:
            fields = _nmea_fields(e)
        except ValueError:
            b.skip("malformed field (position, speed, course, height)", e.line)
            continue
        if fields is None:
            b.skip("no position", e.line)
            continue
        lat, lon, height, alt, sep, speed, course, status = fields
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            # over 90 / 180 degrees: a field the receiver wrote wrong under a right checksum,
            # skipped as a number that is none is
            b.skip("position out of range (a corrupt field)", e.line)
            continue
        if not (math.isnan(height) or LOWEST_HEIGHT_M <= height <= HIGHEST_HEIGHT_M):
            b.skip("height out of range (a corrupt field)", e.line)  # TrackBuilder's bound
            continue
        if alt is not None:
            if sep is not None:
                seps.append(sep)
            else:
                ellipsoidal = False
        b.add(e.line, ns, lat, lon, height, speed, course, status)
    if ellipsoidal and seps:
        return b.build("ellipsoid")
    track = b.build("msl")
    # some GGA lack the geoid separation: every height as logged (above mean sea level)
    return _heights_as_logged(track, epochs) if seps else track


def _gns_as_gga(msg: Any) -> Any:
    """A GNS sentence as the GGA it stands for (the same position, altitude, separation; its
    best mode letter as the fix quality)."""
    import pynmea2

    d = msg.data
    q = next((_GNS_QUALITY[c] for c in _GNS_QUALITY if c in d[5]), "0")
    fields = [d[0], d[1], d[2], d[3], d[4], q, d[6], d[7], d[8], "M", d[9], "M", "", ""]
    return pynmea2.GGA(msg.talker, "GGA", fields)


def _same_time(a: str, b: str) -> bool:
    """Whether two NMEA times of day are the same instant (``123456.00`` and ``123456.000``)."""
    try:
        return float(a) == float(b)
    except ValueError:
        return a == b


def _midnight(before: int, after: int) -> bool:
    """Whether the time of day going from ``before`` to ``after`` (s) passed midnight: it goes
    back by more than half a day (a receiver whose clock steps back by less, e.g. after a reset,
    stays on its day; its fixes are not after the previous ones and are skipped)."""
    return before - after > SECONDS_PER_DAY // 2


def _nmea_times(
    b: TrackBuilder, epochs: list[_Epoch]
) -> tuple[list[_Epoch], list[int], list[dt.date | None]]:
    """The epochs whose time (and date, where they give one) can be read, each one's time of
    day (whole seconds; 86400 for a leap second 23:59:60) and its RMC or ZDA date (None where
    it has none). An epoch whose time of day is not hhmmss[.ss] or whose date is not a date
    (a receiver's corrupt field, its checksum right) is skipped and counted."""
    kept: list[_Epoch] = []
    tods: list[int] = []
    dates: list[dt.date | None] = []
    for e in epochs:
        hms, _, frac = e.tod.partition(".")
        h, m, sec = (int(hms[i : i + 2]) for i in (0, 2, 4)) if _HHMMSS.match(hms) else (-1,) * 3
        leap = (h, m, sec) == (23, 59, 60)
        if not (leap or (0 <= h < 24 and 0 <= m < 60 and 0 <= sec < 60)) or not (
            frac.isdigit() or not frac
        ):
            b.skip("time of day not hhmmss[.ss]", e.line)
            continue
        date: dt.date | None = None
        try:
            if e.rmc is not None and e.rmc.data[8]:
                date = dt.datetime.strptime(e.rmc.data[8], "%d%m%y").date()
            elif e.zda is not None and all(e.zda.data[1:4]):
                date = dt.date(*(int(x) for x in reversed(e.zda.data[1:4])))
        except ValueError:
            b.skip("date not ddmmyy (RMC) or dd,mm,yyyy (ZDA)", e.line)
            continue
        kept.append(e)
        tods.append(h * 3600 + m * 60 + sec)
        dates.append(date)
    return kept, tods, dates


_HHMMSS = re.compile(r"^[0-9]{6}$")


def _heights_as_logged(track: GnssTrack, epochs: list[_Epoch]) -> GnssTrack:
    """The track with each height the GGA altitude as logged (no geoid separation added)."""
    import dataclasses

    import numpy as np

    alt = {e.line: float(e.gga.data[8]) for e in epochs if e.gga is not None and e.gga.data[8]}
    h = np.array([alt.get(int(ln), math.nan) for ln in track.line], dtype=np.float64)
    return dataclasses.replace(track, height_m=h)


def _nmea_fields(
    e: _Epoch,
) -> tuple[float, float, float, float | None, float | None, float, float, int] | None:
    """lat, lon, height, GGA altitude, geoid separation, speed, course, status of an epoch
    (None without a position); ValueError when a field is not a number."""
    src = e.gga if e.gga is not None and e.gga.lat else (e.rmc if e.rmc is not None else e.gll)
    if src is None or not src.lat or not src.lon:
        return None
    for text, degrees in ((src.lat, 2), (src.lon, 3)):  # ddmm.mm, dddmm.mm
        if not 0.0 <= float(text[degrees:] or "nan") < 60.0:
            raise ValueError(f"{text!r}: minutes not in [0, 60)")
    lat, lon = float(src.latitude), float(src.longitude)
    status = STATUS_FIX
    height = math.nan
    alt = sep = None
    if e.gga is not None:
        q = int(e.gga.data[5] or 0)
        status = STATUS_SBAS_FIX if q == 2 else (STATUS_GBAS_FIX if q in (4, 5) else STATUS_FIX)
        if e.gga.data[8]:
            alt = float(e.gga.data[8])
            sep = float(e.gga.data[10]) if e.gga.data[10] else None
            height = alt + (sep or 0.0)
    speed = course = math.nan
    if e.rmc is not None and e.rmc.data[6]:
        speed = float(e.rmc.data[6]) * KNOT
        course = float(e.rmc.data[7]) if e.rmc.data[7] else math.nan
    elif e.vtg is not None and e.vtg.data[6]:
        speed = float(e.vtg.data[6]) * KMH
        course = float(e.vtg.data[0]) if e.vtg.data[0] else math.nan
    return lat, lon, height, alt, sep, speed, course, status


def _nmea_no_fix(e: _Epoch) -> str | None:
    """Why the epoch is no fix, or None."""
    if e.rmc is None and e.gga is None:
        if e.gll is None:
            return "no RMC, GGA or GLL"
        # an epoch of GLL alone: its status (A valid, V not) and, from NMEA 0183 2.3 on, its mode
        # (A autonomous, D differential; 4.x adds P precise, R RTK, F float RTK; E dead
        # reckoning, M manual, S simulator, N no fix)
        if e.gll.data[5] != "A":
            return f"no fix (GLL status {e.gll.data[5] or 'empty'})"
        mode = e.gll.data[6] if len(e.gll.data) > 6 else ""
        if mode == "N":
            return "no fix (GLL mode N)"
        if mode == "E":
            return "dead reckoning (GLL mode E)"
        if mode not in ("", "A", "D", "P", "R", "F"):
            return f"not a measured fix (GLL mode {mode})"
        return None
    if e.rmc is not None:
        if e.rmc.data[1] != "A":
            return f"no fix (RMC status {e.rmc.data[1] or 'empty'})"
        mode = e.rmc.data[11] if len(e.rmc.data) > 11 else ""
        if mode == "N":
            return "no fix (RMC mode N)"
        if mode == "E":
            return "dead reckoning (RMC mode E)"
        if mode in ("M", "S"):
            return f"not a measured fix (RMC mode {mode})"
    if e.gga is not None:
        q = e.gga.data[5]
        if q in ("", "0"):
            return "no fix (GGA quality 0)"
        if q == "6":
            return "dead reckoning (GGA quality 6)"
        if q not in ("1", "2", "3", "4", "5"):
            return f"not a measured fix (GGA quality {q})"
    return None


# --- FIT -----------------------------------------------------------------------------------------
SEMICIRCLE_DEG = 180.0 / 2**31
# FIT SDK profile, type date_time: a value below 0x10000000 is not a date but the device's system
# time (seconds since it powered on); a timestamp_correlation message maps system time to UTC.
FIT_SYSTEM_TIME_MAX = 0x10000000


# the fields a fix is read from (a timestamp is a datetime or, in system time, a number)
FIT_FIX_FIELDS = (
    "position_lat",
    "position_long",
    "enhanced_altitude",
    "altitude",
    "enhanced_speed",
    "speed",
    "heading",
)


@dataclass(frozen=True)
class _FitFix:
    message: int  # the data message's number in the file (1-based)
    time: dt.datetime | float  # UTC, or system time in seconds (FIT_SYSTEM_TIME_MAX above)
    lat: float
    lon: float
    height: float
    speed: float
    course: float


def _fit_time(t: Any, ms: Any) -> dt.datetime | float | None:
    """A FIT timestamp (+ its millisecond field) as UTC or as system seconds; None if absent."""
    extra = 0.0 if ms is None else float(ms) / 1000.0
    if isinstance(t, dt.datetime):
        return t + dt.timedelta(seconds=extra)
    if isinstance(t, int | float):
        return float(t) + extra
    return None


@dataclass(frozen=True)
class _FitDecoded:
    """What fitdecode decodes of a file, up to the first byte it cannot decode."""

    frames: list[Any]  # header, definition, data and CRC frames in file order
    end: int  # the byte after the last decoded frame
    error: str  # why decoding stopped at ``end`` ("" when the whole file decoded)
    eof: bool = False  # it stopped because the file ends (cut short)


def _fit_decode(data: bytes) -> _FitDecoded:
    """Every frame fitdecode decodes, in order, until the data end or it fails. It fails on a
    file cut short (its read past the end), on bytes that are no FIT structure (a message type
    never defined, a bad field size) and, on some corrupt bytes, with its own TypeError or
    AssertionError: any exception out of its iterator is the end of what can be read. The
    CRCs are computed but not enforced (CrcCheck.READONLY): the caller reports a mismatch."""
    import warnings

    import fitdecode

    frames: list[Any] = []
    end = 0
    with warnings.catch_warnings():
        # fitdecode warns of developer fields without a definition; they carry no fix data
        warnings.simplefilter("ignore", UserWarning)
        reader = fitdecode.FitReader(
            data, check_crc=fitdecode.CrcCheck.READONLY, keep_raw_chunks=True
        )
        it = iter(reader)
        while True:
            try:
                frame = next(it)
            except StopIteration:
                return _FitDecoded(frames, end, "")
            except Exception as exc:  # fitdecode's failure on damaged data, whatever its kind
                reason = str(exc).replace("\n", " ") or type(exc).__name__
                if isinstance(exc, fitdecode.FitEOFError):
                    return _FitDecoded(frames, end, "the file ends", eof=True)
                if isinstance(exc, fitdecode.FitParseError):
                    reason = reason.split(": ", 1)[-1]
                elif not isinstance(exc, fitdecode.FitError):
                    reason = f"undecodable ({type(exc).__name__}: {reason})"
                return _FitDecoded(frames, end, reason)
            frames.append(frame)
            end = frame.chunk.offset + len(frame.chunk.bytes)


def _fit_sized(data: bytes) -> tuple[bytes, str]:
    """A file whose header gives a data size of 0 with data after it, as a device leaves a file
    it never closed (it writes the size at the end; Garmin Edge 1000 files with size and
    header CRC 0: github.com/polyvertex/fitdecode/issues/27), with the size of the data up to
    its end (its last 2 bytes taken as the file CRC when they are the CRC of what precedes
    them), and the sentence saying so; any other file as it is and ""."""
    from fitdecode.utils import compute_crc

    if len(data) < 12 or data[8:12] != b".FIT" or int.from_bytes(data[4:8], "little") != 0:
        return data, ""
    size = data[0]
    if len(data) <= size + 2 or size < 12:
        return data, ""
    has_crc = compute_crc(data, end=len(data) - 2) == int.from_bytes(data[-2:], "little")
    body = len(data) - size - (2 if has_crc else 0)
    header = data[:4] + body.to_bytes(4, "little") + data[8:12]
    header += bytes(size - 12)  # a header CRC of 0: none (FIT protocol); it covered size 0
    return header + data[size:], (
        f"its header gives a data size of 0 (a file its device never closed: the size is "
        f"written at the end), read as the {body} bytes up to the file's end"
        + (" and its CRC" if has_crc else "")
    )


def _fit_damage(d: _FitDecoded, size: int, messages: int) -> str:
    """One sentence on what of a FIT file could not be read or checked ("" for a sound one):
    where decoding stopped and why, what its header announced, a CRC that does not match."""
    import fitdecode

    headers = [f for f in d.frames if isinstance(f, fitdecode.FitHeader)]
    crcs = [f for f in d.frames if isinstance(f, fitdecode.FitCRC)]
    said: list[str] = []
    if d.error:
        last = d.frames[-1]
        h = headers[-1]
        data_end = h.chunk.offset + h.header_size + h.body_size  # where its CRC begins
        if isinstance(last, fitdecode.FitCRC) and d.error.startswith("not a FIT file"):
            where = "after the file's CRC: not another FIT file"
        elif d.eof and d.end == data_end:
            where = "the file ends " + (
                f"{size - d.end} byte(s) into its 2-byte CRC" if size > d.end else "before its CRC"
            )
        elif d.eof and size > d.end:
            where = f"the file ends {size - d.end} byte(s) into the next message"
        elif d.eof:
            where = "the file ends there"
        else:
            where = d.error
        said.append(
            f"decoded up to byte {d.end} of {size} ({where}); {messages} complete data "
            "message(s) before it read"
            + (f", the {size - d.end} byte(s) from there lost" if size > d.end else "")
        )
        if not isinstance(last, fitdecode.FitCRC) and data_end > d.end:
            said.append(
                f"the file is cut short: its header announces {data_end + 2} bytes (a device "
                "that lost power or crashed mid-activity leaves such a file)"
            )
        if not isinstance(last, fitdecode.FitCRC):
            said.append("no CRC to check the data read against")
    for h in headers:
        if h.crc_matched is False:
            said.append(
                f"the header at byte {h.chunk.offset} does not match its CRC (its data size may "
                "be wrong)"
            )
    for c in crcs:
        if not c.matched:
            said.append(
                f"the CRC at byte {c.chunk.offset} (0x{c.crc:04X}) does not match the data "
                "before it: a byte of it is corrupt, which one a CRC cannot tell; its messages "
                "are imported as decoded and held to the import's rules (a time or position out "
                "of range, a logged speed above the vehicle's top speed: skipped and counted; a "
                "position jump: listed), which miss a corrupt value within them"
            )
    return "; ".join(said)


def read_fit(path: Path) -> GnssTrack:
    """Fixes from ``gps_metadata`` messages (the receiver's own fixes at its rate, as action
    cameras write them) when the file has any with a position, else from ``record`` messages
    (the once-a-second summary of sport devices). System times are mapped to UTC by the file's
    ``timestamp_correlation`` message.

    A damaged file (cut short by a device that lost power, a corrupt byte: fitdecode stops
    where it cannot decode, or a CRC does not match) gives the fixes of every complete message
    before the damage, and :attr:`GnssTrack.damage` says what was lost and where; its fixes
    whose time or position is out of range (no CRC vouches for them) are skipped and counted,
    not refused. A file without a complete data message is refused naming the byte."""
    import fitdecode

    if not path.is_file():
        raise FileNotFoundError(f"log file not found: {path}")
    data, unsized = _fit_sized(path.read_bytes())
    decoded = _fit_decode(data)
    b = TrackBuilder(str(path), "fit", "message")
    fixes: dict[str, list[_FitFix]] = {"gps_metadata": [], "record": []}
    skipped: dict[str, list[tuple[str, int]]] = {"gps_metadata": [], "record": []}
    system_to_utc: dt.datetime | None = None  # the UTC time of system time 0
    k = 0
    for frame in decoded.frames:
        if not isinstance(frame, fitdecode.FitDataMessage):
            continue
        k += 1
        f = {fd.name: fd.value for fd in frame.fields}
        if frame.name == "timestamp_correlation" and system_to_utc is None:
            utc = _fit_time(f.get("timestamp"), f.get("timestamp_ms"))
            sys_t = _fit_time(f.get("system_timestamp"), f.get("system_timestamp_ms"))
            if isinstance(utc, dt.datetime) and isinstance(sys_t, float):
                system_to_utc = utc - dt.timedelta(seconds=sys_t)
            continue
        if frame.name not in fixes:
            continue
        if any(
            not isinstance(f.get(name), int | float | type(None))
            for name in (*FIT_FIX_FIELDS, "timestamp_ms")
        ):
            # e.g. a corrupt definition's field size: fitdecode then decodes a tuple of numbers
            skipped[frame.name].append(("a fix field that is not one number", k))
            continue
        t = _fit_time(f.get("timestamp"), f.get("timestamp_ms"))
        lat, lon = f.get("position_lat"), f.get("position_long")
        if t is None:
            skipped[frame.name].append(("no timestamp", k))
            continue
        if lat is None or lon is None:
            skipped[frame.name].append(("no position", k))
            continue
        h = f.get("enhanced_altitude", f.get("altitude"))
        v = f.get("enhanced_speed", f.get("speed"))
        c = f.get("heading")
        fixes[frame.name].append(
            _FitFix(
                k,
                t,
                float(lat) * SEMICIRCLE_DEG,
                float(lon) * SEMICIRCLE_DEG,
                math.nan if h is None else float(h),
                math.nan if v is None else float(v),
                math.nan if c is None else float(c) % 360.0,
            )
        )
    if k == 0:
        raise ValueError(
            f"{path}: message 1: not a valid FIT file (at byte {decoded.end}: "
            f"{decoded.error or 'the data end'}): no "
            "complete data message (FIT protocol: a 12- or 14-byte header, definition and data "
            "messages, a 2-byte CRC)"
        )
    b.damage = "; ".join(x for x in (unsized, _fit_damage(decoded, len(data), k)) if x)
    kind = "gps_metadata" if fixes["gps_metadata"] else "record"
    for reason, at in skipped[kind]:
        b.skip(reason, at)
    placed: list[tuple[dt.datetime, _FitFix]] = []
    for x in fixes[kind]:
        if isinstance(x.time, dt.datetime):
            when = x.time
        elif x.time >= FIT_SYSTEM_TIME_MAX:  # a date_time read as a number: seconds since 1989
            when = FIT_EPOCH + dt.timedelta(seconds=x.time)
        elif system_to_utc is not None:
            when = system_to_utc + dt.timedelta(seconds=x.time)
        else:
            b.skip("system time without a timestamp_correlation message", x.message)
            continue
        if b.damage and not _fit_in_range(when, x):
            b.skip("time or position out of range in a damaged file (a corrupt message)", x.message)
            continue
        placed.append((when, x))
    lone = _time_outliers([w for w, _ in placed]) if b.damage else set()
    for i, (when, x) in enumerate(placed):
        if i in lone:
            b.skip(
                "time out of order with both neighbours in a damaged file (a corrupt time)",
                x.message,
            )
            continue
        b.add(x.message, _ns(when), x.lat, x.lon, x.height, x.speed, x.course)
    if b.damage and b.rows:
        b.damage += f"; the last fix read: {iso_time(b.rows[-1][0])}, message {b.rows[-1][-1]}"
    return b.build("msl")


def _time_outliers(times: list[dt.datetime]) -> set[int]:
    """The fixes whose time breaks the order of neighbours that are in order themselves: the
    time of one corrupt message (a flipped byte moves it by up to 2^32 s). Kept, a time ahead
    of the next fixes would make them all "not after the previous fix" (skipped), one behind
    would split the drive; the first fix counts as one when it is not before the next two."""
    out: set[int] = set()
    for i in range(1, len(times) - 1):
        a, x, c = times[i - 1], times[i], times[i + 1]
        if a < c and not a <= x <= c:  # a time equal to a neighbour's: TrackBuilder's rule
            out.add(i)
    if len(times) >= 3 and times[1] < times[2] < times[0]:
        out.add(0)
    return out


def _fit_in_range(when: dt.datetime, x: _FitFix) -> bool:
    """A fix TrackBuilder would take: latitude, longitude, time in what a bag holds, height in
    what a receiver reports, finite."""
    ns = _ns(when)
    return (
        -90.0 <= x.lat <= 90.0
        and -180.0 <= x.lon <= 180.0
        and 0 <= ns <= LAST_TIME_NS
        and not (math.isinf(x.height) or math.isinf(x.speed) or x.speed < 0)
        and not (x.height < LOWEST_HEIGHT_M or x.height > HIGHEST_HEIGHT_M)
    )


# --- TCX -----------------------------------------------------------------------------------------
def read_tcx(path: Path) -> GnssTrack:
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(xml_text(path))
    except ET.ParseError as exc:
        line = exc.position[0]
        raise ValueError(f"{path}: line {line}: not well-formed XML ({exc})") from None
    b = TrackBuilder(str(path), "tcx", "trackpoint")

    def child(e: ET.Element, name: str) -> ET.Element | None:
        for c in e:
            if str(c.tag).rsplit("}", 1)[-1] == name:
                return c
        return None

    def number(e: ET.Element | None, k: int, what: str) -> float:
        if e is None or e.text is None:
            return math.nan
        try:
            return float(e.text)
        except ValueError:
            raise b.error(k, f"{what} {e.text!r} is not a number") from None

    if child(root, "Courses") is not None and child(root, "Activities") is None:
        # a course is planned: its times (where it has any) are a planner's, not a drive's
        b.planned = (
            "a TCX course (<Courses>, no <Activities>): a planned route, its times generated, "
            "not a drive: use it as --route FILE"
        )
    k = 0
    for tp in root.iter():
        if str(tp.tag).rsplit("}", 1)[-1] != "Trackpoint":
            continue
        k += 1
        t, pos = child(tp, "Time"), child(tp, "Position")
        if t is None or not t.text:
            b.skip("no Time", k)
            continue
        if pos is None:
            b.skip("no Position", k)
            continue
        try:
            when = dt.datetime.fromisoformat(t.text.strip())
        except ValueError:
            raise b.error(k, f"Time {t.text!r} is not an ISO 8601 date-time") from None
        speed = math.nan
        for e in tp.iter():
            if str(e.tag).rsplit("}", 1)[-1] == "Speed":
                speed = number(e, k, "Speed")
        b.add(
            k,
            _ns(when),
            number(child(pos, "LatitudeDegrees"), k, "LatitudeDegrees"),
            number(child(pos, "LongitudeDegrees"), k, "LongitudeDegrees"),
            number(child(tp, "AltitudeMeters"), k, "AltitudeMeters"),
            speed,
        )
    if k == 0:
        raise ValueError(f"{path}: trackpoint 0: no <Trackpoint> in the file")
    return b.build("msl")


# --- CSV -----------------------------------------------------------------------------------------
# role -> {column name: factor to SI (s, deg, m, m/s)}
CSV_COLUMNS: dict[str, dict[str, float]] = {
    "time": {
        "time_s": 1.0,
        "time": 1.0,
        "time_seconds": 1.0,
        "timestamp": 1.0,
        "utc": 1.0,
        "unix_time_s": 1.0,
        "time_ms": 1e-3,
        "unixtimemillis": 1e-3,
        "timestamp_ms": 1e-3,
        "utc_ms": 1e-3,  # Telemetry Overlay's custom CSV: utc (ms)
        "utc_t": 1.0,  # GPSBabel's unicsv: utc_d (YYYY/MM/DD) + utc_t (hh:mm:ss[.f])
    },
    # a date beside a time of day (``date,time``: 2020-09-13 + 12:26:40 or 122640)
    "date": {"date": 1.0, "utc_date": 1.0, "gps_date": 1.0, "utc_d": 1.0},
    "lat": {
        "lat": 1.0,
        "latitude": 1.0,
        "lat_deg": 1.0,
        "latitudedegrees": 1.0,
        "latitude n/s": 1.0,  # Columbus V-900: 31.765973N
    },
    # the hemisphere of a latitude or longitude in a column of its own (N/S, E/W), as iBlue /
    # Holux loggers and NMEA-derived exports write it beside an unsigned value
    "lat_hemisphere": {"n/s": 1.0, "ns": 1.0, "lat_hemisphere": 1.0},
    "lon_hemisphere": {"e/w": 1.0, "ew": 1.0, "lon_hemisphere": 1.0},
    "lon": {
        "longitude e/w": 1.0,
        "lon": 1.0,
        "lng": 1.0,
        "long": 1.0,
        "longitude": 1.0,
        "lon_deg": 1.0,
        "longitudedegrees": 1.0,
    },
    "height": {
        "altitude_m": 1.0,
        "altitude": 1.0,
        "alt": 1.0,
        "alt_m": 1.0,
        "elevation": 1.0,
        "elevation_m": 1.0,
        "ele": 1.0,
        "altitudemeters": 1.0,
    },
    # the fix kind of a row (MTK loggers' exports: No fix, SPS, DGPS, ...; CSV_FIX_KINDS)
    "valid": {"valid": 1.0},
    "ellipsoid_height": {"ellipsoid_height_m": 1.0, "height_above_ellipsoid_m": 1.0},
    # a height that says no reference (iBlue / MTK, Columbus V-900 loggers' HEIGHT, in m)
    "other_height": {"height": 1.0, "height_m": 1.0},
    "speed": {
        "speed": 1.0,
        "speed_mps": 1.0,
        "speed_ms": 1.0,
        "speed_m_s": 1.0,
        "speedmps": 1.0,
        "speed_kmh": KMH,
        "speed_kph": KMH,
        "speed_mph": MPH,
        "speed_knots": KNOT,
        "speed_kn": KNOT,
    },
    "course": {
        "course": 1.0,
        "course_deg": 1.0,
        "bearing": 1.0,
        "bearing_deg": 1.0,
        "bearingdegrees": 1.0,
        "heading_deg": 1.0,
    },
}


# a unit in a header, ``speed (km/h)`` or ``Alt [m]``: the name then reads as ``speed_kmh``,
# ``alt_m``; a role's own unit (:data:`CSV_SI_UNIT`) may also be left off (``latitude (deg)``)
_CSV_UNIT = re.compile(r"^(.*?)\s*[\(\[]\s*([^\)\]]*?)\s*[\)\]]$")
CSV_UNITS = {
    "s": "s",
    "sec": "s",
    "ms": "ms",
    "m": "m",
    "deg": "deg",
    "°": "deg",
    "degrees": "deg",
    "km/h": "kmh",
    "km/hr": "kmh",  # GPSBabel's CSV headers: speed(km/hr)
    "kmh": "kmh",
    "kph": "kph",
    "m/s": "mps",
    "mps": "mps",
    "mph": "mph",
    "kn": "knots",
    "kt": "knots",
    "knots": "knots",
}
CSV_SI_UNIT = {
    "time": "s",
    "date": "",
    "lat": "deg",
    "lon": "deg",
    "lat_hemisphere": "",
    "lon_hemisphere": "",
    "height": "m",
    "ellipsoid_height": "m",
    "other_height": "m",
    "valid": "",
    "speed": "mps",
    "course": "deg",
}
# a ``valid`` column's values: a fix (True) or none (False: skipped and counted, as the NMEA
# reader skips no fix, dead reckoning, manual input and simulation)
CSV_FIX_KINDS = {
    "sps": True,
    "dgps": True,
    "pps": True,
    "rtk": True,
    "frtk": True,
    "float rtk": True,
    "unknown": True,  # the logger did not record it (iBlue 747): read as a file without it
    "no fix": False,
    "estimated (dead reckoning)": False,
    "estimated": False,
    "manual input": False,
    "simulator": False,
}
# a missing value of a row (what spreadsheets and pandas write for one)
CSV_MISSING = MISSING  # the cells that hold no value (cycles.gaps: route and cycle files too)


def read_csv(path: Path) -> GnssTrack:
    import csv

    text = csv_text(path)
    b = TrackBuilder(str(path), "csv")
    nan = math.nan
    rows: list[tuple[int, int, float, float, float, float, float]] = []
    cols: dict[str, tuple[int, float, str]] | None = None
    sep = ","
    width = 0
    # a '#' line naming a time, a latitude and a longitude column before the header: the header
    # when the next line is none (OpenTracks' export writes it so), else a comment
    hash_header: tuple[int, str] | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            if cols is None and _names_a_header(line.removeprefix("#")):
                hash_header = (number, line.removeprefix("#"))
            continue
        if cols is None:
            at, header, is_header = number, line, True
            if hash_header is not None and not _names_a_header(line):
                (at, header), is_header = hash_header, False
            sep = csv_separator(header)
            names = [c.strip().lower() for c in next(csv.reader([header], delimiter=sep))]
            width = len(names)
            while width and not names[width - 1]:
                width -= 1  # a separator at the end of the header: no column
            cols = csv_header(path, at, names)
            if "trackpoint_type" in names and cols.get("speed", (0, 0.0, ""))[2] == "speed":
                # OpenTracks' CSV export (CSVTrackExporter) writes its plain ``speed`` in km/h
                # (TrackPoint.getSpeed().toKMH()), its header after a '#'
                cols["speed"] = (cols["speed"][0], KMH, "speed")
            if is_header:
                continue
        fields = csv_fields(line, sep)
        if len(fields) > width and not any(fields[width:]):
            fields = fields[:width]  # a separator (or empty cells) at the end of the row
        if len(fields) != width:
            raise b.error(number, f"{len(fields)} values, the header has {width} columns")
        if "valid" in cols:
            kind = fields[cols["valid"][0]].lower()
            if kind not in CSV_FIX_KINDS:
                i = cols["valid"][0]
                raise b.error(
                    number,
                    f"column {i + 1} ({cols['valid'][2]}): {fields[i]!r} is not a fix kind the "
                    f"reader knows ({', '.join(CSV_FIX_KINDS)})",
                )
            if not CSV_FIX_KINDS[kind]:
                b.skip(f"no fix ({fields[cols['valid'][0]]})", number)
                continue
        need = ("time", "date", "lat", "lon") if "date" in cols else ("time", "lat", "lon")
        missing = [r for r in need if fields[cols[r][0]].lower() in CSV_MISSING]
        if missing:
            b.skip("no position" if missing[0] in ("lat", "lon") else "no time", number)
            continue
        date = (cols["date"], fields[cols["date"][0]]) if "date" in cols else None
        ns = csv_time(b, number, cols["time"], fields[cols["time"][0]], date)
        plain = ("time", "date", "lat", "lon", "lat_hemisphere", "lon_hemisphere", "valid")
        v = {r: _csv_value(b, number, cols, fields, r) for r in cols if r not in plain}
        for role in ("lat", "lon"):
            i, _, name = cols[role]
            side = cols.get(f"{role}_hemisphere")
            try:
                v[role] = csv_coordinate(fields[i], role, None if side is None else fields[side[0]])
            except ValueError as exc:
                raise b.error(number, f"column {i + 1} ({name}): {exc}") from None
        height = v.get("ellipsoid_height", v.get("height", v.get("other_height", math.nan)))
        rows.append(
            (number, ns, v["lat"], v["lon"], height, v.get("speed", nan), v.get("course", nan))
        )
    if cols is None:
        raise ValueError(f"{path}: line 1: no header line (time, latitude, longitude columns)")
    if "date" not in cols:
        _refuse_undated_hhmmss(b, cols["time"], [(r[0], r[1]) for r in rows])
    steps = [later[1] - row[1] for row, later in itertools.pairwise(rows)]
    if steps and max(steps) <= 0 < -min(steps):
        rows.reverse()  # an export that lists the newest fix first
    for row in rows:
        b.add(*row)
    ref: HeightReference = (
        "ellipsoid"
        if "ellipsoid_height" in cols
        else "unknown"
        if "other_height" in cols and "height" not in cols
        else "msl"
    )
    return b.build(ref)


def _names_a_header(text: str) -> bool:
    """Whether a CSV line names a time, a latitude and a longitude column (a header)."""
    import csv

    names = [c.strip().lower() for c in next(csv.reader([text], delimiter=csv_separator(text)))]
    roles: set[str] = set()
    for i, name in enumerate(names):
        try:
            roles.update(role for role, _, _ in csv_roles(Path(), 0, i, name))
        except ValueError:
            continue  # a known name in a unit the reader does not take: not counted
    return {"time", "lat", "lon"} <= roles


# a coordinate with its hemisphere letter before or after it (31.765973N, W 0.5)
_HEMISPHERE = re.compile(r"^([NSEW])?\s*([+-]?[0-9.]+)\s*([NSEW])?$", re.IGNORECASE)
HEMISPHERES = {"lat": {"N": 1.0, "S": -1.0}, "lon": {"E": 1.0, "W": -1.0}}


def csv_coordinate(text: str, role: str, hemisphere: str | None = None) -> float:
    """A latitude (``role`` "lat") or longitude ("lon") cell in degrees: a signed number, an
    unsigned one with its hemisphere letter before or after it, or an unsigned one with the
    ``hemisphere`` of its own column; ValueError naming the rule (the caller adds where)."""
    letters = HEMISPHERES[role]
    m = _HEMISPHERE.match(text.strip())
    letter = None
    if m is not None and (m.group(1) or m.group(3)) and not (m.group(1) and m.group(3)):
        text, letter = m.group(2), (m.group(1) or m.group(3)).upper()
    if hemisphere is not None:
        if letter is not None:
            raise ValueError(f"{text!r} has its hemisphere twice (the cell and its column)")
        letter = hemisphere.strip().upper()
    try:
        x = float(text)
    except ValueError:
        raise ValueError(f"{text!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"{text!r} is not a finite number")
    if letter is None:
        return x
    if letter not in letters:
        raise ValueError(
            f"hemisphere {letter!r} is not one of a {'latitude' if role == 'lat' else 'longitude'}"
            f" ({'/'.join(letters)})"
        )
    if x < 0:
        raise ValueError(f"{x:g} is signed and has a hemisphere {letter}: one of the two")
    return x * letters[letter]


_DECIMAL_COMMA = re.compile(r"^[+-]?[0-9]*,[0-9]+$")


def csv_separator(header: str) -> str:
    """The separator of a CSV file from its header line: ``,``, ``;`` or tab, the most used."""
    return max((",", ";", "\t"), key=header.count)


def csv_fields(line: str, sep: str) -> list[str]:
    """A CSV line's values (quoted ones as the csv module reads them), stripped; in a ``;`` or
    tab separated file ``3,5`` is 3.5 (a spreadsheet of a decimal-comma locale)."""
    import csv

    fields = [f.strip() for f in next(csv.reader([line], delimiter=sep))]
    if sep == ",":
        return fields
    return [f.replace(",", ".") if _DECIMAL_COMMA.match(f) else f for f in fields]


def csv_header(path: Path, line: int, names: list[str]) -> dict[str, tuple[int, float, str]]:
    """role -> (column, factor to SI, name). A role named by several columns (GPSLogger for
    Android writes ``time`` and ``timestamp_ms``) takes the one whose name comes first in
    :data:`CSV_COLUMNS`."""
    found: dict[str, tuple[int, float, str]] = {}
    rank: dict[str, int] = {}
    for i, name in enumerate(names):
        for role, known, key in csv_roles(path, line, i, name):
            order = list(known).index(key)
            if role not in found or order < rank[role]:
                found[role], rank[role] = (i, known[key], name), order
    for role in ("time", "lat", "lon"):
        if role not in found:
            raise ValueError(
                f"{path}: line {line}: no {role} column; accepted names: "
                f"{', '.join(CSV_COLUMNS[role])}, with a unit in brackets or not (the header has "
                f"{', '.join(names)})"
            )
    return found


def csv_roles(
    path: Path, line: int, column: int, name: str
) -> list[tuple[str, dict[str, float], str]]:
    """The (role, its names, the name matched) a header name stands for: itself, or its base +
    its unit (``speed (km/h)`` is ``speed_kmh``); ValueError for a known name in a unit the
    reader does not take (``altitude (ft)``)."""
    m = _CSV_UNIT.match(name)
    if m is None:
        return [(role, known, name) for role, known in CSV_COLUMNS.items() if name in known]
    base, unit = m.group(1).strip(), m.group(2).strip()
    suffix = CSV_UNITS.get(unit)
    out = []
    for role, known in CSV_COLUMNS.items():
        for key in (f"{base}_{suffix}", base if suffix == CSV_SI_UNIT[role] else None):
            if key in known:
                out.append((role, known, key))
                break
        else:
            if base in known:
                raise ValueError(
                    f"{path}: line {line}, column {column + 1}: {name!r}: the unit {unit!r} is "
                    f"not one the reader takes for {role} (names: {', '.join(known)})"
                )
    return out


def _csv_value(
    b: TrackBuilder,
    line: int,
    cols: dict[str, tuple[int, float, str]],
    fields: list[str],
    role: str,
) -> float:
    i, factor, name = cols[role]
    text = fields[i]
    if text.lower() in CSV_MISSING:
        return math.nan
    m = _VALUE_UNIT.match(text)
    if m is not None:
        # a value written with its unit (MTK loggers' exports: ``98.470 m``, ``2.081 km/h``)
        text, unit = m.group(1), m.group(2)
        suffix = CSV_UNITS.get(unit.lower())
        known = CSV_COLUMNS[role]
        unit_factor = (
            1.0
            if suffix == CSV_SI_UNIT[role]
            else next((f for k, f in known.items() if k.endswith(f"_{suffix}")), None)
        )
        if suffix is None or unit_factor is None:
            raise b.error(
                line,
                f"column {i + 1} ({name}): {fields[i]!r}: the unit {unit!r} is not one "
                f"the reader takes for {role}",
            )
        factor = unit_factor
    try:
        x = float(text)
    except ValueError:
        raise b.error(line, f"column {i + 1} ({name}): {text!r} is not a number") from None
    if not math.isfinite(x):
        raise b.error(line, f"column {i + 1} ({name}): {text!r} is not a finite number")
    return x * factor


_VALUE_UNIT = re.compile(r"^([+-]?[0-9]*\.?[0-9]+)\s+([a-z/°]+)$", re.IGNORECASE)

_TIME_OF_DAY = re.compile(r"^([0-9]{2}):?([0-9]{2}):?([0-9]{2}(?:\.[0-9]+)?)$")
# what adding a date column or another time form gives a time of day without one
_DATE_NEEDED = (
    "add a date column (YYYY-MM-DD), or write the time as seconds or as an ISO 8601 date-time"
)


def _refuse_undated_hhmmss(
    b: TrackBuilder, col: tuple[int, float, str], times: list[tuple[int, int]]
) -> None:
    """ValueError where the times of a CSV without a date column, read as seconds, are hhmmss
    times of day (a GPS logger's UTC clock written without its colons): every value a whole
    or fractional second of a day in hhmmss form, passing a multiple of 100 with no last two
    digits of 60 or more (seconds counted at any step up to 40 s take such values on the way
    from one hundred to the next; a clock's seconds go from 59 to 00). ``times``: (line, ns)."""
    i, factor, name = col
    if factor != 1.0 or len(times) < 2:
        return
    secs = [t / NS_PER_S for _, t in times]
    if any(not 0.0 <= x < 240000.0 or x % 100 >= 60 or (x // 100) % 100 >= 60 for x in secs):
        return
    for (_, a), (line, c) in itertools.pairwise(zip((n for n, _ in times), secs, strict=True)):
        if c // 100 > a // 100:
            raise b.error(
                line,
                f"column {i + 1} ({name}): {a:g} then {c:g}: hhmmss times of day, not "
                f"seconds (no time's last two digits are 60 or more, though they pass "
                f"{100 * (c // 100):g}): " + _DATE_NEEDED,
            )


def csv_time(
    b: TrackBuilder,
    line: int,
    col: tuple[int, float, str],
    text: str,
    date: tuple[tuple[int, float, str], str] | None = None,
) -> int:
    """The row's time (ns): seconds, an ISO 8601 date-time, or with a date column a time of
    day (hh:mm:ss[.f] or hhmmss[.f], UTC) on that date (ISO 8601 YYYY-MM-DD)."""
    i, factor, name = col
    tod = _TIME_OF_DAY.match(text) if date is not None else None
    if date is not None and tod is not None:
        (j, _, date_name), date_text = date
        try:
            # ISO 8601, or year first with slashes (GPSBabel's unicsv, MTK / iBlue loggers);
            # the orders that start with the day or the month are ambiguous and refused
            ymd = re.fullmatch(r"([0-9]{4})/([0-9]{2})/([0-9]{2})", date_text)
            day = dt.date.fromisoformat("-".join(ymd.groups()) if ymd else date_text)
        except ValueError:
            raise b.error(
                line,
                f"column {j + 1} ({date_name}): {date_text!r} is not a date YYYY-MM-DD "
                "(ISO 8601) or YYYY/MM/DD",
            ) from None
        h, m, sec = int(tod.group(1)), int(tod.group(2)), float(tod.group(3))
        if not (h < 24 and m < 60 and sec < 60):
            raise b.error(line, f"column {i + 1} ({name}): {text!r} is not a time of day")
        days = (day - dt.date(1970, 1, 1)).days
        return (days * SECONDS_PER_DAY + h * 3600 + m * 60) * NS_PER_S + round(sec * NS_PER_S)
    try:
        x = float(text)
    except ValueError:
        try:
            return _ns(dt.datetime.fromisoformat(text))
        except ValueError:
            if _TIME_OF_DAY.match(text):
                raise b.error(
                    line, f"column {i + 1} ({name}): {text!r} is a time of day: " + _DATE_NEEDED
                ) from None
            raise b.error(
                line,
                f"column {i + 1} ({name}): {text!r} is neither seconds nor an ISO 8601 date-time",
            ) from None
    if not math.isfinite(x):
        raise b.error(line, f"column {i + 1} ({name}): {text!r} is not a finite time")
    ns = x * factor * NS_PER_S
    if not 0 <= ns <= LAST_TIME_NS:
        # refused here, by TrackBuilder's rule: a number beyond the bag's range may be beyond
        # any integer's too (1e308 ms)
        raise b.time_error(line, x * factor)
    return round(ns)


# --- dispatch ------------------------------------------------------------------------------------
READERS: dict[str, Callable[[Path], GnssTrack]] = {
    "gpx": read_gpx,
    "nmea": read_nmea,
    "fit": read_fit,
    "tcx": read_tcx,
    "csv": read_csv,
}
FORMATS = tuple(READERS)
EXTENSIONS = {
    ".gpx": "gpx",
    ".nmea": "nmea",
    ".nma": "nmea",
    ".fit": "fit",
    ".tcx": "tcx",
    ".csv": "csv",
}


def read_log(path: str | Path, fmt: str | None = None) -> GnssTrack:
    """The track of a log; the format from ``fmt`` or the file extension."""
    p = Path(path)
    if fmt is None:
        fmt = EXTENSIONS.get(p.suffix.lower())
        if fmt is None:
            raise ValueError(
                f"{p}: unknown log format {p.suffix!r}; name it with --format "
                f"({', '.join(FORMATS)}) or use an extension ({', '.join(EXTENSIONS)})"
            )
    if fmt not in READERS:
        raise ValueError(f"format {fmt!r}: choose from {', '.join(FORMATS)}")
    if not p.is_file():
        raise FileNotFoundError(f"log file not found: {p}")
    return READERS[fmt](p)
