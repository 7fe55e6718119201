"""ECMS split, fixed-β simulation, β solving, eq. 25 and A-ECMS.

Most tests run against ``FakePowertrain``: a tiny, hand-checkable parallel hybrid with the
contract's method signatures (single gear, quadratic engine fuel power, constant-efficiency
motor, Voc/R battery with eq. 16-17), so the ECMS logic is tested apart from the real
powertrain; test_scenario.py runs the real one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.typing import ArrayLike

from hev_ecms_ros.core import cycles
from hev_ecms_ros.core.config import load_yaml
from hev_ecms_ros.core.ecms import (
    AecmsController,
    AecmsParams,
    Plant,
    beta_from_prediction,
    build_candidates,
    ecms_step,
    load_ecms_params,
    parse_ecms_params,
    simulate_fixed_beta,
    simulate_per_sample,
    solve_beta,
)

F = np.float64


@dataclass(frozen=True)
class FakeDemand:
    wheel_force: Any
    wheel_speed: Any
    gear: Any
    shaft_speed: Any
    shaft_torque: Any
    power_request: Any


@dataclass(frozen=True)
class FakeResult:
    engine_torque: Any
    engine_speed: Any
    engine_on: Any
    fuel_rate: Any
    fuel_power: Any
    motor_torque: Any
    motor_speed: Any
    motor_power_electric: Any
    battery_power: Any
    battery_current: Any
    soc_next: Any
    brake_power: Any
    feasible: Any
    violation: Any


ENGINE_TORQUE = 1
MOTOR_TORQUE = 2
BATTERY_CURRENT = 4
SOC_RANGE = 8
DIRECTION = 16


class FakePowertrain:
    """Hand-checkable stand-in: ratio 10, r 0.3 m, 1500 kg, engine 150 N·m, motor ±60 N·m."""

    mass, r, ratio = 1500.0, 0.3, 10.0
    lhv = 42.5e6
    c1, c2, c3 = 1500.0, 2.6, 3.0e-5  # fuel power W = c1 + c2 P + c3 P²
    eta_m, eta_c, aux = 0.9, 0.95, 300.0
    q_ah = 6.0
    soc_dependent_violations = BATTERY_CURRENT | SOC_RANGE

    def __init__(self, motor_max: float = 60.0, engine_max: float = 150.0) -> None:
        self.motor_max = motor_max
        self.engine_max = engine_max

    def demand(self, speed: ArrayLike, accel: ArrayLike, slope: ArrayLike) -> FakeDemand:
        v, a, th = (np.asarray(x, dtype=F) for x in (speed, accel, slope))
        force = self.mass * a + self.mass * 9.81 * np.sin(th)
        force = force + np.where(v > 0, 0.012 * self.mass * 9.81 + 0.35 * v**2, 0.0)
        wheel_speed = v / self.r
        moving = v > 0
        gear = np.where(moving, 1, 0)
        shaft_speed = wheel_speed * self.ratio
        shaft_torque = np.where(moving, force * self.r / self.ratio, 0.0)
        return FakeDemand(
            force, wheel_speed, gear, shaft_speed, shaft_torque, shaft_torque * shaft_speed
        )

    def motor_torque_limits(self, shaft_speed: ArrayLike) -> tuple[Any, Any]:
        w = np.asarray(shaft_speed, dtype=F)
        t = np.minimum(self.motor_max, 20000.0 / np.maximum(w, 1.0))
        return -t, t

    def voc(self, soc: Any) -> Any:
        return 230.0 + 27.0 * np.asarray(soc)

    def evaluate(
        self,
        shaft_speed: ArrayLike,
        shaft_torque: ArrayLike,
        motor_torque: ArrayLike,
        soc: ArrayLike,
        dt: float = 1.0,
    ) -> FakeResult:
        w, t, m, s = np.broadcast_arrays(
            *(np.asarray(x, dtype=F) for x in (shaft_speed, shaft_torque, motor_torque, soc))
        )
        viol = np.zeros(w.shape, dtype=np.int64)
        traction = t > 0
        te = np.where(traction, t - m, 0.0)
        te = np.where(np.abs(te) < 1e-9, 0.0, te)
        viol |= np.where(traction & (te < 0), DIRECTION, 0)
        viol |= np.where(te > self.engine_max, ENGINE_TORQUE, 0)
        viol |= np.where(~traction & ((m < t - 1e-9) | (m > 1e-9)), DIRECTION, 0)
        t_lim = np.minimum(self.motor_max, 20000.0 / np.maximum(w, 1.0))
        viol |= np.where(np.abs(m) > t_lim + 1e-9, MOTOR_TORQUE, 0)
        on = te > 0
        pe = te * w
        fuel_power = np.where(on, self.c1 + self.c2 * pe + self.c3 * pe**2, 0.0)
        pm = m * w
        p_el = np.where(pm > 0, pm / self.eta_m, pm * self.eta_m)
        pb = np.where(p_el > 0, p_el / self.eta_c, p_el * self.eta_c) + self.aux
        voc = self.voc(s)
        rr = 0.5
        disc = np.maximum(voc**2 - 4 * rr * pb, 0.0)
        cur = 2 * pb / (voc + np.sqrt(disc))
        viol |= np.where((cur > 100.0) | (cur < -125.0), BATTERY_CURRENT, 0)
        s_next = s - dt * cur / (3600.0 * self.q_ah)
        viol |= np.where((s_next < 0.3) | (s_next > 0.9), SOC_RANGE, 0)
        brake = np.where(traction, 0.0, -(t - np.minimum(m, 0.0)) * w)
        return FakeResult(
            te,
            np.where(on, w, 0.0),
            on,
            fuel_power / self.lhv,
            fuel_power,
            m,
            w,
            p_el,
            pb,
            cur,
            s_next,
            np.maximum(brake, 0.0),
            viol == 0,
            viol,
        )


def short_cycle(n: int = 400) -> cycles.DriveCycle:
    c = cycles.wltc3b().window(0, n)
    # a gentle hill so that both propulsion and regeneration with slope occur
    slope = np.deg2rad(3.0) * np.sin(np.arange(n) / 60.0)
    return cycles.DriveCycle("short", c.time, c.speed, slope)


@pytest.fixture(scope="module")
def fake() -> FakePowertrain:
    return FakePowertrain()


@pytest.fixture(scope="module")
def demand(fake: FakePowertrain) -> FakeDemand:
    c = short_cycle()
    return fake.demand(c.speed, c.accel, c.slope)


def test_candidates_contain_engine_only_pure_electric_and_exact_limits(fake: FakePowertrain):
    c = build_candidates(fake, [50.0, 400.0], [20.0, -30.0], 5)
    t_min, t_max = fake.motor_torque_limits(np.array([50.0, 400.0]))
    assert c.motor_torque.shape == (2, 7)
    np.testing.assert_array_equal(c.motor_torque[:, 0], 0.0)
    np.testing.assert_array_equal(c.motor_torque[:, 1], [20.0, -30.0])
    np.testing.assert_array_equal(c.motor_torque[:, 2], t_min)
    np.testing.assert_array_equal(c.motor_torque[:, -1], t_max)
    with pytest.raises(ValueError, match="shape"):
        build_candidates(fake, [1.0, 2.0], [1.0], 5)


def _brute_force(pt: FakePowertrain, w: float, t: float, soc: float, beta: float, n: int):
    """Independent reference: loop over the candidate list scalar by scalar."""
    lo, hi = (float(x) for x in pt.motor_torque_limits(w))
    torques = [0.0, t] + [lo + (hi - lo) * i / (n - 1) for i in range(n)]
    best, best_cost = None, np.inf
    for m in torques:
        r = pt.evaluate(w, t, m, soc)
        cost = float(r.fuel_power) + beta * float(r.battery_power)
        if bool(r.feasible) and cost < best_cost - 1e-9:
            best, best_cost = m, cost
    return best


@settings(deadline=None, max_examples=40)
@given(
    w=st.floats(10.0, 600.0),
    t=st.floats(-80.0, 180.0),
    soc=st.floats(0.45, 0.85),
    beta=st.floats(1.0, 6.0),
)
def test_ecms_step_minimises_hamiltonian_like_brute_force(w, t, soc, beta):
    pt = FakePowertrain()
    d = pt.demand(0.0, 0.0, 0.0)
    d = replace(d, shaft_speed=np.float64(w), shaft_torque=np.float64(t))
    r = ecms_step(pt, d, soc, beta, n_candidates=21)
    ref = _brute_force(pt, w, t, soc, beta, 21)
    if ref is None:  # nothing feasible: the split must say so (a shortfall)
        assert not bool(r.feasible)
        return
    cost = float(r.fuel_power) + beta * float(r.battery_power)
    ref_r = pt.evaluate(w, t, ref, soc)
    ref_cost = float(ref_r.fuel_power) + beta * float(ref_r.battery_power)
    if bool(ref_r.feasible):
        assert bool(r.feasible)
        assert cost == pytest.approx(ref_cost, abs=1e-6)


def test_pure_electric_and_regeneration_regimes(fake: FakePowertrain):
    d = fake.demand(0.0, 0.0, 0.0)
    # low torque, expensive fuel relative to battery (small beta): pure electric, engine off
    r = ecms_step(
        fake, replace(d, shaft_speed=np.float64(150.0), shaft_torque=np.float64(15.0)), 0.7, 1.0
    )
    assert not bool(r.engine_on) and float(r.motor_torque) == 15.0 and float(r.fuel_rate) == 0.0
    # braking within the motor envelope: full regeneration, no friction brake
    r = ecms_step(
        fake, replace(d, shaft_speed=np.float64(150.0), shaft_torque=np.float64(-30.0)), 0.7, 2.5
    )
    assert float(r.motor_torque) == -30.0 and float(r.brake_power) == pytest.approx(0.0)
    assert float(r.battery_power) < 0
    # braking beyond the motor: motor at its limit, friction brake takes the rest
    r = ecms_step(
        fake, replace(d, shaft_speed=np.float64(150.0), shaft_torque=np.float64(-100.0)), 0.7, 2.5
    )
    assert float(r.motor_torque) == -60.0
    assert float(r.brake_power) == pytest.approx(40.0 * 150.0)


def test_shortfall_is_best_effort_not_a_crash(fake: FakePowertrain):
    d = fake.demand(0.0, 0.0, 0.0)
    # 300 N·m needed, engine 150 + motor 60 available
    r = ecms_step(
        fake, replace(d, shaft_speed=np.float64(200.0), shaft_torque=np.float64(300.0)), 0.7, 2.5
    )
    assert not bool(r.feasible)
    assert float(r.motor_torque) == 60.0  # the least left to the overloaded engine
    run = simulate_fixed_beta(
        fake,
        replace(d, shaft_speed=np.array([200.0, 200.0]), shaft_torque=np.array([300.0, 10.0])),
        0.7,
        2.5,
    )
    np.testing.assert_array_equal(run.shortfall, [True, False])


def test_bad_inputs_raise_clear_errors(fake: FakePowertrain):
    d = fake.demand(0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="beta"):
        ecms_step(fake, d, 0.7, float("nan"))
    with pytest.raises(ValueError, match="one sample"):
        ecms_step(fake, fake.demand([1.0, 2.0], [0.0, 0.0], [0.0, 0.0]), 0.7, 2.5)
    with pytest.raises(ValueError, match="soc0"):
        Plant(fake, 1.5)


def test_fixed_beta_vectorised_equals_per_sample_loop(fake: FakePowertrain, demand: FakeDemand):
    for beta in (1.8, 2.7, 4.0):
        run = simulate_fixed_beta(fake, demand, 0.70, beta, n_candidates=31)
        mt, _betas, soc = simulate_per_sample(
            fake, demand, 0.70, lambda k, s, b=beta: b, n_candidates=31
        )
        np.testing.assert_array_equal(run.motor_torque, mt)
        np.testing.assert_allclose(run.soc, soc, rtol=0, atol=1e-12)


def test_fixed_beta_equals_ecms_step_with_plant(fake: FakePowertrain, demand: FakeDemand):
    beta = 2.6
    run = simulate_fixed_beta(fake, demand, 0.70, beta, n_candidates=25)
    plant = Plant(fake, 0.70)
    for k in range(0, 400):
        dk = replace(demand, shaft_speed=demand.shaft_speed[k], shaft_torque=demand.shaft_torque[k])
        r = ecms_step(fake, dk, plant.soc, beta, n_candidates=25)
        assert float(r.motor_torque) == run.motor_torque[k]
        plant.step(dk.shaft_speed, dk.shaft_torque, float(r.motor_torque))
    assert plant.soc == pytest.approx(run.terminal_soc, abs=1e-12)


def test_soc_follows_eq17_and_the_battery_current(fake: FakePowertrain, demand: FakeDemand):
    run = simulate_fixed_beta(fake, demand, 0.70, 2.6)
    # eq. 17 summed: SoC drop = Σ I·dt / (3600 Q)
    drop = np.sum(run.result.battery_current) / (3600.0 * fake.q_ah)
    assert run.soc[0] - run.soc[-1] == pytest.approx(drop, abs=1e-12)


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


def test_solve_beta_is_charge_sustaining(fake: FakePowertrain, demand: FakeDemand):
    p = load_ecms_params().ecms
    sol = solve_beta(fake, demand, 0.70, params=p)
    assert sol.converged, sol.reason
    assert abs(sol.terminal_soc - 0.70) <= 1e-4
    # independent re-run at the returned beta reproduces the terminal SoC
    again = simulate_fixed_beta(fake, demand, 0.70, sol.beta, n_candidates=p.n_candidates)
    assert again.terminal_soc == pytest.approx(sol.terminal_soc, abs=1e-12)
    # a different target is reached as well
    sol2 = solve_beta(fake, demand, 0.70, target_soc=0.705, params=p)
    assert sol2.converged and abs(sol2.terminal_soc - 0.705) <= 1e-4 and sol2.beta > sol.beta


def test_solve_beta_reports_unreachable_target(fake: FakePowertrain, demand: FakeDemand):
    p = replace(load_ecms_params().ecms, bracket_expansions=1)
    sol = solve_beta(fake, demand, 0.70, target_soc=0.99, params=p)
    assert not sol.converged and "no bracket" in sol.reason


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


def test_aecms_controller_is_the_pi_law():
    c = AecmsController(AecmsParams(beta0=2.5, kp=10.0, ki=0.5, soc_ref=0.7), dt=1.0)
    assert c.beta(0.68) == pytest.approx(2.5 + 10.0 * 0.02)
    assert c.beta(0.69) == pytest.approx(2.5 + 10.0 * 0.01 + 0.5 * 0.02)
    assert c.beta(0.70) == pytest.approx(2.5 + 0.5 * 0.03)


def test_config_loader_rejects_unknown_and_out_of_range():
    data = load_yaml("ecms")
    parse_ecms_params(data)
    bad = {**data, "ecms": {**data["ecms"], "bogus": 1}}
    with pytest.raises(ValueError, match="bogus"):
        parse_ecms_params(bad)
    bad = {**data, "ecms": {**data["ecms"], "n_candidates": 1}}
    with pytest.raises(ValueError, match="n_candidates"):
        parse_ecms_params(bad)
    bad = {**data, "predictive": {**data["predictive"], "invalid_prediction": "maybe"}}
    with pytest.raises(ValueError, match="invalid_prediction"):
        parse_ecms_params(bad)
    bad = {**data, "dp": {**data["dp"], "soc_min": 0.9}}
    with pytest.raises(ValueError, match="soc_min"):
        parse_ecms_params(bad)
