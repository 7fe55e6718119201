"""The static table of a demand, compiled: the SoC- and β-independent part of every candidate
(fuel power, P_b, violation bits), each sample's constants, and per row the compact candidates
a feasible choice can take (``kernels.StaticTable``)."""

from __future__ import annotations

import numpy as np

from hev_ecms_ros.core.ems._jit.base import njit
from hev_ecms_ros.core.ems._jit.physics import (
    _candidate,
    _eval_fit,
    _grid,
    _sample_consts,
    _store_consts,
    consts_arrays,
)
from hev_ecms_ros.core.ems.kernel_layout import N_CONSTS, S_FUEL_MAP, S_LOSS_MAP


@njit(cache=True)  # one compiled copy for its callers (compile time)
def _static_fill(w, ts, mt, P, pf, pb, sv, kt, start, pfc, pbc, col, bounds):  # type: ignore[no-untyped-def]
    """Rows of the static table and, row by row while they are at hand, their compact
    candidates (``_compact_row``). Returns the number of compact candidates."""
    sc, C = P.sc, consts_arrays(P)
    e_mt, e_mz, m_mt, m_mz = P.e_mt, P.e_mz, P.m_mt, P.m_mz
    fit = sc[S_FUEL_MAP] < 0.5 and sc[S_LOSS_MAP] < 0.5
    n, c = mt.shape
    m = 0
    for q in range(n):
        wq, tq = w[q], ts[q]
        k = _sample_consts(wq, tq, sc, C)
        _store_consts(kt, q, k)
        if k.moving and fit:  # moving, fitted models: the vectorised evaluation
            _eval_fit(wq, tq, k, sc, mt[q], pf[q], pb[q], sv[q])
        else:
            for j in range(c):
                r = _candidate(wq, tq, mt[q, j], k, sc, e_mt, e_mz, m_mt, m_mz)
                pf[q, j], pb[q, j], sv[q, j] = r.pf, r.p_b, r.bits
        start[q] = m
        m = _compact_row(pf, pb, sv, q, pfc, pbc, col, m, bounds)
    start[n] = m
    return m


@njit(cache=True, inline="always")
def _tables_jit(n, c):  # type: ignore[no-untyped-def]
    """The arrays _static_fill fills."""
    pf = np.empty((n, c))
    pb = np.empty((n, c))
    sv = np.empty((n, c), dtype=np.int64)
    kt = np.empty((n, N_CONSTS))
    start = np.empty(n + 1, dtype=np.int64)
    pfc = np.empty(n * c)
    pbc = np.empty(n * c)
    col = np.empty(n * c, dtype=np.int64)
    bounds = np.empty((n, 3))
    return pf, pb, sv, kt, start, pfc, pbc, col, bounds


@njit(cache=True)
def static_table(w, ts, mt, P):  # type: ignore[no-untyped-def]
    """Fuel power, P_b and the SoC-independent violation bits of every candidate (n, c), each
    sample's sample_consts (n, N_CONSTS) and the compact candidates of ``compact``."""
    n, c = mt.shape
    pf, pb, sv, kt, start, pfc, pbc, col, bounds = _tables_jit(n, c)
    m = _static_fill(w, ts, mt, P, pf, pb, sv, kt, start, pfc, pbc, col, bounds)
    return pf, pb, sv, kt, start, pfc[:m].copy(), pbc[:m].copy(), col[:m].copy(), bounds


@njit(cache=True)
def static_grid(w, ts, frac, P):  # type: ignore[no-untyped-def]
    """static_table of the candidates of build_candidates (``frac`` = linspace(0, 1, n_grid)),
    built here: (candidate motor torques (n, c), then static_table's arrays)."""
    sc = P.sc
    n = w.size
    c = frac.size + 2
    mt = np.empty((n, c))
    for q in range(n):
        _grid(w[q], ts[q], frac, sc, mt, q)
    pf, pb, sv, kt, start, pfc, pbc, col, bounds = _tables_jit(n, c)
    m = _static_fill(w, ts, mt, P, pf, pb, sv, kt, start, pfc, pbc, col, bounds)
    return mt, pf, pb, sv, kt, start, pfc[:m].copy(), pbc[:m].copy(), col[:m].copy(), bounds


@njit(cache=True, inline="always")
def _compact_row(pf, pb, sv, q, pfc, pbc, col, m, bounds):  # type: ignore[no-untyped-def]
    """Row q's compact candidates, written into ``pfc``/``pbc``/``col`` from position m on;
    returns the position after them. The candidates a feasible choice can take, in candidate
    order: those without a SoC-independent violation, each dropped when it repeats the fuel
    power and P_b of an earlier kept candidate (same battery outcome, same cost at every β and
    SoC: the earlier one wins the tie). Repeats are of the previous kept candidate (the grid is
    monotone) or of the two exact points of build_candidates' columns 0 and 1 (motor torque 0
    repeats the grid's middle torque while moving). ``bounds[q]`` := the kept candidates'
    (min P_b, max P_b, max |P_f|) (0, 0, 0 for none)."""
    c = pf.shape[1]
    prev_f, prev_p = np.nan, np.nan  # no previous kept candidate in this row
    f0, p0, f1, p1 = np.nan, np.nan, np.nan, np.nan  # columns 0 and 1 if kept
    m0 = m
    pb_lo, pb_hi, pf_abs = np.inf, -np.inf, 0.0
    for j in range(c):  # written without branches (the pattern is data-dependent)
        f, p = pf[q, j], pb[q, j]
        rep = ((prev_f == f) & (prev_p == p)) | ((f0 == f) & (p0 == p)) | ((f1 == f) & (p1 == p))
        keep = (sv[q, j] == 0) & ~rep
        pfc[m], pbc[m], col[m] = f, p, j
        prev_f = f if keep else prev_f
        prev_p = p if keep else prev_p
        if j == 0 and keep:
            f0, p0 = f, p
        elif j == 1 and keep:
            f1, p1 = f, p
        if keep:
            pb_lo, pb_hi, pf_abs = min(pb_lo, p), max(pb_hi, p), max(pf_abs, abs(f))
        m += 1 if keep else 0
    if m == m0:
        pb_lo, pb_hi = 0.0, 0.0
    bounds[q, 0], bounds[q, 1], bounds[q, 2] = pb_lo, pb_hi, pf_abs
    return m
