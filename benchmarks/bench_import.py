"""``hev-ecms import`` of a 2-hour 1 Hz GPX (goal: <= 2 s).

The GPX is made deterministically from a real trace: the fixes of
test/data/drives/genivi_z205_chablais.nmea (32 min of motorway and town near Aigle) driven
forward, back, forward, back (positions continuous at each turn), stamped 1 s apart for 7200 s,
with its heights and the log's speeds as a Garmin TrackPointExtension speed, as a car logger
writes a GPX. Timed in this process, after one warm-up import (imports, PROJ), ``ROUNDS``
rounds of: the whole import (read + drive rules + bag + cycle file, ``import_log``) and its
parts; the baseline of the same run is gpxpy's parse of the file alone (the floor any GPX
reader that uses it has). Medians are printed with the load average; nothing is asserted.
"""

from __future__ import annotations

import datetime as dt
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

ROUNDS = 5
DURATION_S = 7200
SOURCE = Path(__file__).resolve().parents[1] / "test" / "data" / "drives"


def make_gpx(path: Path) -> int:
    import numpy as np

    from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log

    drive = build_drive(read_log(SOURCE / "genivi_z205_chablais.nmea"), ImportRules.from_config())
    keep = ~drive.filled & np.isfinite(drive.height_m)
    lat, lon = drive.lat_deg[keep], drive.lon_deg[keep]
    h, v = drive.height_m[keep], drive.speed_mps[keep]
    idx = np.concatenate([np.arange(lat.size), np.arange(lat.size)[::-1]])
    idx = np.resize(idx, DURATION_S)
    t0 = dt.datetime(2024, 5, 1, 8, 0, 0, tzinfo=dt.UTC)
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>\n<gpx version="1.1" creator="bench_import" '
        'xmlns="http://www.topografix.com/GPX/1/1" '
        'xmlns:gpxtpx="http://www.garmin.com/xmlschemas/TrackPointExtension/v2">'
        "<trk><name>2 h</name><trkseg>\n"
    ]
    for k, i in enumerate(idx):
        when = (t0 + dt.timedelta(seconds=k)).strftime("%Y-%m-%dT%H:%M:%SZ")
        parts.append(
            f'<trkpt lat="{lat[i]:.7f}" lon="{lon[i]:.7f}"><ele>{h[i]:.1f}</ele>'
            f"<time>{when}</time><extensions><gpxtpx:TrackPointExtension><gpxtpx:speed>"
            f"{v[i]:.2f}</gpxtpx:speed></gpxtpx:TrackPointExtension></extensions></trkpt>\n"
        )
    parts.append("</trkseg></trk></gpx>\n")
    path.write_text("".join(parts), encoding="utf-8")
    return int(idx.size)


def _timed(fn: Callable[[], object]) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> None:
    import gpxpy

    from hev_ecms_ros.bag.gnss import write_drive_bag
    from hev_ecms_ros.commands.gnss_import import import_log
    from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log

    with tempfile.TemporaryDirectory() as tmp:
        gpx = Path(tmp) / "two_hours.gpx"
        n = make_gpx(gpx)
        size = gpx.stat().st_size
        import_log(gpx, Path(tmp) / "warm", overwrite=True)
        rules = ImportRules.from_config()
        rows: dict[str, list[float]] = {"parse": [], "read": [], "rules": [], "bag": [], "all": []}
        for r in range(ROUNDS):
            text = gpx.read_text(encoding="utf-8")
            rows["parse"].append(_timed(partial(gpxpy.parse, text)))
            rows["read"].append(_timed(partial(read_log, gpx)))
            track = read_log(gpx)
            rows["rules"].append(_timed(partial(build_drive, track, rules)))
            drive = build_drive(track, rules)
            out = Path(tmp) / f"bag{r}"
            rows["bag"].append(_timed(partial(write_drive_bag, drive, out, overwrite=True)))
            whole = partial(import_log, gpx, Path(tmp) / f"all{r}", overwrite=True)
            rows["all"].append(_timed(whole))
        med = {k: statistics.median(v) for k, v in rows.items()}
        load = os.getloadavg()
        print(f"GPX: {n} trackpoints at 1 Hz ({n / 3600:.1f} h), {size / 1e6:.2f} MB")
        print(f"load average: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; {ROUNDS} rounds, medians")
        print(f"  gpxpy.parse alone (baseline): {med['parse']:.3f} s")
        ratio = med["read"] / med["parse"]
        print(f"  read_log (GPX reader):        {med['read']:.3f} s  ({ratio:.2f}x the parse)")
        print(f"  build_drive (rules, geodesy): {med['rules']:.3f} s")
        print(f"  write_drive_bag:              {med['bag']:.3f} s")
        print(
            f"  hev-ecms import, whole:       {med['all']:.3f} s  "
            f"({med['all'] / med['parse']:.2f}x the parse; goal <= 2 s; "
            f"min {min(rows['all']):.3f}, max {max(rows['all']):.3f})"
        )
