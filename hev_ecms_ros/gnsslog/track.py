"""A GNSS track: the fixes of a log as named arrays, and the builder the readers fill.

Times are UTC in integer nanoseconds since the Unix epoch (a log without a date, e.g. NMEA GGA
only, counts from 1970-01-01). Heights keep the log's reference (:data:`HeightReference`):
``ellipsoid`` (WGS-84 ellipsoidal height, what sensor_msgs/NavSatFix.altitude holds: NMEA GGA
altitude + geoid separation), ``msl`` (orthometric, above mean sea level: GPX/TCX/FIT
elevations, GGA without the separation) or ``unknown``; NaN where a fix has none. Speed (m/s
over ground) and course (degrees clockwise from true north) are the log's, NaN where it has none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from hev_ecms_ros.core.geodesy import HEIGHT_BOUNDS, HIGHEST_HEIGHT_M, LOWEST_HEIGHT_M

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
HeightReference = Literal["ellipsoid", "msl", "unknown"]

# the times a GNSS bag holds: a rosbag2 log time is unsigned (ns since the Unix epoch) and a
# header stamp (builtin_interfaces/Time) has int32 seconds, so 1970-01-01 .. 2038-01-19 UTC
LAST_TIME_NS = 2**31 * 1_000_000_000 - 1

# the skipped line's reason for a fix at latitude 0, longitude 0
NULL_ISLAND = "position 0, 0 (a logger's placeholder for no fix: open sea, no road)"

# sensor_msgs/NavSatStatus.status values (the fix kinds a track keeps; NO_FIX is skipped)
STATUS_FIX = 0
STATUS_SBAS_FIX = 1
STATUS_GBAS_FIX = 2


@dataclass(frozen=True)
class GnssTrack:
    """The usable fixes of one log, in time order, and what was skipped (reason -> count)."""

    source: str  # the file
    format: str  # gpx, nmea, fit, tcx, csv
    time_ns: IntArray
    lat_deg: FloatArray
    lon_deg: FloatArray
    height_m: FloatArray
    speed_mps: FloatArray
    course_deg: FloatArray
    status: IntArray  # NavSatStatus.status of each fix
    line: IntArray  # the line (or record) of the log each fix comes from
    height_ref: HeightReference
    skipped: dict[str, int] = field(default_factory=dict)
    first_skipped: dict[str, int] = field(default_factory=dict)  # reason -> first line
    damage: str = ""  # what of a damaged file (cut short, a corrupt byte) was lost, and where
    # what the file says it is when it is a plan, not a drive (a TCX course), for the error of
    # a track no vehicle drove; "" for a log
    planned: str = ""

    @property
    def n(self) -> int:
        return int(self.time_ns.size)


class TrackBuilder:
    """Collects fixes as a reader finds them and checks each (finite, in range, not at 0, 0,
    time order)."""

    def __init__(self, source: str, fmt: str, where: str = "line") -> None:
        self.source = source
        self.format = fmt
        self.where = where  # "line", "record", "trackpoint": what ``line`` counts
        self.rows: list[tuple[int, float, float, float, float, float, int, int]] = []
        self.skipped: dict[str, int] = {}
        self.first_skipped: dict[str, int] = {}
        self.damage = ""  # set by a reader that read a damaged file up to the damage
        self.planned = ""  # set by a reader whose file is a plan (GnssTrack.planned)

    def skip(self, reason: str, line: int) -> None:
        self.skipped[reason] = self.skipped.get(reason, 0) + 1
        self.first_skipped.setdefault(reason, line)

    def error(self, line: int, rule: str) -> ValueError:
        return ValueError(f"{self.source}: {self.where} {line}: {rule}")

    def time_error(self, line: int, time_s: float, time_ns: int | None = None) -> ValueError:
        """The error of a time outside what a GNSS bag holds: ``time_s`` s since the Unix epoch
        (a float: a file's number may be beyond any integer's range, 1e308 s), ``time_ns`` the
        same in ns where it is one."""
        ns = round(time_s * 1e9) if time_ns is None and math.isfinite(time_s * 1e9) else time_ns
        return self.error(
            line,
            f"time {time_s:.17g} s since 1970-01-01 UTC is outside what a GNSS bag "
            "holds (1970-01-01 .. 2038-01-19 UTC: an unsigned log time, int32 stamp seconds)"
            + (
                f" (read as ms it is {_iso(ns // 1000)})"
                if ns is not None and ns > LAST_TIME_NS and 0 <= ns // 1000 <= LAST_TIME_NS
                else ""
            ),
        )

    def add(
        self,
        line: int,
        time_ns: int,
        lat: float,
        lon: float,
        height: float = math.nan,
        speed: float = math.nan,
        course: float = math.nan,
        status: int = STATUS_FIX,
    ) -> None:
        if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
            raise self.error(line, f"latitude {lat!r} is not a number in [-90, 90] degrees")
        if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
            raise self.error(line, f"longitude {lon!r} is not a number in [-180, 180] degrees")
        if lat == 0.0 and lon == 0.0:
            # 0 N 0 E lies in open sea (the Gulf of Guinea, no road): what a logger writes for
            # a fix it does not have; taken, it would be the bag's position there
            self.skip(NULL_ISLAND, line)
            return
        if math.isinf(height) or math.isinf(speed) or math.isinf(course):
            raise self.error(line, "height, speed and course must be finite numbers or absent")
        if not (math.isnan(height) or LOWEST_HEIGHT_M <= height <= HIGHEST_HEIGHT_M):
            raise self.error(
                line,
                f"height {height:g} m is not one a GNSS receiver on a road reports "
                f"({HEIGHT_BOUNDS})",
            )
        if speed < 0:
            raise self.error(line, f"negative speed {speed:g} m/s")
        if not 0 <= time_ns <= LAST_TIME_NS:
            raise self.time_error(line, time_ns / 1e9, time_ns)
        if self.rows and time_ns <= self.rows[-1][0]:
            # a receiver whose clock stepped back (or two fixes of one epoch): the fix cannot be
            # placed in time; it is skipped and counted
            self.skip("time not after the previous fix", line)
            return
        self.rows.append((time_ns, lat, lon, height, speed, course, status, line))

    def build(self, height_ref: HeightReference) -> GnssTrack:
        if len(self.rows) < 2:
            skipped = (
                ", ".join(
                    f"{r} {c} (first at {self.where} {self.first_skipped[r]})"
                    for r, c in self.skipped.items()
                )
                or "none skipped"
            )
            raise ValueError(
                f"{self.source}: {len(self.rows)} usable fix(es) ({skipped}); a drive needs at "
                "least 2" + (f" (the file is damaged: {self.damage})" if self.damage else "")
            )
        cols = list(zip(*self.rows, strict=True))
        return GnssTrack(
            self.source,
            self.format,
            np.asarray(cols[0], dtype=np.int64),
            np.asarray(cols[1], dtype=np.float64),
            np.asarray(cols[2], dtype=np.float64),
            np.asarray(cols[3], dtype=np.float64),
            np.asarray(cols[4], dtype=np.float64),
            np.asarray(cols[5], dtype=np.float64),
            np.asarray(cols[6], dtype=np.int64),
            np.asarray(cols[7], dtype=np.int64),
            height_ref,
            dict(self.skipped),
            dict(self.first_skipped),
            self.damage,
            self.planned,
        )


def _iso(ns: int) -> str:
    import datetime as dt

    t = dt.datetime.fromtimestamp(ns / 1e9, tz=dt.UTC)
    return t.strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"


iso_time = _iso
