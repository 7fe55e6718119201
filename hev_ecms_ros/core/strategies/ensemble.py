"""``predictive-ensemble``: β̂ from N valid predicted candidates (the paper's Monte Carlo
reading), the same feedback as ``predictive``.

At update j the predictor is asked N times from the same history window, member i with seed
``base_seed + j + i·ENSEMBLE_SEED_STRIDE`` (member 0 is ``predictive``'s prediction); β̂ is the
β whose *mean* terminal SoC over the valid members, each run from the SoC now, equals the
target (``ems.solve_beta_ensemble``). Invalid members are left out; if none is valid, all are
used (``invalid_prediction: use``) or β̂ is kept (``keep``), and the reason says so.
N = ``predictive.ensemble_size``.
"""

from __future__ import annotations

from hev_ecms_ros.core.cycle_predictor import Prediction
from hev_ecms_ros.core.strategies.onboard_run import (
    OnboardStrategy,
    Outcome,
    Source,
    UpdateContext,
)

ENSEMBLE_SEED_STRIDE = 100000  # > any update index: members never reuse another update's seed


def ensemble_predictions(ctx: UpdateContext, size: int) -> list[Prediction]:
    """The ``size`` predictions of update j (member 0 = the onboard forecast of update j)."""
    window = ctx.history.window(ctx.k0)
    seed = ctx.schedule.seed(ctx.j)
    h = ctx.schedule.horizon_s
    model = ctx.predictor.predictor
    return [model.predict(window, h, seed + i * ENSEMBLE_SEED_STRIDE) for i in range(size)]


def _ensemble_update(ctx: UpdateContext) -> Outcome:
    p = ctx.problem
    size = p.params.predictive.ensemble_size
    preds = ensemble_predictions(ctx, size)
    valid = [q for q in preds if q.valid]
    notes = []
    if not valid:
        if p.params.predictive.invalid_prediction == "keep":
            why = f"none of {size} predictions valid: beta_hat kept"
            return Outcome(None, False, why, members=0)
        notes.append(f"none of {size} predictions valid: all used")
        valid = preds
    elif len(valid) < size:
        notes.append(f"{len(valid)} of {size} predictions valid")
    pt = p.powertrain
    demands = [pt.demand(q.cycle.speed, q.cycle.accel, q.cycle.slope) for q in valid]
    up = ctx.ems.update_from_demands(ctx.soc, demands, notes)
    window = ctx.history.window(ctx.k0)
    return Outcome(up, bool(valid[0].valid), up.reason, valid[0].cycle, window, len(valid))


class PredictiveEnsembleStrategy(OnboardStrategy):
    """β̂ from N valid predicted cycles per update, plus SoC feedback per sample."""

    name = "predictive-ensemble"
    uses_horizon = True
    description = "beta_hat from N valid predictions (mean terminal SoC) + SoC feedback"

    def beta_hat_source(self) -> Source | None:
        return _ensemble_update
