"""A receiver clock glitch at an end of a log (seen in FIT files: the first fix stamped hours
back, the last hours ahead): a fix alone, more than a driver's break from its neighbour in time
but within one step's reach of it in space, is skipped and counted, not a drive of its own; the
rest is imported as the file without that fix. A real second drive, a fix out of reach and a run
of two fixes are still drives of their own (the import refuses the log as several)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.gnsslog import build_drive, read_log
from hev_ecms_ros.gnsslog.drive import CLOCK_GLITCH, ImportedDrive, summary_text

from ..conftest import run_cli
from .logs import RULES, T0, Row, drive_rows, iso, write_fit, write_gpx, write_nmea, write_tcx

WRITERS: dict[str, Callable[[Path, Sequence[Row]], Path]] = {
    "fit": write_fit,
    "gpx": write_gpx,
    "nmea": write_nmea,
    "tcx": write_tcx,
}
SUFFIX = {"fit": ".fit", "gpx": ".gpx", "nmea": ".nmea", "tcx": ".tcx"}
HOURS_10 = 10 * 3600.0
ROWS = drive_rows(60)  # 1 Hz, 10 m/s due north: a neighbour is 10 m from a fix


def _shifted(rows: Sequence[Row], k: int, by_s: float) -> list[Row]:
    out = list(rows)
    t, la, lo, h, v = out[k]
    out[k] = (t + by_s, la, lo, h, v)
    return out


def _import(fmt: str, path: Path, rows: Sequence[Row]) -> ImportedDrive:
    return build_drive(read_log(WRITERS[fmt](path.with_suffix(SUFFIX[fmt]), rows)), RULES)


def _assert_same_drive(got: ImportedDrive, want: ImportedDrive) -> None:
    for name in ("time_ns", "lat_deg", "lon_deg", "height_m", "speed_mps", "east_mps"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    for name in ("north_mps", "status", "filled"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    blank = {"skipped": {}, "first_skipped": {}}
    assert dataclasses.replace(got.summary, **blank) == dataclasses.replace(want.summary, **blank)


@pytest.mark.parametrize("fmt", sorted(WRITERS))
@pytest.mark.parametrize(
    ("glitched", "by_s"),
    [((0,), -HOURS_10), ((len(ROWS) - 1,), HOURS_10), ((0, len(ROWS) - 1), 0.0)],
    ids=["first-10h-back", "last-10h-ahead", "both"],
)
def test_a_fix_alone_at_an_end_a_break_away_in_time_but_in_reach_is_skipped(
    tmp_path: Path, fmt: str, glitched: tuple[int, ...], by_s: float
) -> None:
    rows = list(ROWS)
    for k in glitched:
        rows = _shifted(rows, k, by_s or (-HOURS_10 if k == 0 else HOURS_10))
    got = _import(fmt, tmp_path / "glitch", rows)
    assert got.summary.skipped == {CLOCK_GLITCH: len(glitched)}
    assert got.summary.drive_of == (1, 1)
    # the rest as the file without the glitched fix(es) imports it
    rest = [r for k, r in enumerate(ROWS) if k not in glitched]
    want = _import(fmt, tmp_path / "rest", rest)
    assert want.summary.skipped == {}
    _assert_same_drive(got, want)
    assert got.summary.fixes == len(ROWS) - len(glitched)
    text = summary_text(got)
    assert f"Skipped:           {len(glitched)} row(s)" in text
    assert f"{len(glitched)} {CLOCK_GLITCH} (first at line/record " in text


def test_the_command_imports_a_fit_file_whose_first_fix_is_10_hours_back(tmp_path: Path) -> None:
    p = write_fit(tmp_path / "glitch.fit", _shifted(ROWS, 0, -HOURS_10))
    r = run_cli("import", str(p), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    assert f"Log:               {p} (fit, {len(ROWS) - 1} fixes)" in r.stdout
    assert "Skipped:           1 row(s)" in r.stdout
    assert f"1 {CLOCK_GLITCH} (first at line/record 1)" in r.stdout, r.stdout
    assert f"{iso(ROWS[1][0])[:19]}" in r.stdout  # the drive starts at the second fix


def _refused(path: Path, drives: int) -> str:
    with pytest.raises(ValueError, match=f"the log holds {drives} drives") as exc:
        build_drive(read_log(path), RULES)
    return str(exc.value)


@pytest.mark.parametrize("fmt", ["fit", "gpx"])
def test_a_real_second_drive_hours_later_and_km_away_is_still_refused(
    tmp_path: Path, fmt: str
) -> None:
    later = [(t + 5 * 3600.0, la + 0.05, lo, h, v) for t, la, lo, h, v in drive_rows(60)]
    p = WRITERS[fmt](tmp_path / f"two{SUFFIX[fmt]}", [*ROWS, *later])
    assert "choose one with --drive N" in _refused(p, 2)


@pytest.mark.parametrize("fmt", ["fit", "gpx"])
def test_a_fix_a_break_away_and_out_of_one_steps_reach_is_still_a_drive(
    tmp_path: Path, fmt: str
) -> None:
    """5.6 km from its neighbour: 100 s at the top speed, not 1 s."""
    t, la, lo, h, v = ROWS[0]
    rows = [(t - HOURS_10, la - 0.05, lo, h, v), *ROWS[1:]]
    p = WRITERS[fmt](tmp_path / f"far{SUFFIX[fmt]}", rows)
    assert "1 fix(es)" in _refused(p, 2)


def test_two_fixes_a_break_away_are_a_drive_not_a_glitch(tmp_path: Path) -> None:
    rows = _shifted(_shifted(ROWS, 0, -HOURS_10), 1, -HOURS_10)
    assert "2 fix(es)" in _refused(write_fit(tmp_path / "two.fit", rows), 2)


def test_a_fix_a_break_back_but_last_in_the_file_is_not_a_glitch(tmp_path: Path) -> None:
    """A GPX file's second segment, one point 10 h before the first: sorted first by its time,
    but not first in the file's own order, so not a glitch of the first fix."""
    t, la, lo, h, v = ROWS[0]
    p = write_gpx(tmp_path / "late.gpx", [*ROWS, (t - HOURS_10, la, lo, h, v)])
    text = p.read_text(encoding="utf-8")
    last = text.rindex("<trkpt")
    p.write_text(text[:last] + "</trkseg><trkseg>" + text[last:], encoding="utf-8")
    track = read_log(p)
    assert track.time_ns[0] == round((T0 - HOURS_10) * 1e9) and track.line[0] == len(ROWS) + 1
    _refused(p, 2)
