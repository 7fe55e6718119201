"""GNSS bags with injected faults: what a real receiver, driver or recording can deliver, for the
reliability tests and docs/reliability.md (``bag.gnss`` writes the clean bags this starts from).

:func:`write_fault_bag` writes the GNSS bag of a cycle (``bag.gnss.gnss_messages``, the same
messages as ``write_gnss_bag``) with :class:`Fault` s applied to the samples from drive time
``at_s`` for ``duration_s``:

* ``speed_nan`` / ``speed_inf``: the velocity's east component NaN / +inf;
* ``speed_negative``: the velocity's east component negated (the vehicle drives east);
* ``speed_absurd``: the velocity scaled to ``value`` km/h (default 500);
* ``reversed``: the whole velocity vector negated;
* ``altitude_nan``: the fix's altitude NaN; ``no_fix``: status NO_FIX;
* ``altitude_step``: ``value`` m (default 200) added to the altitude from ``at_s`` on;
* ``dropout``: no fix and no velocity (the receiver lost the signal);
* ``fix_missing``: the velocity without its fix;
* ``duplicate``: the sample's messages logged twice;
* ``backward``: the sample logged 2.5 s early, i.e. its stamp goes backward in log order.

``drop_topic`` leaves a whole topic out; :func:`write_rate_bag` writes the cycle at another
sample rate (e.g. 5 Hz, linear interpolation of speed and altitude).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hev_ecms_ros import topics
from hev_ecms_ros.bag.gnss import BAG_START_NS, gnss_messages

if TYPE_CHECKING:
    from hev_ecms_ros.core.cycles import DriveCycle

FAULT_KINDS = (
    "speed_nan",
    "speed_inf",
    "speed_negative",
    "speed_absurd",
    "reversed",
    "altitude_nan",
    "no_fix",
    "altitude_step",
    "dropout",
    "fix_missing",
    "duplicate",
    "backward",
)
KMH = 1.0 / 3.6


@dataclass(frozen=True)
class Fault:
    kind: str
    at_s: float  # drive time of the first sample affected
    duration_s: float = 1.0  # samples affected: [at_s, at_s + duration_s)
    value: float = math.nan  # speed_absurd: km/h (500); altitude_step: m (200)

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault: unknown kind {self.kind!r}; kinds: {', '.join(FAULT_KINDS)}")
        if not self.duration_s > 0:
            raise ValueError(f"fault: duration_s must be > 0, got {self.duration_s}")

    def hits(self, t: float) -> bool:
        return self.at_s - 1e-9 <= t < self.at_s + self.duration_s - 1e-9


def _apply(fault: Fault, fix: Any, vel: Any) -> None:
    from sensor_msgs.msg import NavSatStatus

    lin = vel.twist.linear
    k = fault.kind
    if k == "speed_nan":
        lin.x = math.nan
    elif k == "speed_inf":
        lin.x = math.inf
    elif k == "speed_negative":
        lin.x = -lin.x
    elif k == "speed_absurd":
        target = (500.0 if math.isnan(fault.value) else fault.value) * KMH
        norm = math.sqrt(lin.x**2 + lin.y**2 + lin.z**2)
        if norm > 0:
            lin.x, lin.y, lin.z = (c * target / norm for c in (lin.x, lin.y, lin.z))
        else:
            lin.x = target
    elif k == "reversed":
        lin.x, lin.y, lin.z = -lin.x, -lin.y, -lin.z
    elif k == "altitude_nan":
        fix.altitude = math.nan
    elif k == "no_fix":
        fix.status.status = NavSatStatus.STATUS_NO_FIX


def write_fault_bag(
    cycle: DriveCycle,
    path: str | Path,
    faults: Sequence[Fault] = (),
    *,
    drop_topic: str | None = None,
    start_ns: int = BAG_START_NS,
) -> Path:
    """The GNSS bag of ``cycle`` at ``path`` with ``faults`` applied (module docstring)."""
    from hev_ecms_ros.bag.typesupport import qos_for_topic
    from hev_ecms_ros.bag.writer import BagWriter

    wanted = [t for t in (topics.GNSS_FIX, topics.GNSS_VEL) if t.name != drop_topic]
    if len(wanted) == 2 and drop_topic is not None:
        raise ValueError(f"drop_topic: {drop_topic!r} is not a GNSS topic")
    path = Path(path)
    rows: list[tuple[int, str, Any]] = []  # (log time, topic, message)
    for ns, fix, vel in gnss_messages(cycle, start_ns):
        t = (ns - start_ns) * 1e-9
        log = ns
        write_fix = write_vel = True
        copies = 1
        for f in faults:
            if f.kind == "altitude_step" and t >= f.at_s - 1e-9:
                fix.altitude += 200.0 if math.isnan(f.value) else f.value
            if not f.hits(t):
                continue
            if f.kind == "dropout":
                write_fix = write_vel = False
            elif f.kind == "fix_missing":
                write_fix = False
            elif f.kind == "duplicate":
                copies = 2
            elif f.kind == "backward":
                log = ns - 2_500_000_000
            else:
                _apply(f, fix, vel)
        for _ in range(copies):
            if write_fix:
                rows.append((log, topics.GNSS_FIX.name, fix))
            if write_vel:
                rows.append((log, topics.GNSS_VEL.name, vel))
    rows.sort(key=lambda r: r[0])
    with BagWriter(path, overwrite=True) as w:
        for topic in wanted:
            w.add_topic(topic.name, topic.type, qos_for_topic(topic))
        names = {t.name for t in wanted}
        for log, name, msg in rows:
            if name in names:
                w.write_message(name, msg, log)
    return path


def write_rate_bag(cycle: DriveCycle, path: str | Path, hz: float) -> Path:
    """The GNSS bag of ``cycle`` resampled to ``hz`` samples per second (linear in speed and
    altitude; the slope follows from the altitude)."""
    import numpy as np

    from hev_ecms_ros.core import cycles

    if not hz > 0:
        raise ValueError(f"hz: must be > 0, got {hz}")
    t = np.arange(0.0, float(cycle.time[-1] - cycle.time[0]) + 1e-9, 1.0 / hz)
    t0 = cycle.time - cycle.time[0]
    speed = np.interp(t, t0, cycle.speed)
    altitude = np.interp(t, t0, cycle.altitude)
    slope = cycles.slope_from_altitude(speed, altitude, 1.0 / hz)
    resampled = cycles.DriveCycle(f"{cycle.name}@{hz:g}Hz", t, speed, slope)
    return write_fault_bag(resampled, path)
