"""`hev-ecms play-nmea`'s epochs: the log's own fixes where an epoch falls on one, linear between
them, at the rate asked, nothing inside a dropout (the log read by the project's NMEA reader;
test/data/drives/genivi_munich_petuelring.nmea, MPL-2.0, see the README there)."""

from __future__ import annotations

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
