"""The ECMS split (eq. 24) against brute force, its regimes and shortfalls, and the fixed-β run
against the per-sample loop with the plant.

Most tests run against ``FakePowertrain`` (test/core/ems/fakes.py), so the ECMS logic is tested
apart from the real powertrain; test/core/scenario/test_run.py runs the real one.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core.ems import (
    ecms_step,
    simulate_fixed_beta,
    simulate_per_sample,
)
from hev_ecms_ros.core.powertrain.plant_model import Plant
from test.core.ems.fakes import FakeDemand, FakePowertrain


def _h(r, beta: float, cost: str) -> float:
    """The Hamiltonian of one evaluated split, from its fields."""
    priced = r.chemical_power if cost == "electrochemical" else r.battery_power
    return float(r.fuel_power) + beta * float(priced)


def _brute_force(
    pt: FakePowertrain, w: float, t: float, soc: float, beta: float, n: int, cost: str
):
    """Independent reference: loop over the candidate list scalar by scalar."""
    lo, hi = (float(x) for x in pt.motor_torque_limits(w))
    torques = [0.0, t] + [lo + (hi - lo) * i / (n - 1) for i in range(n)]
    best, best_cost = None, np.inf
    for m in torques:
        r = pt.evaluate(w, t, m, soc)
        if bool(r.feasible) and _h(r, beta, cost) < best_cost - 1e-9:
            best, best_cost = m, _h(r, beta, cost)
    return best


@settings(deadline=None, max_examples=40)
@given(
    w=st.floats(10.0, 600.0),
    t=st.floats(-80.0, 180.0),
    soc=st.floats(0.45, 0.85),
    beta=st.floats(1.0, 6.0),
    cost=st.sampled_from(["electrochemical", "terminal"]),
)
def test_ecms_step_minimises_hamiltonian_like_brute_force(w, t, soc, beta, cost):
    pt = FakePowertrain()
    d = pt.demand(0.0, 0.0, 0.0)
    d = replace(d, shaft_speed=np.float64(w), shaft_torque=np.float64(t))
    r = ecms_step(pt, d, soc, beta, n_candidates=21, cost=cost)
    ref = _brute_force(pt, w, t, soc, beta, 21, cost)
    if ref is None:  # nothing feasible: the split must say so (a shortfall)
        assert not bool(r.feasible)
        return
    ref_r = pt.evaluate(w, t, ref, soc)
    if bool(ref_r.feasible):
        assert bool(r.feasible)
        assert _h(r, beta, cost) == pytest.approx(_h(ref_r, beta, cost), abs=1e-6)


def test_electrochemical_cost_by_hand():
    """One operating point of the fake hybrid worked by hand (numbers in the comments).

    w = 200 rad/s, shaft 50 N·m, motor 20 N·m, SoC 0.6, β = 2.7:
    engine 30 N·m → P_ice = 6000 W, P_f = 1500 + 2.6·6000 + 3e-5·6000² = 18180 W;
    motor 4000 W mech → 4000 / 0.9 = 4444.44 W el → / 0.95 = 4678.36 W + 300 W aux = 4978.36 W;
    V_oc = 230 + 27·0.6 = 246.2 V, R = 0.5 Ω: V² − 4RP = 60614.44 − 9956.73 = 50657.71,
    I = (246.2 − 225.073) / 1 = 21.1273 A, V_oc·I = 5201.54 W (= P + R·I² = 4978.36 + 223.18);
    H = 18180 + 2.7·5201.54 = 32224.2 W (terminal cost: 18180 + 2.7·4978.36 = 31621.6 W).
    """
    from hev_ecms_ros.core.ems import build_candidates, evaluate_table, hamiltonian

    pt = FakePowertrain()
    p_f = 1500.0 + 2.6 * 6000.0 + 3.0e-5 * 6000.0**2
    assert p_f == pytest.approx(18180.0)
    p = 4000.0 / 0.9 / 0.95 + 300.0
    v = 230.0 + 27.0 * 0.6
    i = (v - np.sqrt(v * v - 4 * 0.5 * p)) / (2 * 0.5)
    assert i == pytest.approx(21.1273, abs=1e-4)
    assert v * i == pytest.approx(p + 0.5 * i * i, rel=1e-12)  # chemical = terminal + I²R
    assert v * i == pytest.approx(5201.54, abs=0.01)
    cands = build_candidates(pt, [200.0], [50.0], 3)
    cands = replace(cands, motor_torque=np.array([[20.0]]))
    table = evaluate_table(pt, cands, np.array([0.6]), 1.0)
    h_chem = hamiltonian(table, np.array([2.7]), "electrochemical")[0, 0]
    h_term = hamiltonian(table, np.array([2.7]), "terminal")[0, 0]
    assert h_chem == pytest.approx(p_f + 2.7 * v * i, rel=1e-12)
    assert h_chem == pytest.approx(32224.2, abs=0.1)
    assert h_term == pytest.approx(p_f + 2.7 * p, rel=1e-12)
    assert h_term == pytest.approx(31621.6, abs=0.1)


def test_chemical_power_of_the_real_powertrain_is_voc_times_current():
    """StepResult.chemical_power = V_oc·I = P_b + P_aux + R·I² (eq. 16), both signs of I."""
    from hev_ecms_ros.core.powertrain import Powertrain, battery

    pt = Powertrain()
    b = pt.params.battery
    for mt, soc in ((40.0, 0.55), (-60.0, 0.72)):
        r = pt.evaluate(250.0, 20.0, mt, soc)
        i = float(r.battery_current)
        voc = float(battery.open_circuit_voltage(b, soc))
        rr = float(battery.resistance(b, soc, i > 0))
        p_tot = float(r.battery_power) + pt.params.aux_power
        assert float(r.chemical_power) == pytest.approx(voc * i, rel=1e-12)
        assert float(r.chemical_power) == pytest.approx(p_tot + rr * i * i, rel=1e-9)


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


@pytest.mark.parametrize("cost", ["electrochemical", "terminal"])
def test_fixed_beta_vectorised_equals_per_sample_loop(
    fake: FakePowertrain, demand: FakeDemand, cost: str
):
    for beta in (1.8, 2.7, 4.0):
        run = simulate_fixed_beta(fake, demand, 0.70, beta, n_candidates=31, cost=cost)
        mt, _betas, soc = simulate_per_sample(
            fake, demand, 0.70, lambda k, s, b=beta: b, n_candidates=31, cost=cost
        )
        np.testing.assert_array_equal(run.motor_torque, mt)
        np.testing.assert_allclose(run.soc, soc, rtol=0, atol=1e-12)


@pytest.fixture(scope="module")
def real_flat():
    """The real powertrain on 900 s of flat WLTC3b (a run with SoC-sensitive near-ties)."""
    from hev_ecms_ros.core import cycles
    from hev_ecms_ros.core.powertrain import Powertrain

    pt = Powertrain()
    c = cycles.observed(cycles.wltc3b().window(0, 900))
    return pt, pt.demand(c.speed, c.accel, c.slope)


@pytest.mark.parametrize("cost", ["electrochemical", "terminal"])
def test_fixed_beta_run_is_exact_on_the_real_powertrain(real_flat, cost: str):
    """The vectorised fixed-β run against the per-sample definition (full candidate table at the
    SoC carried sample by sample), on the real powertrain, for both costs. The electrochemical
    cost depends on the SoC: choices made once at the start SoC (the terminal cost's shortcut)
    differ from the definition on this cycle, so the test can tell a ranking shortcut from the
    exact run."""
    from hev_ecms_ros.core.ems import build_candidates, choose_split

    pt, d = real_flat
    cands = build_candidates(pt, d.shaft_speed, d.shaft_torque, 61)
    for beta in (2.6, 2.9):
        run = simulate_fixed_beta(pt, d, 0.70, beta, candidates=cands, validate=False, cost=cost)
        mt, _, soc = simulate_per_sample(pt, d, 0.70, lambda k, s, b=beta: b, cost=cost)
        np.testing.assert_array_equal(run.motor_torque, mt)
        np.testing.assert_allclose(run.soc, soc, rtol=0, atol=1e-12)
        at_start, _ = choose_split(pt, cands, np.full(mt.size, 0.70), beta, 1.0, cost)
        same = np.asarray(at_start == mt)
        if cost == "electrochemical":
            assert not same.all()  # the SoC changes the choice somewhere on this cycle


def test_per_sample_soc_is_the_plants(real_flat):
    """The per-sample run carries each chosen candidate's own next SoC: bit-identical to the
    Plant stepping the same torques (what the node graph's plant computes)."""
    pt, d = real_flat
    mt, _, soc = simulate_per_sample(pt, d, 0.70, lambda k, s: 2.5 + 10.0 * (0.70 - s))
    plant = Plant(pt, 0.70)
    for k in range(mt.size):
        plant.step(float(d.shaft_speed[k]), float(d.shaft_torque[k]), float(mt[k]))
        assert plant.soc == soc[k + 1], k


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
