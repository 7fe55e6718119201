"""``ecms-opt``: the paper's conventional ECMS, β_opt solved offline on the full known cycle."""

from __future__ import annotations

import numpy as np

from hev_ecms_ros.core.ems.beta import solve_beta_opt
from hev_ecms_ros.core.ems.ecms import simulate_per_sample
from hev_ecms_ros.core.strategies.base import BetaLogEntry, Problem, Strategy, StrategyRun


class EcmsOptStrategy(Strategy):
    """β_opt: the charge-sustaining β of the whole cycle (eq. 23), fixed for every sample."""

    name = "ecms-opt"
    description = "conventional ECMS: beta_opt solved offline on the whole known cycle"

    def run(self, problem: Problem) -> StrategyRun:
        pt, p, s0 = problem.powertrain, problem.params, problem.soc_initial
        dt, n = problem.cycle.dt, problem.cycle.n_samples
        sol = solve_beta_opt(pt, problem.demand, s0, p.ecms, dt)
        log = [BetaLogEntry(float(problem.cycle.time[0]), s0, sol.beta, sol.beta, True, sol.reason)]
        if problem.per_sample:
            mt, _, soc = simulate_per_sample(
                pt, problem.demand, s0, lambda k, s: sol.beta, p.ecms.n_candidates, dt, p.ecms.cost
            )
        else:
            mt, soc = sol.run.motor_torque, sol.run.soc
        return StrategyRun(mt, soc, np.full(n, sol.beta), log)
