"""Measured component data: CSV files of ``config/data/`` and the speed-column map over them.

:func:`read_csv_table` reads a CSV with ``#`` comment lines and one header line naming the
columns. Every row must have every required column as a finite number; a bad file raises
``ValueError`` naming the file, the line and the column.

:class:`ColumnMap` is a map z(w, T) measured along columns of constant speed (a fuel map, a loss
map): each column may have its own torque points. Between the points of a column z is linear in
torque, beyond its first or last point it continues the column's end segment (linear
extrapolation); between columns it is linear in speed, and the speed is clamped to the first
and last column. On a rectangular grid this is bilinear interpolation with linear extrapolation
in torque.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.config import parse_finite
from hev_ecms_ros.core.types import FloatArray, IndexArray


@dataclass(frozen=True)
class CsvTable:
    """Named float columns of a CSV file, with the file line of every row."""

    path: Path
    columns: dict[str, FloatArray]
    lines: tuple[int, ...]

    def column(
        self,
        name: str,
        lo: float | None = None,
        hi: float | None = None,
        *,
        lo_open: bool = False,
    ) -> FloatArray:
        """Column ``name``, every value within [lo, hi] (or (lo, hi]), else raise naming it."""
        x = self.columns[name]
        bad = np.zeros(x.shape, dtype=np.bool_)
        if lo is not None:
            bad |= (x <= lo) if lo_open else (x < lo)
        if hi is not None:
            bad |= x > hi
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            rng = f"{'(' if lo_open else '['}{lo}, {hi}]"
            raise ValueError(f"{self.path}:{self.lines[k]}: column {name}: {x[k]} outside {rng}")
        return x


def read_csv_table(path: str | Path, columns: Sequence[str]) -> CsvTable:
    """The named columns of a CSV file as float arrays (extra columns are ignored)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"data file not found: {p}")
    header: list[str] | None = None
    cols: dict[str, list[float]] = {c: [] for c in columns}
    index: dict[str, int] = {}
    lines: list[int] = []
    for lineno, raw in enumerate(p.read_text(encoding="utf-8").splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header = cells
            missing = [c for c in columns if c not in header]
            if missing:
                raise ValueError(f"{p}:{lineno}: missing column(s) {', '.join(missing)}")
            index = {c: header.index(c) for c in columns}
            continue
        if len(cells) != len(header):
            raise ValueError(
                f"{p}:{lineno}: expected {len(header)} values ({','.join(header)}), "
                f"got {len(cells)}"
            )
        for c in columns:
            cols[c].append(parse_finite(cells[index[c]], f"{p}:{lineno}: column {c}"))
        lines.append(lineno)
    if header is None or not lines:
        raise ValueError(f"{p}: no data rows")
    return CsvTable(
        path=p,
        columns={c: np.asarray(v, dtype=np.float64) for c, v in cols.items()},
        lines=tuple(lines),
    )


def speed_columns(
    name: str, speed: FloatArray, torque: FloatArray
) -> tuple[FloatArray, list[IndexArray]]:
    """Distinct speeds (increasing) and, per speed, the row indices sorted by torque.

    Raises naming ``name`` if a speed has fewer than two points or a repeated torque.
    """
    speeds = np.unique(speed)
    rows: list[IndexArray] = []
    for w in speeds:
        idx = np.flatnonzero(speed == w)
        idx = idx[np.argsort(torque[idx], kind="stable")]
        t = torque[idx]
        if t.size < 2:
            raise ValueError(f"{name}: speed {w:g} has {t.size} point(s), need at least 2")
        if np.any(np.diff(t) <= 0.0):
            raise ValueError(f"{name}: speed {w:g} repeats a torque")
        rows.append(idx)
    if speeds.size < 2:
        raise ValueError(f"{name}: need at least 2 speeds, got {speeds.size}")
    return speeds, rows


class ColumnMap:
    """z(w, T) from columns of constant speed (see the module doc)."""

    def __init__(
        self, speeds: FloatArray, torques: Sequence[FloatArray], values: Sequence[FloatArray]
    ) -> None:
        self.speeds = np.asarray(speeds, dtype=np.float64)
        grid = np.unique(np.concatenate([np.asarray(t, dtype=np.float64) for t in torques]))
        z = np.empty((self.speeds.size, grid.size))
        for k, (t, v) in enumerate(zip(torques, values, strict=True)):
            t = np.asarray(t, dtype=np.float64)
            v = np.asarray(v, dtype=np.float64)
            z[k] = np.interp(grid, t, v)
            lo, hi = grid < t[0], grid > t[-1]  # continue the end segments
            z[k, lo] = v[0] + (grid[lo] - t[0]) * (v[1] - v[0]) / (t[1] - t[0])
            z[k, hi] = v[-1] + (grid[hi] - t[-1]) * (v[-1] - v[-2]) / (t[-1] - t[-2])
        self.torques = grid
        self.values = z
        for arr in (self.speeds, self.torques, self.values):
            arr.setflags(write=False)

    def __call__(self, speed: ArrayLike, torque: ArrayLike) -> FloatArray:
        ws, ts, z = self.speeds, self.torques, self.values
        w = np.clip(np.asarray(speed, dtype=np.float64), ws[0], ws[-1])
        t = np.asarray(torque, dtype=np.float64)
        i = np.clip(np.searchsorted(ws, w, side="right") - 1, 0, ws.size - 2)
        j = np.clip(np.searchsorted(ts, t, side="right") - 1, 0, ts.size - 2)
        fw = (w - ws[i]) / (ws[i + 1] - ws[i])
        ft = (t - ts[j]) / (ts[j + 1] - ts[j])  # outside [0, 1] beyond the grid: extrapolation
        a = z[i, j] + (z[i, j + 1] - z[i, j]) * ft
        b = z[i + 1, j] + (z[i + 1, j + 1] - z[i + 1, j]) * ft
        return np.asarray(a + (b - a) * fw, dtype=np.float64)
