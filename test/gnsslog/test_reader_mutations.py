"""Every file reader against malformed-but-plausible input, by property-based mutation.

The shipped real logs (test/data/drives/, cut to a few hundred lines or points) and FIT and TCX
files written by the tests' encoders (``logs``) are mutated the ways files get damaged or
mis-exported: cut at a byte, a line or point deleted, repeated or swapped, one field blanked or
made ``nan``, ``inf``, ``1e308``, negative or letters, a UTF-8 byte order mark, CR LF line ends,
latin-1 or NUL bytes, a time far in the past or future or stepping back, zero coordinates, a
latitude over 90, an XML namespace changed; in a FIT file a message's field set the same ways,
messages deleted, repeated or swapped, with the CRCs recomputed or left to fail.

Each reader (``hev-ecms import``: ``read_log`` + ``build_drive``; ``--route``:
``read_route_file``; ``--cycle``: ``read_cycle_csv``) either gives a result that keeps the
documented invariants (times strictly increasing, finite positions in range, speeds finite and
non-negative, a log's speeds within the vehicle's top speed, heights none or ones a receiver
reports, every fix of the file used or
counted as skipped) or raises ValueError with one line that names the file. Anything else (a
traceback of another type, an invariant broken) is a defect."""

from __future__ import annotations

import functools
import os
import re
import struct
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hev_ecms_ros.commands.route_input import read_route_file
from hev_ecms_ros.core.cycles.files import LAND_SPEED_RECORD_KMH, read_cycle_csv
from hev_ecms_ros.core.geodesy import HIGHEST_HEIGHT_M, LOWEST_HEIGHT_M
from hev_ecms_ros.gnsslog import build_drive, read_log

from .logs import RULES, drive_rows, fit_crc, write_fit, write_tcx

DATA = Path(__file__).resolve().parents[1] / "data" / "drives"
ROUTES = Path(__file__).resolve().parents[2] / "config" / "routes"
CYCLES = Path(__file__).resolve().parents[2] / "hev_ecms_ros" / "core" / "cycles" / "data"
SETTINGS = settings(
    max_examples=int(os.environ.get("MUTATION_EXAMPLES", "200")),
    deadline=None,
    derandomize=os.environ.get("MUTATION_RANDOM") is None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
# a speed from positions: a step may be the horizontal accuracy of both fixes longer than the
# top speed covers, judged over at least jump_span_s (drive._position_jumps)
POSITION_SPEED_MAX = RULES.max_speed_mps + 2 * RULES.stop_displacement_m / RULES.jump_span_s

Draw = Callable[..., object]


# --- the files mutated ----------------------------------------------------------------------------
def _lines(path: Path, n: int) -> bytes:
    return b"".join(path.read_bytes().splitlines(keepends=True)[:n])


def _delft_blocks() -> tuple[str, list[str], str]:
    text = (DATA / "gpsbabel_sbn_delft.gpx").read_text(encoding="utf-8")
    blocks = re.findall(r"<trkpt.*?</trkpt>", text, re.S)
    return text[: text.index("<trkpt")], blocks[100:260], "\n</trkseg></trk></gpx>\n"


@functools.cache
def source(name: str) -> bytes:
    """The unmutated file ``name`` (its suffix is its format)."""
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        rows = drive_rows(60, v=12.0)
        if name == "regensburg.nmea":
            return _lines(DATA / "genivi_geko_regensburg.nmea", 300)
        if name == "chablais.nmea":
            return _lines(DATA / "genivi_z205_chablais.nmea", 300)
        if name == "delft.gpx":
            head, blocks, tail = _delft_blocks()
            return (head + "\n".join(blocks) + tail).encode()
        if name == "everland.csv":
            return _lines(DATA / "korellas_everland_lap.csv", 304)
        if name == "nrel.csv":
            return _lines(DATA / "nrel_gradeit_sample_trip_1.csv", 301)
        if name == "drive.tcx":
            return write_tcx(tmp / "a.tcx", rows).read_bytes()
        if name == "drive.fit":
            return write_fit(tmp / "a.fit", rows).read_bytes()
        if name == "route.gpx":  # the Delft points as a planned route: <rtept>, no times
            head, blocks, tail = _delft_blocks()
            pts = [re.sub(r"<time>.*?</time>", "", b).replace("trkpt", "rtept") for b in blocks]
            body = "<rte>\n" + "\n".join(pts) + "\n</rte></gpx>\n"
            return (head[: head.index("<trk>")] + body).encode()
        if name == "latlon.csv":
            _, blocks, _ = _delft_blocks()
            out = ["latitude,longitude,altitude_m"]
            for b in blocks:
                m = re.search(r'lat="([^"]+)" lon="([^"]+)">\s*<ele>([^<]+)', b)
                assert m is not None
                out.append(",".join(m.groups()))
            return ("\n".join(out) + "\n").encode()
        if name == "profile.csv":
            return _lines(ROUTES / "descent_sa_calobra.csv", 200)
        if name == "wltc.csv":
            return _lines(CYCLES / "wltc3b.csv", 300)
        if name == "delft_cycle.csv":  # the Delft drive as a cycle file with its altitude
            _, blocks, _ = _delft_blocks()
            out = ["time_s,speed_kmh,altitude_m"]
            for k, b in enumerate(blocks):
                v = re.search(r"<speed>([^<]+)", b)
                h = re.search(r"<ele>([^<]+)", b)
                assert v is not None and h is not None
                out.append(f"{k},{float(v.group(1)) * 3.6:.3f},{h.group(1)}")
            return ("\n".join(out) + "\n").encode()
    raise KeyError(name)


# --- mutations ------------------------------------------------------------------------------------
NUMBER = re.compile(rb"(?<![\w.])[-+]?[0-9]+(?:\.[0-9]+)?(?:[eE][-+]?[0-9]+)?(?![\w])")
BAD_VALUES = (b"", b"nan", b"NaN", b"inf", b"-inf", b"1e308", b"-1e308", b"abc", b"1e-320", b"0")
XML_TIME = re.compile(rb"(<[Tt]ime>)([^<]*)(</[Tt]ime>)")
FAR_TIMES = (
    b"1900-01-01T00:00:00Z",
    b"2200-01-01T00:00:00Z",
    b"0001-01-01T00:00:00Z",
    b"9999-12-31T23:59:59Z",
    b"1970-01-01T00:00:00Z",
)


def _nmea_checksum(line: bytes) -> bytes:
    """The line with the checksum of its sentence recomputed (a receiver that wrote a bad field
    under a right checksum)."""
    m = re.search(rb"\$([^*\r\n]*)(\*[0-9A-Fa-f]{2})?", line)
    if m is None:
        return line
    x = 0
    for ch in m.group(1):
        x ^= ch
    return line[: m.start()] + b"$" + m.group(1) + b"*%02X" % x + line[m.end() :]


def _csv_column(data: bytes, names: tuple[bytes, ...]) -> int | None:
    for raw in data.splitlines():
        if raw.strip() and not raw.startswith(b"#"):
            cols = [c.strip().lower() for c in raw.split(b",")]
            return next((i for i, c in enumerate(cols) if c in names), None)
    return None


def _set_csv_cell(line: bytes, col: int, value: bytes) -> bytes:
    cells = line.rstrip(b"\r\n").split(b",")
    if col >= len(cells):
        return line
    cells[col] = value
    return b",".join(cells) + line[len(line.rstrip(b"\r\n")) :]


def _data_lines(lines: list[bytes]) -> list[int]:
    """The lines holding values (not the header, a comment or blank)."""
    idx = [i for i, ln in enumerate(lines) if ln.strip() and not ln.startswith(b"#")]
    return idx[1:]


def mutated(data: bytes, name: str, draw: Draw) -> bytes:
    """``data`` mutated 1 to 3 times (:func:`mutate_fit`, :func:`mutate_text`), drawn."""
    for _ in range(int(draw(st.integers(1, 3)))):  # type: ignore[call-overload]
        data = mutate_fit(data, draw) if name.endswith(".fit") else mutate_text(data, name, draw)
    return data


def mutate_text(data: bytes, name: str, draw: Draw) -> bytes:
    """``data`` (a text file: NMEA, GPX, TCX, CSV) mutated one way, drawn."""
    fmt = name.rsplit(".", 1)[1]
    kind = draw(
        st.sampled_from(
            (
                "cut",
                "delete",
                "duplicate",
                "swap",
                "field",
                "bom",
                "crlf",
                "latin1",
                "nul",
                "time",
                "zero",
                "lat91",
                "namespace",
            )
        )
    )
    lines = data.splitlines(keepends=True)
    rows = _data_lines(lines) if fmt == "csv" else list(range(len(lines)))
    pick = st.sampled_from(rows)
    if not rows and kind not in ("cut", "bom", "crlf", "latin1", "nul", "namespace"):
        return data  # no line left to mutate
    if kind == "cut":
        return data[: draw(st.integers(0, len(data)))]
    if kind == "delete":
        del lines[draw(pick)]
    elif kind == "duplicate":
        i = draw(pick)
        lines.insert(i, lines[i])
    elif kind == "swap":
        i, j = draw(pick), draw(pick)
        lines[i], lines[j] = lines[j], lines[i]
    elif kind == "field":
        i = draw(pick)
        found = list(NUMBER.finditer(lines[i]))
        if found:
            m = draw(st.sampled_from(found))
            value = draw(st.sampled_from((*BAD_VALUES, b"-" + m.group(0).lstrip(b"+-"))))
            lines[i] = lines[i][: m.start()] + value + lines[i][m.end() :]
            if fmt == "nmea" and draw(st.booleans()):
                lines[i] = _nmea_checksum(lines[i])
    elif kind == "bom":
        return b"\xef\xbb\xbf" + data
    elif kind == "crlf":
        return data.replace(b"\r\n", b"\n").replace(b"\n", b"\r\n")
    elif kind in ("latin1", "nul"):
        at = draw(st.integers(0, len(data)))
        extra = b"\xe9" if kind == "latin1" else b"\x00" * draw(st.integers(1, 16))
        return data[:at] + extra + data[at:]
    elif kind == "time":
        return _mutate_time(data, fmt, lines, rows, draw)
    elif kind in ("zero", "lat91"):
        return _mutate_position(data, fmt, lines, rows, kind, draw)
    elif kind == "namespace" and fmt in ("gpx", "tcx"):
        uri = draw(
            st.sampled_from(
                (
                    b"http://www.topografix.com/GPX/1/0",
                    b"http://www.topografix.com/GPX/1/1",
                    b"http://www.garmin.com/xmlschemas/TrainingCenterDatabase/v1",
                    b"http://example.com/other",
                    b"",
                )
            )
        )
        return re.sub(rb'xmlns="[^"]*"', b'xmlns="' + uri + b'"', data, count=1)
    return b"".join(lines)


def _mutate_time(data: bytes, fmt: str, lines: list[bytes], rows: list[int], draw: Draw) -> bytes:
    """One time (or every time from one point on) far off, or stepping back."""
    back = draw(st.sampled_from((1, 30, 3600, 400 * 86400)))
    onward = draw(st.booleans())  # every time from there on (an export of two parts)
    if fmt in ("gpx", "tcx"):
        import datetime as dt

        found = list(XML_TIME.finditer(data))
        if not found:
            return data
        k = draw(st.integers(0, len(found) - 1))
        far = draw(st.sampled_from((None, *FAR_TIMES)))
        out, end = b"", 0
        for j, m in enumerate(found):
            if j == k or (onward and j > k and far is None):
                if far is not None:
                    value = far
                else:
                    try:
                        t = dt.datetime.fromisoformat(m.group(2).decode())
                        value = (t - dt.timedelta(seconds=back)).isoformat().encode()
                    except (ValueError, OverflowError):
                        continue
                out += data[end : m.start(2)] + value
                end = m.end(2)
        return out + data[end:]
    if fmt == "nmea":
        i = draw(st.sampled_from(rows))
        value = draw(st.sampled_from((b"000000.00", b"235959.99", b"240000", b"ddmmyy")))
        fields = lines[i].split(b",")
        if len(fields) > 9 and lines[i].startswith(b"$GPRMC") and draw(st.booleans()):
            fields[9] = draw(st.sampled_from((b"010150", b"010170", b"311299", b"320199")))
        elif len(fields) > 1:
            fields[1] = value
        lines[i] = b",".join(fields)
        if draw(st.booleans()):
            lines[i] = _nmea_checksum(lines[i])
        return b"".join(lines)
    col = _csv_column(data, (b"time_ms", b"time_seconds", b"time_s"))
    if col is None or not rows:
        return data
    i = draw(st.sampled_from(rows))
    far = draw(st.sampled_from((None, b"-1e12", b"1e15", b"0", b"-5")))
    for j in [r for r in rows if r == i or (onward and r > i and far is None)]:
        cells = lines[j].split(b",")
        try:
            value = far if far is not None else repr(float(cells[col]) - back).encode()
        except (ValueError, IndexError):
            continue
        lines[j] = _set_csv_cell(lines[j], col, value)
    return b"".join(lines)


def _mutate_position(
    data: bytes, fmt: str, lines: list[bytes], rows: list[int], kind: str, draw: Draw
) -> bytes:
    """Zero coordinates (at one point or at every one), or one latitude over 90 degrees."""
    every = kind == "zero" and draw(st.booleans())
    if fmt in ("gpx", "tcx"):
        lat, lon = (b"0", b"0") if kind == "zero" else (b"91.25", None)
        pattern = (
            rb'lat="[^"]*"( lon="[^"]*")?'
            if fmt == "gpx"
            else rb"<LatitudeDegrees>[^<]*</LatitudeDegrees>(<LongitudeDegrees>[^<]*)?"
        )
        found = list(re.finditer(pattern, data))
        if not found:
            return data
        k = draw(st.integers(0, len(found) - 1))
        out, end = b"", 0
        for j, m in enumerate(found):
            if j == k or every:
                if fmt == "gpx":
                    value = b'lat="' + lat + b'"' + (b' lon="0"' if lon else m.group(1) or b"")
                else:
                    value = b"<LatitudeDegrees>" + lat + b"</LatitudeDegrees>"
                    value += b"<LongitudeDegrees>0" if lon else m.group(1) or b""
                out += data[end : m.start()] + value
                end = m.end()
        return out + data[end:]
    if fmt == "nmea":
        fix = draw(st.booleans())
        for i in rows if every else [draw(st.sampled_from(rows))]:
            f = lines[i].split(b",")
            at = 3 if lines[i][3:6] == b"RMC" else 2
            if len(f) > at + 2 and lines[i][3:6] in (b"RMC", b"GGA"):
                f[at] = b"9115.0000" if kind == "lat91" else b"0000.0000"
                if kind == "zero":
                    f[at + 2] = b"00000.0000"
                lines[i] = b",".join(f)
                if fix:
                    lines[i] = _nmea_checksum(lines[i])
        return b"".join(lines)
    lat_col = _csv_column(data, (b"latitude", b"lat"))
    lon_col = _csv_column(data, (b"longitude", b"lon"))
    if lat_col is None or lon_col is None or not rows:
        return data
    for i in rows if every else [draw(st.sampled_from(rows))]:
        lines[i] = _set_csv_cell(lines[i], lat_col, b"91.25" if kind == "lat91" else b"0")
        if kind == "zero":
            lines[i] = _set_csv_cell(lines[i], lon_col, b"0")
    return b"".join(lines)


# the layout of logs.write_fit: a 14-byte header, one 21-byte definition, 21-byte data messages
# (a header byte, timestamp, lat, lon (semicircles), altitude, speed), a 2-byte CRC
FIT_HEADER, FIT_DEF, FIT_MSG = 14, 21, 21
FIT_FIELDS = {"timestamp": 1, "lat": 5, "lon": 9, "altitude": 13, "speed": 17}


def _fit_resealed(head: bytes, body: bytes) -> bytes:
    """A FIT file of ``body`` with its data size, header CRC and file CRC written anew."""
    h = head[:4] + struct.pack("<I", len(body)) + head[8:12]
    h += struct.pack("<H", fit_crc(h))
    data = h + body
    return data + struct.pack("<H", fit_crc(data))


def mutate_fit(data: bytes, draw: Draw) -> bytes:
    kind = draw(st.sampled_from(("cut", "flip", "field", "delete", "duplicate", "swap")))
    if not data:
        return data
    if kind == "cut":
        return data[: draw(st.integers(0, len(data)))]
    if kind == "flip":
        at = draw(st.integers(0, len(data) - 1))
        return data[:at] + bytes([data[at] ^ draw(st.integers(1, 255))]) + data[at + 1 :]
    head, body = data[:FIT_HEADER], data[FIT_HEADER:-2]
    definition, msgs = body[:FIT_DEF], body[FIT_DEF:]
    m = [msgs[k : k + FIT_MSG] for k in range(0, len(msgs), FIT_MSG)]
    if not m or len(m[-1]) != FIT_MSG:
        return data  # cut before: not this layout any more
    i = draw(st.integers(0, len(m) - 1))
    if kind == "field":
        name = draw(st.sampled_from(tuple(FIT_FIELDS)))
        at = FIT_FIELDS[name]
        old = struct.unpack_from("<I", m[i], at)[0]
        value = draw(
            st.sampled_from(
                {
                    "timestamp": (0, 5, 0xFFFFFFF0, 0x7FFFFFFF, max(old - 3600, 0), old - 1),
                    "lat": (0, round(91.25 * 2**31 / 180), 0x7FFFFFFF, 0x80000001),
                    "lon": (0, 0x7FFFFFFF, 0x80000001),
                    "altitude": (0, 0xFFFFFFFE, 0x7FFFFFFF),
                    "speed": (0xFFFFFFFE, 0x7FFFFFFF, 300_000, 70_000, 0),
                }[name]
            )
        )
        m[i] = m[i][:at] + struct.pack("<I", value & 0xFFFFFFFF) + m[i][at + 4 :]
    elif kind == "delete":
        del m[i]
    elif kind == "duplicate":
        m.insert(i, m[i])
    else:
        j = draw(st.integers(0, len(m) - 1))
        m[i], m[j] = m[j], m[i]
    body = definition + b"".join(m)
    if draw(st.booleans()):
        return _fit_resealed(head, body)  # a sound file holding the mutated messages
    return head + body + data[-2:]  # the old CRC: it fails (and the header's size, if moved)


# --- what a reader must give ---------------------------------------------------------------------
def _warnings_are_errors(check: Callable[[Path, bytes], None]) -> Callable[[Path, bytes], None]:
    """A numerical warning (an overflow, a NaN made) while reading is a defect too: garbage."""

    @functools.wraps(check)
    def checked(path: Path, data: bytes) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            check(path, data)

    return checked


def _one_line_naming(exc: ValueError, path: Path) -> None:
    msg = str(exc)
    assert str(path) in msg and "\n" not in msg, msg


def _positions_ok(lat: np.ndarray, lon: np.ndarray) -> None:
    assert np.isfinite(lat).all() and np.isfinite(lon).all()
    assert (np.abs(lat) <= 90).all() and (np.abs(lon) <= 180).all()


def _fixes_in_file(data: bytes, fmt: str) -> int | None:
    """The fixes a file holds, counted apart from the reader (None: not countable here)."""
    if fmt == "gpx":
        return len(re.findall(rb"<trkpt[\s>]", data))
    if fmt == "tcx":
        return data.count(b"<Trackpoint>")
    if fmt == "csv":
        data = data.removeprefix(b"\xef\xbb\xbf")  # a byte order mark is no text
        lines = [ln for ln in data.splitlines() if ln.strip() and not ln.strip().startswith(b"#")]
        return max(len(lines) - 1, 0)
    return None


@_warnings_are_errors
def check_import(path: Path, data: bytes) -> None:
    """``hev-ecms import``'s reading of ``path``: a drive that keeps the invariants, or one
    error line naming the file."""
    fmt = path.suffix[1:]
    path.write_bytes(data)
    try:
        track = read_log(path)
        drive = build_drive(track, RULES)
    except ValueError as exc:
        _one_line_naming(exc, path)
        return
    for t in (track.time_ns, drive.time_ns):
        assert (np.diff(t) > 0).all(), "times not strictly increasing"
    _positions_ok(track.lat_deg, track.lon_deg)
    _positions_ok(drive.lat_deg, drive.lon_deg)
    assert not ((drive.lat_deg == 0) & (drive.lon_deg == 0)).any(), "a fix at 0, 0"
    for h in (track.height_m, drive.height_m):
        known = h[~np.isnan(h)]  # NaN: no height; inf is out of range
        assert ((known >= LOWEST_HEIGHT_M) & (known <= HIGHEST_HEIGHT_M)).all(), "height"
    v = drive.speed_mps
    assert np.isfinite(v).all() and (v >= 0).all(), "speeds not finite and >= 0"
    assert v.max() <= POSITION_SPEED_MAX, f"speed {v.max()} m/s"
    # a fix's own speed: within the vehicle's top speed (the onboard implausible_speed bound)
    at = np.searchsorted(track.time_ns, drive.time_ns[~drive.filled])
    logged = track.speed_mps[at]
    fixes_v = v[~drive.filled]
    has = np.isfinite(logged)
    assert (fixes_v[has] <= RULES.max_speed_mps).all(), f"log speed {fixes_v[has].max()} m/s"
    assert np.isfinite(drive.east_mps).all() and np.isfinite(drive.north_mps).all()
    s = drive.summary
    assert np.isfinite([s.distance_m, s.travelled_m, s.max_speed_mps, s.accel_p99_mps2]).all()
    # every fix of the track is in the drive or counted as skipped by the import
    assert track.n - s.fixes == sum(s.skipped.values()) - sum(track.skipped.values())
    # every fix of the file is in the track or counted as skipped by the reader
    in_file = _fixes_in_file(data, fmt)
    if in_file is not None:
        assert in_file == track.n + sum(track.skipped.values()), (in_file, track.n, track.skipped)
    elif fmt == "fit" and not track.damage:
        n_msgs = (len(data) - FIT_HEADER - FIT_DEF - 2) // FIT_MSG
        assert n_msgs == track.n + sum(track.skipped.values())


@_warnings_are_errors
def check_route(path: Path, data: bytes) -> None:
    path.write_bytes(data)
    try:
        preview = read_route_file(path)
    except ValueError as exc:
        _one_line_naming(exc, path)
        return
    assert np.isfinite(preview.distance).all() and np.isfinite(preview.altitude).all()
    assert preview.distance[0] == 0 and (np.diff(preview.distance) > 0).all()
    if preview.path is not None:
        _positions_ok(preview.path.latitude_deg, preview.path.longitude_deg)
        assert (np.diff(preview.path.distance_m) >= 0).all()


@_warnings_are_errors
def check_cycle(path: Path, data: bytes) -> None:
    path.write_bytes(data)
    try:
        cycle = read_cycle_csv(path)
    except ValueError as exc:
        _one_line_naming(exc, path)
        return
    assert (np.diff(cycle.time) > 0).all()
    assert np.isfinite(cycle.speed).all() and (cycle.speed >= 0).all()
    assert (cycle.speed <= LAND_SPEED_RECORD_KMH / 3.6 + 1e-9).all()
    assert np.isfinite(cycle.slope).all() and np.isfinite(cycle.altitude).all()


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One directory for the module's files (each example overwrites its file)."""
    return tmp_path_factory.mktemp("mutations")


LOGS = ("regensburg.nmea", "chablais.nmea", "delft.gpx", "everland.csv", "nrel.csv", "drive.tcx")


def test_the_unmutated_files_read(work: Path) -> None:
    """The bases themselves: each reader reads them (so a mutation's refusal is the mutation's)."""
    for name in (*LOGS, "drive.fit"):
        track = read_log(_write(work / name, source(name)))
        assert build_drive(track, RULES).n >= 60, name
    for name in ("delft.gpx", "route.gpx", "drive.tcx", "latlon.csv", "profile.csv"):
        assert read_route_file(_write(work / name, source(name))).length > 500, name
    for name in ("wltc.csv", "delft_cycle.csv"):
        assert read_cycle_csv(_write(work / name, source(name))).time.size >= 150, name


def _write(p: Path, data: bytes) -> Path:
    p.write_bytes(data)
    return p


@SETTINGS
@given(name=st.sampled_from(LOGS), data=st.data())
def test_a_mutated_text_log_imports_or_is_one_error_line(
    work: Path, name: str, data: st.DataObject
) -> None:
    check_import(work / name, mutated(source(name), name, data.draw))


@SETTINGS
@given(data=st.data())
def test_a_mutated_fit_file_imports_or_is_one_error_line(work: Path, data: st.DataObject) -> None:
    check_import(work / "drive.fit", mutated(source("drive.fit"), "drive.fit", data.draw))


@SETTINGS
@given(
    name=st.sampled_from(("delft.gpx", "route.gpx", "drive.tcx", "latlon.csv", "profile.csv")),
    data=st.data(),
)
def test_a_mutated_route_file_is_a_road_or_one_error_line(
    work: Path, name: str, data: st.DataObject
) -> None:
    check_route(work / name, mutated(source(name), name, data.draw))


@SETTINGS
@given(name=st.sampled_from(("wltc.csv", "delft_cycle.csv")), data=st.data())
def test_a_mutated_cycle_file_is_a_cycle_or_one_error_line(
    work: Path, name: str, data: st.DataObject
) -> None:
    check_cycle(work / name, mutated(source(name), name, data.draw))


# --- the defects the mutations found, each as one case ------------------------------------------
def _refused(path: Path, read: Callable[[Path], object]) -> str:
    with pytest.raises(ValueError) as exc:
        read(path)
    msg = str(exc.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg, msg
    return msg


def _nrel_with(work: Path, name: str, row: int, speed: str) -> Path:
    """The NREL trip's first 300 rows with row ``row``'s speed_kph written ``speed``."""
    lines = source("nrel.csv").decode().splitlines()
    cells = lines[row].split(",")
    cells[2] = speed
    lines[row] = ",".join(cells)
    return _write(work / name, ("\n".join(lines) + "\n").encode())


def test_a_logged_speed_above_the_top_speed_is_skipped_and_counted(work: Path) -> None:
    """A CSV speed of 1e308 km/h was the drive's speed (2.8e307 m/s into the cycle file); a
    fix whose logged speed is above the vehicle's top speed is skipped, named on the Skipped
    line with its line; most fixes above it is one error line."""
    p = _nrel_with(work, "fast.csv", 40, "1e308")
    drive = build_drive(read_log(p), RULES)
    reason = next(r for r in drive.summary.skipped if "above the vehicle's top speed" in r)
    assert drive.summary.skipped[reason] == 1 and drive.summary.first_skipped[reason] == 41
    assert "200.0 km/h" in reason and drive.speed_mps.max() <= RULES.max_speed_mps
    assert drive.summary.fixes == 299
    lines = source("nrel.csv").decode().splitlines()
    fast = [lines[0]] + [
        ",".join([*ln.split(",")[:2], "250", ln.split(",")[3]]) for ln in lines[1:]
    ]
    p = _write(work / "all_fast.csv", ("\n".join(fast) + "\n").encode())
    msg = _refused(p, lambda q: build_drive(read_log(q), RULES))
    assert "line 2: 300 of 300 fixes have a logged speed above the vehicle's top speed" in msg


def _fit_crc_failed_speed(work: Path) -> Path:
    """The tests' FIT drive with the high byte of message 6's speed flipped, its CRC as it was."""
    data = bytearray(source("drive.fit"))
    data[FIT_HEADER + FIT_DEF + 5 * FIT_MSG + FIT_FIELDS["speed"] + 2] ^= 0x01  # +65.5 m/s
    return _write(work / "crc.fit", bytes(data))


def test_a_crc_failed_fit_files_speeds_are_held_to_the_top_speed(work: Path) -> None:
    """A flipped byte in a FIT speed (the file's CRC fails) made a 77.5 m/s (279 km/h) sample of
    a 12 m/s drive; the Damaged line said the speeds were not checked. The fix is skipped and
    counted as any log's, and the Damaged line says the rules it is held to."""
    track = read_log(_fit_crc_failed_speed(work))
    assert "does not match the data before it" in track.damage
    assert "a logged speed above the vehicle's top speed: skipped and counted" in track.damage
    drive = build_drive(track, RULES)
    assert drive.summary.fixes == 59 and drive.speed_mps.max() == pytest.approx(12.0)
    assert any(
        "top speed" in r and drive.summary.first_skipped[r] == 6 for r in drive.summary.skipped
    )


def test_a_csv_time_beyond_any_integer_is_one_error_line(work: Path) -> None:
    """time_ms 1e308 was an OverflowError traceback (1e314 ns, no integer)."""
    lines = source("everland.csv").decode().splitlines()
    lines[10] = "1e308," + lines[10].split(",", 1)[1]
    p = _write(work / "overflow.csv", ("\n".join(lines) + "\n").encode())
    msg = _refused(p, read_log)
    assert msg.startswith(f"{p}: line 11: time 9.9999999999999994e+304 s since 1970-01-01"), msg
    # as the command says it: one line, exit 2
    from ..conftest import run_cli

    done = run_cli("import", str(p), "--out", str(work / "overflow_bag"))
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith(f"hev-ecms import: error: {p}: line 11: time"), done.stderr


def test_a_cycle_file_step_longer_than_a_drivers_break_is_refused(work: Path) -> None:
    """A cycle file's first time -1e308 s was numpy's "Maximum allowed size exceeded" with no
    file named (and a span of 1e9 s would have asked for gigabytes): a step between rows
    longer than a driver's break (config/gnss_import.yaml drive_max_gap_s) is one drive no
    more; the line and the rule are named."""
    lines = source("wltc.csv").decode().splitlines()
    first = next(i for i, ln in enumerate(lines) if ln[:1].isdigit())
    bad = lines.copy()
    bad[first] = "-1e308," + bad[first].split(",", 1)[1]
    msg = _refused(_write(work / "far.csv", ("\n".join(bad) + "\n").encode()), read_cycle_csv)
    assert f"line {first + 2}, column 1 (time_s): time 1 s is 1e+308 s after line" in msg, msg
    assert "more than a driver's break (45 min, config/gnss_import.yaml drive_max_gap_s)" in msg
    p = _write(work / "break.csv", b"time_s,speed_kmh\n0,0\n1,0\n2702,0\n")
    assert "line 4, column 1 (time_s): time 2702 s is 2701 s after line 3's" in _refused(
        p, read_cycle_csv
    )
    p = _write(work / "short.csv", b"time_s,speed_kmh\n0,0\n1,0\n2701,0\n")
    assert read_cycle_csv(p).time.size == 2702


def _delft_nested(work: Path, name: str) -> Path:
    """The Delft GPX with a <trkpt> line and an <ele> line 188 lines on swapped: points nested
    in a point."""
    lines = source("delft.gpx").splitlines(keepends=True)
    lines[7], lines[195] = lines[195], lines[7]
    return _write(work / name, b"".join(lines))


def test_a_gpx_point_nested_in_another_is_refused_not_lost(work: Path) -> None:
    """Two lines swapped nested 21 points inside another point: gpxpy left them out and the
    import read 139 of the 160 points with nothing skipped; the route reader took the rest as
    the road. Both refuse naming the point."""
    p = _delft_nested(work, "nested.gpx")
    msg = _refused(p, read_log)
    assert "trackpoint 2: a <trkpt> inside a <trkpt>, not in a <trkseg>" in msg, msg
    msg = _refused(p, read_route_file)
    assert "trackpoint 2: a <trkpt> inside a <trkpt>, not in a <trkseg>" in msg, msg


def test_xml_gpxpy_takes_and_elementtree_does_not_is_one_error_line(work: Path) -> None:
    """A NUL byte in the default namespace (which gpxpy drops before it parses) and a time
    gpxpy cannot read: the reader's own parse of the times raised ParseError, a traceback."""
    text = source("delft.gpx").replace(b"GPX/1/0", b"GPX/1/\x000", 1)
    text = text.replace(b"<time>2010-02-01T12:34:42Z", b"<time>-02-01T12:34:42Z", 1)
    p = _write(work / "nul.gpx", text)
    msg = _refused(p, read_log)
    assert f"{p}: line 2: not well-formed XML" in msg, msg


def test_a_route_point_out_of_range_is_refused_naming_it(work: Path) -> None:
    """A TCX course's longitude 1e308 and a GPX route's latitude 91 were the road's places."""
    tcx = source("drive.tcx").replace(b"<LongitudeDegrees>5.00000000", b"<LongitudeDegrees>1e308")
    msg = _refused(_write(work / "far.tcx", tcx), read_route_file)
    assert "trackpoint 1: latitude 51 / longitude 1e+308 outside [-90, 90] / [-180, 180]" in msg
    gpx = re.sub(rb'<rtept lat="[^"]*"', b'<rtept lat="91.25"', source("route.gpx"), count=3)
    msg = _refused(_write(work / "far.gpx", gpx), read_route_file)
    assert "routepoint 1: latitude 91.25 / longitude" in msg, msg


def test_a_gpx_integer_that_is_none_names_its_point(work: Path) -> None:
    """<sat>-inf was gpxpy's error, naming no point."""
    gpx = source("delft.gpx")
    k = gpx.index(b"<sat>", gpx.index(b"<trkpt", gpx.index(b"<trkpt") + 1))
    gpx = gpx[:k] + b"<sat>-inf</sat>" + gpx[gpx.index(b"</sat>", k) + 6 :]
    msg = _refused(_write(work / "sat.gpx", gpx), read_log)
    assert msg.endswith("trackpoint 2: <sat> '-inf' is not a number (GPX: an integer)"), msg


def test_an_nmea_position_out_of_range_under_a_right_checksum_is_skipped(work: Path) -> None:
    """A latitude of 91 degrees under a right checksum refused the whole log, where the NMEA
    reader skips every other corrupt field; 75 minutes were read as 1.25 degrees more."""
    from .logs import nmea

    base = read_log(_write(work / "base.nmea", source("regensburg.nmea")))
    lines = source("regensburg.nmea").decode().splitlines()
    # lines 102 and 104: the GGA (whose position an epoch takes) of two epochs
    assert lines[101].startswith("$GPGGA") and lines[103].startswith("$GPGGA")
    for i, lat in ((101, "9115.0000"), (103, "4975.5940")):
        f = lines[i][1 : lines[i].index("*")].split(",")
        f[2] = lat
        lines[i] = nmea(",".join(f))
    p = _write(work / "lat91.nmea", ("\n".join(lines) + "\n").encode())
    track = read_log(p)
    assert track.skipped == {
        **base.skipped,
        "position out of range (a corrupt field)": 1,
        "malformed field (position, speed, course, height)": 1,
    }, track.skipped
    assert track.first_skipped["position out of range (a corrupt field)"] == 101
    assert track.first_skipped["malformed field (position, speed, course, height)"] == 103
    assert track.n == base.n - 2 and (np.abs(track.lat_deg - 49.03) < 0.05).all()


def _timed_gpx(parts: list[list[tuple[float, str]]]) -> bytes:
    """A recorded GPX: each part a <trk> of (latitude, time) points at 7 E, 100 m up."""
    trks = "".join(
        "<trk><trkseg>"
        + "".join(
            f'<trkpt lat="{lat:.4f}" lon="7.0"><ele>100</ele><time>{t}</time></trkpt>'
            for lat, t in part
        )
        + "</trkseg></trk>"
        for part in parts
    )
    return (
        '<?xml version="1.0"?><gpx version="1.1" creator="t" '
        f'xmlns="http://www.topografix.com/GPX/1/1">{trks}</gpx>'
    ).encode()


def test_a_recorded_route_whose_times_step_back_is_refused_naming_the_point(work: Path) -> None:
    """A Strava export holding a climb, then an earlier descent, was read in file order as the
    road; the import skips the fixes that step back. The route names the point and the rule."""
    climb = [(45.0 + 0.001 * k, f"2020-09-13T12:{30 + k:02d}:00Z") for k in range(5)]
    descent = [(45.004 - 0.001 * k, f"2020-09-13T12:{10 + k:02d}:00Z") for k in range(5)]
    p = _write(work / "strava.gpx", _timed_gpx([climb + descent]))
    msg = _refused(p, read_route_file)
    assert "trackpoint 6: <time> 2020-09-13T12:10:00.000Z is 1440 s before trackpoint 5's" in msg
    assert "hev-ecms import skips the fixes that step back" in msg, msg


def test_a_recorded_routes_tracks_listed_newest_first_are_read_in_time_order(
    work: Path,
) -> None:
    """As the import reads them (segments by their first time): the file's order was the
    road's."""
    first = [(45.0 + 0.001 * k, f"2020-09-13T12:{10 + k:02d}:00Z") for k in range(3)]
    then = [(45.003 + 0.001 * k, f"2020-09-13T12:{20 + k:02d}:00Z") for k in range(3)]
    p = _write(work / "newest_first.gpx", _timed_gpx([then, first]))
    preview = read_route_file(p)
    assert preview.path is not None
    np.testing.assert_allclose(preview.path.latitude_deg, [lat for lat, _ in first + then])


@pytest.mark.parametrize("ele", ["1e308", "-1e6", "18000.5"])
def test_a_height_no_receiver_reports_is_one_error_line(work: Path, ele: str) -> None:
    """A GPX <ele> of 1e308 m was the bag's NavSatFix altitude and the cycle file's."""
    gpx = source("delft.gpx")
    k = gpx.index(b"<ele>", gpx.index(b"<trkpt", gpx.index(b"<trkpt") + 1))
    gpx = gpx[:k] + b"<ele>" + ele.encode() + gpx[gpx.index(b"</ele>", k) :]
    msg = _refused(_write(work / "ele.gpx", gpx), read_log)
    assert f"trackpoint 2: height {float(ele):g} m is not one a GNSS receiver" in msg, msg
    assert "(-1000 .. 18000 m:" in msg, msg


def test_a_cycle_speed_faster_than_any_land_vehicle_is_one_error_line(work: Path) -> None:
    """A cycle row of 1e30 km/h was simulated: 9.4e138 L/100 km, 2.8e26 km."""
    p = _write(work / "fast_cycle.csv", b"time_s,speed_kmh\n0,0\n1,10\n2,1e30\n3,10\n4,0\n")
    msg = _refused(p, read_cycle_csv)
    assert msg.endswith(
        "line 4, column 2 (speed_kmh): speed 1e+30 km/h is faster than any land vehicle has "
        "been driven (1227.985 km/h, ThrustSSC's record): no drive's speed"
    ), msg
    p = _write(work / "record.csv", b"time_s,speed_kmh\n0,0\n1,1227.985\n")
    assert read_cycle_csv(p).speed.max() == pytest.approx(1227.985 / 3.6)


def test_an_nmea_height_out_of_range_under_a_right_checksum_is_skipped(work: Path) -> None:
    """As the NMEA reader skips an epoch's other corrupt fields (a GGA altitude of 1e308 m
    refused the whole log)."""
    from .logs import nmea

    base = read_log(_write(work / "base.nmea", source("regensburg.nmea")))
    lines = source("regensburg.nmea").decode().splitlines()
    f = lines[101][1 : lines[101].index("*")].split(",")
    f[9] = "1e308"
    lines[101] = nmea(",".join(f))
    track = read_log(_write(work / "ele.nmea", ("\n".join(lines) + "\n").encode()))
    assert track.skipped == {**base.skipped, "height out of range (a corrupt field)": 1}
    assert track.first_skipped["height out of range (a corrupt field)"] == 101


def test_a_recorded_tcx_route_whose_times_step_back_is_refused_naming_the_point(
    work: Path,
) -> None:
    """As a recorded GPX track (a TCX activity was read in file order, its times unread)."""
    rows = drive_rows(20, v=12.0)
    rows = rows[:10] + [(t - 600.0, *rest) for t, *rest in rows[10:]]
    p = write_tcx(work / "back.tcx", rows)
    msg = _refused(p, read_route_file)
    assert "trackpoint 11: <Time> 2020-09-13T12:16:50.000Z is 599 s before trackpoint 10's" in msg
    # the import skips those fixes
    assert read_log(p).skipped == {"time not after the previous fix": 10}


def test_a_recorded_csv_route_is_read_in_the_imports_order(work: Path) -> None:
    """A logger's CSV (a time column) was read as a route in file order: one listing the newest
    fix first gave the road backwards, one whose times step back another road than the drive's.
    The import reads the first from its last row and skips the rows that step back."""
    rows = [(1_600_000_000 + 60 * k, 45.0 + 0.001 * k) for k in range(6)]

    def csv(order: list[tuple[int, float]]) -> bytes:
        body = "".join(f"{t},{lat:.4f},7.0,100\n" for t, lat in order)
        return ("time,latitude,longitude,altitude_m\n" + body).encode()

    p = _write(work / "newest_first.csv", csv(rows[::-1]))
    preview = read_route_file(p)
    assert preview.path is not None
    np.testing.assert_allclose(preview.path.latitude_deg, [lat for _, lat in rows])
    np.testing.assert_allclose(read_log(p).lat_deg, [lat for _, lat in rows])
    p = _write(work / "back.csv", csv(rows[3:] + rows[:3]))
    msg = _refused(p, read_route_file)
    assert "line 5: time 2020-09-13T12:26:40.000Z is 300 s before line 4's" in msg, msg


@pytest.mark.parametrize("fmt", ["gpx", "fit", "csv"])
def test_fixes_at_latitude_0_longitude_0_are_skipped_and_counted(work: Path, fmt: str) -> None:
    """A logger's placeholder for no fix (0 N 0 E: open sea) was the bag's position for the
    first 5 fixes, listed as one jump."""
    from .logs import write_gpx

    rows = [
        (t, 0.0, 0.0, h, v) if k < 5 else (t, la, lo, h, v)
        for k, (t, la, lo, h, v) in enumerate(drive_rows(60, v=12.0))
    ]
    p = work / f"null.{fmt}"
    if fmt == "gpx":
        write_gpx(p, rows)
    elif fmt == "fit":
        write_fit(p, rows)
    else:
        body = "".join(f"{t},{la},{lo},{v}\n" for t, la, lo, _, v in rows)
        p.write_text("time,latitude,longitude,speed_mps\n" + body)
    drive = build_drive(read_log(p), RULES)
    reason = "position 0, 0 (a logger's placeholder for no fix: open sea, no road)"
    assert drive.summary.skipped == {reason: 5} and drive.summary.fixes == 55
    assert drive.summary.first_skipped[reason] == (2 if fmt == "csv" else 1)
    assert not drive.summary.jumps and (drive.lat_deg > 50).all()


def test_a_route_point_at_latitude_0_longitude_0_is_refused_naming_it(work: Path) -> None:
    """A recorded track's placeholder fix at 0, 0 put 2 x 5 700 km of open sea in the road."""
    lines = source("delft.gpx").splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if b"<trkpt" in ln and i > 100)
    lines[k] = re.sub(rb'lat="[^"]*" lon="[^"]*"', b'lat="0" lon="0"', lines[k])
    number = sum(b"<trkpt" in ln for ln in lines[: k + 1])
    msg = _refused(_write(work / "null.gpx", b"".join(lines)), read_route_file)
    assert msg.endswith(
        f"trackpoint {number}: position 0, 0 (a logger's placeholder for no fix: open sea, no "
        "road); hev-ecms import skips such fixes, a route has no place there: remove the point"
    ), msg
