"""Roads: slope over travelled distance, and slope recovered from altitude.

Two seeded roads, both functions of the travelled distance ``s``:

* :class:`RandomRoad` (the Markov database's road, paper section 2.1.1: slope piecewise
  constant within ±10°, blended); :func:`random_slope_road` puts a cycle's speed trace on one;
* :class:`ClosedRoad` (the road stress case of the scenarios): a band-limited altitude profile
  whose altitude returns exactly to its start at the end of the trip and whose grade never
  exceeds a road-design maximum; :func:`closed_road` puts a cycle's speed trace on one.

:func:`observed` is a cycle as the onboard history sees it: its slope re-derived from the
altitude by the grade rule of ``grade.py`` (the one the history node applies per sample).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.config import (
    check_int,
    check_keys,
    check_mapping,
    check_range,
    load_yaml,
)
from hev_ecms_ros.core.cycles.cycle import DriveCycle, travelled_distance
from hev_ecms_ros.core.cycles.grade import (
    MIN_STEP,
    GradeParams,
    load_grade_params,
    slope_from_altitude,
)
from hev_ecms_ros.core.cycles.routes import steepest_text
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


# --- closed road: band-limited altitude that returns to its start --------------------------
@dataclass(frozen=True)
class ClosedRoadParams:
    """A closed road (config/scenario.yaml ``closed_road:``; the sources are stated there)."""

    max_grade: float  # -, design maximum grade rise/run (tan θ), e.g. 0.06
    wavelength_min: float  # m, shortest wavelength of the altitude profile
    wavelength_max: float  # m, longest wavelength of the altitude profile
    seed: int  # road seed of a cycle that has none of its own (standard cycles, files)


def parse_closed_road_params(
    data: dict[str, Any], section: str = "closed_road", steepest: GradeParams | None = None
) -> ClosedRoadParams:
    """The closed road's parameters; its design grade no steeper than the steepest road of
    ``steepest`` (default config/gnss.yaml ``max_grade_pct``, its source there): the bound the
    observed slope is clipped to (``observed``), so the road's peaks stay observable."""
    check_keys(section, data, {"max_grade_pct", "wavelength_min_m", "wavelength_max_m", "seed"})
    grade = check_range(section, "max_grade_pct", data["max_grade_pct"], 0.0, lo_open=True)
    limit = steepest if steepest is not None else load_grade_params()
    if grade / 100.0 > limit.max_grade:
        raise ValueError(
            f"{section}.max_grade_pct: {grade:g} % is steeper than {steepest_text(limit)}"
        )
    lmin = check_range(section, "wavelength_min_m", data["wavelength_min_m"], 0.0, lo_open=True)
    lmax = check_range(section, "wavelength_max_m", data["wavelength_max_m"], lmin, lo_open=True)
    return ClosedRoadParams(grade / 100.0, lmin, lmax, check_int(section, "seed", data["seed"], 0))


# Peak search of the grade (a trigonometric polynomial of degree M in u = s/L): a grid of
# PEAK_GRID_PER_DEGREE·M points, then every local grid maximum within PEAK_REFINE_SHARE of
# the best is refined by a bounded scalar search between its grid neighbours.
PEAK_GRID_PER_DEGREE = 64
PEAK_REFINE_SHARE = 0.9


@dataclass(frozen=True)
class ClosedRoad:
    """Altitude h(s) over a trip of ``length`` metres that ends where it started.

    The grade along the road, dh/ds = sin θ, is a sum of cosines of distance whose wavelengths
    are the whole fractions of the trip, ``length / m``, lying in [wavelength_min,
    wavelength_max] (band-limited, periodic over the trip):

        dh/ds = a · Σ_m cos(2π m u + φ_m),   u = s / length,
        h(s)  = a · Σ_m length / (2π m) · (sin(2π frac(m u) + φ_m) − sin φ_m),

    every m of the band with the same amplitude (a flat grade spectrum in the band) and a
    phase φ_m drawn uniformly in [0, 2π) from ``default_rng(seed)``. ``frac(m·1) = 0``
    exactly, so h(length) − h(0) = 0 exactly in floating point, not only to rounding. The
    amplitude ``a`` makes the steepest point of the whole trip exactly the design maximum:
    max |dh/ds| = sin(atan(max_grade)) (a stress case: the road reaches its design limit).
    Beyond ``length`` the altitude stays at the start's (the trip has ended).
    """

    length: float  # m
    harmonics: FloatArray  # m values (integers, as floats)
    phases: FloatArray  # rad
    amplitude: float  # - (grade amplitude of each harmonic)

    @classmethod
    def generate(cls, params: ClosedRoadParams, seed: int, length: float) -> ClosedRoad:
        """The seeded closed road over a trip of ``length`` m.

        ValueError when no whole fraction of the trip lies in the wavelength band (a trip
        shorter than ``wavelength_min``: no hill of the band closes within it).
        """
        if not (math.isfinite(length) and length > 0):
            raise ValueError(f"closed road: trip length must be > 0 m, got {length}")
        m_lo = max(1, math.ceil(length / params.wavelength_max - 1e-9))
        m_hi = math.floor(length / params.wavelength_min + 1e-9)
        if m_hi < m_lo:
            raise ValueError(
                f"closed road: the trip travels {length:.0f} m, shorter than the shortest "
                f"wavelength {params.wavelength_min:.0f} m of config/scenario.yaml closed_road: "
                "no hill of the band closes within it; use the flat road"
            )
        harmonics = np.arange(m_lo, m_hi + 1, dtype=np.float64)
        phases = np.random.default_rng(int(seed)).uniform(0.0, 2.0 * math.pi, harmonics.size)
        unit = cls(float(length), harmonics, phases, 1.0)
        peak = unit._peak_grade()
        target = math.sin(math.atan(params.max_grade))
        return cls(float(length), harmonics, phases, target / peak)

    def _u(self, distance: ArrayLike) -> FloatArray:
        s = np.asarray(distance, dtype=np.float64)
        return np.asarray(np.clip(s / self.length, 0.0, 1.0), dtype=np.float64)

    def grade_at(self, distance: ArrayLike) -> FloatArray:
        """dh/ds = sin θ (along the road) at the given travelled distance(s) in m."""
        u = self._u(distance)
        arg = 2.0 * math.pi * np.multiply.outer(u, self.harmonics) + self.phases
        g = self.amplitude * np.sum(np.cos(arg), axis=-1)
        beyond = np.asarray(distance, dtype=np.float64) > self.length
        return np.asarray(np.where(beyond, 0.0, g), dtype=np.float64)

    def altitude_at(self, distance: ArrayLike) -> FloatArray:
        """h(s) − h(0) in m at the given travelled distance(s); 0 at s = 0 and s ≥ length."""
        u = self._u(distance)
        mu = np.multiply.outer(u, self.harmonics)
        arg = 2.0 * math.pi * (mu - np.floor(mu)) + self.phases
        scale = self.amplitude * self.length / (2.0 * math.pi * self.harmonics)
        h = np.sum(scale * (np.sin(arg) - np.sin(self.phases)), axis=-1)
        return np.asarray(h, dtype=np.float64)

    def _peak_grade(self) -> float:
        """max over the trip of |dh/ds| (grid, then bounded refinement of the near-best maxima)."""
        from scipy.optimize import minimize_scalar

        n = PEAK_GRID_PER_DEGREE * int(self.harmonics[-1]) + 1
        u = np.linspace(0.0, 1.0, n)
        g = np.abs(self.grade_at(u * self.length))
        best = float(np.max(g))
        inner = np.flatnonzero((g[1:-1] >= g[:-2]) & (g[1:-1] >= g[2:])) + 1
        candidates = [k for k in inner if g[k] >= PEAK_REFINE_SHARE * best]

        def neg(x: float) -> float:
            return -float(np.abs(self.grade_at(x * self.length)))

        for k in candidates:
            r = minimize_scalar(
                neg, bounds=(u[k - 1], u[k + 1]), method="bounded", options={"xatol": 1e-12}
            )
            best = max(best, -float(r.fun))
        return best


def closed_road(
    cycle: DriveCycle,
    seed: int | None = None,
    params: ClosedRoadParams | None = None,
    name: str | None = None,
) -> DriveCycle:
    """The cycle's speed trace on the seeded closed road (params from scenario.yaml; ``seed``
    defaults to its ``closed_road.seed``).

    The trip length is the cycle's travelled distance, so the altitude of the last sample
    equals the first's exactly. The altitude of sample k is the road's at the distance
    travelled up to k; the slope of a moving sample is asin(Δh / Δs) of its interval (what
    the altitude says, so ``observed`` recovers it), a standing sample takes the road's grade
    where it stands.
    """
    p = params if params is not None else load_closed_road_params()
    seed = p.seed if seed is None else int(seed)
    s = travelled_distance(cycle.speed, cycle.dt)
    road = ClosedRoad.generate(p, seed, float(s[-1]))
    h = road.altitude_at(s)
    slope = np.arcsin(np.clip(road.grade_at(s), -1.0, 1.0))
    step = np.diff(s)
    moving = np.flatnonzero(step > MIN_STEP) + 1
    slope[moving] = np.arcsin(np.clip(np.diff(h)[moving - 1] / step[moving - 1], -1.0, 1.0))
    return DriveCycle(name or f"{cycle.name}@closed{seed}", cycle.time, cycle.speed, slope, h)


def load_closed_road_params(path: str | Path | None = None) -> ClosedRoadParams:
    """The ``closed_road`` section of config/scenario.yaml (or of ``path``)."""
    data = load_yaml(path if path is not None else "scenario")
    section = check_mapping("scenario.closed_road", data.get("closed_road"))
    return parse_closed_road_params(section, "scenario.closed_road")


# --- the cycle as observed onboard ---------------------------------------------------------


def observed(
    cycle: DriveCycle, initial_slope: float = 0.0, params: GradeParams | None = None
) -> DriveCycle:
    """The cycle as the onboard history node sees it: slope re-derived from the altitude by
    ``grade.slope_from_altitude`` (``params``: config/gnss.yaml by default).

    The altitude is kept unchanged; on a flat road (constant altitude) the slope is exactly 0
    (``initial_slope`` before the window first fills); on a graded road it is the causal
    least-squares grade over the distance window, held while the vehicle stands.
    """
    slope = slope_from_altitude(cycle.speed, cycle.altitude, cycle.dt, initial_slope, params)
    return DriveCycle(cycle.name, cycle.time, cycle.speed, slope, cycle.altitude)
