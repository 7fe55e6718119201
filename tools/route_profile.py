"""Write a route's altitude profile (``distance_m,altitude_m``) from a GPX track or route.

The routes of ``config/routes/`` were made with this tool from public GPX files (each file's
header and ``config/routes/README.md`` name the source, its licence and the command). Steps:

1. The points of every ``<trkpt>`` (or ``<rtept>``) with an ``<ele>``, in file order or, with
   ``--sort-time``, in the order of their ``<time>``; ``--time-from/--time-to`` (ISO 8601, as
   written in the file) keep the points recorded in that window.
2. Horizontal distance along the points: the haversine great-circle distance on a sphere of
   the IUGG mean Earth radius R1 = 6 371 008.8 m (Moritz, "Geodetic Reference System 1980",
   Bulletin Géodésique 54, 1980); duplicate points (0 m apart) are dropped.
3. ``--from-max``: the profile starts at its highest point (a descent from the top);
   ``--until-m X``: it ends X m (horizontal) after its start.
4. Resampled every ``--step`` m of horizontal distance by linear interpolation, then smoothed
   by a centred moving average over ``--window`` m (ends padded with the end values, so the
   first and last altitude stay the source's); ``--window 0`` keeps the resampled points.
   ``--write-every`` m keeps every so many metres of the smoothed points (and the last).
5. ``--out-and-back``: the profile followed by itself reversed (the same road driven back).
6. The distance written is along the road: the sum of sqrt(Δx² + Δh²) over the smoothed
   points (the simulation's travelled distance is along the road, sin θ = Δh / Δs).

Usage: ``python tools/route_profile.py SOURCE.gpx OUT.csv --step 10 --window 200 [options]
--comment "text"`` (each ``--comment`` becomes a ``#`` line of the header).
"""

from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

EARTH_RADIUS_M = 6_371_008.8  # IUGG mean radius R1 (GRS 80)


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def read_points(path: Path) -> list[tuple[float, float, float, str]]:
    """(lat, lon, ele, time) of every track/route point with an elevation, in file order."""
    root = ET.parse(path).getroot()
    out = []
    for el in root.iter():
        if _local(el.tag) not in ("trkpt", "rtept"):
            continue
        ele = next((c.text for c in el if _local(c.tag) == "ele"), None)
        time = next((c.text for c in el if _local(c.tag) == "time"), None) or ""
        if ele is None:
            continue
        out.append((float(el.attrib["lat"]), float(el.attrib["lon"]), float(ele), time))
    if len(out) < 2:
        raise ValueError(f"{path}: fewer than 2 track points with an elevation")
    return out


def horizontal_distance(lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
    """Cumulative haversine distance in m (0 at the first point)."""
    lat = np.radians(lat_deg)
    lon = np.radians(lon_deg)
    a = (
        np.sin(np.diff(lat) / 2.0) ** 2
        + np.cos(lat[:-1]) * np.cos(lat[1:]) * np.sin(np.diff(lon) / 2.0) ** 2
    )
    step = 2.0 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))
    return np.concatenate([[0.0], np.cumsum(step)])


def moving_average(h: np.ndarray, n: int) -> np.ndarray:
    """Centred mean over n (odd) samples, ends padded with the end values."""
    if n <= 1:
        return h.copy()
    half = n // 2
    padded = np.concatenate([np.full(half, h[0]), h, np.full(half, h[-1])])
    kernel = np.full(n, 1.0 / n)
    return np.convolve(padded, kernel, mode="valid")


def profile(args: argparse.Namespace) -> tuple[np.ndarray, np.ndarray]:
    pts = read_points(Path(args.source))
    if args.sort_time:
        pts = sorted(pts, key=lambda p: p[3])
    if args.time_from:
        pts = [p for p in pts if p[3] >= args.time_from]
    if args.time_to:
        pts = [p for p in pts if p[3] <= args.time_to]
    lat = np.array([p[0] for p in pts])
    lon = np.array([p[1] for p in pts])
    ele = np.array([p[2] for p in pts])
    x = horizontal_distance(lat, lon)
    keep = np.concatenate([[True], np.diff(x) > 0.0])
    x, ele = x[keep], ele[keep]
    if args.from_max:
        k = int(np.argmax(ele))
        x, ele = x[k:] - x[k], ele[k:]
    end = float(x[-1]) if args.until_m is None else min(float(x[-1]), args.until_m)
    grid = np.arange(0.0, end + 1e-9, args.step)
    h = np.interp(grid, x, ele)
    n = round(args.window / args.step) | 1 if args.window > 0 else 1
    h = moving_average(h, n)
    keep_every = max(1, round(args.write_every / args.step))
    last = grid.size - 1
    picked = np.unique(np.concatenate([np.arange(0, last + 1, keep_every), [last]]))
    grid, h = grid[picked], h[picked]
    if args.out_and_back:
        grid = np.concatenate([grid, 2.0 * grid[-1] - grid[-2::-1]])
        h = np.concatenate([h, h[-2::-1]])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(grid), np.diff(h)))])
    return s, h


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("source")
    p.add_argument("out")
    p.add_argument("--step", type=float, default=10.0, help="resampling step, m (horizontal)")
    p.add_argument("--window", type=float, default=0.0, help="moving-average window, m")
    p.add_argument("--write-every", type=float, default=0.0, help="output spacing, m (horizontal)")
    p.add_argument("--sort-time", action="store_true")
    p.add_argument("--time-from")
    p.add_argument("--time-to")
    p.add_argument("--from-max", action="store_true")
    p.add_argument("--until-m", type=float)
    p.add_argument("--out-and-back", action="store_true")
    p.add_argument("--comment", action="append", default=[])
    args = p.parse_args(argv)
    s, h = profile(args)
    lines = [f"# {c}" for c in args.comment]
    lines.append("distance_m,altitude_m")
    lines += [f"{si:.1f},{hi:.2f}" for si, hi in zip(s, h, strict=True)]
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    grade = np.diff(h) / np.diff(s)
    print(
        f"{args.out}: {s.size} points, {s[-1]:.0f} m, altitude {h.min():.1f}..{h.max():.1f} m, "
        f"ascent {np.clip(np.diff(h), 0, None).sum():.0f} m, descent "
        f"{np.clip(-np.diff(h), 0, None).sum():.0f} m, grade {100 * grade.min():.1f}.."
        f"{100 * grade.max():.1f} %"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
