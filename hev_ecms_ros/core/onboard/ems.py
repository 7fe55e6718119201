"""The energy management of the vehicle: β̂ per update, β and the split per sample, and the
ecms node's step that orders demands, predictions and the plant's SoC into those calls."""

from __future__ import annotations

import contextlib
import copy
import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from hev_ecms_ros.core.cycles import DriveCycle, RoutePreview, check_preview
from hev_ecms_ros.core.ems.beta import (
    NOTE_NO_COSTATE,
    NOTE_NO_HISTORY,
    NOTE_PLAN,
    NOTE_PLAN_INVALID,
    BetaUpdate,
    beta_from_demands,
    beta_from_prediction,
)
from hev_ecms_ros.core.ems.candidates import Candidates
from hev_ecms_ros.core.ems.ecms import split_demand, split_sample
from hev_ecms_ros.core.ems.feedback import (
    ConstantReference,
    FeedbackLaw,
    SocReference,
    altitude_step,
    terrain_reference,
)
from hev_ecms_ros.core.ems.kernels import StaticTable
from hev_ecms_ros.core.ems.params import EnergyManagementParams, tracking_gain
from hev_ecms_ros.core.onboard.events import Rejected, Skipped
from hev_ecms_ros.core.onboard.history import OnboardHistory
from hev_ecms_ros.core.onboard.quality import Quality
from hev_ecms_ros.core.onboard.schedule import UpdateSchedule
from hev_ecms_ros.core.powertrain.interface import PowertrainLike, ShaftDemand, demand_of_sample
from hev_ecms_ros.core.powertrain.powertrain import SampleDemand, StepResult
from hev_ecms_ros.core.types import FloatArray, scalar

if TYPE_CHECKING:
    from hev_ecms_ros.core.ems.lookahead import LookaheadPlan


@dataclass(frozen=True)
class UpdateLaw:
    """What an onboard strategy's law is: where β̂ comes from, how β of a sample follows from
    it, and the SoC reference the feedback holds."""

    name: str
    feedback: bool  # β per sample from the SoC feedback; else eq. 25's β, fixed per horizon
    uses_prediction: bool  # β̂ per update from a prediction; else the fixed β̂ = aecms.beta0
    terrain: bool  # the SoC reference follows the altitude (feedback.TerrainReference)
    # the SoC reference and β̂ come from a look-ahead plan over the route preview at every
    # update (feedback.PlannedReference, ems.lookahead): needs a RoutePreview
    preview: bool = False


# The update laws the vehicle can run (the onboard strategies), by strategy name:
# "predictive": β̂ per update from the prediction, β per sample from the SoC feedback;
# "predictive-paper": eq. 25 as printed, β = β̂ + γ (x_1 − x_k), fixed within the horizon;
# "aecms": the same feedback as "predictive" around a fixed β̂ = aecms.beta0, no prediction;
# "aecms-terrain": aecms whose SoC reference leaves room for the potential energy gained;
# "predictive-terrain": predictive with aecms-terrain's SoC reference (the same gains);
# "lookahead": the same feedback around the SoC trajectory and β̂ of a look-ahead plan on the
# predicted speed and the route preview (in the graph: /hev/route_preview).
UPDATE_LAWS = {
    law.name: law
    for law in (
        UpdateLaw("predictive", feedback=True, uses_prediction=True, terrain=False),
        UpdateLaw("predictive-paper", feedback=False, uses_prediction=True, terrain=False),
        UpdateLaw("aecms", feedback=True, uses_prediction=False, terrain=False),
        UpdateLaw("aecms-terrain", feedback=True, uses_prediction=False, terrain=True),
        UpdateLaw("predictive-terrain", feedback=True, uses_prediction=True, terrain=True),
        UpdateLaw("lookahead", feedback=True, uses_prediction=True, terrain=False, preview=True),
    )
}
# the laws the node graph runs (the ecms node's strategy parameter)
ONBOARD_STRATEGIES = tuple(UPDATE_LAWS)


@dataclass(frozen=True)
class PlanInput:
    """What an update's look-ahead plan was solved on (its re-plans solve on the rest of it)."""

    speed: FloatArray  # m/s, the samples ahead from the update sample on
    valid: bool  # the predictor's verdict on that speed
    preview: RoutePreview
    what: str  # whose speed it is ("the predicted speed", "the TRUE future speed")
    reaches_end: bool = False  # the plan ends at the route's end (ems.lookahead.reaches_route_end)


class OnboardEms:
    """The energy management of the vehicle for one of :data:`ONBOARD_STRATEGIES`.

    :meth:`update` is called at an update with the SoC before the update sample and the
    prediction (and the predictor's verdict); :meth:`update_from_demands` does the same with
    the demands of other cycles (an ensemble of predictions, or the true future: the offline
    diagnostic strategies). :meth:`beta_for` is β of one sample; :meth:`split` and
    :meth:`split_row` are the split of one sample with that β (eq. 24).

    ``beta_hat`` starts at ``ecms.beta_initial`` (``aecms.beta0`` for aecms); ``beta`` is the
    β of the last sample split (for predictive-paper: the β of the horizon).
    """

    def __init__(
        self,
        pt: PowertrainLike,
        params: EnergyManagementParams,
        soc_initial: float,
        dt: float,
        strategy: str = "predictive",
    ) -> None:
        if strategy not in UPDATE_LAWS:
            raise ValueError(
                f"strategy: the vehicle runs one of {', '.join(UPDATE_LAWS)}, got {strategy!r}"
            )
        self.pt = pt
        self.params = params
        self.strategy = strategy
        self.update_law = UPDATE_LAWS[strategy]
        self.soc_initial = float(soc_initial)
        self.dt = float(dt)
        e = params.ecms
        ul = self.update_law
        self.beta_hat = float(e.beta_initial if ul.uses_prediction else params.aecms.beta0)
        self.beta = self.beta_hat
        f = params.feedback
        if ul.preview:
            # the plan's SoC already holds the energy of the speed it was planned on (its
            # stops' regeneration included): no kinetic term on top of it; the gain around the
            # plan is lookahead.kp where set
            f = replace(f, kinetic_recovery=0.0, kp=tracking_gain(params))
        self.law: FeedbackLaw | None = (
            FeedbackLaw.build(pt, f, self.soc_initial, e.beta_limits) if ul.feedback else None
        )
        self.reference: SocReference = (
            terrain_reference(
                pt, self.soc_initial, f.terrain_speed, f.terrain_grade, f.terrain_reserve
            )
            if ul.terrain
            else ConstantReference(self.soc_initial)
        )
        # the last update's plan input (re-planned every lookahead.replan_s within the update)
        self.planned: PlanInput | None = None
        # (lookahead.replan_final_s instead within an update whose plan reaches the route's end)
        self.replan_steps = self._steps(params.lookahead.replan_s)
        self.replan_final_steps = self._steps(params.lookahead.replan_final_s)
        self.replan_final_steps = self.replan_final_steps or self.replan_steps

    def _steps(self, period_s: float) -> int:
        """Samples between re-plans of period ``period_s`` s (0: none, or no preview)."""
        ul = self.update_law
        return max(1, round(period_s / self.dt)) if ul.preview and period_s > 0.0 else 0

    @property
    def uses_prediction(self) -> bool:
        return self.update_law.uses_prediction

    def reference_over(
        self, altitude: FloatArray, distance: FloatArray | None = None
    ) -> FloatArray:
        """x_ref of the samples of a segment at their heights above the reference altitude
        (``feedback.height_above_lowest``) and their travelled distances, as the kernels
        read it."""
        return self.reference.values(altitude, distance)

    @property
    def gamma(self) -> float:
        """The eq. 25 correction: γ for predictive-paper, 0 where the feedback corrects."""
        return self.params.predictive.gamma if self.law is None else 0.0

    def _apply(self, up: BetaUpdate) -> BetaUpdate:
        if self.law is None:
            self.beta = float(up.beta)
            if np.isfinite(up.beta_hat):
                self.beta_hat = float(up.beta_hat)
        else:  # with γ = 0, up.beta is β̂ clipped to the limits (or the kept β̂)
            self.beta_hat = float(up.beta)
        return up

    def update(self, soc: float, predicted: DriveCycle, valid: bool) -> BetaUpdate:
        """β̂ on the prediction (predictive-paper: β = β̂ + γ (x_1 − x_k)), configured settings."""
        pp = self.params.predictive
        return self._apply(
            beta_from_prediction(
                self.pt,
                predicted,
                soc,
                self.soc_initial,
                self.gamma,
                self.beta if self.law is None else self.beta_hat,
                valid=valid,
                invalid_policy=pp.invalid_prediction,
                target=pp.beta_hat_target,
                params=self.params.ecms,
            )
        )

    def update_from_demands(
        self,
        soc: float,
        demands: Sequence[ShaftDemand],
        notes: Sequence[str] = (),
        tables: Sequence[StaticTable] | None = None,
    ) -> BetaUpdate:
        """β̂ on the mean of the fixed-β runs over ``demands`` (each from ``soc``); ``tables``
        their static tables if the caller has them (``ems.solve_beta_ensemble``)."""
        return self._apply(
            beta_from_demands(
                self.pt,
                demands,
                self.dt,
                soc,
                self.soc_initial,
                self.gamma,
                self.beta_hat,
                params=self.params.ecms,
                target=self.params.predictive.beta_hat_target,
                notes=notes,
                tables=tables,
            )
        )

    def plan(
        self,
        soc: float,
        speed: FloatArray,
        valid: bool,
        preview: RoutePreview,
        distance0: float,
        what: str,
    ) -> BetaUpdate:
        """The look-ahead plan of an update (``ems.lookahead.plan_lookahead``) on ``speed`` (the
        samples ahead from the update sample on: ``what`` says whose) from SoC ``soc`` at
        ``distance0`` m along ``preview``: the plan's SoC becomes the SoC reference and its
        costate β̂ (kept when it has none)."""
        from hev_ecms_ros.core.ems.dp import NoAdmissibleTrajectory

        check_preview(preview, f"{self.strategy}: preview")
        v = np.array(speed, dtype=np.float64).reshape(-1)  # a copy: the caller's may change
        given = PlanInput(v, bool(valid), preview, what)
        try:
            up, plan = self._solve_plan(soc, given, distance0)
        except NoAdmissibleTrajectory as exc:
            self.planned = None  # no plan of this update to re-solve between updates
            return self._kept(soc, what, exc)
        from hev_ecms_ros.core.ems.lookahead import plan_reaches_end

        self.planned = replace(given, reaches_end=plan_reaches_end(plan, preview))
        return up

    def replan_due(self, offset: int) -> bool:
        """Whether the sample ``offset`` samples after the last update's sample re-plans
        (``lookahead.replan_s``, ``lookahead.replan_final_s`` where the update's plan reaches
        the route's end; at least 2 of that update's samples left to plan on)."""
        if self.planned is None:
            return False
        n = self.replan_final_steps if self.planned.reaches_end else self.replan_steps
        return n > 0 and 0 < offset and offset % n == 0 and self.planned.speed.size - offset >= 2

    def replan(self, soc: float, offset: int, distance0: float) -> BetaUpdate:
        """The last update's plan solved again from the measured ``soc`` at ``distance0`` m, on
        its speed from ``offset`` samples after the update sample on (the same horizon end):
        the new plan's SoC becomes the reference and its costate β̂, as :meth:`plan`. A
        re-plan with no admissible trajectory keeps the plan tracked until then."""
        p = self.planned
        if p is None or not 0 < offset <= p.speed.size - 2:
            raise ValueError(f"{self.strategy}: no plan to re-solve at {offset} samples")
        from hev_ecms_ros.core.ems.dp import NoAdmissibleTrajectory

        what = f"the rest (from +{offset * self.dt:g} s) of {p.what}"
        try:
            up, _ = self._solve_plan(soc, replace(p, speed=p.speed[offset:], what=what), distance0)
            return up
        except NoAdmissibleTrajectory as exc:
            return self._kept(soc, what, exc)

    def no_history(self) -> BetaUpdate:
        """The update of a law on the prediction before prior + observed samples fill a history
        window (``OnboardHistory.ready``): nothing to predict from, β̂ (and predictive-paper's
        β) kept."""
        kept = self.beta if self.law is None else self.beta_hat
        return BetaUpdate(kept, math.nan, False, False, NOTE_NO_HISTORY)

    def _kept(self, soc: float, what: str, exc: Exception) -> BetaUpdate:
        """The update of a plan whose DP has no admissible trajectory from ``soc`` (e.g. the
        pack at the window's bottom with a standstill ahead: the auxiliary load discharges it at
        every step): the SoC reference and β̂ tracked until then are kept, with the reason."""
        reason = f"plan on {what} from SoC {100 * soc:.2f} %: {exc}; previous reference kept"
        return BetaUpdate(self.beta_hat, math.nan, False, False, reason)

    def _solve_plan(
        self, soc: float, given: PlanInput, distance0: float
    ) -> tuple[BetaUpdate, LookaheadPlan]:
        """The plan on ``given`` from ``soc`` at ``distance0`` m: its SoC becomes the reference
        and its costate β̂ (kept when it has none); the update and the plan."""
        from hev_ecms_ros.core.ems.lookahead import plan_lookahead

        what, valid = given.what, given.valid
        plan = plan_lookahead(
            self.pt,
            self.params,
            given.speed,
            self.dt,
            soc,
            self.soc_initial,
            given.preview,
            distance0,
        )
        self.reference = plan.reference
        solved = bool(np.isfinite(plan.beta_hat))
        if solved:
            self.beta_hat = plan.beta_hat
        reason = (
            f"{NOTE_PLAN} {what}: SoC {100 * soc:.2f} -> target "
            f"{100 * plan.target_soc:.2f} % (planned {100 * plan.terminal_soc:.2f} %)"
        )
        if not valid:
            reason += f" {NOTE_PLAN_INVALID}"
        if not solved:
            reason += f"; {NOTE_NO_COSTATE}"
        # used_prediction: the plan (on this speed) gave β̂ and the SoC reference
        return BetaUpdate(self.beta_hat, plan.beta_hat, solved, solved, reason), plan

    def beta_for(
        self, soc: float, speed: float, altitude: float = 0.0, distance: float | None = None
    ) -> float:
        """β of a sample that starts at ``soc`` with the vehicle at ``speed`` (m/s),
        ``altitude`` (m above the reference altitude, ``feedback.height_above_lowest``) and
        ``distance`` travelled (m; what a planned reference reads)."""
        if self.law is None:
            return self.beta
        return self.law.beta(self.beta_hat, soc, speed, self.reference.value(altitude, distance))

    def split_row(
        self,
        cands: Candidates,
        soc: float,
        speed: float,
        altitude: float = 0.0,
        distance: float | None = None,
    ) -> tuple[float, float, float]:
        """The split of one sample from its candidates: (motor torque, next SoC, β used)."""
        beta = self.beta_for(soc, speed, altitude, distance)
        mt, soc_next, _ = split_sample(self.pt, cands, soc, beta, self.dt, self.params.ecms.cost)
        self.beta = beta
        return mt, soc_next, beta

    def split(
        self,
        demand: ShaftDemand | SampleDemand,
        soc: float,
        speed: float,
        altitude: float = 0.0,
        distance: float | None = None,
    ) -> tuple[StepResult, float]:
        """The split of one demand sample: its powertrain StepResult and the β used."""
        w = scalar("demand.shaft_speed", demand.shaft_speed)
        t = scalar("demand.shaft_torque", demand.shaft_torque)
        s = scalar("soc", soc)
        beta = self.beta_for(s, scalar("speed", speed), altitude, distance)
        e = self.params.ecms
        r, _ = split_demand(self.pt, w, t, s, beta, e.n_candidates, self.dt, e.cost)
        self.beta = beta
        return r, beta


# --- the ecms node's step ---------------------------------------------------------------------
@dataclass(frozen=True)
class TorqueSplit:
    """The split of one sample at the gearbox input (the /hev/torque_split message)."""

    stamp_ns: int
    gear: float
    engine_speed: float  # rad/s
    motor_speed: float  # rad/s
    engine_torque: float  # N·m
    motor_torque: float  # N·m


@dataclass(frozen=True)
class BetaUpdated:
    """β was updated at update j (before the update sample is split)."""

    update: int  # j
    soc: float  # the SoC the update used (after sample k − 1)
    result: BetaUpdate
    valid: bool  # the predictor's verdict on the prediction
    tries: int  # the predictor's tries
    compute_s: float  # wall time of the update
    late: bool = False  # the update sample was split before the prediction came (see
    # EmsSequencer ``wait_for_prediction``): β̂ applies from the next sample split


@dataclass(frozen=True)
class Split:
    """The split of one demand sample with the β it used; ``feasible`` False: the demand was
    not fully met."""

    split: TorqueSplit
    feasible: bool
    beta: float


EmsEvent = Rejected | Skipped | BetaUpdated | Split


class EmsSequencer:
    """The ecms node's step: every demand sample k is split in stamp order, each with

    1. the plant's SoC after sample k − 1 (:meth:`add_soc`; the initial SoC for k = 0): the
       sequencer never computes the plant itself;
    2. at an update (``schedule.update_index(k)``, when ``predictive``), after β̂ was updated
       from the prediction of that update (:meth:`add_prediction`, whose first sample is the
       update sample), with the predictor's verdict, as the offline run does (``OnboardEms``);
    3. with β of that sample (``OnboardEms.beta_for``: the SoC feedback around β̂ for the
       default ``predictive``).

    With ``history`` (the history the history node holds, kept here from the demands given:
    the prior, ``scenario.prior_history``, plus every sample simulated and every one rejected
    here that was not ``SKIPPED``, which the history node holds too), an update whose
    prior + observed samples cannot fill a window (``OnboardHistory.ready``: the history node
    publishes none, so no prediction comes) keeps β̂ and says so, as the offline run does,
    instead of waiting; without it every update waits for its prediction.

    A law that plans over a route preview (``UpdateLaw.preview``: ``lookahead``) splits no
    sample before the preview came (:meth:`add_preview`); at an update it plans on the
    prediction's speed from the update sample's travelled distance (``OnboardEms.plan``, as
    the offline run), re-plans from the plant's SoC on the rest of that speed every
    ``lookahead.replan_s`` (``OnboardEms.replan``, before the sample is split), and each
    sample's reference is read at its distance.

    A demand that cannot be split yet waits (at most ``max_buffered``), so β and SoC never
    depend on the order in which the messages arrive. Each ``add_*`` returns what it released.

    ``wait_for_prediction`` False (a live vehicle, where the split of a sample must not wait
    for the prediction and the β search of an update, tens of ms): an update sample whose
    prediction has not come is split at once with the β̂ of the previous update; when the
    prediction comes, β̂ is updated from the same SoC (the SoC before the update sample), so
    β̂ is the value a waiting sequencer computes, and applies from the next sample split. A
    prediction that comes after a later update sample was split is not used. With the default
    True every split is the offline run's (lock-step graph == offline).
    """

    def __init__(
        self,
        ems: OnboardEms,
        schedule: UpdateSchedule,
        predictive: bool = True,
        max_buffered: int = 100000,
        wait_for_prediction: bool = True,
        history: OnboardHistory | None = None,
    ) -> None:
        self.ems = ems
        self.schedule = schedule
        self.predictive = bool(predictive) and ems.uses_prediction
        self.history = history if self.predictive else None
        self.max_buffered = int(max_buffered)
        self.wait_for_prediction = bool(wait_for_prediction)
        # (update j, its SoC, its distance travelled): an update sample split before its
        # prediction came
        self.late: tuple[int, float, float] | None = None
        self.passed = -1  # the newest update whose sample was split
        # (stamp ns, time_s, speed, accel, slope, distance travelled, split it): in order, the
        # demands to split and, not to split, the ones rejected when they came that the history
        # node holds all the same (``_hold``)
        self.pending: deque[tuple[int, float, float, float, float, float, bool]] = deque()
        self.held = 0  # of those in ``pending``: rejected ones, held in the history only
        self.needs_preview = ems.update_law.preview
        self.preview: RoutePreview | None = None
        # the update sample of the plan the re-plans solve again (None: no plan to re-solve)
        self.plan_k: int | None = None
        self.predictions: dict[int, tuple[DriveCycle, bool, int]] = {}  # update j -> ...
        self.soc_after: dict[int, float] = {}  # sample stamp ns -> the plant's SoC after it
        self.first_ns: int | None = None
        self.prev_ns: int | None = None  # the last sample split
        self.altitude = 0.0  # m, relative to the first sample (feedback.relative_altitude)
        self.lowest = 0.0  # m, the lowest altitude so far (feedback.height_above_lowest)

    @classmethod
    def from_config(
        cls,
        horizon_s: float,
        dt: float,
        predictive: bool = True,
        max_buffered: int = 100000,
        strategy: str = "predictive",
        wait_for_prediction: bool = True,
    ) -> EmsSequencer:
        """With the vehicle of config/vehicle.yaml, config/ecms.yaml and the initial SoC of
        config/scenario.yaml, running ``strategy`` (one of ``ONBOARD_STRATEGIES``)."""
        from hev_ecms_ros.core.ems.params import load_ecms_params
        from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
        from hev_ecms_ros.core.scenario import load_scenario_config, prior_history

        p = load_ecms_params()
        ems = OnboardEms(
            Powertrain(load_vehicle_params()), p, load_scenario_config().initial_soc, dt, strategy
        )
        schedule = UpdateSchedule(horizon_s, dt, p.predictive.base_seed, min_steps=1)
        # the history node's (GnssHistory.from_config): the same prior, the same window
        history = OnboardHistory(schedule, p.predictive.history_factor, prior_history(horizon_s, p))
        return cls(ems, schedule, predictive, max_buffered, wait_for_prediction, history)

    def warm(self) -> None:
        """Make a split and (when ``predictive``) a β update on a copy of the energy
        management, so that the compiled kernels they call are loaded now (numba loads a
        kernel from its cache at its first call in a process: ~0.3-0.6 s) rather than at the
        first sample. Nothing of this step changes."""
        # the powertrain shared, not copied: its packed arrays are read-only, a deep copy's are
        # writable, and numba compiles (~18 s, cached) a specialisation for every array flag
        probe = copy.deepcopy(self.ems, {id(self.ems.pt): self.ems.pt})
        soc = probe.soc_initial
        if self.predictive:
            n = 120  # samples: what the kernels are loaded for, not a real horizon
            speed = 10.0 + 5.0 * np.sin(np.arange(n) / 30.0)
            time_s = np.arange(n, dtype=np.float64) * probe.dt
            if self.needs_preview:
                road = RoutePreview("warm-up", np.array([0.0, 1e4]), np.array([0.0, 0.0]))
                probe.plan(soc, speed, True, road, 0.0, "a warm-up speed")
            else:
                probe.update(soc, DriveCycle("warm-up", time_s, speed), True)
        probe.split(probe.pt.demand(10.0, 0.5, 0.0), soc, 10.0, 0.0, 0.0)

    def add_demand(
        self,
        ns: int,
        time_s: float,
        speed: float,
        accel: float,
        slope: float,
        distance: float = math.nan,
        quality: int = 0,
    ) -> list[EmsEvent]:
        """A demand sample stamped ``ns`` (``time_s`` the same instant in s) at ``distance``
        m travelled (what a law with a route preview reads; NaN: unknown), with its
        ``core.onboard.Quality`` bits: one flagged ``SKIPPED`` is not split (:class:`Skipped`;
        the plant step acknowledges it, ``OnboardPlant.add_demand``), nor held in the history.
        One rejected here (the buffer full, no distance for a preview law) is not split but is
        held in the history, as the history node holds it (:meth:`_hold`)."""
        if quality & Quality.SKIPPED:
            return [Skipped(ns, time_s)]
        if len(self.pending) - self.held >= self.max_buffered:
            n = len(self.pending) - self.held
            self._hold(ns, time_s, speed, accel, slope)
            return [Rejected(f"demand at {time_s} s dropped: {n} samples buffered")]
        if self.needs_preview and not math.isfinite(distance):
            self._hold(ns, time_s, speed, accel, slope)
            return [
                Rejected(
                    f"demand at {time_s} s: no distance travelled, which {self.ems.strategy} "
                    "needs to place the route preview"
                ),
                *self._progress(),
            ]
        self.pending.append((ns, time_s, speed, accel, slope, distance, True))
        return self._progress()

    def _hold(self, ns: int, time_s: float, speed: float, accel: float, slope: float) -> None:
        """A demand rejected here (not split) that the history node holds in its history all
        the same (it was not ``SKIPPED``): held in this step's history too, in its turn, so
        that both count the same samples and agree on which updates have a window (else an
        update would keep β̂ for want of history while the history node published its window,
        and its prediction came unused). Only while it can matter: once the history and the
        samples buffered before it fill a window, the window is there without it."""
        h = self.history
        if h is None or h.buffer.available() + len(self.pending) >= h.window_samples:
            return
        self.pending.append((ns, time_s, speed, accel, slope, math.nan, False))
        self.held += 1

    def add_preview(self, preview: RoutePreview) -> list[EmsEvent]:
        """The route preview (the road ahead from the first sample on). The first one is kept:
        a different one later would move the road under samples already split."""
        check_preview(preview, "add_preview")
        if self.preview is not None:
            same = np.array_equal(self.preview.distance, preview.distance) and np.array_equal(
                self.preview.altitude, preview.altitude
            )
            return [] if same else [Rejected("a second, different route preview: the first kept")]
        self.preview = preview
        return self._progress()

    def add_prediction(self, predicted: DriveCycle, valid: bool, tries: int) -> list[EmsEvent]:
        """A prediction; its first sample is at the drive time of its update."""
        if not self.predictive:
            return []
        try:
            j = self.schedule.prediction_update_index(predicted.time)
        except ValueError as exc:
            return [Rejected(str(exc))]
        if self.late is not None and j == self.late[0]:
            _, soc, dist = self.late
            self.late = None
            return [self._update(j, soc, dist, predicted, valid, tries, late=True)]
        if not self.wait_for_prediction and j <= self.passed:
            return [Rejected(f"prediction of update {j} came after update {self.passed}: not used")]
        self.predictions[j] = (predicted, bool(valid), int(tries))
        return self._progress()

    def add_soc(self, ns: int, time_s: float, soc: float) -> list[EmsEvent]:
        """The plant's SoC after the sample stamped ``ns``."""
        if not 0.0 <= soc <= 1.0:
            return [Rejected(f"SoC {soc} at {time_s} s outside [0, 1]")]
        self.soc_after[ns] = soc
        return self._progress()

    def _progress(self) -> list[EmsEvent]:
        out: list[EmsEvent] = []
        s = self.schedule
        while self.pending:
            ns, t, v, a, th, dist, split = self.pending[0]
            if not split:  # rejected when it came (``_hold``): a sample of the history only
                self.pending.popleft()
                self.held -= 1
                if self.first_ns is None:
                    self.first_ns = ns
                k = s.grid.nearest_sample(s.drive_time(ns, self.first_ns))
                if self.history is not None:
                    with contextlib.suppress(ValueError):  # one the history cannot hold
                        self.history.append(k, v, a, th)
                continue
            if self.needs_preview and self.preview is None:
                break  # wait for the route preview
            if self.first_ns is None:
                self.first_ns = ns
            k = s.grid.nearest_sample(s.drive_time(ns, self.first_ns))
            if self.prev_ns is not None and self.prev_ns not in self.soc_after:
                break  # wait for the plant's SoC after the previous sample
            j = s.update_index(k) if self.predictive else None
            soc = self.ems.soc_initial if self.prev_ns is None else self.soc_after[self.prev_ns]
            if j is not None and self.history is not None and not self.history.ready():
                # no window, so no prediction will come: β̂ kept (the offline run's update)
                out.append(BetaUpdated(j, soc, self.ems.no_history(), False, 0, 0.0))
                self.passed, self.late, self.plan_k, j = j, None, None, None
            if j is not None and j not in self.predictions:
                if self.wait_for_prediction:
                    break  # wait for the prediction of this update
                self.late, j = (j, soc, dist), None  # split now, update when the prediction comes
                self.passed = self.late[0]
                self.plan_k = None  # the previous update's plan is not re-solved in this one
            if j is not None:
                predicted, valid, tries = self.predictions.pop(j)
                self.passed, self.late = j, None
                out.append(self._update(j, soc, dist, predicted, valid, tries))
            elif self.plan_k is not None and self.ems.replan_due(k - self.plan_k):
                self.ems.replan(soc, k - self.plan_k, dist)
            self.pending.popleft()
            try:
                if self.history is not None:  # simulated: the history node holds it
                    self.history.append(k, v, a, th)
                out.append(self._split(ns, v, a, th, soc, dist))
            except ValueError as exc:
                out.append(Rejected(f"demand at {t} s: {exc}"))
                continue
            self.prev_ns = ns
            for old in [b for b in self.soc_after if b < ns]:
                del self.soc_after[old]
        return out

    def _update(
        self,
        j: int,
        soc: float,
        dist: float,
        predicted: DriveCycle,
        valid: bool,
        tries: int,
        late: bool = False,
    ) -> BetaUpdated:
        """β̂ of update j from the SoC before its sample (``dist``: its distance travelled)."""
        t0 = time.perf_counter()
        if self.preview is not None and self.needs_preview:
            speed = predicted.speed
            up = self.ems.plan(soc, speed, valid, self.preview, dist, "the predicted speed")
            self.plan_k = self.schedule.update_sample(j)
        else:
            up = self.ems.update(soc, predicted, valid)
        return BetaUpdated(j, soc, up, valid, tries, time.perf_counter() - t0, late=late)

    def _split(self, ns: int, v: float, a: float, th: float, soc: float, distance: float) -> Split:
        demand = demand_of_sample(self.ems.pt, v, a, th)
        h = 0.0 if self.prev_ns is None else altitude_step(self.altitude, v, th, self.ems.dt)
        lowest = min(self.lowest, h)
        r, beta = self.ems.split(
            demand, soc, v, h - lowest, distance if self.needs_preview else None
        )
        self.altitude, self.lowest = h, lowest
        split = TorqueSplit(
            ns,
            scalar("gear", demand.gear),
            scalar("engine_speed", r.engine_speed),
            scalar("motor_speed", r.motor_speed),
            scalar("engine_torque", r.engine_torque),
            scalar("motor_torque", r.motor_torque),
        )
        return Split(split, bool(np.asarray(r.feasible).reshape(-1)[0]), beta)
