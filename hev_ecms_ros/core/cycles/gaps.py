"""Missing altitudes of a route file or a cycle file, filled along distance.

A point or row without an altitude (an empty or ``nan`` cell, :data:`MISSING`; a GPX point
without ``<ele>``) takes the altitude interpolated linearly along distance between the nearest
points around it that have one, over a gap of up to :data:`MAX_ALTITUDE_GAP_M`
(:func:`fill_altitude`); at the first or the last points (a logger that starts before its
first altitude fix or loses it before it stops, a planned route whose elevation model has no
value at an end) the altitude of the nearest point with one is held over up to the same
:data:`MAX_ALTITUDE_GAP_M` from the first point (to the last); a longer gap, inside or at an
end, is an error naming the file and the gap's first point or line. One rule for the route
files (``commands.route_input``) and the cycle files (``cycles.files``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.types import FloatArray

# m: the longest stretch without altitude that is interpolated between the points around it: the
# width of the moving average of the configured profiles (config/routes/README.md: centred
# 200 m), so a filled gap holds no less of the road's shape than they do
MAX_ALTITUDE_GAP_M = 200.0
# the texts of a CSV cell that holds no value (case-insensitive; the GNSS CSV reader's too)
MISSING = frozenset({"", "nan", "na", "n/a", "null", "none"})


def fill_altitude(
    path: str | Path,
    where: Sequence[str],
    altitude: ArrayLike,
    distance: ArrayLike,
    needs: str = "a route preview needs the altitude",
) -> FloatArray:
    """``altitude`` of the points named ``where`` (``line 12``, ``trackpoint 3``) at
    ``distance`` (m, not decreasing), those missing (nan) filled linearly along the distance
    between the nearest points that have one, over gaps of up to :data:`MAX_ALTITUDE_GAP_M`
    (from the last point with one to the next; held at the last one over a gap of 0 m, a
    vehicle standing); a gap at the start or the end takes the altitude of the nearest point
    with one, over up to :data:`MAX_ALTITUDE_GAP_M` from the first point (to the last);
    ValueError naming ``path`` and the gap's first point otherwise (``needs``: why the
    altitude is needed, for the message of a file where no point has one)."""
    h = np.array(altitude, dtype=np.float64)
    x = np.asarray(distance, dtype=np.float64)
    gone = np.isnan(h)
    if not gone.any():
        return h
    if gone.all():
        raise ValueError(f"{path}: no point has an altitude; {needs}")
    edges = np.flatnonzero(np.diff(np.concatenate(([0], gone.astype(np.int8), [0]))))
    rule = (
        f"gaps of up to {MAX_ALTITUDE_GAP_M:.0f} m between points with one are interpolated, "
        "and at the first or the last point held at the nearest one"
    )
    for a, b in zip(edges[::2], edges[1::2], strict=True):  # points a .. b - 1 have none
        end = a == 0 or b == h.size
        # the distance without altitude: between the points with one around the gap, or at an
        # end from the first point to the first with one (from the last with one to the last)
        span = float(x[min(b, h.size - 1)] - x[max(a - 1, 0)])
        if span > MAX_ALTITUDE_GAP_M:
            raise ValueError(
                f"{path}: {where[a]}: no altitude over {span:.0f} m (to {where[b - 1]}); {rule}"
            )
        if end:  # held at the nearest point with one
            h[a:b] = h[b] if a == 0 else h[a - 1]
        elif span > 0.0:
            h[a:b] = np.interp(x[a:b], [x[a - 1], x[b]], [h[a - 1], h[b]])
        else:  # no distance between the points around the gap (a vehicle standing): held
            h[a:b] = h[a - 1]
    return h


__all__ = ["MAX_ALTITUDE_GAP_M", "MISSING", "fill_altitude"]
