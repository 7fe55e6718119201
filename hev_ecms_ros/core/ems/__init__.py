"""Energy management (paper section 4): ECMS, the β solve and updates, A-ECMS, DP.

``params`` (config/ecms.yaml), ``candidates`` (torque-split candidates, the cost and the choice
rule, shared by ECMS and DP), ``ecms`` (the split of a sample, eq. 24, and the runs over a
cycle), ``beta`` (charge-sustaining β, eq. 23, and the predictive update, eq. 25),
``feedback`` (the per-sample SoC feedback on β), ``dp`` (the global optimum). The names below
are the package's public API; the named strategies a run or a sweep picks are in
``core.strategies``.
"""

from hev_ecms_ros.core.ems import kernels
from hev_ecms_ros.core.ems.beta import (
    BetaSolve,
    BetaStep,
    BetaUpdate,
    beta_from_demands,
    beta_from_prediction,
    solve_beta,
    solve_beta_ensemble,
    solve_beta_opt,
)
from hev_ecms_ros.core.ems.candidates import (
    COSTS,
    Candidates,
    CandidateTable,
    build_candidates,
    choose_index,
    choose_split,
    evaluate_table,
    hamiltonian,
)
from hev_ecms_ros.core.ems.dp import DpResult, dp_table_bytes, solve_dp
from hev_ecms_ros.core.ems.ecms import (
    FixedBetaRun,
    RankedChooser,
    TableChooser,
    ecms_step,
    simulate_fixed_beta,
    simulate_per_sample,
    soc_trajectory,
    split_sample,
)
from hev_ecms_ros.core.ems.feedback import FeedbackLaw, feedback_beta, kinetic_soc_per_v2
from hev_ecms_ros.core.ems.params import (
    AecmsParams,
    DpParams,
    EcmsParams,
    EnergyManagementParams,
    FeedbackParams,
    PredictiveParams,
    load_ecms_params,
    parse_ecms_params,
)

__all__ = [
    "COSTS",
    "AecmsParams",
    "BetaSolve",
    "BetaStep",
    "BetaUpdate",
    "CandidateTable",
    "Candidates",
    "DpParams",
    "DpResult",
    "EcmsParams",
    "EnergyManagementParams",
    "FeedbackLaw",
    "FeedbackParams",
    "FixedBetaRun",
    "PredictiveParams",
    "RankedChooser",
    "TableChooser",
    "beta_from_demands",
    "beta_from_prediction",
    "build_candidates",
    "choose_index",
    "choose_split",
    "dp_table_bytes",
    "ecms_step",
    "evaluate_table",
    "feedback_beta",
    "hamiltonian",
    "kernels",
    "kinetic_soc_per_v2",
    "load_ecms_params",
    "parse_ecms_params",
    "simulate_fixed_beta",
    "simulate_per_sample",
    "soc_trajectory",
    "solve_beta",
    "solve_beta_ensemble",
    "solve_beta_opt",
    "solve_dp",
    "split_sample",
]
