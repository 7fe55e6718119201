"""A recording of the node graph read back: what the graph published, its scenario summary,
and its results (table and figures, rendered by ``core.report``).

A recording (rosbag2 directory written by recorder_node) holds everything the graph published.
:func:`read_recording` turns it into a :class:`GraphRun` (numpy arrays on the drive-time axis,
drive time = stamp − first demand stamp), :func:`summary` computes the figures the launcher and
``hev-ecms demo`` print (terminal SoC, fuel in L/100 km, β updates), :func:`write_results` writes
the results table (Markdown + CSV) and the figures (PNG, matplotlib Agg) through
``core.report.write_run_results`` from :meth:`GraphRun.series`.

The SoC and fuel come from ``/hev/fuel`` (the plant's float64 state after each sample);
``/hev/battery`` supplies voltage and current (its ``percentage`` is float32, not used).

A recording of a graph in a namespace (``hev-ecms launch --namespace car1``) holds
``/car1/hev/demand`` etc.: :func:`read_recording` finds the namespace (or takes it). Samples the
history node skipped (``Quality.SKIPPED`` in the demand's quality column) are not simulated: they
are counted apart with the plant's acknowledgements; the summary reports the input quality (the
demands' flags and the nodes' last /diagnostics counters).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hev_ecms_ros import topics
from hev_ecms_ros.bag.reader import BagReader
from hev_ecms_ros.codec import (
    FUEL_COLUMNS,
    ns_from_seconds,
    stamp_ns,
    unpack_demand_travelled,
    unpack_gear,
    unpack_joint_split,
    unpack_sample,
    unpack_series,
)
from hev_ecms_ros.core.onboard import Quality
from hev_ecms_ros.core.report import RunSeries, write_run_results
from hev_ecms_ros.core.types import FloatArray
from hev_ecms_ros.graph import ECMS

# The topics a GraphRun is read from.
READ_TOPICS: tuple[topics.Topic, ...] = (
    topics.DEMAND,
    topics.TORQUE_SPLIT,
    topics.GEAR,
    topics.BATTERY,
    topics.FUEL,
    topics.BETA,
    topics.HISTORY,
    topics.DIAGNOSTICS,
)


@dataclass(frozen=True)
class GraphRun:
    """What one graph run published, per sample (n demand samples) and per β update."""

    name: str
    time: FloatArray  # s, drive time of the demand samples
    speed: FloatArray  # m/s
    accel: FloatArray  # m/s²
    slope: FloatArray  # rad
    split_time: FloatArray  # s, drive time of the torque splits
    engine_torque: FloatArray  # N·m
    motor_torque: FloatArray  # N·m
    engine_speed: FloatArray  # rad/s
    gear_time: FloatArray  # s, drive time of the /hev/gear samples
    gear: FloatArray
    battery_time: FloatArray  # s
    voltage: FloatArray  # V
    current: FloatArray  # A, sensor_msgs convention (negative when discharging)
    fuel_time: FloatArray  # s, drive time of the /hev/fuel samples (also of soc)
    fuel_rate: FloatArray  # kg/s
    fuel_cumulative: FloatArray  # kg
    soc: FloatArray  # after each sample (0..1, float64 from /hev/fuel)
    beta: FloatArray  # β of each split, in publication order (the i-th belongs to the i-th split)
    # s, drive time (k·H) of each β update the ecms node made (``update_times``)
    update_time: FloatArray
    counts: dict[str, int] = field(default_factory=dict)  # messages per topic
    quality: FloatArray = field(default_factory=lambda: np.zeros(0))  # demand quality bits
    skipped_time: FloatArray = field(default_factory=lambda: np.zeros(0))  # s, skipped samples
    acknowledged: int = 0  # /hev/fuel answers of skipped samples (fuel and battery alike)
    # the last /diagnostics status of each node: name -> key -> value (and "message", "level")
    diagnostics: dict[str, dict[str, str]] = field(default_factory=dict)
    namespace: str = ""
    # m along the road at each demand sample (its distance_m: a dropout adds the road driven
    # across it; NaN in a recording of an earlier layout, which has none)
    travelled: FloatArray = field(default_factory=lambda: np.zeros(0))

    @property
    def dt(self) -> float:
        """s, the sample period: the shortest step between consecutive demand samples (a
        dropout leaves a longer one, also between the first two)."""
        steps = np.diff(self.time)
        steps = steps[steps > 0]
        return float(np.min(steps)) if steps.size else 1.0

    @property
    def distance(self) -> float:
        """m, sum of speed·dt (the convention of DriveCycle.distance)."""
        return float(np.sum(self.speed) * self.dt)

    def beta_at_updates(self) -> FloatArray:
        """β of each update's sample: the first demand sample at or after the update's drive
        time (the update time itself on a drive without gaps; after a dropout, the sample the
        update was applied to), nan where that sample's split is missing."""
        on = self._on_samples(self.split_time[: self.beta.size], self.beta[: self.split_time.size])
        out = np.full(self.update_time.size, np.nan)
        first = np.searchsorted(self.time, self.update_time - 1e-6 * self.dt)
        for i, k in enumerate(first.tolist()):
            if k < on.size:
                out[i] = on[k]
        return out

    def series(self, soc_initial: float) -> RunSeries:
        """The run on the demand samples' time axis, as ``core.report`` draws it: each
        per-sample topic placed at its sample (nan where a message is missing); β of a sample
        is the /hev/beta message published with its split."""
        m = min(self.beta.size, self.split_time.size)
        beta = self._on_samples(self.split_time[:m], self.beta[:m])
        update_time = self.update_time.copy()
        return RunSeries(
            label=self.name,
            time=self.time,
            speed=self.speed,
            soc=self._on_samples(self.fuel_time, self.soc),
            beta=beta,
            cumulative_fuel=self._on_samples(self.fuel_time, self.fuel_cumulative),
            engine_torque=self._on_samples(self.split_time, self.engine_torque),
            motor_torque=self._on_samples(self.split_time, self.motor_torque),
            gear=self._on_samples(self.gear_time, self.gear),
            soc_initial=soc_initial,
            update_time=update_time,
            update_beta=self.beta_at_updates(),
            slope=self.slope,
        )

    def _on_samples(self, time: FloatArray, values: FloatArray) -> FloatArray:
        """``values`` (at ``time``) placed at the demand sample nearest in time (within dt/2)."""
        out = np.full(self.time.size, np.nan)
        if self.time.size == 0 or time.size == 0:
            return out
        k = np.clip(np.searchsorted(self.time, time), 1, self.time.size - 1)
        k = np.where(np.abs(self.time[k - 1] - time) <= np.abs(self.time[k] - time), k - 1, k)
        hit = np.abs(self.time[k] - time) <= 0.5 * self.dt
        out[k[hit]] = values[hit]
        return out


def _arr(values: list[float]) -> FloatArray:
    return np.asarray(values, dtype=np.float64)


def recording_namespace(names: Iterable[str]) -> str:
    """The namespace of the graph whose topics ``names`` hold ("" for the root namespace);
    ValueError when there is no /hev/demand topic or several vehicles' topics."""
    suffix = topics.DEMAND.name
    found = sorted(n[: -len(suffix)] for n in names if n.endswith(suffix))
    if not found:
        raise ValueError(f"no {suffix} topic (in any namespace)")
    if len(found) > 1:
        raise ValueError(f"topics of several namespaces: {', '.join(f or '/' for f in found)}")
    return found[0]


def read_recording(
    path: str | Path, name: str | None = None, namespace: str | None = None
) -> GraphRun:
    """Read a recording (rosbag2 directory or .mcap) into a :class:`GraphRun`; ``namespace``
    (e.g. ``/car1``) defaults to the one the recording holds."""
    reader = BagReader(path)
    try:
        ns = recording_namespace(reader.topics) if namespace is None else namespace.rstrip("/")
    except ValueError as exc:
        raise ValueError(f"{path}: the recording has {exc}") from None
    name_of = {ns + t.name: t for t in READ_TOPICS}
    wanted = [n for n in name_of if n in reader.topics]
    if ns + topics.DEMAND.name not in wanted:
        raise ValueError(f"{path}: the recording has no {ns + topics.DEMAND.name} messages")
    demand: list[tuple[float, float, float, float, float, float]] = []
    split: list[tuple[int, float, float, float]] = []
    gears: list[tuple[int, float]] = []
    battery: list[tuple[int, float, float]] = []
    fuel: list[np.ndarray] = []
    beta: list[float] = []
    windows: list[float] = []  # the update time of each history window
    updates: dict[int, float] = {}  # update index -> drive time, from the ecms node's reports
    diagnostics: dict[str, dict[str, str]] = {}
    for m, msg in reader.decoded(wanted):
        topic = name_of[m.topic]
        if topic is topics.DEMAND:
            _, t, v, a, th, q, travelled = unpack_demand_travelled(msg)
            demand.append((t, v, a, th, float(q), travelled))
        elif topic is topics.TORQUE_SPLIT:
            stamp, engine_speed, _, engine_torque, motor_torque = unpack_joint_split(msg)
            split.append((stamp, engine_torque, motor_torque, engine_speed))
        elif topic is topics.GEAR:
            gear_stamp, _, gear = unpack_gear(msg)
            gears.append((gear_stamp, gear))
        elif topic is topics.BATTERY:
            battery.append((stamp_ns(msg.header.stamp), float(msg.voltage), float(msg.current)))
        elif topic is topics.FUEL:
            fuel.append(unpack_sample(msg, FUEL_COLUMNS))
        elif topic is topics.BETA:
            beta.append(float(msg.data))
        elif topic is topics.HISTORY:
            # three dims (the time origin's metadata); two in recordings of earlier versions
            window = unpack_series(msg, meta_dim=len(msg.layout.dim) == 3)
            dt = float(window[1, 0] - window[0, 0]) if window.shape[0] > 1 else 0.0
            windows.append(float(window[-1, 0]) + dt)
        elif topic is topics.DIAGNOSTICS:
            for st in msg.status:
                values = {kv.key: kv.value for kv in st.values}
                values["message"] = str(st.message)
                values["level"] = str(int.from_bytes(bytes(st.level), "little"))
                diagnostics[str(st.name)] = values
                if str(st.name) == ECMS and "update_time_s" in values:
                    updates[int(values["update_index"])] = float(values["update_time_s"])
    # a re-sent sample is answered again with the same messages: one per stamp is kept
    all_d = _first_per_time(np.array(demand).reshape(-1, 6))
    skip = (all_d[:, 4].astype(np.int64) & int(Quality.SKIPPED)) != 0
    d = all_d[~skip]
    skipped_ns = {ns_from_seconds(float(t)) for t in all_d[skip, 0]}
    t0 = float(d[0, 0]) if d.size else (float(all_d[0, 0]) if all_d.size else 0.0)
    t0_ns = ns_from_seconds(t0)
    # the i-th β was published with the i-th split (a re-sent sample's answer repeats both):
    # pair them in publication order, then keep one split (and its β) per stamp
    beta_of = [*beta, *[math.nan] * (len(split) - len(beta))][: len(split)]
    pairs = zip(reversed(split), reversed(beta_of), strict=True)
    split_beta = sorted({s[0]: (s, b) for s, b in pairs}.items())
    split = [s for _, (s, _) in split_beta]
    gears = sorted({g[0]: g for g in reversed(gears)}.values())
    battery = sorted(b for b in {b[0]: b for b in reversed(battery)}.values())
    battery = [b for b in battery if b[0] not in skipped_ns]
    f = _first_per_time(np.array(fuel).reshape(-1, len(FUEL_COLUMNS)))
    acked = np.array([ns_from_seconds(float(x)) in skipped_ns for x in f[:, 0]], dtype=bool)
    f_sim = f[~acked]
    return GraphRun(
        name=name or Path(path).name,
        time=d[:, 0] - t0,
        speed=d[:, 1].copy(),
        accel=d[:, 2].copy(),
        slope=d[:, 3].copy(),
        split_time=_arr([(s[0] - t0_ns) * 1e-9 for s in split]),
        engine_torque=_arr([s[1] for s in split]),
        motor_torque=_arr([s[2] for s in split]),
        engine_speed=_arr([s[3] for s in split]),
        gear_time=_arr([(g[0] - t0_ns) * 1e-9 for g in gears]),
        gear=_arr([g[1] for g in gears]),
        battery_time=_arr([(b[0] - t0_ns) * 1e-9 for b in battery]),
        voltage=_arr([b[1] for b in battery]),
        current=_arr([b[2] for b in battery]),
        fuel_time=f_sim[:, 0] - t0,
        fuel_rate=f_sim[:, 1].copy(),
        fuel_cumulative=f_sim[:, 2].copy(),
        soc=f_sim[:, 3].copy(),
        beta=_arr([b for _, (_, b) in split_beta if not math.isnan(b)]),
        update_time=update_times(updates, windows),
        counts={name: info.message_count for name, info in reader.topics.items()},
        quality=d[:, 4].copy(),
        skipped_time=all_d[skip, 0] - t0,
        acknowledged=int(np.count_nonzero(acked)),
        diagnostics=diagnostics,
        namespace=ns,
        travelled=d[:, 5].copy(),
    )


def update_times(reported: dict[int, float], windows: list[float]) -> FloatArray:
    """s, the drive times of a run's β updates, in order. An update is what the ecms node did
    at a drive time k·H (``core.onboard.EmsSequencer``, one ``BetaUpdated``): β̂ updated from
    the prediction, or kept (an invalid prediction; a history that cannot fill a window yet,
    e.g. H > 900 s before 2H s are held, where the history node publishes no window). These
    are the offline run's β log entries, one each. ``reported``: update index -> drive time
    from the status the ecms node publishes at each update (/diagnostics ``update_index``,
    ``update_time_s``); a recording without those (made before the ecms node reported them)
    has only its history windows (``windows``: each window's update time), which miss a kept
    update that had no window."""
    if reported:
        return _arr([reported[j] for j in sorted(reported)])
    return _arr(sorted(windows))


def _first_per_time(rows: FloatArray) -> FloatArray:
    """Rows sorted by their first column (time), the first row of each time only."""
    rows = np.asarray(rows[np.argsort(rows[:, 0], kind="stable")], dtype=np.float64)
    if rows.shape[0] < 2:
        return rows
    keep = np.concatenate([[True], np.diff(rows[:, 0]) != 0.0])
    return np.asarray(rows[keep], dtype=np.float64)


@dataclass(frozen=True)
class Summary:
    samples: int
    duration_s: float
    distance_km: float
    initial_soc: float
    terminal_soc: float
    fuel_kg: float
    fuel_l_per_100km: float
    beta_updates: int
    beta: tuple[float, ...]  # β of each update sample
    update_time_s: tuple[float, ...]
    complete: bool  # every simulated sample has a split, a gear, a battery and a fuel message
    skipped: int = 0  # samples the history node skipped (acknowledged, not simulated)
    flags: dict[str, int] = field(default_factory=dict)  # Quality name -> simulated samples
    # per node: the counters of its last /diagnostics status that are not zero
    counters: dict[str, dict[str, str]] = field(default_factory=dict)
    # simulated samples whose split could not deliver the demand (the plant node's count in its
    # last /diagnostics status; the offline run's ``shortfall_count``)
    shortfalls: int = 0


def summary(
    run: GraphRun, initial_soc: float | None = None, fuel_density: float | None = None
) -> Summary:
    """The scenario figures; initial SoC and fuel density (kg/m³) default to the config."""
    if initial_soc is None:
        from hev_ecms_ros.core.scenario import load_scenario_config

        initial_soc = float(load_scenario_config().initial_soc)
    if fuel_density is None:
        from hev_ecms_ros.core.powertrain import load_vehicle_params

        fuel_density = float(load_vehicle_params().engine.fuel_density)
    n = int(run.time.size)
    fuel_kg = float(run.fuel_cumulative[-1]) if run.fuel_cumulative.size else 0.0
    km = run.distance / 1000.0
    litres = fuel_kg / (fuel_density / 1000.0)
    return Summary(
        samples=n,
        duration_s=float(run.time[-1] - run.time[0]) if n else 0.0,
        distance_km=km,
        initial_soc=float(initial_soc),
        terminal_soc=float(run.soc[-1]) if run.soc.size else float("nan"),
        fuel_kg=fuel_kg,
        fuel_l_per_100km=litres / km * 100.0 if km > 0 else float("nan"),
        beta_updates=int(run.update_time.size),  # β̂ updated or kept (``update_times``)
        beta=tuple(float(b) for b in run.beta_at_updates()),
        update_time_s=tuple(float(t) for t in run.update_time),
        complete=run.split_time.size == n
        and run.gear_time.size == n
        and run.battery_time.size == n
        and run.fuel_time.size == n
        and run.beta.size == n
        and run.acknowledged == run.skipped_time.size,
        skipped=int(run.skipped_time.size),
        flags=_flag_counts(run.quality),
        counters=_nonzero_counters(run.diagnostics),
        shortfalls=int(run.diagnostics.get("plant_node", {}).get("shortfalls", "0") or 0),
    )


# /diagnostics keys that are counters of what a node rejected, repaired or fell back on
COUNTER_KEYS = (
    "rejected_inputs",
    "fallbacks",
    "duplicates",
    "resends",
    "skipped",
    "skipped_samples",
    "interpolated",
    "dropout",
    "dropout_s",
    "update_skipped",
    "no_fix",
    "nonfinite_speed",
    "implausible_speed",
    "implausible_accel",
    "reversed_velocity",
    "nonfinite_altitude",
    "altitude_step",
    "off_grid",
    "bag_duplicates",
    "bag_incomplete_samples",
    "bag_out_of_order",
    "foreign_nodes",
)


def _flag_counts(quality: FloatArray) -> dict[str, int]:
    q = quality.astype(np.int64)
    out = {}
    for flag in Quality:
        n = int(np.count_nonzero(q & int(flag)))
        if n and flag.name:
            out[flag.name.lower()] = n
    return out


def _nonzero_counters(diagnostics: dict[str, dict[str, str]]) -> dict[str, dict[str, str]]:
    out: dict[str, dict[str, str]] = {}
    for node, values in sorted(diagnostics.items()):
        kept = {k: values[k] for k in COUNTER_KEYS if values.get(k, "0") not in ("0", "")}
        if kept:
            out[node] = kept
    return out


def format_counters(values: dict[str, int] | dict[str, str]) -> str:
    """A node's nonzero /diagnostics counters in :data:`COUNTER_KEYS` order, ``key value``
    comma-separated (the launch summary's per-node line); "" when none."""
    kept = [(k, values[k]) for k in COUNTER_KEYS if str(values.get(k, "0")) not in ("0", "")]
    return ", ".join(f"{k} {v}" for k, v in kept)


def format_summary(s: Summary, title: str = "") -> str:
    lines = [f"== {title}" if title else "== graph run"]
    lines.append(
        f"samples:       {s.samples} ({s.duration_s:.0f} s, {s.distance_km:.3f} km)"
        + ("" if s.complete else "  INCOMPLETE: missing splits/gear/battery/fuel")
    )
    lines.append(
        f"terminal SoC:  {100 * s.terminal_soc:.3f} % (initial {100 * s.initial_soc:.2f} %, "
        f"{100 * (s.terminal_soc - s.initial_soc):+.3f} pp)"
    )
    lines.append(f"fuel:          {s.fuel_l_per_100km:.3f} L/100 km ({1000 * s.fuel_kg:.1f} g)")
    if s.shortfalls:
        lines.append(
            f"shortfall:     {s.shortfalls} of {s.samples} samples: demand the powertrain could "
            "not deliver (plant_node)"
        )
    # an update: a drive time k·H at which the ecms node updated β̂ or kept it (one entry of
    # the offline run's β log; ``update_times``), not a history window
    lines.append(f"beta updates:  {s.beta_updates} (beta at each update sample)")
    for i, b in enumerate(s.beta):
        t = f"t = {s.update_time_s[i]:6.0f} s" if i < len(s.update_time_s) else "t = ?"
        lines.append(f"  {i}: {t}  beta = {b:.5f}")
    repaired = sum(1 for _ in s.flags)
    if not s.skipped and not repaired:
        lines.append(f"inputs:        {s.samples} samples as measured")
    else:
        flags = ", ".join(f"{k} {v}" for k, v in s.flags.items())
        lines.append(
            f"inputs:        {s.samples} simulated ({flags or 'all as measured'}), "
            f"{s.skipped} skipped (not simulated)"
        )
    for node, counters in s.counters.items():
        lines.append(f"  {node}: {format_counters(counters)}")
    return "\n".join(lines)


def summarize_recording(path: str | Path) -> str:
    """The launcher's summary hook: the formatted summary of a recording."""
    return format_summary(summary(read_recording(path)), title=f"recording {path}")


def quantities(s: Summary) -> list[tuple[str, str]]:
    """The figures of the results table, (name, formatted value)."""
    return [
        ("samples", str(s.samples)),
        ("duration_s", f"{s.duration_s:.0f}"),
        ("distance_km", f"{s.distance_km:.4f}"),
        ("initial_soc_pct", f"{100 * s.initial_soc:.3f}"),
        ("terminal_soc_pct", f"{100 * s.terminal_soc:.4f}"),
        ("delta_soc_pp", f"{100 * (s.terminal_soc - s.initial_soc):+.4f}"),
        ("fuel_g", f"{1000 * s.fuel_kg:.3f}"),
        ("fuel_l_per_100km", f"{s.fuel_l_per_100km:.4f}"),
        ("beta_updates", str(s.beta_updates)),
        ("complete", str(s.complete)),
    ]


def write_results(run: GraphRun, s: Summary, out_dir: str | Path) -> list[Path]:
    """Results table (results.md, results.csv, timeseries.csv) and figures (PNG) into out_dir."""
    title = (
        f"{run.name}: terminal SoC {100 * s.terminal_soc:.2f} %, {s.fuel_l_per_100km:.2f} L/100 km"
    )
    return write_run_results(run.series(s.initial_soc), quantities(s), Path(out_dir), title)
