"""Speeds from the noisy positions of a 5-10 Hz log without speeds: what the import's speeds
cost in fuel, against the true speeds.

``python -m benchmarks noisy [--drive NAME] [--rates 10 5] [--before DIR] [--out DIR]``

The truth is made from a real drive (test/data/drives/, by default the Regensburg drive's
longest part without a dropout, 1110 s, five stops): the polyline of its fixes (on the plane
of azimuth and geodesic distance from its first fix) driven at its logged speeds, linear in
time between its samples (scaled by the polyline's length over the distance they give, 1.007
there, so that it ends at the last fix), sampled at each rate: a stop stands still, and every
speed and acceleration is one the log's receiver measured. Its fixes are displaced east and
north by noise of sigma 1 and 2 m per axis (numpy seed 42): white, and time-correlated (a
first-order Gauss-Markov process, x_k = phi x_(k-1) + sqrt(1 - phi^2) sigma w_k, phi =
exp(-dt / TAU_S)), written as GPX 1.1 without speeds or heights, and imported with ``hev-ecms
import`` (the code of this tree, and with ``--before DIR`` also that of another checkout).
Each cycle file, and the true speeds as one, is run by ``hev-ecms simulate --cycle FILE
--strategy aecms`` (flat road). Printed per case: fuel (L/100 km), terminal SoC, max speed,
p99 |acceleration| between consecutive samples and the mean speed while the truth stands
still. Nothing is asserted: figures are for reading.
"""

from __future__ import annotations

import argparse
import datetime as dt
import itertools
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DRIVES = ROOT / "test" / "data" / "drives"
SIGMAS_M = (1.0, 2.0)
# s: the correlation time of a receiver's horizontal position error. D. L. Wilson, "Correlation
# of errors" (GPS accuracy pages, erols.com/dlwilson/gpscorr.htm): the autocorrelation of the
# horizontal errors of a Garmin 12XL over 20 days bends at about 1 minute, the shorter of the
# two correlation lengths of his position-averaging model; taken as the Gauss-Markov time.
TAU_S = 60.0
SEED = 42
STANDING_MPS = 0.0  # the truth stands still: its logged speed is 0


@dataclass(frozen=True)
class Truth:
    time_s: np.ndarray
    speed_mps: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray
    lat0: float
    lon0: float


@dataclass(frozen=True)
class Figures:
    fuel_l_100km: float
    soc_pct: float
    max_kmh: float
    accel_p99: float
    standing_kmh: float


def truth(drive_file: Path, rate_hz: float) -> Truth:
    """The drive's longest run of samples without a dropout or a jump, driven along the
    polyline of its fixes at its logged speeds (linear in time between its samples), sampled
    at ``rate_hz``."""
    from pyproj import Geod

    from hev_ecms_ros.gnsslog import ImportRules, build_drive, read_log

    drive = build_drive(read_log(drive_file), ImportRules.from_config())
    step_ns = round(drive.summary.step_s * 1e9)
    cut = np.diff(drive.time_ns) > 1.5 * step_ns
    cut |= np.isin(drive.time_ns[:-1], [j.start_ns for j in drive.summary.jumps])
    bounds = [0, *(np.flatnonzero(cut) + 1).tolist(), drive.n]
    a, b = max(itertools.pairwise(bounds), key=lambda ab: ab[1] - ab[0])
    geod = Geod(ellps="WGS84")
    t = (drive.time_ns[a:b] - drive.time_ns[a]) / 1e9
    lats, lons, v = drive.lat_deg[a:b], drive.lon_deg[a:b], drive.speed_mps[a:b]
    lat0, lon0 = float(lats[0]), float(lons[0])
    az, _, d = geod.inv(np.full(t.size, lon0), np.full(t.size, lat0), lons, lats)
    east, north = d * np.sin(np.radians(az)), d * np.cos(np.radians(az))
    path = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(east), np.diff(north)))])
    # the distance driven at the logged speeds, exact for speeds linear in time between samples
    driven = np.concatenate([[0.0], np.cumsum((v[:-1] + v[1:]) / 2 * np.diff(t))])
    scale = path[-1] / driven[-1]  # so that the drive ends at its last fix
    grid = np.arange(0.0, t[-1] + 1e-9, 1.0 / rate_hz)
    k = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 2)
    tau, span = grid - t[k], t[k + 1] - t[k]
    speed = v[k] + (v[k + 1] - v[k]) * tau / span
    s = scale * (driven[k] + v[k] * tau + (v[k + 1] - v[k]) * tau**2 / (2 * span))
    e, n = np.interp(s, path, east), np.interp(s, path, north)
    lat, lon = _to_lat_lon(lat0, lon0, e, n)
    return Truth(grid, scale * speed, lat, lon, e, n, lat0, lon0)


def _to_lat_lon(lat0: float, lon0: float, e: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, ...]:
    from pyproj import Geod

    lon, lat, _ = Geod(ellps="WGS84").fwd(
        np.full(e.size, lon0), np.full(e.size, lat0), np.degrees(np.arctan2(e, n)), np.hypot(e, n)
    )
    return np.asarray(lat), np.asarray(lon)


def noise(size: int, sigma: float, step_s: float, tau_s: float | None, seed: int) -> np.ndarray:
    """Noise of sigma per sample: white (tau None) or first-order Gauss-Markov, stationary."""
    w = np.random.default_rng(seed).normal(0.0, 1.0, size)
    if tau_s is None:
        return sigma * w
    phi = float(np.exp(-step_s / tau_s))
    out = np.empty(size)
    out[0] = sigma * w[0]
    scale = sigma * np.sqrt(1.0 - phi**2)
    for k in range(1, size):
        out[k] = phi * out[k - 1] + scale * w[k]
    return out


def write_gpx(path: Path, time_s: np.ndarray, lat: np.ndarray, lon: np.ndarray) -> Path:
    t0 = dt.datetime(2024, 5, 1, 8, 0, 0, tzinfo=dt.UTC)
    pts = "\n".join(
        f'<trkpt lat="{la:.8f}" lon="{lo:.8f}"><time>'
        f"{(t0 + dt.timedelta(seconds=float(x))).isoformat(timespec='milliseconds')[:-6]}Z"
        "</time></trkpt>"
        for x, la, lo in zip(time_s, lat, lon, strict=True)
    )
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n<gpx version="1.1" creator="bench_noisy" '
        f'xmlns="http://www.topografix.com/GPX/1/1"><trk><trkseg>\n{pts}\n</trkseg></trk></gpx>\n',
        encoding="utf-8",
    )
    return path


def _cli(args: list[str], code: Path | None = None) -> str:
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = str(code)
    run = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from hev_ecms_ros.cli import main; sys.exit(main())",
            *args,
        ],
        capture_output=True,
        text=True,
        env=env,
        cwd=code or ROOT,  # "-c" puts the working directory first on the import path
        check=False,
    )
    if run.returncode:
        raise SystemExit(f"hev-ecms {' '.join(args)}: {run.stderr.strip()}")
    return run.stdout


def imported(gpx: Path, out: Path, code: Path | None) -> Path:
    _cli(["import", str(gpx), "--out", str(out), "--overwrite"], code)
    return out / f"{out.name}.csv"


def figures(cycle: Path, truth_: Truth) -> Figures:
    text = _cli(["simulate", "--cycle", str(cycle), "--strategy", "aecms"])
    found = re.search(r"^fuel_l_per_100km: ([0-9.]+)$", text, re.M)
    soc = re.search(r"^terminal_soc_pct: ([0-9.]+)$", text, re.M)
    if not found or not soc:
        raise SystemExit(f"simulate --cycle {cycle}: no fuel or SoC line in its output:\n{text}")
    rows = [r for r in cycle.read_text(encoding="utf-8").splitlines() if r and r[0] != "#"]
    cols = rows[0].split(",")
    data = np.array([[float(x) for x in r.split(",")] for r in rows[1:]])
    t, v = data[:, cols.index("time_s")], data[:, cols.index("speed_kmh")] / 3.6
    dts = np.diff(t)
    accel = np.abs(np.diff(v))[dts > 0] / dts[dts > 0]
    standing = np.interp(t, truth_.time_s, truth_.speed_mps) <= STANDING_MPS
    return Figures(
        float(found.group(1)),
        float(soc.group(1)),
        float(v.max() * 3.6),
        float(np.percentile(accel, 99)),
        float(v[standing].mean() * 3.6) if standing.any() else float("nan"),
    )


def _row(name: str, f: Figures) -> str:
    return (
        f"| {name} | {f.fuel_l_100km:.3f} | {f.soc_pct:.2f} | {f.max_kmh:.1f} | "
        f"{f.accel_p99:.2f} | {f.standing_kmh:.2f} |"
    )


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks noisy")
    p.add_argument("--drive", default="genivi_geko_regensburg.nmea", help="in test/data/drives")
    p.add_argument("--rates", type=float, nargs="+", default=[10.0, 5.0], metavar="HZ")
    p.add_argument("--before", type=Path, help="also import with the code of this checkout")
    p.add_argument("--out", type=Path, help="keep the logs and cycle files here")
    args = p.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="bench_noisy_"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"drive {args.drive}; files in {out}; Gauss-Markov time {TAU_S:g} s")
    print(
        "| case | fuel L/100 km | terminal SoC % | max km/h | p99 abs(accel) m/s^2 | "
        "standing mean km/h |"
    )
    print("|---|---|---|---|---|---|")
    for rate in args.rates:
        tr = truth(DRIVES / args.drive, rate)
        true_csv = out / f"true_{rate:g}hz.csv"
        true_csv.write_text(
            "time_s,speed_kmh\n"
            + "".join(
                f"{a:.3f},{b * 3.6:.4f}\n" for a, b in zip(tr.time_s, tr.speed_mps, strict=True)
            )
        )
        print(_row(f"{rate:g} Hz true speeds", figures(true_csv, tr)), flush=True)
        for tau in (None, TAU_S):
            for sigma in SIGMAS_M:
                kind = "white" if tau is None else f"GM {tau:g} s"
                name = f"{rate:g}hz_{'white' if tau is None else 'gm'}_{sigma:g}m"
                e = tr.east_m + noise(tr.time_s.size, sigma, 1 / rate, tau, SEED)
                n = tr.north_m + noise(tr.time_s.size, sigma, 1 / rate, tau, SEED + 1)
                gpx = write_gpx(
                    out / f"{name}.gpx", tr.time_s, *_to_lat_lon(tr.lat0, tr.lon0, e, n)
                )
                codes = [("before", args.before)] if args.before else []
                for label, code in [*codes, ("after", None)]:
                    cycle = imported(gpx, out / f"{name}_{label}", code)
                    row = _row(f"{rate:g} Hz {kind} sigma {sigma:g} m, {label}", figures(cycle, tr))
                    print(row, flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
