"""HistoryBuffer: window contents, prior fill, capacity and input checks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hev_ecms_ros.core.cycles import DriveCycle
from hev_ecms_ros.core.history_buffer import HistoryBuffer


def _prior(n: int = 10) -> DriveCycle:
    t = np.arange(n, dtype=float)
    return DriveCycle("prior", t, 100.0 + t, np.full(n, 0.01))


def test_window_is_prior_tail_then_observed_samples():
    h = HistoryBuffer(1.0, capacity_s=20.0, prior=_prior())
    for k in range(3):
        h.append(float(k), 1.0 + k, 1.0, -0.02)
    w = h.window(5.0)
    np.testing.assert_array_equal(w.speed, [107.0, 108.0, 109.0, 1.0, 2.0, 3.0][-5:])
    np.testing.assert_array_equal(w.slope, [0.01, 0.01, -0.02, -0.02, -0.02])
    np.testing.assert_array_equal(w.time, np.arange(5.0))
    # once enough is observed the prior is no longer used
    for k in range(3, 12):
        h.append(float(k), 1.0 + k, 1.0, 0.0)
    np.testing.assert_array_equal(h.window(4.0).speed, [9.0, 10.0, 11.0, 12.0])


def test_capacity_drops_oldest_and_refuses_prior_gap():
    h = HistoryBuffer(1.0, capacity_s=5.0, prior=_prior())
    for k in range(8):
        h.append(float(k), float(k), 0.0, 0.0)
    assert len(h) == 5
    np.testing.assert_array_equal(h.window(5.0).speed, [3.0, 4.0, 5.0, 6.0, 7.0])
    with pytest.raises(ValueError, match="capacity"):
        h.window(6.0)


def test_bad_samples_are_rejected_with_a_named_reason():
    h = HistoryBuffer(1.0)
    h.append(0.0, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="does not increase"):
        h.append(0.0, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="speed"):
        h.append(1.0, -1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="accel"):
        h.append(1.0, 1.0, float("nan"), 0.0)
    with pytest.raises(ValueError, match="only"):
        h.window(5.0)
    with pytest.raises(ValueError, match="dt"):
        HistoryBuffer(1.0, prior=DriveCycle("p", np.arange(5) * 0.5, np.zeros(5)))


def _state(h: HistoryBuffer) -> tuple[list[float], ...]:
    return (h._time, h._speed, h._accel, h._slope)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 30),
    capacity=st.integers(1, 25),
    bad_at=st.none() | st.integers(0, 29),
    bad=st.sampled_from(["speed", "accel", "slope", "time"]),
    seed=st.integers(0, 2**31 - 1),
)
def test_extend_is_append_of_each_sample(
    n: int, capacity: int, bad_at: int | None, bad: str, seed: int
) -> None:
    """Samples given at once keep what one append per sample keeps, and a bad sample among
    them raises the same error after the samples before it."""
    rng = np.random.default_rng(seed)
    t = 3.0 + np.arange(n, dtype=float)
    v, a, s = rng.uniform(0, 30, n), rng.normal(0, 1, n), rng.uniform(-0.1, 0.1, n)
    if bad_at is not None and bad_at < n:
        {"speed": v, "accel": a, "slope": s, "time": t}[bad].__setitem__(
            bad_at, {"speed": -1.0, "accel": np.nan, "slope": 2.0, "time": 0.0}[bad]
        )
    one, many = HistoryBuffer(1.0, float(capacity)), HistoryBuffer(1.0, float(capacity))
    for h in (one, many):
        h.append(2.0, 1.0, 0.0, 0.0)
    err_one = err_many = None
    try:
        for k in range(n):
            one.append(float(t[k]), float(v[k]), float(a[k]), float(s[k]))
    except ValueError as exc:
        err_one = str(exc)
    try:
        many.extend(t, v, a, s)
    except ValueError as exc:
        err_many = str(exc)
    assert err_many == err_one
    assert _state(many) == _state(one)
    assert len(many) == len(one) and many._dropped == one._dropped
