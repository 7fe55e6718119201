"""Cycle files: a driving cycle from a CSV of ``time_s, speed_kmh[, altitude_m]``.

Format
------
* UTF-8 text (a byte-order mark is allowed), comma separated; blank lines and lines starting
  with ``#`` are skipped (they still count for line numbers).
* The first other line is the header: the column names ``time_s`` and ``speed_kmh``, and
  optionally ``altitude_m``, in any order, each once; any other name is an error.
* One data row per sample: a finite number in every column; speed >= 0 km/h and not above
  the land speed record (:data:`LAND_SPEED_RECORD_KMH`); time in s,
  strictly increasing, no step longer than a driver's break (config/gnss_import.yaml
  ``drive_max_gap_s``, 45 min: one file is one drive, as ``hev-ecms import`` splits a log);
  at least 2 rows. Any sample period, also non-uniform. An altitude in m within the heights
  of a road (``geodesy.HEIGHT_BOUNDS``, the GNSS readers' bound: -1000 .. 18 000 m).
* An ``altitude_m`` cell may be empty or ``nan`` (``cycles.gaps.MISSING``): the altitude there
  is interpolated along the distance travelled between the rows around it that have one, over
  a gap of up to ``gaps.MAX_ALTITUDE_GAP_M`` (200 m); at the first or the last rows (a logger
  that starts before its first altitude fix) the altitude of the nearest row with one is held
  over up to the same 200 m from the first row (to the last); a longer gap, inside or at an
  end, is an error naming the line: the rule of the route files (``gaps.fill_altitude``). The
  distance up to row k is that of :func:`cycle.travelled_distance`: the sum of each row's
  speed times the time since the row before.

Resampling (:func:`resample`)
-----------------------------
The model runs on a uniform grid of period ``dt`` (default :data:`MODEL_DT` = 1 s, the period
of the standard cycles, of the Markov database and so of the prior history). The grid starts at
the first row's time and ends at the last grid point not after the last row's time:
``t_k = t_0 + k·dt``, ``k = 0 .. floor((t_end − t_0) / dt)``; speed and altitude are linearly
interpolated between the rows that enclose ``t_k`` (``numpy.interp``); the cycle's time
starts at 0 (drive time). A file that lasts less than one period gives fewer than 2 samples
and is rejected. With an altitude column the slope is what the onboard history derives from
the altitude (``grade.slope_from_altitude``: the least-squares grade of altitude over the last
``grade_window_m`` metres travelled, clipped to the steepest road, held while standing;
config/gnss.yaml), so a receiver's altitude noise never makes an impossible slope; without one
the road is flat.

Every error is a ``ValueError`` whose message names the file, the line and, for a value, the
column (number and name).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hev_ecms_ros.core.config import check_range, load_yaml, parse_finite
from hev_ecms_ros.core.cycles.cycle import KMH, DriveCycle
from hev_ecms_ros.core.cycles.gaps import MISSING, fill_altitude
from hev_ecms_ros.core.cycles.grade import slope_from_altitude
from hev_ecms_ros.core.geodesy import HEIGHT_BOUNDS, HIGHEST_HEIGHT_M, LOWEST_HEIGHT_M
from hev_ecms_ros.core.types import FloatArray

MODEL_DT = 1.0  # s: the standard cycles', the database's and the prior history's sample period
# km/h: the fastest a land vehicle has been driven (ThrustSSC, Black Rock Desert, 15 October
# 1997, FIA record: 763.035 mph); a cycle row faster than that is a corrupt value (a speed of
# 1e30 km/h gave 9e138 L/100 km), while one between the vehicle's top speed and it is a demand
# the powertrain falls short of (the simulation counts the shortfall)
LAND_SPEED_RECORD_KMH = 1227.985
REQUIRED = ("time_s", "speed_kmh")
OPTIONAL = ("altitude_m",)
# why a missing altitude must be filled, for the error of a column without any
NEEDS = (
    "an altitude column needs one at a row at least every 200 m, inside or from the first or "
    "the last row (a file without the altitude_m column is a level road)"
)
RESAMPLING = (
    "linear interpolation of speed and altitude on the uniform grid t0 + k·dt "
    "(k = 0 .. floor((t_end - t0) / dt)), time starting at 0"
)


def drive_max_gap_s() -> float:
    """s: the longest step between two rows of one drive, config/gnss_import.yaml
    ``drive_max_gap_s`` (a driver's break; ``hev-ecms import`` splits a log at a longer gap)."""
    data = load_yaml("gnss_import")
    return check_range("gnss_import", "drive_max_gap_s", data["drive_max_gap_s"], 0.0, 1e6)


def _header(path: Path, line: int, text: str) -> list[str]:
    names = [c.strip() for c in text.split(",")]
    known = REQUIRED + OPTIONAL
    for i, name in enumerate(names, start=1):
        if name not in known:
            raise ValueError(
                f"{path}: line {line}, column {i}: unknown column {name!r}; the header must "
                f"name {', '.join(REQUIRED)} and optionally {', '.join(OPTIONAL)}"
            )
        if names.index(name) != i - 1:
            raise ValueError(f"{path}: line {line}, column {i}: column {name!r} appears twice")
    for name in REQUIRED:
        if name not in names:
            raise ValueError(
                f"{path}: line {line}: the header lacks column {name!r} (it has column(s) "
                f"{', '.join(f'{i} {n}' for i, n in enumerate(names, 1))})"
            )
    return names


def _value(path: Path, line: int, col: int, name: str, text: str) -> float:
    return parse_finite(text, f"{path}: line {line}, column {col} ({name})")


def read_csv_rows(path: str | Path) -> tuple[dict[str, FloatArray], list[int]]:
    """The columns of a cycle CSV (as in the file, validated) and the line number of each row."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"cycle file not found: {p}")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{p}: not a UTF-8 text file ({exc.reason} at byte {exc.start})") from None
    max_step = drive_max_gap_s()
    names: list[str] | None = None
    columns: dict[str, list[float]] = {}
    lines: list[int] = []
    header_line = 0
    for number, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if not stripped or stripped.startswith("#"):
            continue
        if names is None:
            names = _header(p, number, stripped)
            header_line = number
            columns = {n: [] for n in names}
            continue
        fields = stripped.split(",")
        if len(fields) < len(names):
            col = len(fields) + 1
            raise ValueError(
                f"{p}: line {number}, column {col} ({names[col - 1]}): missing value; the "
                f"header has {len(names)} columns ({', '.join(names)})"
            )
        if len(fields) > len(names):
            col = len(names) + 1
            raise ValueError(
                f"{p}: line {number}, column {col}: extra value {fields[col - 1].strip()!r}; "
                f"the header has {len(names)} columns ({', '.join(names)})"
            )
        row = {
            n: (
                math.nan  # no altitude here: filled along distance (read_cycle_csv)
                if n in OPTIONAL and f.strip().lower() in MISSING
                else _value(p, number, i, n, f)
            )
            for i, (n, f) in enumerate(zip(names, fields, strict=True), 1)
        }
        if "altitude_m" in row and not (
            math.isnan(row["altitude_m"])
            or LOWEST_HEIGHT_M <= row["altitude_m"] <= HIGHEST_HEIGHT_M
        ):
            raise ValueError(
                f"{p}: line {number}, column {names.index('altitude_m') + 1} (altitude_m): "
                f"altitude {row['altitude_m']:g} m is no road's ({HEIGHT_BOUNDS})"
            )
        speed_col = names.index("speed_kmh") + 1
        time_col = names.index("time_s") + 1
        if row["speed_kmh"] < 0:
            raise ValueError(
                f"{p}: line {number}, column {speed_col} (speed_kmh): negative speed "
                f"{row['speed_kmh']:g} km/h"
            )
        if row["speed_kmh"] > LAND_SPEED_RECORD_KMH:
            raise ValueError(
                f"{p}: line {number}, column {speed_col} (speed_kmh): speed "
                f"{row['speed_kmh']:g} km/h is faster than any land vehicle has been driven "
                f"({LAND_SPEED_RECORD_KMH:.3f} km/h, ThrustSSC's record): no drive's speed"
            )
        if lines and not row["time_s"] > columns["time_s"][-1]:
            raise ValueError(
                f"{p}: line {number}, column {time_col} (time_s): time {row['time_s']:g} s "
                f"does not increase (line {lines[-1]}: {columns['time_s'][-1]:g} s)"
            )
        if lines and row["time_s"] - columns["time_s"][-1] > max_step:
            raise ValueError(
                f"{p}: line {number}, column {time_col} (time_s): time {row['time_s']:g} s is "
                f"{row['time_s'] - columns['time_s'][-1]:g} s after line {lines[-1]}'s "
                f"({columns['time_s'][-1]:g} s), more than a driver's break "
                f"({max_step / 60:g} min, config/gnss_import.yaml drive_max_gap_s): a cycle "
                "is one drive, and the reader would interpolate across the gap second by second"
            )
        for n in names:
            columns[n].append(row[n])
        lines.append(number)
    if names is None:
        raise ValueError(f"{p}: no header line; expected {','.join(REQUIRED)}[,altitude_m]")
    if len(lines) < 2:
        line = lines[0] if lines else header_line
        col = names.index("time_s") + 1
        raise ValueError(
            f"{p}: line {line}, column {col} (time_s): {len(lines)} data row(s); a cycle needs "
            "at least 2 rows"
        )
    return {n: np.asarray(v, dtype=np.float64) for n, v in columns.items()}, lines


def resample(
    name: str,
    time: FloatArray,
    speed: FloatArray,
    altitude: FloatArray | None,
    dt: float = MODEL_DT,
) -> DriveCycle:
    """The samples (time s strictly increasing, speed m/s, altitude m or None) on the uniform
    grid of period ``dt`` (module docstring); ValueError below 2 samples."""
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt: must be a positive number of seconds, got {dt}")
    t0, t1 = float(time[0]), float(time[-1])
    n = math.floor((t1 - t0) / dt + 1e-9) + 1
    if n < 2:
        raise ValueError(
            f"{name}: lasts {t1 - t0:g} s, less than one sample period ({dt:g} s): "
            f"{n} sample after resampling, a cycle needs at least 2"
        )
    grid = t0 + dt * np.arange(n, dtype=np.float64)
    v = np.interp(grid, time, speed)
    t = dt * np.arange(n, dtype=np.float64)
    if altitude is None:
        return DriveCycle(name, t, v)
    h = np.interp(grid, time, altitude)
    return DriveCycle(name, t, v, slope_from_altitude(v, h, dt), h)


def read_cycle_csv(path: str | Path, dt: float = MODEL_DT, name: str | None = None) -> DriveCycle:
    """The cycle of a CSV file, resampled to ``dt`` (module docstring: format, method)."""
    p = Path(path)
    cols, lines = read_csv_rows(p)
    t = cols["time_s"]
    if math.floor((t[-1] - t[0]) / dt + 1e-9) < 1:
        col = list(cols).index("time_s") + 1
        raise ValueError(
            f"{p}: line {lines[-1]}, column {col} (time_s): the rows span {t[-1] - t[0]:g} s "
            f"(lines {lines[0]}-{lines[-1]}), less than one sample period ({dt:g} s): fewer "
            "than 2 samples after resampling, a cycle needs at least 2"
        )
    v = cols["speed_kmh"] * KMH
    h = cols.get("altitude_m")
    if h is not None:
        # the distance travelled up to each row, as cycle.travelled_distance counts it (row k
        # covers the time since row k - 1 at its speed)
        s = np.concatenate(([0.0], np.cumsum(v[1:] * np.diff(t))))
        h = fill_altitude(p, [f"line {n}" for n in lines], h, s, NEEDS)
    return resample(name or p.stem, t, v, h, dt)


def write_cycle_csv(
    path: str | Path,
    time_s: FloatArray,
    speed_kmh: FloatArray,
    altitude_m: FloatArray | None = None,
    comments: tuple[str, ...] = (),
) -> Path:
    """Write a cycle file that :func:`read_cycle_csv` reads: ``# comment`` lines, the header
    ``time_s,speed_kmh[,altitude_m]``, one row per sample (``repr`` precision: the file reads
    back to the same numbers). ValueError when the rows break the format's rules."""
    p = Path(path)
    t = np.asarray(time_s, dtype=np.float64)
    v = np.asarray(speed_kmh, dtype=np.float64)
    cols = [t, v] if altitude_m is None else [t, v, np.asarray(altitude_m, dtype=np.float64)]
    names = list(REQUIRED) + ([] if altitude_m is None else list(OPTIONAL))
    if any(c.shape != t.shape for c in cols) or t.ndim != 1 or t.size < 2:
        raise ValueError(f"{p}: a cycle needs at least 2 rows of equal-length columns")
    if not all(np.isfinite(c).all() for c in cols):
        raise ValueError(f"{p}: every value of a cycle file must be a finite number")
    if (v < 0).any() or not (np.diff(t) > 0).all():
        raise ValueError(f"{p}: speeds must be >= 0 and times strictly increasing")
    lines = [f"# {c}" for c in comments] + [",".join(names)]
    lines += [",".join(repr(float(x)) for x in row) for row in zip(*cols, strict=True)]
    p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p
