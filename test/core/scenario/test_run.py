"""Scenario runs with the real powertrain on a short observed cycle."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hev_ecms_ros.core import cycles
from hev_ecms_ros.core.ems import load_ecms_params
from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
from hev_ecms_ros.core.scenario.run import run_scenario


@pytest.fixture(scope="module", params=["numba", "numpy"])
def setup(request):
    """Every test of this module on both implementations of the hot paths (kernels switch)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HEV_ECMS_KERNELS", request.param)
        yield _setup()


def _setup():
    pt = Powertrain(load_vehicle_params())
    full = cycles.observed(cycles.random_slope_road(cycles.wltc3b(), 7))
    c = full.window(0, 600)
    c = cycles.DriveCycle("short", c.time - c.time[0], c.speed, c.slope)
    p = load_ecms_params()
    p = replace(p, dp=replace(p.dp, soc_step=0.002))
    p = replace(p, predictive=replace(p.predictive, ensemble_size=4))
    return pt, c, p


@pytest.fixture(scope="module")
def results(setup):
    """Every registered strategy on the short cycle (H = 150 s for the scheduled ones)."""
    from hev_ecms_ros.core.strategies import get_strategy, strategy_names

    pt, c, p = setup
    out = {}
    for s in strategy_names():
        h = 150.0 if get_strategy(s).uses_horizon else 900.0
        out[s] = run_scenario(c, pt, s, soc_initial=0.7, params=p, horizon_s=h)
    return out


@pytest.mark.slow
def test_every_registered_strategy_ran(results):
    from hev_ecms_ros.core.strategies import strategy_names

    assert tuple(results) == strategy_names()
    for name, r in results.items():
        assert r.strategy == name and r.soc.size == 600 and np.all(np.isfinite(r.soc)), name
        if name != "dp":
            assert np.all(np.isfinite(r.beta)), name


def test_beta_opt_is_charge_sustaining_or_says_why(results):
    # on 600 s the terminal SoC is a coarse step function of beta (finite candidate set): either
    # within 0.01 pp, or reported as a step and within half of it: at most 0.4 pp, what one
    # 1 Hz decision moves a 6 Ah pack by
    r = results["ecms-opt"]
    err = abs(r.terminal_soc - 0.70)
    assert err <= 1e-4 or ("step function" in r.beta_log[0].reason and err <= 4e-3)


def test_energy_balance_of_every_result(setup, results):
    pt, c, _ = setup
    q = pt.params.battery.capacity_ah
    for name, r in results.items():
        # eq. 17 summed: the SoC change is the integrated battery current
        soc_before = np.concatenate([[r.soc_initial], r.soc[:-1]])
        assert np.sum(soc_before - r.soc) == pytest.approx(
            np.sum(r.battery_current) * c.dt / (3600 * q), abs=1e-12
        ), name
        # shaft power: engine + motor − brake at the shaft matches the demand where not short
        d = pt.demand(c.speed, c.accel, c.slope)
        ok = r.shortfall == 0
        fuel = np.cumsum(r.fuel_rate * c.dt)
        np.testing.assert_allclose(fuel, r.cumulative_fuel, rtol=1e-12)
        assert np.all(r.fuel_rate >= 0)
        assert np.all(r.brake_power >= -1e-9)
        traction = ok & (np.asarray(d.shaft_torque) > 0)
        np.testing.assert_allclose(
            (r.engine_torque + r.motor_torque)[traction],
            np.asarray(d.shaft_torque)[traction],
            atol=1e-6,
        )


def test_no_strategy_violates_component_limits(setup, results):
    pt, _, _ = setup
    for name, r in results.items():
        ok = r.shortfall == 0
        t_min, t_max = pt.motor_torque_limits(r.motor_speed)
        assert np.all(r.motor_torque[ok] <= np.asarray(t_max)[ok] + 1e-6), name
        assert np.all(r.motor_torque[ok] >= np.asarray(t_min)[ok] - 1e-6), name
        assert np.all(r.engine_torque[ok] <= pt.engine_max_torque(r.engine_speed)[ok] + 1e-6)
        b = pt.params.battery
        assert np.all(r.battery_current[ok] <= b.max_discharge_current + 1e-6), name
        assert np.all(r.battery_current[ok] >= -b.max_charge_current - 1e-6), name


@pytest.mark.slow
def test_dp_is_not_beaten_by_any_strategy_at_equal_terminal_soc(setup, results):
    """DP (with at least the ECMS's candidates) against every strategy, each compared with DP
    re-solved for that strategy's own end SoC (rounded to the DP grid, the rest priced at
    β_opt). The slack is the fuel value of half a DP grid step of SoC (interpolation), stated,
    not tuned; the grid is config/ecms.yaml's (on 0.2 % DP lost 0.2 % to β_opt here)."""
    from hev_ecms_ros.core import report
    from hev_ecms_ros.core.ems import solve_dp

    pt, c, p = setup
    p = replace(p, dp=load_ecms_params().dp)
    assert p.dp.n_candidates >= p.ecms.n_candidates
    d = pt.demand(c.speed, c.accel, c.slope)
    kg_per_soc = report.fuel_kg_per_soc(pt, 0.70, results["ecms-opt"].beta_log[0].beta)
    slack = kg_per_soc * p.dp.soc_step / 2
    for name, r in results.items():
        if name == "dp":
            continue
        target = round(r.terminal_soc / p.dp.soc_step) * p.dp.soc_step
        dp = solve_dp(pt, d, 0.70, p.dp, target_soc=target, dt=c.dt)
        lhv = pt.params.engine.lower_heating_value
        dp_kg = dp.fuel_energy / lhv + kg_per_soc * (r.terminal_soc - dp.terminal_soc)
        assert dp_kg <= r.fuel_kg + slack, (name, dp_kg, r.fuel_kg)


@pytest.mark.slow
def test_predictive_run_is_reproducible_and_per_sample_equal(setup, results):
    pt, c, p = setup
    again = run_scenario(c, pt, "predictive", soc_initial=0.7, params=p, horizon_s=150.0)
    np.testing.assert_array_equal(again.soc, results["predictive"].soc)
    np.testing.assert_array_equal(again.beta, results["predictive"].beta)
    slow = run_scenario(
        c, pt, "predictive", soc_initial=0.7, params=p, horizon_s=150.0, per_sample=True
    )
    np.testing.assert_array_equal(slow.motor_torque, results["predictive"].motor_torque)
    np.testing.assert_allclose(slow.soc, results["predictive"].soc, atol=1e-9)
    assert len(results["predictive"].beta_log) == 4


def test_unknown_strategy_is_rejected(setup):
    pt, c, _ = setup
    with pytest.raises(ValueError, match="strategy"):
        run_scenario(c, pt, "magic")


@pytest.mark.slow
def test_node_style_loop_of_public_calls_reproduces_run_scenario(setup, results):
    """What the ROS graph does, call by call, reproduces the offline predictive run exactly:
    β̂ per update from the prediction, β per sample from the SoC feedback, the split, the
    plant."""
    from hev_ecms_ros.core.cycle_predictor import CyclePredictor
    from hev_ecms_ros.core.ems import (
        beta_from_prediction,
        ecms_step,
        feedback_beta,
        kinetic_soc_per_v2,
    )
    from hev_ecms_ros.core.onboard import OnboardHistory, UpdateSchedule
    from hev_ecms_ros.core.powertrain.plant_model import Plant
    from hev_ecms_ros.core.scenario import prior_history

    pt, c, p = setup
    h = 150.0
    schedule = UpdateSchedule(h, c.dt, p.predictive.base_seed)
    history = OnboardHistory(schedule, p.predictive.history_factor, prior_history(h, p))
    predictor = CyclePredictor()
    plant = Plant(pt, 0.7, c.dt)
    fb = p.feedback
    ke = kinetic_soc_per_v2(pt, fb.kinetic_recovery, 0.7)
    beta_hat = p.ecms.beta_initial
    soc, betas = [], []
    accel = c.accel
    for k in range(c.n_samples):
        j = schedule.update_index(k)
        if j is not None:
            pred = predictor.predict(history.window(k), h, schedule.seed(j))
            beta_hat = beta_from_prediction(
                pt,
                pred.cycle,
                plant.soc,
                0.7,
                0.0,
                beta_hat,
                valid=pred.valid,
                invalid_policy=p.predictive.invalid_prediction,
                params=p.ecms,
                target=p.predictive.beta_hat_target,
            ).beta
        beta = feedback_beta(beta_hat, plant.soc, c.speed[k], 0.7, fb.kp, ke, *p.ecms.beta_limits)
        dk = pt.demand(c.speed[k], accel[k], c.slope[k])
        r = ecms_step(pt, dk, plant.soc, beta, p.ecms.n_candidates, c.dt, p.ecms.cost)
        plant.step(float(dk.shaft_speed), float(dk.shaft_torque), float(r.motor_torque))
        history.append(k, float(c.speed[k]), float(accel[k]), float(c.slope[k]))
        soc.append(plant.soc)
        betas.append(beta)
    ref = results["predictive"]
    np.testing.assert_array_equal(soc, ref.soc)
    np.testing.assert_array_equal(betas, ref.beta)


@pytest.mark.slow
def test_a_cycle_shorter_than_two_horizons_still_gets_its_updates(setup):
    """600 s with H = 450: the windows of both updates (0 s, 450 s) reach back before the start
    and the prior (the database tail) fills them; without a prior the β̂ of the start value is
    kept and the reason says so, the feedback still acts."""
    pt, c, p = setup
    q = replace(p, predictive=replace(p.predictive, oracle_diagnostic=False))
    r = run_scenario(c, pt, "predictive", soc_initial=0.7, params=q, horizon_s=450.0)
    assert [e.time for e in r.beta_log] == [0.0, 450.0]
    assert all(np.isfinite(e.beta_hat) and "history" not in e.reason for e in r.beta_log)
    bare = replace(q, predictive=replace(q.predictive, prior="none"))
    r = run_scenario(c, pt, "predictive", soc_initial=0.7, params=bare, horizon_s=450.0)
    assert all("not enough history" in e.reason for e in r.beta_log)
    assert len(set(r.beta.tolist())) > 1  # β still moves with the SoC


@pytest.mark.slow
def test_past_the_prior_only_the_strategies_that_predict_wait_for_history(setup):
    """H = 1800 s: the database prior (1801 s) cannot fill a 2H window at t = 0. A strategy on
    the true future reads no history, so its update at t = 0 is the one at H = 900 s (on this
    600 s cycle both see the whole cycle ahead, prior-filled or not): the same run sample for
    sample. A strategy on the Markov prediction keeps β̂ and says why, its oracle diagnostic
    is still solved, and equals the oracle's β̂."""
    pt, c, p = setup
    runs = {}
    for name in ("oracle", "lookahead-oracle", "predictive", "lookahead"):
        for h in (900.0, 1800.0):
            runs[name, h] = run_scenario(c, pt, name, soc_initial=0.7, params=p, horizon_s=h)
    for name in ("oracle", "lookahead-oracle"):
        a, b = runs[name, 900.0], runs[name, 1800.0]
        assert [e.time for e in b.beta_log] == [0.0], name
        assert np.isfinite(b.beta_log[0].beta_hat) and "history" not in b.beta_log[0].reason
        np.testing.assert_array_equal(b.beta, a.beta, err_msg=name)
        np.testing.assert_array_equal(b.soc, a.soc, err_msg=name)
    for name in ("predictive", "lookahead"):
        (e,) = runs[name, 1800.0].beta_log
        assert np.isnan(e.beta_hat) and "not enough history" in e.reason, name
        assert "not enough history" not in runs[name, 900.0].beta_log[0].reason, name
    oracle = runs["oracle", 1800.0].beta_log[0].beta_hat
    assert runs["predictive", 1800.0].beta_log[0].beta_hat_oracle == oracle


def test_oracle_beta_hat_is_charge_sustaining_on_its_own_horizon(setup, results):
    """Each oracle β̂, run fixed over the true next H s from the update's SoC, ends at that SoC
    (within ecms.soc_tolerance, or within the step the log reports: one 1 Hz decision); where
    no β within the limits can (a long downhill of this random road), β̂ is the limit that came
    closest."""
    from hev_ecms_ros.core.ems import simulate_fixed_beta

    pt, c, p = setup
    r = results["oracle"]
    d = pt.demand(c.speed, c.accel, c.slope)
    steps = round(150.0 / c.dt)
    assert len(r.beta_log) == 4
    sustained = 0
    for j, e in enumerate(r.beta_log):
        k0 = j * steps
        seg = type(d)(**{f: getattr(d, f)[k0 : k0 + steps] for f in d.__dataclass_fields__})
        run = simulate_fixed_beta(pt, seg, e.soc, e.beta_hat, p.ecms.n_candidates, c.dt,
                                  cost=p.ecms.cost)  # fmt: skip
        err = abs(run.terminal_soc - e.soc)
        assert e.beta_hat_oracle == e.beta_hat  # its own diagnostic is itself
        if "no bracket" in e.reason:
            lo, hi = p.ecms.beta_limits
            assert e.beta_hat == (lo if run.terminal_soc > e.soc else hi), j
            continue
        assert err <= p.ecms.soc_tolerance or ("step function" in e.reason and err <= 4e-3), j
        sustained += 1
    assert sustained >= 2
    # and the predictive run's oracle diagnostic is this solve from the predictive run's SoC
    assert all(np.isfinite(e.beta_hat_oracle) for e in results["predictive"].beta_log)
