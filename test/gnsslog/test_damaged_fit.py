"""FIT files as devices and copies leave them damaged: cut short (a device that lost power or
crashed mid-activity: no final CRC, the last message partial), a flipped CRC byte, a flipped
data byte. The import reads every complete message before the damage and says on one summary
line what was lost and where; a file without a complete data message is one error line.

The files are written by the tests' FIT encoder (``logs.write_fit``), whose layout the FIT
protocol fixes: a 14-byte header, one definition message (1 header byte, 5 fixed bytes, 3 bytes
per field: 5 fields), data messages of 1 header byte + 5 four-byte fields, a 2-byte CRC. The
fixes expected up to a cut are counted from that layout, not from the reader."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.gnsslog import build_drive, read_log
from hev_ecms_ros.gnsslog.drive import summary_text

from ..conftest import run_cli
from .logs import RULES, drive_rows, write_fit

HEADER = 14
DEFINITION = 1 + 5 + 3 * 5
MESSAGE = 1 + 5 * 4
CRC = 2
N = 12
ROWS = drive_rows(N)


def _iso(t: float) -> str:
    return dt.datetime.fromtimestamp(t, tz=dt.UTC).strftime("%Y-%m-%dT%H:%M:%S.000Z")


@pytest.fixture(scope="module")
def fit_bytes(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    data = write_fit(tmp_path_factory.mktemp("fit") / "a.fit", ROWS).read_bytes()
    assert len(data) == HEADER + DEFINITION + N * MESSAGE + CRC
    return data


def _one_error_line(exc: pytest.ExceptionInfo[ValueError], path: Path) -> str:
    msg = str(exc.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg, msg
    return msg


def _assert_fixes(track_t_ns: np.ndarray, lat: np.ndarray, rows: list[tuple[float, ...]]) -> None:
    np.testing.assert_array_equal(track_t_ns, [round(r[0] * 1e9) for r in rows])
    np.testing.assert_allclose(lat, [r[1] for r in rows], atol=1e-7)  # a semicircle: 8.4e-8 deg


def test_a_file_cut_at_every_byte_gives_the_fixes_before_the_cut_or_one_error_line(
    tmp_path: Path, fit_bytes: bytes
) -> None:
    """Every cut from byte 0 to one short of the end: the messages complete before the cut
    (counted from the layout) are the fixes; the summary's one Damaged line names the byte
    decoding stopped at, the messages read, the size the header announced and the last fix;
    fewer than 2 complete messages (a drive needs 2) is one error line naming the file."""
    p = tmp_path / "cut.fit"
    imported = refused = 0
    for cut in range(len(fit_bytes)):
        p.write_bytes(fit_bytes[:cut])
        m = min(max((cut - HEADER - DEFINITION) // MESSAGE, 0), N)
        if m < 2:
            with pytest.raises(ValueError) as exc:
                read_log(p)
            msg = _one_error_line(exc, p)
            assert "not a valid FIT file" in msg or "a drive needs at least 2" in msg, msg
            refused += 1
            continue
        track = read_log(p)
        _assert_fixes(track.time_ns, track.lat_deg, ROWS[:m])
        end = HEADER + DEFINITION + m * MESSAGE
        assert f"decoded up to byte {end} of {cut}" in track.damage, (cut, track.damage)
        assert f"{m} complete data message(s) before it read" in track.damage
        in_crc = cut >= len(fit_bytes) - CRC  # every message read, the CRC missing or cut
        assert (f"its header announces {len(fit_bytes)} bytes" in track.damage) != in_crc
        assert ("into its 2-byte CRC" in track.damage) == (cut == len(fit_bytes) - 1)
        assert ("the file ends before its CRC" in track.damage) == (cut == len(fit_bytes) - CRC)
        assert "no CRC to check the data read against" in track.damage
        assert f"the last fix read: {_iso(ROWS[m - 1][0])}, message {m}" in track.damage
        drive = build_drive(track, RULES)
        damaged = [ln for ln in summary_text(drive).splitlines() if ln.startswith("Damaged:")]
        assert len(damaged) == 1 and track.damage in damaged[0]
        imported += 1
    assert imported == len(fit_bytes) - (HEADER + DEFINITION + 2 * MESSAGE)
    assert refused == HEADER + DEFINITION + 2 * MESSAGE


def test_a_sound_file_has_no_damage_line(tmp_path: Path, fit_bytes: bytes) -> None:
    p = tmp_path / "a.fit"
    p.write_bytes(fit_bytes)
    track = read_log(p)
    assert track.damage == "" and track.n == N
    assert "Damaged:" not in summary_text(build_drive(track, RULES))


@pytest.mark.parametrize("byte", [0, 1])
def test_a_flipped_crc_byte_imports_every_fix_and_says_the_crc_does_not_match(
    tmp_path: Path, fit_bytes: bytes, byte: int
) -> None:
    data = bytearray(fit_bytes)
    data[-CRC + byte] ^= 0xFF
    p = tmp_path / "crc.fit"
    p.write_bytes(bytes(data))
    track = read_log(p)
    _assert_fixes(track.time_ns, track.lat_deg, ROWS)
    assert track.damage.startswith(f"the CRC at byte {len(fit_bytes) - CRC} (0x")
    assert "does not match the data before it" in track.damage


def test_a_flipped_byte_in_any_data_message_keeps_every_other_fix(
    tmp_path: Path, fit_bytes: bytes
) -> None:
    """Each byte of each data message flipped (xor 0xFF) in turn. A flipped message header
    (local message 0 -> 15, never defined) ends decoding there: the fixes before it are
    imported. A flipped field byte corrupts that message's fix only: every other fix is
    imported as logged (a time out of order with its neighbours, a position out of range are
    skipped in a damaged file), or, where the corrupt fix is kept as a position jump or a gap,
    the import says so; never an exception but a one-line ValueError, and that only where the
    corrupt time would make a fix alone a drive (a gap longer than a driver's break) that is
    not within one step's reach of its neighbour (else it is skipped as a clock glitch)."""
    p = tmp_path / "flip.fit"
    split = 0
    for k in range(N):
        start = HEADER + DEFINITION + k * MESSAGE
        for byte in range(start, start + MESSAGE):
            data = bytearray(fit_bytes)
            data[byte] ^= 0xFF
            p.write_bytes(bytes(data))
            try:
                track = read_log(p)
                build_drive(track, RULES)
            except ValueError as exc:
                msg = str(exc)
                assert msg.startswith(f"{p}: ") and "\n" not in msg, msg
                # a message header flipped early (under 2 fixes before it), or a drive split
                assert (byte == start and k < 2) or "drives, fixes more than a driver's break" in (
                    msg
                ), (byte, msg)
                split += "drives" in msg
                continue
            assert "does not match the data before it" in track.damage or byte == start
            if byte == start:  # the message header: decoding stops before message k + 1
                _assert_fixes(track.time_ns, track.lat_deg, ROWS[:k])
                assert f"decoded up to byte {start} of {len(fit_bytes)}" in track.damage
                continue
            others = [r for j, r in enumerate(ROWS) if j != k]
            got = {int(t): float(la) for t, la in zip(track.time_ns, track.lat_deg, strict=True)}
            for t, la, *_ in others:
                assert got.get(round(t * 1e9)) == pytest.approx(la, abs=1e-7), (byte, got)
    # a time flipped far back (the first fix) or ahead (the last), no neighbour on that side to
    # judge it by, would split the drive; its position is a step from its neighbour's, so it is
    # skipped as a clock glitch (here the first fix's two middle timestamp bytes, 9.7 h and 98
    # days back; the last fix's flips put it before the previous fix, past 2038 or 4 min
    # ahead) and no flip splits the drive
    assert split == 0, split


def test_a_flipped_header_or_definition_byte_is_an_import_or_one_error_line(
    tmp_path: Path, fit_bytes: bytes
) -> None:
    """The header and the definition (which every data message is decoded by): a flipped byte
    there may leave nothing readable (fitdecode fails, with its own TypeError on some); the
    import is then one error line naming the file, never an exception of another kind."""
    p = tmp_path / "flip.fit"
    for byte in range(HEADER + DEFINITION):
        data = bytearray(fit_bytes)
        data[byte] ^= 0xFF
        p.write_bytes(bytes(data))
        try:
            build_drive(read_log(p), RULES)
        except ValueError as exc:
            assert str(exc).startswith(f"{p}: ") and "\n" not in str(exc), (byte, str(exc))


def test_the_command_imports_a_cut_file_and_prints_the_damage(
    tmp_path: Path, fit_bytes: bytes
) -> None:
    cut = HEADER + DEFINITION + 7 * MESSAGE + 5
    p = tmp_path / "cut.fit"
    p.write_bytes(fit_bytes[:cut])
    r = run_cli("import", str(p), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    (line,) = [ln for ln in r.stdout.splitlines() if ln.startswith("Damaged:")]
    assert f"decoded up to byte {cut - 5} of {cut}" in line and "7 complete data message" in line
    assert "Samples:           7 " in r.stdout


def test_a_file_without_a_complete_data_message_is_one_error_line_and_exit_2(
    tmp_path: Path, fit_bytes: bytes
) -> None:
    p = tmp_path / "head.fit"
    p.write_bytes(fit_bytes[: HEADER + DEFINITION + MESSAGE - 1])
    r = run_cli("import", str(p), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith(f"hev-ecms import: error: {p}: message 1: not a valid FIT file")
    assert "no complete data message" in line


@pytest.mark.parametrize("with_crc", [False, True])
def test_a_file_whose_header_gives_data_size_0_is_read_to_its_end(
    tmp_path: Path, fit_bytes: bytes, with_crc: bool
) -> None:
    """A file its device never closed: the header's data size (bytes 4-7) and its CRC are 0
    (Garmin Edge 1000 files: github.com/polyvertex/fitdecode/issues/27), the data intact,
    with or without the file CRC. Every fix is read; the Damaged line says how the size was
    taken."""
    from .logs import fit_crc

    body = fit_bytes[HEADER:-CRC]
    data = fit_bytes[:4] + bytes(4) + fit_bytes[8:12] + bytes(2) + body
    if with_crc:
        data += fit_crc(data).to_bytes(2, "little")
    p = tmp_path / "open.fit"
    p.write_bytes(data)
    track = read_log(p)
    _assert_fixes(track.time_ns, track.lat_deg, ROWS)
    assert track.damage.startswith(
        f"its header gives a data size of 0 (a file its device never closed: the size is "
        f"written at the end), read as the {len(body)} bytes up to the file's end"
    )
    assert ("and its CRC" in track.damage) == with_crc
    assert ("no CRC to check" in track.damage) != with_crc
    assert "cut short" not in track.damage
