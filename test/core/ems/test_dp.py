"""DP against exhaustive search, and DP as the lower bound of the causal strategies."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from hev_ecms_ros.core.ems import (
    DpParams,
    FeedbackLaw,
    build_candidates,
    load_ecms_params,
    simulate_fixed_beta,
    simulate_per_sample,
    solve_beta,
    solve_dp,
)
from test.core.ems.fakes import FakePowertrain, short_cycle


class GridFriendlyPowertrain(FakePowertrain):
    """Battery whose SoC moves by exact multiples of 0.01 per 10 N·m of motor torque.

    With such a battery DP on a 0.01 grid has no interpolation error, so it must equal an
    exhaustive search over all candidate sequences.
    """

    def evaluate(self, shaft_speed, shaft_torque, motor_torque, soc, dt=1.0):
        r = super().evaluate(shaft_speed, shaft_torque, motor_torque, soc, dt)
        m = np.asarray(r.motor_torque)
        s = np.asarray(soc, dtype=np.float64)
        s_next = np.round((s - 0.001 * m) * 100.0) / 100.0  # 10 N·m -> 0.01 SoC exactly
        feas = (np.asarray(r.violation) & (1 | 2 | 16)) == 0  # torque/direction limits only
        feas = feas & (s_next >= 0.4 - 1e-12) & (s_next <= 0.6 + 1e-12)
        return replace(
            r,
            soc_next=s_next,
            feasible=feas,
            violation=np.where(feas, 0, np.asarray(r.violation) | 8),
        )

    def motor_torque_limits(self, shaft_speed):
        w = np.asarray(shaft_speed, dtype=np.float64)
        return np.full(w.shape, -20.0), np.full(w.shape, 20.0)


@pytest.mark.slow
def test_dp_equals_exhaustive_search_on_a_tiny_problem():
    pt = GridFriendlyPowertrain()
    shaft_speed = np.array([200.0, 250.0, 150.0, 300.0, 220.0])
    shaft_torque = np.array([40.0, 15.0, -18.0, 60.0, 10.0])
    d = pt.demand(np.zeros(5), np.zeros(5), np.zeros(5))
    d = replace(d, shaft_speed=shaft_speed, shaft_torque=shaft_torque)
    params = DpParams(
        soc_min=0.40,
        soc_max=0.60,
        soc_step=0.01,
        n_candidates=5,
        terminal="hard",
        penalty_j_per_soc=1e8,
        shortfall_j_per_j=1e3,
        price_shortfall="avoidable",
    )
    dp = solve_dp(pt, d, 0.50, params)
    # exhaustive: every sequence of candidates, through the exact plant, ending at 0.50
    cands = build_candidates(pt, shaft_speed, shaft_torque, 5).motor_torque
    best = np.inf
    for seq in itertools.product(range(cands.shape[1]), repeat=5):
        soc, fuel, ok = 0.50, 0.0, True
        for k, c in enumerate(seq):
            r = pt.evaluate(shaft_speed[k], shaft_torque[k], cands[k, c], soc)
            if not bool(r.feasible):
                ok = False
                break
            fuel += float(r.fuel_power)
            soc = float(r.soc_next)
        if ok and abs(soc - 0.50) <= 0.01 + 1e-9:
            best = min(best, fuel)
    assert np.isfinite(best)
    assert dp.fuel_energy == pytest.approx(best, rel=1e-12)
    assert dp.cost_to_go0 == pytest.approx(best, rel=1e-9)
    assert abs(dp.terminal_soc - 0.50) <= 0.01 + 1e-9


@pytest.fixture(scope="module")
def setup():
    pt = FakePowertrain()
    c = short_cycle(400)
    d = pt.demand(c.speed, c.accel, c.slope)
    p = load_ecms_params()
    dp_params = replace(p.dp, soc_min=0.40, soc_max=0.88, soc_step=0.002)
    return pt, d, p, dp_params


def test_dp_hits_the_terminal_constraint(setup):
    pt, d, _p, dpp = setup
    dp = solve_dp(pt, d, 0.70, dpp)
    assert abs(dp.terminal_soc - 0.70) <= dpp.soc_step
    assert not dp.shortfall.any()
    # the forward pass is a real model trajectory: re-running its torques reproduces SoC
    r = pt.evaluate(d.shaft_speed, d.shaft_torque, dp.motor_torque, dp.soc[:-1])
    np.testing.assert_allclose(np.asarray(r.soc_next), dp.soc[1:], atol=1e-15)


def _fuel_j(run) -> float:
    return float(np.sum(np.asarray(run.result.fuel_power)))


@pytest.mark.slow
def test_no_causal_strategy_beats_dp(setup):
    """Comparison at equal terminal SoC: DP is re-solved with each strategy's own end SoC.

    The grid interpolation makes DP exact only to O(grid step); the allowed slack is the fuel
    value of half a grid step of SoC (0.0005 × Q × Voc × β), stated, not tuned.
    """
    pt, d, p, dpp = setup
    runs = {}
    sol = solve_beta(pt, d, 0.70, params=p.ecms)
    runs["ecms-opt"] = sol.run
    for beta in (sol.beta - 0.1, sol.beta + 0.1):
        runs[f"beta={beta:.3f}"] = simulate_fixed_beta(
            pt, d, 0.70, beta, n_candidates=p.ecms.n_candidates
        )
    law = FeedbackLaw(0.70, 20.0, 0.0, *p.ecms.beta_limits)
    mt, _, soc = simulate_per_sample(
        pt, d, 0.70, lambda k, s: law.beta(2.8, s, 0.0), n_candidates=p.ecms.n_candidates
    )
    r = pt.evaluate(d.shaft_speed, d.shaft_torque, mt, soc[:-1])
    runs["aecms"] = type("R", (), {"result": r, "terminal_soc": soc[-1]})()
    for name, run in runs.items():
        end = float(run.terminal_soc)
        dp = solve_dp(pt, d, 0.70, dpp, target_soc=round(end / dpp.soc_step) * dpp.soc_step)
        # bring both to the strategy's own end SoC with the same linear value of SoC
        value = 3.0 * 6.0 * 3600.0 * 249.0  # J fuel per unit SoC, β≈3 × Q·Voc
        dp_fuel = dp.fuel_energy + value * (end - dp.terminal_soc)
        slack = value * dpp.soc_step / 2
        assert dp_fuel <= _fuel_j(run) + slack, name


def test_dp_rejects_bad_grid(setup):
    pt, d, _p, dpp = setup
    with pytest.raises(ValueError, match="outside the DP SoC grid"):
        solve_dp(pt, d, 0.95, dpp)


def test_overload_power_is_the_work_beyond_the_engines_full_load():
    """By hand on the real powertrain at 300 rad/s: an engine-only split 20 N·m above the
    full-load torque delivers 20 N·m × 300 rad/s = 6 kW beyond it; a split within it none."""
    from hev_ecms_ros.core.ems.dp import overload_power
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params

    pt = Powertrain(load_vehicle_params())
    w = 300.0
    full = float(pt.engine_max_torque(np.array([w]))[0])
    r = pt.evaluate(np.array([w, w]), np.array([full + 20.0, full - 5.0]), 0.0, 0.6)
    assert list(np.asarray(r.feasible)) == [False, True]
    np.testing.assert_allclose(overload_power(pt, r), [20.0 * w, 0.0], rtol=1e-12, atol=1e-9)


@pytest.mark.slow
def test_dp_delivers_the_demand_where_a_feasible_path_exists():
    """200 s of the climb of scenario 1 on the pass route from 42.95 % down to 31.1 %, with
    the kick-down counting on engine + motor (``kick_down_counts_motor: true``: the climb's
    gears need the motor's assist; the default's engine-alone gears leave nothing short):
    priced at fuel alone (a vanishing shortfall price) DP drives the engine past its full load
    in 44 samples with the pack at its floor; at the config's price it keeps enough charge for
    the climb's steepest part and goes short nowhere, paying fuel for it (the stage cost is
    fuel plus the price of undelivered work, so the fuel-only optimum is cheaper in fuel)."""
    from hev_ecms_ros.core import cycles
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.scenario import scenario_cycle
    from test.core.powertrain.models import with_kick_down_counting_motor

    pt = with_kick_down_counting_motor(Powertrain(load_vehicle_params()))
    p = load_ecms_params().dp
    c = cycles.observed(scenario_cycle(1, road="pass"))
    a, b = 1550, 1750
    d = pt.demand(c.speed[a:b], c.accel[a:b], c.slope[a:b])
    fuel_only = solve_dp(pt, d, 0.4295, replace(p, shortfall_j_per_j=1e-9), target_soc=0.311)
    priced = solve_dp(pt, d, 0.4295, p, target_soc=0.311)
    assert int(fuel_only.shortfall.sum()) == 44
    assert not priced.shortfall.any()
    assert abs(priced.terminal_soc - 0.311) <= p.soc_step
    assert priced.fuel_energy > fuel_only.fuel_energy


# a standstill sample drains the pack by the aux load alone: 300 W (config/vehicle.yaml) at the
# pack's open-circuit voltage, 229-253 V over the 30-90 % window, and Q = 6 Ah; the I²R term
# adds below 1 % (a 0.1 Ω pack at 1.3 A: 0.17 W)
_AUX_W, _VOC_LO, _VOC_HI, _Q_AS = 300.0, 229.0, 253.0, 6.0 * 3600.0


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_dp_floor_does_not_climb_through_a_long_standstill(
    backend: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """120 s at standstill on the reference grid (0.05 %): the pack drains ~0.06 pp of SoC per
    second while a grid step is 0.05 pp. From 31 % it ends near 30.27 %, inside the window, so
    DP must find that trajectory; under the rule "∞ next to an ∞ node" the lowest finite node
    climbed one step per sample (30 % + 120 × 0.05 % = 36 % at the start) and DP refused 31 %.
    From 30.33 % (half the drain's lower bound above the floor) the pack would leave the window:
    DP must still refuse it."""
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params

    monkeypatch.setenv("HEV_ECMS_KERNELS", backend)
    pt = Powertrain(load_vehicle_params())
    n = 120
    d = pt.demand(np.zeros(n), np.zeros(n), np.zeros(n))
    dpp = load_ecms_params().dp
    assert dpp.soc_step == 0.0005 and dpp.soc_min == 0.30
    drain_lo, drain_hi = n * _AUX_W / (_VOC_HI * _Q_AS), 1.01 * n * _AUX_W / (_VOC_LO * _Q_AS)
    assert 0.31 - drain_hi > 0.30 > 0.30 + 0.5 * drain_lo - drain_lo
    dp = solve_dp(pt, d, 0.31, dpp)
    assert 0.31 - drain_hi <= dp.terminal_soc <= 0.31 - drain_lo
    assert dp.soc.min() >= 0.30 and not dp.shortfall.any()
    assert dp.fuel_energy == 0.0  # stop-start: no fuel at standstill
    with pytest.raises(ValueError, match="no admissible trajectory"):
        solve_dp(pt, d, 0.30 + 0.5 * drain_lo, dpp)


def test_keep_freed_blocks_lets_repeated_plans_reuse_their_memory():
    """ems.heap: four 1 MB arrays allocated and freed over and over (a plan's tables) cost
    each round fresh pages from the kernel with glibc's default thresholds (4 MB / 4 kB pages:
    ~1000 page faults) and none once keep_freed_blocks has raised them. In a child process:
    the setting is process-wide."""
    import subprocess
    import sys

    code = (
        "import resource\n"
        "import numpy as np\n"
        "from hev_ecms_ros.core.ems.heap import keep_freed_blocks\n"
        "def per_round():\n"
        "    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt\n"
        "    for _ in range(20):\n"
        "        blocks = [np.ones(131072) for _ in range(4)]\n"
        "        del blocks\n"
        "    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / 20\n"
        "per_round()\n"
        "before = per_round()\n"
        "ok = keep_freed_blocks()\n"
        "per_round()\n"
        "print(ok, before, per_round())\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    ).stdout.split()
    if out[0] != "True":
        pytest.skip("not glibc: keep_freed_blocks has no thresholds to set")
    before, after = float(out[1]), float(out[2])
    assert before > 500  # 4 MB of fresh pages per round
    assert after < 10


def _demand_with_an_overload(pt, n: int = 121, at: int = 60):
    """``n`` samples at 300 rad/s of the shaft: 60 N·m (the engine alone delivers it), but
    260 N·m at sample ``at``."""
    torque = np.full(n, 60.0)
    torque[at] = 260.0
    d = pt.demand(np.zeros(n), np.zeros(n), np.zeros(n))
    return replace(d, shaft_speed=np.full(n, 300.0), shaft_torque=torque)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_dp_buys_no_soc_to_shrink_a_shortfall_no_soc_avoids(
    backend: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """One sample that no split delivers at any SoC: the motor would have to give the shaft
    (260 N·m − the engine's full load) × 300 rad/s, more than the pack's terminal power can be
    at any SoC of the window (at most I_max × the highest V_oc, before the converter's loss),
    yet the best effort's motor torque grows with the SoC (the pack's power limit through
    V_oc and R). Priced at every shortfall sample (``every``), DP charges the pack before
    that sample to shrink the overload and burns > 2 % more fuel for it; priced only where a
    path avoids the shortfall (``avoidable``, the config's), it does not, and it is then not
    above ecms-opt (β_opt) at equal terminal SoC, where the old rule is."""
    from hev_ecms_ros.core import report
    from hev_ecms_ros.core.ems.beta import solve_beta_opt
    from hev_ecms_ros.core.ems.dp import overload_power
    from hev_ecms_ros.core.powertrain import Powertrain, battery, load_vehicle_params

    monkeypatch.setenv("HEV_ECMS_KERNELS", backend)
    pt = Powertrain(load_vehicle_params())
    p = load_ecms_params()
    assert p.dp.price_shortfall == "avoidable"
    d = _demand_with_an_overload(pt)
    b = pt.params.battery
    grid = np.arange(p.dp.soc_min, p.dp.soc_max + 1e-12, p.dp.soc_step)
    motor_shaft_w = (260.0 - float(pt.engine_max_torque(np.array([300.0]))[0])) * 300.0
    pack_max_w = b.max_discharge_current * float(np.max(battery.open_circuit_voltage(b, grid)))
    assert motor_shaft_w / pt.params.converter_efficiency > pack_max_w * 1.1

    new = solve_dp(pt, d, 0.6, p.dp)
    old = solve_dp(pt, d, 0.6, replace(p.dp, price_shortfall="every"))
    for r in (new, old):
        assert np.flatnonzero(r.unavoidable).tolist() == [60]
        assert np.flatnonzero(r.shortfall).tolist() == [60]
        assert abs(r.terminal_soc - 0.6) <= p.dp.soc_step
    over_new = float(overload_power(pt, new.result)[60])
    over_old = float(overload_power(pt, old.result)[60])
    assert over_old < over_new  # the old rule shrinks the overload ...
    assert old.soc[60] > new.soc[60] + 0.03  # ... by charging the pack before it ...
    assert old.fuel_energy > 1.02 * new.fuel_energy  # ... and pays fuel for it

    # against ecms-opt, DP re-solved for its terminal SoC (rounded to the grid, the rest priced
    # at β_opt), with the fuel value of half a grid step as slack (test_run's comparison)
    ecms = solve_beta_opt(pt, d, 0.6, p.ecms)
    lhv = pt.params.engine.lower_heating_value
    ecms_kg = float(np.sum(np.asarray(ecms.run.result.fuel_power))) / lhv
    kg_per_soc = report.fuel_kg_per_soc(pt, 0.6, ecms.beta)
    slack = kg_per_soc * p.dp.soc_step / 2
    target = round(ecms.run.terminal_soc / p.dp.soc_step) * p.dp.soc_step
    kg = {}
    for rule in ("avoidable", "every"):
        r = solve_dp(pt, d, 0.6, replace(p.dp, price_shortfall=rule), target_soc=target)
        kg[rule] = r.fuel_energy / lhv + kg_per_soc * (ecms.run.terminal_soc - r.terminal_soc)
    assert kg["avoidable"] <= ecms_kg + slack
    assert kg["every"] > ecms_kg + slack


@pytest.mark.parametrize("step", [0.0005, 0.004])
def test_grid_step_is_the_plants_battery_step_up_to_rounding(step: float) -> None:
    """DP's node step (dp.grid_step: eq. 16 in its textbook form with 1/(2R) per node, eq. 17
    in grid positions) against the plant's battery step (battery.current, battery.soc_next and
    evaluate's violation rules) at every node of the window's grid, for terminal powers over
    the pack's whole range and beyond its maximum power: the same violation bits, and next
    positions within the bound of their rounding, by hand: the root's cancellation
    |ΔI| <= u·V_oc/(2R) + 8u·|I| (u = 2⁻⁵³), c·|ΔI| as a position (c = dt/(3600·Q·step)),
    plus a few roundings of each position (8u·(nodes + 1/step))."""
    from hev_ecms_ros.core.ems.dp import grid_step
    from hev_ecms_ros.core.powertrain import Powertrain, Violation, load_vehicle_params
    from hev_ecms_ros.core.powertrain import battery as bat

    pt = Powertrain(load_vehicle_params())
    b = pt.params.battery
    g = int(np.floor((b.soc_max - b.soc_min) / step + 1e-9)) + 1
    grid = b.soc_min + step * np.arange(g, dtype=np.float64)
    rng = np.random.default_rng(7)
    p_b = np.concatenate((rng.uniform(-60e3, 60e3, 400), [-300.0, 0.0, 1e-3, -1e-3, 80e3]))
    s = grid[:, None]
    voc = np.interp(s, b.soc_breakpoints, b.open_circuit_voltage)
    r_dis = np.interp(s, b.soc_breakpoints, b.resistance_discharge)
    r_chg = np.interp(s, b.soc_breakpoints, b.resistance_charge)
    p_tot = p_b[None, :] + pt.params.aux_power
    rr = np.where(p_tot > 0.0, r_dis, r_chg)
    i_plant, ok = bat.current(voc, rr, p_tot)
    soc_plant = bat.soc_next(b, s, i_plant, 1.0)
    pos_plant = (soc_plant - b.soc_min) / step
    nodes = np.arange(g, dtype=np.float64)[:, None]
    pos, bits = grid_step(pt, p_b[None, :], s, nodes, 1.0, b.soc_min, step)
    u = 2.0**-53
    c = 1.0 / (3600.0 * b.capacity_ah * step)
    bound = c * (u * voc / (2.0 * rr) + 8 * u * np.abs(i_plant)) + 8 * u * (g + 1.0 / step)
    assert ok.any() and not ok.all()  # powers beyond the pack's maximum power are in the set
    assert np.all(np.abs(pos - pos_plant)[ok] <= bound[ok])
    i_dis, i_chg = bat.current_limits(b, voc, r_dis, r_chg)
    plant_bits = (
        ((i_plant > i_dis + 1e-9) | (i_plant < -i_chg - 1e-9)) * int(Violation.BATTERY_CURRENT)
        + (~ok) * int(Violation.BATTERY_POWER)
        + (
            ((soc_plant < b.soc_min) & (soc_plant < s))
            | ((soc_plant > b.soc_max) & (soc_plant > s))
        )
        * int(Violation.SOC_LIMIT)
    )
    for bit in (Violation.BATTERY_CURRENT, Violation.SOC_LIMIT):  # both rules are exercised
        assert np.any(plant_bits & int(bit))
    # beyond the maximum power both set BATTERY_POWER (infeasible either way); the plant then
    # reports the maximum-power current and its bits, the node step a current of 0
    np.testing.assert_array_equal(bits[ok], plant_bits[ok])
    assert np.all(bits[~ok] & plant_bits[~ok] & int(Violation.BATTERY_POWER))
