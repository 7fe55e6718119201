"""The run of an onboard update law over a cycle, shared by the predictive family and aecms.

Every H s (``UpdateSchedule``) the strategy's β̂ source (a prediction, an ensemble of them, the
true future, or nothing for aecms) gives β̂ through ``OnboardEms``; every sample gets β from
``OnboardEms.beta_for`` (the SoC feedback around β̂, or the horizon's β for
``predictive-paper``) and is split by ``ecms.split_sample``, the calls the node graph makes, in
the order of ``core.onboard``. With feedback the run is per sample by definition (β depends on
the SoC of the sample); ``predictive-paper`` keeps β fixed within a horizon and its segments are
vectorised (``ems.simulate_fixed_beta``, the same choices) unless ``problem.per_sample``.

Every update is logged (``BetaLogEntry``): β̂, the β applied to the update sample, the
prediction's validity, the reason, and with the oracle diagnostic the β̂ of the same solve on
the true next H s from the same SoC.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from hev_ecms_ros.core.cycles import DriveCycle, travelled_distance
from hev_ecms_ros.core.ems import kernels
from hev_ecms_ros.core.ems.beta import NOTE_NO_HISTORY, BetaUpdate, beta_from_demands
from hev_ecms_ros.core.ems.candidates import Candidates, battery_flags, build_candidates
from hev_ecms_ros.core.ems.ecms import check_run, simulate_fixed_beta
from hev_ecms_ros.core.ems.feedback import height_above_lowest, relative_altitude
from hev_ecms_ros.core.onboard import OnboardEms, OnboardHistory, OnboardPredictor
from hev_ecms_ros.core.onboard.ems import UPDATE_LAWS
from hev_ecms_ros.core.onboard.schedule import UpdateSchedule
from hev_ecms_ros.core.strategies.base import BetaLogEntry, Problem, Strategy, StrategyRun
from hev_ecms_ros.core.types import FloatArray


@dataclass(frozen=True)
class UpdateContext:
    """What a β̂ source sees at update j (sample k0; the horizon ends before k1)."""

    problem: Problem
    j: int
    k0: int
    k1: int
    soc: float  # SoC before sample k0
    history: OnboardHistory
    ems: OnboardEms
    schedule: UpdateSchedule
    predictor: OnboardPredictor  # the problem's predictor (``CyclePredictor()`` by default)
    table: kernels.StaticTable | None = None  # the cycle's static table (compiled path)

    def true_future_tables(self) -> list[kernels.StaticTable] | None:
        """The static table of :func:`true_future` (rows of the cycle's), None without one."""
        if self.table is None:
            return None
        k1 = min(self.k0 + self.schedule.steps, self.problem.cycle.n_samples)
        return [self.table.rows(self.k0, k1)]


@dataclass(frozen=True)
class Outcome:
    """What a β̂ source did at an update (``ems`` already holds the new β̂)."""

    update: BetaUpdate | None  # None: no β̂ this time (the previous one is kept)
    valid: bool
    reason: str
    prediction: DriveCycle | None = None
    history: DriveCycle | None = None
    members: int = 1
    beta_hat_oracle: float | None = None  # a source that solved on the true future says so


Source = Callable[[UpdateContext], Outcome]


class OnboardStrategy(Strategy):
    """A strategy that is an onboard update law (``law``, one of ``ONBOARD_STRATEGIES``) with β̂
    from :meth:`beta_hat_source` every H s."""

    law: ClassVar[str] = "predictive"
    # β̂ from a prediction of the history window (the Markov chain): an update waits until the
    # prior + observed samples fill a window. A source on the true future or on nothing reads
    # no history and updates from t = 0 at any H.
    reads_history: ClassVar[bool] = True

    def __init_subclass__(cls, **kwargs: object) -> None:
        # whether the strategy plans over a route preview is its law's (one fact: the ecms
        # node's step waits for the preview of the same law; evaluate.csv's uses_preview)
        super().__init_subclass__(**kwargs)
        cls.uses_preview = UPDATE_LAWS[cls.law].preview

    def beta_hat_source(self) -> Source | None:
        """Where β̂ comes from at an update (None: no updates, one segment)."""
        return predicted_update

    def run(self, problem: Problem) -> StrategyRun:
        return run_onboard(problem, self.law, self.beta_hat_source(), self.reads_history)


def true_future(problem: Problem, k0: int, steps: int) -> Candidates:
    """The true demand of samples [k0, k0 + steps) (fewer at the end of the cycle)."""
    d = problem.demand
    k1 = min(k0 + steps, problem.cycle.n_samples)
    return Candidates(d.shaft_speed[k0:k1], d.shaft_torque[k0:k1], np.empty((k1 - k0, 0)))


def oracle_update(ctx: UpdateContext) -> BetaUpdate:
    """β̂ of the onboard solve on the true next H s from the SoC now (γ = 0: β̂ itself)."""
    p = ctx.problem
    return beta_from_demands(
        p.powertrain,
        [true_future(p, ctx.k0, ctx.schedule.steps)],
        p.cycle.dt,
        ctx.soc,
        p.soc_initial,
        0.0,
        ctx.ems.beta_hat,
        params=p.params.ecms,
        target=p.params.predictive.beta_hat_target,
        tables=ctx.true_future_tables(),
    )


def run_onboard(
    problem: Problem, strategy: str, source: Source | None, reads_history: bool = True
) -> StrategyRun:
    """Run ``strategy`` (one of ``onboard.ONBOARD_STRATEGIES``) with β̂ from ``source`` every
    H s (``source`` None: no updates, one segment, as aecms). A source that ``reads_history``
    (the history window) is called only once prior + observed samples fill a window
    (``OnboardHistory.ready``); until then the update keeps the previous β̂ and says so."""
    pt, p, c, d = problem.powertrain, problem.params, problem.cycle, problem.demand
    dt, n, s0 = c.dt, c.n_samples, problem.soc_initial
    ems = OnboardEms(pt, p, s0, dt, strategy)
    pk = kernels.packed(pt)
    flags = battery_flags(pt)
    # compiled path: the cycle's static table once, for every segment and every solve on the
    # true future (its rows); numpy path: the candidates, split sample by sample
    table = (
        None
        if pk is None
        else kernels.static_grid(pk, d.shaft_speed, d.shaft_torque, p.ecms.n_candidates)
    )
    cands = (
        build_candidates(pt, d.shaft_speed, d.shaft_torque, p.ecms.n_candidates)
        if table is None
        else None
    )
    schedule = problem.schedule
    if source is not None and schedule is None:
        raise ValueError(f"{strategy}: the problem has no update schedule")
    history = (
        None
        if schedule is None
        else OnboardHistory(schedule, p.predictive.history_factor, problem.prior)
    )
    segments = [(0, 0, n)] if schedule is None or source is None else schedule.segments(n)
    diagnose = problem.oracle_diagnostic
    if diagnose is None:
        diagnose = p.predictive.oracle_diagnostic
    predictor = None
    if source is not None and schedule is not None:
        from hev_ecms_ros.core.cycle_predictor import CyclePredictor

        # the default predictor checks candidates against the road load of the vehicle being
        # run (its body), not the configured vehicle's read again from config/
        body = getattr(getattr(pt, "params", None), "body", None)
        predictor = OnboardPredictor(
            problem.predictor or CyclePredictor(body=body), schedule.horizon_s, schedule.base_seed
        )
    mt, soc, beta = np.empty(n), np.empty(n + 1), np.empty(n)
    soc[0] = s0
    log: list[BetaLogEntry] = []
    speed, accel = c.speed, c.accel
    # the altitude the vehicle measured above the lowest point so far (the terrain reference
    # reads it; the others' reference is constant)
    altitude = (
        height_above_lowest(relative_altitude(speed, c.slope, dt))
        if ems.update_law.terrain
        else np.zeros(n)
    )
    # the distance travelled (a planned reference reads it)
    distance = travelled_distance(speed, dt) if ems.update_law.preview else None
    for j, k0, k1 in segments:
        soc_k = float(soc[k0])
        if source is None:
            out = Outcome(None, True, f"fixed beta_hat {ems.beta_hat:g} (no prediction)")
        else:
            assert schedule is not None and history is not None and predictor is not None
            ctx = UpdateContext(problem, j, k0, k1, soc_k, history, ems, schedule, predictor, table)
            if history.ready() or not reads_history:
                out = source(ctx)
            else:
                out = Outcome(None, False, NOTE_NO_HISTORY)
        oracle = float("nan") if out.beta_hat_oracle is None else out.beta_hat_oracle
        if diagnose and source is not None and out.beta_hat_oracle is None:
            oracle = float(oracle_update(ctx).beta_hat)
        # within an update that planned, the plan solved again from the measured SoC every
        # lookahead.replan_s (OnboardEms.replan): the segment split at those samples
        stops = (
            [k for k in range(k0 + 1, k1) if ems.replan_due(k - k0)]
            if out.update is not None and ems.update_law.preview
            else []
        )
        for a, b in itertools.pairwise([k0, *stops, k1]):
            soc_a = float(soc[a])
            if a > k0:
                assert distance is not None
                ems.replan(soc_a, a - k0, float(distance[a]))
            if pk is not None and table is not None:
                # compiled: the segment over the cycle's table, sample by sample (the definition, so
                # per_sample changes nothing here), β per sample from the feedback law or fixed
                mt[a:b], soc[a : b + 1], beta[a:b] = _table_segment(
                    pk,
                    table.rows(a, b),
                    ems,
                    soc_a,
                    speed[a:b],
                    altitude[a:b],
                    None if distance is None else distance[a:b],
                    dt,
                    p.ecms.cost,
                    flags,
                )
            elif ems.law is None and not problem.per_sample:
                assert cands is not None
                seg = cands.rows(a, b)
                run = simulate_fixed_beta(
                    pt, seg, soc_a, ems.beta, dt=dt, candidates=seg, cost=p.ecms.cost
                )
                mt[a:b] = run.motor_torque
                soc[a + 1 : b + 1] = run.soc[1:]
                beta[a:b] = ems.beta
            else:
                assert cands is not None
                for k in range(a, b):
                    mt[k], soc[k + 1], beta[k] = ems.split_row(
                        cands.rows(k, k + 1),
                        float(soc[k]),
                        float(speed[k]),
                        float(altitude[k]),
                        None if distance is None else float(distance[k]),
                    )
        log.append(
            BetaLogEntry(
                float(c.time[k0]),
                soc_k,
                float(out.update.beta_hat) if out.update is not None else float("nan"),
                float(beta[k0]) if k1 > k0 else ems.beta,
                out.valid,
                out.reason,
                out.prediction if problem.keep_predictions else None,
                out.history if problem.keep_predictions else None,
                oracle,
                out.members,
            )
        )
        if history is not None:
            history.extend(k0, speed[k0:k1], accel[k0:k1], c.slope[k0:k1])
    return StrategyRun(mt, soc, beta, log)


def _table_segment(
    pk: kernels.Packed,
    table: kernels.StaticTable,
    ems: OnboardEms,
    soc0: float,
    speed: FloatArray,
    altitude: FloatArray,
    distance: FloatArray | None,
    dt: float,
    cost: str,
    flags: int,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The samples of ``table`` split as ``OnboardEms.split_row`` splits them one by one (β
    from ``ems.beta_for``, the SoC carried), in one compiled call: (motor torque, SoC from
    ``soc0`` on (n + 1), β). ``ems.beta`` is left at the last sample's β."""
    check_run(soc0, dt)
    law = ems.law
    if law is None:  # β fixed within the horizon
        idx, soc, _, betas = kernels.run_table(
            pk, table, soc0, np.full(table.size, ems.beta), dt, cost, flags
        )
    else:
        fb = kernels.FeedbackGains(law.kp, law.kinetic_soc_per_v2, law.beta_min, law.beta_max)
        target = ems.reference_over(altitude, distance)  # x_ref per sample (the SoC reference)
        idx, soc, _, betas = kernels.run_table(
            pk, table, soc0, None, dt, cost, flags, (ems.beta_hat, fb, speed, target)
        )
    if betas.size:
        ems.beta = float(betas[-1])
    return table.motor_torque[np.arange(table.size), idx], soc, betas


def predicted_update(ctx: UpdateContext) -> Outcome:
    """β̂ from the Markov prediction of the history window (``predictive``,
    ``predictive-paper``)."""
    window = ctx.history.window(ctx.k0)
    forecast = ctx.predictor.forecast(window, ctx.j).prediction
    up = ctx.ems.update(ctx.soc, forecast.cycle, bool(forecast.valid))
    return Outcome(up, bool(forecast.valid), up.reason, forecast.cycle, window)
