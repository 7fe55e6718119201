"""The drive a receiver driver would have published from a :class:`GnssTrack`.

* Gaps (:class:`ImportRules`, config/gnss_import.yaml): a step longer than ``gap_factor`` x the
  log's step (its most frequent one). A gap whose end fixes are within the horizontal accuracy
  of a fix of each other (and, when the log has speeds, whose end speeds held over the gap
  would cover no more than that either, and the car can brake from the speed at its start to 0
  and regain the speed at its end within it at the tyre adhesion limit, config/gnss.yaml
  ``road_adhesion_peak``: a 0.2 s gap at 50 km/h in a 10 Hz log is no stop) and that lasts at
  most ``stop_max_gap_s`` is a **stop** (a logger that writes nothing while the car stands):
  samples at the log's step are filled in at the first fix's position and height, speed 0.
  A gap over which the fixes say the vehicle went straight at speeds linear between its ends
  (:func:`linear_steps`: a variable-rate log's step, e.g. Garmin's smart recording, which
  writes a point only where speed or direction changes) is **interpolated** at the log's step
  (:func:`nominal_step`), every field linear in time. Every other gap is a **dropout**:
  nothing is filled in.
* Drives: a gap longer than ``drive_max_gap_s`` ends a drive (:func:`split_drives`); a fix
  alone at an end of the log a break away in time but one step's reach away in space is a
  receiver clock glitch, skipped and counted (:func:`clock_glitches`).
* Speed: the log's speed over ground where it has one; elsewhere from the positions over a
  span of at least config/gnss_import.yaml ``speed_span_s`` (2 s, T either side): the geodesic
  distances on the WGS-84 ellipsoid (pyproj ``Geod.inv``) from the last fix at least T before
  to the fix and from it to the first fix at least T after, over the time between them
  (:func:`span_speeds`: at 1 Hz its two neighbours, the two steps' sum; at 10 Hz 10 fixes
  either side, not 0.2 s of position noise). Where a half-span holds more than one step (5-10
  Hz) the positions it is taken between are first smoothed over each sample's own span by a
  local line in time (:func:`smoothed_positions`, the tricube rule of core/smoothing.py), so
  that consecutive speeds do not differ by the noise of two new span ends (10 sigma m/s^2 at
  10 Hz); a 1 Hz or 2 s log's positions are used as logged. The span never reaches across a
  dropout or a jump, so it is shortened, down to one side, towards a segment's ends; a fix
  alone between two dropouts takes the mean speed across them. A step faster than the
  vehicle's top speed beyond the accuracy of both fixes, over the step or over a span of at
  least config/gnss_import.yaml ``jump_span_s``, and both steps of a fix farther off the line
  between its neighbours than the accuracy and the tyre adhesion allow (a jump: a position
  error) give no speed or azimuth, as a dropout; a fix between two jumps takes the speed linear
  in time between the samples around it.
* Velocity (ENU, m/s, as a receiver driver publishes it): speed along the log's course, else
  along the geodesic azimuth of the chord between the span's ends (centred on the fix; the
  smoothed positions' where the speed takes them), else
  to the next (or from the previous) fix, across a dropout for a fix alone between two; no
  vertical component (NMEA, GPX, FIT and TCX carry none).
* Heights: a sample without one (an RMC-only NMEA epoch: many receivers send GGA less often)
  gets the height linear in time between the samples around it when those are at most
  config/gnss.yaml ``max_gap_s`` apart (the gap the history node itself bridges); otherwise it
  stays NaN (what a driver publishes without a height).
* Distance: the speeds integrated (trapezoidal, as the cycle file's reader drives them), and
  the sum of the geodesic distances between consecutive fixes, which at 5-10 Hz also sums the
  positions' noise (a 10 Hz track with 3 m of noise: 3.2 x its length).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from hev_ecms_ros.core.geodesy import geodesic
from hev_ecms_ros.gnsslog.track import FloatArray, GnssTrack, HeightReference, IntArray, iso_time

NS_PER_S = 1_000_000_000
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True)
class ImportRules:
    gap_factor: float
    stop_max_gap_s: float
    stop_displacement_m: float  # config/gnss.yaml horizontal_accuracy_m
    height_bridge_s: float  # config/gnss.yaml max_gap_s
    max_accel_mps2: float = math.inf  # tyre adhesion limit (core.onboard.quality.InputLimits)
    max_speed_mps: float = math.inf  # the vehicle's top speed (core.onboard.quality.InputLimits)
    drive_max_gap_s: float = math.inf  # a longer gap ends the drive (config/gnss_import.yaml)
    jump_span_s: float = 1.0  # shortest span a position jump is also judged over (same file)
    speed_span_s: float = 2.0  # shortest span a speed from positions is taken over (same file)

    @classmethod
    def from_config(cls) -> ImportRules:
        from hev_ecms_ros.core.config import check_keys, check_range, load_yaml
        from hev_ecms_ros.core.cycles.files import drive_max_gap_s
        from hev_ecms_ros.core.onboard.quality import InputLimits

        data = load_yaml("gnss_import")
        check_keys(
            "gnss_import",
            data,
            {"gap_factor", "stop_max_gap_s", "drive_max_gap_s", "jump_span_s", "speed_span_s"},
        )
        gnss = load_yaml("gnss")
        limits = InputLimits.from_config()
        return cls(
            check_range("gnss_import", "gap_factor", data["gap_factor"], 1.0, 100.0),
            check_range("gnss_import", "stop_max_gap_s", data["stop_max_gap_s"], 0.0, 86400.0),
            check_range("gnss", "horizontal_accuracy_m", gnss["horizontal_accuracy_m"], 0.0, 1e4),
            check_range("gnss", "max_gap_s", gnss["max_gap_s"], 0.0, 3600.0),
            limits.max_accel,
            limits.max_speed,
            drive_max_gap_s(),
            check_range("gnss_import", "jump_span_s", data["jump_span_s"], 0.0, 3600.0),
            check_range("gnss_import", "speed_span_s", data["speed_span_s"], 0.0, 60.0),
        )


@dataclass(frozen=True)
class Stop:
    start_ns: int
    duration_s: float
    displacement_m: float
    filled: int


@dataclass(frozen=True)
class Dropout:
    start_ns: int
    duration_s: float
    displacement_m: float


@dataclass(frozen=True)
class ImportSummary:
    fixes: int
    filled: int
    duration_s: float
    distance_m: float
    step_s: float  # the most frequent step
    steps: dict[float, int]  # step (s, rounded to ms) -> count, the 5 most frequent
    speed_from: str  # "log", "positions", "log and positions"
    heights_bridged: int  # samples whose height is interpolated between fixes that have one
    max_speed_mps: float
    mean_speed_mps: float
    accel_p99_mps2: float
    stops: tuple[Stop, ...]
    dropouts: tuple[Dropout, ...]
    skipped: dict[str, int]
    first_skipped: dict[str, int]
    jumps: tuple[Dropout, ...] = ()  # steps whose positions imply more than the top speed
    drive_of: tuple[int, int] = (1, 1)  # this drive, of the drives of the log
    jump_speeds: int = 0  # samples between two jumps whose speed is interpolated
    travelled_m: float = math.nan  # the speeds integrated over every step (trapezoidal)
    damage: str = ""  # what of a damaged file was lost, and where (GnssTrack.damage)
    bridged: tuple[Dropout, ...] = ()  # variable-rate steps interpolated at the log's step
    interpolated: int = 0  # samples interpolated in them


@dataclass(frozen=True)
class ImportedDrive:
    """Samples as a receiver driver publishes them (filled stop samples included)."""

    source: str
    format: str
    time_ns: IntArray
    lat_deg: FloatArray
    lon_deg: FloatArray
    height_m: FloatArray  # NaN: the fix has no height
    speed_mps: FloatArray
    east_mps: FloatArray
    north_mps: FloatArray
    status: IntArray
    filled: BoolArray  # not a fix of the log: a stop sample, or one of a variable-rate step
    height_ref: HeightReference
    summary: ImportSummary

    @property
    def n(self) -> int:
        return int(self.time_ns.size)

    def cycle_columns(self) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """time_s from 0, speed km/h, altitude m (NaN heights linear in time between the
        neighbouring ones; None without any height) of every sample, for a cycle file."""
        t = (self.time_ns - self.time_ns[0]).astype(np.float64) / NS_PER_S
        ok = np.isfinite(self.height_m)
        h = None if not ok.any() else np.interp(t, t[ok], self.height_m[ok])
        return t, self.speed_mps * 3.6, h


# s: a receiver's time stamps jitter by a few ms (the Delft log's 1 Hz steps are 0.998-1.002 s,
# the Everland lap's 10 Hz steps 0.099-0.101 s), so a span's end is the first fix at least
# this much short of its half span away: a 1 Hz log's span stays its two neighbours
SPAN_JITTER_S = 0.01


def span_ends(time_ns: IntArray, moving: BoolArray, span_s: float) -> tuple[IntArray, IntArray]:
    """The ends (j0, j1) of the span each sample's speed from positions is taken over: the
    last sample at least ``span_s`` / 2 before it and the first at least that after it (to
    :data:`SPAN_JITTER_S`; at least its neighbours), within its segment (the samples joined by
    ``moving`` steps, no dropout or jump between them), so shortened towards a segment's
    ends; j0 = j1 for a sample alone in its segment."""
    n = time_ns.size
    idx = np.arange(n)
    seg = np.concatenate([[0], np.cumsum(~moving)])
    first = np.searchsorted(seg, seg, side="left")
    last = np.searchsorted(seg, seg, side="right") - 1
    half_ns = max(round(span_s / 2 * NS_PER_S) - round(SPAN_JITTER_S * NS_PER_S), 1)
    j0 = np.searchsorted(time_ns, time_ns - half_ns, side="right") - 1
    j1 = np.searchsorted(time_ns, time_ns + half_ns, side="left")
    j0 = np.clip(np.minimum(j0, idx - 1), first, idx)
    j1 = np.clip(np.maximum(j1, idx + 1), idx, last)
    return j0.astype(np.int64), j1.astype(np.int64)


def smoothed_positions(
    time_ns: IntArray, lat: FloatArray, lon: FloatArray, j0: IntArray, j1: IntArray
) -> tuple[FloatArray, FloatArray]:
    """The positions :func:`span_speeds` takes a speed and a direction from: where a half-span
    holds more than one step (at 5-10 Hz: 5-10 fixes either side), each sample's position is
    the value at the sample of a local line in time fitted to the fixes of its own span j0..j1
    (:func:`span_ends`, within its segment) with tricube weights (the paper's eq. 9 rule,
    :func:`hev_ecms_ros.core.smoothing.local_linear_weights`, on the fixes' times), latitude
    and longitude each (the short way round; over the tens of metres of a span the ellipsoid
    is a plane to well under a millimetre, so this is the line fitted to east and north);
    elsewhere (a 1 Hz or 2 s log, whose spans are its neighbours; a segment of at most 3
    samples) the positions as logged, to the bit. The speeds from the smoothed positions
    differ from sample to sample by the smoothed noise's change, not by the noise of the two
    new span ends (config/gnss_import.yaml speed_span_s)."""
    from hev_ecms_ros.core.smoothing import local_linear_weights

    i = np.arange(time_ns.size)
    at = np.flatnonzero(np.maximum(i - j0, j1 - i) > 1)
    if not at.size:
        return lat, lon
    counts = j1[at] - j0[at] + 1
    starts = np.cumsum(counts) - counts
    centre = np.repeat(at, counts)
    member = np.repeat(j0[at], counts) + np.arange(int(counts.sum())) - np.repeat(starts, counts)
    rel_s = (time_ns[member] - time_ns[centre]).astype(np.float64) / NS_PER_S
    coef = np.empty(member.size)
    weights: dict[bytes, FloatArray] = {}  # a uniform rate repeats the same relative times
    for a, b in zip(starts.tolist(), (starts + counts).tolist(), strict=True):
        rel = rel_s[a:b]
        key = rel.tobytes()
        if key not in weights:
            weights[key] = local_linear_weights(rel)
        coef[a:b] = weights[key]
    dlat = lat[member] - lat[centre]
    dlon = (lon[member] - lon[centre] + 180.0) % 360.0 - 180.0
    out_lat, out_lon = lat.copy(), lon.copy()
    out_lat[at] = lat[at] + np.add.reduceat(coef * dlat, starts)
    out_lon[at] = (lon[at] + np.add.reduceat(coef * dlon, starts) + 180.0) % 360.0 - 180.0
    return out_lat, out_lon


def span_speeds(
    time_ns: IntArray, lat: FloatArray, lon: FloatArray, j0: IntArray, j1: IntArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Speed (m/s; NaN for a sample alone in its segment), the metres it is taken over and the
    azimuth (deg; NaN without a chord) of each sample from the positions of its span j0..j1
    (:func:`span_ends`): the geodesics j0 -> i -> j1 over the time j0 -> j1 (the path through
    the sample itself: with a sample's neighbours as the ends, the rule of a 1 Hz log's two
    steps; a position's error along the track cancels in the sum), and the azimuth of the
    chord j0 -> j1 (centred on the sample: the tangent there on a bend driven at constant speed
    and yaw rate, with half the noise of a half-span leg)."""
    i = np.arange(time_ns.size)
    back_ok, fwd_ok = j0 < i, j1 > i
    _, back = geodesic(lat[j0], lon[j0], lat, lon)
    _, fwd = geodesic(lat, lon, lat[j1], lon[j1])
    back_s = (time_ns - time_ns[j0]).astype(np.float64) / NS_PER_S
    fwd_s = (time_ns[j1] - time_ns).astype(np.float64) / NS_PER_S
    num = np.where(back_ok, back, 0.0) + np.where(fwd_ok, fwd, 0.0)
    den = np.where(back_ok, back_s, 0.0) + np.where(fwd_ok, fwd_s, 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.where(den > 0, num / den, np.nan)
    az, chord = geodesic(lat[j0], lon[j0], lat[j1], lon[j1])
    return speed, num, np.where((j1 > j0) & (chord > 0), az, np.nan)


# the skipped line's reason for a fix :func:`clock_glitches` leaves out
CLOCK_GLITCH = (
    "fix alone at an end of the log, more than a driver's break from its neighbour in time but "
    "within one step's reach of it (a receiver clock glitch)"
)


def log_step(dt: FloatArray) -> tuple[float, float]:
    """The log's most frequent step (s, to 1 ms) and its step (:func:`nominal_step`)."""
    steps_ms, counts_ms = np.unique(np.round(dt, 3), return_counts=True)
    most_frequent = float(steps_ms[np.argmax(counts_ms)])
    return most_frequent, nominal_step(dt, most_frequent)


def clock_glitches(track: GnssTrack, rules: ImportRules) -> GnssTrack:
    """``track`` without the fix at either end whose time is a receiver clock glitch (seen in
    FIT files: the first fix stamped hours back, the last hours ahead), counted as skipped
    (:data:`CLOCK_GLITCH`, with its line or record). Such a fix is first (last) in the file's
    own record order too, alone: more than ``drive_max_gap_s`` from its neighbour in time, and
    its position is one the vehicle could have reached from (or to) that neighbour in one step
    of the log (the log's step, :func:`log_step`, of the fixes between the ends): within the
    top speed over the step plus the horizontal accuracy of both fixes, the allowance of a
    position jump (:func:`_position_jumps`). A fix that far in time yet no farther in space
    than one step would have taken the vehicle was not logged a break apart from it: it is
    the time that is wrong, and it cannot be placed. Only a single fix: a drive needs at least
    2 fixes (:func:`build_drive`), so one fix alone beyond a driver's break can be no drive,
    while 2 or more can be a short one (nothing in the config bounds a drive's length), and
    stay a drive of their own (``--drive N``); so does a fix out of reach (a real second
    drive's first fix)."""
    n = track.n
    t = track.time_ns
    far = np.diff(t) > rules.drive_max_gap_s * NS_PER_S
    if n < 3 or not (far[0] or far[-1]):
        return track
    a = 1 if far[0] else 0
    b = n - 1 if far[-1] else n
    if b - a < 2:  # no step between the fixes left to judge an end by
        return track
    _, step = log_step(np.diff(t[a:b]).astype(np.float64) / NS_PER_S)
    reach_m = rules.max_speed_mps * step + 2.0 * rules.stop_displacement_m
    lat, lon, line = track.lat_deg, track.lon_deg, track.line
    glitch: list[int] = []
    for end, nb, in_order in (
        (0, 1, a == 1 and line[0] < line[1:].min()),
        (n - 1, n - 2, b == n - 1 and line[-1] > line[:-1].max()),
    ):
        if in_order:
            _, d = geodesic(
                lat[end : end + 1], lon[end : end + 1], lat[nb : nb + 1], lon[nb : nb + 1]
            )
            if float(d[0]) <= reach_m:
                glitch.append(end)
    if not glitch:
        return track
    keep = np.ones(n, dtype=np.bool_)
    keep[glitch] = False
    return _without(track, keep, CLOCK_GLITCH)


# the kind of place a format's ``GnssTrack.line`` counts
WHERE = {"gpx": "trackpoint", "tcx": "trackpoint", "fit": "message"}


def implausible_speeds(track: GnssTrack, rules: ImportRules) -> GnssTrack:
    """``track`` without the fixes whose logged speed is above the vehicle's top speed
    (``rules.max_speed_mps``, config/vehicle.yaml: the bound above which the onboard quality
    check calls a speed implausible, ``core.onboard.quality``), counted as skipped with the
    first one's line or record: no speed the vehicle drove, but a corrupt field (a flipped byte
    of a FIT file, a spreadsheet's 1e308), which would otherwise be the cycle's speed there.
    When more than half the fixes that have a logged speed are above it, the log is not this
    vehicle's drive or its speeds are in another unit than the one read: ValueError naming the
    first."""
    v = track.speed_mps
    with np.errstate(invalid="ignore"):
        fast = v > rules.max_speed_mps  # NaN (no logged speed): not fast
    if not fast.any():
        return track
    top_kmh = rules.max_speed_mps * 3.6
    first = int(np.argmax(fast))
    where = f"{WHERE.get(track.format, 'line')} {int(track.line[first])}"
    if 2 * int(fast.sum()) > int(np.isfinite(v).sum()):
        raise ValueError(
            f"{track.source}: {where}: {int(fast.sum())} of {int(np.isfinite(v).sum())} fixes "
            f"have a logged speed above the vehicle's top speed ({top_kmh:.1f} km/h, "
            f"config/vehicle.yaml; e.g. {v[first] * 3.6:.4g} km/h): not this vehicle's drive, or "
            "its speeds are in another unit than the one read"
        )
    rest = _without(
        track,
        ~fast,
        f"logged speed above the vehicle's top speed ({top_kmh:.1f} km/h, config/vehicle.yaml: "
        "a corrupt speed field)",
    )
    if rest.n < 2:
        raise ValueError(
            f"{track.source}: {where}: {rest.n} fix(es) left once the {int(fast.sum())} whose "
            f"logged speed is above the vehicle's top speed ({top_kmh:.1f} km/h, "
            "config/vehicle.yaml) are skipped; a drive needs at least 2"
        )
    return rest


def _without(track: GnssTrack, keep: BoolArray, reason: str) -> GnssTrack:
    """``track`` with only the fixes ``keep`` says, the others counted as skipped for
    ``reason`` (with the first one's line or record)."""
    import dataclasses

    skipped = dict(track.skipped)
    first_skipped = dict(track.first_skipped)
    gone = np.flatnonzero(~keep)
    skipped[reason] = skipped.get(reason, 0) + int(gone.size)
    first_skipped.setdefault(reason, int(track.line[gone[0]]))
    arrays = ("time_ns", "lat_deg", "lon_deg", "height_m", "speed_mps", "course_deg", "status")
    return dataclasses.replace(
        track,
        **{f: getattr(track, f)[keep] for f in (*arrays, "line")},
        skipped=skipped,
        first_skipped=first_skipped,
    )


def split_drives(track: GnssTrack, rules: ImportRules) -> list[GnssTrack]:
    """The drives of a log: its fixes (without those whose logged speed is above the top
    speed, :func:`implausible_speeds`, and a clock glitch at either end,
    :func:`clock_glitches`) split at every gap longer than a driver's break
    (``rules.drive_max_gap_s``), each with the log's skipped counts."""
    import dataclasses

    track = clock_glitches(implausible_speeds(track, rules), rules)
    cuts = np.flatnonzero(np.diff(track.time_ns) > rules.drive_max_gap_s * NS_PER_S) + 1
    if not cuts.size:
        return [track]
    bounds = [0, *(int(c) for c in cuts), track.n]
    arrays = ("time_ns", "lat_deg", "lon_deg", "height_m", "speed_mps", "course_deg", "status")
    return [
        dataclasses.replace(track, **{f: getattr(track, f)[a:b] for f in (*arrays, "line")})
        for a, b in itertools.pairwise(bounds)
    ]


def _drives_text(parts: list[GnssTrack]) -> str:
    shown = [
        f"{k}: {iso_time(int(p.time_ns[0]))}, {_hms((p.time_ns[-1] - p.time_ns[0]) / NS_PER_S)}, "
        f"{p.n} fix(es)"
        for k, p in enumerate(parts[:SHOWN], start=1)
    ]
    return "; ".join(shown) + ("; ..." if len(parts) > SHOWN else "")


def build_drive(track: GnssTrack, rules: ImportRules, drive: int | None = None) -> ImportedDrive:
    """The drive of ``track`` (the ``drive``-th, from 1, of a log that holds several: fixes
    more than a driver's break apart, :func:`split_drives`)."""
    parts = split_drives(track, rules)
    if drive is None and len(parts) > 1:
        raise ValueError(
            f"{track.source}: the log holds {len(parts)} drives, fixes more than a driver's break "
            f"apart ({rules.drive_max_gap_s / 60:g} min, config/gnss_import.yaml "
            f"drive_max_gap_s): {_drives_text(parts)}; choose one with --drive N"
        )
    if drive is not None and not 1 <= drive <= len(parts):
        raise ValueError(
            f"{track.source}: --drive {drive}: the log holds {len(parts)} drive(s) "
            f"({_drives_text(parts)})"
        )
    track = parts[0 if drive is None else drive - 1]
    if track.n < 2:
        raise ValueError(
            f"{track.source}: drive {drive} is {track.n} fix at {iso_time(int(track.time_ns[0]))}"
            "; a drive needs at least 2"
        )
    of = (1 if drive is None else drive, len(parts))
    t = track.time_ns
    dt = np.diff(t).astype(np.float64) / NS_PER_S
    steps_ms, counts_ms = np.unique(np.round(dt, 3), return_counts=True)
    step, nominal = log_step(dt)  # the log's rate: its most frequent step
    if step <= 0:
        i = int(np.argmax(np.round(dt, 3) <= 0))
        raise ValueError(
            f"{track.source}: at {iso_time(int(t[i]))}: the log's most frequent step between "
            f"fixes is {dt[i]:.3g} s, under 1 ms (above 1 kHz, no GNSS receiver's rate): its "
            "times are not seconds"
        )
    most_frequent = step
    step = nominal
    step_ns = round(step * NS_PER_S)
    _, dist = geodesic(track.lat_deg[:-1], track.lon_deg[:-1], track.lat_deg[1:], track.lon_deg[1:])
    jump_steps = _position_jumps(track, dt, dist, rules)
    _check_fix_speed_unit(track, dt, dist, jump_steps, most_frequent, rules)
    jumps = tuple(Dropout(int(t[i]), float(dt[i]), float(dist[i])) for i in jump_steps)
    stops: list[Stop] = []
    dropouts: list[Dropout] = []
    var_steps: list[Dropout] = []
    var_at: list[int] = []  # the steps of var_steps
    insert_after: dict[int, int] = {}
    v_end = np.maximum(track.speed_mps[:-1], track.speed_mps[1:])  # NaN without log speeds
    v0, v1 = step_end_speeds(track.speed_mps, dt, dist, jump_steps)
    linear = linear_steps(dt, dist, v0, v1, rules)
    linear[jump_steps] = False
    for i in (int(j) for j in np.flatnonzero(dt > rules.gap_factor * step)):
        rolled = v_end[i] * dt[i]  # the log's own speed at the gap's ends, held over it
        # braking from the start speed to 0 and regaining the end speed at the adhesion limit
        # takes (v0 + v1) / a_max; without log speeds (NaN) nothing is ruled out here
        stop_and_go_s = (track.speed_mps[i] + track.speed_mps[i + 1]) / rules.max_accel_mps2
        still = (
            dist[i] <= rules.stop_displacement_m
            and not rolled > rules.stop_displacement_m
            and not stop_and_go_s > dt[i]
        )
        # a step both a stop and straight driving could explain (a crawl, a walk: a few m in a
        # few s, within the accuracy) is the one whose distance fits better: driven at the
        # ends' mean speed, or braking to 0 and back at the adhesion limit (v0^2 + v1^2) / 2a
        stop_m = (v0[i] ** 2 + v1[i] ** 2) / (2.0 * rules.max_accel_mps2)
        held_m = (v0[i] + v1[i]) / 2.0 * dt[i]
        driven = linear[i] and (not still or abs(dist[i] - held_m) < abs(dist[i] - stop_m))
        if driven:
            insert_after[i] = max(round(dt[i] / step) - 1, 0)
            var_steps.append(Dropout(int(t[i]), float(dt[i]), float(dist[i])))
            var_at.append(i)
        elif dt[i] <= rules.stop_max_gap_s and still:
            n_fill = max(round(dt[i] / step) - 1, 0)
            insert_after[i] = n_fill
            stops.append(Stop(int(t[i]), float(dt[i]), float(dist[i]), n_fill))
        else:
            dropouts.append(Dropout(int(t[i]), float(dt[i]), float(dist[i])))
    # the samples: every fix, filled samples after the fix that starts a stop or a variable-rate
    # step
    src = np.repeat(np.arange(track.n), [1 + insert_after.get(k, 0) for k in range(track.n)])
    offset = np.concatenate([np.arange(1 + insert_after.get(k, 0)) for k in range(track.n)]).astype(
        np.int64
    )
    filled = offset > 0
    time_ns = t[src] + offset * step_ns
    # a variable-rate step's samples: every field linear in time between its fixes (what the
    # log's recorder left out as unchanged); a stop's: the standing position, speed 0
    between = filled & np.isin(src, var_at)
    nxt = np.minimum(src + 1, track.n - 1)
    w = np.where(between, (offset * step_ns) / np.maximum(t[nxt] - t[src], 1), 0.0)

    def lerp(x: FloatArray) -> FloatArray:
        return np.where(between, x[src] + w * (x[nxt] - x[src]), x[src])

    lat, h = lerp(track.lat_deg), lerp(track.height_m)
    # longitude the short way round (a step across the antimeridian), back into [-180, 180)
    dlon = (track.lon_deg[nxt] - track.lon_deg[src] + 180.0) % 360.0 - 180.0
    lon = np.where(
        between, (track.lon_deg[src] + w * dlon + 180.0) % 360.0 - 180.0, track.lon_deg[src]
    )
    speed = np.where(filled & ~between, 0.0, lerp(track.speed_mps))
    course = np.where(filled, np.nan, track.course_deg[src])
    # segments: split at dropouts (no speed or azimuth across them)
    n = time_ns.size
    az, d = geodesic(lat[:-1], lon[:-1], lat[1:], lon[1:])
    dts = np.diff(time_ns).astype(np.float64) / NS_PER_S
    joined = dts <= rules.gap_factor * step + 1e-9
    joined |= np.isin(time_ns[:-1], [s.start_ns for s in stops]) | filled[1:] | filled[:-1]
    # a jump (a position error) gives no speed and no direction: as a dropout does
    jump = np.zeros(max(track.n - 1, 0), dtype=np.bool_)
    jump[jump_steps] = True
    jumped = (src[1:] != src[:-1]) & jump[np.minimum(src[:-1], jump.size - 1)]
    moving = joined & ~jumped
    j0, j1 = span_ends(time_ns, moving, rules.speed_span_s)
    lat_fit, lon_fit = smoothed_positions(time_ns, lat, lon, j0, j1)
    from_pos, _, az_span = span_speeds(time_ns, lat_fit, lon_fit, j0, j1)
    # a fix alone between two dropouts: the mean speed across the gaps around it (the only
    # speed the log gives; 0 would be a standstill the positions deny), as its azimuth below
    span_d = np.zeros(n)
    span_t = np.zeros(n)
    d_ok = np.where(jumped, 0.0, d)
    dts_ok = np.where(jumped, 0.0, dts)
    span_d[1:] += d_ok
    span_d[:-1] += d_ok
    span_t[1:] += dts_ok
    span_t[:-1] += dts_ok
    with np.errstate(invalid="ignore", divide="ignore"):
        from_pos = np.where(np.isfinite(from_pos) | ~(span_t > 0), from_pos, span_d / span_t)
    missing = ~np.isfinite(speed)
    speed = np.where(missing, from_pos, speed)
    # a fix between two jumps (a position error) has no speed of its own: linear in time
    # between the samples around that have one (as the history node fills a short dropout)
    astray = np.zeros(n, dtype=np.bool_)
    astray[1:] |= jumped
    astray[:-1] |= jumped
    astray &= ~np.isfinite(speed)
    known = np.isfinite(speed)
    if astray.any() and known.any():
        ts = (time_ns - time_ns[0]).astype(np.float64)
        speed = np.where(astray, np.interp(ts, ts[known], speed[known]), speed)
    speed_interpolated = int(astray.sum()) if known.any() else 0
    speed = np.where(np.isfinite(speed), speed, 0.0)
    az_fwd = np.full(n, np.nan)
    az_back = np.full(n, np.nan)
    az_fwd[:-1] = np.where(moving & (d > 0), az, np.nan)
    az_back[1:] = np.where(moving & (d > 0), az, np.nan)
    # a fix alone between two dropouts: the azimuth across the gap (to the next fix, else from
    # the previous), the only direction of travel the log gives
    az_gap = np.full(n, np.nan)
    az_gap[:-1] = np.where((d > 0) & ~jumped, az, np.nan)
    az_gap[1:] = np.where(
        np.isfinite(az_gap[1:]), az_gap[1:], np.where((d > 0) & ~jumped, az, np.nan)
    )
    heading = course
    for fallback in (az_span, az_fwd, az_back, az_gap):
        heading = np.where(np.isfinite(heading), heading, fallback)
    if astray.any() and np.isfinite(heading).any():
        # a fix between two jumps: the direction of the sample before it (else after it)
        ok_h = np.isfinite(heading)
        last = np.maximum.accumulate(np.where(ok_h, np.arange(n), -1))
        first_ok = int(np.argmax(ok_h))
        heading = np.where(astray, heading[np.where(last >= 0, last, first_ok)], heading)
    heading = np.where(np.isfinite(heading), heading, 0.0)
    rad = np.radians(heading)
    east = np.where(speed > 0, speed * np.sin(rad), 0.0)
    north = np.where(speed > 0, speed * np.cos(rad), 0.0)
    h, bridged = bridge_heights(time_ns, h, rules.height_bridge_s)
    fixes = track.n
    had = np.isfinite(track.speed_mps)
    speed_from = "log" if had.all() else ("positions" if not had.any() else "log and positions")
    accel = np.abs(np.diff(speed)) / np.where(dts > 0, dts, np.nan)
    accel = accel[joined & np.isfinite(accel)]
    order = np.argsort(-counts_ms, kind="stable")[:5]
    top = {float(steps_ms[i]): int(counts_ms[i]) for i in order}
    summary = ImportSummary(
        fixes,
        int((filled & ~between).sum()),
        float(t[-1] - t[0]) / NS_PER_S,
        float(dist.sum()),
        step,
        top,
        speed_from,
        bridged,
        float(speed.max()),
        float(speed.mean()),
        float(np.percentile(accel, 99)) if accel.size else 0.0,
        tuple(stops),
        tuple(dropouts),
        dict(track.skipped),
        dict(track.first_skipped),
        jumps,
        of,
        speed_interpolated,
        float(np.sum((speed[:-1] + speed[1:]) / 2.0 * dts)),
        track.damage,
        tuple(var_steps),
        int(between.sum()),
    )
    return ImportedDrive(
        track.source,
        track.format,
        time_ns,
        lat,
        lon,
        h,
        speed,
        east,
        north,
        track.status[src],
        filled,
        track.height_ref,
        summary,
    )


def nominal_step(dt: FloatArray, most_frequent: float) -> float:
    """The log's step: its most frequent one, except in a log whose steps are all whole seconds
    (to 1 ms), as a recorder that writes a point only when speed or direction changes stamps
    them (Garmin's smart recording: 1-10 s apart): there the shortest step, the rate its
    clock records at (a 2 s logger's steps are all 2 s: its step stays 2 s)."""
    whole = bool(np.all(np.abs(dt - np.round(dt)) <= 1e-3))
    return float(np.round(dt.min())) if whole and dt.size else most_frequent


def step_end_speeds(
    speed: FloatArray, dt: FloatArray, dist: FloatArray, jump_steps: IntArray
) -> tuple[FloatArray, FloatArray]:
    """The speeds at the start and the end of each step: the log's at its fixes; without one
    the mean speed of the step before (at the start) or after (at the end); at the log's first
    or last step, or next to a position jump (no speed from a position error), the other end's
    (a speed held over the step); NaN when neither end has one."""
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = dist / dt
    mean[jump_steps] = np.nan
    before = np.concatenate([[np.nan], mean[:-1]])
    after = np.concatenate([mean[1:], [np.nan]])
    v0 = np.where(np.isfinite(speed[:-1]), speed[:-1], before)
    v1 = np.where(np.isfinite(speed[1:]), speed[1:], after)
    return np.where(np.isfinite(v0), v0, v1), np.where(np.isfinite(v1), v1, v0)


def linear_steps(
    dt: FloatArray, dist: FloatArray, v0: FloatArray, v1: FloatArray, rules: ImportRules
) -> BoolArray:
    """The steps over which the vehicle moved as a straight line at speeds linear in time
    between its ends, as far as the fixes tell (config/gnss_import.yaml, variable-rate logs):
    the distance between the fixes is within the accuracy of both of the end speeds' mean held
    over the step, and the speed change is within the tyre adhesion limit. False where an end
    speed is unknown."""
    with np.errstate(invalid="ignore"):
        held = (v0 + v1) / 2.0 * dt
        return (np.abs(dist - held) <= 2.0 * rules.stop_displacement_m) & (
            np.abs(v1 - v0) <= rules.max_accel_mps2 * dt
        )


# The log's speed and the speed its positions give measure the same motion: their median
# ratio near the factor between two units is a speed logged in another unit than the one read
# (iBlue / MTK loggers write km/h in a plain SPEED column). "Near": within half the closest
# pair of factors' separation, knots and mph (1.944, 2.237: sqrt of their ratio, 7.3 %), so each
# is told from the others; a ratio elsewhere (a walker's position noise) is not a unit.
SPEED_UNITS = {
    "km/h read as m/s": 3.6,
    "mph read as m/s": 2.23694,
    "knots read as m/s": 1.94384,
    "m/s read as km/h": 1 / 3.6,
    "m/s read as mph": 1 / 2.23694,
    "m/s read as knots": 1 / 1.94384,
}
SPEED_UNIT_TOLERANCE = math.log(2.23694 / 1.94384) / 2
# samples the median is taken over at least (assumed: the ratio of one fix is a position's
# noise over a step; GPSBabel's two-point test tracks give medians anywhere)
SPEED_UNIT_MIN_SAMPLES = 10


def _check_speed_unit(
    track: GnssTrack,
    time_ns: IntArray,
    speed: FloatArray,
    from_pos: FloatArray,
    moved_m: FloatArray,
    rules: ImportRules,
) -> None:
    """ValueError when the log's speeds are its positions' speeds in another unit (median
    ratio, over the samples whose neighbouring fixes moved more than the accuracy of both)."""
    ok = np.isfinite(speed) & np.isfinite(from_pos) & (from_pos > 0)
    ok &= moved_m > 2.0 * rules.stop_displacement_m
    if ok.sum() < SPEED_UNIT_MIN_SAMPLES:
        return
    ratio = float(np.median(speed[ok] / from_pos[ok]))
    if ratio <= 0:
        return
    unit = min(SPEED_UNITS, key=lambda k: abs(math.log(ratio / SPEED_UNITS[k])))
    if abs(math.log(ratio / SPEED_UNITS[unit])) > SPEED_UNIT_TOLERANCE:
        return
    raise ValueError(
        f"{track.source}: at {iso_time(int(time_ns[np.flatnonzero(ok)[0]]))}: the log's speeds "
        f"are {ratio:.3g} x the speeds its positions give (median of {int(ok.sum())} samples; "
        f"{unit} gives {SPEED_UNITS[unit]:.3g}): a speed in another unit than the one read (a "
        "CSV names it in the column: speed_kmh, speed_mph, speed_knots, speed_mps)"
    )


def _check_fix_speed_unit(
    track: GnssTrack,
    dt: FloatArray,
    dist: FloatArray,
    jump_steps: IntArray,
    most_frequent: float,
    rules: ImportRules,
) -> None:
    """:func:`_check_speed_unit` on the log's own fixes, before any sample is filled in: each
    fix's speed from the positions over the span of :func:`span_speeds` (at least
    ``speed_span_s``), within the steps at the log's most frequent rate (``gap_factor``) and
    no jump. A variable-rate log's samples are built at its shortest step, where a span may
    move less than the accuracy's distance while its fixes' own steps do not."""
    moving = dt <= rules.gap_factor * most_frequent + 1e-9
    moving[jump_steps] = False
    t = track.time_ns
    j0, j1 = span_ends(t, moving, rules.speed_span_s)
    from_pos, moved, _ = span_speeds(t, track.lat_deg, track.lon_deg, j0, j1)
    _check_speed_unit(track, t, track.speed_mps, from_pos, moved, rules)


def _position_jumps(
    track: GnssTrack, dt: FloatArray, dist: FloatArray, rules: ImportRules
) -> IntArray:
    """The steps whose positions imply more than the vehicle's top speed, beyond the position
    accuracy of both fixes, or lead to and from a fix off its neighbours' line (a receiver's
    jump: multipath, a settling fix). The accuracy is a distance that fixes may be apart once,
    not once per step, so a step is judged three ways: over itself; over the span from each
    fix to the first fix at least ``jump_span_s`` later (at 10 Hz a step may be 2 x 9 m off in
    0.1 s, 180 m/s; over 1 s that allowance is 18 m/s at any rate): in a span whose ends are
    farther apart than the top speed covers plus the accuracy, the steps themselves faster
    than the top speed are jumps; and by the tyre adhesion limit, which keeps a vehicle within
    a_max t1 t2 / 2 of the line between its positions t1 before and t2 after (a few cm at 10 Hz):
    the fix farthest off among its neighbours, off by more than that and the accuracy, between
    neighbours not a jump apart, is a stray one, both its steps jumps.
    When most steps are faster than the top speed, the log is not one vehicle's track or its
    times are not seconds: ValueError (saying so when the file is a plan, ``track.planned``)."""
    allowance = 2.0 * rules.stop_displacement_m
    fast = np.maximum(dist - allowance, 0.0) > rules.max_speed_mps * dt
    t = (track.time_ns - track.time_ns[0]).astype(np.float64) / NS_PER_S
    end = np.searchsorted(t, t + rules.jump_span_s - 1e-9, side="left")  # span j..end[j]
    has = np.flatnonzero(end < track.n)
    if has.size:
        b = end[has]
        _, span_m = geodesic(
            track.lat_deg[has], track.lon_deg[has], track.lat_deg[b], track.lon_deg[b]
        )
        over = span_m - allowance > rules.max_speed_mps * (t[b] - t[has])
        # the steps inside a span that moves too far: +1 at its first step, -1 after its last
        cover = np.zeros(track.n, dtype=np.int64)
        np.add.at(cover, has[over], 1)
        np.add.at(cover, b[over], -1)
        inside = np.cumsum(cover)[:-1] > 0
        fast |= inside & (dist > rules.max_speed_mps * dt)
    too_fast = np.flatnonzero(fast)
    if 2 * too_fast.size > dt.size:
        i = int(too_fast[0])
        raise ValueError(
            f"{track.source}: at {iso_time(int(track.time_ns[i]))}: {too_fast.size} of {dt.size} "
            f"steps between fixes move faster than the vehicle's top speed "
            f"({rules.max_speed_mps * 3.6:.0f} km/h, config/vehicle.yaml; e.g. "
            f"{dist[i]:.0f} m in {dt[i]:.3g} s): not one vehicle's track, or its times are not "
            "seconds" + (f"; the file is {track.planned}" if track.planned else "")
        )
    if track.n >= 3:
        # a fix off the line between its neighbours: over t1 then t2 the vehicle leaves that
        # line by at most a_max t1 t2 / 2 (tyre adhesion), its fix by the accuracy more, its
        # neighbours' mean by the accuracy too: both its steps are jumps
        t1, t2 = dt[:-1], dt[1:]
        w = np.divide(t1, t1 + t2, out=np.zeros_like(t1), where=t1 + t2 > 0)
        lat = track.lat_deg[:-2] + w * (track.lat_deg[2:] - track.lat_deg[:-2])
        dlon = (track.lon_deg[2:] - track.lon_deg[:-2] + 180.0) % 360.0 - 180.0  # short way
        lon = (track.lon_deg[:-2] + w * dlon + 180.0) % 360.0 - 180.0
        _, off_m = geodesic(track.lat_deg[1:-1], track.lon_deg[1:-1], lat, lon)
        # the fixes next to a stray one are off the line through it by half as much: the fix
        # farthest off among neighbours whose neighbours are not a jump apart is the stray one
        # (a track that moves and stays there is a jump of one step)
        pad = np.concatenate([[-np.inf], off_m, [-np.inf]])
        peak = (off_m >= pad[:-2]) & (off_m >= pad[2:])
        _, across_m = geodesic(
            track.lat_deg[:-2], track.lon_deg[:-2], track.lat_deg[2:], track.lon_deg[2:]
        )
        linked = across_m - allowance <= rules.max_speed_mps * (t1 + t2)
        off_max = allowance + rules.max_accel_mps2 * t1 * t2 / 2.0
        astray = peak & linked & (off_m > off_max)
        fast[:-1] |= astray
        fast[1:] |= astray
    jumps = np.flatnonzero(fast)
    return jumps.astype(np.int64)


def bridge_heights(time_ns: IntArray, h: FloatArray, max_gap_s: float) -> tuple[FloatArray, int]:
    """Heights missing at a sample (an RMC-only NMEA epoch between GGA epochs) linear in time
    between the samples around it that have one, when those are at most ``max_gap_s`` apart
    (the gap the history node bridges, config/gnss.yaml); the heights and how many were
    filled."""
    ok = np.isfinite(h)
    if ok.all() or not ok.any():
        return h, 0
    t = (time_ns - time_ns[0]).astype(np.float64) / NS_PER_S
    idx = np.flatnonzero(ok)
    pos = np.searchsorted(idx, np.arange(h.size))
    inner = (~ok) & (pos > 0) & (pos < idx.size)
    prev = idx[np.clip(pos - 1, 0, idx.size - 1)]
    nxt = idx[np.clip(pos, 0, idx.size - 1)]
    span = t[nxt] - t[prev]
    fill = inner & (span <= max_gap_s + 1e-9)
    out = h.copy()
    out[fill] = np.interp(t[fill], t[ok], h[ok])
    return out, int(fill.sum())


HEIGHT_TEXT = {
    "ellipsoid": "WGS-84 ellipsoidal (as sensor_msgs/NavSatFix.altitude is defined)",
    "msl": "above mean sea level, as logged (the log gives no geoid separation; NavSatFix "
    "wants ellipsoidal heights: they differ by the geoid undulation, which changes by well "
    "under 1 m per km and so leaves the slope as it is)",
    "unknown": "reference unknown",
}


SHOWN = 5  # stops and dropouts listed in the summary (the longest)


def _hms(s: float) -> str:
    s = round(s)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _undated(drive: ImportedDrive) -> bool:
    """An NMEA log without a dated RMC (GGA only): its stamps count from 1970-01-01."""
    return drive.format == "nmea" and int(drive.time_ns[0]) < 2 * 86_400 * NS_PER_S


def summary_text(drive: ImportedDrive, bag: Path | None = None, cycle: Path | None = None) -> str:
    """The import summary in the layout of ``hev-ecms bag-info``."""
    s = drive.summary
    pad = " " * 19
    lines = [
        f"Log:               {drive.source} ({drive.format}, {s.fixes} fixes"
        + (f"; drive {s.drive_of[0]} of {s.drive_of[1]}" if s.drive_of[1] > 1 else "")
        + ")",
        *([f"Damaged:           {s.damage}"] if s.damage else []),
        f"Samples:           {drive.n} ({s.fixes} fixes + {s.filled} filled in stops"
        + (f" + {s.interpolated} interpolated in variable-rate steps" if s.bridged else "")
        + ")",
        f"Duration:          {s.duration_s:.1f} s ({_hms(s.duration_s)}), "
        f"{iso_time(int(drive.time_ns[0]))} .. {iso_time(int(drive.time_ns[-1]))}"
        + (" (the log gives no date: UTC times of day from 1970-01-01)" if _undated(drive) else ""),
        f"Distance:          {s.travelled_m / 1000:.3f} km (the speeds integrated, trapezoidal, "
        "as the cycle file drives it)",
        f"{pad}{s.distance_m / 1000:.3f} km geodesic between consecutive fixes (WGS-84; "
        "position noise adds its zig-zag)",
        f"Rate:              {1 / s.step_s:.2f} Hz ("
        + (
            f"most frequent step {s.step_s:g} s"
            if s.step_s == next(iter(s.steps), s.step_s)
            else f"step {s.step_s:g} s, the shortest of a log stamped in whole seconds"
        )
        + "; steps "
        + ", ".join(f"{k:g} s x{v}" for k, v in s.steps.items())
        + ")",
        f"Speed:             from the {s.speed_from}; max {s.max_speed_mps * 3.6:.1f} km/h, "
        f"mean {s.mean_speed_mps * 3.6:.1f} km/h, |acceleration| p99 {s.accel_p99_mps2:.2f} "
        "m/s^2",
        (
            "Heights:           none in the log (a flat road)"
            if not np.isfinite(drive.height_m).any()
            else f"Heights:           {HEIGHT_TEXT[drive.height_ref]}; "
            f"{int(np.isfinite(drive.height_m).sum())} of {drive.n} samples have one"
            + (
                f" ({s.heights_bridged} interpolated between fixes at most the bridged gap apart)"
                if s.heights_bridged
                else ""
            )
        ),
    ]
    lines.append(
        f"Stops:             {len(s.stops)} logger gap(s) turned into stops"
        + (f" ({s.filled} samples filled)" if s.stops else "")
    )
    for st in sorted(s.stops, key=lambda x: -x.duration_s)[:SHOWN]:
        lines.append(
            f"{pad}{st.duration_s:g} s from {iso_time(st.start_ns)} "
            f"(moved {st.displacement_m:.1f} m)"
        )
    if s.bridged:
        lines.append(
            f"Variable rate:     {len(s.bridged)} step(s) with points left out whose "
            "fixes say the vehicle went straight at speeds linear between their ends (distance "
            "within the fixes' accuracy of the end speeds held): interpolated at the "
            f"{s.step_s:g} s step ({s.interpolated} samples), not dropouts"
        )
    lost = sum(d.duration_s for d in s.dropouts)
    lines.append(
        f"Dropouts:          {len(s.dropouts)}, {lost:g} s in all (left as gaps: nothing filled "
        "in)" + (f"; the {SHOWN} longest:" if len(s.dropouts) > SHOWN else "")
    )
    for dr in sorted(s.dropouts, key=lambda x: -x.duration_s)[:SHOWN]:
        lines.append(
            f"{pad}{dr.duration_s:g} s from {iso_time(dr.start_ns)} (moved "
            f"{dr.displacement_m:.0f} m)"
        )
    if s.jumps:
        lines.append(
            f"Jumps:             {len(s.jumps)} step(s) whose positions move faster than the "
            "vehicle's top speed or to a fix off its neighbours' line (positions kept as logged"
            + (
                "; a position error: no speed from them"
                if s.speed_from != "log"
                else "; the speeds are the log's"
            )
            + (
                f"; the speed of {s.jump_speeds} sample(s) between two jumps linear in time "
                "between the samples around"
                if s.jump_speeds
                else ""
            )
            + ")"
        )
        for j in s.jumps[:SHOWN]:
            lines.append(
                f"{pad}{j.displacement_m:.0f} m in {j.duration_s:g} s from {iso_time(j.start_ns)}"
            )
    total = sum(s.skipped.values())
    lines.append(f"Skipped:           {total} row(s)" + ("" if total else " (none)"))
    for reason, count in s.skipped.items():
        lines.append(f"{pad}{count} {reason} (first at line/record {s.first_skipped[reason]})")
    if bag is not None:
        lines.append(
            f"Bag:               {bag} (/gnss/fix NavSatFix + /gnss/vel TwistStamped, {drive.n} "
            "each)"
        )
    if cycle is not None:
        lines.append(f"Cycle:             {cycle} (time_s,speed_kmh[,altitude_m], {drive.n} rows)")
    return "\n".join(lines)
