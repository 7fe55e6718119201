"""``predictive-paper``: eq. 25 as printed, β = β̂_{k+1} + γ (x_1 − x_k), fixed within the
horizon (paper section 4.2; γ = ``predictive.gamma``).

β̂ is the charge-sustaining β on the predicted next H s from the SoC at the update. Between
updates β is fixed, so the segments are vectorised (``ems.simulate_fixed_beta``: the same
choices as the per-sample split) unless ``problem.per_sample``.
"""

from __future__ import annotations

from hev_ecms_ros.core.strategies.onboard_run import OnboardStrategy


class PredictivePaperStrategy(OnboardStrategy):
    """β updated every H s from a forecast of the next H s (eq. 25), fixed in between."""

    name = "predictive-paper"
    law = "predictive-paper"
    uses_horizon = True
    description = "eq. 25 as printed: beta = beta_hat + gamma (x1 - xk), fixed in the horizon"
