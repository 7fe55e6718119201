"""``cycles.preview.check_same_road``: a route preview against the road driven."""

from __future__ import annotations

import numpy as np
import pytest

from hev_ecms_ros.commands import cycle_input
from hev_ecms_ros.commands.route_input import read_route_file
from hev_ecms_ros.core.cycles.preview import (
    RoutePreview,
    check_same_road,
    compare_roads,
    road_tolerance,
)

FILES = {
    "pass": "config/routes/pass_santa_cruz_mountains.csv",
    "descent": "config/routes/descent_sa_calobra.csv",
    "rolling": "config/routes/rolling_ragbrai_iowa.csv",
}


def test_the_tolerance_is_the_configured_accuracies() -> None:
    """config/gnss.yaml: altitude_accuracy_m 15, horizontal_accuracy_m 9: two altitudes of one
    road differ by up to 2 x 15 = 30 m on the level, 30 + 2 x 9 x 0.1 = 31.8 m on a 10 % road
    (dh/ds 0.1)."""
    tol = road_tolerance()
    assert (tol.vertical_m, tol.horizontal_m) == (15.0, 9.0)
    np.testing.assert_allclose(tol.at([0.0, 0.1, -0.1]), [30.0, 31.8, 31.8], rtol=0, atol=1e-12)


def _flat(length: float) -> RoutePreview:
    return RoutePreview("flat", np.array([0.0, length]), np.array([0.0, 0.0]))


@pytest.mark.parametrize(("bump_m", "refused"), [(29.0, False), (31.0, True)])
def test_a_datum_offset_is_aligned_and_a_bump_beyond_the_tolerance_parts(
    bump_m: float, refused: bool
) -> None:
    """A preview 40 m above a level 5000 m road everywhere (another datum) with a plateau
    ``bump_m`` higher from 2010 to 2500 m (10 m ramps on each side): the median difference is
    the 40 m (the plateau is a tenth of the road), the plateau is ``bump_m`` off the road
    where the grade is 0, beyond the 30 m tolerance at 31 m, within it at 29 m."""
    s = np.array([0.0, 2000.0, 2010.0, 2500.0, 2510.0, 5000.0])
    h = 40.0 + np.array([0.0, 0.0, bump_m, bump_m, 0.0, 0.0])
    preview = RoutePreview("bump.csv", s, h)
    c = compare_roads(preview, _flat(5000.0))
    assert c.offset_m == pytest.approx(40.0)
    assert c.worst_m == pytest.approx(bump_m)
    if not refused:
        assert c.parted_at_m is None
        check_same_road(preview, _flat(5000.0))
        return
    assert c.parted_at_m is not None and 2010.0 <= c.parted_at_m < 2010.0 + 9.0
    with pytest.raises(ValueError) as err:
        check_same_road(preview, _flat(5000.0))
    msg = str(err.value)
    assert msg.startswith("bump.csv: not the road driven (flat): at km 2.01 the preview is ")
    assert "31.0 m above it" in msg and "more than the 30.0 m" in msg
    assert "altitude_accuracy_m 15 m" in msg and "horizontal_accuracy_m 9 m" in msg
    assert "aligned by their median difference +40.0 m" in msg and "\n" not in msg


def test_a_flat_standard_cycle_is_not_the_sa_calobra_descent() -> None:
    """NEDC without altitude (a level road) against the descent's profile: refused at its
    start (718 m, the top of 679 m of descent over the 11.01 km NEDC travels)."""
    nedc = cycle_input.standard_input("nedc", "flat").cycle
    with pytest.raises(
        ValueError, match=r"descent_sa_calobra\.csv: not the road driven .*at km 0\.00"
    ):
        check_same_road(read_route_file(FILES["descent"]), RoutePreview.from_cycle(nedc))


@pytest.mark.parametrize("road", sorted(FILES))
def test_each_shipped_route_is_the_road_of_a_cycle_placed_on_it(road: str) -> None:
    """Scenario 1 and NEDC placed on a route (``--road``) drive that route's file: the file
    passes (to 0.5 m, the interpolation of its 20 m points against the cycle's 1 s ones), and
    each other route's file is refused."""
    for case in (cycle_input.scenario_input(1, road), cycle_input.standard_input("nedc", road)):
        driven = RoutePreview.from_cycle(case.cycle)
        c = check_same_road(read_route_file(FILES[road]), driven)
        assert c.worst_m < 0.5, (case.label, c)
        for other in sorted(set(FILES) - {road}):
            with pytest.raises(ValueError, match="not the road driven"):
                check_same_road(read_route_file(FILES[other]), driven)
