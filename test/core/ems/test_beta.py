"""The charge-sustaining β solve (eq. 23) and the predictive update (eq. 25)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core.ems import (
    beta_from_prediction,
    load_ecms_params,
    simulate_fixed_beta,
    solve_beta,
)
from test.core.ems.fakes import FakeDemand, FakePowertrain, short_cycle


@settings(deadline=None, max_examples=12)
@given(b1=st.floats(1.0, 4.0), db=st.floats(0.01, 1.5))
def test_larger_beta_gives_higher_terminal_soc(b1, db):
    pt = FakePowertrain()
    c = short_cycle(300)
    d = pt.demand(c.speed, c.accel, c.slope)
    lo = simulate_fixed_beta(pt, d, 0.70, b1, n_candidates=21)
    hi = simulate_fixed_beta(pt, d, 0.70, b1 + db, n_candidates=21)
    # monotone while the SoC window (0.3..0.9) does not bind; at the bound the path matters
    assume(max(lo.soc.max(), hi.soc.max()) < 0.89 and min(lo.soc.min(), hi.soc.min()) > 0.31)
    assert hi.terminal_soc >= lo.terminal_soc - 1e-12
    # and it costs fuel: the Hamiltonian trades battery for fuel monotonically
    assert np.sum(hi.result.fuel_rate) >= np.sum(lo.result.fuel_rate) - 1e-12


@pytest.mark.parametrize("cost", ["electrochemical", "terminal"])
def test_solve_beta_is_charge_sustaining_or_stops_on_the_step(
    fake: FakePowertrain, demand: FakeDemand, cost: str
):
    p = replace(load_ecms_params().ecms, cost=cost)
    betas = []
    for target in (0.70, 0.705):
        sol = solve_beta(fake, demand, 0.70, target_soc=target, params=p)
        # independent re-run at the returned beta reproduces the terminal SoC
        again = simulate_fixed_beta(
            fake, demand, 0.70, sol.beta, n_candidates=p.n_candidates, cost=cost
        )
        assert again.terminal_soc == pytest.approx(sol.terminal_soc, abs=1e-12)
        if sol.converged:
            assert abs(sol.terminal_soc - target) <= 1e-4 and sol.step is None
        else:
            # the bracket closed on a step of SoC_T(beta): both sides straddle the target, the
            # closer side is returned, and the sides are real runs whose choices differ
            st_ = sol.step
            assert st_ is not None and "step function" in sol.reason
            assert st_.beta_high - st_.beta_low <= p.beta_xtol
            assert st_.soc_low < target < st_.soc_high and st_.flips >= 1
            closer = min(abs(st_.soc_low - target), abs(st_.soc_high - target))
            assert abs(sol.terminal_soc - target) == pytest.approx(closer, abs=1e-15)
            for b, end in ((st_.beta_low, st_.soc_low), (st_.beta_high, st_.soc_high)):
                run = simulate_fixed_beta(
                    fake, demand, 0.70, b, n_candidates=p.n_candidates, cost=cost
                )
                assert run.terminal_soc == pytest.approx(end, abs=1e-12)
        betas.append(sol.beta)
    assert betas[1] > betas[0]  # a higher target needs a dearer battery


@pytest.mark.slow
def test_solve_beta_reports_unreachable_target(fake: FakePowertrain, demand: FakeDemand):
    """No bracket: the end that came closest is returned (it pulls the SoC toward the target),
    never a β that moves it away, and the reason says so."""
    p = replace(load_ecms_params().ecms, bracket_expansions=1)
    high = solve_beta(fake, demand, 0.70, target_soc=0.99, params=p)
    assert not high.converged and not high.bracketed and "no bracket" in high.reason
    low = solve_beta(fake, demand, 0.70, target_soc=0.31, params=p)
    assert not low.converged and not low.bracketed and "no bracket" in low.reason
    assert low.beta < high.beta and low.terminal_soc < 0.70 < high.terminal_soc
    # unlimited expansions: the limits themselves
    wide = replace(p, bracket_expansions=50)
    assert solve_beta(fake, demand, 0.70, target_soc=0.99, params=wide).beta == p.beta_limits[1]
    assert solve_beta(fake, demand, 0.70, target_soc=0.31, params=wide).beta == p.beta_limits[0]


def test_no_bracket_update_pulls_toward_the_target_instead_of_keeping_beta(fake: FakePowertrain):
    """An update whose solve finds no bracket uses the closest limit as β̂ (used, not kept)."""
    p = replace(load_ecms_params().ecms, beta_limits=(1.0, 2.0), beta_bracket=(1.2, 1.4))
    pred = short_cycle(300)
    # on this cycle the charge-sustaining β is ~2.4 (test above): β ≤ 2 cannot reach it
    up = beta_from_prediction(fake, pred, 0.70, 0.70, 0.0, 1.1, params=p)
    assert up.used_prediction and not up.solved and "no bracket" in up.reason
    assert up.beta_hat == 2.0 and up.beta == 2.0  # the end that came closest, not 1.1


def test_beta_from_prediction_applies_eq25(fake: FakePowertrain):
    pred = short_cycle(300)
    gamma = 20.0
    up = beta_from_prediction(fake, pred, 0.69, 0.70, gamma, 2.0)
    assert up.solved and up.used_prediction
    assert up.beta - up.beta_hat == pytest.approx(gamma * (0.70 - 0.69), abs=1e-12)
    # beta_hat is charge sustaining on the prediction from the current SoC
    d = fake.demand(pred.speed, pred.accel, pred.slope)
    run = simulate_fixed_beta(
        fake, d, 0.69, up.beta_hat, n_candidates=load_ecms_params().ecms.n_candidates
    )
    assert abs(run.terminal_soc - 0.69) <= 1e-4
    kept = beta_from_prediction(
        fake, pred, 0.69, 0.70, gamma, 2.0, valid=False, invalid_policy="keep"
    )
    assert kept.beta == 2.0 and not kept.used_prediction and "not valid" in kept.reason
    used = beta_from_prediction(fake, pred, 0.69, 0.70, gamma, 2.0, valid=False)
    assert used.used_prediction and used.beta == pytest.approx(up.beta) and "anyway" in used.reason
