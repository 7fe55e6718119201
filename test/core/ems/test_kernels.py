"""The compiled kernels against the numpy reference: same physics bit for bit, same choices,
fuel and SoC (to 1e-9) on the scenarios and on generated demands, the switch."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core import cycles
from hev_ecms_ros.core.ems import (
    build_candidates,
    ecms_step,
    kernels,
    load_ecms_params,
    simulate_fixed_beta,
    solve_beta_opt,
    solve_dp,
    split_sample,
)
from hev_ecms_ros.core.ems.candidates import battery_flags
from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
from hev_ecms_ros.core.scenario import scenario_cycle
from test.core.powertrain.models import with_kick_down_counting_motor

PT = Powertrain(load_vehicle_params())
# the kick-down counting on engine + motor: the pass route's climb stays in gears where the
# engine alone falls short, so a pack near the window's bottom leaves best efforts to price
PT_WITH_MOTOR = with_kick_down_counting_motor(PT)
COSTS = ("electrochemical", "terminal")


def _map_powertrain() -> Powertrain:
    p = PT.params
    return Powertrain(
        replace(
            p,
            engine=replace(p.engine, fuel_model="map"),
            motor=replace(p.motor, loss_model="map"),
        )
    )


PT_MAP = _map_powertrain()


def both(fn: Callable[[], Any]) -> tuple[Any, Any]:
    """``fn()`` with the kernels, then with the numpy reference."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(kernels.ENV, "numba")
        fast = fn()
        mp.setenv(kernels.ENV, "numpy")
        ref = fn()
    return fast, ref


@pytest.fixture(autouse=True)
def _numba_default(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.setenv(kernels.ENV, "numba")
    yield


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    which=st.sampled_from(["fit", "map"]),
)
def test_compiled_evaluate_equals_powertrain_evaluate_bit_for_bit(seed: int, which: str) -> None:
    pt = PT if which == "fit" else PT_MAP
    rng = np.random.default_rng(seed)
    n = 400
    w = np.where(rng.random(n) < 0.1, 0.0, rng.uniform(0.0, 800.0, n))
    ts = np.where(rng.random(n) < 0.05, 0.0, rng.uniform(-400.0, 500.0, n))
    tm = np.where(rng.random(n) < 0.2, ts, rng.uniform(-250.0, 250.0, n))
    s = np.where(rng.random(n) < 0.1, rng.choice([0.0, 0.3, 0.9, 1.0], n), rng.random(n))
    ref = pt.evaluate(w, ts, tm, s, 1.0)
    fast = kernels.evaluate(kernels.pack(pt), w, ts, tm, s, 1.0)
    for f in ref.__dataclass_fields__:
        a = np.broadcast_to(np.asarray(getattr(ref, f)), (n,))
        b = np.asarray(getattr(fast, f))
        np.testing.assert_array_equal(b, a, err_msg=f)


def _assert_same_run(fast: Any, ref: Any) -> None:
    np.testing.assert_array_equal(fast.motor_torque, ref.motor_torque)
    np.testing.assert_allclose(fast.soc, ref.soc, rtol=0.0, atol=1e-9)
    fuel_f = float(np.sum(fast.result.fuel_rate))
    fuel_r = float(np.sum(ref.result.fuel_rate))
    assert fuel_f == pytest.approx(fuel_r, rel=1e-9, abs=1e-12)
    np.testing.assert_array_equal(fast.shortfall, ref.shortfall)
    for f in ref.result.__dataclass_fields__:  # every field of the chosen splits' evaluation
        np.testing.assert_allclose(
            np.asarray(getattr(fast.result, f), dtype=np.float64),
            np.asarray(getattr(ref.result, f), dtype=np.float64),
            rtol=1e-12,
            atol=1e-9,
            err_msg=f,
        )


@pytest.mark.parametrize(
    ("scenario", "road", "n"),
    [(1, "flat", 3601), (2, "flat", 1200), (1, "closed", 1800)],
)
@pytest.mark.slow
@pytest.mark.parametrize("cost", COSTS)
def test_fixed_beta_run_equals_reference_on_the_scenarios(
    scenario: int, road: str, n: int, cost: str
) -> None:
    c = cycles.observed(scenario_cycle(scenario, road=road))
    d = PT.demand(c.speed[:n], c.accel[:n], c.slope[:n])
    for beta in (2.6, 2.93, 3.4):  # below, near and above the charge-sustaining β
        fast, ref = both(lambda b=beta: simulate_fixed_beta(PT, d, 0.7, b, cost=cost))
        _assert_same_run(fast, ref)


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    soc0=st.floats(0.32, 0.88),
    beta=st.floats(1.0, 6.0),
    cost=st.sampled_from(COSTS),
    which=st.sampled_from(["fit", "map"]),
)
def test_fixed_beta_run_equals_reference_on_generated_demands(
    seed: int, soc0: float, beta: float, cost: str, which: str
) -> None:
    pt = PT if which == "fit" else PT_MAP
    rng = np.random.default_rng(seed)
    n = 150
    speed = np.clip(np.cumsum(rng.normal(0.0, 1.5, n)) + rng.uniform(0, 20), 0.0, 45.0)
    speed[rng.random(n) < 0.1] = 0.0
    slope = rng.uniform(-0.1, 0.1, n)
    d = pt.demand(speed, np.gradient(speed), slope)
    fast, ref = both(lambda: simulate_fixed_beta(pt, d, soc0, beta, cost=cost))
    _assert_same_run(fast, ref)
    # one sample at a time (the per-sample step of the onboard strategies)
    cands = build_candidates(pt, d.shaft_speed, d.shaft_torque, 61)
    for k in rng.integers(0, n, 10):
        row = cands.rows(int(k), int(k) + 1)
        s = float(ref.soc[k])
        f1, r1 = both(lambda r=row, s=s: split_sample(pt, r, s, beta, 1.0, cost))
        assert f1[0] == r1[0] and f1[2] == r1[2]
        assert f1[1] == pytest.approx(r1[1], abs=1e-15)


@settings(max_examples=20, deadline=None)
@given(
    w=st.floats(0.0, 700.0) | st.just(0.0),
    t=st.floats(-400.0, 500.0),
    soc=st.floats(0.0, 1.0),
    beta=st.floats(0.5, 8.0),
    cost=st.sampled_from(COSTS),
)
def test_node_step_equals_reference(w: float, t: float, soc: float, beta: float, cost: str) -> None:
    d = PT.demand(0.0, 0.0, 0.0)
    d = replace(d, shaft_speed=np.float64(w), shaft_torque=np.float64(t))
    fast, ref = both(lambda: ecms_step(PT, d, soc, beta, 61, 1.0, cost))
    for f in ref.__dataclass_fields__:
        np.testing.assert_array_equal(
            np.asarray(getattr(fast, f)).reshape(-1), np.asarray(getattr(ref, f)).reshape(-1), f
        )


def test_beta_opt_equals_reference_on_a_stretch() -> None:
    p = load_ecms_params().ecms
    c = cycles.observed(scenario_cycle(1))
    # 1000 s: on the first 900 s the terminal SoC is a step function of β (4 samples flip
    # across it, the first at k = 649), which no false-position step closes to the tolerance
    d = PT.demand(c.speed[:1000], c.accel[:1000], c.slope[:1000])
    fast, ref = both(lambda: solve_beta_opt(PT, d, 0.7, p))
    # the terminal SoC of the two paths differs by rounding (~1e-15: the reference's vectorised
    # trajectory), so the false-position steps may differ by as much: both must converge to
    # the same tolerance, and the kernel's run at its β must be the reference's run at that β
    assert fast.converged and ref.converged
    assert abs(fast.terminal_soc - 0.7) <= p.soc_tolerance
    assert fast.beta == pytest.approx(ref.beta, rel=1e-3)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(kernels.ENV, "numpy")
        at_fast_beta = simulate_fixed_beta(PT, d, 0.7, fast.beta, cost=p.cost)
    _assert_same_run(fast.run, at_fast_beta)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("road", "samples", "soc0", "target", "pt"),
    [
        ("closed", (0, 400), 0.7, None, PT),
        ("pass", (1550, 1750), 0.4295, 0.311, PT_WITH_MOTOR),
    ],
    ids=["closed", "climb-at-the-floor"],
)
def test_dp_equals_reference_on_a_stretch(
    road: str, samples: tuple[int, int], soc0: float, target: float | None, pt: Powertrain
) -> None:
    """Also on the pass route's climb towards the window's bottom with the kick-down counting
    on engine + motor, where the backward pass prices best efforts beyond the engine's full
    load (dp.shortfall_j_per_j)."""
    p = load_ecms_params().dp
    c = cycles.observed(scenario_cycle(1, road=road))
    a, b = samples
    d = pt.demand(c.speed[a:b], c.accel[a:b], c.slope[a:b])
    fast, ref = both(lambda: solve_dp(pt, d, soc0, p, target_soc=target))
    np.testing.assert_array_equal(fast.motor_torque, ref.motor_torque)
    np.testing.assert_array_equal(fast.soc, ref.soc)
    assert fast.cost_to_go0 == ref.cost_to_go0 and fast.fuel_energy == ref.fuel_energy


@pytest.mark.parametrize("rule", ["avoidable", "every"])
def test_dp_equals_reference_where_no_soc_avoids_a_shortfall(rule: str) -> None:
    """A sample (260 N·m at 300 rad/s) that no split delivers at any SoC among samples the
    engine alone delivers: the same unavoidable samples, choices, SoC, cost-to-go and fuel on
    both paths, with the shortfall priced where a path avoids it (dp.stage_prices) or at every
    shortfall sample."""
    p = replace(load_ecms_params().dp, price_shortfall=rule)
    torque = np.full(61, 60.0)
    torque[30] = 260.0
    d = PT.demand(np.zeros(61), np.zeros(61), np.zeros(61))
    d = replace(d, shaft_speed=np.full(61, 300.0), shaft_torque=torque)
    fast, ref = both(lambda: solve_dp(PT, d, 0.6, p))
    assert np.flatnonzero(fast.unavoidable).tolist() == [30]
    np.testing.assert_array_equal(fast.unavoidable, ref.unavoidable)
    np.testing.assert_array_equal(fast.motor_torque, ref.motor_torque)
    np.testing.assert_array_equal(fast.soc, ref.soc)
    assert fast.cost_to_go0 == ref.cost_to_go0 and fast.fuel_energy == ref.fuel_energy


def _dp_stretch(
    soc_step: float,
    road: str = "descent",
    samples: tuple[int, int] = (0, 400),
    pt: Powertrain = PT,
) -> tuple[Any, ...]:
    """The DP inputs of scenario 1's samples ``samples`` on ``road`` (400 s of the descent
    route by default) on a ``soc_step`` grid, the demand of ``pt``."""
    p = replace(load_ecms_params().dp, soc_step=soc_step)
    c = cycles.observed(scenario_cycle(1, road=road))
    a, b = samples
    d = pt.demand(c.speed[a:b], c.accel[a:b], c.slope[a:b])
    cands = build_candidates(pt, d.shaft_speed, d.shaft_torque, p.n_candidates)
    pk = kernels.packed(pt)
    assert pk is not None
    table = kernels.static_table(pk, cands.shaft_speed, cands.shaft_torque, cands.motor_torque)
    g = int(np.floor((p.soc_max - p.soc_min) / p.soc_step + 1e-9)) + 1
    grid = p.soc_min + p.soc_step * np.arange(g, dtype=np.float64)
    j_end = p.penalty_j_per_soc * np.abs(grid - 0.6)
    return pk, table, kernels.dp_columns(table), grid, j_end, p


def test_dp_band_holds_the_whole_grid_values_and_a_too_narrow_band_is_reported() -> None:
    pk, table, cols, grid, j_end, p = _dp_stretch(0.001)
    flags = battery_flags(PT)
    band = kernels.dp_band(pk, table, cols, grid, 0.7, p.soc_min, p.soc_step, 1.0)
    lo, hi = band
    whole, inside_whole = kernels.dp_backward(
        pk, table, cols, grid, j_end, p.soc_min, p.soc_step, 1.0, flags,
        kernels.whole_grid(table.size, grid.size),
    )  # fmt: skip
    banded, inside = kernels.dp_backward(
        pk, table, cols, grid, j_end, p.soc_min, p.soc_step, 1.0, flags, band
    )
    assert inside_whole and inside
    # the band leaves nodes out (else this tests nothing) and starts at the cells around 70 %
    assert np.mean(hi - lo + 1) < 0.95 * grid.size
    assert lo[0] <= 399 and hi[0] >= 401
    for k in range(table.size + 1):
        np.testing.assert_array_equal(banded[k, lo[k] : hi[k] + 1], whole[k, lo[k] : hi[k] + 1])
    # a band that leaves out nodes the band's own cells need: reported, not silently wrong
    narrow = (lo.copy(), hi.copy())
    narrow[0][1:] = np.minimum(lo[1:] + 3, hi[1:])
    _, inside_narrow = kernels.dp_backward(
        pk, table, cols, grid, j_end, p.soc_min, p.soc_step, 1.0, flags, narrow
    )
    assert not inside_narrow


@pytest.mark.parametrize(
    ("road", "samples", "pt"),
    [("descent", (0, 400), PT), ("pass", (1550, 1750), PT_WITH_MOTOR)],
    ids=["descent", "climb"],
)
def test_dp_backward_table_is_the_numpy_stages_bit_for_bit(
    monkeypatch: pytest.MonkeyPatch, road: str, samples: tuple[int, int], pt: Powertrain
) -> None:
    """Every node of the compiled cost-to-go table (the runs of consecutive cells that
    _jit.dp._dp_min prices together, the nodes off the grid and the infeasible ones, and on the
    pass route's climb, with the kick-down counting on engine + motor, the best efforts with
    their shortfall price) against the numpy reference's row (dp.backward_row: its node step,
    dp.grid_step, and interpolation), row by row."""
    from hev_ecms_ros.core.ems.candidates import Candidates
    from hev_ecms_ros.core.ems.dp import _floors, backward_row

    pk, table, cols, grid, j_end, p = _dp_stretch(0.001, road, samples, pt)
    n = table.size
    staged = kernels.with_stage_power(table, p.shortfall_j_per_j)
    if road == "pass":  # the climb has candidates beyond the engine's full load: priced
        assert np.any(staged.fuel_power > table.fuel_power)
    whole, inside = kernels.dp_backward(
        pk, staged, cols, grid, j_end, p.soc_min, p.soc_step, 1.0, battery_flags(pt),
        kernels.whole_grid(n, grid.size),
    )  # fmt: skip
    assert inside
    monkeypatch.setenv(kernels.ENV, "numpy")
    cands = Candidates(table.shaft_speed, table.shaft_torque, table.motor_torque)
    ptr, idx = cols
    columns = [idx[ptr[k] : ptr[k + 1]] for k in range(n)]
    fl = _floors(pt, cands, columns, grid, j_end, 1.0)
    np.testing.assert_array_equal(kernels.dp_floor(pk, table, cols, grid, j_end, 1.0), fl)
    # the floor's rule is exercised: without it (a floor above every point) nodes turn ∞
    no_floor, _ = kernels.dp_backward(
        pk, staged, cols, grid, j_end, p.soc_min, p.soc_step, 1.0, battery_flags(pt),
        kernels.whole_grid(n, grid.size), np.full(n + 1, np.inf),
    )  # fmt: skip
    if road == "descent":
        assert (np.isfinite(whole) & np.isinf(no_floor)).sum() > 100
    ref = np.empty_like(whole)
    ref[n] = j_end
    for k in range(n - 1, -1, -1):
        ref[k] = backward_row(
            pt, cands, k, grid, 1.0, columns[k], p.shortfall_j_per_j, ref[k + 1], fl[k + 1],
            p.soc_min, p.soc_step,
        )  # fmt: skip
    if road == "descent":  # all three kinds of nodes: finite, off the grid (inf) at the ends
        assert np.isfinite(ref).mean() > 0.5 and np.isinf(ref).any()
    else:  # nodes that price a shortfall: above all the fuel 200 s at 130 kW could burn
        assert np.max(ref[0]) > 200 * 130e3 / 0.2
    np.testing.assert_array_equal(whole.view(np.int64), ref.view(np.int64))


def test_dp_with_a_too_narrow_band_repeats_the_passes_over_the_whole_grid(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    p = replace(load_ecms_params().dp, soc_step=0.002)
    c = cycles.observed(scenario_cycle(1, road="descent"))
    d = PT.demand(c.speed[:300], c.accel[:300], c.slope[:300])
    band = kernels.dp_band

    def narrow(*a: Any) -> tuple[Any, Any]:
        lo, hi = band(*a)
        return lo, np.minimum(hi, lo + 1)

    monkeypatch.setattr(kernels, "dp_band", narrow)
    fast, ref = both(lambda: solve_dp(PT, d, 0.7, p))
    np.testing.assert_array_equal(fast.motor_torque, ref.motor_torque)
    np.testing.assert_array_equal(fast.soc, ref.soc)
    assert fast.cost_to_go0 == ref.cost_to_go0 and fast.costate0 == ref.costate0


def test_switch(monkeypatch: pytest.MonkeyPatch) -> None:
    assert kernels.packed(PT) is not None
    monkeypatch.setenv(kernels.ENV, "numpy")
    assert kernels.backend() == "numpy" and kernels.packed(PT) is None
    monkeypatch.setenv(kernels.ENV, "fortran")
    with pytest.raises(ValueError, match="HEV_ECMS_KERNELS: must be one of numba, numpy"):
        kernels.backend()
    monkeypatch.delenv(kernels.ENV)
    assert kernels.backend() == load_ecms_params().ecms.kernels


def test_kernel_path_rejects_bad_input_like_the_reference() -> None:
    d = PT.demand(np.array([10.0, 12.0]), np.array([0.5, 0.2]), np.zeros(2))
    with pytest.raises(ValueError, match="soc: must lie in"):
        simulate_fixed_beta(PT, d, 1.2, 2.8)
    with pytest.raises(ValueError, match="dt: must be a positive"):
        simulate_fixed_beta(PT, d, 0.7, 2.8, dt=0.0)
    with pytest.raises(ValueError, match="beta: must be finite"):
        simulate_fixed_beta(PT, d, 0.7, float("nan"))


def _random_demand(pt: Powertrain, seed: int, n: int) -> Any:
    rng = np.random.default_rng(seed)
    speed = np.clip(np.cumsum(rng.normal(0.0, 1.5, n)) + rng.uniform(0, 20), 0.0, 45.0)
    speed[rng.random(n) < 0.1] = 0.0
    return pt.demand(speed, np.gradient(speed), rng.uniform(-0.1, 0.1, n))


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), which=st.sampled_from(["fit", "map"]))
def test_table_built_in_the_kernel_equals_the_table_of_build_candidates(
    seed: int, which: str
) -> None:
    pt = PT if which == "fit" else PT_MAP
    d = _random_demand(pt, seed, 200)
    pk = kernels.pack(pt)
    fresh = kernels.static_grid(pk, d.shaft_speed, d.shaft_torque, 61)
    c = build_candidates(pt, d.shaft_speed, d.shaft_torque, 61)
    ref = kernels.static_table(pk, c.shaft_speed, c.shaft_torque, c.motor_torque)
    _assert_same_table(fresh, ref)
    # the compact rows: the SoC-independently feasible candidates in order, repeats dropped
    for k in range(0, 200, 17):
        cols = fresh.compact_row(k)[2]
        ok = np.flatnonzero(ref.violation[k] == 0)
        assert set(cols) <= set(ok) and list(cols) == sorted(cols)
        for j in set(ok) - set(cols):  # a dropped one repeats a kept one before it
            before = cols[cols < j]
            assert np.any(
                (ref.fuel_power[k, before] == ref.fuel_power[k, j])
                & (ref.battery_power[k, before] == ref.battery_power[k, j])
            )
        for a_, b_ in itertools.combinations(cols, 2):  # and no kept one repeats another
            assert (ref.fuel_power[k, a_], ref.battery_power[k, a_]) != (
                ref.fuel_power[k, b_],
                ref.battery_power[k, b_],
            )
    # the rows of a table are the table of those rows
    part = kernels.static_grid(pk, d.shaft_speed[50:120], d.shaft_torque[50:120], 61)
    _assert_same_table(fresh.rows(50, 120), part)


def _assert_same_table(a: kernels.StaticTable, b: kernels.StaticTable) -> None:
    """Equal tables: every per-row array, and row by row the compact candidates."""
    for f in a.__dataclass_fields__:
        if not f.startswith("compact_"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.compact_start.size == b.compact_start.size == a.size + 1
    for k in range(a.size):
        for x, y in zip(a.compact_row(k), b.compact_row(k), strict=True):
            np.testing.assert_array_equal(x, y, err_msg=f"compact row {k}")


@pytest.mark.parametrize("cost", COSTS)
def test_fixed_beta_run_from_given_candidates_equals_the_one_pass_run(cost: str) -> None:
    # simulate_fixed_beta runs in one pass from the demand, or over the table of candidates
    # the caller gives; both are the definition and must agree to the bit
    c = cycles.observed(scenario_cycle(2))
    d = PT.demand(c.speed[:1500], c.accel[:1500], c.slope[:1500])
    cands = build_candidates(PT, d.shaft_speed, d.shaft_torque, 61)
    for beta in (2.7, 3.1):
        one = simulate_fixed_beta(PT, d, 0.62, beta, cost=cost)
        tab = simulate_fixed_beta(PT, d, 0.62, beta, cost=cost, candidates=cands)
        np.testing.assert_array_equal(one.motor_torque, tab.motor_torque)
        np.testing.assert_array_equal(one.soc, tab.soc)
        for f in one.result.__dataclass_fields__:
            a, b = getattr(one.result, f), getattr(tab.result, f)
            np.testing.assert_array_equal(a, b, err_msg=f)


@pytest.mark.parametrize("beta", [-0.5, 0.0])
def test_run_with_a_non_positive_beta_equals_reference(beta: float) -> None:
    # the kernels skip candidates by a lower bound of the cost that holds for beta >= 0 only;
    # below that every candidate is priced
    c = cycles.observed(scenario_cycle(1))
    d = PT.demand(c.speed[:600], c.accel[:600], c.slope[:600])
    for cost in COSTS:
        fast, ref = both(lambda cost=cost: simulate_fixed_beta(PT, d, 0.6, beta, cost=cost))
        _assert_same_run(fast, ref)


def test_beta_solves_reuse_a_given_table_with_the_same_result() -> None:
    # a solve on the rows of a whole cycle's table (what a run hands to its solves on the
    # true future) equals the solve that builds its own table, and its run at the returned
    # beta is the reference's run at that beta
    from hev_ecms_ros.core.ems import beta_from_demands, solve_beta_ensemble

    p = load_ecms_params().ecms
    c = cycles.observed(scenario_cycle(1))
    d = PT.demand(c.speed, c.accel, c.slope)
    pk = kernels.pack(PT)
    whole = kernels.static_grid(pk, d.shaft_speed, d.shaft_torque, p.n_candidates)
    k0, k1 = 900, 1800
    seg = replace(d, shaft_speed=d.shaft_speed[k0:k1], shaft_torque=d.shaft_torque[k0:k1])
    fresh = solve_beta_ensemble(PT, [seg], 0.66, 0.68, p)
    reused = solve_beta_ensemble(PT, [seg], 0.66, 0.68, p, tables=[whole.rows(k0, k1)])
    assert (fresh.beta, fresh.terminal_soc, fresh.evaluations, fresh.reason) == (
        reused.beta,
        reused.terminal_soc,
        reused.evaluations,
        reused.reason,
    )
    np.testing.assert_array_equal(fresh.run.motor_torque, reused.run.motor_torque)
    np.testing.assert_array_equal(fresh.run.soc, reused.run.soc)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(kernels.ENV, "numpy")
        ref = simulate_fixed_beta(PT, seg, 0.66, reused.beta, cost=p.cost)
    _assert_same_run(reused.run, ref)
    up = beta_from_demands(PT, [seg], 1.0, 0.66, 0.7, 0.0, 2.8, params=p)
    up2 = beta_from_demands(
        PT, [seg], 1.0, 0.66, 0.7, 0.0, 2.8, params=p, tables=[whole.rows(k0, k1)]
    )
    assert up == up2
    with pytest.raises(ValueError, match="tables: 2 given for 1 demands"):
        solve_beta_ensemble(PT, [seg], 0.66, 0.68, p, tables=[whole, whole])


@settings(max_examples=8, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    cost=st.sampled_from(COSTS),
    betas=st.lists(st.floats(2.0, 3.5), min_size=2, max_size=6),
    near=st.floats(-1e-6, 1e-6),
)
def test_runs_reusing_known_runs_equal_the_plain_run(
    seed: int, cost: str, betas: list[float], near: float
) -> None:
    # a solve's run takes over the samples its earlier runs certify: bit for bit the plain run
    d = _random_demand(PT, seed, 400)
    pk = kernels.pack(PT)
    table = kernels.static_grid(pk, d.shaft_speed, d.shaft_torque, 61)
    flags = battery_flags(PT)
    store = kernels.RunStore(table, 0.6, capacity=2)  # grows on the way
    for b in [*betas, betas[-1] * (1.0 + near)]:
        r = store.run(pk, b, 1.0, cost, flags)
        mt, soc, _ = kernels.run_fixed(pk, table, 0.6, np.full(table.size, b), 1.0, cost, flags)
        np.testing.assert_array_equal(r.motor_torque(table), mt)
        np.testing.assert_array_equal(r.soc, soc)


@pytest.mark.parametrize("cost", COSTS)
def test_the_beta_interval_of_a_choice_holds_at_its_ends(cost: str) -> None:
    # the interval a RunStore run records per sample: at its ends, from the same SoC, the full
    # row's choice (choose_row, no bound, no skipping) is the same column; intervals are not
    # empty but at near ties, so a run at a nearby beta reuses almost the whole run
    c = cycles.observed(scenario_cycle(1))
    d = PT.demand(c.speed[:1500], c.accel[:1500], c.slope[:1500])
    pk = kernels.pack(PT)
    table = kernels.static_grid(pk, d.shaft_speed, d.shaft_torque, 61)
    flags = battery_flags(PT)
    store = kernels.RunStore(table, 0.7)
    r = store.run(pk, 2.9, 1.0, cost, flags)
    assert r.reused == 0
    soc = r.soc[:-1]
    assert np.all(r.lo <= 2.9) and np.all(r.hi >= 2.9)
    for end in (r.lo, r.hi):
        col, _, _ = kernels.choose(pk, table, soc, end, 1.0, cost, flags)
        np.testing.assert_array_equal(col, r.column)
    assert np.mean(r.hi - r.lo > 1e-4) > 0.95
    again = store.run(pk, 2.9 * (1.0 + 1e-7), 1.0, cost, flags)
    np.testing.assert_array_equal(again.column, r.column)
    assert again.reused == table.size  # every sample taken over


def test_onboard_run_over_the_cycle_table_equals_the_reference_per_sample() -> None:
    # aecms: the SoC feedback per sample; the compiled run splits each segment over the
    # cycle's table in one call, the reference one sample at a time with the feedback law
    from hev_ecms_ros.core.scenario.run import run_scenario

    c = cycles.observed(scenario_cycle(2, road="closed"))
    c = cycles.DriveCycle("part", c.time[:1200], c.speed[:1200], c.slope[:1200])
    fast, ref = both(lambda: run_scenario(c, PT, "aecms"))
    np.testing.assert_array_equal(fast.motor_torque, ref.motor_torque)
    np.testing.assert_array_equal(fast.beta, ref.beta)
    np.testing.assert_allclose(fast.soc, ref.soc, rtol=0.0, atol=1e-9)
    assert fast.fuel_kg == pytest.approx(ref.fuel_kg, rel=1e-9)


def test_compiled_path_rejects_bad_demands_like_the_reference() -> None:
    d = PT.demand(np.array([10.0, 12.0]), np.array([0.5, 0.2]), np.zeros(2))
    bad = [
        (replace(d, shaft_speed=np.array([1.0, np.nan])), "shaft_speed: contains NaN"),
        (replace(d, shaft_torque=np.array([1.0, np.inf])), "shaft_torque: contains NaN"),
        (replace(d, shaft_speed=np.array([-1.0, 2.0])), "shaft_speed: negative"),
        (replace(d, shaft_speed=np.array([1.0, 2.0, 3.0])), "differ in shape"),
    ]
    for demand, message in bad:
        for backend in kernels.BACKENDS:
            with pytest.MonkeyPatch.context() as mp:
                mp.setenv(kernels.ENV, backend)
                with pytest.raises(ValueError, match=message):
                    simulate_fixed_beta(PT, demand, 0.7, 2.8)
    with pytest.raises(ValueError, match="n_candidates: need at least 2"):
        simulate_fixed_beta(PT, d, 0.7, 2.8, n_candidates=1)
    # the node's step: one sample's checks without numpy, the reference's messages
    from hev_ecms_ros.core.ems.ecms import split_demand

    steps = [
        ((float("nan"), 10.0, 0.7, 1.0), "shaft_speed: contains NaN"),
        ((100.0, float("inf"), 0.7, 1.0), "shaft_torque: contains NaN"),
        ((-1.0, 10.0, 0.7, 1.0), "shaft_speed: negative"),
        ((100.0, 10.0, 1.5, 1.0), "soc: must lie in"),
        ((100.0, 10.0, 0.7, 0.0), "dt: must be a positive"),
    ]
    for (w, t, soc, dt), message in steps:
        for backend in kernels.BACKENDS:
            with pytest.MonkeyPatch.context() as mp:
                mp.setenv(kernels.ENV, backend)
                with pytest.raises(ValueError, match=message):
                    split_demand(PT, w, t, soc, 2.8, 61, dt, "electrochemical")


@pytest.mark.parametrize("cost", COSTS)
def test_standstill_equals_reference_also_at_the_soc_limit(cost: str) -> None:
    # at standstill every candidate evaluates alike (the kernels evaluate one and copy it);
    # started at the bottom of the SoC window the auxiliary load makes every candidate violate
    # the SoC limit, so the best effort ranks the copies
    speed = np.concatenate([np.zeros(20), np.linspace(0.0, 12.0, 15), np.zeros(25)])
    d = PT.demand(speed, np.gradient(speed), np.zeros(speed.size))
    lo = PT.params.battery.soc_min
    cands = build_candidates(PT, d.shaft_speed, d.shaft_torque, 61)
    for soc0 in (lo, lo + 0.002, 0.7):
        fast, ref = both(lambda s=soc0: simulate_fixed_beta(PT, d, s, 2.8, cost=cost))
        _assert_same_run(fast, ref)
        # against the table run (every candidate evaluated): the same numbers to the bit
        tab = simulate_fixed_beta(PT, d, soc0, 2.8, cost=cost, candidates=cands)
        np.testing.assert_array_equal(fast.soc, tab.soc)
        for f in tab.result.__dataclass_fields__:
            a, b = getattr(fast.result, f), getattr(tab.result, f)
            np.testing.assert_array_equal(a, b, err_msg=f)
        if soc0 == lo:  # the best effort was exercised at standstill
            assert np.any(fast.shortfall[:20])
    step_d = PT.demand(0.0, 0.0, 0.0)
    for s in (lo, 0.7):
        one, ref1 = both(lambda s=s: ecms_step(PT, step_d, s, 2.8, 61, 1.0, cost))
        for f in ref1.__dataclass_fields__:
            np.testing.assert_array_equal(
                np.asarray(getattr(one, f)).reshape(-1), np.asarray(getattr(ref1, f)).reshape(-1)
            )


def test_dp_columns_are_the_numpy_columns() -> None:
    """kernels.dp_columns against solve_dp's numpy construction (flatnonzero, numpy.unique's
    first occurrences) on scenario 1's candidates, with rows forced to have no feasible
    candidate, repeated torques, and rows whose torques are not in rising order (reversed, or
    an earlier torque repeated further on: the kernel's search, not its one comparison for a
    rising row)."""
    from hev_ecms_ros.core.cycles import observed
    from hev_ecms_ros.core.ems.candidates import build_candidates
    from hev_ecms_ros.core.scenario import scenario_cycle

    pt = Powertrain()
    pk = kernels.pack(pt)
    c = observed(scenario_cycle(1))
    d = pt.demand(c.speed[:600], c.accel[:600], c.slope[:600])
    cands = build_candidates(pt, d.shaft_speed, d.shaft_torque, 61)
    st = kernels.static_table(pk, cands.shaft_speed, cands.shaft_torque, cands.motor_torque)
    sv = st.violation.copy()
    sv[::7] = 1  # rows without a SoC-independently feasible candidate: all columns kept
    mt = st.motor_torque.copy()
    mt[::5, 3:9] = mt[::5, 2:3]  # repeats of an earlier torque
    mt[1::5] = mt[1::5, ::-1]  # falling rows
    mt[2::5, 40] = mt[2::5, 5]  # a torque repeated after others
    mt[3::10, 30:] = mt[3::10, 30:][:, ::-1]  # rising, then falling
    mt[3::10, 45] = mt[3::10, 31]
    ptr, idx = kernels._jit().dp_columns(sv, mt)
    for k in range(mt.shape[0]):
        ok = np.flatnonzero(sv[k] == 0)
        if ok.size == 0:
            ok = np.arange(mt.shape[1])
        _, first = np.unique(mt[k, ok], return_index=True)
        np.testing.assert_array_equal(idx[ptr[k] : ptr[k + 1]], ok[np.sort(first)])


_SPECIAL = st.sampled_from([np.inf, -np.inf, np.nan, 0.0, -0.0, 1e308, -1e308])


@settings(max_examples=200, deadline=None)
@given(
    steps=st.lists(st.floats(1e-6, 1e3), min_size=1, max_size=8),
    x0=st.floats(-1e3, 1e3),
    fp=st.lists(st.floats(-1e6, 1e6) | _SPECIAL, min_size=9, max_size=9),
    at=st.floats(-0.2, 1.2) | st.integers(-1, 8),
)
def test_compiled_interp_is_numpy_interp_bit_for_bit(
    steps: list[float], x0: float, fp: list[float], at: float | int
) -> None:
    """The kernels' table lookup (_jit.interp) against numpy.interp, also where numpy's
    fallbacks for a nan intermediate decide (infinite or huge table values) and at the grid
    points and ends exactly."""
    jit = kernels._jit()
    xp = x0 + np.concatenate([[0.0], np.cumsum(steps)])
    if np.any(np.diff(xp) <= 0.0):
        return  # rounding merged two grid points: not a valid grid
    f = np.array(fp[: xp.size])
    x = (
        float(xp[at])
        if isinstance(at, int) and at < xp.size
        else float(xp[0] + (xp[-1] - xp[0]) * float(at))
    )
    ref = np.interp(x, xp, f)
    got = jit.interp(x, xp, f)
    assert (np.isnan(ref) and np.isnan(got)) or (got == ref and np.signbit(got) == np.signbit(ref))


def test_the_kernels_read_the_powertrains_tolerances_and_bits() -> None:
    """One place for each fact: the kernels' tolerances are the powertrain module's objects,
    their violation bits its ``Violation`` values, their layouts the sizes the tables use."""
    from hev_ecms_ros.core.ems import _jit, kernel_layout
    from hev_ecms_ros.core.ems._jit import physics
    from hev_ecms_ros.core.powertrain import powertrain

    for name in ("ENGINE_ON_TORQUE", "TORQUE_TOL", "CURRENT_TOL"):
        assert getattr(kernel_layout, name) is getattr(powertrain, name)
        assert getattr(physics, name) is getattr(powertrain, name)
    for v in powertrain.Violation:
        assert getattr(kernel_layout, f"V_{v.name}") == int(v)
    assert kernel_layout.N_CONSTS == len(kernel_layout.SampleConsts._fields)
    assert kernel_layout.N_FIELDS == len(kernels.FIELDS)
    assert len(kernel_layout.Packed._fields) == len(kernels.pack(PT))
    assert _jit.N_SCALARS == 1 + max(
        v for k, v in vars(kernel_layout).items() if k.startswith("S_")
    )
