"""Cycle files (``cycles.files``): missing altitudes, filled by the route files' rule."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from hev_ecms_ros.commands.route_input import read_route_file
from hev_ecms_ros.core.cycles import read_cycle_csv


def _cycle(tmp_path: Path, altitudes: list[str], speed_kmh: float = 36.0) -> Path:
    """Rows 1 s apart at ``speed_kmh`` (36 km/h: 10 m per row after the first)."""
    rows = "".join(f"{k},{speed_kmh:g},{h}\n" for k, h in enumerate(altitudes))
    p = tmp_path / "c.csv"
    p.write_text("time_s,speed_kmh,altitude_m\n" + rows, encoding="utf-8")
    return p


def test_missing_altitudes_are_interpolated_along_distance(tmp_path: Path) -> None:
    """An empty cell and a ``nan`` between 100 m and 130 m, 10 m of road apart each: 110, 120
    (before: refused, a cell that is not a finite number)."""
    c = read_cycle_csv(_cycle(tmp_path, ["100", "", "NaN", "130", "131"]))
    np.testing.assert_allclose(c.altitude, [100.0, 110.0, 120.0, 130.0, 131.0], rtol=0, atol=1e-9)


def test_a_gap_while_standing_holds_the_last_altitude(tmp_path: Path) -> None:
    """0 m between the rows around the gap (speed 0): the altitude before it, held."""
    c = read_cycle_csv(_cycle(tmp_path, ["100", "nan", "102"], speed_kmh=0.0))
    assert c.altitude.tolist() == [100.0, 100.0, 102.0]


def test_missing_altitudes_at_the_ends_hold_the_nearest_one(tmp_path: Path) -> None:
    """A logger that starts before its first altitude fix, or loses it before the end: the
    first and the last rows take the nearest altitude (before: refused, nothing to interpolate
    from), up to 200 m from the first row (to the last) as a gap inside is bridged."""
    c = read_cycle_csv(_cycle(tmp_path, ["", "nan", "100", "104", "", ""]))
    assert c.altitude.tolist() == [100.0, 100.0, 100.0, 104.0, 104.0, 104.0]
    # 20 rows without one, the first with one 200 m from the first row (10 m a row): held
    c = read_cycle_csv(_cycle(tmp_path, [*[""] * 20, "100", "101"]))
    assert c.altitude[:21].tolist() == [100.0] * 21
    c = read_cycle_csv(_cycle(tmp_path, ["100", "101", *[""] * 20]))
    assert c.altitude[1:].tolist() == [101.0] * 21
    # a route file's start the same (one rule)
    route = tmp_path / "r.csv"
    route.write_text("distance_m,altitude_m\n0,\n10,100\n20,101\n", encoding="utf-8")
    assert read_route_file(route).altitude.tolist() == [100.0, 100.0, 101.0]


@pytest.mark.parametrize(
    ("altitudes", "says"),
    [
        # 22 rows of 10 m from line 2 (100 m) to line 24: 220 m without altitude
        (["100", *[""] * 21, "120"], r"c\.csv: line 3: no altitude over 220 m \(to line 23\); "),
        # 21 rows without one at the start, the first with one 210 m from the first row
        (
            [*[""] * 21, "100", "101"],
            r"c\.csv: line 2: no altitude over 210 m \(to line 22\); gaps of up to 200 m "
            r"between points with one are interpolated, and at the first or the last point held",
        ),
        # the last with one 210 m before the last row
        (["100", *["nan"] * 21], r"c\.csv: line 3: no altitude over 210 m \(to line 23\); "),
        (
            ["nan", "nan"],
            r"c\.csv: no point has an altitude; .* \(a file without the altitude_m column is a "
            r"level road\)$",
        ),
    ],
)
def test_a_gap_the_rule_does_not_bridge_is_refused_as_in_a_route_file(
    tmp_path: Path, altitudes: list[str], says: str
) -> None:
    """Beyond 200 m, inside or from the first or the last row: the route files' error (one
    function), the same words for the same gap in a profile CSV of those distances, inside or
    at an end."""
    with pytest.raises(ValueError, match=says):
        read_cycle_csv(_cycle(tmp_path, altitudes))
    if len(altitudes) > 3:  # the same gap in a route file, rows 10 m apart
        rows = "".join(f"{10 * k},{h}\n" for k, h in enumerate(altitudes))
        route = tmp_path / "c.csv"
        route.write_text("distance_m,altitude_m\n" + rows, encoding="utf-8")
        with pytest.raises(ValueError, match=says):
            read_route_file(route)


@pytest.mark.parametrize("altitude", ["1e308", "18000.5", "-1000.5", "-1e308"])
def test_an_altitude_no_road_has_is_refused_naming_its_line(tmp_path: Path, altitude: str) -> None:
    """An altitude above the COCOM limit or below the lowest land (the GNSS readers' bound,
    -1000 .. 18 000 m): one line naming the row, the column and the rule (before: 1e308 was
    read, its slopes finite)."""
    with pytest.raises(
        ValueError,
        match=r"c\.csv: line 3, column 3 \(altitude_m\): altitude "
        + re.escape(f"{float(altitude):g}")
        + r" m is no "
        r"road's \(-1000 \.\. 18000 m: below the lowest land, up to the COCOM limit",
    ):
        read_cycle_csv(_cycle(tmp_path, ["100", altitude, "101"]))
    # the bounds themselves are roads' heights
    assert read_cycle_csv(_cycle(tmp_path, ["18000", "18000", "-1000"])).altitude[0] == 18000.0
