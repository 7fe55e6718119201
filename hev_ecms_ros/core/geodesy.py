"""Distances between positions on the WGS-84 ellipsoid (the GNSS import's and the history
step's one geodesic rule)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.types import FloatArray

WGS84_A = 6378137.0  # m, WGS-84 semi-major axis
WGS84_F = 1.0 / 298.257223563  # WGS-84 flattening


def geodesic(
    lat1: ArrayLike, lon1: ArrayLike, lat2: ArrayLike, lon2: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Forward azimuth (deg from north) and distance (m) on the WGS-84 ellipsoid (pyproj
    ``Geod.inv``), latitudes and longitudes in degrees."""
    from pyproj import Geod

    az, _, dist = Geod(ellps="WGS84").inv(lon1, lat1, lon2, lat2)
    return np.asarray(az, dtype=np.float64), np.asarray(dist, dtype=np.float64)
