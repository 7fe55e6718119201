"""Plausibility of the GNSS inputs and the repair policy of the history step.

Every GNSS sample the history step receives gets an answer (a demand on /hev/demand), so a bad
sample never stalls the lock-step graph; what the step did instead of using a value as measured
is flagged in the demand's ``quality`` column (:class:`Quality` bits) and reported as a
:class:`~hev_ecms_ros.core.onboard.events.Repaired` event (counted on /diagnostics and in the
run summary). The policy per case (docs/reliability.md):

* speed unusable: non-finite, above the vehicle's top speed, an acceleration beyond the tyre
  adhesion limit since the last good speed, a velocity pointing against the displacement
  between fixes (reversed), or the fix has none (NO_FIX, or STATUS_UNKNOWN without a
  position: :func:`fix_usable`): the last good speed is **held**
  (``HELD_SPEED``) for at most ``max_gap_s`` after it; later, or with nothing to hold (the
  first sample), the sample is **skipped** (``SKIPPED``: acknowledged by the plant, not
  simulated);
* altitude unusable: non-finite, NO_FIX, or a step larger than the steepest road allows: the
  last slope is **held** (``HELD_SLOPE``); after a step the new altitude becomes the reference;
* a gap of missing samples of at most ``max_gap_s`` between two simulated samples:
  **interpolated** linearly (``INTERPOLATED`` samples, published before the sample that ended
  the gap); a longer gap is a **dropout**: nothing is invented, the next sample starts afresh
  (``AFTER_GAP``: acceleration 0, the altitude reference reset), its travelled distance is the
  last simulated one's plus what the fixes say was driven across the gap
  (:func:`distance_across_gap`), and every β update whose sample fell in the gap is reported
  as skipped;
* a gap next to a skipped sample is a **dropout** whatever its length: before the skipped
  sample there is no good sample to interpolate to, and after it the last good speed is more
  than ``max_gap_s`` old (that is why the sample was skipped), so a line across would bridge
  more than ``max_gap_s``. The dropout is reported at the sample that ends it (the skipped one,
  or the next simulated one);
* so every point of the sample grid from the first usable sample to the last answered one is
  exactly one of: simulated (as measured, repaired or interpolated), skipped, or in a dropout,
  whose ``Repaired.seconds`` are its missing samples × dt (``dropout_s`` on /diagnostics);
* a stamp off the sample grid: **skipped**; a stamp not after the last answered one: rejected
  (the lock-step replay never sends one; a resent duplicate is answered by the node from its
  reply cache before it reaches the step).

The bounds are physical, from the config with their sources: :class:`InputLimits`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntFlag
from pathlib import Path
from typing import Any

from hev_ecms_ros.core.config import check_keys, check_range, load_yaml
from hev_ecms_ros.core.cycles.grade import altitude_step as grade_altitude_step

# IUGG mean Earth radius (m): the local flat-Earth displacement between two fixes, whose only
# use is the sign of the velocity against it (metres of error at these distances do not matter).
EARTH_RADIUS_M = 6_371_008.8


class Quality(IntFlag):
    """Bits of the /hev/demand ``quality`` column (0: as measured)."""

    HELD_SPEED = 1  # the speed is the last good one
    HELD_SLOPE = 2  # the slope is the last one (altitude unusable)
    INTERPOLATED = 4  # no GNSS sample here: interpolated across a short gap
    AFTER_GAP = 8  # first sample after a dropout: acceleration 0, altitude reference reset
    SKIPPED = 16  # nothing usable: acknowledged, not simulated


@dataclass(frozen=True)
class InputLimits:
    """Physical bounds of the GNSS inputs and the longest gap bridged (config/gnss.yaml)."""

    max_speed: float  # m/s, the vehicle's top speed (engine max speed in the top gear)
    max_accel: float  # m/s², tyre adhesion limit μ_p·g
    max_grade: float  # rad, the steepest road
    altitude_accuracy: float  # m
    horizontal_accuracy: float  # m
    max_gap_s: float  # s

    @classmethod
    def from_config(cls, path: str | Path | None = None, vehicle: Any = None) -> InputLimits:
        """config/gnss.yaml (or ``path``) with the top speed and g of ``vehicle`` (default
        config/vehicle.yaml)."""
        if vehicle is None:
            from hev_ecms_ros.core.powertrain import load_vehicle_params

            vehicle = load_vehicle_params()
        data = load_yaml("gnss" if path is None else path)
        where = "gnss.yaml" if path is None else str(path)
        keys = {
            "road_adhesion_peak",
            "max_grade_pct",
            "altitude_accuracy_m",
            "horizontal_accuracy_m",
            "max_gap_s",
            "grade_window_m",  # the grade rule's (core.cycles.grade.load_grade_params)
        }
        try:
            check_keys("gnss", data, keys)
            mu = check_range("gnss", "road_adhesion_peak", data["road_adhesion_peak"], 0.1, 2.0)
            grade = check_range("gnss", "max_grade_pct", data["max_grade_pct"], 1.0, 100.0)
            alt = check_range("gnss", "altitude_accuracy_m", data["altitude_accuracy_m"], 0, 1e3)
            hor = check_range(
                "gnss", "horizontal_accuracy_m", data["horizontal_accuracy_m"], 0, 1e3
            )
            gap = check_range("gnss", "max_gap_s", data["max_gap_s"], 0.0, 3600.0)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        ratio = min(vehicle.transmission.ratios)
        top = vehicle.engine.max_speed / ratio * vehicle.body.wheel_radius
        return cls(top, mu * vehicle.body.gravity, math.atan(grade / 100.0), alt, hor, gap)


# sensor_msgs/NavSatStatus: STATUS_UNKNOWN (-2, ROS 2 Jazzy's default value of the field),
# STATUS_NO_FIX (-1), STATUS_FIX (0), SBAS (1), GBAS (2).
STATUS_UNKNOWN = -2
STATUS_NO_FIX = -1


def fix_usable(status: int, latitude: float, longitude: float) -> bool:
    """The fix holds a position: its status is a fix (>= 0), or STATUS_UNKNOWN (a driver that
    leaves the field at its default) with a finite latitude in [-90, 90] and longitude in
    [-180, 180] (NavSatFix: a receiver without a fix has no position to report). NO_FIX and
    any other negative status: no fix."""
    st = int(status)
    if st >= 0:
        return True
    if st != STATUS_UNKNOWN:
        return False
    lat, lon = float(latitude), float(longitude)
    return math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90.0 and abs(lon) <= 180.0


def displacement_en(lat0: float, lon0: float, lat1: float, lon1: float) -> tuple[float, float]:
    """(east, north) in m from fix 0 to fix 1 (degrees), locally flat; NaN if a value is."""
    lat = math.radians(0.5 * (lat0 + lat1))
    east = math.radians(lon1 - lon0) * EARTH_RADIUS_M * math.cos(lat)
    north = math.radians(lat1 - lat0) * EARTH_RADIUS_M
    return east, north


@dataclass(frozen=True)
class RoadPoint:
    """Where a sample was: latitude and longitude in degrees, altitude in m (NaN: unknown)."""

    latitude: float
    longitude: float
    altitude: float = math.nan


def distance_across_gap(
    start: RoadPoint | None,
    end: RoadPoint | None,
    held_m: float,
    along_road: bool = True,
) -> float:
    """The distance in m driven between two samples a gap apart (a dropout), from what the
    fixes say: the chord between them, the WGS-84 geodesic (``core.geodesy``), with the height
    difference when both heights are known and ``along_road`` (the speed is along the road,
    speed mode ``norm``, so the distance is too); ``held_m``, the end speeds' mean held over the
    gap, when either end has no position or one no geodesic is defined for (a latitude beyond
    ±90°: NaN).

    The chord, not the mean speed held: the road is never shorter than the chord and only a
    bend makes it longer (the chord of a quarter circle is 2·√2/π = 90 % of the arc, of a half
    circle 2/π = 64 %), while the
    mean speed is right only at speeds linear in time and its error has no bound the fixes
    give: across a stop between moving ends it counts the time stood as driven, across a
    dropout between two stops (both ends at 0 m/s) it gives 0 m whatever was driven. The
    larger of the two would take the mean speed's error whenever it is the larger. Where the
    vehicle did go straight at speeds linear in time (the import's variable-rate rule,
    ``gnsslog.drive.linear_steps``) the two agree within the fixes' accuracy."""
    if start is None or end is None:
        return held_m
    from hev_ecms_ros.core.geodesy import geodesic

    _, chord = geodesic(start.latitude, start.longitude, end.latitude, end.longitude)
    horizontal = float(chord)
    if not math.isfinite(horizontal):
        return held_m
    rise = end.altitude - start.altitude
    if along_road and math.isfinite(rise):
        return math.hypot(horizontal, rise)
    return horizontal


def speed_problem(
    limits: InputLimits,
    speed: float,
    good: tuple[float, float] | None,
    time_s: float,
) -> str | None:
    """Why ``speed`` (m/s at ``time_s``) is unusable, or None. ``good``: (time s, speed) of the
    last good speed, for the acceleration bound."""
    if not math.isfinite(speed):
        return "nonfinite_speed"
    if speed > limits.max_speed:
        return "implausible_speed"
    if good is not None:
        t0, v0 = good
        if time_s > t0 and abs(speed - v0) / (time_s - t0) > limits.max_accel:
            return "implausible_accel"
    return None


def reversed_velocity(
    limits: InputLimits, velocity: tuple[float, float, float], displacement: tuple[float, float]
) -> bool:
    """The horizontal velocity points against the displacement since the previous fix, both
    longer than the horizontal accuracy (``displacement`` in m, the velocity times the time
    between the fixes already)."""
    de, dn = displacement
    ve, vn = velocity[0], velocity[1]
    if not all(math.isfinite(x) for x in (de, dn, ve, vn)):
        return False
    acc = limits.horizontal_accuracy
    if math.hypot(de, dn) <= acc or math.hypot(ve, vn) <= acc:
        return False
    return ve * de + vn * dn < 0.0


def altitude_step(
    limits: InputLimits, altitude: float, reference: float, speed: float, dt_s: float
) -> bool:
    """The altitude moved more since ``reference`` (``dt_s`` earlier, at most ``speed`` m/s)
    than the steepest road allows plus the altitude accuracy (``cycles.grade.altitude_step``,
    the rule the offline slope applies too)."""
    return grade_altitude_step(
        altitude, reference, speed, dt_s, math.sin(limits.max_grade), limits.altitude_accuracy
    )
