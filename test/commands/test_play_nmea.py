"""`hev-ecms play-nmea`'s epochs: the log's own fixes where an epoch falls on one, linear between
them, at the rate asked, nothing inside a dropout (the log read by the project's NMEA reader;
test/data/drives/genivi_munich_petuelring.nmea, MPL-2.0, see the README there)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hev_ecms_ros.commands.play_nmea import drive_epochs
from hev_ecms_ros.gnsslog import read_log
from test.conftest import REPO

NMEA = REPO / "test" / "data" / "drives" / "genivi_munich_petuelring.nmea"


def test_epochs_at_5hz_are_the_logs_fixes_on_whole_seconds_and_between_them() -> None:
    epochs = drive_epochs(str(NMEA), 5.0)
    t = np.array([e.t_s for e in epochs])
    assert np.allclose(np.diff(t[:50]), 0.2)  # 5 Hz from the start
    track = read_log(NMEA)
    tt = (track.time_ns - track.time_ns[0]) / 1e9
    lat = {round(float(a), 3): float(b) for a, b in zip(tt, track.lat_deg, strict=True)}
    on_fix = [e for e in epochs[:500] if round(e.t_s, 3) in lat]
    assert len(on_fix) >= 90  # every fifth epoch of the first 100 s sits on a 1 Hz fix
    assert all(abs(e.lat_deg - lat[round(e.t_s, 3)]) < 1e-9 for e in on_fix)
    # between two fixes a second apart: within their latitudes
    for e in epochs[1:200:5]:
        k = int(np.searchsorted(tt, e.t_s)) - 1
        lo, hi = sorted((track.lat_deg[k], track.lat_deg[k + 1]))
        assert lo - 1e-12 <= e.lat_deg <= hi + 1e-12
    # the real-time length: the log's own duration, five epochs a second
    assert abs(t[-1] - tt[-1]) < 0.2 + 1e-9 and len(epochs) <= 5 * tt[-1] + 1


def _demands(epochs: list, seed: int, jitter_ns: int, vel_after_ns: int) -> list[tuple]:
    """The history step's demand samples of ``epochs`` published as play-nmea does (fix, then
    velocity), stamped on a clock with up to ±jitter_ns of jitter, the velocity vel_after_ns
    after its fix (a driver stamps each NMEA sentence as it reads it)."""
    from hev_ecms_ros.core.onboard import DemandSample, GnssHistory

    rng = np.random.default_rng(seed)
    h = GnssHistory.from_config(60.0, 1.0, pair_tolerance_s=0.05)
    out = []
    t0 = 1_700_000_000 * 10**9
    for e in epochs:
        ns = t0 + round(e.t_s * 1e9) + int(rng.integers(-jitter_ns, jitter_ns + 1))
        events = h.add_fix(ns, e.height_m, e.status, e.lat_deg, e.lon_deg)
        events += h.add_velocity(ns + vel_after_ns, (e.east_mps, e.north_mps, 0.0))
        out += [(d.k, d.speed, d.accel, d.slope) for d in events if isinstance(d, DemandSample)]
    return out


def test_receivers_faster_than_10hz_give_the_1hz_logs_samples() -> None:
    """play-nmea's epochs at 20, 25 and 50 Hz (the log's own fixes on whole seconds, linear
    between) through the history step with a driver's clock (±2 ms per stamp, the velocity
    3 ms after its fix): every model sample is the log's fix of that second, as at 1 Hz (the
    fix nearest each grid time is the one on the whole second: its neighbours are 20-50 ms
    away); the demands equal the 1 Hz ones sample for sample."""
    reference = _demands(drive_epochs(str(NMEA), 1.0)[:300], 1, 2_000_000, 3_000_000)
    assert len(reference) >= 290
    for hz in (20.0, 25.0, 50.0):
        epochs = [e for e in drive_epochs(str(NMEA), hz) if e.t_s < 300.0]
        fast = _demands(epochs, 2, 2_000_000, 3_000_000)
        n = min(len(reference), len(fast))
        assert n >= len(reference) - 1, (hz, len(fast), len(reference))
        assert fast[:n] == reference[:n], hz


def test_a_log_named_txt_or_log_is_played_as_nmea(tmp_path: Path) -> None:
    """A logger's own file name (drive.txt, u-blox .ubx, .log): play-nmea takes NMEA only and
    has no --format, so the name does not decide (the same epochs as the .nmea file)."""
    want = [e.t_s for e in drive_epochs(str(NMEA), 1.0)[:30]]
    for name in ("drive.txt", "drive.log", "drive.ubx"):
        p = tmp_path / name
        p.write_bytes(NMEA.read_bytes())
        assert [e.t_s for e in drive_epochs(str(p), 1.0)[:30]] == want, name


def test_epochs_have_no_height_where_the_log_gives_none(tmp_path: Path) -> None:
    """A receiver logging its height (GGA) only at the start, RMC alone afterwards (a kart
    logger's file): the epochs after the last height carry none (NaN, what the offline import
    of the log gives the graph: ``nonfinite_altitude``), not the last height held; between two
    heights they are linear, on a fix its own."""
    from test.gnsslog.logs import drive_rows, write_nmea

    # 1 Hz, due north at 10 m/s, climbing 1 m per fix (GGA gives heights to 0.1 m)
    rows = [(t, la, lo, 20.0 + k, v) for k, (t, la, lo, _, v) in enumerate(drive_rows(20))]
    lines = write_nmea(tmp_path / "rmc.nmea", rows).read_text().splitlines()
    # RMC + GGA for the first 4 fixes, then RMC only
    kept = [s for i, s in enumerate(lines) if i < 8 or s.startswith("$GPRMC")]
    p = tmp_path / "rmc_only.nmea"
    p.write_text("\n".join(kept) + "\n", encoding="ascii")
    epochs = drive_epochs(str(p), 5.0)
    height = {round(e.t_s, 3): e.height_m for e in epochs}
    assert height[0.0] == rows[0][3] and height[3.0] == rows[3][3]
    assert abs(height[1.4] - (rows[1][3] + 0.4 * (rows[2][3] - rows[1][3]))) < 1e-9
    after = [e.height_m for e in epochs if e.t_s > 3.0]
    assert after and np.isnan(after).all(), after[:6]
