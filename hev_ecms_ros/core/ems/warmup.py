"""Compile every kernel once (numba caches them on disk): ``make`` runs :func:`warm` after the
install so that the first run of ``make demo`` or of a node loads compiled code instead of
compiling it. Above the modules it exercises (the energy management and the Markov walk), which
do not import it."""

from __future__ import annotations

import numpy as np

from hev_ecms_ros.core.ems import kernels
from hev_ecms_ros.core.ems.beta import solve_beta_opt
from hev_ecms_ros.core.ems.candidates import battery_flags
from hev_ecms_ros.core.ems.dp import solve_dp
from hev_ecms_ros.core.ems.ecms import ecms_step, simulate_fixed_beta
from hev_ecms_ros.core.ems.params import load_ecms_params
from hev_ecms_ros.core.markov import MarkovChain
from hev_ecms_ros.core.powertrain.powertrain import Powertrain


def warm() -> None:
    """Run every kernel once on a short demand, for both costs."""
    pt = Powertrain()
    d = pt.demand(np.linspace(0.0, 20.0, 30), np.full(30, 0.3), np.zeros(30))
    p = load_ecms_params()
    for cost in kernels.COSTS_CODE:
        simulate_fixed_beta(pt, d, 0.7, 2.8, cost=cost)
        ecms_step(pt, pt.demand(10.0, 0.1, 0.0), 0.7, 2.8, cost=cost)
    solve_beta_opt(pt, d, 0.7, p.ecms)  # the table, the table runs and their evaluation
    solve_dp(pt, d, 0.7, p.dp)
    pk = kernels.packed(pt)
    if pk is not None:  # the table run of the onboard strategies' segments (predictive)
        t = kernels.static_grid(pk, d.shaft_speed, d.shaft_torque, p.ecms.n_candidates)
        kernels.run_table(
            pk, t, 0.7, np.full(t.size, 2.8), 1.0, "electrochemical", battery_flags(pt)
        )
    v = np.linspace(0.0, 20.0, 30)
    MarkovChain(v, np.gradient(v), np.zeros(30), 1.0, 0.2, 0.5).generate(5, 2)  # the walk
