"""Parameters of the energy management (config/ecms.yaml): ECMS, predictive update, SoC
feedback, A-ECMS, DP.

``load_ecms_params()`` validates the file with the shared validators of ``core.config``: unknown
or missing keys and out-of-range values are rejected with a message naming ``section.key``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hev_ecms_ros.core.config import (
    check_bool,
    check_choice,
    check_int,
    check_keys,
    check_mapping,
    check_pair,
    check_range,
    load_yaml,
)

COSTS = ("electrochemical", "terminal")  # what the Hamiltonian prices (candidates.py)
KERNELS = ("numba", "numpy")  # implementation of the hot paths (kernels.py)
PRICE_SHORTFALL = ("avoidable", "every")  # where DP prices a shortfall (dp.stage_prices)


@dataclass(frozen=True)
class EcmsParams:
    cost: str  # "electrochemical" (V_oc·I) | "terminal" (P_b)
    n_candidates: int
    beta_initial: float
    beta_bracket: tuple[float, float]
    beta_limits: tuple[float, float]
    bracket_expansions: int
    soc_tolerance: float
    beta_xtol: float
    beta_max_iter: int
    kernels: str = "numba"  # "numba" (compiled kernels) | "numpy" (the reference)


@dataclass(frozen=True)
class PredictiveParams:
    gamma: float
    invalid_prediction: str  # "use" | "keep"
    history_factor: float
    prior: str  # "database" | "none"
    base_seed: int
    beta_hat_target: str  # "current" | "initial"
    ensemble_size: int  # predictive-ensemble: valid predicted candidates per update
    oracle_diagnostic: bool  # log the oracle β̂ (true next H s) at every update


@dataclass(frozen=True)
class FeedbackParams:
    """β(t) = β̂ + kp (SoC_ref(t) − SoC(t)), SoC_ref = x_1 − η·½ m v² / (V_oc Q 3600)."""

    kp: float  # β per unit SoC
    kinetic_recovery: float  # η: share of the kinetic energy expected back in the battery
    # the steady descent at which the terrain reference takes the powertrain's recoverable
    # share of potential energy (``feedback.recoverable_share``)
    terrain_speed: float = 50.0 / 3.6  # m/s
    terrain_grade: float = 0.05  # −tan θ of the descent
    # s of discharge at the pack's current limit the terrain reference keeps above the
    # window's bottom (``feedback.terrain_reserve_soc``)
    terrain_reserve: float = 0.0
    # m/s², the constant deceleration of the reference stop of the stop recovery E_rec(v)
    # (``feedback.stop_recovery``, ``feedback.stop_reference_decel``)
    stop_decel: float = 0.534


@dataclass(frozen=True)
class AecmsParams:
    beta0: float


@dataclass(frozen=True)
class DpParams:
    soc_min: float
    soc_max: float
    soc_step: float
    n_candidates: int
    terminal: str  # "penalty" | "hard"
    penalty_j_per_soc: float
    shortfall_j_per_j: float  # J per joule of shaft work the engine delivers beyond full load
    # where that price applies: "avoidable" (the samples where some grid SoC has a feasible
    # split, dp.stage_prices) or "every" (every shortfall sample)
    price_shortfall: str


@dataclass(frozen=True)
class LookaheadParams:
    soc_step: float  # SoC grid step of the look-ahead DP (fraction)
    # the plan keeps aecms-terrain's reserve above the window's bottom (feedback.terrain_reserve)
    keep_reserve: bool
    # a plan that reaches the route's end holds that reserve only up to its last sample where
    # the engine alone cannot meet the demand (ems.lookahead.reserve_needed_until)
    release_reserve_at_end: bool
    # motor-torque grid of the plan's DP: a subset of the ECMS's (n - 1 divides ecms n - 1)
    n_candidates: int
    # the SoC tracked before a ceiling contact of the plan (ems.lookahead.tracked_before_ceiling):
    # "none" (the plan), "thrown_away" (less what the contact throws away), "no_rise"
    ceiling_spare: str
    # s between re-plans from the measured SoC within an update (0: none, the update's plan
    # tracked to the next update; OnboardEms.replan)
    replan_s: float
    # the plan's end condition also leaves room for the stop recovery E_rec of the speed at the
    # horizon's end (``ems.lookahead.end_condition``)
    end_kinetic: bool = False
    # s between re-plans within an update whose plan reaches the route's end (0: replan_s
    # there too; ems.lookahead.reaches_route_end, OnboardEms.replan_due)
    replan_final_s: float = 0.0
    # the last full update's plan extended to the trip's end when that end lies less than one
    # update period past its horizon (lookahead-oracle: the true speed to the end)
    extend_to_end: bool = False
    # the β̂ the feedback adds k_p (x_plan − SoC) to: "update", the plan's costate at the SoC of
    # its update for the whole plan; "along_plan", the plan's costate at each of its samples at
    # the planned SoC, read along distance as x_plan is (ems.lookahead.plan_lookahead)
    costate: str = "update"
    # the feedback's gain around the plan (β per unit SoC); None: feedback.kp (tracking_gain)
    kp: float | None = None


@dataclass(frozen=True)
class EnergyManagementParams:
    ecms: EcmsParams
    predictive: PredictiveParams
    feedback: FeedbackParams
    aecms: AecmsParams
    dp: DpParams
    lookahead: LookaheadParams


def parse_ecms_params(data: dict[str, Any]) -> EnergyManagementParams:
    """Validate a mapping shaped like config/ecms.yaml."""
    names = ("ecms", "predictive", "feedback", "aecms", "dp", "lookahead")
    check_keys("ecms.yaml", data, set(names))
    e, p, f, a, d, la = (check_mapping(name, data[name]) for name in names)
    check_keys(
        "ecms",
        e,
        {
            "cost",
            "n_candidates",
            "beta_initial",
            "beta_bracket",
            "beta_limits",
            "bracket_expansions",
            "soc_tolerance",
            "beta_xtol",
            "beta_max_iter",
            "kernels",
        },
    )
    ecms = EcmsParams(
        cost=check_choice("ecms", "cost", e["cost"], COSTS),
        n_candidates=check_int("ecms", "n_candidates", e["n_candidates"], 3, 1001),
        beta_initial=check_range("ecms", "beta_initial", e["beta_initial"], 0.0, 100.0),
        beta_bracket=check_pair("ecms", "beta_bracket", e["beta_bracket"], 0.0),
        beta_limits=check_pair("ecms", "beta_limits", e["beta_limits"], 0.0),
        bracket_expansions=check_int("ecms", "bracket_expansions", e["bracket_expansions"], 0, 50),
        soc_tolerance=check_range(
            "ecms", "soc_tolerance", e["soc_tolerance"], 0.0, 0.1, lo_open=True
        ),
        beta_xtol=check_range("ecms", "beta_xtol", e["beta_xtol"], 0.0, 1.0, lo_open=True),
        beta_max_iter=check_int("ecms", "beta_max_iter", e["beta_max_iter"], 1, 1000),
        kernels=check_choice("ecms", "kernels", e["kernels"], KERNELS),
    )
    check_keys(
        "predictive",
        p,
        {
            "gamma",
            "invalid_prediction",
            "history_factor",
            "prior",
            "base_seed",
            "beta_hat_target",
            "ensemble_size",
            "oracle_diagnostic",
        },
    )
    predictive = PredictiveParams(
        gamma=check_range("predictive", "gamma", p["gamma"], -1e4, 1e4),
        invalid_prediction=check_choice(
            "predictive", "invalid_prediction", p["invalid_prediction"], ("use", "keep")
        ),
        history_factor=check_range(
            "predictive", "history_factor", p["history_factor"], 0.0, 100.0, lo_open=True
        ),
        prior=check_choice("predictive", "prior", p["prior"], ("database", "none")),
        base_seed=check_int("predictive", "base_seed", p["base_seed"], 0, 2**31 - 1),
        beta_hat_target=check_choice(
            "predictive", "beta_hat_target", p["beta_hat_target"], ("current", "initial")
        ),
        ensemble_size=check_int("predictive", "ensemble_size", p["ensemble_size"], 1, 256),
        oracle_diagnostic=check_bool("predictive", "oracle_diagnostic", p["oracle_diagnostic"]),
    )
    check_keys(
        "feedback",
        f,
        {
            "kp",
            "kinetic_recovery",
            "terrain_reference_speed_kmh",
            "terrain_reference_grade",
            "terrain_reserve_s",
            "stop_reference_decel",
        },
    )
    feedback = FeedbackParams(
        kp=check_range("feedback", "kp", f["kp"], 0.0, 1e4),
        kinetic_recovery=check_range(
            "feedback", "kinetic_recovery", f["kinetic_recovery"], 0.0, 1.0
        ),
        terrain_speed=check_range(
            "feedback", "terrain_reference_speed_kmh", f["terrain_reference_speed_kmh"], 1.0, 200.0
        )
        / 3.6,
        terrain_grade=check_range(
            "feedback", "terrain_reference_grade", f["terrain_reference_grade"], 0.005, 0.3
        ),
        terrain_reserve=check_range(
            "feedback", "terrain_reserve_s", f["terrain_reserve_s"], 0.0, 3600.0
        ),
        stop_decel=check_range(
            "feedback", "stop_reference_decel", f["stop_reference_decel"], 0.0, 10.0, lo_open=True
        ),
    )
    check_keys("aecms", a, {"beta0"})
    aecms = AecmsParams(beta0=check_range("aecms", "beta0", a["beta0"], 0.0, 100.0))
    if not ecms.beta_limits[0] <= aecms.beta0 <= ecms.beta_limits[1]:
        raise ValueError(
            f"aecms.beta0: {aecms.beta0} lies outside ecms.beta_limits {list(ecms.beta_limits)}"
        )
    check_keys(
        "dp",
        d,
        {
            "soc_min",
            "soc_max",
            "soc_step",
            "n_candidates",
            "terminal",
            "penalty_j_per_soc",
            "shortfall_j_per_j",
            "price_shortfall",
        },
    )
    soc_min = check_range("dp", "soc_min", d["soc_min"], 0.0, 1.0)
    soc_max = check_range("dp", "soc_max", d["soc_max"], 0.0, 1.0)
    if not soc_min < soc_max:
        raise ValueError(f"dp.soc_min must be < dp.soc_max, got {soc_min} and {soc_max}")
    soc_step = check_range("dp", "soc_step", d["soc_step"], 0.0, soc_max - soc_min, lo_open=True)
    n_dp = check_int("dp", "n_candidates", d["n_candidates"], 3, 4001)
    if (n_dp - 1) % (ecms.n_candidates - 1):
        raise ValueError(
            f"dp.n_candidates: {n_dp} torques on the motor limits do not contain the ECMS's "
            f"{ecms.n_candidates} (need n_dp - 1 a multiple of ecms.n_candidates - 1, e.g. "
            f"{ecms.n_candidates}): DP must search at least the ECMS's candidates to bound it"
        )
    dp = DpParams(
        soc_min=soc_min,
        soc_max=soc_max,
        soc_step=soc_step,
        n_candidates=n_dp,
        terminal=check_choice("dp", "terminal", d["terminal"], ("penalty", "hard")),
        penalty_j_per_soc=check_range(
            "dp", "penalty_j_per_soc", d["penalty_j_per_soc"], 0.0, lo_open=True
        ),
        shortfall_j_per_j=check_range(
            "dp", "shortfall_j_per_j", d["shortfall_j_per_j"], 0.0, lo_open=True
        ),
        price_shortfall=check_choice(
            "dp", "price_shortfall", d["price_shortfall"], PRICE_SHORTFALL
        ),
    )
    check_keys(
        "lookahead",
        la,
        {
            "soc_step",
            "keep_reserve",
            "release_reserve_at_end",
            "n_candidates",
            "ceiling_spare",
            "replan_s",
            "end_kinetic",
            "replan_final_s",
            "extend_to_end",
            "costate",
            "kp",
        },
    )
    for key in ("keep_reserve", "release_reserve_at_end", "end_kinetic", "extend_to_end"):
        if not isinstance(la[key], bool):
            raise ValueError(f"lookahead.{key}: must be true or false, got {la[key]!r}")
    lookahead = LookaheadParams(
        soc_step=check_range(
            "lookahead", "soc_step", la["soc_step"], 0.0, (soc_max - soc_min) / 2, lo_open=True
        ),
        keep_reserve=la["keep_reserve"],
        release_reserve_at_end=la["release_reserve_at_end"],
        n_candidates=check_int("lookahead", "n_candidates", la["n_candidates"], 3, 4001),
        ceiling_spare=check_choice(
            "lookahead", "ceiling_spare", la["ceiling_spare"], ("none", "thrown_away", "no_rise")
        ),
        replan_s=check_range("lookahead", "replan_s", la["replan_s"], 0.0),
        end_kinetic=la["end_kinetic"],
        replan_final_s=check_range("lookahead", "replan_final_s", la["replan_final_s"], 0.0),
        extend_to_end=la["extend_to_end"],
        costate=check_choice("lookahead", "costate", la["costate"], ("update", "along_plan")),
        kp=None if la["kp"] is None else check_range("lookahead", "kp", la["kp"], 0.0, 1e4),
    )
    gain = feedback.kp if lookahead.kp is None else lookahead.kp
    if lookahead.costate == "along_plan" and gain <= 0.0:
        raise ValueError(
            "lookahead.costate: along_plan follows the plan's costate through the feedback's "
            f"reference, which needs feedback.kp > 0 (lookahead.kp where set; got {gain})"
        )
    if (ecms.n_candidates - 1) % (lookahead.n_candidates - 1):
        raise ValueError(
            f"lookahead.n_candidates: {lookahead.n_candidates} torques on the motor limits are "
            f"not a subset of the ECMS's {ecms.n_candidates} (need ecms.n_candidates - 1 a "
            f"multiple of lookahead.n_candidates - 1, e.g. {ecms.n_candidates}): the plan decides "
            f"among what the ECMS can do"
        )
    return EnergyManagementParams(
        ecms=ecms, predictive=predictive, feedback=feedback, aecms=aecms, dp=dp, lookahead=lookahead
    )


def tracking_gain(params: EnergyManagementParams) -> float:
    """k_p of the feedback around a look-ahead plan: ``lookahead.kp``, else ``feedback.kp``."""
    kp = params.lookahead.kp
    return params.feedback.kp if kp is None else kp


def load_ecms_params(path: str | Path | None = None) -> EnergyManagementParams:
    """Load config/ecms.yaml (or ``path``)."""
    return parse_ecms_params(load_yaml(path if path is not None else "ecms"))
