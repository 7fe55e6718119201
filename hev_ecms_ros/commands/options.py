"""Options shared by several commands (kept free of heavy imports: `hev-ecms --help` is fast).

``ROADS`` mirrors ``core.scenario.ROADS`` (a test keeps them equal).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

ROADS = ("flat", "closed", "pass", "descent", "rolling")
ROAD_HELP = (
    "flat = the paper's test case (standard cycles without slope); closed = the seeded closed "
    "road of config/scenario.yaml (altitude back to its start, grade <= closed_road."
    "max_grade_pct: the stress case); pass, descent, rolling = real roads' altitude along "
    "distance (config/routes.yaml: a pass climbed then descended, a descent first, rolling hills)"
)


def add_road_argument(parser: argparse.ArgumentParser, default: str | None, what: str) -> Any:
    """``--road flat|closed|pass|descent|rolling`` selecting the road of ``what``."""
    return parser.add_argument(
        "--road", choices=ROADS, default=default, help=f"road of {what}: {ROAD_HELP}"
    )


ROUTE_HELP = (
    "route preview of the lookahead strategies (the road ahead as a navigation system knows "
    "it): a GPX track or route with <ele>, a TCX course, or a CSV of distance_m,altitude_m or of "
    "latitude, longitude and altitude columns (default: the cycle's own road, its altitude "
    "along distance); a route_check: line says whether its altitude along distance follows "
    "the cycle's road (within the accuracies of config/gnss.yaml) and warns where it parts"
)


def add_route_argument(parser: argparse.ArgumentParser) -> Any:
    """``--route FILE``: the route preview of the lookahead strategies."""
    return parser.add_argument("--route", metavar="FILE", default=None, help=ROUTE_HELP)


@dataclass(frozen=True)
class RouteArgument:
    """``--route FILE`` read: its preview (a ``cycles.preview.RoutePreview``, None without
    one) and, for each drive a strategy plans over it on, the preview against that drive's
    road (``cycles.road_check.RoadCheck``: its ``line`` is the ``route_check:`` line)."""

    preview: Any
    checks: tuple[Any, ...] = ()

    @property
    def warnings(self) -> list[str]:
        """The ``route_check:`` lines of the drives whose road the preview parts from."""
        return [c.line for c in self.checks if c.warning is not None]


def route_preview(
    args: argparse.Namespace, driven: Sequence[tuple[Any, Any]] = ()
) -> RouteArgument:
    """The RoutePreview of ``--route FILE`` (``commands.route_input``), None without one, and
    the preview compared with the road of every drive of ``driven`` (the cycles a strategy
    plans over it on, each with its GNSS bag's path or None): ``cycles.preview.
    compare_with_road`` against each one's own road and, a bag's, against its fixes' places
    when the route has places. A preview that parts from a road is a warning, never an error."""
    if getattr(args, "route", None) is None:
        return RouteArgument(None)
    from hev_ecms_ros.commands.route_input import read_route_file

    return route_checks(read_route_file(args.route), driven)


def route_checks(preview: Any, driven: Sequence[tuple[Any, Any]] = ()) -> RouteArgument:
    """A RoutePreview read from a route file, compared with the road of every drive of
    ``driven`` as :func:`route_preview` compares it (also for a sweep spec's ``route``)."""
    from hev_ecms_ros.core.cycles.preview import RoutePreview
    from hev_ecms_ros.core.cycles.road_check import compare_with_road

    checks = []
    for cycle, bag in driven:
        where = None
        if bag is not None and preview.path is not None:
            from hev_ecms_ros.bag.gnss import gnss_bag_drive

            where = gnss_bag_drive(bag, sample_period_s=cycle.dt, bridge_gaps=True)[1]
        checks.append(compare_with_road(preview, RoutePreview.from_cycle(cycle), positions=where))
    return RouteArgument(preview, tuple(checks))


def unused_preview(strategy: str) -> str:
    """The ``route_preview:`` value of a run whose strategy plans over no route preview."""
    return f"unused ({strategy} plans over no route preview)"


def preview_text(preview: Any, cycles: str = "cycle", warnings: Sequence[str] = ()) -> str:
    """What the lookahead strategies planned over, for a results file: the route file of
    ``--route`` (every ``cycles``'s) with its length, else each one's own road; then the
    ``route_check:`` ``warnings`` (``RouteArgument.warnings``), if any."""
    if preview is None:
        return f"each {cycles}'s own road, its altitude along distance (no `--route FILE`)"
    text = f"`{preview.source}` (`--route`, on every {cycles}), {preview.length / 1e3:.2f} km long"
    start = route_start(preview)
    text = text if start is None else f"{text} ({start})"
    return text + "".join(f"; {w}" for w in warnings)


def route_start(preview: Any) -> str | None:
    """Where on its file's distances a preview starts, when not at 0 (``RoutePreview.origin_m``:
    a profile CSV whose first row is elsewhere), for the summary; None at 0."""
    if not preview.origin_m:
        return None
    return (
        f"the drive starts at the file's first row, distance {preview.origin_m:g} m; the "
        "file's distances are taken from there"
    )
