"""``lookahead`` and ``lookahead-oracle``: the SoC feedback around a look-ahead plan over the
route preview (``ems.lookahead``), re-planned at every update.

At update j (every H s) the plan is solved on the next H s of speed, placed on the route
preview from the distance travelled so far: ``lookahead`` on the Markov prediction of the
history window (what the vehicle can know), ``lookahead-oracle`` on the TRUE next H s (a
diagnostic bound on what any speed predictor could give this plan; it uses the future). The
plan's SoC along distance becomes the feedback's reference and its costate β̂; in between,
β(t) = β̂_j + k_p (x_plan(s(t)) − SoC(t)) with the gain of every other feedback strategy
(``feedback.kp``; ``lookahead.kp`` where set) and no kinetic term (the plan's SoC already
holds the braking energy of the speed it was planned on; its end condition,
``ems.lookahead.end_condition``, leaves room for the terrain ahead and, with
``lookahead.end_kinetic``, for the stop from its end speed); with ``lookahead.costate:
along_plan`` the plan's costate along it in place of β̂_j. With ``lookahead.replan_s`` > 0 the
plan is also solved again every replan_s s within the update, from the measured SoC on the
rest of the update's speed (``OnboardEms.replan``; 0, the default, measured in config). Both
need ``Problem.preview``.
"""

from __future__ import annotations

from hev_ecms_ros.core.cycles import travelled_distance
from hev_ecms_ros.core.strategies.onboard_run import OnboardStrategy, Outcome, Source, UpdateContext
from hev_ecms_ros.core.types import FloatArray


def _plan(ctx: UpdateContext, speed: FloatArray, valid: bool, what: str) -> Outcome:
    p = ctx.problem
    if p.preview is None:
        raise ValueError(
            f"{ctx.ems.strategy}: no route preview (a cycle's own road, or --route FILE)"
        )
    # the distance at the update sample: the demand sample's distance in the graph
    distance0 = float(travelled_distance(p.cycle.speed[: ctx.k0 + 1], p.cycle.dt)[-1])
    up = ctx.ems.plan(ctx.soc, speed, valid, p.preview, distance0, what)
    return Outcome(up, valid, up.reason)


def predicted_plan(ctx: UpdateContext) -> Outcome:
    window = ctx.history.window(ctx.k0)
    forecast = ctx.predictor.forecast(window, ctx.j).prediction
    out = _plan(ctx, forecast.cycle.speed, bool(forecast.valid), "the predicted speed")
    return Outcome(out.update, out.valid, out.reason, forecast.cycle, window)


def true_future_plan(ctx: UpdateContext) -> Outcome:
    c = ctx.problem.cycle
    k1 = min(ctx.k0 + ctx.schedule.steps, c.n_samples)
    if ctx.problem.params.lookahead.extend_to_end and c.n_samples - k1 < ctx.schedule.steps:
        # lookahead.extend_to_end: the trip ends within one update period past the horizon,
        # so this plan runs to the end (a later, shorter update re-plans the last samples)
        k1 = c.n_samples
    if k1 - ctx.k0 < 2:
        return Outcome(None, True, "fewer than 2 samples ahead: previous plan kept")
    return _plan(ctx, c.speed[ctx.k0 : k1], True, "the TRUE future speed")


class LookaheadStrategy(OnboardStrategy):
    """The feedback around a look-ahead plan on the Markov-predicted speed and the preview."""

    name = "lookahead"
    law = "lookahead"
    uses_horizon = True
    description = "look-ahead DP plan on the predicted speed and the route preview + feedback"

    def beta_hat_source(self) -> Source | None:
        return predicted_plan


class LookaheadOracleStrategy(OnboardStrategy):
    """The same plan on the TRUE next H s (diagnostic bound: it uses the future)."""

    name = "lookahead-oracle"
    law = "lookahead"
    uses_horizon = True
    description = "diagnostic bound: the look-ahead plan on the TRUE next H s + the same feedback"
    reads_history = False  # the true future: updates from t = 0 at any H

    def beta_hat_source(self) -> Source | None:
        return true_future_plan
