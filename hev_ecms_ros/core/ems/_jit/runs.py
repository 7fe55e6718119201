"""The ECMS runs, compiled: sample by sample, each next SoC the chosen candidate's own. Over a
static table with β per sample or from the SoC feedback law (``run_table``), the certified
runs of a β solve that take samples over from earlier runs (``run_stored``), from the demand
alone in one pass (``run_fused``) and the node's step of one sample (``split_one``).
"""

from __future__ import annotations

import numpy as np

from hev_ecms_ros.core.ems._jit.base import njit
from hev_ecms_ros.core.ems._jit.choice import (
    _NO,
    _NONE,
    _YES,
    _ZERO,
    _choose,
    _choose_inline,
    choose_row,
    choose_row_ir,
)
from hev_ecms_ros.core.ems._jit.physics import (
    _battery_consts,
    _candidate,
    _eval_fit,
    _grid_row,
    _sample_consts,
    _write_fields,
    consts_arrays,
    finish,
    loss_fit,
    split_torques,
    static_bits,
)
from hev_ecms_ros.core.ems.kernel_layout import (
    N_FIELDS,
    NO_BOUNDS,
    S_FUEL_MAP,
    S_LHV,
    S_LOSS_MAP,
    ChoiceOptions,
    ChoiceState,
)

# the options of _choose per caller (typed, never literals: the table runs share one copy)
_PLAIN = ChoiceOptions(_NO, _NO, NO_BOUNDS, _NONE)  # compact rows, no interval
_FUSED = ChoiceOptions(_YES, _NO, NO_BOUNDS, _NONE)  # a scratch row and its violation bits


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def _feedback(beta_hat, soc, speed, target, fb):  # type: ignore[no-untyped-def]
    """feedback.feedback_beta with the sample's SoC reference ``target`` (x_ref, before the
    kinetic term) and fb the FeedbackGains: the same operations in the same order."""
    soc_ref = target - fb.kinetic_soc_per_v2 * speed * speed
    beta = beta_hat + fb.kp * (soc_ref - soc)
    return min(max(beta, fb.beta_min), fb.beta_max)


@njit(cache=True)
def run_table(  # type: ignore[no-untyped-def]
    start, pfc, pbc, col, pf, pb, sv, ts, mt, soc0, beta, fb_on, beta_hat, fb, speed, target, dt,
    cost, bflags, P,
):  # fmt: skip
    """The ECMS run over a static table by its definition: sample by sample, each next SoC the
    chosen candidate's own. β of sample q is ``beta[q]``, or with ``fb_on`` the SoC feedback
    around ``beta_hat`` at that sample's SoC, ``speed[q]`` and SoC reference ``target[q]``
    (``_feedback``). Returns
    (columns, SoC before every sample and the final one, feasible, β per sample)."""
    sc = P.sc
    bp, voc_t, rdis_t, rchg_t = P.soc_bp, P.voc, P.r_dis, P.r_chg
    n = pf.shape[0]
    idx = np.empty(n, dtype=np.int64)
    ok = np.empty(n, dtype=np.bool_)
    soc = np.empty(n + 1)
    betas = np.empty(n)
    lb = np.empty(pf.shape[1])
    tr = np.empty((3, 1))  # _choose's track scratch, unused here
    soc[0] = soc0
    for q in range(n):
        s = soc[q]
        be = _feedback(beta_hat, s, speed[q], target[q], fb) if fb_on else beta[q]
        betas[q] = be
        b = _battery_consts(s, sc, bp, voc_t, rdis_t, rchg_t)
        a0 = start[q]
        st = ChoiceState(s, be, dt, cost, b)
        m, soc_n, _i, _r, _lo, _hi = _choose(
            pfc, pbc, col, a0, start[q + 1] - a0, st, sc, lb, tr, _PLAIN
        )
        if m >= 0:
            idx[q], ok[q], soc[q + 1] = col[a0 + m], True, soc_n
        else:  # no feasible candidate: the best effort over the whole row (rare)
            idx[q], ok[q], soc[q + 1] = choose_row(
                pf[q], pb[q], sv[q], ts[q], mt[q], s, be, dt, cost, bflags, P
            )
    return idx, soc, ok, betas


@njit(cache=True)
def run_stored(  # type: ignore[no-untyped-def]
    start, pfc, pbc, col, bounds, pf, pb, sv, ts, mt, cols, poss, socs, los, his, betas, k, beta,
    dt, cost, bflags, P,
):  # fmt: skip
    """run_table's fixed-β run (the same choices) into row k of ``cols`` (column), ``socs``
    (SoC, ``socs[k, 0]`` the start SoC set by the caller), ``los``/``his`` (per sample the β
    interval over which its choice holds, ``_choose``'s ``track``), reusing rows 0 ... k - 1:
    runs over the same table (``bounds`` its row bounds of _compact_row) from the same SoC.

    Runs that chose the same columns so far are at the same state; at sample q a run at that
    state whose interval holds ``beta`` gives the choice at ``beta`` (and its next SoC, its
    interval). From the first sample where none does, the run is computed, each row priced
    first at the choice of the earlier run nearest in β (``betas``; ``poss`` the choices'
    positions among the row's compact candidates, -1 for a best effort). Returns the number of
    samples taken over."""
    sc = P.sc
    bp, voc_t, rdis_t, rchg_t = P.soc_bp, P.voc, P.r_dis, P.r_chg
    n = pf.shape[0]
    out, pos, soc, lo, hi = cols[k], poss[k], socs[k], los[k], his[k]
    betas[k] = beta
    q, src = 0, -1
    while q < n:
        if not (src >= 0 and los[src, q] <= beta <= his[src, q]):
            src = -1  # another run at this state (the same columns so far) that holds beta
            for r in range(k):
                if los[r, q] <= beta <= his[r, q]:
                    same = True
                    for t in range(q - 1, -1, -1):
                        if cols[r, t] != out[t]:
                            same = False
                            break
                    if same:
                        src = r
                        break
            if src < 0:
                break
        out[q], soc[q + 1], lo[q], hi[q] = cols[src, q], socs[src, q + 1], los[src, q], his[src, q]
        pos[q] = poss[src, q]
        q += 1
    q0 = q
    near = -1  # the earlier run nearest in beta: its choices are the hints
    for r in range(k):
        if near < 0 or abs(betas[r] - beta) < abs(betas[near] - beta):
            near = r
    lb = np.empty(pf.shape[1])
    tr = np.empty((3, pf.shape[1]))
    for q in range(q0, n):
        s = soc[q]
        b = _battery_consts(s, sc, bp, voc_t, rdis_t, rchg_t)
        a0 = start[q]
        rb = (bounds[q, 0], bounds[q, 1], bounds[q, 2])
        hint = poss[near, q] if near >= 0 else -1
        st = ChoiceState(s, beta, dt, cost, b)
        opt = ChoiceOptions(_NO, _YES, rb, hint)
        m, soc_n, _i, _r, lo[q], hi[q] = _choose(
            pfc, pbc, col, a0, start[q + 1] - a0, st, sc, lb, tr, opt
        )
        pos[q] = m
        if m >= 0:
            out[q], soc[q + 1] = col[a0 + m], soc_n
        else:  # no feasible candidate: the best effort over the whole row (rare)
            out[q], _, soc[q + 1] = choose_row(
                pf[q], pb[q], sv[q], ts[q], mt[q], s, beta, dt, cost, bflags, P
            )
    return q0


@njit(cache=True)  # out of line: rare, and one inlined _candidate less to compile
def _best_effort_step(w, ts, k, s, beta, dt, cost, bflags, P, x, sv, n_eval, c):  # type: ignore[no-untyped-def]
    """_sample_step without a feasible candidate: every candidate evaluated in full into x[1]
    ... x[5] and sv[0] (at standstill the first one's evaluation copied to the others), then
    choose_row_ir's best effort: (column, next SoC, current, resistance, SoC-dependent bits)."""
    sc = P.sc
    e_mt, e_mz, m_mt, m_mz = P.e_mt, P.e_mz, P.m_mt, P.m_mz
    for j in range(n_eval):
        r = _candidate(w, ts, x[0, j], k, sc, e_mt, e_mz, m_mt, m_mz)
        x[1, j], x[2, j], sv[0, j], x[3, j], x[4, j], x[5, j] = (
            r.pf, r.p_b, r.bits, r.p_em, r.brake, r.slip,
        )  # fmt: skip
    for j in range(n_eval, c):
        x[1, j], x[2, j], sv[0, j], x[3, j], x[4, j], x[5, j] = (
            x[1, 0], x[2, 0], sv[0, 0], x[3, 0], x[4, 0], x[5, 0],
        )  # fmt: skip
    best, _, soc_n, i_b, r_b, v1 = choose_row_ir(
        x[1], x[2], sv[0], ts, x[0], s, beta, dt, cost, bflags, P
    )
    return best, soc_n, i_b, r_b, v1


@njit(cache=True)
def run_fused(w, ts, frac, soc0, beta, dt, cost, bflags, P):  # type: ignore[no-untyped-def]
    """The fixed-β run from the shaft demand alone, sample by sample, no table: per sample the
    candidates of build_candidates (scratch row x[0]), each evaluated once (fuel power, P_b,
    motor electric power, brake, clutch slip power into x[1] ... x[5], violation bits into
    sv[0]; with the fitted models only fuel power, P_b and the bits, vectorised, the chosen
    split's other fields after the choice), the choice, and the chosen split's evaluate_flat
    fields into column q of ``out``. The tables are taken out of ``P`` once, before the loop.
    Returns (motor torque (n,), SoC (n + 1,), feasible (n,), column (n,), the chosen splits'
    fields (N_FIELDS, n), violation bits (n,))."""
    n = w.size
    c = frac.size + 2
    x = np.empty((7, c))
    sv = np.empty((1, c), dtype=np.int64)
    out = np.empty((N_FIELDS, n))
    viol = np.empty(n, dtype=np.int64)
    mto = np.empty(n)
    ok_all = np.empty(n, dtype=np.bool_)
    cols = np.empty(n, dtype=np.int64)
    soc = np.empty(n + 1)
    soc[0] = soc0
    sc, C = P.sc, consts_arrays(P)
    e_mt, e_mz, m_mt, m_mz = P.e_mt, P.e_mz, P.m_mt, P.m_mz
    bp, voc_t, rdis_t, rchg_t = P.soc_bp, P.voc, P.r_dis, P.r_chg
    xm, pf, pb, lb, svr = x[0], x[1], x[2], x[6], sv[0]  # x[6]: the bound scratch of _choose
    fit = sc[S_FUEL_MAP] < 0.5 and sc[S_LOSS_MAP] < 0.5
    for q in range(n):
        wq, tq, s, be = w[q], ts[q], soc[q], beta[q]
        _grid_row(wq, tq, frac, sc, xm)
        k = _sample_consts(wq, tq, sc, C)
        moving = k.moving
        # at standstill the motor torque applied is 0 whatever the candidate: every
        # candidate's evaluation is the first one's, and only the first can win a feasible
        # choice (the others tie with it and come later); the best effort has them copied
        n_eval = c if moving else 1
        if moving and fit:
            _eval_fit(wq, tq, k, sc, xm, pf, pb, svr)
        else:
            # a candidate with a SoC-independent violation is not evaluated further (its
            # torques tell): a feasible choice never takes it; the best effort, which ranks
            # them all, has them evaluated in full first
            for j in range(n_eval):
                tm, te, on, _we = split_torques(tq, xm[j], k)
                svr[j] = static_bits(tq, tm, te, on, k)
                if svr[j] == 0:
                    r = _candidate(wq, tq, xm[j], k, sc, e_mt, e_mz, m_mt, m_mz)
                    pf[j], pb[j], x[3, j], x[4, j], x[5, j] = r.pf, r.p_b, r.p_em, r.brake, r.slip
        b = _battery_consts(s, sc, bp, voc_t, rdis_t, rchg_t)
        v1 = 0
        st = ChoiceState(s, be, dt, cost, b)
        best, soc_n, i_b, r_b, _lo, _hi = _choose_inline(
            pf, pb, svr, _ZERO, n_eval, st, sc, lb, x, _FUSED
        )
        ok = best >= 0
        if not ok:  # no feasible candidate: the best effort over them all (rare)
            best, soc_n, i_b, r_b, v1 = _best_effort_step(
                wq, tq, k, s, be, dt, cost, bflags, P, x, sv, n_eval, c
            )
        tm_j = xm[best]
        tm, te, on, we = split_torques(tq, tm_j, k)  # the chosen split's torques (no maps)
        if ok and moving and fit:  # the chosen split's fields _eval_fit left out
            r = finish(wq, tq, tm, te, on, we, pf[best], loss_fit(tm, k), k, sc)
            x[3, best], x[4, best], x[5, best] = r.p_em, r.brake, r.slip
        _write_fields(
            out, q, wq, tm, te, on, we, pf[best], pb[best], x[3, best], x[4, best], x[5, best],
            b.voc, i_b, r_b, soc_n, sc[S_LHV],
        )  # fmt: skip
        mto[q], soc[q + 1], ok_all[q], cols[q], viol[q] = tm_j, soc_n, ok, best, svr[best] + v1
    return mto, soc, ok_all, cols, out, viol


@njit(cache=True)
def split_one(w, ts, frac, s, beta, dt, cost, bflags, P):  # type: ignore[no-untyped-def]
    """The whole ECMS step of one sample (the node's): run_fused over that one sample.
    Returns (motor torque, next SoC, feasible, column, the chosen split's evaluate_flat fields
    (N_FIELDS,), violation bits)."""
    wa, ta, ba = np.full(1, w), np.full(1, ts), np.full(1, beta)
    mt, soc, ok, col, out, viol = run_fused(wa, ta, frac, s, ba, dt, cost, bflags, P)
    return mt[0], soc[1], ok[0], col[0], out[:, 0].copy(), viol[0]
