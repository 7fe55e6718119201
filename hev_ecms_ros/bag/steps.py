"""A GNSS bag offline as the lock-step graph sees it.

:func:`read_gnss_bag_as_history`: the demand samples the graph simulates, made by the history
node's own step, as a cycle for any strategy (``simulate``/``evaluate --cycle BAG``); a bag the
step leaves samples out of (a dropout, a skipped sample) is :class:`LeftOut`.

:func:`run_bag_steps`: a bag through the lock-step graph's steps in one process, without ROS:
the offline run of a bag the graph leaves samples out of, which a cycle cannot hold.

Each node of the graph is a thin translation of messages to one ``core.onboard`` step; here the
steps are called in the order the lock-step graph calls them, and every message between two
steps goes through the codec function the publishing and the receiving node use (the same
fields, the same stamps: ``codec.pack_*`` / ``unpack_*``):

* the replay's samples (``bag.replay_input.load_replay_samples``: stamp order, fix then
  velocity) to the history node's step (``GnssHistory.from_config``, the history node's
  settings of config/nodes.yaml: ``bag.gnss.history_node_settings``);
* a history window to the predictor node's step (``OnboardPredictor.predict``), its prediction
  to the ecms node's step (``EmsSequencer.add_prediction``);
* a demand sample, with its quality bits, to the ecms node's step (``add_demand``: a SKIPPED
  one is not split) and to the plant node's (``OnboardPlant.add_demand``: a SKIPPED one is
  acknowledged), the rules the nodes call; a torque split to the plant (``add_split``); the
  plant's state after a sample back to the ecms node (``add_soc``);
* the route preview the replay publishes before it plays
  (``bag.replay_input.replay_route_preview``: the route file, else the bag's own road) to the
  ecms node's step (``add_preview``), when the replay publishes one.

So the run is the lock-step graph's, sample for sample (tested against a recorded graph run on a
real drive with dropouts, ``test/bag/test_history_reading.py``); the graph's summary figures
follow from it (distance: the simulated samples' speed × dt, ``recording.GraphRun.distance``).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hev_ecms_ros import topics

if TYPE_CHECKING:
    from collections.abc import Iterator

    from hev_ecms_ros.core.cycles import DriveCycle, RoutePreview
    from hev_ecms_ros.core.onboard import (
        BetaUpdated,
        DemandSample,
        EmsEvent,
        GnssHistory,
        HistoryEvent,
        PlantEvent,
    )
    from hev_ecms_ros.core.types import FloatArray


class LeftOut(ValueError):
    """The history step leaves samples of the bag out (a dropout, a skipped sample): no
    uniform cycle holds the run; ``bag.steps.run_bag_steps`` plays it as the graph does."""


@dataclass(frozen=True)
class HistoryReading:
    """A GNSS bag as the history node's step answers it (:func:`read_gnss_bag_as_history`)."""

    cycle: DriveCycle  # the simulated demand samples (drive time, speed, slope)
    demands: tuple[DemandSample, ...]  # every demand the step gave, skipped ones too
    repairs: dict[str, int]  # Repaired events by kind (the history node's /diagnostics counters)
    # what the history node counts on /diagnostics for them (count_as_history_node)
    counters: dict[str, int] = field(default_factory=dict)


def count_as_history_node(counters: Counter[str], event: object) -> None:
    """Count the history step's ``event`` as the history node counts it on /diagnostics
    (``nodes.diagnostics.Diagnostics``): a repair under its kind and its seconds, rounded, under
    ``<kind>_s``; a fallback under ``fallbacks``; a rejected input under ``rejected_inputs``."""
    from hev_ecms_ros.core.onboard import Fallback, Rejected, Repaired

    if isinstance(event, Repaired):
        counters[event.kind] += 1
        if event.seconds is not None:
            counters[f"{event.kind}_s"] += round(event.seconds)
    elif isinstance(event, Fallback):
        counters["fallbacks"] += 1
    elif isinstance(event, Rejected):
        counters["rejected_inputs"] += 1


def history_node_settings() -> dict[str, Any]:
    """The history node's ``horizon_s``, ``speed_mode``, ``sample_period_s`` and
    ``pair_tolerance_s`` of config/nodes.yaml (the graph's defaults; read here without rclpy);
    ValueError naming the file when one is missing."""
    from hev_ecms_ros.core.config import load_yaml

    params = (load_yaml("nodes").get("history_node") or {}).get("ros__parameters") or {}
    keys: dict[str, type] = {
        "horizon_s": float,
        "speed_mode": str,
        "sample_period_s": float,
        "pair_tolerance_s": float,
    }
    missing = sorted(set(keys) - set(params))
    if missing:
        raise ValueError(f"nodes.yaml: history_node: {', '.join(missing)} not set")
    return {k: cast(params[k]) for k, cast in keys.items()}


@dataclass
class _Fed:
    """What the history step was fed: the fixes' heights by stamp (ns -> m)."""

    heights: dict[int, float] = field(default_factory=dict)


def _history_events(
    path: str | Path, history: GnssHistory, fed: _Fed | None = None
) -> Iterator[HistoryEvent]:
    """What the history step ``history`` gives for the samples the replay plays of the bag
    (``bag.replay_input.load_replay_samples``: stamp order, fix then velocity), each message
    read as the history node reads it (``codec``); ValueError naming the bag and the message."""
    from hev_ecms_ros import codec
    from hev_ecms_ros.bag.replay_input import load_replay_samples
    from hev_ecms_ros.bag.typesupport import deserialize

    played, types, _report = load_replay_samples(path, history.schedule.dt)
    for sample in played:
        for topic, data, _log_ns in sample.messages:
            read = codec.CDR_READERS.get(types[topic])
            try:
                msg = read(data) if read is not None else None
                if msg is None:
                    msg = deserialize(data, types[topic])
                if topic == topics.GNSS_FIX.name:
                    ns, altitude, status = codec.unpack_fix(msg)
                    if fed is not None:
                        fed.heights[ns] = float(altitude)
                    events = history.add_fix(ns, altitude, status, *codec.unpack_fix_position(msg))
                else:
                    ns, velocity = codec.unpack_velocity(msg)
                    events = history.add_velocity(ns, velocity)
            except ValueError as exc:
                raise ValueError(f"{path}: {topic} at {sample.stamp_ns} ns: {exc}") from None
            yield from events


def history_step(horizon_s: float | None = None) -> GnssHistory:
    """The history node's step with its settings of config/nodes.yaml (``horizon_s`` None:
    the node's; the demand samples do not depend on it, only where the windows fall)."""
    from hev_ecms_ros.core.onboard import GnssHistory

    node = history_node_settings()
    return GnssHistory.from_config(
        node["horizon_s"] if horizon_s is None else horizon_s,
        node["sample_period_s"],
        node["speed_mode"],
        pair_tolerance_s=node["pair_tolerance_s"],
    )


def read_gnss_bag_as_history(path: str | Path, name: str | None = None) -> HistoryReading:
    """The demand samples the lock-step graph simulates for a GNSS bag: the samples the replay
    plays (``bag.replay_input.load_replay_samples``: stamp order, fix then velocity) fed to the
    history node's own step (``core.onboard.GnssHistory.from_config`` with the history node's
    settings of config/nodes.yaml), which pairs, grids, checks and repairs them
    (``core.onboard.quality``: held speeds and slopes, short gaps interpolated). The cycle is the
    simulated samples in order: time = drive time (k·dt), speed and slope as the step gave them (the
    acceleration of a cycle, the backward difference, is the step's on contiguous samples),
    altitude the fixes' heights (bridged where a sample has none: the road the replay
    previews).

    The graph does not simulate a sample it skips nor a dropout (a gap longer than
    config/gnss.yaml ``max_gap_s``): a uniform cycle cannot leave them out as the graph does,
    so such a bag raises :class:`LeftOut` (a ValueError) naming the bag, the time and the rule
    (a skipped fix before the first usable one is no sample of the drive, as in the graph)."""
    from hev_ecms_ros.core import cycles
    from hev_ecms_ros.core.onboard import DemandSample, Quality, Repaired

    step = history_step()
    dt = step.schedule.dt
    fed = _Fed()
    demands: list[DemandSample] = []
    repairs: Counter[str] = Counter()
    counters: Counter[str] = Counter()
    gap_s: float | None = None  # the last dropout's missing samples x dt
    for e in _history_events(path, step, fed):
        count_as_history_node(counters, e)
        if isinstance(e, Repaired):
            repairs[e.kind] += 1
            if e.kind == "dropout":
                gap_s = e.seconds
        elif isinstance(e, DemandSample):
            demands.append(e)
            if e.quality & Quality.SKIPPED and e.k >= 0:
                what = f"skips the sample at drive time {e.drive_time_s:g} s"
            elif e.quality & Quality.AFTER_GAP:
                span = "" if gap_s is None else f"{gap_s:g} s "
                what = (
                    f"leaves out a {span}dropout before drive time "
                    f"{e.drive_time_s:g} s (config/gnss.yaml max_gap_s exceeded)"
                )
            else:
                continue
            raise LeftOut(
                f"{path}: the history step {what}: the graph does not simulate it and "
                "a cycle cannot leave it out; play the bag through the graph "
                "(hev-ecms launch --bag), or through its steps offline (hev-ecms simulate "
                "--cycle BAG with an update law of the ecms node)"
            )
    simulated = [d for d in demands if not d.quality & Quality.SKIPPED]
    if len(simulated) < 2:
        raise ValueError(f"{path}: fewer than 2 GNSS samples the history step simulates")
    # the sample grid's drive times (k·dt; consecutive k: gaps refused above)
    time = np.array([d.k for d in simulated], dtype=np.float64) * dt
    speed = np.array([d.speed for d in simulated])
    slope = np.array([d.slope for d in simulated])
    # the road's altitude: the height of the fix each sample was made of (the nearest fix stamp
    # within half a sample), bridged linearly where a sample has none (interpolated, a fix
    # without a height), level where no fix has one: the road the replay previews
    # (cycle_from_gnss_bag with bridge_gaps)
    fix_ns = np.array(sorted(fed.heights), dtype=np.int64)
    fix_h = np.array([fed.heights[n] for n in fix_ns.tolist()])
    stamp = np.array([round(d.time_s * 1e9) for d in simulated], dtype=np.int64)
    i = np.clip(np.searchsorted(fix_ns, stamp), 1, fix_ns.size - 1) if fix_ns.size > 1 else 0
    near = np.where(np.abs(fix_ns[i - 1] - stamp) < np.abs(fix_ns[i] - stamp), i - 1, i)
    alt = np.where(np.abs(fix_ns[near] - stamp) <= round(0.5 * dt * 1e9), fix_h[near], np.nan)
    known = np.isfinite(alt)
    if not known.any():
        alt = np.zeros(alt.size)
    elif not known.all():
        k = np.arange(alt.size, dtype=np.float64)
        alt = np.interp(k, k[known], alt[known])
    cycle = cycles.DriveCycle(name or Path(path).name, time, speed, slope, alt)
    return HistoryReading(cycle, tuple(demands), dict(repairs), dict(counters))


@dataclass(frozen=True)
class StepsRun:
    """What the graph's plant and ecms node gave, per simulated sample, and the updates."""

    strategy: str
    horizon_s: float
    time: FloatArray  # s, drive time of each simulated sample
    speed: FloatArray  # m/s
    beta: FloatArray  # β of each split
    soc: FloatArray  # after each simulated sample
    fuel_mass: FloatArray  # kg, cumulative
    feasible: FloatArray  # 1.0 where the plant could deliver the split
    dt: float
    soc_initial: float
    fuel_density: float  # kg/m³
    updates: list[BetaUpdated] = field(default_factory=list)
    skipped: int = 0  # samples acknowledged, not simulated
    repairs: dict[str, int] = field(default_factory=dict)  # the history step's, by kind
    # what the history node counts on /diagnostics for the run (count_as_history_node)
    counters: dict[str, int] = field(default_factory=dict)
    preview: RoutePreview | None = None  # the route preview fed to the ecms step (the replay's)
    # m along the road at each simulated sample, as the ecms step looks up the preview (the
    # demand's distance: a dropout adds the road driven across it, quality.distance_across_gap;
    # ``distance_m`` is the simulated samples' own)
    travelled: FloatArray = field(default_factory=lambda: np.zeros(0))

    @property
    def distance_m(self) -> float:
        return float(np.sum(self.speed) * self.dt)

    @property
    def terminal_soc(self) -> float:
        return float(self.soc[-1])

    @property
    def fuel_kg(self) -> float:
        return float(self.fuel_mass[-1])

    @property
    def fuel_l_per_100km(self) -> float:
        from hev_ecms_ros.core.scenario.run import litres_per_100km

        return litres_per_100km(self.fuel_kg, self.fuel_density, self.distance_m)


def run_bag_steps(
    path: str | Path, strategy: str, horizon_s: float, route: str | Path | None = None
) -> StepsRun:
    """Play the bag at ``path`` through the graph's steps with the ecms node's ``strategy`` (one
    of ``core.onboard.ONBOARD_STRATEGIES``) and horizon ``horizon_s``. The route preview is the
    one the replay publishes (``bag.replay_input.replay_route_preview``: the route file
    ``route``, else the bag's own road), fed to the ecms step when the replay would publish it
    (a route file, or a strategy that plans over a preview: ``LaunchOptions.publishes_preview``).
    ValueError naming the bag when it cannot be played or a step refuses what it gets."""
    from hev_ecms_ros import codec
    from hev_ecms_ros.bag.replay_input import replay_route_preview
    from hev_ecms_ros.cdr import read_float64_multi_array, read_joint_state
    from hev_ecms_ros.core.onboard import (
        ONBOARD_STRATEGIES,
        BetaUpdated,
        DemandSample,
        EmsSequencer,
        OnboardPlant,
        OnboardPredictor,
        PlantSample,
        Rejected,
        Repaired,
        Skipped,
        Split,
        Window,
    )
    from hev_ecms_ros.core.powertrain import load_vehicle_params

    if strategy not in ONBOARD_STRATEGIES:
        raise ValueError(
            f"{path}: {strategy} is no update law of the ecms node "
            f"({', '.join(ONBOARD_STRATEGIES)}): a bag with dropouts runs only through its steps"
        )
    history = history_step(horizon_s)
    dt = history.schedule.dt
    predictor = OnboardPredictor.from_config(horizon_s)
    ems = EmsSequencer.from_config(horizon_s, dt, strategy=strategy)
    plant = OnboardPlant.from_config(dt)
    preview = None
    if route is not None or ems.needs_preview:
        # what the replay publishes once, latched, before it plays (the ecms node's add_preview)
        try:
            road = replay_route_preview(path, route, dt)
        except (ValueError, FileNotFoundError) as exc:
            raise ValueError(f"{path}: route preview: {exc}") from None
        preview = codec.unpack_route_preview(codec.pack_route_preview(road))
        for answer in ems.add_preview(preview):
            if isinstance(answer, Rejected):
                raise ValueError(f"{path}: route preview: {answer.reason}")
    # demand stamp ns -> (drive time s, speed m/s, m along the road)
    drive: dict[int, tuple[float, float, float]] = {}
    time: list[float] = []
    speed: list[float] = []
    travelled: list[float] = []
    beta: list[float] = []
    state: list[PlantSample] = []
    updates: list[BetaUpdated] = []
    repairs: Counter[str] = Counter()
    skipped = 0

    def refused(e: Rejected) -> ValueError:
        return ValueError(f"{path}: {e.reason}")

    def to_plant(events: list[PlantEvent]) -> None:
        nonlocal skipped
        for e in events:
            if isinstance(e, Rejected):
                raise refused(e)
            t_v = drive.pop(e.stamp_ns)
            if e.simulated:
                state.append(e)
                time.append(t_v[0])
                speed.append(t_v[1])
                travelled.append(t_v[2])
            else:
                skipped += 1  # a skipped sample acknowledged (its state), not simulated
            fuel = read_float64_multi_array(codec.pack_fuel_cdr(e))
            to_ems(ems.add_soc(*codec.unpack_fuel(fuel)))

    def to_ems(events: list[EmsEvent]) -> None:
        for e in events:
            if isinstance(e, Rejected):
                raise refused(e)
            if isinstance(e, BetaUpdated):
                updates.append(e)
                continue
            if isinstance(e, Skipped):
                continue  # no split: the plant acknowledges the sample
            assert isinstance(e, Split)
            beta.append(e.beta)
            split = read_joint_state(codec.pack_torque_split_cdr(e.split))
            to_plant(plant.add_split(*codec.unpack_motor_torque(split)))

    counters: Counter[str] = Counter()
    for e in _history_events(path, history):
        count_as_history_node(counters, e)
        if isinstance(e, Repaired):
            repairs[e.kind] += 1
        elif isinstance(e, Window):
            window = codec.unpack_cycle(codec.pack_cycle(e.cycle, e.origin_ns), "history")
            try:
                p = predictor.predict(window).prediction
            except ValueError as exc:  # the predictor node publishes nothing then
                raise ValueError(f"{path}: {exc}") from None
            msg_p = codec.pack_prediction(p.cycle, bool(p.valid), int(p.tries), e.origin_ns)
            to_ems(ems.add_prediction(*codec.unpack_prediction(msg_p)))
        elif isinstance(e, DemandSample):
            # the demand message both nodes read, each given to its step with the quality
            # bits: the steps' own rules (a skipped sample is not split, it is acknowledged)
            demand = read_float64_multi_array(codec.pack_demand_cdr(e))
            ns_d, t, v, a, th, quality, distance = codec.unpack_demand_travelled(demand)
            drive[ns_d] = (e.drive_time_s, v, distance)
            to_ems(ems.add_demand(ns_d, t, v, a, th, distance, quality))
            to_plant(plant.add_demand(ns_d, t, v, a, th, quality))
    if len(state) < 2 or len(beta) != len(state):
        raise ValueError(f"{path}: {len(state)} samples simulated, {len(beta)} split")
    return StepsRun(
        strategy=strategy,
        horizon_s=float(horizon_s),
        time=np.array(time),
        speed=np.array(speed),
        beta=np.array(beta),
        soc=np.array([s.soc for s in state]),
        fuel_mass=np.array([s.fuel_mass for s in state]),
        feasible=np.array([float(s.feasible) for s in state]),
        dt=dt,
        soc_initial=float(ems.ems.soc_initial),
        fuel_density=float(load_vehicle_params().engine.fuel_density),
        updates=updates,
        skipped=skipped,
        repairs=dict(repairs),
        counters=dict(counters),
        preview=preview,
        travelled=np.array(travelled),
    )
