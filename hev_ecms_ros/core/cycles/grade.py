"""Road grade from GNSS altitude: the one rule of the history node, the bag reader, cycle files.

A receiver's altitude is noisy (GPS SPS: 15 m vertical, 95 %), settles over the first seconds
after a fix and wanders slowly; the altitude difference of one 1 s sample, divided by the
distance of that sample, is noise at low speed (|Δh| > v·dt: no angle has that sine). The rule:

* **distance, not time**: the vehicle's travelled distance s advances by ``speed·dt`` per
  sample (the altitude recursion of ``cycle.py``); a sample whose step is at most
  :data:`MIN_STEP` (standing) adds nothing: its altitude says nothing about the road and the
  slope is held;
* **a causal least-squares line over the last ``window_m`` metres**: the grade dh/ds is the
  slope of the least-squares line through the (s, h) points of the moving samples whose
  distance lies within ``window_m`` behind the newest (the oldest point kept is the newest
  one at least ``window_m`` behind, so the fit spans the whole window). It sees only the past
  (the history node cannot see the future): for a grade changing along the road it is a
  parabolically weighted mean of the grade over the window, centred ``window_m / 2`` behind
  the vehicle (the delay: half the window, in distance). The window length and its source are
  in config/gnss.yaml (``grade_window_m``);
* **clipped to the steepest road** of config/gnss.yaml (``max_grade_pct``, rise/run):
  |sin θ| <= sin(atan(max_grade)), so an estimate is always a road angle;
* **settling and restarts**: until the points span the whole window (the first ``window_m``
  metres, and again after :meth:`GradeEstimator.rebase`: a dropout, an implausible altitude
  step such as a receiver settling after its fix) the slope is held (``initial_slope`` at the
  start).

On a road of constant grade the estimate is exact once the window is full (a line fits a line);
on a flat road (constant altitude) it is exactly 0. :func:`slope_from_altitude` applies the
same :class:`GradeEstimator` to a whole trace, so batch and per-sample results are identical.
An importer of a drive log calls ``cycles.resample`` (any time base: onto the 1 s grid, then
this rule) or :func:`slope_from_altitude` on a trace already on a uniform grid.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.config import check_range, load_yaml
from hev_ecms_ros.core.cycles.cycle import _as_1d
from hev_ecms_ros.core.types import FloatArray

MIN_STEP = 1e-9  # m: at most this travelled distance per sample counts as standing
# The running sums are re-centred on the oldest point once the distance since their origin
# exceeds this many windows (keeps Σs² small against the window's spread: no cancellation).
RECENTRE_WINDOWS = 8.0


@dataclass(frozen=True)
class GradeParams:
    """The grade-from-altitude rule's parameters (config/gnss.yaml, sources there)."""

    window_m: float  # m, distance window of the least-squares line
    max_grade: float  # -, rise/run of the steepest road (tan θ)
    # m, vertical accuracy of a fix: an altitude step larger than the steepest road allows
    # plus this is implausible (:func:`altitude_step`); inf: no such check
    altitude_accuracy_m: float = math.inf

    @property
    def max_sine(self) -> float:
        """sin θ of the steepest road: the clip of dh/ds."""
        return math.sin(math.atan(self.max_grade))

    @property
    def max_slope(self) -> float:
        """θ of the steepest road in rad."""
        return math.atan(self.max_grade)


def parse_grade_params(data: dict[str, object], where: str = "gnss") -> GradeParams:
    """``grade_window_m``, ``max_grade_pct`` and ``altitude_accuracy_m`` of a config/gnss.yaml
    mapping."""
    for key in ("grade_window_m", "max_grade_pct", "altitude_accuracy_m"):
        if key not in data:
            raise ValueError(f"{where}: missing key {key!r}")
    window = check_range(where, "grade_window_m", data["grade_window_m"], 1.0, 1e5)
    grade = check_range(where, "max_grade_pct", data["max_grade_pct"], 1.0, 100.0)
    accuracy = check_range(where, "altitude_accuracy_m", data["altitude_accuracy_m"], 0.0, 1e3)
    return GradeParams(window, grade / 100.0, accuracy)


def altitude_step(
    altitude: float,
    reference: float,
    speed: float,
    dt_s: float,
    max_sine: float,
    accuracy_m: float,
) -> bool:
    """The altitude moved more since ``reference`` (``dt_s`` earlier, at most ``speed`` m/s)
    than the steepest road allows (``max_sine``: its sin θ) plus the altitude accuracy: a
    receiver settling after its fix or jumping, not the road."""
    allowed = max(speed, 0.0) * max(dt_s, 0.0) * max_sine
    return abs(altitude - reference) > allowed + accuracy_m


def load_grade_params(path: str | Path | None = None) -> GradeParams:
    """The grade rule of config/gnss.yaml (or of ``path``)."""
    if path is None:
        return parse_grade_params(load_yaml("gnss"), "gnss.yaml")
    return parse_grade_params(load_yaml(path), str(path))


class GradeEstimator:
    """The per-sample grade rule (module docstring): ``update(speed, altitude)`` per sample.

    ``slope`` is the current estimate (rad), ``altitude`` the last sample's altitude,
    ``distance`` the distance travelled since the start (m).
    """

    def __init__(
        self, dt: float, initial_slope: float = 0.0, params: GradeParams | None = None
    ) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt: must be > 0, got {dt}")
        self.dt = float(dt)
        self.params = params if params is not None else load_grade_params()
        self.initial_slope = float(initial_slope)
        self.reset()

    def reset(self) -> None:
        self.slope = self.initial_slope
        self.distance = 0.0
        self._altitude: float | None = None
        self._restart()

    def _restart(self) -> None:
        self._points: deque[tuple[float, float]] = deque()  # (s, h) of the window
        self._origin = self.distance  # the running sums are of s − origin and h − h0
        self._h0: float | None = None
        self._n = 0
        self._sx = self._sy = self._sxx = self._sxy = 0.0

    @property
    def altitude(self) -> float | None:
        """The altitude of the previous sample (None before the first)."""
        return self._altitude

    @property
    def points(self) -> int:
        """(s, h) points in the window."""
        return len(self._points)

    def rebase(self, altitude: float) -> None:
        """Start a new window at ``altitude`` (the current distance) and hold the slope: after a
        dropout or an implausible altitude step the earlier altitudes say nothing about the
        road ahead of it."""
        h = float(altitude)
        if not math.isfinite(h):
            raise ValueError(f"GradeEstimator.rebase: non-finite altitude {h}")
        self._restart()
        self._add(self.distance, h)
        self._altitude = h

    def skip(self, speed: float) -> float:
        """A sample without a usable altitude: the distance travelled advances, no point is
        added, the slope is held; returns it."""
        v = float(speed)
        if math.isfinite(v) and v * self.dt > MIN_STEP:
            self.distance += v * self.dt
        return self.slope

    def update(self, speed: float, altitude: float) -> float:
        """The slope in rad at this sample (speed m/s, altitude m)."""
        v, h = float(speed), float(altitude)
        if not (math.isfinite(v) and math.isfinite(h)):
            raise ValueError(f"GradeEstimator.update: non-finite speed {v} or altitude {h}")
        if v < 0:
            raise ValueError(f"GradeEstimator.update: negative speed {v} m/s")
        if self._altitude is None:
            self._add(self.distance, h)
        else:
            step = v * self.dt
            if step > MIN_STEP:
                self.distance += step
                self._add(self.distance, h)
                self._fit()
        self._altitude = h
        return self.slope

    def _add(self, s: float, h: float) -> None:
        pts = self._points
        pts.append((s, h))
        self._accumulate(s, h, 1.0)
        window = self.params.window_m
        while len(pts) > 2 and s - pts[1][0] >= window:
            old_s, old_h = pts.popleft()
            self._accumulate(old_s, old_h, -1.0)
        if s - self._origin > RECENTRE_WINDOWS * window:
            self._origin = pts[0][0]
            self._n = 0
            self._sx = self._sy = self._sxx = self._sxy = 0.0
            for ps, ph in pts:
                self._accumulate(ps, ph, 1.0)

    def _accumulate(self, s: float, h: float, sign: float) -> None:
        if self._h0 is None:
            self._h0 = h
        x = s - self._origin
        h = h - self._h0
        self._n += int(sign)
        self._sx += sign * x
        self._sy += sign * h
        self._sxx += sign * x * x
        self._sxy += sign * x * h

    def _fit(self) -> None:
        pts = self._points
        if len(pts) < 2 or pts[-1][0] - pts[0][0] < self.params.window_m:
            return  # the window is not yet full: hold
        n = float(self._n)
        den = n * self._sxx - self._sx * self._sx
        if not den > 0.0:
            return
        grade = (n * self._sxy - self._sx * self._sy) / den
        lim = self.params.max_sine
        self.slope = math.asin(min(lim, max(-lim, grade)))


def slope_from_altitude(
    speed: ArrayLike,
    altitude: ArrayLike,
    dt: float,
    initial_slope: float = 0.0,
    params: GradeParams | None = None,
) -> FloatArray:
    """The slope (rad) of every sample of a (speed m/s, altitude m) trace on a grid of ``dt``
    s: :class:`GradeEstimator` sample by sample (module docstring), so identical to the
    history node's per-sample result."""
    v = _as_1d("speed", speed)
    h = _as_1d("altitude", altitude)
    if v.size != h.size:
        raise ValueError(f"mismatched lengths: speed {v.size}, altitude {h.size}")
    if not dt > 0:
        raise ValueError(f"dt: must be > 0, got {dt}")
    bad = np.flatnonzero(~(np.isfinite(v) & np.isfinite(h)) | (v < 0))
    if bad.size:
        k = int(bad[0])
        raise ValueError(
            f"sample {k}: speed {v[k]} m/s, altitude {h[k]} m: speed must be finite and >= 0, "
            "altitude finite"
        )
    est = GradeEstimator(dt, initial_slope, params)
    p = est.params
    out = np.empty(v.size)
    last_v = 0.0
    for k, (vk, hk) in enumerate(zip(v.tolist(), h.tolist(), strict=True)):
        ref = est.altitude
        if (
            k > 0
            and ref is not None
            and altitude_step(hk, ref, max(vk, last_v), dt, p.max_sine, p.altitude_accuracy_m)
        ):
            # as the history node: the slope held, a new window from the new altitude
            out[k] = est.skip(vk)
            est.rebase(hk)
        else:
            out[k] = est.update(vk, hk)
        last_v = vk
    return out
