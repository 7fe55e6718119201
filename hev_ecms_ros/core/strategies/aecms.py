"""``aecms``: the fair rival of ``predictive``: the same SoC feedback law with the same gains
around a fixed β₀ (``aecms.beta0``), without prediction."""

from __future__ import annotations

from hev_ecms_ros.core.strategies.onboard_run import OnboardStrategy, Source


class AecmsStrategy(OnboardStrategy):
    """β(t) = β₀ + k_p (SoC_ref(t) − SoC(t)), clipped to ``ecms.beta_limits``."""

    name = "aecms"
    law = "aecms"
    description = "the same SoC feedback around a fixed beta0, no prediction"

    def beta_hat_source(self) -> Source | None:
        return None
