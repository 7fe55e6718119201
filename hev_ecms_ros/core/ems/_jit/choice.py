"""The choice of eq. 24, compiled: per sample the cheapest feasible candidate at a SoC and β
(``choose_row_ir``, the best effort where none is feasible), and ``_choose``, the same choice
among a row's compact candidates with candidates that cannot win left unpriced and, on request,
the β interval over which the choice holds (the certified runs of a β solve).

The same candidate order, first candidate on ties, the same best-effort ranking as
``candidates.choose_index`` (the numpy reference).
"""

from __future__ import annotations

import numpy as np

from hev_ecms_ros.core.ems._jit.base import njit
from hev_ecms_ros.core.ems._jit.physics import battery_consts, battery_step
from hev_ecms_ros.core.ems.kernel_layout import (
    COST_ELECTROCHEMICAL,
    S_AUX,
    Choice,
)


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def _popcount(v):  # type: ignore[no-untyped-def]
    n = 0
    while v:
        n += v & 1
        v >>= 1
    return n


@njit(cache=True)
def choose_row_ir(pf, pb, sv, ts, mt, s, beta, dt, cost, bflags, P):  # type: ignore[no-untyped-def]
    """choose_index of one sample from its static row at SoC ``s``: (column, feasible, next SoC,
    the chosen candidate's battery current, resistance and SoC-dependent violation bits).

    The cheapest feasible candidate (first on ties, as argmin); if none, the best effort of
    ``candidates.choose_index`` (no battery flag, fewest flags, most motor torque for traction
    / least regeneration for braking).
    """
    sc = P.sc
    c = pf.size
    b = battery_consts(s, P)
    voc = b.voc
    best, best_h, best_soc, best_i, best_r = -1, np.inf, 0.0, 0.0, 0.0
    for j in range(c):
        if sv[j] != 0:
            continue
        i, r, soc_n, v1 = battery_step(pb[j], s, dt, b, sc)
        if v1 != 0:
            continue
        priced = voc * i if cost == COST_ELECTROCHEMICAL else pb[j]
        h = pf[j] + beta * priced
        if h < best_h:  # strict: the first of equal costs; inf / nan never taken
            best, best_h, best_soc, best_i, best_r = j, h, soc_n, i, r
    if best >= 0:
        return best, True, best_soc, best_i, best_r, 0
    sign = -1.0 if ts > 0.0 else 1.0
    best_key = np.inf
    best, best_v = 0, 0
    for j in range(c):
        i, r, soc_n, v1 = battery_step(pb[j], s, dt, b, sc)
        v = sv[j] + v1
        battery = 1.0 if (v & bflags) != 0 else 0.0
        secondary = min(max(sign * mt[j], -1e11), 1e11)
        key = battery * 1e15 + float(_popcount(v)) * 1e12 + secondary
        if key < best_key:
            best, best_key, best_soc, best_i, best_r, best_v = j, key, soc_n, i, r, v1
    return best, False, best_soc, best_i, best_r, best_v


@njit(cache=True)
def choose_row(pf, pb, sv, ts, mt, s, beta, dt, cost, bflags, P):  # type: ignore[no-untyped-def]
    """choose_row_ir's (column, feasible, next SoC)."""
    r = choose_row_ir(pf, pb, sv, ts, mt, s, beta, dt, cost, bflags, P)
    return r[0], r[1], r[2]


# _choose's flags and positions as its callers pass them: typed bool / int64, not literals, so
# that its three callers share one compiled copy (a literal argument compiles a copy of its own)
_YES, _NO = np.bool_(True), np.bool_(False)
_ZERO, _NONE = np.int64(0), np.int64(-1)


def _choose_fn(pfa, pba, sva, a0, count, st, sc, lb, tr, opt):  # type: ignore[no-untyped-def]
    """The feasible choice of eq. 24 at the state ``st`` (ChoiceState: SoC, β, time step, cost,
    the battery at that SoC) among the ``count`` candidates from position ``a0`` of ``pfa``
    (fuel power) and ``pba`` (P_b), those with ``sva[a0 + m] != 0`` left out when
    ``opt.use_sv`` (``opt`` the ChoiceOptions use_sv, track, rb, hint): a Choice (position, -1
    if none is feasible; its next SoC, current, resistance; the β interval of ``track``). The
    result of choose_row_ir's first loop (the cheapest feasible candidate, the first of equal
    costs).

    Candidates that cannot be the cheapest are not priced: ``h = P_f + β·P_batt`` is bounded
    below by ``P_f + β·(P_b + P_aux)`` for β >= 0 (electrochemical cost: V_oc·I >= P_b + P_aux,
    as I = 2P/(V_oc + sqrt(V_oc² − 4RP)) >= P/V_oc for either sign of P) and equals
    ``P_f + β·P_b`` (terminal cost). The cheapest bound is priced first; a candidate whose bound,
    lowered by a margin (1e-9 relative + 1e-6 W, some 10^6 times the rounding of either
    expression), exceeds the cheapest cost found is skipped: its cost is higher, so it is never
    the argmin. ``lb`` is scratch of at least ``count`` values. ``hint`` (>= 0, not with
    ``use_sv``): a position to price first instead of the cheapest bound's (e.g. another run's
    choice in this row), the bounds then computed in the same pass: the same result (the skip
    never drops the argmin, whichever candidate is priced first), one pass instead of two.

    ``track`` (``tr`` scratch (3, count), ``rb`` the row's (min P_b, max P_b, max |P_f|) over
    these candidates): the interval [lo, hi] of β' within [β/2, 2β] over which, from this
    state, the chosen candidate is still the strict argmin by more than a margin (1e-8 of the
    magnitudes |P_f| + |β·P_batt| of both + 1e-6 W, some 10^7 times the rounding of h there),
    so that the run at β' makes the same choice; empty (lo > hi) when the margin fails at β
    itself (a near tie). At a given state P_f and P_batt do not depend on β: each priced
    candidate's cost is a line in β, and every skipped one's cost lies above the line of its
    bound, whose slope P_b (+ P_aux) lies within the row's range: the interval is where all
    those lines stay above the chosen one's by the margin (the skipped ones taken together:
    their least bound, the row's extreme slopes and magnitudes). Infeasible candidates stay
    infeasible at any β (the feasibility depends on the state only); without a feasible
    candidate the interval is [0, ∞) (the best effort does not depend on β). Without
    ``track``: (0, 0)."""
    s, beta, dt, cost, b = st
    use_sv, track, _rb, hint = opt  # rb: the row bounds, not needed by the interval
    aux = sc[S_AUX]
    voc = b.voc
    prune = beta >= 0.0
    first = -1
    one_pass = prune and hint >= 0 and not use_sv
    if one_pass:
        first = hint
    elif prune:
        lb_min = np.inf
        for m in range(count):
            if use_sv and sva[a0 + m] != 0:
                lb[m] = np.inf
                continue
            x = beta * (pba[a0 + m] + aux) if cost == COST_ELECTROCHEMICAL else beta * pba[a0 + m]
            v = pfa[a0 + m] + x
            lb[m] = v - 1e-9 * (abs(pfa[a0 + m]) + 2.0 * abs(x)) - 1e-6
            if v < lb_min:
                lb_min, first = v, m
    best, best_h, best_soc, best_i, best_r = -1, np.inf, 0.0, 0.0, 0.0
    # track: the priced feasible candidates' (cost, P_batt, position) in tr[:, :n_priced]; lb
    # keeps the bounds of the skipped ones only (nan: priced or infeasible)
    n_priced = 0
    if first >= 0:
        if track:
            lb[first] = np.nan
        p = pba[a0 + first]
        i, r, soc_n, v1 = battery_step(p, s, dt, b, sc)
        if v1 == 0:
            priced = voc * i if cost == COST_ELECTROCHEMICAL else p
            h = pfa[a0 + first] + beta * priced
            if h < best_h:  # inf / nan never taken
                best, best_h, best_soc, best_i, best_r = first, h, soc_n, i, r
            if track:
                tr[0, 0], tr[1, 0], tr[2, 0] = h, priced, first
                n_priced = 1
    for m in range(count):
        if m == first or (use_sv and sva[a0 + m] != 0):
            continue
        if one_pass:
            x = beta * (pba[a0 + m] + aux) if cost == COST_ELECTROCHEMICAL else beta * pba[a0 + m]
            v = pfa[a0 + m] + x
            lb[m] = v - 1e-9 * (abs(pfa[a0 + m]) + 2.0 * abs(x)) - 1e-6
        if prune and lb[m] > best_h:
            continue
        if track:
            lb[m] = np.nan
        p = pba[a0 + m]
        i, r, soc_n, v1 = battery_step(p, s, dt, b, sc)
        if v1 != 0:
            continue
        priced = voc * i if cost == COST_ELECTROCHEMICAL else p
        h = pfa[a0 + m] + beta * priced
        if h < best_h or (h == best_h and m < best):  # the first of equal costs
            best, best_h, best_soc, best_i, best_r = m, h, soc_n, i, r
        if track:
            tr[0, n_priced], tr[1, n_priced], tr[2, n_priced] = h, priced, m
            n_priced += 1
    lo, hi = 0.0, 0.0
    if track:
        lo, hi = _interval(pfa, pba, a0, count, beta, cost, aux, best, best_h, lb, tr, n_priced)
    return Choice(best, best_soc, best_i, best_r, lo, hi)


# one compiled copy for the table runs (compile time); inlined into the per-sample step of
# the fused run and the node (their hot loop: no call with array arguments per sample)
_choose = njit(cache=True)(_choose_fn)
_choose_inline = njit(cache=True, inline="always")(_choose_fn)


@njit(cache=True, inline="always")
def _interval(pfa, pba, a0, count, beta, cost, aux, best, best_h, lb, tr, n_priced):  # type: ignore[no-untyped-def]
    """``_choose``'s β interval of its choice ``best`` (see there): the priced candidates'
    lines from ``tr``, the skipped ones' bound lines from ``lb`` (nan elsewhere; a bound
    carries its own margin, 1e-9 of its magnitude + 1e-6 W)."""
    if best < 0:
        return 0.0, np.inf
    if not beta > 0.0:
        return np.inf, -np.inf
    lo, hi = 0.5 * beta, 2.0 * beta
    c_b = 0.0
    for k in range(n_priced):
        if tr[2, k] == best:
            c_b = tr[1, k]
    mag_b = abs(pfa[a0 + best]) + abs(beta * c_b)
    top = best_h + 1e-8 * mag_b + 1e-6  # the chosen line, raised by its margin
    for k in range(n_priced):  # the priced candidates: their own lines
        if tr[2, k] == best:
            continue
        slope = tr[1, k]
        mag = abs(pfa[a0 + np.int64(tr[2, k])]) + abs(beta * slope)
        g = tr[0, k] - top - 1e-8 * mag
        if not g > 0.0:
            return np.inf, -np.inf
        # it meets the chosen line's margin at β' = β − g / (slope − c_b): below β if it is
        # steeper, above if it is flatter; divided only where that narrows the interval
        ds = slope - c_b
        if ds > 0.0 and g < (beta - lo) * ds:
            lo = beta - g / ds
        elif ds < 0.0 and g < (beta - hi) * ds:
            hi = beta - g / ds
    ea = aux if cost == COST_ELECTROCHEMICAL else 0.0
    for m in range(count):  # the skipped ones: their bounds' lines, slope P_b (+ P_aux)
        g = lb[m] - top  # nan (not skipped) fails every test below
        if g <= 0.0:
            return np.inf, -np.inf
        ds = pba[a0 + m] + ea - c_b
        if ds > 0.0 and g < (beta - lo) * ds:
            lo = beta - g / ds
        elif ds < 0.0 and g < (beta - hi) * ds:
            hi = beta - g / ds
    return lo, hi


@njit(cache=True)
def choose_rows(pf, pb, sv, ts, mt, soc, beta, dt, cost, bflags, P):  # type: ignore[no-untyped-def]
    """choose_row for every sample at the SoC given per sample: (columns, feasible, next SoC)."""
    n = pf.shape[0]
    idx = np.empty(n, dtype=np.int64)
    ok = np.empty(n, dtype=np.bool_)
    nxt = np.empty(n)
    for q in range(n):
        idx[q], ok[q], nxt[q] = choose_row(
            pf[q], pb[q], sv[q], ts[q], mt[q], soc[q], beta[q], dt, cost, bflags, P
        )
    return idx, ok, nxt
