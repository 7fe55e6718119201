"""`hev-ecms cycles`: the standard cycles' statistics next to their published figures."""

from __future__ import annotations

import argparse
from typing import Any

# Published figures: WLTC class 3b from UNECE GTR No. 15 (duration, distance, mean
# and max speed); NEDC from UNECE R83; JN1015 from the 10-15 mode definition. None = not given.
PUBLISHED: dict[str, dict[str, float]] = {
    "wltc3b": {"duration": 1800, "distance_km": 23.27, "mean_kmh": 46.5, "max_kmh": 131.3},
    "nedc": {"duration": 1180, "distance_km": 11.01, "mean_kmh": 33.6, "max_kmh": 120.0},
    "jn1015": {"duration": 660, "distance_km": 4.16, "mean_kmh": 22.7, "max_kmh": 70.0},
}


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "cycles",
        help="standard cycle statistics vs the published figures",
        description="Print WLTC3b, NEDC and JN1015 statistics (ours) next to the published "
        "figures, and optionally those of the two scenarios (flat, on their closed roads and on "
        "the hilly routes pass, descent, rolling) and of the Markov database (WLTC3b on its "
        "random road).",
    )
    p.add_argument("--vehicle", default=None, help="vehicle YAML (default config/vehicle.yaml)")
    p.add_argument(
        "--scenarios",
        action="store_true",
        help="also the scenario cycles (every road: flat, closed, pass, descent, rolling) "
        "and the database",
    )
    p.set_defaults(func=run)


def _fmt(ours: float, published: float | None, digits: int) -> str:
    text = f"{ours:.{digits}f}"
    if published is not None:
        text += f" ({published:.{digits}f})"
    return text


def format_table(rows: list[tuple[Any, dict[str, float] | None]]) -> str:
    """One line per CycleStats; published figures in parentheses where known."""
    kmh = 3.6
    head = (
        f"{'cycle':<26} {'duration s':>14} {'distance km':>16} {'mean km/h':>14} "
        f"{'max km/h':>16} {'std km/h':>9} {'idle %':>7} {'a+ m/s2':>8} {'MTF N':>8}"
    )
    lines = [head, "-" * len(head)]
    for s, pub in rows:
        p = pub or {}
        lines.append(
            f"{s.name:<26} "
            f"{_fmt(s.duration, p.get('duration'), 0):>14} "
            f"{_fmt(s.distance / 1000, p.get('distance_km'), 3):>16} "
            f"{_fmt(s.mean_speed * kmh, p.get('mean_kmh'), 1):>14} "
            f"{_fmt(s.max_speed * kmh, p.get('max_kmh'), 1):>16} "
            f"{s.std_speed * kmh:>9.1f} {100 * s.idle_share:>7.1f} "
            f"{s.mean_positive_accel:>8.3f} {s.mean_tractive_force:>8.1f}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from hev_ecms_ros.core import cycles
    from hev_ecms_ros.core.powertrain import load_vehicle_params
    from hev_ecms_ros.core.scenario import ROADS, database_cycle, scenario_cycle

    body = load_vehicle_params(args.vehicle).body
    rows: list[tuple[Any, dict[str, float] | None]] = [
        (cycles.cycle_statistics(cycles.standard_cycle(n), body), PUBLISHED[n])
        for n in cycles.STANDARD_CYCLES
    ]
    if args.scenarios:
        for road in ROADS:
            for number in (1, 2):
                c = scenario_cycle(number, road=road)
                rows.append((cycles.cycle_statistics(c, body), None))
        rows.append((cycles.cycle_statistics(database_cycle(), body), None))
    print("Standard cycles at 1 Hz: ours (published); mean speed = distance / duration.")
    print(f"MTF = mean tractive force, paper eq. 8, for the {body.mass:.0f} kg vehicle body.")
    print(format_table(rows))
    return 0
