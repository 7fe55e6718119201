"""The physics of one sample, compiled: table lookups, what evaluate computes from the shaft
demand alone (:class:`~.layout.SampleConsts`), the SoC-independent part of a candidate split,
the battery step, and Powertrain.evaluate over arrays (``evaluate_flat``, ``evaluate_rows``).

Every function repeats, operation for operation, the numpy reference (``Powertrain.evaluate``,
``numpy.interp``, ``ColumnMap.__call__``): same formulas in the same order, no fast-math and no
fused multiply-add, so the floating-point results are the reference's bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from hev_ecms_ros.core.ems._jit.base import njit
from hev_ecms_ros.core.ems.kernel_layout import (
    CURRENT_TOL,
    ENGINE_ON_TORQUE,
    N_CONSTS,
    N_FIELDS,
    S_AUX,
    S_CAPACITY_AH,
    S_ENG_MAX_POWER,
    S_ENG_MAX_SPEED,
    S_ENG_MIN_SPEED,
    S_ETA_GB,
    S_ETA_MB,
    S_FUEL_MAP,
    S_LHV,
    S_LOSS_MAP,
    S_MAX_CHG_I,
    S_MAX_DIS_I,
    S_MOT_MAX_POWER,
    S_MOT_MAX_TORQUE,
    S_SOC_MAX,
    S_SOC_MIN,
    S_V_MAX,
    S_V_MIN,
    TORQUE_TOL,
    V_BATTERY_CURRENT,
    V_BATTERY_POWER,
    V_DEMAND,
    V_ENGINE_NEGATIVE,
    V_ENGINE_SPEED,
    V_ENGINE_TORQUE,
    V_MOTOR_TORQUE,
    V_SOC_LIMIT,
    BatteryConsts,
    BatteryStep,
    Candidate,
    ConstsTables,
    Powers,
    SampleConsts,
    SampleTables,
)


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
    return ConstsTables(
        P.fl_w, P.fl_t, P.e_fs, P.e_c1, P.e_c2, P.e_c3, P.e_mw, P.m_fs, P.m_u, P.m_mw
    )


@njit(cache=True)  # one compiled copy for its callers (compile time)
def sample_consts(w, ts, P):  # type: ignore[no-untyped-def]
    """What evaluate computes from the shaft demand alone (one sample): SampleConsts."""
    return _sample_consts(w, ts, P.sc, consts_arrays(P))


@njit(cache=True)  # one compiled copy for its callers (compile time)
def _sample_consts(w, ts, sc, C):  # type: ignore[no-untyped-def]
    """sample_consts with the scalars ``sc`` and the tables ``C`` = consts_arrays(P) taken out
    of the packed tuple by the caller, once before its loop over samples."""
    fl_w, fl_t, e_fs, e_c1, e_c2, e_c3, e_mw, m_fs, mu, m_mw = C  # ConstsTables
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
    return SampleConsts(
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


@njit(cache=True, inline="always")
def _store_consts(kt, q, k):  # type: ignore[no-untyped-def]
    """Row q of ``kt`` (n, N_CONSTS) := sample_consts' tuple ``k`` (bools and ints as exact
    floats)."""
    kt[q, 0] = 1.0 if k.moving else 0.0
    kt[q, 1], kt[q, 2], kt[q, 3] = k.w_run, k.te_max, k.t_lim
    kt[q, 4] = 1.0 if k.over_speed else 0.0
    kt[q, 5] = 1.0 if k.demand_bad else 0.0
    kt[q, 6], kt[q, 7], kt[q, 8] = k.p_wheel, k.ei, k.efw
    kt[q, 9], kt[q, 10], kt[q, 11] = k.c1, k.c2, k.c3
    kt[q, 12], kt[q, 13] = k.mi, k.mfw
    kt[q, 14], kt[q, 15], kt[q, 16], kt[q, 17], kt[q, 18] = k.u6, k.u5p, k.u4p, k.u5m, k.u4m


@njit(cache=True, inline="always")
def _load_consts(kt, q):  # type: ignore[no-untyped-def]
    """The SampleConsts stored in row q by _store_consts (the same values)."""
    return SampleConsts(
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
    moving, w_run = k.moving, k.w_run
    tm = tm_in if moving else 0.0
    te_req = ts - tm
    on = moving and (te_req > ENGINE_ON_TORQUE)
    te = te_req if on else 0.0
    we = w_run if on else 0.0
    return tm, te, on, we


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def fuel_fit(te, k):  # type: ignore[no-untyped-def]
    """Eq. 18 fuel power of a running engine at the sample's engine speed."""
    pe = te * k.w_run
    return max(0.0, k.c1 + pe * (k.c2 + k.c3 * pe))


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def loss_fit(tm, k):  # type: ignore[no-untyped-def]
    """Eq. 15 motor loss at the sample's shaft speed."""
    if tm >= 0.0:
        return k.u6 + tm * (k.u5p + k.u4p * tm)
    return k.u6 + tm * (k.u5m + k.u4m * tm)


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def finish(w, ts, tm, te, on, we, pf, loss, k, sc):  # type: ignore[no-untyped-def]
    """The rest of the SoC-independent part of evaluate (scalars only: no array argument, so no
    reference counting in the candidate loops): Powers."""
    p_wheel = k.p_wheel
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
    return Powers(pf, p_b, static_bits(ts, tm, te, on, k), p_em, brake, slip)


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def static_bits(ts, tm, te, on, k):  # type: ignore[no-untyped-def]
    """The SoC-independent violation bits of a candidate (applied motor torque ``tm``, engine
    torque ``te``, engine on; ``k`` the sample_consts): torques, engine speed, demand."""
    moving, te_max, t_lim, over_speed, demand_bad = (
        k.moving, k.te_max, k.t_lim, k.over_speed, k.demand_bad,
    )  # fmt: skip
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
    (``k`` its sample_consts): Candidate. The map arrays are read only with the measured
    maps."""
    tm, te, on, we = split_torques(ts, tm_in, k)
    if sc[S_FUEL_MAP] > 0.5:
        f = max(0.0, _map_value(e_mt, e_mz, k.ei, k.efw, te)) if on else 0.0
    else:
        f = fuel_fit(te, k) if on else 0.0
    if sc[S_LOSS_MAP] > 0.5:
        loss = _map_value(m_mt, m_mz, k.mi, k.mfw, tm)
    else:
        loss = loss_fit(tm, k)
    pf, p_b, v0, p_em, brake, slip = finish(w, ts, tm, te, on, we, f, loss, k, sc)
    return Candidate(tm, te, on, we, pf, p_b, v0, p_em, brake, slip)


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
    return BatteryConsts(voc, r_dis, r_chg, i_dis, i_chg)


@njit(cache=True)
def battery_consts(s, P):  # type: ignore[no-untyped-def]
    """The battery quantities of one SoC: BatteryConsts."""
    return _battery_consts(s, P.sc, P.soc_bp, P.voc, P.r_dis, P.r_chg)


@njit(cache=True)  # scalars only: LLVM inlines it (compiled once, not per call site)
def battery_step(p_b, s, dt, b, sc):  # type: ignore[no-untyped-def]
    """The SoC-dependent part of evaluate (``b`` the BatteryConsts of ``s``): BatteryStep."""
    return _battery_step(p_b, s, dt, b, sc)


@njit(cache=True, inline="always")
def _battery_step(p_b, s, dt, b, sc):  # type: ignore[no-untyped-def]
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
    return BatteryStep(i, r, soc_n, viol)


@njit(cache=True, inline="always")  # inlined: no reference counting of P per sample
def _evaluate_one(out, viol, q, w, ts, tm, s, dt, k, sc, A):  # type: ignore[no-untyped-def]
    """Powertrain.evaluate of one split (``k`` its sample_consts) into column q of ``out``;
    ``A`` the SampleTables taken out of the packed tuple once by the caller (no reference
    counting of them per sample)."""
    tma, te, on, we, pf, p_b, v0, p_em, brake, slip = _candidate(
        w, ts, tm, k, sc, A.e_mt, A.e_mz, A.m_mt, A.m_mz
    )
    b = _battery_consts(s, sc, A.soc_bp, A.voc, A.r_dis, A.r_chg)
    i, r, soc_n, v1 = battery_step(p_b, s, dt, b, sc)
    _write_fields(
        out, q, w, tma, te, on, we, pf, p_b, p_em, brake, slip, b.voc, i, r, soc_n, sc[S_LHV]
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
    sc = P.sc
    A = SampleTables(P.e_mt, P.e_mz, P.m_mt, P.m_mz, P.soc_bp, P.voc, P.r_dis, P.r_chg)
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
        pf[j], pb[j], svr[j] = r.pf, r.p_b, r.bits
