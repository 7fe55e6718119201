"""Eq. 9 smoother against two independent references: statsmodels lowess and a per-point WLS."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from statsmodels.nonparametric.smoothers_lowess import lowess

from hev_ecms_ros.core.smoothing import smooth, smooth_speed, smoothing_matrix


def _wls_reference(y: np.ndarray, span: int) -> np.ndarray:
    """Direct weighted least-squares line per point, written from eq. 9.

    Neighbourhood: the ``span`` samples nearest to x (ties between the two sides broken towards
    the left, which does not matter because the farthest neighbour has weight zero), tricube
    weights with distances scaled by the largest distance in the neighbourhood.
    """
    n = y.size
    x = np.arange(n, dtype=float)
    out = np.empty(n)
    for i in range(n):
        order = np.argsort(np.abs(x - i), kind="stable")[: min(span, n)]
        xi, yi = x[order], y[order]
        d = np.abs(xi - i)
        w = (1 - (d / d.max()) ** 3) ** 3
        design = np.stack([np.ones_like(xi), xi], axis=1) * np.sqrt(w)[:, None]
        coef, *_ = np.linalg.lstsq(design, yi * np.sqrt(w), rcond=None)
        out[i] = coef[0] + coef[1] * i
    return out


@settings(deadline=None, max_examples=30)
@given(
    st.integers(8, 120),
    st.integers(3, 12),
    st.integers(0, 2**32 - 1),
)
def test_matches_statsmodels_lowess_without_robustness(n: int, span: int, seed: int) -> None:
    y = np.random.default_rng(seed).normal(size=n) * 5
    x = np.arange(n, dtype=float)
    ref = lowess(y, x, frac=min(span / n, 1.0), it=0, delta=0.0, return_sorted=False)
    np.testing.assert_allclose(smooth(y, span), ref, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(("n", "span"), [(2, 8), (5, 8), (8, 8), (30, 8), (31, 5), (40, 2)])
def test_matches_direct_weighted_least_squares(n: int, span: int) -> None:
    y = np.random.default_rng(n * 100 + span).uniform(0, 30, n)
    np.testing.assert_allclose(smooth(y, span), _wls_reference(y, span), rtol=1e-9, atol=1e-9)


def test_interior_is_a_fixed_symmetric_tricube_kernel() -> None:
    s = smoothing_matrix(50, 8).toarray()
    # by hand: weights (1 - (d/4)^3)^3 for d = 0..3 (the 4th-farthest neighbour weighs 0)
    w = np.array([(1 - (abs(d) / 4) ** 3) ** 3 for d in range(-3, 4)])
    row = s[25, 22:29]
    np.testing.assert_allclose(row, w / w.sum(), rtol=1e-12)
    assert abs(s[25]).sum() == pytest.approx(abs(row).sum())


@settings(deadline=None, max_examples=30)
@given(st.floats(-5, 5), st.floats(-2, 2), st.integers(2, 200), st.integers(2, 16))
def test_lines_are_reproduced_exactly(a: float, b: float, n: int, span: int) -> None:
    y = a + b * np.arange(n)
    np.testing.assert_allclose(smooth(y, span), y, atol=1e-9)


@settings(deadline=None, max_examples=30)
@given(
    st.lists(st.floats(0, 40), min_size=1, max_size=80),
    st.integers(2, 12),
)
def test_speed_stays_non_negative(values: list[float], span: int) -> None:
    out = smooth_speed(values, span)
    assert out.shape == (len(values),)
    assert np.all(out >= 0)


def test_batches_equal_rows() -> None:
    y = np.random.default_rng(0).normal(size=(3, 2, 40))
    out = smooth(y, 8)
    assert out.shape == y.shape
    for i in range(3):
        for j in range(2):
            np.testing.assert_allclose(out[i, j], smooth(y[i, j], 8), rtol=1e-12)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="NaN"):
        smooth([1.0, float("nan"), 2.0])
    with pytest.raises(ValueError, match="span"):
        smooth([1.0, 2.0, 3.0], 1)
    with pytest.raises(ValueError, match="at least one sample"):
        smooth(np.zeros(0))
