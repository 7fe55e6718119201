"""``dp``: the dynamic-programming optimum with SoC_T = SoC_0, the bound for every strategy."""

from __future__ import annotations

import numpy as np

from hev_ecms_ros.core.ems.dp import solve_dp
from hev_ecms_ros.core.strategies.base import Problem, Strategy, StrategyRun


class DpStrategy(Strategy):
    """Global optimum of the fuel energy over the known cycle (no β: ``beta`` is nan)."""

    name = "dp"
    description = "dynamic programming: the global optimum with SoC_T = SoC_0 (known cycle)"

    def run(self, problem: Problem) -> StrategyRun:
        p = problem.params
        dpr = solve_dp(
            problem.powertrain, problem.demand, problem.soc_initial, p.dp, dt=problem.cycle.dt
        )
        return StrategyRun(dpr.motor_torque, dpr.soc, np.full(problem.cycle.n_samples, np.nan))
