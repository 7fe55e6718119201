"""``aecms``: the fair rival of ``predictive``: the same SoC feedback law with the same gains
around a fixed β₀ (``aecms.beta0``), without prediction."""

from __future__ import annotations

from hev_ecms_ros.core.strategies.onboard_run import OnboardStrategy, Source


class AecmsStrategy(OnboardStrategy):
    """β(t) = β₀ + k_p (SoC_ref(t) − SoC(t)), clipped to ``ecms.beta_limits``."""

    name = "aecms"
    law = "aecms"
    description = "the same SoC feedback around a fixed beta0, no prediction"
    reads_history = False

    def beta_hat_source(self) -> Source | None:
        return None


class AecmsTerrainStrategy(OnboardStrategy):
    """``aecms`` whose SoC reference leaves room for the potential energy gained since the
    start of the trip (``feedback.TerrainReference``, from the altitude the vehicle measures):
    β(t) = β₀ + k_p (x_ref(h(t)) − c·v(t)² − SoC(t)), clipped to ``ecms.beta_limits``."""

    name = "aecms-terrain"
    law = "aecms-terrain"
    description = "aecms with a terrain-aware SoC reference (potential energy), no prediction"
    reads_history = False

    def beta_hat_source(self) -> Source | None:
        return None
