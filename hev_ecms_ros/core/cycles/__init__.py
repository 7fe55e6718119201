"""Driving cycles: the cycle type, the standard cycles, roads, statistics.

``cycle`` (DriveCycle, the acceleration and altitude conventions, composition), ``standard``
(WLTC3b, NEDC, JN1015), ``roads`` (the database's random-slope road, the closed road, slope
from altitude, the observed cycle), ``files`` (cycle files: CSV read and resampled),
``statistics`` (CycleStats), ``routes`` (hilly routes: real roads' altitude along distance). The
names below are the package's public API.
"""

from hev_ecms_ros.core.cycles.cycle import (
    KMH,
    DriveCycle,
    accel_from_speed,
    altitude_from_slope,
    concatenate,
    distance_step,
    repeat,
    travelled_distance,
)
from hev_ecms_ros.core.cycles.files import (
    MODEL_DT,
    RESAMPLING,
    read_cycle_csv,
    resample,
    write_cycle_csv,
)
from hev_ecms_ros.core.cycles.grade import (
    MIN_STEP,
    GradeEstimator,
    GradeParams,
    load_grade_params,
    parse_grade_params,
    slope_from_altitude,
)
from hev_ecms_ros.core.cycles.preview import RoutePreview, check_preview, preview_coverage
from hev_ecms_ros.core.cycles.roads import (
    ClosedRoad,
    ClosedRoadParams,
    RandomRoad,
    RoadParams,
    closed_road,
    load_closed_road_params,
    load_road_params,
    observed,
    parse_closed_road_params,
    parse_road_params,
    random_slope_road,
)
from hev_ecms_ros.core.cycles.routes import ROUTE_NAMES, Route, load_route, on_route
from hev_ecms_ros.core.cycles.standard import (
    STANDARD_CYCLES,
    cycle_from_segments,
    jn1015,
    jn1015_segments,
    nedc,
    standard_cycle,
    wltc3b,
)
from hev_ecms_ros.core.cycles.statistics import IDLE_SPEED, CycleStats, cycle_statistics

__all__ = [
    "IDLE_SPEED",
    "KMH",
    "MIN_STEP",
    "MODEL_DT",
    "RESAMPLING",
    "ROUTE_NAMES",
    "STANDARD_CYCLES",
    "ClosedRoad",
    "ClosedRoadParams",
    "CycleStats",
    "DriveCycle",
    "GradeEstimator",
    "GradeParams",
    "RandomRoad",
    "RoadParams",
    "Route",
    "RoutePreview",
    "accel_from_speed",
    "altitude_from_slope",
    "check_preview",
    "closed_road",
    "concatenate",
    "cycle_from_segments",
    "cycle_statistics",
    "distance_step",
    "jn1015",
    "jn1015_segments",
    "load_closed_road_params",
    "load_grade_params",
    "load_road_params",
    "load_route",
    "nedc",
    "observed",
    "on_route",
    "parse_closed_road_params",
    "parse_grade_params",
    "parse_road_params",
    "preview_coverage",
    "random_slope_road",
    "read_cycle_csv",
    "repeat",
    "resample",
    "slope_from_altitude",
    "standard_cycle",
    "travelled_distance",
    "wltc3b",
    "write_cycle_csv",
]
