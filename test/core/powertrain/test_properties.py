"""Property tests of Powertrain.evaluate / demand over random operating points."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core.powertrain import Powertrain, Violation
from test.core.powertrain import reference as ref

PT = Powertrain()
W_MIN, W_MAX = ref.engine_speeds()[0], ref.engine_speeds()[-1]  # 111.0, 708.2 rad/s
R1 = ref.overall_ratios()[0]
FIELDS = (
    "engine_torque",
    "engine_speed",
    "engine_power",
    "fuel_rate",
    "fuel_power",
    "motor_torque",
    "motor_speed",
    "motor_power_electric",
    "battery_power",
    "battery_current",
    "chemical_power",
    "soc_next",
    "brake_power",
    "clutch_slip_power",
)


@st.composite
def operating_points(draw: st.DrawFn) -> tuple[np.ndarray, ...]:
    n = draw(st.integers(1, 6))
    c = draw(st.integers(1, 7))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    w = rng.uniform(0.0, 800.0, (n, 1))
    w[rng.random((n, 1)) < 0.2] = 0.0  # some standstill samples
    ts = rng.uniform(-300.0, 350.0, (n, 1))
    ts[w == 0.0] = 0.0
    tm = rng.uniform(-160.0, 160.0, (n, c))
    soc_shape = draw(st.sampled_from(["scalar", "column", "full"]))
    soc = {
        "scalar": np.asarray(rng.uniform(0.2, 1.0)),
        "column": rng.uniform(0.2, 1.0, (n, 1)),
        "full": rng.uniform(0.2, 1.0, (n, c)),
    }[soc_shape]
    return w, ts, tm, soc


@settings(deadline=None, max_examples=60)
@given(operating_points(), st.sampled_from([0.5, 1.0, 2.0]))
def test_evaluate_invariants(pt: tuple[np.ndarray, ...], dt: float) -> None:
    w, ts, tm, soc = pt
    r = PT.evaluate(w, ts, tm, soc, dt=dt)
    shape = np.broadcast_shapes(w.shape, ts.shape, tm.shape, soc.shape)
    for name in FIELDS:
        arr = getattr(r, name)
        assert arr.shape == shape, name
        assert np.all(np.isfinite(arr)), name
    assert r.engine_on.shape == shape and r.feasible.shape == shape
    assert np.all(r.fuel_rate >= 0.0) and np.all(r.brake_power >= 0.0)
    assert np.all(r.clutch_slip_power >= 0.0)
    assert np.all(r.fuel_rate[~r.engine_on] == 0.0)
    assert np.all(r.engine_torque[~r.engine_on] == 0.0)
    # eq. 17 with the reported current
    np.testing.assert_allclose(
        r.soc_next, soc - dt * r.battery_current / (3600 * 6.0), rtol=0, atol=1e-14
    )
    # engine torque is what the shaft needs beyond the motor whenever the engine runs
    on = r.engine_on
    np.testing.assert_allclose(
        (r.engine_torque + r.motor_torque)[on],
        np.broadcast_to(ts, shape)[on],
        rtol=1e-12,
        atol=1e-9,
    )
    # a running engine turns at least at the map's lowest speed; a stopped vehicle burns nothing
    assert np.all(r.engine_speed[on] >= W_MIN - 1e-9)
    assert np.all(r.fuel_rate[np.broadcast_to(w, shape) == 0.0] == 0.0)
    # feasible ⇔ no flag, and feasible points respect every limit
    assert np.array_equal(r.feasible, r.violation == 0)
    f = r.feasible
    t_min, t_max = PT.motor_torque_limits(np.broadcast_to(w, shape))
    assert np.all(r.motor_torque[f] <= t_max[f] + 1e-6)
    assert np.all(r.motor_torque[f] >= t_min[f] - 1e-6)
    assert np.all(r.engine_torque[f] <= PT.engine_max_torque(r.engine_speed[f]) + 1e-6)
    assert np.all(r.engine_torque[f] >= 0.0)
    assert np.all((r.battery_current[f] <= 100.0 + 1e-6) & (r.battery_current[f] >= -125.0 - 1e-6))
    # the chemical power is Voc·I; where eq. 16 has a solution Voc·I = P_b + P_aux + I²R
    # (R·I = Voc − V_terminal)
    np.testing.assert_allclose(r.chemical_power, r.open_circuit_voltage * r.battery_current)
    solved = (r.violation & Violation.BATTERY_POWER) == 0
    r_i = r.open_circuit_voltage - r.battery_voltage
    np.testing.assert_allclose(
        r.chemical_power[solved],
        (r.battery_power + 300.0 + r_i * r.battery_current)[solved],
        rtol=1e-9,
        atol=1e-6,
    )
    assert np.all(r.violation < 2 * max(Violation))


@settings(deadline=None, max_examples=60)
@given(operating_points())
def test_broadcasting_equals_elementwise(pt: tuple[np.ndarray, ...]) -> None:
    w, ts, tm, soc = pt
    r = PT.evaluate(w, ts, tm, soc)
    soc_full = np.broadcast_to(soc, tm.shape)
    for i in range(tm.shape[0]):
        for j in range(tm.shape[1]):
            e = PT.evaluate(float(w[i, 0]), float(ts[i, 0]), float(tm[i, j]), float(soc_full[i, j]))
            assert float(e.battery_current) == r.battery_current[i, j]
            assert float(e.fuel_rate) == r.fuel_rate[i, j]
            assert int(e.violation) == r.violation[i, j]


@settings(deadline=None, max_examples=40)
@given(
    st.lists(
        st.tuples(
            st.one_of(st.just(0.0), st.floats(1e-3, 45.0)),
            st.floats(-3.0, 3.0),
            st.floats(-0.17, 0.17),
        ),
        min_size=1,
        max_size=20,
    )
)
def test_demand_invariants(rows: list[tuple[float, float, float]]) -> None:
    v, a, th = (np.asarray(col) for col in zip(*rows, strict=True))
    d = PT.demand(v, a, th)
    moving = v > 0
    assert np.all((d.gear == 0) == ~moving)
    assert np.all(d.shaft_speed <= W_MAX + 1e-9)
    # crawling in first gear is the only place the shaft turns below the engine's lowest speed
    slow = moving & (d.shaft_speed < W_MIN)
    assert np.all(v[slow] < W_MIN * 0.3 / R1 + 1e-12)
    # the gearbox loses power in either direction
    assert np.all(
        np.where(
            d.wheel_power > 0,
            d.power_request >= d.wheel_power,
            d.power_request >= d.wheel_power - 1e-9,
        )
    )
    assert np.all(np.abs(d.power_request) >= 0.95 * np.abs(d.wheel_power) - 1e-9)
    assert np.all(np.sign(d.power_request) == np.sign(d.wheel_power))


@settings(deadline=None, max_examples=40)
@given(st.integers(0, 2**32 - 1))
def test_battery_aware_limits_are_feasible_for_the_battery(seed: int) -> None:
    rng = np.random.default_rng(seed)
    w = rng.uniform(1.0, W_MAX, (8, 1))
    soc = rng.uniform(0.3, 0.9, (8, 1))
    t_min, t_max = PT.motor_torque_limits(w, soc)
    frac = rng.uniform(0.0, 1.0, (8, 5))
    tm = t_min + frac * (t_max - t_min)
    r = PT.evaluate(w, 0.0, np.concatenate([t_min, tm, t_max], axis=1), soc)
    flags = Violation.BATTERY_CURRENT | Violation.BATTERY_POWER | Violation.MOTOR_TORQUE
    assert not np.any(r.violation & flags)
