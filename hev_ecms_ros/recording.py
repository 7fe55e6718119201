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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hev_ecms_ros import topics
from hev_ecms_ros.bag.reader import BagReader
from hev_ecms_ros.codec import (
    DEMAND_COLUMNS,
    FUEL_COLUMNS,
    ns_from_seconds,
    stamp_ns,
    unpack_gear,
    unpack_joint_split,
    unpack_sample,
    unpack_series,
)
from hev_ecms_ros.core.report import RunSeries, write_run_results
from hev_ecms_ros.core.types import FloatArray

# The topics a GraphRun is read from.
READ_TOPICS: tuple[topics.Topic, ...] = (
    topics.DEMAND,
    topics.TORQUE_SPLIT,
    topics.GEAR,
    topics.BATTERY,
    topics.FUEL,
    topics.BETA,
    topics.HISTORY,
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
    update_time: FloatArray  # s, drive time of each history window's update (k·H)
    counts: dict[str, int] = field(default_factory=dict)  # messages per topic

    @property
    def dt(self) -> float:
        return float(self.time[1] - self.time[0]) if self.time.size > 1 else 1.0

    @property
    def distance(self) -> float:
        """m, sum of speed·dt (the convention of DriveCycle.distance)."""
        return float(np.sum(self.speed) * self.dt)

    def beta_at_updates(self) -> FloatArray:
        """β of the update samples (nan where the update's split is missing)."""
        on = self._on_samples(self.split_time[: self.beta.size], self.beta[: self.split_time.size])
        out = np.full(self.update_time.size, np.nan)
        for i, t in enumerate(self.update_time):
            k = round(float(t) / self.dt) if self.time.size else -1
            if 0 <= k < on.size:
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


def read_recording(path: str | Path, name: str | None = None) -> GraphRun:
    """Read a recording (rosbag2 directory or .mcap) into a :class:`GraphRun`."""
    reader = BagReader(path)
    wanted = [t.name for t in READ_TOPICS if t.name in reader.topics]
    if topics.DEMAND.name not in wanted:
        raise ValueError(f"{path}: the recording has no {topics.DEMAND.name} messages")
    demand: list[np.ndarray] = []
    split: list[tuple[int, float, float, float]] = []
    gears: list[tuple[int, float]] = []
    battery: list[tuple[int, float, float]] = []
    fuel: list[np.ndarray] = []
    beta: list[float] = []
    updates: list[float] = []
    for m, msg in reader.decoded(wanted):
        if m.topic == topics.DEMAND.name:
            demand.append(unpack_sample(msg, DEMAND_COLUMNS))
        elif m.topic == topics.TORQUE_SPLIT.name:
            stamp, engine_speed, _, engine_torque, motor_torque = unpack_joint_split(msg)
            split.append((stamp, engine_torque, motor_torque, engine_speed))
        elif m.topic == topics.GEAR.name:
            gear_stamp, _, gear = unpack_gear(msg)
            gears.append((gear_stamp, gear))
        elif m.topic == topics.BATTERY.name:
            battery.append(
                (
                    stamp_ns(msg.header.stamp),
                    float(msg.voltage),
                    float(msg.current),
                )
            )
        elif m.topic == topics.FUEL.name:
            fuel.append(unpack_sample(msg, FUEL_COLUMNS))
        elif m.topic == topics.BETA.name:
            beta.append(float(msg.data))
        elif m.topic == topics.HISTORY.name:
            window = unpack_series(msg)
            dt = float(window[1, 0] - window[0, 0]) if window.shape[0] > 1 else 0.0
            updates.append(float(window[-1, 0]) + dt)
    d = np.array(demand).reshape(-1, 4)
    order = np.argsort(d[:, 0], kind="stable")
    d = d[order]
    t0 = float(d[0, 0]) if d.size else 0.0
    t0_ns = ns_from_seconds(t0)
    split.sort()
    gears.sort()
    battery.sort()
    f = np.array(fuel).reshape(-1, len(FUEL_COLUMNS))
    f = f[np.argsort(f[:, 0], kind="stable")]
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
        fuel_time=f[:, 0] - t0,
        fuel_rate=f[:, 1].copy(),
        fuel_cumulative=f[:, 2].copy(),
        soc=f[:, 3].copy(),
        beta=_arr(beta),
        update_time=_arr(sorted(updates)),
        counts={name: info.message_count for name, info in reader.topics.items()},
    )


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
    complete: bool  # every demand sample has a split, a gear, a battery and a fuel message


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
        beta_updates=int(run.update_time.size),
        beta=tuple(float(b) for b in run.beta_at_updates()),
        update_time_s=tuple(float(t) for t in run.update_time),
        complete=run.split_time.size == n
        and run.gear_time.size == n
        and run.battery_time.size == n
        and run.fuel_time.size == n
        and run.beta.size == n,
    )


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
    lines.append(f"beta updates:  {s.beta_updates} (beta at each update sample)")
    for i, b in enumerate(s.beta):
        t = f"t = {s.update_time_s[i]:6.0f} s" if i < len(s.update_time_s) else "t = ?"
        lines.append(f"  {i}: {t}  beta = {b:.5f}")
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
