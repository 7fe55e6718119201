"""The cycles a command runs on: a scenario, a standard cycle, or a cycle file.

A cycle file is a CSV of ``time_s,speed_kmh[,altitude_m]`` (``core.cycles.files``: any sample
period, resampled to 1 s by linear interpolation of speed and altitude) or a GNSS bag (a rosbag2
directory or an ``.mcap`` file, read by ``bag.steps.read_gnss_bag_as_history``: the samples the
lock-step graph simulates, made by the history node's own step with its repairs, so an offline
run of the bag equals the graph's; a bag with a dropout or a skipped sample, which the graph
leaves out, is refused). Every cycle is returned as the onboard history observes it
(``cycles.observed``; a bag's slope is the history step's). A file carries its own road (its
altitude; flat without one): ``--road`` applies to scenarios and standard cycles only.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hev_ecms_ros.core.evaluate import EvalCycle

FILE_HELP = (
    "cycle file: a CSV with header time_s,speed_kmh[,altitude_m] (any sample period, also "
    "non-uniform; resampled to 1 s by linear interpolation of speed and altitude, time from 0) "
    "or a GNSS rosbag2 directory / .mcap file; the file's altitude is its road (flat without one; "
    "an empty or nan altitude interpolated along distance over up to 200 m, and at the first "
    "or the last rows held at the nearest row's over up to 200 m, as in route files)"
)


def is_bag(path: Path) -> bool:
    """A rosbag2 directory or an .mcap file (anything else is read as CSV)."""
    return path.is_dir() or path.suffix.lower() == ".mcap"


def read_cycle_file(path: str | Path) -> EvalCycle:
    """The observed cycle of a CSV or GNSS-bag file; ValueError/FileNotFoundError when bad."""
    from hev_ecms_ros.core import cycles
    from hev_ecms_ros.core.evaluate import EvalCycle

    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"cycle file not found: {p}")
    if not is_bag(p):
        from hev_ecms_ros.gnsslog.readers import EXTENSIONS

        log = EXTENSIONS.get(p.suffix.lower())
        if log not in (None, "csv"):
            raise ValueError(
                f"{p}: a {log.upper()} GNSS log, not a cycle file: `hev-ecms import {p} --out DIR` "
                "writes its bag DIR and its cycle file DIR/<name>.csv, either of them a --cycle"
            )
        c = cycles.read_cycle_csv(p, cycles.MODEL_DT)
        return EvalCycle(p.stem, f"csv {p}", "file", cycles.observed(c))
    from hev_ecms_ros.bag.steps import read_gnss_bag_as_history

    try:
        reading = read_gnss_bag_as_history(p, name=p.stem)
    except (ValueError, FileNotFoundError):
        raise
    except Exception as exc:  # a damaged bag: say so instead of a traceback
        raise ValueError(f"{p}: not a readable GNSS bag ({type(exc).__name__}: {exc})") from exc
    c = reading.cycle
    if abs(c.dt - cycles.MODEL_DT) > 1e-9:
        raise ValueError(
            f"{p}: the history node's sample_period_s (config/nodes.yaml) is {c.dt:g} s; an "
            f"offline run takes the model's {cycles.MODEL_DT:g} s samples"
        )
    # already observed: the slope is the history step's (held where it repaired the altitude)
    return EvalCycle(p.stem, f"bag {p}", "file", c, history_counters=reading.counters)


def scenario_input(number: int, road: str, seed: int | None = None) -> EvalCycle:
    """Scenario ``number`` on ``road`` (``seed``: the closed road's, default scenario.yaml)."""
    from hev_ecms_ros.core.cycles import observed
    from hev_ecms_ros.core.evaluate import EvalCycle
    from hev_ecms_ros.core.scenario import scenario_cycle

    c = scenario_cycle(number, road=road, seed=seed)
    return EvalCycle(c.name, f"scenario {number}", road, observed(c))


def standard_input(name: str, road: str, seed: int | None = None) -> EvalCycle:
    """A standard cycle (wltc3b, nedc, jn1015) on ``road``."""
    from hev_ecms_ros.core.cycles import observed, standard_cycle
    from hev_ecms_ros.core.evaluate import EvalCycle
    from hev_ecms_ros.core.scenario import on_road

    c = on_road(standard_cycle(name), road, seed)
    return EvalCycle(c.name, f"standard {name}", road, observed(c))
