"""Tractive force, mean tractive force (paper eq. 8), speed statistics and validity criteria.

A predicted cycle is *valid* when four properties are each within a relative tolerance of the
history's (paper section 2.1.3): the mean tractive force (MTF, eq. 8), the mean speed, the
maximum speed and the speed standard deviation. The relative difference of a criterion is
``(candidate - reference) / reference``; when the reference is zero it is 0 if the candidate is
zero too and +inf otherwise (a zero reference cannot be matched "within 15 %" by anything else).

All functions accept batches: arrays of shape ``(..., n)`` whose last axis is time, so that the
predictor can score many candidates in one vectorised call.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.powertrain.vehicle import BodyParams, road_load_force
from hev_ecms_ros.core.types import FloatArray

CRITERIA: tuple[str, ...] = ("mtf", "mean_speed", "max_speed", "std_speed")
"""Names of the validity criteria, in the order used by every array of criteria."""


def tractive_force(
    body: BodyParams, speed: ArrayLike, accel: ArrayLike, slope: ArrayLike
) -> FloatArray:
    """Tractive force at the wheels in N (eq. 11), broadcast over the inputs."""
    return road_load_force(body, speed, accel, slope)


def mean_tractive_force_batch(
    body: BodyParams, speed: ArrayLike, accel: ArrayLike, slope: ArrayLike, dt: float = 1.0
) -> FloatArray:
    """Eq. 8 along the last axis: sum over F > 0 of F·v·dt divided by sum over F > 0 of v·dt.

    Samples with F <= 0 (coasting, braking, standstill) are excluded; a trace that never needs
    positive traction has MTF 0 (no distance under traction).
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite number, got {dt}")
    v = np.asarray(speed, dtype=np.float64)
    f = tractive_force(body, v, accel, slope)
    v = np.broadcast_to(v, f.shape)
    mask = f > 0.0
    work = np.sum(np.where(mask, f * v, 0.0), axis=-1) * dt
    dist = np.sum(np.where(mask, v, 0.0), axis=-1) * dt
    out = np.divide(work, dist, out=np.zeros_like(work), where=dist > 0.0)
    return np.asarray(out, dtype=np.float64)


def mean_tractive_force(
    body: BodyParams, speed: ArrayLike, accel: ArrayLike, slope: ArrayLike, dt: float = 1.0
) -> float:
    """Mean tractive force in N of one trace (eq. 8); see :func:`mean_tractive_force_batch`."""
    v = np.asarray(speed, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"speed: expected a 1-D trace, got shape {v.shape}")
    return float(mean_tractive_force_batch(body, v, accel, slope, dt))


@dataclass(frozen=True)
class SpeedStatistics:
    """Mean, maximum and (population, ddof=0) standard deviation of a speed trace, m/s."""

    mean: float
    max: float
    std: float


def speed_statistics(speed: ArrayLike) -> SpeedStatistics:
    """Speed statistics of a non-empty, finite 1-D trace (m/s)."""
    v = np.asarray(speed, dtype=np.float64)
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"speed: expected a non-empty 1-D trace, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("speed: contains NaN or infinite values")
    return SpeedStatistics(mean=float(v.mean()), max=float(v.max()), std=float(v.std()))


def signature_batch(
    body: BodyParams, speed: ArrayLike, accel: ArrayLike, slope: ArrayLike, dt: float = 1.0
) -> FloatArray:
    """The four criteria values along the last axis: shape ``(..., 4)`` in :data:`CRITERIA` order.

    Units: MTF in N, speeds in m/s.
    """
    v = np.asarray(speed, dtype=np.float64)
    mtf = mean_tractive_force_batch(body, v, accel, slope, dt)
    mtf = np.broadcast_to(mtf, v.shape[:-1])
    return np.stack([mtf, v.mean(axis=-1), v.max(axis=-1), v.std(axis=-1)], axis=-1)


def relative_differences(candidate: ArrayLike, reference: ArrayLike) -> FloatArray:
    """(candidate - reference) / reference elementwise; 0/0 -> 0, x/0 -> +inf."""
    c = np.asarray(candidate, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    c, r = np.broadcast_arrays(c, r)
    diff = c - r
    nonzero = r != 0.0
    out = np.where(diff == 0.0, 0.0, np.inf)
    out = np.divide(diff, r, out=out, where=nonzero)
    return np.asarray(out, dtype=np.float64)


@dataclass(frozen=True)
class ValidityReport:
    """How a candidate compares with its reference (the history).

    ``relative`` maps every criterion name to its signed relative difference; ``failed`` lists
    the criteria whose absolute relative difference exceeds ``tolerance`` (in CRITERIA order);
    ``worst`` is the criterion with the largest absolute relative difference.
    """

    relative: dict[str, float]
    tolerance: float
    valid: bool
    failed: tuple[str, ...]
    worst: str
    worst_value: float

    @property
    def score(self) -> float:
        """Largest absolute relative difference (lower is better)."""
        return abs(self.worst_value)


def validity_report(
    candidate: ArrayLike, reference: ArrayLike, tolerance: float = 0.15
) -> ValidityReport:
    """A :class:`ValidityReport` from two length-4 signatures (see :func:`signature_batch`)."""
    if not (np.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"tolerance must be a finite number >= 0, got {tolerance}")
    c = np.asarray(candidate, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    if c.shape != (len(CRITERIA),) or r.shape != (len(CRITERIA),):
        raise ValueError(
            f"signatures must have shape ({len(CRITERIA)},), got {c.shape} and {r.shape}"
        )
    rel = relative_differences(c, r)
    failed = tuple(name for name, x in zip(CRITERIA, rel, strict=True) if abs(x) > tolerance)
    k = int(np.argmax(np.abs(rel)))
    return ValidityReport(
        relative={name: float(x) for name, x in zip(CRITERIA, rel, strict=True)},
        tolerance=float(tolerance),
        valid=not failed,
        failed=failed,
        worst=CRITERIA[k],
        worst_value=float(rel[k]),
    )
