"""Distances between positions on the WGS-84 ellipsoid (the GNSS import's and the history
step's one geodesic rule), and the bounds of a road's height and length on the Earth (the GNSS
readers', the cycle files' and the route profiles' one rule)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.types import FloatArray

WGS84_A = 6378137.0  # m, WGS-84 semi-major axis
WGS84_F = 1.0 / 298.257223563  # WGS-84 flattening

# m: the heights a GNSS receiver on a road vehicle reports. Above 18 000 m a receiver gives no
# fix (the COCOM export limit every civil receiver keeps: 18 000 m altitude, 515 m/s). The
# lowest land, the Dead Sea shore, is about 430 m below sea level, and the geoid lies at most
# about 106 m below the ellipsoid (south of India), so no road's ellipsoidal or orthometric
# height is below about -540 m; -1000 m leaves a receiver's vertical error (config/gnss.yaml
# altitude_accuracy_m, 15 m) and more to spare (assumed: a round bound, not a measured one).
HIGHEST_HEIGHT_M = 18_000.0
LOWEST_HEIGHT_M = -1_000.0
# the rule those bounds keep, for the messages of a height or an altitude outside them
HEIGHT_BOUNDS = (
    f"{LOWEST_HEIGHT_M:g} .. {HIGHEST_HEIGHT_M:g} m: below the lowest land, up to the COCOM "
    "limit above which a receiver gives no fix"
)
# m: the Earth's equatorial circumference, 2π × the WGS-84 semi-major axis (40 075 km), longer
# than any road (the longest, the Pan-American Highway, is about 30 000 km): no place along a
# road is farther than this from the road's start
EARTH_CIRCUMFERENCE_M = 2.0 * math.pi * WGS84_A


def geodesic(
    lat1: ArrayLike, lon1: ArrayLike, lat2: ArrayLike, lon2: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Forward azimuth (deg from north) and distance (m) on the WGS-84 ellipsoid (pyproj
    ``Geod.inv``), latitudes and longitudes in degrees."""
    from pyproj import Geod

    az, _, dist = Geod(ellps="WGS84").inv(lon1, lat1, lon2, lat2)
    return np.asarray(az, dtype=np.float64), np.asarray(dist, dtype=np.float64)
