"""Roads: slope over travelled distance, and slope recovered from altitude.

A road is a slope as a function of the travelled distance ``s`` (:class:`RandomRoad`: seeded,
piecewise constant, blended); :func:`random_slope_road` puts a cycle's speed trace on one.
:func:`slope_from_altitude` inverts the cycle's altitude recursion (see ``cycle.py``) and
:class:`SlopeEstimator` is its per-sample form, which the onboard history uses;
:func:`observed` is a cycle as the onboard history sees it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.config import check_keys, check_mapping, check_range, load_yaml
from hev_ecms_ros.core.cycles.cycle import DriveCycle, _as_1d, travelled_distance
from hev_ecms_ros.core.types import FloatArray


@dataclass(frozen=True)
class RoadParams:
    """Random road: slope piecewise constant over random-length segments, blended smoothly."""

    segment_length_min: float  # m
    segment_length_max: float  # m
    slope_min: float  # rad
    slope_max: float  # rad
    blend_length: float  # m, raised-cosine transition centred on each segment boundary


def parse_road_params(data: dict[str, Any], section: str = "road") -> RoadParams:
    keys = {"segment_length_min", "segment_length_max", "slope_min_deg", "slope_max_deg"}
    check_keys(section, data, keys | {"blend_length"})
    lmin = check_range(section, "segment_length_min", data["segment_length_min"], 0.0, lo_open=True)
    lmax = check_range(section, "segment_length_max", data["segment_length_max"], lmin)
    smin = check_range(section, "slope_min_deg", data["slope_min_deg"], -45.0, 45.0)
    smax = check_range(section, "slope_max_deg", data["slope_max_deg"], smin, 45.0)
    blend = check_range(section, "blend_length", data["blend_length"], 0.0, lmin)
    return RoadParams(lmin, lmax, math.radians(smin), math.radians(smax), blend)


def load_road_params(path: str | Path | None = None) -> RoadParams:
    """The ``road`` section of config/scenario.yaml (or of ``path``)."""
    data = load_yaml(path if path is not None else "scenario")
    return parse_road_params(check_mapping("scenario.road", data.get("road")), "scenario.road")


@dataclass(frozen=True)
class RandomRoad:
    """Slope as a function of travelled distance.

    ``boundaries[i]`` (m) separates segment i (slope ``values[i]``) from segment i+1. Around
    every boundary the slope changes over ``blend`` metres by a raised cosine, so it is
    continuous with a continuous derivative; between blends it is the segment's value. The
    road beyond the last boundary keeps the last value.
    """

    boundaries: FloatArray
    values: FloatArray
    blend: float

    @classmethod
    def generate(cls, params: RoadParams, seed: int, length: float) -> RandomRoad:
        """Seeded road covering at least ``length`` m.

        Segments are drawn one at a time (length, then slope) from ``default_rng(seed)``, so a
        longer road with the same seed extends a shorter one: same seed, same road.
        """
        rng = np.random.default_rng(seed)
        bounds: list[float] = []
        values = [float(rng.uniform(params.slope_min, params.slope_max))]
        s = 0.0
        while s <= length + params.blend_length:
            s += float(rng.uniform(params.segment_length_min, params.segment_length_max))
            bounds.append(s)
            values.append(float(rng.uniform(params.slope_min, params.slope_max)))
        return cls(np.array(bounds), np.array(values), params.blend_length)

    def slope_at(self, distance: ArrayLike) -> FloatArray:
        """Slope in rad at the given travelled distance(s) in m."""
        s = np.asarray(distance, dtype=np.float64)
        b, v, half = self.boundaries, self.values, 0.5 * self.blend
        j = np.searchsorted(b, s, side="right")  # segment index: number of boundaries <= s
        out = v[j].astype(np.float64)
        if half > 0.0:
            m = b.size
            # just past boundary j-1
            jl = np.clip(j - 1, 0, m - 1)
            near_lo = (j > 0) & (s - b[jl] < half)
            # just before boundary j
            ju = np.clip(j, 0, m - 1)
            near_hi = (j < m) & (b[ju] - s < half)
            for near, k in ((near_lo, jl), (near_hi, ju)):
                u = (s - b[k] + half) / self.blend
                w = 0.5 - 0.5 * np.cos(np.pi * u)
                blended = v[k] + (v[k + 1] - v[k]) * w
                out = np.where(near, blended, out)
        return np.asarray(out, dtype=np.float64)


def random_slope_road(
    cycle: DriveCycle, seed: int, params: RoadParams | None = None, name: str | None = None
) -> DriveCycle:
    """The cycle's speed trace on a seeded random road (params from scenario.yaml ``road:``).

    The slope of sample k is the road's slope at the distance travelled up to sample k, so a
    standing vehicle keeps its slope.
    """
    p = params if params is not None else load_road_params()
    s = travelled_distance(cycle.speed, cycle.dt)
    road = RandomRoad.generate(p, int(seed), float(s[-1]))
    return cycle.with_slope(road.slope_at(s), name or f"{cycle.name}@road{seed}")


# --- slope from altitude ----------------------------------------------------------------------
MIN_STEP = 1e-9  # m: below this travelled distance per sample the slope is held


def slope_from_altitude(
    speed: ArrayLike, altitude: ArrayLike, dt: float, initial_slope: float = 0.0
) -> FloatArray:
    """Invert ``h[k] = h[k-1] + speed[k]·dt·sin(slope[k])``.

    ``slope[k] = arcsin(clip((h[k] - h[k-1]) / (speed[k]·dt), -1, 1))`` when the step
    ``speed[k]·dt`` exceeds 1e-9 m. At standstill the altitude says nothing about the road, so
    the previous slope is held; before the first movement (and at k = 0, which has no interval
    behind it) the slope is ``initial_slope``. A road slope that changes while the vehicle
    stands is therefore invisible: the estimate is the slope of the last travelled interval.
    Element by element identical to :class:`SlopeEstimator`.
    """
    v = _as_1d("speed", speed)
    h = _as_1d("altitude", altitude)
    if v.size != h.size:
        raise ValueError(f"mismatched lengths: speed {v.size}, altitude {h.size}")
    if not dt > 0:
        raise ValueError(f"dt: must be > 0, got {dt}")
    out = np.full(v.size, float(initial_slope))
    if v.size < 2:
        return out
    step = v[1:] * dt
    moving = step > MIN_STEP
    ratio = np.diff(h)[moving] / step[moving]
    raw = np.arcsin(np.clip(ratio, -1.0, 1.0))
    idx = np.flatnonzero(moving) + 1
    # forward fill: each sample takes the value of the last moving sample at or before it
    last = np.zeros(v.size, dtype=np.intp)
    last[idx] = np.arange(1, idx.size + 1)
    last = np.maximum.accumulate(last)
    values = np.concatenate([[float(initial_slope)], raw])
    return np.asarray(values[last], dtype=np.float64)


class SlopeEstimator:
    """Per-sample slope from (speed, altitude): the onboard form of :func:`slope_from_altitude`.

    ``update`` gives bit-identical results to the batch function on the same samples.
    """

    def __init__(self, dt: float, initial_slope: float = 0.0) -> None:
        if not dt > 0:
            raise ValueError(f"dt: must be > 0, got {dt}")
        self.dt = float(dt)
        self.initial_slope = float(initial_slope)
        self.reset()

    def reset(self) -> None:
        self.slope = self.initial_slope
        self._altitude: float | None = None

    @property
    def altitude(self) -> float | None:
        """The altitude of the previous sample (the next interval starts there)."""
        return self._altitude

    def rebase(self, altitude: float) -> None:
        """Start the next interval at ``altitude`` and keep the slope (after an altitude step or a
        gap the difference to the previous altitude says nothing about the road)."""
        h = float(altitude)
        if not math.isfinite(h):
            raise ValueError(f"SlopeEstimator.rebase: non-finite altitude {h}")
        self._altitude = h

    def update(self, speed: float, altitude: float) -> float:
        """Slope in rad of the interval ending at this sample."""
        v, h = float(speed), float(altitude)
        if not (math.isfinite(v) and math.isfinite(h)):
            raise ValueError(f"SlopeEstimator.update: non-finite speed {v} or altitude {h}")
        if v < 0:
            raise ValueError(f"SlopeEstimator.update: negative speed {v} m/s")
        if self._altitude is not None:
            step = np.float64(v) * self.dt
            if step > MIN_STEP:
                ratio = (np.float64(h) - np.float64(self._altitude)) / step
                self.slope = float(np.arcsin(np.clip(ratio, -1.0, 1.0)))
        self._altitude = h
        return self.slope


def observed(cycle: DriveCycle, initial_slope: float = 0.0) -> DriveCycle:
    """The cycle as the onboard history node sees it: slope re-derived from the altitude.

    The altitude is kept unchanged; the slope equals the road slope wherever the vehicle moved
    and is held (``initial_slope`` before the first movement) while it stands.
    """
    slope = slope_from_altitude(cycle.speed, cycle.altitude, cycle.dt, initial_slope)
    return DriveCycle(cycle.name, cycle.time, cycle.speed, slope, cycle.altitude)
