"""A long drive: the standard cycles back to back on the closed road, for hours.

:func:`long_drive` repeats WLTC class 3b, NEDC and JN10-15 (``standard.STANDARD_CYCLES`` order)
end to end until ``hours`` of driving, cuts the trace at exactly ``hours`` · 3600 s, and puts it
on the seeded closed road (``roads.closed_road``: band-limited hills within the road-design
maximum grade of scenario.yaml, the altitude back at its start at the end of the trip). The
same arguments give the same cycle (no other randomness). A day of driving this way is what an
onboard graph that runs all day sees: every kind of standard driving, and hills.
"""

from __future__ import annotations

import math

from hev_ecms_ros.core.cycles.cycle import DriveCycle, concatenate
from hev_ecms_ros.core.cycles.roads import closed_road
from hev_ecms_ros.core.cycles.standard import STANDARD_CYCLES, standard_cycle


def long_drive(hours: float, seed: int | None = None) -> DriveCycle:
    """``hours`` of the standard cycles in turn on the closed road (``seed``: the road's,
    default scenario.yaml's ``closed_road.seed``); 1 Hz, hours · 3600 + 1 samples."""
    if not (math.isfinite(hours) and hours > 0):
        raise ValueError(f"long_drive: hours must be > 0, got {hours}")
    parts = [standard_cycle(name) for name in STANDARD_CYCLES]
    n = round(hours * 3600.0 / parts[0].dt) + 1
    chain: list[DriveCycle] = []
    samples = 1
    while samples < n:
        part = parts[len(chain) % len(parts)]
        chain.append(part)
        samples += part.time.size - 1
    flat = concatenate(chain, name="long")
    trace = DriveCycle("long", flat.time[:n], flat.speed[:n])
    return closed_road(trace, seed, name=f"long{hours:g}h")
