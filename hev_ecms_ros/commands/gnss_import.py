"""`hev-ecms import FILE --out DIR`: a real drive's GNSS log as a GNSS bag and a cycle file.

The log (GPX, NMEA 0183, FIT, TCX or CSV: :mod:`hev_ecms_ros.gnsslog.readers` says what each
reader takes) becomes ``DIR``, a rosbag2 directory as ``ros2 bag record`` of a receiver driver
holds it: /gnss/fix (sensor_msgs/NavSatFix) and /gnss/vel (geometry_msgs/TwistStamped, ENU) per
sample, stamped and logged at the log's own UTC times, with the log's positions; logger gaps
that hide a stop filled in, dropouts left as gaps (:mod:`hev_ecms_ros.gnsslog.drive`). Beside
the bag's files ``DIR/<name>.csv`` is the cycle file ``--cycle`` reads (time_s from 0,
speed_kmh, altitude_m; the reader resamples it to 1 s and interpolates linearly across a
dropout). ``hev-ecms launch --bag DIR`` plays the bag, ``hev-ecms bag-info DIR`` reads it.
The summary says what was done; a log that cannot be read is one error line (exit 2).
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any


def import_log(
    log: str | Path,
    out: str | Path,
    fmt: str | None = None,
    overwrite: bool = False,
    drive: int | None = None,
) -> str:
    """Import ``log`` (its ``drive``-th drive, from 1, when it holds several) into the bag
    directory ``out``; the summary text."""
    from hev_ecms_ros.bag.gnss import write_drive_bag
    from hev_ecms_ros.core.cycles import write_cycle_csv
    from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log
    from hev_ecms_ros.gnsslog.drive import summary_text

    out = Path(out)
    if out.exists() and not overwrite:
        raise ValueError(f"output {out} already exists (give --overwrite to replace the bag)")
    imported = build_drive(read_log(log, fmt), ImportRules.from_config(), drive)
    bag = write_drive_bag(imported, out, overwrite=overwrite)
    t, v, h = imported.cycle_columns()
    cycle = write_cycle_csv(
        out / f"{out.name}.csv",
        t,
        v,
        h,
        (
            f"imported by hev-ecms import from {Path(log).name} ({imported.format})"
            + (f", drive {drive}" if drive is not None else ""),
            f"{imported.summary.fixes} fixes + {imported.summary.filled} filled in "
            f"{len(imported.summary.stops)} stop(s)"
            + (
                f" + {imported.summary.interpolated} interpolated in "
                f"{len(imported.summary.bridged)} variable-rate step(s)"
                if imported.summary.bridged
                else ""
            )
            + f"; {len(imported.summary.dropouts)} dropout(s) left as gaps (the reader "
            "interpolates across them)",
            *([f"damaged file: {imported.summary.damage}"] if imported.summary.damage else []),
            f"altitude_m: {imported.height_ref} heights"
            + ("" if h is None else "; heights missing at a sample linear in time"),
        ),
    )
    return summary_text(imported, bag, cycle)


def _cmd_import(args: argparse.Namespace) -> int:
    print(import_log(args.file, args.out, args.format, args.overwrite, args.drive))
    return 0


def _plain(rst: str) -> str:
    """A docstring paragraph as terminal text: ``x`` and :role:`x` become x."""
    return re.sub(r"``([^`]+)``", r"\1", re.sub(r":\w+:`([^`]+)`", r"\1", rst))


def register(subparsers: Any) -> None:
    from hev_ecms_ros.gnsslog.readers import FORMATS

    p = subparsers.add_parser(
        "import",
        help="a GNSS log (GPX, NMEA, FIT, TCX, CSV) as a GNSS bag and a cycle file",
        description=_plain(__doc__.split("\n\n")[1]) if __doc__ else None,
    )
    p.add_argument("file", help="the log: .gpx, .nmea, .fit, .tcx or .csv (or give --format)")
    p.add_argument("--out", required=True, help="the bag directory to write")
    p.add_argument("--format", choices=FORMATS, help="the log's format (default: its extension)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out bag")
    p.add_argument(
        "--drive",
        type=int,
        metavar="N",
        help="of a log that holds several drives (fixes more than a driver's break apart, "
        "config/gnss_import.yaml drive_max_gap_s), the N-th, from 1",
    )
    p.set_defaults(func=_cmd_import)
