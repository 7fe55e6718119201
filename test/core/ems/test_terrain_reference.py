"""The terrain-aware SoC reference (``aecms-terrain``): hand-checked on simple altitude
profiles, the recoverable share against the powertrain's efficiencies, nothing changed on a
flat road, numba == numpy on a hilly one."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hev_ecms_ros.core import cycles
from hev_ecms_ros.core.ems import kernels, load_ecms_params
from hev_ecms_ros.core.ems.feedback import (
    ConstantReference,
    G,
    TerrainReference,
    recoverable_share,
    relative_altitude,
    terrain_reference,
)
from hev_ecms_ros.core.powertrain import Powertrain, battery, load_vehicle_params
from hev_ecms_ros.core.scenario import scenario_cycle
from hev_ecms_ros.core.scenario.run import run_scenario
from test.core.powertrain.models import with_kick_down_counting_motor

PT = Powertrain(load_vehicle_params())


def test_relative_altitude_is_the_cycles_recursion_by_hand() -> None:
    # 10 s at 10 m/s on a constant 3 % grade, then 5 s flat, 1 s samples
    th = math.atan(0.03)
    v = np.full(16, 10.0)
    slope = np.r_[np.full(11, th), np.zeros(5)]
    h = relative_altitude(v, slope, 1.0)
    rise = 10.0 * math.sin(th)  # per sample
    assert h[0] == 0.0
    np.testing.assert_allclose(h[:11], rise * np.arange(11), rtol=1e-12)
    np.testing.assert_allclose(h[11:], 10 * rise, rtol=1e-12)


def test_the_reference_on_two_altitudes_by_hand() -> None:
    """A start at h = 0 and a plateau 100 m up (then 400 m up, and 100 m below the start):
    x_ref = x_1 − ρ m g max(Δh, 0) / (V_oc(x_1) Q 3600), clipped to the SoC window."""
    p = PT.params
    rho = recoverable_share(PT, 50.0 / 3.6, 0.05, 0.7)
    ref = terrain_reference(PT, 0.7, 50.0 / 3.6, 0.05)
    e = float(battery.open_circuit_voltage(p.battery, 0.7)) * p.battery.capacity_ah * 3600.0
    h = np.array([0.0, 100.0, 400.0, -100.0])
    by_hand = [
        0.7,
        0.7 - rho * p.body.mass * G * 100.0 / e,
        p.battery.soc_min,  # 400 m of potential energy is more than the window holds
        0.7,  # below the start: nothing is known about a climb to come
    ]
    np.testing.assert_allclose(ref.values(h), by_hand, rtol=1e-12)
    assert [ref.value(float(x)) for x in h] == list(ref.values(h))  # the same arithmetic
    assert 0.3 < by_hand[1] < 0.7
    assert ConstantReference(0.7).values(h).tolist() == [0.7] * 4


def test_the_recoverable_share_lies_below_the_drive_efficiencies() -> None:
    """ρ = chemical energy into the battery / potential energy released on a steady descent:
    below the product of the gearbox and converter efficiencies (the motor, the battery's
    resistance and the road load take more), above zero; steeper descents at the same speed
    lose a smaller share to the road load."""
    p = PT.params
    eta = p.transmission.efficiency * p.converter_efficiency
    shares = [recoverable_share(PT, 50.0 / 3.6, g, 0.7) for g in (0.03, 0.05, 0.07)]
    assert all(0.0 < r < eta for r in shares)
    assert shares[0] < shares[1] < shares[2]
    # a hand estimate of the road load's part at 5 %: the shaft sees m g v sinθ − F_road v
    th = math.atan(0.05)
    v = 50.0 / 3.6
    d = PT.demand(v, 0.0, -th)
    released = p.body.mass * G * v * math.sin(th)
    shaft = -float(np.asarray(d.shaft_torque * d.shaft_speed).reshape(-1)[0])
    assert shares[1] < shaft / released < 1.0


def test_aecms_terrain_equals_aecms_on_a_flat_road() -> None:
    flat = cycles.observed(scenario_cycle(1))
    assert np.all(flat.slope == 0.0)
    a = run_scenario(flat, PT, "aecms")
    b = run_scenario(flat, PT, "aecms-terrain")
    assert np.array_equal(a.soc, b.soc) and np.array_equal(a.beta, b.beta)
    assert np.array_equal(a.motor_torque, b.motor_torque)


@pytest.mark.slow
def test_aecms_terrain_numba_equals_numpy_on_a_hilly_road(monkeypatch: pytest.MonkeyPatch) -> None:
    c = cycles.observed(scenario_cycle(1, road="closed")).window(0, 1200)
    runs = {}
    for backend in kernels.BACKENDS:
        monkeypatch.setenv(kernels.ENV, backend)
        runs[backend] = run_scenario(c, PT, "aecms-terrain")
    a, b = runs["numba"], runs["numpy"]
    assert np.array_equal(a.beta, b.beta) and np.array_equal(a.soc, b.soc)
    # the reference moved: the run differs from aecms's on this road
    monkeypatch.setenv(kernels.ENV, "numba")
    plain = run_scenario(c, PT, "aecms")
    assert not np.array_equal(plain.beta, a.beta)


def test_terrain_reference_needs_the_vehicle_mass() -> None:
    from test.core.ems.fakes import FakePowertrain

    with pytest.raises(ValueError, match="vehicle mass"):
        terrain_reference(FakePowertrain(), 0.7, 10.0, 0.05)
    assert isinstance(terrain_reference(PT, 0.7, 10.0, 0.05), TerrainReference)
    p = load_ecms_params()
    assert replace(p.feedback).terrain_grade == 0.05


def test_the_ecms_nodes_step_reproduces_the_offline_aecms_terrain_run() -> None:
    """The ecms node's step (``EmsSequencer``) integrates the altitude from the demand samples
    as the offline run does: the same β per sample on a hilly road, the plant's SoC fed back."""
    from hev_ecms_ros.core.onboard import EmsSequencer, OnboardEms, Split, UpdateSchedule
    from hev_ecms_ros.core.powertrain.plant_model import Plant

    c = cycles.observed(scenario_cycle(1, road="closed")).window(0, 600)
    offline = run_scenario(c, PT, "aecms-terrain")
    p = load_ecms_params()
    seq = EmsSequencer(
        OnboardEms(PT, p, 0.7, c.dt, "aecms-terrain"),
        UpdateSchedule(900.0, c.dt, p.predictive.base_seed, min_steps=1),
        predictive=False,
    )
    plant = Plant(PT, 0.7, c.dt)
    betas = []
    accel = c.accel
    for k in range(c.n_samples):
        ns = k * 1_000_000_000  # 1 s samples from t = 0
        (ev,) = [e for e in seq.add_demand(ns, c.time[k], c.speed[k], accel[k], c.slope[k])]
        assert isinstance(ev, Split)
        betas.append(ev.beta)
        d = PT.demand_sample(c.speed[k], accel[k], c.slope[k])
        plant.step(d.shaft_speed, d.shaft_torque, ev.split.motor_torque)
        seq.add_soc(ns, c.time[k], plant.soc)
    assert np.array_equal(np.array(betas), offline.beta)


def test_the_reference_altitude_is_the_lowest_so_far_by_hand() -> None:
    from hev_ecms_ros.core.ems.feedback import height_above_lowest

    h = np.array([0.0, 50.0, -20.0, 30.0, -40.0, -10.0])
    assert height_above_lowest(h).tolist() == [0.0, 50.0, 0.0, 50.0, 0.0, 30.0]


def test_the_reserve_is_the_discharge_at_the_current_limit_by_hand() -> None:
    """The floor of the reference: soc_min + I_max·t / (3600 Q), with I_max = 100 A and
    Q = 6 Ah of config/vehicle.yaml: 55 s give 100·55 / 21600 = 0.254630 of SoC. Above a
    climb that asks more than the window holds, the reference sits at that floor; below it,
    the reserve changes nothing."""
    from hev_ecms_ros.core.ems.feedback import terrain_reserve_soc

    b = PT.params.battery
    assert (b.max_discharge_current, b.capacity_ah, b.soc_min) == (100.0, 6.0, 0.3)
    assert terrain_reserve_soc(PT, 55.0) == pytest.approx(100.0 * 55.0 / 21600.0, rel=1e-12)
    assert terrain_reserve_soc(PT, 0.0) == 0.0
    plain = terrain_reference(PT, 0.7, 50.0 / 3.6, 0.05)
    kept = terrain_reference(PT, 0.7, 50.0 / 3.6, 0.05, 55.0)
    floor = 0.3 + 100.0 * 55.0 / 21600.0
    assert kept.soc_min == pytest.approx(floor, rel=1e-12)
    assert kept.soc_per_m == plain.soc_per_m
    # 10 m: 1.3 pp below x_1, above the floor either way; 400 m: the floor
    h = np.array([0.0, 10.0, 400.0])
    np.testing.assert_allclose(kept.values(h)[:2], plain.values(h)[:2], rtol=0, atol=0)
    assert kept.values(h)[2] == pytest.approx(floor, rel=1e-12)
    assert plain.values(h)[2] == 0.3
    # a reserve beyond the target never raises the reference above x_1
    assert terrain_reference(PT, 0.7, 50.0 / 3.6, 0.05, 3600.0).values(h).tolist() == [0.7] * 3


def test_the_reserve_covers_a_climb_the_engine_alone_cannot_drive() -> None:
    """A steady 8 % climb at 75 km/h (the pass road's steepest stretches at its speed) with
    the kick-down counting on engine + motor (``kick_down_counts_motor: true``; the default
    takes fourth, where the engine alone delivers): fifth's engine at full load falls short
    of the demand, so a pack held at the window's bottom gives a shortfall at every sample.
    From the configured reserve's floor the pack covers the motor's share for at least as long
    as the hand figure of the reserve over the motor's chemical power says."""
    from hev_ecms_ros.core.ems.feedback import terrain_reserve_soc
    from hev_ecms_ros.core.powertrain.plant_model import Plant

    pt = with_kick_down_counting_motor(PT)
    th = math.atan(0.08)
    d = pt.demand_sample(75.0 / 3.6, 0.0, th)
    drive = pt.drive_capability
    full = float(drive.engine_max_torque(np.array([d.shaft_speed]))[0])
    need = d.shaft_torque - full  # what the motor must add
    assert need > 0.0  # the engine alone cannot drive this climb in this gear
    p = load_ecms_params()
    floor = 0.3 + terrain_reserve_soc(pt, p.feedback.terrain_reserve)
    r = pt.evaluate(d.shaft_speed, d.shaft_torque, need, floor, 1.0)
    chem = float(np.asarray(r.chemical_power).reshape(-1)[0])  # W drawn from the pack
    b = pt.params.battery
    # hand figure of the time the reserve lasts: V_oc at the window's bottom, the lowest on
    # the way down, gives the most current for this chemical power (a lower bound)
    energy = float(battery.open_circuit_voltage(b, 0.3)) * b.capacity_ah * 3600.0
    seconds = int((floor - 0.3) * energy / chem)
    assert seconds > 30
    cases = ((0.3, 1, True), (floor, seconds, False), (floor, 3 * seconds, True))
    for soc0, n, expect_short in cases:
        plant = Plant(pt, soc0, 1.0)
        short = []
        for _ in range(n):
            step = plant.step(d.shaft_speed, d.shaft_torque, need)
            short.append(not bool(np.asarray(step.feasible).reshape(-1)[0]))
            if short[-1]:  # the pack is at its floor: the motor's share cannot be drawn
                break
        assert any(short) == expect_short, (soc0, n)


@pytest.mark.slow
def test_aecms_terrain_meets_the_demand_on_a_validation_case() -> None:
    """Scenario 2 on the pass road (not the case the reserve was tuned on): with the terrain
    term the SoC reaches the window's bottom region, yet no sample goes short, as none does
    for aecms; without the reserve the same run goes short (the test can fail)."""
    c = cycles.observed(scenario_cycle(2, road="pass"))
    plain = run_scenario(c, PT, "aecms")
    kept = run_scenario(c, PT, "aecms-terrain")
    assert plain.shortfall_count == 0 and kept.shortfall_count == 0
    assert kept.soc.min() < plain.soc.min() - 0.05  # the terrain term did lower the SoC
    p = load_ecms_params()
    bare = replace(p, feedback=replace(p.feedback, terrain_reserve=0.0))
    assert run_scenario(c, PT, "aecms-terrain", params=bare).shortfall_count > 0
