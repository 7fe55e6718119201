"""Variable-rate logs (Garmin's "smart recording": a point only where speed or direction
changes, 1-7 s apart): a step over which the fixes say the vehicle went straight at speeds
linear between its ends is interpolated at the log's step, not a dropout; a step whose fixes
say something is missing (a standstill inside it, a bend) stays a dropout.

Known truth: a 1 Hz track integrated from a speed and heading profile, thinned the way a
smart recorder thins it (a point kept when the speed moved more than ``DV`` or the heading more
than ``DH`` from the last kept point, or ``MAX_STEP`` s passed), and a real 1 Hz car drive
(the shipped Munich log) thinned the same way, its left-out fixes the reference."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.gnsslog import GnssTrack, ImportRules, build_drive, read_log

from .logs import RULES, T0, write_gpx

DRIVES = Path(__file__).resolve().parents[1] / "data" / "drives"
DV = 0.5  # m/s: the speed change that makes the recorder keep a point
DH = 5.0  # degrees: the heading change that does
MAX_STEP = 7  # s: the longest step it leaves


def _truth() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """1 Hz, 400 s: from rest to 20 m/s at 1.5 m/s^2, cruise with a 90 deg bend (3 deg/s) and
    a slow speed swell, braking at 2 m/s^2 to a 20 s standstill, away again to 12 m/s.
    Returns t (s), speed (m/s), heading (deg) and east/north (m)."""
    t = np.arange(400.0)
    v = np.minimum(1.5 * t, 20.0) + 2.0 * np.sin(2 * np.pi * t / 120.0) * (t > 20)
    brake = (t >= 250) & (t < 262)
    v = np.where(brake, np.maximum(v[250] - 2.0 * (t - 250), 0.0), v)
    v = np.where((t >= 262) & (t < 282), 0.0, v)
    v = np.where(t >= 282, np.minimum(1.0 * (t - 282), 12.0), v)
    heading = np.clip((t - 100.0) * 3.0, 0.0, 90.0)
    rad = np.radians(heading)
    east = np.concatenate([[0.0], np.cumsum((v[:-1] + v[1:]) / 2 * np.sin(rad[:-1]))])
    north = np.concatenate([[0.0], np.cumsum((v[:-1] + v[1:]) / 2 * np.cos(rad[:-1]))])
    return t, v, heading, np.vstack([east, north])


def _thin(speed: np.ndarray, heading: np.ndarray) -> list[int]:
    """The points a smart recorder keeps (indices of a 1 Hz track)."""
    keep = [0]
    for k in range(1, speed.size - 1):
        j = keep[-1]
        turn = abs((heading[k] - heading[j] + 180.0) % 360.0 - 180.0)
        if abs(speed[k] - speed[j]) > DV or turn > DH or k - j >= MAX_STEP:
            keep.append(k)
    return [*keep, speed.size - 1]


def _bound(speed: np.ndarray, keep: list[int]) -> np.ndarray:
    """Per second, the most a speed linear between the kept points around it can be off: the
    true speed is within DV of the kept point before (else the recorder had kept it) and the
    line lies between the two kept speeds."""
    out = np.zeros(speed.size)
    for a, b in itertools.pairwise(keep):
        out[a:b] = DV + abs(speed[b] - speed[a])
    return out


def _rows(t: np.ndarray, v: np.ndarray, en: np.ndarray, keep: list[int]) -> list[tuple]:
    lat0, lon0 = 51.0, 5.0
    m_per_deg_lat = 111_250.0  # logs.drive_rows' scale; the rule works on the geodesics
    m_per_deg_lon = m_per_deg_lat * math.cos(math.radians(lat0))
    return [
        (T0 + t[k], lat0 + en[1, k] / m_per_deg_lat, lon0 + en[0, k] / m_per_deg_lon, 20.0, v[k])
        for k in keep
    ]


def test_a_smart_recording_track_is_a_log_not_a_sequence_of_dropouts(tmp_path: Path) -> None:
    """Steps of 1-7 s: no dropout; a sample at every second of the truth (the standstill filled
    as a stop, the rest interpolated); each interpolated speed within the bound the recorder's
    rule gives, each position within the fixes' 2 x 9 m accuracy of the truth."""
    t, v, heading, en = _truth()
    keep = _thin(v, heading)
    steps = np.diff(keep)
    assert steps.min() == 1 and steps.max() == MAX_STEP and steps.mean() > 2.0
    drive = build_drive(read_log(write_gpx(tmp_path / "smart.gpx", _rows(t, v, en, keep))), RULES)
    s = drive.summary
    assert not s.dropouts, s.dropouts
    assert s.step_s == 1.0 and len(s.bridged) > 0 and s.stops
    np.testing.assert_array_equal(drive.time_ns, [round((T0 + x) * 1e9) for x in t])
    assert np.all(np.abs(drive.speed_mps - v) <= _bound(v, keep) + 1e-3)
    ref = _rows(t, v, en, list(range(t.size)))
    lat = np.array([r[1] for r in ref])
    lon = np.array([r[2] for r in ref])
    north_m = (drive.lat_deg - lat) * 111_250.0
    east_m = (drive.lon_deg - lon) * 111_250.0 * math.cos(math.radians(51.0))
    assert np.hypot(north_m, east_m).max() <= 2 * RULES.stop_displacement_m


def test_a_step_hiding_a_standstill_or_a_bend_stays_a_dropout(tmp_path: Path) -> None:
    """The same track with every point from 240 s to 290 s lost (the braking, the 20 s stand
    and the start, 50 s): the distance between its fixes is far short of the end speeds held
    over it. And with the points of the bend (100-130 s) lost: the chord is shorter than the
    path. Both are dropouts; nothing is invented there."""
    t, v, heading, en = _truth()
    keep = _thin(v, heading)
    for lost in ((240, 290), (100, 130)):
        kept = [k for k in keep if not lost[0] < k < lost[1]]
        p = write_gpx(tmp_path / f"lost{lost[0]}.gpx", _rows(t, v, en, kept))
        drive = build_drive(read_log(p), RULES)
        (gap,) = drive.summary.dropouts
        a = max(k for k in kept if k <= lost[0])
        b = min(k for k in kept if k >= lost[1])
        assert gap.duration_s == pytest.approx(b - a)
        inside = (drive.time_ns > (T0 + a) * 1e9) & (drive.time_ns < (T0 + b) * 1e9)
        assert not inside.any()


def test_positions_only_the_ends_speeds_are_the_steps_around(tmp_path: Path) -> None:
    """Without the log's speeds, the speeds at a step's ends are the mean speeds of the steps
    before and after it: the cruise and the bend of the thinned track are interpolated, no
    dropout, every sample's time on the 1 s grid."""
    t, v, heading, en = _truth()
    keep = _thin(v, heading)
    rows = _rows(t, v, en, keep)
    drive = build_drive(read_log(write_gpx(tmp_path / "p.gpx", rows, speed=False)), RULES)
    assert drive.summary.speed_from == "positions"
    assert not drive.summary.dropouts
    np.testing.assert_array_equal(drive.time_ns, [round((T0 + x) * 1e9) for x in t])


def _subset(track: GnssTrack, keep: list[int]) -> GnssTrack:
    fields = ("time_ns", "lat_deg", "lon_deg", "height_m", "speed_mps", "course_deg", "status")
    idx = np.asarray(keep)
    return dataclasses.replace(track, **{f: getattr(track, f)[idx] for f in (*fields, "line")})


def test_a_real_1_hz_drive_thinned_as_a_smart_recorder_does_is_rebuilt_within_the_bound(
    rules: ImportRules,
) -> None:
    """Munich (NMEA RMC + GGA at 1 Hz, a car in town, with the log's speeds and courses)
    thinned by the smart recorder's rule on its own speeds and courses: 1-7 s steps. Every
    left-out fix outside a dropout comes back as a sample at its time, its speed within the
    rule's bound of the logged one. A dropout is left only where the log contradicts itself:
    over each, its own 1 Hz fixes moved more than the accuracy of two fixes (2 x 9 m) farther
    than its own speeds integrated (the receiver settling, multipath in town). Read by the gap
    rule alone, 141 of its 207 steps over 1.5 s were dropouts (444 s of the 1197 s)."""
    from hev_ecms_ros.core.geodesy import geodesic

    full = read_log(DRIVES / "genivi_munich_petuelring.nmea")
    keep = _thin(full.speed_mps, full.course_deg)
    steps = np.diff(full.time_ns[keep]) / 1e9
    assert steps.max() == MAX_STEP and steps.mean() > 1.5 and (steps > 1.5).sum() == 207
    drive = build_drive(_subset(full, keep), rules)
    assert 0 < len(drive.summary.dropouts) < 10
    t = (full.time_ns - full.time_ns[0]) / 1e9
    _, step_m = geodesic(full.lat_deg[:-1], full.lon_deg[:-1], full.lat_deg[1:], full.lon_deg[1:])
    for d in drive.summary.dropouts:
        a = int(np.searchsorted(full.time_ns, d.start_ns))
        b = int(np.searchsorted(full.time_ns, d.start_ns + round(d.duration_s * 1e9)))
        moved = step_m[a:b].sum()
        v = full.speed_mps[a : b + 1]
        driven = np.sum((v[:-1] + v[1:]) / 2 * np.diff(t[a : b + 1]))
        assert moved - driven > 2 * rules.stop_displacement_m, (d, moved, driven)
    at = np.searchsorted(drive.time_ns, full.time_ns)
    found = at < drive.n
    found[found] &= drive.time_ns[at[found]] == full.time_ns[found]
    gone = sum(d.duration_s for d in drive.summary.dropouts)
    assert found.sum() >= full.n - gone - len(drive.summary.dropouts)
    # the samples of the interpolated steps (a stop's are filled at speed 0: the stop rule)
    inside = np.zeros(full.n, dtype=bool)
    for b in drive.summary.bridged:
        inside |= (full.time_ns > b.start_ns) & (full.time_ns < b.start_ns + b.duration_s * 1e9)
    assert (found & inside).sum() > 200  # of the 606 left out
    bound = _bound(full.speed_mps, keep)
    sel = found & inside
    err = np.abs(drive.speed_mps[at[sel]] - full.speed_mps[sel])
    assert np.all(err <= bound[sel] + 1e-9)


@pytest.fixture(scope="module")
def rules() -> ImportRules:
    return ImportRules.from_config()


def test_a_step_across_the_antimeridian_is_interpolated_the_short_way(tmp_path: Path) -> None:
    """Due east along the equator at 20 m/s across 180 deg, fix 5 left out: the sample put
    back lies between its neighbours (the 40 m step), not across the globe at 0 deg; no fix
    is a stray one off its neighbours' line (that line also taken the short way)."""
    deg = 20.0 / 111_319.5  # degrees of longitude per 20 m at the equator
    rows = [
        (T0 + k, 0.0, (179.99995 + (k - 5) * deg + 180.0) % 360.0 - 180.0, 5.0, 20.0)
        for k in range(10)
    ]
    drive = build_drive(read_log(write_gpx(tmp_path / "am.gpx", [*rows[:5], *rows[6:]])), RULES)
    assert len(drive.summary.bridged) == 1 and drive.n == 10 and not drive.summary.jumps
    assert drive.lon_deg[5] == pytest.approx(rows[5][2], abs=1e-7)
