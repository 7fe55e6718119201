"""Compiled (numba) walk of :meth:`hev_ecms_ros.core.markov.MarkovChain.generate`'s precise mode.

The same integer arithmetic on the same uniforms as the numpy loop (each successor index
``start + int(u * count)``, the product in float64, truncated), so the drawn sample indices are
the numpy path's, draw for draw (tests compare both). Only ``core.markov`` calls this, when
``core.ems.kernels.backend()`` is ``"numba"``.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def precise_walk(succ, start_of, count_of, u, s0):  # type: ignore[no-untyped-def]
    """History sample index of every step of every chain: (length, candidates), from sample
    ``s0``; ``u`` the (length, candidates) uniforms."""
    length, cands = u.shape
    src = np.empty((length, cands), dtype=np.intp)
    cur = np.full(cands, s0, dtype=np.intp)
    for t in range(length):
        for c in range(cands):
            j = cur[c]
            j = succ[start_of[j] + np.intp(u[t, c] * count_of[j])]
            cur[c] = j
            src[t, c] = j
    return src
