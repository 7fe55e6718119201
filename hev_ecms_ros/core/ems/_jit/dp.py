"""Dynamic programming over the SoC grid, compiled: the stage cost (``stage``, with the best
effort where no candidate is feasible), each sample's candidate columns, the backward pass
(every candidate over the grid SoCs of a band at once) and the forward pass from the true SoC.
The interpolation of the cost-to-go is ``dp._interp``'s, operation for operation.

The backward pass prices a candidate's battery step and interpolation at every node of the band
in one loop (``_step_min``) on the cell offset of the band's middle node, checked at every
node; ``_dp_next`` and ``_dp_min`` price the few candidate-stages where it does not hold. The
loop is kept in ``dp_backward`` itself (inlined) with unsigned indices: a call with arrays per
candidate costs numba a reference count per array, and a signed index a negative-index test
that keeps the loop from being vectorised.

The band (``dp_band``): the optimal plan from the initial SoC reads the cost-to-go only at
the grid SoCs reachable from it, so the backward pass computes each sample's row over a node
interval [lo_k, hi_k] that holds them (from the sample's extreme candidate battery powers).
That band is checked, not assumed: every other node holds OUTSIDE, a value so negative that
any cost that depends on it comes out below OUTSIDE_READ; the passes report such a cost, and
``kernels.dp_passes`` then repeats them over the whole grid. Otherwise the values in the band
are the whole-grid pass's bit for bit (the same arithmetic on the same values), and so is the
forward pass.

The node step (``node_step``): at a grid node the backward pass, ``unavoidable`` and the best
effort's test take the battery step in an algebraically equal form of the plant's
(``physics._battery_step``) without a division per (node, candidate) pair: the current
I = (V_oc − sqrt(V_oc² − 4·R·P))·h with h = 1/(2R) per node and sign (eq. 16 in its
textbook form), and the next SoC as a grid position, x − c·I with c = dt/(3600·Q·step) and x
the node's own position (eq. 17 over the grid step). Its results differ from the plant's by
rounding only: the root's cancellation leaves |ΔI| <= u·V_oc/(2R) + a few u·|I| (u = 2⁻⁵³;
with this pack's V_oc <= 257.3 V and R >= 0.29 Ω below 5e-14 A + 1e-15·|I|, i.e. below 1e-16 of
SoC per 1 s step for a 6 Ah pack), and the position carries one rounding of x where the
plant's carries one of the SoC divided by the step (about 2e-13 of a grid step either way).
``dp.grid_step`` is the numpy reference's node step, operation for operation. The forward
pass, the floors (``dp_floor``) and the band (``dp_band``) step from SoCs off the grid with the
plant's arithmetic: the forward pass's trajectory is the plant's, the floors are the same
numbers on both paths, and the band is an estimate the passes check."""

from __future__ import annotations

import math

import numpy as np

from hev_ecms_ros.core.ems._jit.base import njit
from hev_ecms_ros.core.ems._jit.choice import choose_row
from hev_ecms_ros.core.ems._jit.physics import (
    battery_consts,
    battery_step,
)
from hev_ecms_ros.core.ems.kernel_layout import (
    COST_ELECTROCHEMICAL,
    CURRENT_TOL,
    S_AUX,
    S_CAPACITY_AH,
    S_MAX_CHG_I,
    S_MAX_DIS_I,
    S_SOC_MAX,
    S_SOC_MIN,
    V_BATTERY_CURRENT,
    V_BATTERY_POWER,
    V_SOC_LIMIT,
)

# the value of the cost-to-go table outside a row's band: a read of it that the interpolation
# uses (with a weight of at least 1e-9, _grid_cell) makes a total below OUTSIDE_READ, far below
# any cost (|J| < 1e12 J: fuel energy and the terminal penalty), and a minimum keeps it
OUTSIDE = -1.0e300
OUTSIDE_READ = -1.0e200


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def _grid_cell(pos, g):  # type: ignore[no-untyped-def]
    """The cell of dp._interp at a grid position already clamped to [0, g - 1]: (lower node
    i0, fraction f, snapped to 0 or 1 within 1e-9)."""
    i0 = min(np.int64(math.floor(pos)), g - 2)
    f = pos - i0
    if f < 1e-9:
        f = 0.0
    elif f > 1.0 - 1e-9:
        f = 1.0
    return i0, f


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def _lerp_j(a, b, f, above):  # type: ignore[no-untyped-def]
    """dp._interp between the nodes' J values a and b at fraction f: ∞ next to an ∞ node, but
    b where a is ∞ and the point lies at or above the row's feasible floor (``above``)."""
    if f <= 0.0:
        val = a
    elif f >= 1.0 or (above and a == np.inf):
        val = b
    else:
        val = a * (1.0 - f) + b * f
    return np.inf if math.isnan(val) else val


@njit(cache=True, inline="always")
def _interp_j(j_next, fpos, soc, s_min, step):  # type: ignore[no-untyped-def]
    """dp._interp of one value (``fpos`` the grid position of the row's feasible floor)."""
    g = j_next.size
    pos = (soc - s_min) / step
    if not ((pos >= -1e-9) and (pos <= g - 1 + 1e-9)):
        return np.inf
    pc = min(max(pos, 0.0), g - 1.0)
    i0, f = _grid_cell(pc, g)
    return _lerp_j(j_next[i0], j_next[i0 + 1], f, pc >= fpos)


@njit(cache=True)
def stage(pf, pb, sv, ts, mt, cols, s, b, j_next, fpos, s_min, step, dt, bflags, P):  # type: ignore[no-untyped-def]
    """DP's stage (dp._stage) at one SoC for the candidate columns ``cols`` of one sample (all
    SoC-independently feasible), with the best effort over all candidates where none of them
    is feasible; ``fpos`` the grid position of ``j_next``'s feasible floor. Returns (min total
    cost, its position in cols (cols.size: the best effort), its next SoC, the best effort's
    motor torque, the fuel-only choice's position and next SoC)."""
    sc = P.sc
    best_t, best_c, best_soc = np.inf, -1, 0.0
    any_feas = False
    fb_t, fb_c, fb_soc = np.inf, -1, 0.0  # the forward pass's fallback: fuel alone
    g = j_next.size
    for q in range(cols.size):
        j = cols[q]
        _i, _r, soc_n, v1 = battery_step(pb[j], s, dt, b, sc)
        if sv[j] + v1 != 0:
            continue
        any_feas = True
        fuel = pf[j] * dt
        # _interp_j written out with its scalar parts: an array argument of an inlined call
        # costs a reference count per candidate
        pos = (soc_n - s_min) / step
        val = np.inf
        if (pos >= -1e-9) and (pos <= g - 1 + 1e-9):
            pc = min(max(pos, 0.0), g - 1.0)
            i0, f = _grid_cell(pc, g)
            val = _lerp_j(j_next[i0], j_next[i0 + 1], f, pc >= fpos)
        total = fuel + val
        if total < best_t:
            best_t, best_c, best_soc = total, q, soc_n
        if fuel < fb_t:
            fb_t, fb_c, fb_soc = fuel, q, soc_n
    extra_mt = 0.0
    if not any_feas:  # the best effort over all candidates, β = 0 (as dp._stage)
        total, soc_n, extra_mt = best_effort(
            pf, pb, sv, ts, mt, s, j_next, fpos, s_min, step, dt, bflags, P
        )
        if total < best_t:
            best_t, best_c, best_soc = total, cols.size, soc_n
        fb_c, fb_soc = cols.size, soc_n
    return best_t, best_c, best_soc, extra_mt, fb_c, fb_soc


@njit(cache=True)
def best_effort(pf, pb, sv, ts, mt, s, j_next, fpos, s_min, step, dt, bflags, P):  # type: ignore[no-untyped-def]
    """The best effort of a sample at SoC ``s`` (dp._best_effort): the split the ECMS chooses
    over all candidates at β = 0, through the plant's arithmetic; (its fuel energy + J_{k+1}
    at its next SoC, that next SoC, its motor torque)."""
    # np.int64(...): an int64 argument, not the literal 0 (one compiled choose_row, not two)
    jj, _, soc_n = choose_row(
        pf, pb, sv, ts, mt, s, 0.0, dt, np.int64(COST_ELECTROCHEMICAL), bflags, P
    )
    total = pf[jj] * dt + _interp_j(j_next, fpos, soc_n, s_min, step)
    return total, soc_n, mt[jj]


@njit(cache=True)
def stage_power(pf, sv, ts, mt, kt, price, bit):  # type: ignore[no-untyped-def]
    """kernels.with_stage_power's fuel power (n, c): pf + price[k]·(T_s − T_m − T_max)·ω_run
    where the violation bit ``bit`` (ENGINE_TORQUE) is set, pf + price[k]·0 elsewhere (kt: the
    sample constants, te_max at 2, w_run at 1; ``price`` per sample); numpy's operations in
    numpy's order."""
    n, c = pf.shape
    out = np.empty((n, c))
    for k in range(n):
        te_max, w_run, tsk, pk = kt[k, 2], kt[k, 1], ts[k], price[k]
        for j in range(c):
            p_over = (tsk - mt[k, j] - te_max) * w_run if (sv[k, j] & bit) != 0 else 0.0
            out[k, j] = pf[k, j] + pk * p_over
    return out


@njit(cache=True)
def grid_nodes(grid, P):  # type: ignore[no-untyped-def]
    """The battery quantities of every node of ``grid`` that node_step reads: (V_oc, R_dis,
    R_chg, 1/(2·R_dis), 1/(2·R_chg), the discharge and charge current limits), each (G,);
    battery_consts per node."""
    g = grid.size
    voc, r_dis, r_chg = np.empty(g), np.empty(g), np.empty(g)
    i_dis, i_chg = np.empty(g), np.empty(g)
    for x in range(g):
        voc[x], r_dis[x], r_chg[x], i_dis[x], i_chg[x] = battery_consts(grid[x], P)
    h_dis = 1.0 / (2.0 * r_dis)
    h_chg = 1.0 / (2.0 * r_chg)
    return voc, r_dis, r_chg, h_dis, h_chg, i_dis, i_chg


@njit(cache=True)
def grid_scales(s_min, step, dt, sc):  # type: ignore[no-untyped-def]
    """node_step's constants: (c = dt/(3600·Q·step), the window's bottom and top as grid
    positions)."""
    c = dt / (3600.0 * sc[S_CAPACITY_AH] * step)
    return c, (sc[S_SOC_MIN] - s_min) / step, (sc[S_SOC_MAX] - s_min) / step


@njit(cache=True, inline="always")
def node_step(p_tot, xp, voc, r, h, i_dis_max, i_chg_max, c, lim_lo, lim_hi):  # type: ignore[no-untyped-def]
    """The battery step at the grid node of position ``xp`` (module docstring): (next SoC as a
    grid position, the SoC-dependent violation bits); ``p_tot`` P_b + P_aux, ``r`` and ``h``
    the node's R and 1/(2R) of its sign. A current of 0 where the battery cannot deliver the
    power (the V_BATTERY_POWER bit set)."""
    disc = voc * voc - 4.0 * r * p_tot
    ok = disc >= 0.0
    i = (voc - math.sqrt(max(disc, 0.0))) * h if ok else 0.0
    pos = xp - c * i
    viol = 0
    if (i > i_dis_max + CURRENT_TOL) or (i < -i_chg_max - CURRENT_TOL):
        viol += V_BATTERY_CURRENT
    if not ok:
        viol += V_BATTERY_POWER
    if ((pos < lim_lo) and (pos < xp)) or ((pos > lim_hi) and (pos > xp)):
        viol += V_SOC_LIMIT
    return pos, viol


@njit(cache=True)
def unavoidable(pb, sv, col_ptr, col_idx, grid, s_min, step, dt, P):  # type: ignore[no-untyped-def]
    """dp.unavoidable_shortfall: per sample (n,), whether no candidate column is feasible at
    any node of ``grid`` (the backward pass's test: no SoC-independent violation and none from
    node_step). The nodes from the grid's middle on, wrapping round: a sample with a feasible
    split usually has one there, and the search stops at the first."""
    sc = P.sc
    n = pb.shape[0]
    g = grid.size
    voc, r_dis, r_chg, h_dis, h_chg, i_dis, i_chg = grid_nodes(grid, P)
    c, lim_lo, lim_hi = grid_scales(s_min, step, dt, sc)
    out = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        found = False
        for i in range(g):
            x = (g // 2 + i) % g
            for e in range(col_ptr[k], col_ptr[k + 1]):
                jc = col_idx[e]
                if sv[k, jc] != 0:
                    continue
                p_tot = pb[k, jc] + sc[S_AUX]
                dis = p_tot > 0.0
                v1 = node_step(
                    p_tot, float(x), voc[x], r_dis[x] if dis else r_chg[x],
                    h_dis[x] if dis else h_chg[x], i_dis[x], i_chg[x], c, lim_lo, lim_hi,
                )[1]  # fmt: skip
                if v1 == 0:
                    found = True
                    break
            if found:
                break
        out[k] = not found
    return out


@njit(cache=True)
def dp_columns(sv, mt):  # type: ignore[no-untyped-def]
    """dp.solve_dp's candidate columns of every row as CSR (ptr (n + 1,), idx): the columns
    without a SoC-independent violation (all of them where none is left), each dropped when
    its motor torque equals (==) that of an earlier kept one; in column order. The columns of
    numpy.unique's first occurrences, sorted (finite torques). In a row whose torques do not
    decrease (build_candidates' grid) the kept ones do not either, so a torque equal to an
    earlier kept one equals the last kept: one comparison instead of the search."""
    n, c = mt.shape
    ptr = np.empty(n + 1, dtype=np.int64)
    idx = np.empty(n * c, dtype=np.int64)
    m = 0
    for k in range(n):
        ptr[k] = m
        any_ok = False
        for j in range(c):
            if sv[k, j] == 0:
                any_ok = True
                break
        rising = True
        for j in range(1, c):
            rising &= mt[k, j - 1] <= mt[k, j]
        for j in range(c):
            if any_ok and sv[k, j] != 0:
                continue
            t = mt[k, j]
            dup = False
            if rising:
                dup = m > ptr[k] and mt[k, idx[m - 1]] == t
            else:
                for e in range(ptr[k], m):
                    if mt[k, idx[e]] == t:
                        dup = True
                        break
            if not dup:
                idx[m] = j
                m += 1
    ptr[n] = m
    return ptr, idx[:m].copy()


@njit(cache=True)
def _dp_next(p_b, xpos, voc, r_dis, r_chg, h_dis, h_chg, i_dis, i_chg, cs, sc, pcs, use, g):  # type: ignore[no-untyped-def]
    """node_step of one candidate (battery power ``p_b``) at the grid nodes of positions
    ``xpos`` (a band of the g-node grid) at once (their battery quantities, grid_nodes; ``cs``
    grid_scales), and where its next SoC lies: ``use[x]`` 0 infeasible, 1 feasible with the
    next SoC on the grid (``pcs[x]`` its position, clamped), 2 feasible off the grid
    (cost-to-go ∞). The loop has no branch and no division left once node_step is inlined:
    several nodes per instruction."""
    c, lim_lo, lim_hi = cs
    top = g - 1 + 1e-9
    p_tot = p_b + sc[S_AUX]
    dis = p_tot > 0.0
    rr = r_dis if dis else r_chg
    hh = h_dis if dis else h_chg
    for x in range(xpos.size):
        pos, v1 = node_step(
            p_tot, xpos[x], voc[x], rr[x], hh[x], i_dis[x], i_chg[x], c, lim_lo, lim_hi
        )
        inside = (pos >= -1e-9) & (pos <= top)
        pcs[x] = min(max(pos, 0.0), g - 1.0) if inside else 0.0
        use[x] = 0 if v1 != 0 else (1 if inside else 2)


@njit(cache=True)
def _dp_min_run(fuel, jn, pcs, base, best, lower, feasible, fpos):  # type: ignore[no-untyped-def]
    """_dp_min over a run of nodes whose cells are consecutive: node t reads the cell
    ``base + t`` (``jn`` the cost-to-go from node ``base`` on), with _grid_cell's fraction and
    _lerp_j's interpolation written as selects (contiguous reads: several nodes per
    instruction), ``lower[t]`` the lower of it and ``best[t]``."""
    for t in range(lower.size):
        p = pcs[t]
        f = p - (base + t)
        f = 0.0 if f < 1e-9 else (1.0 if f > 1.0 - 1e-9 else f)
        a, b = jn[t], jn[t + 1]
        up = (f >= 1.0) | ((a == np.inf) & (p >= fpos))  # selects, no branch
        val = a if f <= 0.0 else (b if up else a * (1.0 - f) + b * f)
        total = fuel + (np.inf if math.isnan(val) else val)
        bt = best[t]
        lower[t] = total if total < bt else bt
        feasible[t] = True


@njit(cache=True)
def _one_run(pcs, use, c, top):  # type: ignore[no-untyped-def]
    """Whether the nodes ``pcs``/``use`` (from a run's first node, whose cell is ``c``) are
    all one run of _dp_min's scan: every one on the grid, node t reading cell c + t."""
    bad = 0
    for t in range(1, pcs.size):
        lo = c + t
        p = pcs[t]
        bad |= (use[t] != 1) | (p < lo) | (p >= lo + 1.0) | (lo > top)
    return bad == 0


@njit(cache=True, inline="always")
def _off_run(use, best, lower, feasible, a, e):  # type: ignore[no-untyped-def]
    """_dp_min at the nodes a..e - 1, each infeasible or off the grid (∞, never below best)."""
    for x in range(a, e):
        if use[x] != 0:
            feasible[x] = True
        lower[x] = best[x]


@njit(cache=True)
def _dp_min(fuel, j_next, fpos, pcs, use, best, lower, feasible):  # type: ignore[no-untyped-def]
    """``lower[x]`` := the lower of ``best[x]`` and the candidate's total cost (its fuel energy
    + J_{k+1} at its next SoC, _interp_j's interpolation, ``fpos`` the floor's grid position);
    ``feasible[x]`` set where it is feasible. Into another array than ``best``: a store of
    every node, where an update in place is a masked store (slower, several per run).
    The nodes whose next SoC lies on the grid come in runs whose cells are consecutive (the
    next SoC of one candidate moves by about one node per node), each priced by _dp_min_run."""
    top = j_next.size - 2.0  # the highest cell's lower node
    nb = lower.size
    # the usual case: the nodes from the first on the grid to the last are one run (checked
    # at once, several nodes per instruction), the others off the grid or infeasible
    x0, xe = 0, nb
    while x0 < nb and use[x0] != 1:
        x0 += 1
    while xe > x0 and use[xe - 1] != 1:
        xe -= 1
    if x0 < xe:
        c = min(math.floor(pcs[x0]), top)
        if _one_run(pcs[x0:xe], use[x0:xe], c, top):
            _off_run(use, best, lower, feasible, 0, x0)
            _off_run(use, best, lower, feasible, xe, nb)
            i0 = np.int64(c)
            _dp_min_run(
                fuel, j_next[i0 : i0 + xe - x0 + 1], pcs[x0:xe], c, best[x0:xe],
                lower[x0:xe], feasible[x0:xe], fpos,
            )  # fmt: skip
            return
    x = 0
    while x < nb:
        u = use[x]
        if u != 1:  # infeasible, or off the grid (∞, never below best)
            if u != 0:
                feasible[x] = True
            lower[x] = best[x]
            x += 1
            continue
        c = min(math.floor(pcs[x]), top)  # _grid_cell's lower node
        x1 = x + 1
        while x1 < nb and use[x1] == 1:  # the run: node x1 reads cell c + (x1 - x)
            lo = c + (x1 - x)
            p = pcs[x1]
            if not ((p >= lo) and (p < lo + 1.0) and (lo <= top)):
                break
            x1 += 1
        i0 = np.int64(c)
        _dp_min_run(
            fuel, j_next[i0 : i0 + x1 - x + 1], pcs[x:x1], c, best[x:x1], lower[x:x1],
            feasible[x:x1], fpos,
        )  # fmt: skip
        x = x1


@njit(cache=True)
def dp_band(pb, sv, col_ptr, col_idx, grid, soc0, s_min, step, dt, P):  # type: ignore[no-untyped-def]
    """The node band of every cost-to-go row, (lo (n + 1,), hi (n + 1,)) inclusive: row 0 the
    cells around ``soc0`` that the cost-to-go and costate at it read (dp._interp, dp.costate),
    row k + 1 the cells reached from row k's band: from its lowest SoC after the candidate that
    draws the most power (the current at most the pack's discharge limit), to its highest after
    the one that draws the least (at most the charge limit). An estimate the passes check."""
    sc = P.sc
    n = pb.shape[0]
    g = grid.size
    cap = 3600.0 * sc[S_CAPACITY_AH]
    i_dis_top = sc[S_MAX_DIS_I] + CURRENT_TOL
    i_chg_top = sc[S_MAX_CHG_I] + CURRENT_TOL
    lo = np.empty(n + 1, dtype=np.int64)
    hi = np.empty(n + 1, dtype=np.int64)
    i0 = min(max(np.int64(math.floor((soc0 - s_min) / step + 1e-9)), 0), g - 2)
    lo[0], hi[0] = max(i0 - 1, 0), min(i0 + 2, g - 1)
    for k in range(n):
        cols = col_idx[col_ptr[k] : col_ptr[k + 1]]
        p_lo, p_hi = np.inf, -np.inf
        for q in range(cols.size):
            p = pb[k, cols[q]]
            if sv[k, cols[q]] == 0:
                p_lo, p_hi = min(p_lo, p), max(p_hi, p)
        if p_lo > p_hi:  # no candidate feasible at any SoC: the best effort over all of them
            for j in range(pb.shape[1]):
                p_lo, p_hi = min(p_lo, pb[k, j]), max(p_hi, pb[k, j])
        s_a, s_b = grid[lo[k]], grid[hi[k]]
        i_hi = min(battery_step(p_hi, s_a, dt, battery_consts(s_a, P), sc)[0], i_dis_top)
        i_lo = max(battery_step(p_lo, s_b, dt, battery_consts(s_b, P), sc)[0], -i_chg_top)
        a = (s_a - dt * i_hi / cap - s_min) / step
        b = (s_b - dt * i_lo / cap - s_min) / step
        lo[k + 1] = min(max(np.int64(math.floor(max(a, -1.0))), 0), g - 1)
        hi[k + 1] = max(min(np.int64(math.ceil(min(b, g + 0.0))), g - 1), 0)
    return lo, hi


@njit(cache=True)
def dp_floor(pb, sv, col_ptr, col_idx, grid, b_end, dt, P):  # type: ignore[no-untyped-def]
    """The feasible floor of every cost-to-go row (n + 1,) (dp._floors, dp.floor_step): from
    ``b_end`` (kernels.end_floor) backwards, b_k from b_{k+1} and the highest next SoC at b_{k+1} of
    the sample's columns without a violation other than the SoC limit."""
    sc = P.sc
    n = pb.shape[0]
    fl = np.empty(n + 1)
    fl[n] = b_end
    lowest = grid[0]
    for k in range(n - 1, -1, -1):
        b = fl[k + 1]
        bc = battery_consts(b, P)
        hi = -np.inf
        for e in range(col_ptr[k], col_ptr[k + 1]):
            jc = col_idx[e]
            if sv[k, jc] != 0:
                continue
            _i, _r, soc_n, v1 = battery_step(pb[k, jc], b, dt, bc, sc)
            if (v1 & ~V_SOC_LIMIT) == 0 and soc_n > hi:
                hi = soc_n
        fl[k] = lowest if hi == -np.inf else max(lowest, b + (b - hi))
    return fl


# dp_backward's node arrays are padded by PAD nodes past the grid: every band's loop runs over
# a multiple of PAD nodes, whole vectors with no scalar tail (the compiled loop takes 16 nodes
# per step with 8-wide vectors, 8 with 4-wide ones); the nodes past the band are priced into
# values no one reads
PAD = 16


@njit(cache=True, inline="always")
def _pad(x, size):  # type: ignore[no-untyped-def]
    """``x`` followed by copies of its last value up to ``size`` values."""
    out = np.empty(size)
    out[: x.size] = x
    out[x.size :] = x[x.size - 1]
    return out


@njit(cache=True, inline="always")
def _step_min(  # type: ignore[no-untyped-def]
    p_tot, fuel, a, ep, voc, r, h, i_dis, i_chg, cs, gm, jp, base, s, fpos, buf, ob, ol, feasible
):
    """One candidate (P_b + P_aux ``p_tot``, stage energy ``fuel``) at the nodes a..ep - 1 (the
    band and its padding to a whole number of vectors) in one pass: node_step, then _dp_min's
    interpolation and minimum on the assumption that node x reads the cell x + ``s``
    (``jp[base + x]`` is J_{k+1} at that cell; ``r``, ``h`` the nodes' R and 1/(2R) of the
    candidate's sign; ``cs`` grid_scales; ``gm`` the grid's last node as a float). The lower of
    ``buf[ob + x]`` and the candidate's total into ``buf[ol + x]``, ``feasible[x]`` set to 1
    where it is feasible. Returns whether the assumption held: every node on the grid (use 1 of
    _dp_next) lies in its cell x + s, at most the highest cell (then each one's cell is
    _grid_cell's, and every node's value is _dp_min's); else the caller prices it again (the
    padding's nodes are checked too: a miss there only costs that repeat). Indices unsigned: no
    negative-index test per read, so the loop is vectorised."""
    c, lim_lo, lim_hi = cs
    top = gm + 1e-9
    ctop = gm - 1.0
    bad = False
    for x in range(a, ep):
        xf = float(x)
        pos, v1 = node_step(p_tot, xf, voc[x], r[x], h[x], i_dis[x], i_chg[x], c, lim_lo, lim_hi)
        p = min(max(pos, 0.0), gm)
        on_grid = (v1 == 0) & (pos >= -1e-9) & (pos <= top)
        lo = xf + s
        bad |= on_grid & ((p < lo) | (p >= lo + 1.0) | (lo > ctop))
        f = p - lo
        f = 0.0 if f < 1e-9 else (1.0 if f > 1.0 - 1e-9 else f)
        ja, jb = jp[base + x], jp[base + x + np.uint64(1)]
        up = (f >= 1.0) | ((ja == np.inf) & (p >= fpos))  # selects, no branch
        val = ja if f <= 0.0 else (jb if up else ja * (1.0 - f) + jb * f)
        total = fuel + (np.inf if math.isnan(val) else val)
        bt = buf[ob + x]
        buf[ol + x] = total if (on_grid & (total < bt)) else bt
        feasible[x] |= 1 if v1 == 0 else 0  # an int64 per node: no byte-wise update
    return not bad


@njit(cache=True)
def dp_backward(  # type: ignore[no-untyped-def]
    pf, pb, sv, ts, mt, col_ptr, col_idx, grid, j_end, fl, s_min, step, dt, bflags, P, lo, hi
):
    """The cost-to-go table (n + 1, G) of dp.solve_dp (``col_ptr``/``col_idx``: each sample's
    candidate columns, CSR; ``fl`` each row's feasible floor, dp_floor) over each row's band
    lo[k]..hi[k] (OUTSIDE elsewhere): per sample, candidate by candidate over the band at once
    (the minimum over the candidates is the same whatever the order), the best effort where no
    candidate is feasible at a node (node_step's test). Returns (table, whether no band node
    depends on a node outside its band).

    A candidate's next SoC moves by about one node per node, so its nodes on the grid nearly
    always read the cells x + s for one offset s (_dp_min's single run): s is taken from the
    band's middle node and the candidate priced in one pass on it (_step_min), which checks
    it; where it does not hold (a few candidate-stages per plan) the candidate is priced again
    by _dp_next and _dp_min. Everything a candidate-stage touches is indexed in arrays of this
    function (no array passed per candidate: numba counts references per array argument)."""
    sc = P.sc
    n = pf.shape[0]
    g = grid.size
    gp = g + PAD
    jtab = np.full((n + 1, g), OUTSIDE)
    jtab[n, lo[n] : hi[n] + 1] = j_end[lo[n] : hi[n] + 1]
    voc, r_dis, r_chg, h_dis, h_chg, i_dis, i_chg = grid_nodes(grid, P)
    voc, r_dis, r_chg = _pad(voc, gp), _pad(r_dis, gp), _pad(r_chg, gp)
    h_dis, h_chg, i_dis, i_chg = _pad(h_dis, gp), _pad(h_chg, gp), _pad(i_dis, gp), _pad(i_chg, gp)
    cs = grid_scales(s_min, step, dt, sc)
    gm = g - 1.0
    aux = sc[S_AUX]
    xpos = np.arange(g).astype(np.float64)  # the nodes' own grid positions (_dp_next)
    feasible = np.zeros(gp, dtype=np.int64)  # 1: some candidate feasible at the node
    pcs = np.empty(g)
    use = np.empty(g, dtype=np.int64)
    # J_{k+1} with g nodes of ∞ either side: jp[g + s + x] is J_{k+1}[x + s] for any offset
    # |s| < g of a node x < gp (the value read where the offset does not hold is never used)
    jp = np.full(3 * g + PAD + 1, np.inf)
    buf = np.full(2 * gp, np.inf)  # the lowest costs so far and the candidate's, by turns
    inside = True
    for k in range(n - 1, -1, -1):
        cols = col_idx[col_ptr[k] : col_ptr[k + 1]]
        j_next = jtab[k + 1]
        jp[g : 2 * g] = j_next
        fpos = (fl[k + 1] - s_min) / step
        la, le = lo[k], hi[k] + 1
        a, e = np.uint64(la), np.uint64(le)
        ep = np.uint64(la + (le - la + PAD - 1) // PAD * PAD)
        xm = (la + le - 1) // 2  # the band's middle node
        ob, ol = 0, gp
        buf[la:le] = np.inf
        feasible[la:le] = 0
        for q in range(cols.size):
            jc = cols[q]
            if sv[k, jc] != 0:  # infeasible at every SoC
                continue
            p_tot = pb[k, jc] + aux
            fuel = pf[k, jc] * dt
            dis = p_tot > 0.0
            rm, hm = (r_dis[xm], h_dis[xm]) if dis else (r_chg[xm], h_chg[xm])
            pm = node_step(
                p_tot, float(xm), voc[xm], rm, hm, i_dis[xm], i_chg[xm], cs[0], cs[1], cs[2]
            )[0]
            cell = np.int64(min(math.floor(min(max(pm, 0.0), gm)), gm - 1.0))  # _grid_cell's
            s = min(max(cell - xm, 1 - g), g - 1)
            base = np.uint64(g + s)
            if dis:
                ok = _step_min(
                    p_tot, fuel, a, ep, voc, r_dis, h_dis, i_dis, i_chg, cs, gm, jp, base,
                    float(s), fpos, buf, np.uint64(ob), np.uint64(ol), feasible,
                )  # fmt: skip
            else:
                ok = _step_min(
                    p_tot, fuel, a, ep, voc, r_chg, h_chg, i_dis, i_chg, cs, gm, jp, base,
                    float(s), fpos, buf, np.uint64(ob), np.uint64(ol), feasible,
                )  # fmt: skip
            if not ok:  # the general scan, from the same lowest costs
                _dp_next(
                    pb[k, jc], xpos[la:le], voc[la:le], r_dis[la:le], r_chg[la:le],
                    h_dis[la:le], h_chg[la:le], i_dis[la:le], i_chg[la:le], cs, sc, pcs, use, g,
                )  # fmt: skip
                _dp_min(
                    fuel, j_next, fpos, pcs[: le - la], use[: le - la], buf[ob + la : ob + le],
                    buf[ol + la : ol + le], feasible[la:le],
                )  # fmt: skip
            ob, ol = ol, ob
        row = jtab[k]
        for x in range(a, e):
            row[x] = buf[np.uint64(ob) + x]
            if feasible[x] == 0:  # rare: no candidate feasible at the node, the best effort
                row[x] = best_effort(
                    pf[k], pb[k], sv[k], ts[k], mt[k], grid[x], j_next, fpos, s_min, step,
                    dt, bflags, P,
                )[0]  # fmt: skip
            inside &= not row[x] < OUTSIDE_READ
    return jtab, inside


@njit(cache=True)
def dp_forward(pf, pb, sv, ts, mt, col_ptr, col_idx, jtab, fl, soc0, s_min, step, dt, bflags, P):  # type: ignore[no-untyped-def]
    """dp.solve_dp's forward pass from the true SoC (``fl`` the rows' feasible floors): (motor
    torque (n,), SoC (n + 1,), whether no choice depended on a node of the table outside its
    band)."""
    n = pf.shape[0]
    out = np.empty(n)
    soc = np.empty(n + 1)
    soc[0] = soc0
    inside = True
    for k in range(n):
        cols = col_idx[col_ptr[k] : col_ptr[k + 1]]
        b = battery_consts(soc[k], P)
        best_t, c, nxt, extra, fb_c, fb_soc = stage(
            pf[k], pb[k], sv[k], ts[k], mt[k], cols, soc[k], b, jtab[k + 1],
            (fl[k + 1] - s_min) / step, s_min, step, dt, bflags, P,
        )  # fmt: skip
        inside &= not best_t < OUTSIDE_READ
        if not np.isfinite(best_t):
            c, nxt = fb_c, fb_soc
        out[k] = mt[k, cols[c]] if c < cols.size else extra
        soc[k + 1] = nxt
    return out, soc, inside
