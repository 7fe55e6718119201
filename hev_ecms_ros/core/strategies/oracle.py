"""``oracle``: β̂ from the TRUE next H s (same solve and feedback as ``predictive``).

A diagnostic bound on what any predictor could give the update law, never a product claim: it
uses the future. Its β̂ per update is what the other predictive strategies' oracle diagnostic
logs.
"""

from __future__ import annotations

from hev_ecms_ros.core.strategies.onboard_run import (
    OnboardStrategy,
    Outcome,
    Source,
    UpdateContext,
    true_future,
)


def _true_future_update(ctx: UpdateContext) -> Outcome:
    p = ctx.problem
    future = [true_future(p, ctx.k0, ctx.schedule.steps)]
    up = ctx.ems.update_from_demands(ctx.soc, future, tables=ctx.true_future_tables())
    return Outcome(up, True, up.reason, beta_hat_oracle=float(up.beta_hat))


class OracleStrategy(OnboardStrategy):
    """β̂ on the true next H s from the SoC at the update, plus SoC feedback (diagnostic)."""

    name = "oracle"
    uses_horizon = True
    description = "diagnostic bound: beta_hat from the TRUE next H s + the same feedback"
    reads_history = False  # the true future: updates from t = 0 at any H

    def beta_hat_source(self) -> Source | None:
        return _true_future_update
