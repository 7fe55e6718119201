"""The driving history the predictor sees, and the history node's step.

:class:`OnboardHistory` is the history of ``run_scenario`` and of the node graph: observed
samples behind the prior, a window per update. :class:`GnssHistory` is the whole per-message
step of the history node: pair the GNSS fix and velocity (:class:`StampPairer`), check and if
needed repair the sample (:mod:`hev_ecms_ros.core.onboard.quality`), derive the demand
(:class:`GnssDemand`), hand out the window of an update before the update sample is appended,
then the sample's demand. Every paired sample gets a demand (a skipped one too, flagged), and
every grid point from the first usable sample to the last answered one is answered (simulated,
interpolated or skipped) or counted once in a dropout (a gap next to a skipped sample is one:
the policy in :mod:`hev_ecms_ros.core.onboard.quality`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hev_ecms_ros.core.cycles import DriveCycle, GradeParams
from hev_ecms_ros.core.ems.params import EnergyManagementParams
from hev_ecms_ros.core.history_buffer import HistoryBuffer
from hev_ecms_ros.core.onboard.demand import (
    DemandSample,
    GnssDemand,
    SpeedMode,
    speed_from_velocity,
)
from hev_ecms_ros.core.onboard.events import Fallback, Rejected, Repaired
from hev_ecms_ros.core.onboard.pairing import Paired, StampPairer
from hev_ecms_ros.core.onboard.quality import (
    InputLimits,
    Quality,
    RoadPoint,
    altitude_step,
    displacement_en,
    distance_across_gap,
    fix_usable,
    reversed_velocity,
    speed_problem,
)
from hev_ecms_ros.core.onboard.schedule import NS, FixGrid, UpdateSchedule
from hev_ecms_ros.core.types import FloatArray


class OnboardHistory:
    """The history the predictor sees: observed samples behind the prior, a window per update.

    The window is the last ``history_factor``·H s (config/ecms.yaml ``predictive``) of prior +
    observed samples, on the drive-time axis: the window of update sample k covers
    [k·dt − n·dt, k·dt) (prior samples carry negative times). ``prior`` is the history at
    t = 0 (``scenario.prior_history``: the tail of the database cycle, or None).
    """

    def __init__(
        self, schedule: UpdateSchedule, history_factor: float, prior: DriveCycle | None
    ) -> None:
        self.schedule = schedule
        self.window_s = history_factor * schedule.horizon_s
        self.window_samples = round(self.window_s / schedule.dt)
        self.buffer = HistoryBuffer(
            schedule.dt, capacity_s=self.window_s + schedule.horizon_s, prior=prior
        )

    def ready(self) -> bool:
        """Prior + observed samples fill a window."""
        return self.buffer.available() >= self.window_samples

    def window(self, k: int) -> DriveCycle:
        """The window predicted at update sample k (the samples before k); ValueError if short."""
        w = self.buffer.window(self.window_s)
        return DriveCycle(w.name, self.schedule.window_time(k, w.n_samples), w.speed, w.slope)

    def append(self, k: int, speed: float, accel: float, slope: float) -> None:
        """Sample k (drive time k·dt) has been observed."""
        self.buffer.append(k * self.schedule.dt, speed, accel, slope)

    def extend(self, k0: int, speed: FloatArray, accel: FloatArray, slope: FloatArray) -> None:
        """Samples k0, k0 + 1, ... have been observed (:meth:`append` of each, at once)."""
        k = np.arange(k0, k0 + np.asarray(speed).size, dtype=np.float64)
        self.buffer.extend(k * self.schedule.dt, speed, accel, slope)


# --- the history node's step ------------------------------------------------------------------
# altitude m, NavSatStatus status (quality.fix_usable), latitude and longitude in degrees
# (NaN: unknown)
Fix = tuple[float, int, float, float]
Velocity = tuple[float, float, float]  # ENU, m/s
# Without limits (tests, a step built by hand): nothing is implausible, nothing is bridged.
NO_LIMITS = InputLimits(math.inf, math.inf, math.pi / 2, math.inf, math.inf, 0.0)


@dataclass(frozen=True)
class Window:
    """The history window of update j (published before the demand of the update sample)."""

    update: int
    cycle: DriveCycle  # on the drive-time axis
    origin_ns: int  # the stamp of drive time 0 (the first usable sample's)


HistoryEvent = Rejected | Fallback | Repaired | Window | DemandSample


class GnssHistory:
    """The history node's step: GNSS fix + velocity -> the demand per sample, a window per
    update, in stamp order (:meth:`add_fix` / :meth:`add_velocity` return what to publish).

    Every paired sample is answered with a demand: as measured, repaired (held, interpolated
    gap samples before it) or skipped, flagged by :class:`Quality`, with a :class:`Repaired`
    event per repair (the policy: :mod:`hev_ecms_ros.core.onboard.quality`). Only a stamp not
    after the last answered one is rejected without an answer."""

    def __init__(
        self,
        schedule: UpdateSchedule,
        history_factor: float,
        prior: DriveCycle | None,
        speed_mode: SpeedMode = "norm",
        max_unpaired: int = 1000,
        limits: InputLimits = NO_LIMITS,
        grade: GradeParams | None = None,
        pair_tolerance_s: float = 0.0,
    ) -> None:
        self.schedule = schedule
        self.limits = limits
        if not (math.isfinite(pair_tolerance_s) and 0.0 <= pair_tolerance_s < schedule.dt / 2):
            raise ValueError(
                f"pair_tolerance_s: must be >= 0 s and below half the sample period "
                f"({schedule.dt / 2:g} s), got {pair_tolerance_s}"
            )
        # a fix and the velocity nearest its stamp within the tolerance are one epoch (the
        # pair carries the fix's stamp): drivers stamp each sentence as they read it
        self.pairer: StampPairer[Fix, Velocity] = StampPairer(
            max_unpaired, round(pair_tolerance_s * 1e9)
        )
        # fixes of any rate onto the model's sample grid (FixGrid: the first fix within half
        # the receiver's period of each grid time, else the nearest within ±dt/2); the step
        # sees one paired fix per model sample, on the grid
        self.grid: FixGrid[tuple[Fix, Velocity]] = FixGrid(schedule.dt)
        self.demand = GnssDemand(schedule, speed_mode, grade=grade)
        self.history = OnboardHistory(schedule, history_factor, prior)
        self.last_ns: int | None = None  # the last answered stamp
        self.last_answered_k: int | None = None  # its sample index (simulated or skipped)
        self.last_k: int | None = None  # the last simulated sample
        self.good: tuple[float, float] | None = None  # (time s, speed) last good speed
        self.last_fix: tuple[int, float, float] | None = None  # (ns, lat, lon) last position
        # the last simulated sample that had a position: its travelled distance and where it
        # was (the start of the distance across the next dropout)
        self.road: tuple[float, RoadPoint] | None = None
        # stamp and sample of the slope estimator's altitude (the start of the next interval)
        self.altitude_ns: int | None = None
        self.altitude_k: int | None = None

    @classmethod
    def from_config(
        cls,
        horizon_s: float,
        dt: float,
        speed_mode: SpeedMode = "norm",
        max_unpaired: int = 1000,
        params: EnergyManagementParams | None = None,
        limits: InputLimits | None = None,
        pair_tolerance_s: float = 0.0,
    ) -> GnssHistory:
        """With config/ecms.yaml ``predictive`` (history_factor, prior, base_seed), the prior
        of config/scenario.yaml (``scenario.prior_history``) and the input limits of
        config/gnss.yaml + config/vehicle.yaml."""
        from hev_ecms_ros.core.ems.params import load_ecms_params
        from hev_ecms_ros.core.scenario import prior_history

        p = params or load_ecms_params()
        schedule = UpdateSchedule(horizon_s, dt, p.predictive.base_seed)
        prior = prior_history(horizon_s, p)
        lim = limits or InputLimits.from_config()
        return cls(
            schedule,
            p.predictive.history_factor,
            prior,
            speed_mode,
            max_unpaired,
            lim,
            pair_tolerance_s=pair_tolerance_s,
        )

    def add_fix(
        self,
        ns: int,
        altitude: float,
        status: int,
        latitude: float = math.nan,
        longitude: float = math.nan,
    ) -> list[HistoryEvent]:
        fix = (float(altitude), int(status), float(latitude), float(longitude))
        return self._release(self.pairer.add_first(ns, fix))

    def add_velocity(self, ns: int, velocity: Velocity) -> list[HistoryEvent]:
        return self._release(self.pairer.add_second(ns, velocity))

    def _release(self, paired: Paired[Fix, Velocity]) -> list[HistoryEvent]:
        out: list[HistoryEvent] = [Rejected(d.message("GNSS message")) for d in paired.drops]
        for ns, fix, velocity in paired.pairs:
            for r in self.grid.add(ns, (fix, velocity)):
                out += self.step(r.ns, r.value[1], r.value[0])
            # later messages stamped up to this fix are stale (also when it was no sample)
            self.pairer.processed(ns)
        return out

    def step(self, ns: int, velocity: Velocity, fix: Fix) -> list[HistoryEvent]:
        """One paired sample: its demand (and before it a window per update, interpolated gap
        samples, what was repaired), or why it was rejected."""
        altitude, status, latitude, longitude = fix
        if self.last_ns is not None and ns <= self.last_ns:
            return [Rejected(f"GNSS sample at {ns} ns not after the last answered {self.last_ns}")]
        lim, sch, dem = self.limits, self.schedule, self.demand
        t = ns * NS
        vel = (float(velocity[0]), float(velocity[1]), float(velocity[2]))
        speed = speed_from_velocity(*vel, dem.speed_mode)
        h = float(altitude)
        fix_ok = fix_usable(status, latitude, longitude)
        problem = "no_fix" if not fix_ok else speed_problem(lim, speed, self.good, t)
        position = (latitude, longitude) if math.isfinite(latitude + longitude) else None
        if problem is None and position is not None and self.last_fix is not None:
            # the direction is judged against the displacement from the last usable fix when
            # the road between is short enough to be near straight (a gap the step bridges);
            # across a longer dropout the car may have turned
            gap_s = (ns - self.last_fix[0]) * NS
            if gap_s <= lim.max_gap_s + 1e-9 * sch.dt:
                disp = displacement_en(self.last_fix[1], self.last_fix[2], *position)
                if reversed_velocity(lim, (vel[0] * gap_s, vel[1] * gap_s, 0.0), disp):
                    problem = "reversed_velocity"
        if position is not None and fix_ok:
            self.last_fix = (ns, position[0], position[1])
        alt_problem = None if fix_ok and math.isfinite(h) else ("no_fix" if not fix_ok else None)
        if fix_ok and not math.isfinite(h):
            alt_problem = "nonfinite_altitude"
        # the drive-time origin is the first usable sample
        if dem.first_ns is None and problem is not None:
            return self._skip(ns, None, 0.0, problem, f"first sample unusable ({problem})")
        first = ns if dem.first_ns is None else dem.first_ns
        drive_time = sch.drive_time(ns, first)
        k = sch.sample_index(drive_time)
        if k is None:
            return self._skip(
                ns,
                None,
                drive_time,
                "off_grid",
                f"drive time {drive_time} s off the {sch.dt} s grid",
            )
        if self.last_answered_k is not None and k <= self.last_answered_k:
            return [Rejected(f"GNSS sample at {ns} ns is grid sample {k} again")]
        notes: list[HistoryEvent] = []
        flags = Quality(0)
        if problem is None:
            v = speed
            self.good = (t, v)
        elif self.good is not None and t - self.good[0] <= lim.max_gap_s + 1e-9 * sch.dt:
            v = self.good[1]
            flags |= Quality.HELD_SPEED
            notes.append(
                Repaired(
                    problem,
                    f"{problem} at {t:.3f} s (speed {speed:g} m/s): "
                    f"the last good speed {v:g} m/s held",
                )
            )
        else:
            why = (
                "no good speed to hold"
                if self.good is None
                else (f"held longer than {lim.max_gap_s:g} s")
            )
            return self._skip(ns, k, drive_time, problem, f"{problem} at {t:.3f} s, {why}")
        dem.first_ns = first
        missing = 0 if self.last_answered_k is None else k - self.last_answered_k - 1
        contiguous = self.last_k is not None and self.last_k == self.last_answered_k
        interpolate = 0 < missing and contiguous and missing * sch.dt <= lim.max_gap_s + 1e-9
        after_gap = self.last_k is not None and not interpolate and k - self.last_k > 1
        ref = dem.slope_estimator.altitude
        if alt_problem is None and ref is not None and self.altitude_ns is not None:
            last_v = dem.last_speed or 0.0
            if not after_gap and altitude_step(
                lim, h, ref, max(v, last_v), (ns - self.altitude_ns) * NS
            ):
                alt_problem = "altitude_step"
        out: list[HistoryEvent] = []
        if interpolate:
            out += self._interpolate(missing, v, h if alt_problem is None else None)
            notes.append(
                Repaired(
                    "interpolated",
                    f"{missing} missing sample(s) before {t:.3f} s interpolated",
                    missing * sch.dt,
                )
            )
        elif after_gap and self.last_k is not None:
            if missing > 0:
                why = f"longer than {lim.max_gap_s:g} s" if contiguous else "after a skipped sample"
                notes += self._dropout(k, t, why)
            flags |= Quality.AFTER_GAP
        # (a sample whose altitude was unusable added distance but no point to the grade window:
        # the window simply lacks it, so the next usable altitude is measured as usual)
        plain = not flags and not out and alt_problem is None
        here = None  # where the sample is (its height if usable)
        if position is not None and fix_ok:
            here = RoadPoint(*position, h if alt_problem is None else math.nan)
        if plain:
            d = dem.sample(ns, vel, h, int(status), latitude, longitude)  # the offline rule
        else:
            est = dem.slope_estimator
            if alt_problem is None:
                # the road across the dropout is unknown (its distance is a chord): a new window
                if after_gap:
                    est.rebase(h)
                    slope = est.slope
                else:
                    slope = est.update(v, h)
            else:
                slope = est.skip(v)
                flags |= Quality.HELD_SLOPE
                if alt_problem != problem:  # a NO_FIX is one repair of both
                    notes.append(
                        Repaired(
                            alt_problem,
                            f"{alt_problem} at {t:.3f} s (altitude {h:g} m): the last slope held",
                        )
                    )
                if alt_problem == "altitude_step":
                    est.rebase(h)
            after = after_gap or dem.last_speed is None
            accel = 0.0 if after else (v - float(dem.last_speed or 0.0)) / sch.dt
            if after_gap:
                s_k = self._distance_after_gap(k, v, here)
            else:
                s_k = dem.next_distance(v)
            up = sch.update_index(k)
            d = DemandSample(k, t, drive_time, v, accel, slope, up, int(flags), s_k)
        if alt_problem is None or alt_problem == "altitude_step":
            self.altitude_ns, self.altitude_k = ns, k
        out += self._simulated(d)
        if here is not None:
            self.road = (d.distance, here)
        self.last_ns = ns
        self.last_answered_k = k
        self.pairer.processed(ns)
        return [*notes, *out]

    def _distance_after_gap(self, k: int, v: float, here: RoadPoint | None) -> float:
        """The travelled distance of sample k (speed v, at ``here``), the first simulated one
        after a gap: the last simulated one's plus what was driven across the gap, added once
        (``quality.distance_across_gap``: the chord from the last simulated sample with a
        position; without positions the end speeds' mean held over the gap)."""
        dem = self.demand
        assert self.last_k is not None
        last = float(dem.last_distance or 0.0)
        held = 0.5 * (float(dem.last_speed or 0.0) + v) * (k - self.last_k) * self.schedule.dt
        if self.road is None or here is None:
            return last + distance_across_gap(None, None, held)
        s0, start = self.road
        along = dem.speed_mode == "norm"
        # from an earlier sample than the last simulated one (one without a position between):
        # never behind what the samples since added
        return max(last, s0 + distance_across_gap(start, here, held, along))

    def _interpolate(self, missing: int, v1: float, h1: float | None) -> list[HistoryEvent]:
        """The ``missing`` samples between the last simulated one and the current (speed v1,
        altitude h1 or None when unusable), linear in speed and altitude."""
        dem, sch = self.demand, self.schedule
        assert self.last_k is not None and dem.first_ns is not None
        v0 = float(dem.last_speed or 0.0)
        h0 = dem.slope_estimator.altitude
        out: list[HistoryEvent] = []
        for i in range(1, missing + 1):
            frac = i / (missing + 1)
            ki = self.last_k + 1
            vi = v0 + (v1 - v0) * frac
            ns_i = dem.first_ns + round(ki * sch.dt * 1e9)
            if h0 is not None and h1 is not None and self.altitude_k == self.last_k:
                slope = dem.slope_estimator.update(vi, h0 + (h1 - h0) * frac)
                self.altitude_ns, self.altitude_k = ns_i, ki
            else:
                slope = dem.slope_estimator.skip(vi)
            accel = (vi - float(dem.last_speed or 0.0)) / sch.dt
            q = int(Quality.INTERPOLATED)
            up = sch.update_index(ki)
            s_i = dem.next_distance(vi)
            d = DemandSample(ki, ns_i * NS, ki * sch.dt, vi, accel, slope, up, q, s_i)
            out += self._simulated(d)
        return out

    def _simulated(self, d: DemandSample) -> list[HistoryEvent]:
        """A sample that is simulated: [window of its update (or why none)], the sample."""
        out: list[HistoryEvent] = []
        if d.update is not None:
            try:
                assert self.demand.first_ns is not None  # set by the first usable sample
                out.append(Window(d.update, self.history.window(d.k), self.demand.first_ns))
            except ValueError as exc:
                out.append(Fallback(f"no history window at update {d.update}: {exc}"))
        self.history.append(d.k, d.speed, d.accel, d.slope)
        self.demand.commit(d)
        self.last_k = d.k
        return [*out, d]

    def _skip(
        self, ns: int, k: int | None, drive_time: float, kind: str, reason: str
    ) -> list[HistoryEvent]:
        """Answer the sample with a SKIPPED demand (not simulated)."""
        held = self.good[1] if self.good is not None else 0.0
        slope = self.demand.slope_estimator.slope
        kk = -1 if k is None else k
        q = int(Quality.SKIPPED)
        # not simulated: no distance added (what is driven meanwhile is added once, at the next
        # simulated sample: GnssHistory._distance_after_gap)
        s = self.demand.last_distance or 0.0
        d = DemandSample(kk, ns * NS, drive_time, held, 0.0, slope, None, q, s)
        notes: list[HistoryEvent] = [Repaired(kind, reason), Repaired("skipped", reason)]
        if k is not None:
            # the missing samples before a skipped one have no good sample after them to
            # interpolate to: a dropout
            notes += self._dropout(k, ns * NS, "before a skipped sample")
            notes += self._updates_skipped(k, k + 1, "at a skipped sample")
            self.last_answered_k = k
        self.last_ns = ns
        self.pairer.processed(ns)
        return [*notes, d]

    def _dropout(self, k: int, t: float, why: str) -> list[HistoryEvent]:
        """The samples missing between the last answered one and sample k (at stamp time t s),
        none of them simulated: a dropout of their count × dt, and the β updates in it."""
        if self.last_answered_k is None or k - self.last_answered_k <= 1:
            return []
        gap = (k - self.last_answered_k - 1) * self.schedule.dt
        reason = f"no GNSS for {gap:g} s before {t:.3f} s ({why}: not interpolated, not simulated)"
        return [
            Repaired("dropout", reason, gap),
            *self._updates_skipped(self.last_answered_k + 1, k, "in a dropout"),
        ]

    def _updates_skipped(self, k0: int, k1: int, where: str) -> list[HistoryEvent]:
        """The β updates whose sample lies in [k0, k1): none will happen (reported)."""
        out: list[HistoryEvent] = []
        steps = self.schedule.steps
        for k in range(-(-k0 // steps) * steps, k1, steps):
            j = self.schedule.update_index(k)
            if j is None:
                continue
            msg = f"beta update {j} (drive time {k * self.schedule.dt:g} s) skipped: {where}"
            out += [Fallback(msg), Repaired("update_skipped", msg)]
        return out
