"""The compiled kernels against the numpy reference: same physics bit for bit, same choices,
fuel and SoC (to 1e-9) on the scenarios and on generated demands, the switch."""

from __future__ import annotations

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
from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
from hev_ecms_ros.core.scenario import scenario_cycle

PT = Powertrain(load_vehicle_params())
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


@pytest.mark.parametrize(
    ("scenario", "road", "n"),
    [(1, "flat", 3601), (2, "flat", 1200), (1, "closed", 1800)],
)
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
    d = PT.demand(c.speed[:900], c.accel[:900], c.slope[:900])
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


def test_dp_equals_reference_on_a_stretch() -> None:
    p = load_ecms_params().dp
    c = cycles.observed(scenario_cycle(1, road="closed"))
    d = PT.demand(c.speed[:400], c.accel[:400], c.slope[:400])
    fast, ref = both(lambda: solve_dp(PT, d, 0.7, p))
    np.testing.assert_array_equal(fast.motor_torque, ref.motor_torque)
    np.testing.assert_array_equal(fast.soc, ref.soc)
    assert fast.cost_to_go0 == ref.cost_to_go0 and fast.fuel_energy == ref.fuel_energy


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
