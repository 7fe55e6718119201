"""Local linear regression with tricube weights (paper eq. 9), as a fixed linear operator.

For output sample x the fit uses the ``span`` samples nearest to x on the (uniform) time index
grid, weights w_i = (1 - (d(x, x_i) / max_j d(x, x_j))³)³ with the maximum over that
neighbourhood (so the farthest neighbour gets weight 0), and the value of the weighted
least-squares line α + β·x_i at x_i = x. This is lowess with no robustness iterations
(statsmodels ``lowess(y, x, frac=span/n, it=0, delta=0)``): the neighbourhood is the window of
``span`` consecutive samples containing x, shifted right only while x is past its midpoint.

Because the weights depend only on positions, not values, the smoother is a linear map
y -> S·y with a banded matrix S: away from the edges every row is the same symmetric tricube
kernel (the linear term vanishes by symmetry), near the edges the rows are the one-sided local
linear fits. :func:`smoothing_matrix` builds S once per (length, span) and caches it, and
:func:`smooth` applies it to a whole batch of traces at once (last axis = time).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.types import FloatArray, IndexArray

if TYPE_CHECKING:  # scipy is imported where the operator is built: the ecms, plant and history
    from scipy import sparse  # nodes import this module (core.onboard) but never smooth


def window_starts(n: int, span: int) -> IndexArray:
    """Left end of the ``span``-neighbourhood [left, left + span) of every sample 0..n-1.

    Statsmodels' rule: start at [0, span) and shift right by one while the point is past the
    midpoint of x[left] and x[right] (and the window can still move).
    """
    lefts = np.empty(n, dtype=np.intp)
    left = 0
    for i in range(n):
        while left + span < n and i > (2 * left + span) / 2:
            left += 1
        lefts[i] = left
    return lefts


def local_linear_weights(rel: FloatArray) -> FloatArray:
    """Coefficients c with fit(x=0) = sum c_k y_k of eq. 9 for neighbours at positions ``rel``
    relative to the output point (any unit, any spacing; the neighbourhood's farthest point
    gets weight 0; without a spread of weighted positions the weighted mean)."""
    d = np.abs(rel)
    radius = float(d.max())
    w = np.clip(1.0 - (d / radius) ** 3, 0.0, None) ** 3 if radius > 0 else np.ones_like(d)
    sw = float(w.sum())
    xm = float(np.dot(w, rel)) / sw
    sxx = float(np.dot(w, (rel - xm) ** 2))
    # weighted least-squares line evaluated at 0: c_k = w_k/sw + (0 - xm) w_k (x_k - xm) / sxx
    c = w / sw
    if sxx > 1e-12 * sw:
        c = c - xm * w * (rel - xm) / sxx
    return np.asarray(c, dtype=np.float64)


@lru_cache(maxsize=64)
def smoothing_matrix(n: int, span: int) -> sparse.csr_matrix:
    """The n×n banded operator S of eq. 9 for a trace of n samples (cached; do not modify)."""
    from scipy import sparse

    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if span < 2:
        raise ValueError(f"span must be >= 2 samples, got {span}")
    eff = min(span, n)
    if eff == 1:
        return sparse.csr_matrix(sparse.identity(n, format="csr", dtype=np.float64))
    lefts = window_starts(n, eff)
    rel0 = lefts - np.arange(n)  # the kernel depends only on the window's relative position
    kernels = {
        int(r): local_linear_weights(np.arange(r, r + eff, dtype=np.float64))
        for r in set(rel0.tolist())
    }
    rows = np.repeat(np.arange(n), eff)
    cols = (lefts[:, None] + np.arange(eff)[None, :]).ravel()
    vals = np.concatenate([kernels[int(r)] for r in rel0])
    return sparse.csr_matrix((vals, (rows, cols)), shape=(n, n))


def smooth(y: ArrayLike, span: int = 8) -> FloatArray:
    """Eq. 9 along the last axis of ``y`` (any leading batch shape)."""
    arr = np.asarray(y, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] == 0:
        raise ValueError(f"smooth: need at least one sample along the last axis, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("smooth: input contains NaN or infinite values")
    if int(span) != span:
        raise ValueError(f"span must be an integer number of samples, got {span}")
    n = arr.shape[-1]
    s = smoothing_matrix(n, int(span))
    flat = arr.reshape(-1, n)
    # time-major contiguous operand: scipy's CSR @ dense is several times faster on it
    out = np.asarray(s @ np.ascontiguousarray(flat.T)).T  # (batch, n)
    return np.asarray(out.reshape(arr.shape), dtype=np.float64)


def smooth_speed(speed: ArrayLike, span: int = 8) -> FloatArray:
    """Smoothed speed, clipped at 0 (a local line may dip below zero next to a stop)."""
    return np.maximum(smooth(speed, span), 0.0)
