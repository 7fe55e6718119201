"""Compiled (numba) kernels of the energy management: the per-candidate physics, the choice, the
fixed-β run and DP's stages. Only :mod:`hev_ecms_ros.core.ems.kernels` calls these.

Every function repeats, operation for operation, the numpy reference (``Powertrain.evaluate``,
``candidates.choose_index``, ``dp._interp``): same formulas in the same order, no fast-math and
no fused multiply-add, so the floating-point results are the reference's bit for bit (tests
compare both paths). ``P`` is the packed powertrain (``kernels.pack``):

``(sc, fl_w, fl_t, e_fs, e_c1, e_c2, e_c3, e_mw, e_mt, e_mz, m_fs, m_u, m_mw, m_mt, m_mz, soc_bp,
voc, r_dis, r_chg)``, ``sc`` the scalars indexed by the ``S_*`` constants below.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit as _numba_njit


def njit(*args: Any, **kwargs: Any) -> Any:
    """numba.njit with numpy's error model: a float division by zero gives inf / nan as in the
    numpy reference, instead of a zero check per division raising ZeroDivisionError (the check
    is a branch that keeps a loop from being vectorised)."""
    kwargs.setdefault("error_model", "numpy")
    return _numba_njit(*args, **kwargs)


# indices into the scalar vector sc (kernels.pack fills it)
S_ENG_MIN_SPEED = 0
S_ENG_MAX_SPEED = 1
S_ENG_MAX_POWER = 2
S_MOT_MAX_TORQUE = 3
S_MOT_MAX_POWER = 4
S_ETA_GB = 5
S_ETA_MB = 6
S_AUX = 7
S_CAPACITY_AH = 8
S_MAX_DIS_I = 9
S_MAX_CHG_I = 10
S_V_MIN = 11
S_V_MAX = 12
S_SOC_MIN = 13
S_SOC_MAX = 14
S_FUEL_MAP = 15  # 1.0: engine fuel from the measured map, 0.0: eq. 18 fit
S_LOSS_MAP = 16  # 1.0: motor loss from the measured map, 0.0: eq. 15 fit
S_LHV = 17
N_SCALARS = 18

ENGINE_ON_TORQUE = 1e-6  # = powertrain.ENGINE_ON_TORQUE
TORQUE_TOL = 1e-7  # = powertrain.TORQUE_TOL
CURRENT_TOL = 1e-9  # = powertrain.CURRENT_TOL

V_MOTOR_TORQUE = 1
V_ENGINE_TORQUE = 2
V_ENGINE_NEGATIVE = 4
V_ENGINE_SPEED = 8
V_BATTERY_CURRENT = 16
V_BATTERY_POWER = 32
V_SOC_LIMIT = 64
V_DEMAND = 128

COST_ELECTROCHEMICAL = 0
COST_TERMINAL = 1

NO_BOUNDS = (0.0, 0.0, 0.0)  # _choose without track: no row bounds

N_FIELDS = 17  # float fields of evaluate_flat's output, in kernels.FIELDS order


@njit(cache=True, inline="always")
def bracket(x, xp):  # type: ignore[no-untyped-def]
    """The interval of numpy.interp's search for x: -1 below xp[0], n - 1 at or above xp[-1],
    else j with xp[j] <= x < xp[j + 1]. One search serves every table on the grid xp."""
    n = xp.size
    if x > xp[n - 1]:
        return n - 1
    if x < xp[0]:
        return -1
    if x == xp[n - 1]:
        return n - 1
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True, inline="always")
def interp_at(x, xp, fp, j):  # type: ignore[no-untyped-def]
    """numpy.interp of one value in the interval j = bracket(x, xp) (numpy's compiled
    algorithm: same branches, same arithmetic)."""
    n = xp.size
    if j < 0:
        return fp[0]
    if j >= n - 1:
        return fp[n - 1]
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    r = slope * (x - xp[j]) + fp[j]
    # numpy's fallbacks for a nan r, as selects: a branch here costs more than the rest
    r2 = slope * (x - xp[j + 1]) + fp[j + 1]
    r3 = fp[j] if (math.isnan(r2) and fp[j] == fp[j + 1]) else r2
    return r3 if math.isnan(r) else r


@njit(cache=True, inline="always")
def interp_row(x, xp, fp, row, j):  # type: ignore[no-untyped-def]
    """interp_at of the table ``fp[row]`` (no row view per call)."""
    n = xp.size
    if j < 0:
        return fp[row, 0]
    if j >= n - 1:
        return fp[row, n - 1]
    if xp[j] == x:
        return fp[row, j]
    slope = (fp[row, j + 1] - fp[row, j]) / (xp[j + 1] - xp[j])
    r = slope * (x - xp[j]) + fp[row, j]
    r2 = slope * (x - xp[j + 1]) + fp[row, j + 1]  # interp_at's nan fallbacks
    r3 = fp[row, j] if (math.isnan(r2) and fp[row, j] == fp[row, j + 1]) else r2
    return r3 if math.isnan(r) else r


@njit(cache=True, inline="always")
def interp(x, xp, fp):  # type: ignore[no-untyped-def]
    """numpy.interp of one value."""
    return interp_at(x, xp, fp, bracket(x, xp))


@njit(cache=True, inline="always")
def _search_right(a, x):  # type: ignore[no-untyped-def]
    """numpy.searchsorted(a, x, side="right"): the number of elements <= x."""
    lo, hi = 0, a.size
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, inline="always")
def _map_speed(ws, speed):  # type: ignore[no-untyped-def]
    """The speed half of ColumnMap.__call__: (column i, fraction fw)."""
    w = min(max(speed, ws[0]), ws[ws.size - 1])
    i = min(max(_search_right(ws, w) - 1, 0), ws.size - 2)
    fw = (w - ws[i]) / (ws[i + 1] - ws[i])
    return i, fw


@njit(cache=True, inline="always")
def _map_value(ts, z, i, fw, t):  # type: ignore[no-untyped-def]
    """The torque half of ColumnMap.__call__ at column i, fraction fw."""
    j = min(max(_search_right(ts, t) - 1, 0), ts.size - 2)
    ft = (t - ts[j]) / (ts[j + 1] - ts[j])
    a = z[i, j] + (z[i, j + 1] - z[i, j]) * ft
    b = z[i + 1, j] + (z[i + 1, j + 1] - z[i + 1, j]) * ft
    return a + (b - a) * fw


@njit(cache=True, inline="always")
def consts_arrays(P):  # type: ignore[no-untyped-def]
    """The tables _sample_consts reads, out of the packed tuple: taken once before a loop over
    samples (an array taken out of ``P`` per sample costs a reference count)."""
    return (P[1], P[2], P[3], P[4], P[5], P[6], P[7], P[10], P[11], P[12])


@njit(cache=True)  # one compiled copy for its callers (compile time)
def sample_consts(w, ts, P):  # type: ignore[no-untyped-def]
    """What evaluate computes from the shaft demand alone (one sample), as a tuple."""
    return _sample_consts(w, ts, P[0], consts_arrays(P))


@njit(cache=True)  # one compiled copy for its callers (compile time)
def _sample_consts(w, ts, sc, C):  # type: ignore[no-untyped-def]
    """sample_consts with the scalars ``sc`` and the tables ``C`` = consts_arrays(P) taken out
    of the packed tuple by the caller, once before its loop over samples."""
    fl_w, fl_t, e_fs, e_c1, e_c2, e_c3, e_mw, m_fs, mu, m_mw = C
    moving = w > 0.0
    w_run = max(w, sc[S_ENG_MIN_SPEED])
    # engine.max_torque(w_run)
    curve = interp(w_run, fl_w, fl_t)
    power_limit = sc[S_ENG_MAX_POWER] / max(w_run, 1e-9)
    inside = (w_run >= sc[S_ENG_MIN_SPEED] - 1e-9) and (w_run <= sc[S_ENG_MAX_SPEED] + 1e-9)
    te_max = min(curve, power_limit) if inside else 0.0
    # motor.torque_limit(w) while moving
    t_lim = min(sc[S_MOT_MAX_TORQUE], sc[S_MOT_MAX_POWER] / max(abs(w), 1e-12)) if moving else 0.0
    over_speed = w > sc[S_ENG_MAX_SPEED] + 1e-9
    capability = (0.0 if over_speed else te_max) + t_lim
    demand_bad = (ts > capability + TORQUE_TOL) or ((not moving) and (abs(ts) > TORQUE_TOL))
    eta_gb = sc[S_ETA_GB]
    p_wheel = eta_gb * ts * w if ts > 0.0 else ts * w / eta_gb
    # engine fuel model at w_run: fit coefficients or the map column
    if sc[S_FUEL_MAP] > 0.5:
        ei, efw = _map_speed(e_mw, w_run)
        c1 = c2 = c3 = 0.0
    else:
        ei, efw = 0, 0.0
        je = bracket(w_run, e_fs)  # one search for the three coefficients on one grid
        c1 = interp_at(w_run, e_fs, e_c1, je)
        c2 = interp_at(w_run, e_fs, e_c2, je)
        c3 = interp_at(w_run, e_fs, e_c3, je)
    # motor loss model at w: fit coefficients (u6, u5+, u4+, u5-, u4-) or the map column
    if sc[S_LOSS_MAP] > 0.5:
        mi, mfw = _map_speed(m_mw, w)
        u6 = u5p = u4p = u5m = u4m = 0.0
    else:
        mi, mfw = 0, 0.0
        jm = bracket(w, m_fs)
        u6 = interp_row(w, m_fs, mu, 0, jm)
        u5p = interp_row(w, m_fs, mu, 1, jm)
        u4p = interp_row(w, m_fs, mu, 2, jm)
        u5m = interp_row(w, m_fs, mu, 3, jm)
        u4m = interp_row(w, m_fs, mu, 4, jm)
    return (
        moving,
        w_run,
        te_max,
        t_lim,
        over_speed,
        demand_bad,
        p_wheel,
        ei,
        efw,
        c1,
        c2,
        c3,
        mi,
        mfw,
        u6,
        u5p,
        u4p,
        u5m,
        u4m,
    )


N_CONSTS = 19  # the values of sample_consts, stored per row of a static table


@njit(cache=True, inline="always")
def _store_consts(kt, q, k):  # type: ignore[no-untyped-def]
    """Row q of ``kt`` (n, N_CONSTS) := sample_consts' tuple ``k`` (bools and ints as exact
    floats)."""
    kt[q, 0] = 1.0 if k[0] else 0.0
    kt[q, 1], kt[q, 2], kt[q, 3] = k[1], k[2], k[3]
    kt[q, 4] = 1.0 if k[4] else 0.0
    kt[q, 5] = 1.0 if k[5] else 0.0
    kt[q, 6], kt[q, 7], kt[q, 8], kt[q, 9], kt[q, 10], kt[q, 11] = (
        k[6],
        k[7],
        k[8],
        k[9],
        k[10],
        k[11],
    )
    kt[q, 12], kt[q, 13], kt[q, 14], kt[q, 15] = k[12], k[13], k[14], k[15]
    kt[q, 16], kt[q, 17], kt[q, 18] = k[16], k[17], k[18]


@njit(cache=True, inline="always")
def _load_consts(kt, q):  # type: ignore[no-untyped-def]
    """The tuple of sample_consts stored in row q by _store_consts (the same values)."""
    return (
        kt[q, 0] > 0.5,
        kt[q, 1],
        kt[q, 2],
        kt[q, 3],
        kt[q, 4] > 0.5,
        kt[q, 5] > 0.5,
        kt[q, 6],
        np.int64(kt[q, 7]),
        kt[q, 8],
        kt[q, 9],
        kt[q, 10],
        kt[q, 11],
        np.int64(kt[q, 12]),
        kt[q, 13],
        kt[q, 14],
        kt[q, 15],
        kt[q, 16],
        kt[q, 17],
        kt[q, 18],
    )


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def split_torques(ts, tm_in, k):  # type: ignore[no-untyped-def]
    """Applied motor torque, engine torque, engine on, engine speed of a candidate."""
    moving, w_run = k[0], k[1]
    tm = tm_in if moving else 0.0
    te_req = ts - tm
    on = moving and (te_req > ENGINE_ON_TORQUE)
    te = te_req if on else 0.0
    we = w_run if on else 0.0
    return tm, te, on, we


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def fuel_fit(te, k):  # type: ignore[no-untyped-def]
    """Eq. 18 fuel power of a running engine at the sample's engine speed."""
    pe = te * k[1]
    return max(0.0, k[9] + pe * (k[10] + k[11] * pe))


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def loss_fit(tm, k):  # type: ignore[no-untyped-def]
    """Eq. 15 motor loss at the sample's shaft speed."""
    if tm >= 0.0:
        return k[14] + tm * (k[15] + k[16] * tm)
    return k[14] + tm * (k[17] + k[18] * tm)


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def finish(w, ts, tm, te, on, we, pf, loss, k, sc):  # type: ignore[no-untyped-def]
    """The rest of the SoC-independent part of evaluate (scalars only: no array argument, so no
    reference counting in the candidate loops). Returns (fuel power, P_b, SoC-independent
    violation bits, motor electric power, brake power, clutch slip power)."""
    p_wheel = k[6]
    if not on:
        pf = 0.0
    eta_gb = sc[S_ETA_GB]
    p_src = (te + tm) * w
    p_through = eta_gb * p_src if p_src >= 0.0 else p_src / eta_gb
    brake = max(0.0, p_through - p_wheel)
    slip = te * (we - w)
    p_em = tm * w + loss if w > 0.0 else 0.0
    eta_mb = sc[S_ETA_MB]
    p_b = p_em / eta_mb if p_em >= 0.0 else p_em * eta_mb
    return pf, p_b, static_bits(ts, tm, te, on, k), p_em, brake, slip


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def static_bits(ts, tm, te, on, k):  # type: ignore[no-untyped-def]
    """The SoC-independent violation bits of a candidate (applied motor torque ``tm``, engine
    torque ``te``, engine on; ``k`` the sample_consts): torques, engine speed, demand."""
    moving, te_max, t_lim, over_speed, demand_bad = k[0], k[2], k[3], k[4], k[5]
    viol = 0
    if abs(tm) > t_lim + TORQUE_TOL:
        viol += V_MOTOR_TORQUE
    if on and te > te_max + TORQUE_TOL:
        viol += V_ENGINE_TORQUE
    if moving and tm > max(ts, 0.0) + TORQUE_TOL:
        viol += V_ENGINE_NEGATIVE
    if on and over_speed:
        viol += V_ENGINE_SPEED
    if demand_bad:
        viol += V_DEMAND
    return viol


@njit(cache=True, inline="always")
def _candidate(w, ts, tm_in, k, sc, e_mt, e_mz, m_mt, m_mz):  # type: ignore[no-untyped-def]
    """The SoC-independent part of evaluate for one candidate motor torque ``tm_in`` of a sample
    (``k`` its sample_consts): (applied motor torque, engine torque, engine on, engine speed,
    fuel power, P_b, SoC-independent violation bits, motor electric power, brake power, clutch
    slip power). The map arrays are read only with the measured maps."""
    tm, te, on, we = split_torques(ts, tm_in, k)
    if sc[S_FUEL_MAP] > 0.5:
        f = max(0.0, _map_value(e_mt, e_mz, k[7], k[8], te)) if on else 0.0
    else:
        f = fuel_fit(te, k) if on else 0.0
    if sc[S_LOSS_MAP] > 0.5:
        loss = _map_value(m_mt, m_mz, k[12], k[13], tm)
    else:
        loss = loss_fit(tm, k)
    pf, p_b, v0, p_em, brake, slip = finish(w, ts, tm, te, on, we, f, loss, k, sc)
    return tm, te, on, we, pf, p_b, v0, p_em, brake, slip


@njit(cache=True, inline="always")
def _write_fields(out, q, w, tm, te, on, we, pf, p_b, p_em, brake, slip, voc, i, r, soc_n, lhv):  # type: ignore[no-untyped-def]
    """Column q of evaluate_flat's output (kernels.FIELDS order) for one evaluated split."""
    out[0, q] = te
    out[1, q] = we
    out[2, q] = 1.0 if on else 0.0
    out[3, q] = te * we
    out[4, q] = pf / lhv
    out[5, q] = pf
    out[6, q] = tm
    out[7, q] = w
    out[8, q] = p_em
    out[9, q] = p_b
    out[10, q] = i
    out[11, q] = voc * i
    out[12, q] = voc
    out[13, q] = voc - r * i
    out[14, q] = soc_n
    out[15, q] = brake
    out[16, q] = slip


@njit(cache=True, inline="always")
def _grid_row(w, ts, frac, sc, xm):  # type: ignore[no-untyped-def]
    """_grid into the 1-D row ``xm`` (frac.size + 2,)."""
    ng = frac.size
    lim = min(sc[S_MOT_MAX_TORQUE], sc[S_MOT_MAX_POWER] / max(abs(w), 1e-12)) if w > 0.0 else 0.0
    t_min, t_max = -lim, lim
    xm[0] = 0.0
    xm[1] = ts
    for g in range(ng):
        xm[2 + g] = t_min + (t_max - t_min) * frac[g]
    xm[2] = t_min
    xm[ng + 1] = t_max


@njit(cache=True, inline="always")
def _grid(w, ts, frac, sc, mt, q):  # type: ignore[no-untyped-def]
    """Row q of candidates.build_candidates into ``mt`` (n, frac.size + 2): 0, the shaft torque,
    then ``frac`` (linspace(0, 1, n_grid)) between the motor limits, exact end points."""
    _grid_row(w, ts, frac, sc, mt[q])


@njit(cache=True, inline="always")
def _battery_consts(s, sc, bp, voc_t, rdis_t, rchg_t):  # type: ignore[no-untyped-def]
    """battery_consts with the tables unpacked (inlined into the sample loops: no call with the
    packed tuple per sample)."""
    j = bracket(s, bp)  # one search for the three tables on the SoC grid
    voc = interp_at(s, bp, voc_t, j)
    r_dis = interp_at(s, bp, rdis_t, j)
    r_chg = interp_at(s, bp, rchg_t, j)
    i_dis = max(min(sc[S_MAX_DIS_I], (voc - sc[S_V_MIN]) / r_dis), 0.0)
    i_chg = max(min(sc[S_MAX_CHG_I], (sc[S_V_MAX] - voc) / r_chg), 0.0)
    return voc, r_dis, r_chg, i_dis, i_chg


@njit(cache=True)
def battery_consts(s, P):  # type: ignore[no-untyped-def]
    """The battery quantities of one SoC: (Voc, R_dis, R_chg, I_dis_max, I_chg_max)."""
    return _battery_consts(s, P[0], P[15], P[16], P[17], P[18])


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def battery_step(p_b, s, dt, b, sc):  # type: ignore[no-untyped-def]
    """The SoC-dependent part of evaluate: (current, resistance, next SoC, violation bits)."""
    voc, r_dis, r_chg, i_dis_max, i_chg_max = b
    p_tot = p_b + sc[S_AUX]
    r = r_dis if p_tot > 0.0 else r_chg
    disc = voc * voc - 4.0 * r * p_tot
    ok = disc >= 0.0
    if ok:
        i = 2.0 * p_tot / (voc + math.sqrt(max(disc, 0.0)))
    else:
        i = voc / (2.0 * r)
    soc_n = s - dt * i / (3600.0 * sc[S_CAPACITY_AH])
    viol = 0
    if (i > i_dis_max + CURRENT_TOL) or (i < -i_chg_max - CURRENT_TOL):
        viol += V_BATTERY_CURRENT
    if not ok:
        viol += V_BATTERY_POWER
    if ((soc_n < sc[S_SOC_MIN]) and (soc_n < s)) or ((soc_n > sc[S_SOC_MAX]) and (soc_n > s)):
        viol += V_SOC_LIMIT
    return i, r, soc_n, viol


@njit(cache=True, inline="always")  # inlined: no reference counting of P per sample
def _evaluate_one(out, viol, q, w, ts, tm, s, dt, k, sc, A):  # type: ignore[no-untyped-def]
    """Powertrain.evaluate of one split (``k`` its sample_consts) into column q of ``out``;
    ``A`` = (engine map torques and values, motor map torques and values, SoC grid, V_oc,
    R_dis, R_chg) taken out of the packed tuple once by the caller (no reference counting of
    them per sample)."""
    tma, te, on, we, pf, p_b, v0, p_em, brake, slip = _candidate(
        w, ts, tm, k, sc, A[0], A[1], A[2], A[3]
    )
    b = _battery_consts(s, sc, A[4], A[5], A[6], A[7])
    i, r, soc_n, v1 = battery_step(p_b, s, dt, b, sc)
    _write_fields(
        out, q, w, tma, te, on, we, pf, p_b, p_em, brake, slip, b[0], i, r, soc_n, sc[S_LHV]
    )
    viol[q] = v0 + v1


@njit(cache=True)
def evaluate_flat(w, ts, tm, s, dt, P):  # type: ignore[no-untyped-def]
    """Powertrain.evaluate over 1-D arrays of equal length: (floats (N_FIELDS, n), violation).
    evaluate_rows of the samples' sample_consts (stored exactly: the same numbers), so that the
    evaluation is compiled once for both."""
    n = w.size
    kt = np.empty((n, N_CONSTS))
    for q in range(n):
        _store_consts(kt, q, sample_consts(w[q], ts[q], P))
    return evaluate_rows(kt, w, ts, tm, s, dt, P)


@njit(cache=True)
def evaluate_rows(kt, w, ts, tm, s, dt, P):  # type: ignore[no-untyped-def]
    """evaluate_flat of splits of a static table's samples, from the sample constants the table
    stored (``kt``): the same numbers without recomputing them."""
    n = w.size
    out = np.empty((N_FIELDS, n))
    viol = np.empty(n, dtype=np.int64)
    sc, A = P[0], (P[8], P[9], P[13], P[14], P[15], P[16], P[17], P[18])
    for q in range(n):
        _evaluate_one(out, viol, q, w[q], ts[q], tm[q], s[q], dt, _load_consts(kt, q), sc, A)
    return out, viol


@njit(cache=True)  # out of line: its loop is vectorised (SIMD) on its own
def _eval_fit(w, ts, k, sc, xm, pf, pb, svr):  # type: ignore[no-untyped-def]
    """Fuel power, P_b and static_bits of the candidates ``xm`` of a moving sample (``k`` its
    sample_consts) with the fitted engine and motor models (eq. 18, eq. 15) into ``pf``,
    ``pb``, ``svr``: _candidate's helpers, which once inlined leave the loop without a branch,
    so that the compiler evaluates several candidates per instruction (the same IEEE
    operations, so the same numbers as one by one)."""
    for j in range(xm.size):
        tm, te, on, we = split_torques(ts, xm[j], k)
        f = fuel_fit(te, k) if on else 0.0
        r = finish(w, ts, tm, te, on, we, f, loss_fit(tm, k), k, sc)
        pf[j], pb[j], svr[j] = r[0], r[1], r[2]


@njit(cache=True)  # one compiled copy for its callers (compile time)
def _static_fill(w, ts, mt, P, pf, pb, sv, kt, start, pfc, pbc, col, bounds):  # type: ignore[no-untyped-def]
    """Rows of the static table and, row by row while they are at hand, their compact
    candidates (``_compact_row``). Returns the number of compact candidates."""
    sc, C = P[0], consts_arrays(P)
    e_mt, e_mz, m_mt, m_mz = P[8], P[9], P[13], P[14]
    fit = sc[S_FUEL_MAP] < 0.5 and sc[S_LOSS_MAP] < 0.5
    n, c = mt.shape
    m = 0
    for q in range(n):
        wq, tq = w[q], ts[q]
        k = _sample_consts(wq, tq, sc, C)
        _store_consts(kt, q, k)
        if k[0] and fit:  # moving, fitted models: the vectorised evaluation
            _eval_fit(wq, tq, k, sc, mt[q], pf[q], pb[q], sv[q])
        else:
            for j in range(c):
                r = _candidate(wq, tq, mt[q, j], k, sc, e_mt, e_mz, m_mt, m_mz)
                pf[q, j], pb[q, j], sv[q, j] = r[4], r[5], r[6]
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
    sc = P[0]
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
    sc = P[0]
    c = pf.size
    b = battery_consts(s, P)
    voc = b[0]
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


def _choose_fn(pfa, pba, sva, use_sv, a0, count, s, beta, dt, cost, b, sc, lb, track, tr, rb, hint):  # type: ignore[no-untyped-def]
    """The feasible choice of eq. 24 among the ``count`` candidates from position ``a0`` of
    ``pfa`` (fuel power) and ``pba`` (P_b), those with ``sva[a0 + m] != 0`` left out when
    ``use_sv``:
    (position, -1 if none is feasible; its next SoC, current, resistance; the β interval of
    ``track``). The result of choose_row_ir's first loop (the cheapest feasible candidate, the
    first of equal costs).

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
    aux = sc[S_AUX]
    voc = b[0]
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
    return best, best_soc, best_i, best_r, lo, hi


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


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def _feedback(beta_hat, soc, speed, fb):  # type: ignore[no-untyped-def]
    """feedback.feedback_beta with fb = (soc_target, kp, kinetic_soc_per_v2, beta_min,
    beta_max): the same operations in the same order."""
    soc_ref = fb[0] - fb[2] * speed * speed
    beta = beta_hat + fb[1] * (soc_ref - soc)
    return min(max(beta, fb[3]), fb[4])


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


@njit(cache=True)
def run_table(  # type: ignore[no-untyped-def]
    start, pfc, pbc, col, pf, pb, sv, ts, mt, soc0, beta, fb_on, beta_hat, fb, speed, dt, cost,
    bflags, P,
):  # fmt: skip
    """The ECMS run over a static table by its definition: sample by sample, each next SoC the
    chosen candidate's own. β of sample q is ``beta[q]``, or with ``fb_on`` the SoC feedback
    around ``beta_hat`` at that sample's SoC and ``speed[q]`` (``_feedback``). Returns
    (columns, SoC before every sample and the final one, feasible, β per sample)."""
    sc = P[0]
    bp, voc_t, rdis_t, rchg_t = P[15], P[16], P[17], P[18]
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
        be = _feedback(beta_hat, s, speed[q], fb) if fb_on else beta[q]
        betas[q] = be
        b = _battery_consts(s, sc, bp, voc_t, rdis_t, rchg_t)
        a0 = start[q]
        m, soc_n, _i, _r, _lo, _hi = _choose(
            pfc, pbc, col, _NO, a0, start[q + 1] - a0, s, be, dt, cost, b, sc, lb, _NO, tr,
            NO_BOUNDS, _NONE,
        )  # fmt: skip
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
    sc = P[0]
    bp, voc_t, rdis_t, rchg_t = P[15], P[16], P[17], P[18]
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
        m, soc_n, _i, _r, lo[q], hi[q] = _choose(
            pfc, pbc, col, _NO, a0, start[q + 1] - a0, s, beta, dt, cost, b, sc, lb, _YES, tr, rb,
            hint,
        )  # fmt: skip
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
    sc = P[0]
    e_mt, e_mz, m_mt, m_mz = P[8], P[9], P[13], P[14]
    for j in range(n_eval):
        r = _candidate(w, ts, x[0, j], k, sc, e_mt, e_mz, m_mt, m_mz)
        x[1, j], x[2, j], sv[0, j], x[3, j], x[4, j], x[5, j] = (
            r[4], r[5], r[6], r[7], r[8], r[9],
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
    sc, C = P[0], consts_arrays(P)
    e_mt, e_mz, m_mt, m_mz = P[8], P[9], P[13], P[14]
    bp, voc_t, rdis_t, rchg_t = P[15], P[16], P[17], P[18]
    xm, pf, pb, lb, svr = x[0], x[1], x[2], x[6], sv[0]  # x[6]: the bound scratch of _choose
    fit = sc[S_FUEL_MAP] < 0.5 and sc[S_LOSS_MAP] < 0.5
    for q in range(n):
        wq, tq, s, be = w[q], ts[q], soc[q], beta[q]
        _grid_row(wq, tq, frac, sc, xm)
        k = _sample_consts(wq, tq, sc, C)
        moving = k[0]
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
                    pf[j], pb[j], x[3, j], x[4, j], x[5, j] = r[4], r[5], r[7], r[8], r[9]
        b = _battery_consts(s, sc, bp, voc_t, rdis_t, rchg_t)
        v1 = 0
        best, soc_n, i_b, r_b, _lo, _hi = _choose_inline(
            pf, pb, svr, _YES, _ZERO, n_eval, s, be, dt, cost, b, sc, lb, _NO, x, NO_BOUNDS,
            _NONE,
        )  # fmt: skip
        ok = best >= 0
        if not ok:  # no feasible candidate: the best effort over them all (rare)
            best, soc_n, i_b, r_b, v1 = _best_effort_step(
                wq, tq, k, s, be, dt, cost, bflags, P, x, sv, n_eval, c
            )
        tm_j = xm[best]
        tm, te, on, we = split_torques(tq, tm_j, k)  # the chosen split's torques (no maps)
        if ok and moving and fit:  # the chosen split's fields _eval_fit left out
            r = finish(wq, tq, tm, te, on, we, pf[best], loss_fit(tm, k), k, sc)
            x[3, best], x[4, best], x[5, best] = r[3], r[4], r[5]
        _write_fields(
            out, q, wq, tm, te, on, we, pf[best], pb[best], x[3, best], x[4, best], x[5, best],
            b[0], i_b, r_b, soc_n, sc[S_LHV],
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
def _lerp_j(a, b, f):  # type: ignore[no-untyped-def]
    """dp._interp between the nodes' J values a and b at fraction f: ∞ next to an ∞ node."""
    if f <= 0.0:
        val = a
    elif f >= 1.0:
        val = b
    else:
        val = a * (1.0 - f) + b * f
    return np.inf if math.isnan(val) else val


@njit(cache=True, inline="always")
def _interp_j(j_next, soc, s_min, step):  # type: ignore[no-untyped-def]
    """dp._interp of one value: ∞ outside the grid or next to an ∞ node."""
    g = j_next.size
    pos = (soc - s_min) / step
    if not ((pos >= -1e-9) and (pos <= g - 1 + 1e-9)):
        return np.inf
    i0, f = _grid_cell(min(max(pos, 0.0), g - 1.0), g)
    return _lerp_j(j_next[i0], j_next[i0 + 1], f)


@njit(cache=True)
def stage(pf, pb, sv, ts, mt, cols, s, b, j_next, s_min, step, dt, bflags, P):  # type: ignore[no-untyped-def]
    """DP's stage (dp._stage) at one SoC for the candidate columns ``cols`` of one sample (all
    SoC-independently feasible), with the best effort over all candidates where none of them
    is feasible. Returns (min total cost, its position in cols (cols.size: the best effort),
    its next SoC, the best effort's motor torque, the fuel-only choice's position and next
    SoC)."""
    sc = P[0]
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
            i0, f = _grid_cell(min(max(pos, 0.0), g - 1.0), g)
            val = _lerp_j(j_next[i0], j_next[i0 + 1], f)
        total = fuel + val
        if total < best_t:
            best_t, best_c, best_soc = total, q, soc_n
        if fuel < fb_t:
            fb_t, fb_c, fb_soc = fuel, q, soc_n
    extra_mt = 0.0
    if not any_feas:  # the best effort over all candidates, β = 0 (as dp._stage)
        # np.int64(...): an int64 argument, not the literal 0 (one compiled choose_row, not two)
        jj, _, soc_n = choose_row(
            pf, pb, sv, ts, mt, s, 0.0, dt, np.int64(COST_ELECTROCHEMICAL), bflags, P
        )
        fuel = pf[jj] * dt
        extra_mt = mt[jj]
        total = fuel + _interp_j(j_next, soc_n, s_min, step)
        if total < best_t:
            best_t, best_c, best_soc = total, cols.size, soc_n
        fb_t, fb_c, fb_soc = fuel, cols.size, soc_n
    return best_t, best_c, best_soc, extra_mt, fb_c, fb_soc


@njit(cache=True)
def dp_columns(sv, mt):  # type: ignore[no-untyped-def]
    """dp.solve_dp's candidate columns of every row as CSR (ptr (n + 1,), idx): the columns
    without a SoC-independent violation (all of them where none is left), each dropped when
    its motor torque equals (==) that of an earlier kept one; in column order. The columns of
    numpy.unique's first occurrences, sorted (finite torques)."""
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
        for j in range(c):
            if any_ok and sv[k, j] != 0:
                continue
            t = mt[k, j]
            dup = False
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
def _dp_next(p_b, grid, voc, r_dis, r_chg, i_dis, i_chg, s_min, step, dt, sc, pcs, use):  # type: ignore[no-untyped-def]
    """battery_step of one candidate (battery power ``p_b``) at every grid SoC at once (the
    battery tables per grid point), and where its next SoC lies: ``use[x]`` 0 infeasible, 1
    feasible with the next SoC on the grid (``pcs[x]`` its position, clamped), 2 feasible off
    the grid (cost-to-go ∞). The loop has no branch left once battery_step is inlined: several
    grid points per instruction."""
    g = grid.size
    top = g - 1 + 1e-9
    for x in range(g):
        b = (voc[x], r_dis[x], r_chg[x], i_dis[x], i_chg[x])
        _i, _r, soc_n, v1 = battery_step(p_b, grid[x], dt, b, sc)
        pos = (soc_n - s_min) / step
        inside = (pos >= -1e-9) & (pos <= top)
        pcs[x] = min(max(pos, 0.0), g - 1.0) if inside else 0.0
        use[x] = 0 if v1 != 0 else (1 if inside else 2)


@njit(cache=True)
def _dp_min(fuel, j_next, pcs, use, best, feasible):  # type: ignore[no-untyped-def]
    """Lowers ``best[x]`` to the candidate's total cost (its fuel energy + J_{k+1} at its next
    SoC, _interp_j's interpolation) where that is lower; ``feasible[x]`` where it is feasible."""
    g = j_next.size
    for x in range(g):
        u = use[x]
        if u == 0:
            continue
        feasible[x] = True
        if u == 2:  # off the grid: ∞, never below best
            continue
        i0, f = _grid_cell(pcs[x], g)
        total = fuel + _lerp_j(j_next[i0], j_next[i0 + 1], f)
        if total < best[x]:
            best[x] = total


@njit(cache=True)
def dp_backward(pf, pb, sv, ts, mt, col_ptr, col_idx, grid, j_end, s_min, step, dt, bflags, P):  # type: ignore[no-untyped-def]
    """The cost-to-go table (n + 1, G) of dp.solve_dp (``col_ptr``/``col_idx``: each sample's
    candidate columns, CSR): per sample, candidate by candidate over all grid SoCs at once
    (_dp_next, _dp_min; the minimum over the candidates is the same whatever the order), the
    best effort of stage() where no candidate is feasible."""
    sc = P[0]
    n = pf.shape[0]
    g = grid.size
    jtab = np.empty((n + 1, g))
    jtab[n] = j_end
    voc, r_dis, r_chg = np.empty(g), np.empty(g), np.empty(g)
    i_dis, i_chg = np.empty(g), np.empty(g)
    for x in range(g):
        voc[x], r_dis[x], r_chg[x], i_dis[x], i_chg[x] = battery_consts(grid[x], P)
    feasible = np.empty(g, dtype=np.bool_)
    pcs = np.empty(g)
    use = np.empty(g, dtype=np.int64)
    for k in range(n - 1, -1, -1):
        cols = col_idx[col_ptr[k] : col_ptr[k + 1]]
        j_next = jtab[k + 1]
        row = jtab[k]
        row[:] = np.inf
        feasible[:] = False
        for q in range(cols.size):
            jc = cols[q]
            if sv[k, jc] != 0:  # infeasible at every SoC
                continue
            _dp_next(
                pb[k, jc], grid, voc, r_dis, r_chg, i_dis, i_chg, s_min, step, dt, sc, pcs, use
            )
            _dp_min(pf[k, jc] * dt, j_next, pcs, use, row, feasible)
        for x in range(g):
            if not feasible[x]:  # rare: the best effort, as stage() computes it
                b = (voc[x], r_dis[x], r_chg[x], i_dis[x], i_chg[x])
                row[x] = stage(
                    pf[k], pb[k], sv[k], ts[k], mt[k], cols, grid[x], b, j_next, s_min, step, dt,
                    bflags, P,
                )[0]  # fmt: skip
    return jtab


@njit(cache=True)
def dp_forward(pf, pb, sv, ts, mt, col_ptr, col_idx, jtab, soc0, s_min, step, dt, bflags, P):  # type: ignore[no-untyped-def]
    """dp.solve_dp's forward pass from the true SoC: (motor torque (n,), SoC (n + 1,))."""
    n = pf.shape[0]
    out = np.empty(n)
    soc = np.empty(n + 1)
    soc[0] = soc0
    for k in range(n):
        cols = col_idx[col_ptr[k] : col_ptr[k + 1]]
        b = battery_consts(soc[k], P)
        best_t, c, nxt, extra, fb_c, fb_soc = stage(
            pf[k], pb[k], sv[k], ts[k], mt[k], cols, soc[k], b, jtab[k + 1], s_min, step, dt,
            bflags, P,
        )  # fmt: skip
        if not np.isfinite(best_t):
            c, nxt = fb_c, fb_soc
        out[k] = mt[k, cols[c]] if c < cols.size else extra
        soc[k + 1] = nxt
    return out, soc
