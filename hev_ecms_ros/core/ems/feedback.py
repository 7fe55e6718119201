"""Continuous SoC feedback on β: the per-sample law of ``predictive``, ``oracle``,
``predictive-ensemble`` and ``aecms`` (config/ecms.yaml ``feedback``).

    β(t) = β̂_j + k_p (SoC_ref(t) − SoC(t)),   clipped to ``ecms.beta_limits``
    SoC_ref(t) = x_1 − η · ½ m v(t)² / (V_oc(x_1) · Q · 3600)

β̂_j is the base of horizon j (from a prediction, the true future, or a fixed β₀ for A-ECMS),
x_1 the run's initial SoC (the charge-sustaining target; no knowledge of the trip's end), v(t)
the vehicle speed of the sample. The second term of SoC_ref leaves room to regenerate the
kinetic energy the vehicle has now: a moving vehicle is allowed to sit η·E_kin below the target
because braking will bring it back. η = ``feedback.kinetic_recovery``; m is the vehicle mass of
config/vehicle.yaml, V_oc(x_1) and Q the pack's. k_p is in β per unit SoC.

:func:`feedback_beta` is the whole per-sample computation (a small pure function, what the
offline run and the ecms node call for every sample).
"""

from __future__ import annotations

from dataclasses import dataclass

from hev_ecms_ros.core.ems.params import FeedbackParams
from hev_ecms_ros.core.powertrain.interface import PowertrainLike


def feedback_beta(
    beta_hat: float,
    soc: float,
    speed: float,
    soc_target: float,
    kp: float,
    kinetic_soc_per_v2: float,
    beta_min: float,
    beta_max: float,
) -> float:
    """β for one sample: β̂ + k_p (SoC_ref − SoC), SoC_ref = target − c·v², clipped.

    ``kinetic_soc_per_v2`` is c = η·½ m / (V_oc Q 3600) in SoC per (m/s)².
    """
    soc_ref = soc_target - kinetic_soc_per_v2 * speed * speed
    beta = beta_hat + kp * (soc_ref - soc)
    return min(max(beta, beta_min), beta_max)


def kinetic_soc_per_v2(pt: PowertrainLike, recovery: float, soc_target: float) -> float:
    """c = η·½ m / (V_oc(x_1)·Q·3600): SoC per (m/s)² of speed the reference leaves free.

    0 when η = 0; otherwise the powertrain must expose ``params.body.mass`` and the battery
    (``params.battery``: capacity and V_oc table), as ``Powertrain`` does.
    """
    if recovery == 0.0:
        return 0.0
    from hev_ecms_ros.core.powertrain import battery

    params = getattr(pt, "params", None)
    body = getattr(params, "body", None)
    pack = getattr(params, "battery", None)
    if body is None or pack is None:
        raise ValueError(
            "feedback.kinetic_recovery > 0 needs the vehicle mass and the battery of the "
            "powertrain (params.body, params.battery)"
        )
    voc = float(battery.open_circuit_voltage(pack, soc_target))
    return float(recovery * 0.5 * body.mass / (voc * pack.capacity_ah * 3600.0))


@dataclass(frozen=True)
class FeedbackLaw:
    """:func:`feedback_beta` with the gains and the run's constants bound."""

    soc_target: float
    kp: float
    kinetic_soc_per_v2: float
    beta_min: float
    beta_max: float

    @classmethod
    def build(
        cls,
        pt: PowertrainLike,
        params: FeedbackParams,
        soc_target: float,
        limits: tuple[float, float],
    ) -> FeedbackLaw:
        c = kinetic_soc_per_v2(pt, params.kinetic_recovery, soc_target)
        return cls(float(soc_target), params.kp, c, float(limits[0]), float(limits[1]))

    def beta(self, beta_hat: float, soc: float, speed: float) -> float:
        return feedback_beta(
            beta_hat,
            soc,
            speed,
            self.soc_target,
            self.kp,
            self.kinetic_soc_per_v2,
            self.beta_min,
            self.beta_max,
        )

    def soc_reference(self, speed: float) -> float:
        return self.soc_target - self.kinetic_soc_per_v2 * speed * speed
