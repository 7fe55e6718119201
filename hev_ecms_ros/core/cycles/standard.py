"""The standard cycles WLTC class 3b, NEDC and JN1015 at 1 Hz on a flat road.

WLTC3b and NEDC come from the regulation tables in ``data/`` (written by
``tools/import_cycles.py``); JN1015 is built from its published segment list.
"""

from __future__ import annotations

import csv
import functools
import io
from importlib import resources

import numpy as np

from hev_ecms_ros.core.cycles.cycle import KMH, DriveCycle

STANDARD_CYCLES = ("wltc3b", "nedc", "jn1015")


def _load_csv_kmh(name: str) -> DriveCycle:
    """Read ``data/<name>.csv`` (columns time_s, speed_kmh; '#' lines are comments)."""
    text = (
        resources.files("hev_ecms_ros.core.cycles")
        .joinpath("data", f"{name}.csv")
        .read_text("utf-8")
    )
    rows = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    reader = csv.reader(io.StringIO("\n".join(rows)))
    header = next(reader)
    if header != ["time_s", "speed_kmh"]:
        raise ValueError(f"{name}.csv: expected header time_s,speed_kmh, got {header}")
    data = np.array([[float(a), float(b)] for a, b in reader], dtype=np.float64)
    return DriveCycle(name, data[:, 0], data[:, 1] * KMH)


@functools.cache
def wltc3b() -> DriveCycle:
    """WLTC class 3b (UNECE GTR No. 15), 1 Hz, 1801 samples = 1800 s, flat road."""
    return _load_csv_kmh("wltc3b")


@functools.cache
def nedc() -> DriveCycle:
    """NEDC (UNECE R83: 4 x ECE-15 + EUDC), 1 Hz, 1181 samples = 1180 s, flat road."""
    return _load_csv_kmh("nedc")


# Japanese 10-15 mode as (duration s, start km/h, end km/h) segments, after the Japanese MLIT
# 10-15 mode test procedure.
_JN10_BODY: tuple[tuple[int, float, float], ...] = (
    (7, 0, 20), (15, 20, 20), (7, 20, 0), (16, 0, 0), (14, 0, 40), (15, 40, 40),
    (10, 40, 20), (2, 20, 20), (12, 20, 40), (10, 40, 20), (7, 20, 0),
)  # fmt: skip
_JN15: tuple[tuple[int, float, float], ...] = (
    (18, 0, 50), (12, 50, 50), (4, 50, 40), (4, 40, 40), (16, 40, 60), (10, 60, 60),
    (11, 60, 70), (10, 70, 70), (10, 70, 50), (4, 50, 50), (22, 50, 70), (5, 70, 70),
    (20, 70, 30), (10, 30, 0), (10, 0, 0),
)  # fmt: skip


def jn1015_segments() -> list[tuple[int, float, float]]:
    """The JN1015 segment list: idle 44, 3 x 10-mode (idle 20, 20, 65 after), 15-mode."""
    segments: list[tuple[int, float, float]] = [(44, 0.0, 0.0)]
    for idle in (20, 20, 65):
        segments += [(d, float(a), float(b)) for d, a, b in _JN10_BODY]
        segments.append((idle, 0.0, 0.0))
    segments += [(d, float(a), float(b)) for d, a, b in _JN15]
    return segments


def cycle_from_segments(name: str, segments: list[tuple[int, float, float]]) -> DriveCycle:
    """Piecewise-linear cycle sampled at integer seconds from (duration s, v0 km/h, v1 km/h).

    Consecutive segments must join (end speed = next start speed).
    """
    t_knots = [0.0]
    v_knots = [segments[0][1]]
    for i, (duration, v0, v1) in enumerate(segments):
        if duration <= 0 or int(duration) != duration:
            raise ValueError(f"segment {i}: duration must be a positive integer, got {duration}")
        if abs(v0 - v_knots[-1]) > 1e-12:
            raise ValueError(f"segment {i}: starts at {v0} km/h, previous ends at {v_knots[-1]}")
        t_knots.append(t_knots[-1] + duration)
        v_knots.append(v1)
    time = np.arange(int(t_knots[-1]) + 1, dtype=np.float64)
    speed_kmh = np.interp(time, t_knots, v_knots)
    return DriveCycle(name, time, speed_kmh * KMH)


@functools.cache
def jn1015() -> DriveCycle:
    """Japanese 10-15 mode, 1 Hz, 661 samples = 660 s, flat road."""
    return cycle_from_segments("jn1015", jn1015_segments())


def standard_cycle(name: str) -> DriveCycle:
    """``"wltc3b"``, ``"nedc"`` or ``"jn1015"`` (case-insensitive)."""
    key = name.lower()
    if key == "wltc3b":
        return wltc3b()
    if key == "nedc":
        return nedc()
    if key == "jn1015":
        return jn1015()
    raise ValueError(f"unknown standard cycle {name!r}; choose one of {', '.join(STANDARD_CYCLES)}")
