"""Dynamic-programming optimum: the lower bound every strategy is judged by.

Backward DP over a uniform SoC grid with the same powertrain (``pt.evaluate``), the same sample
period and the same motor-torque candidates as the ECMS (:func:`candidates.build_candidates`). Stage
cost = fuel energy ``fuel_power·dt`` (J), plus ``dp.shortfall_j_per_j`` J per joule of shaft work
the engine delivers beyond its full-load torque (:func:`overload_power`, the best effort below).
The cost-to-go ``J_{k+1}`` is linearly interpolated at the exact next SoC of every (grid SoC,
candidate) pair; next SoC outside the grid or an infeasible candidate costs ∞, and so does a
point of a cell with an ∞ node, except at the feasible floor (below). Terminal cost
(``dp.terminal``): ``penalty`` = ``penalty_j_per_soc·|SoC_N − SoC_target|`` (exact under linear
interpolation when the target is on the grid) or ``hard`` = 0 within one grid step of the
target, ∞ elsewhere.

The feasible floor. Near the window's bottom J is ∞ below some SoC b_k (from there the pack
cannot reach the end within the window) and finite above. A cell whose lower node is ∞ and
upper node finite holds b_k somewhere; interpolating "∞ next to an ∞ node" would make every
point of it ∞, so at a standstill sample (the only split drains the aux load, a next SoC a
little below the node) the lowest finite node would climb one grid step per sample going
backwards, however small the drain. Instead the backward pass carries b_k itself, a
continuous SoC (:func:`_floors`): b_N the lowest finite node of the terminal cost, and

    b_k = max(grid[0], b_{k+1} + (b_{k+1} − max_c SoC_next,c(b_{k+1})))

over the candidates c without a violation other than the SoC limit at b_{k+1} (the pack's
current at b_{k+1}: the SoC a step must start from to end at b_{k+1} with the candidate that
charges most, or drains least; grid[0] where none qualifies). A point of such a cell at or
above b_{k+1} takes the upper (finite) node's value. Near the floor J falls with SoC (more
charge, less fuel to come), so that value is at most J at the point: the rule only lowers the
cost-to-go where the old one said ∞, and DP stays a lower bound. b_k is exact up to the change
of the current between b_{k+1} and b_k (the open-circuit voltage over one sample's ΔSoC), and
errs to the safe side: for a drain b_{k+1} is the lower SoC (the current for the same power
higher), for a charge the higher (the charge current lower).

A sample where no candidate is feasible at a grid SoC (demand beyond engine + motor) admits the
same best-effort split as the ECMS (so DP and ECMS face the same shortfall, and DP never ends up
with J = ∞ everywhere because of the driving cycle). Such a split delivers the demand only by
driving the engine past its full load: demand the vehicle cannot deliver. Its stage cost adds
the big-M price ``dp.shortfall_j_per_j`` per joule of that excess work, far above the price DP
puts on any joule delivered feasibly (config/ecms.yaml has the argument), so that DP minimises
the undelivered work first and fuel second, and leans on a shortfall only where no feasible
path avoids it. The price applies where a path could avoid the shortfall: at the samples where
some SoC of the grid has a feasible candidate (:func:`stage_prices`, ``dp.price_shortfall:
avoidable``). At a sample where no grid SoC has one (:func:`unavoidable_shortfall`) every path
goes short; the best effort's size still depends on the SoC (the pack's power limit through
V_oc and R), but the stage cost is its fuel alone, as the ECMS books a best effort (its choice
puts no price on a shortfall, :func:`candidates.choose_index`), so DP does not buy SoC at the
big-M's rate to shrink overload that no path avoids. On a demand without such a sample the
stage costs are those of ``dp.price_shortfall: every`` (the price at every shortfall) bit for
bit.

The forward pass starts at the true initial SoC and, at every sample, evaluates the candidates at
the actual SoC, adds the interpolated cost-to-go and applies the best one through the same
arithmetic as the :class:`~hev_ecms_ros.core.powertrain.plant_model.Plant` (``pt.evaluate``), so
the reported trajectory is a real trajectory of the model, not of the grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hev_ecms_ros.core.ems import kernels
from hev_ecms_ros.core.ems.candidates import (
    Candidates,
    battery_flags,
    build_candidates,
    choose_index,
    evaluate_table,
    soc_dependent_flags,
)
from hev_ecms_ros.core.ems.heap import keep_freed_blocks
from hev_ecms_ros.core.ems.params import DpParams, load_ecms_params
from hev_ecms_ros.core.powertrain import Violation
from hev_ecms_ros.core.powertrain import battery as bat
from hev_ecms_ros.core.powertrain.interface import PowertrainLike, ShaftDemand
from hev_ecms_ros.core.powertrain.powertrain import CURRENT_TOL, TORQUE_TOL, Powertrain, StepResult
from hev_ecms_ros.core.types import BoolArray, FloatArray, IntArray, scalar


@dataclass(frozen=True)
class DpResult:
    motor_torque: FloatArray  # (n,) chosen by the forward pass
    soc: FloatArray  # (n + 1,) SoC before every sample, soc[n] terminal
    result: StepResult  # arrays (n,) of the chosen splits
    shortfall: BoolArray  # (n,)
    soc_grid: FloatArray  # (G,)
    cost_to_go0: float  # J_0 interpolated at the initial SoC (J)
    target_soc: float
    fuel_energy: float  # J, forward pass
    costate0: float  # dJ_0/dSoC at the initial SoC (J per unit SoC; nan: no finite cell)
    unavoidable: BoolArray  # (n,) samples without a feasible split at any grid SoC
    # (n,) dJ_k/dSoC at the planned SoC before every sample (costate_along; [0] is costate0)
    costate: FloatArray

    @property
    def terminal_soc(self) -> float:
        return float(self.soc[-1])


def _interp(
    j_next: FloatArray, soc: FloatArray, s_min: float, step: float, floor: float
) -> FloatArray:
    """Linear interpolation of J on the uniform grid; ∞ outside it or next to an ∞ node, except
    in a cell whose lower node is ∞ at a point at or above ``floor`` (the row's feasible floor
    b, module docstring): there the upper node's value."""
    return _interp_pos(j_next, (soc - s_min) / step, (floor - s_min) / step)


def _interp_pos(j_next: FloatArray, pos: FloatArray, floor_pos: float) -> FloatArray:
    """:func:`_interp` at grid positions ``pos`` (the floor's position ``floor_pos``)."""
    g = j_next.size
    inside = (pos >= -1e-9) & (pos <= g - 1 + 1e-9)
    pos = np.clip(pos, 0.0, g - 1.0)
    i0 = np.minimum(np.floor(pos).astype(np.int64), g - 2)
    f = pos - i0
    f = np.where(f < 1e-9, 0.0, np.where(f > 1.0 - 1e-9, 1.0, f))  # on a node: that node only
    a, b = j_next[i0], j_next[i0 + 1]
    above = (a == np.inf) & (pos >= floor_pos)  # the floor's cell, above it
    with np.errstate(invalid="ignore"):
        val = np.where(f <= 0.0, a, np.where((f >= 1.0) | above, b, a * (1.0 - f) + b * f))
    val = np.where(np.isnan(val), np.inf, val)
    return np.where(inside, val, np.inf)


def grid_step(
    pt: Powertrain,
    battery_power: FloatArray,
    soc: FloatArray,
    pos: FloatArray,
    dt: float,
    s_min: float,
    step: float,
) -> tuple[FloatArray, IntArray]:
    """The backward pass's battery step at grid nodes (SoC ``soc``, grid position ``pos`` of
    the grid ``s_min`` + ``step``·node) for terminal powers ``battery_power`` (all three
    broadcast): (the next SoC as a grid position, the SoC-dependent violation bits).
    ``Powertrain.evaluate``'s eq. 16-17 in an algebraically equal form without a division per
    split, I = (V_oc − sqrt(V_oc² − 4·R·P))·h with h = 1/(2R) per node, position
    pos − dt·I/(3600·Q·step); equal to the plant's up to rounding (``_jit.dp``'s module
    docstring has the bound), and to ``_jit.dp.node_step`` bit for bit. Where the battery
    cannot deliver the power (the BATTERY_POWER bit) the current is taken as 0, not the
    plant's maximum-power current: the split is infeasible either way."""
    b = pt.params.battery
    s = np.asarray(soc, dtype=np.float64)
    xp = np.asarray(pos, dtype=np.float64)
    voc = np.interp(s, b.soc_breakpoints, b.open_circuit_voltage)
    r_dis = np.interp(s, b.soc_breakpoints, b.resistance_discharge)
    r_chg = np.interp(s, b.soc_breakpoints, b.resistance_charge)
    i_dis, i_chg = bat.current_limits(b, voc, r_dis, r_chg)
    p_tot = np.asarray(battery_power, dtype=np.float64) + pt.params.aux_power
    dis = p_tot > 0.0
    r = np.where(dis, r_dis, r_chg)
    h = np.where(dis, 1.0 / (2.0 * r_dis), 1.0 / (2.0 * r_chg))
    disc = voc * voc - 4.0 * r * p_tot
    ok = disc >= 0.0
    i = np.where(ok, (voc - np.sqrt(np.maximum(disc, 0.0))) * h, 0.0)
    c = dt / (3600.0 * b.capacity_ah * step)
    nxt = xp - c * i
    lim_lo, lim_hi = (b.soc_min - s_min) / step, (b.soc_max - s_min) / step
    bits = (
        ((i > i_dis + CURRENT_TOL) | (i < -i_chg - CURRENT_TOL)) * int(Violation.BATTERY_CURRENT)
        + (~ok) * int(Violation.BATTERY_POWER)
        + (((nxt < lim_lo) & (nxt < xp)) | ((nxt > lim_hi) & (nxt > xp))) * int(Violation.SOC_LIMIT)
    )
    return np.asarray(nxt, dtype=np.float64), np.asarray(bits, dtype=np.int64)


def _at_nodes(
    pt: PowertrainLike,
    r: StepResult,
    soc: FloatArray,
    pos: FloatArray,
    dt: float,
    s_min: float,
    step: float,
) -> tuple[FloatArray, BoolArray]:
    """Splits ``r`` evaluated at grid nodes (SoC ``soc``, grid position ``pos``, broadcast to
    ``r``'s shape): (the next SoC's grid position, feasible). The model itself through
    :func:`grid_step` (as the compiled backward pass); any other ``PowertrainLike`` through
    its evaluate's next SoC and feasibility."""
    shape = np.shape(r.violation)
    if isinstance(pt, Powertrain):
        nxt, bits = grid_step(pt, r.battery_power, soc, pos, dt, s_min, step)
        static = (np.asarray(r.violation, dtype=np.int64) & ~soc_dependent_flags(pt)) == 0
        return np.broadcast_to(nxt, shape), static & (np.broadcast_to(bits, shape) == 0)
    nxt = (np.asarray(r.soc_next, dtype=np.float64) - s_min) / step
    return np.broadcast_to(nxt, shape), np.broadcast_to(np.asarray(r.feasible), shape)


def overload_power(pt: PowertrainLike, r: StepResult) -> FloatArray:
    """Shaft power the engine delivers beyond its full-load torque in evaluated splits ``r``
    (W, >= 0): (T_e − T_max(ω_e))·ω_e where a running engine exceeds its full load by more than
    the evaluation's torque tolerance (the ``ENGINE_TORQUE`` violation), else 0. A powertrain
    without a full-load curve (no ``engine_max_torque``) has none."""
    te = np.asarray(r.engine_torque, dtype=np.float64)
    full_load = getattr(pt, "engine_max_torque", None)
    if full_load is None:
        return np.zeros(te.shape)
    we = np.asarray(r.engine_speed, dtype=np.float64)
    te_max = np.asarray(full_load(we), dtype=np.float64)
    over = np.asarray(r.engine_on, dtype=np.bool_) & (te > te_max + TORQUE_TOL)
    return np.asarray(np.where(over, (te - te_max) * we, 0.0), dtype=np.float64)


def floor_step(floor: float, soc_next_max: float, lowest: float) -> float:
    """b_k from b_{k+1} (``floor``) and the highest next SoC of the qualifying candidates at
    it (-∞: none qualifies), module docstring; ``lowest`` the grid's lowest node."""
    if soc_next_max == -np.inf:
        return lowest
    return max(lowest, floor + (floor - soc_next_max))


def _floors(
    pt: PowertrainLike,
    cands: Candidates,
    columns: list[IntArray],
    grid: FloatArray,
    j_end: FloatArray,
    dt: float,
) -> FloatArray:
    """The feasible floor b_k of every cost-to-go row (n + 1,), module docstring."""
    n = len(columns)
    fl = np.empty(n + 1)
    fl[n] = kernels.end_floor(j_end, grid)
    others = ~int(Violation.SOC_LIMIT)
    for k in range(n - 1, -1, -1):
        b = float(fl[k + 1])
        cols = columns[k]
        r = pt.evaluate(
            cands.shaft_speed[k], cands.shaft_torque[k], cands.motor_torque[k, cols], b, dt
        )
        ok = (np.asarray(r.violation, dtype=np.int64).reshape(-1) & others) == 0
        nxt = np.broadcast_to(np.asarray(r.soc_next, dtype=np.float64), (cols.size,))[ok]
        fl[k] = floor_step(b, float(np.max(nxt)) if nxt.size else -np.inf, float(grid[0]))
    return fl


def unavoidable_shortfall(
    pt: PowertrainLike,
    cands: Candidates,
    columns: list[IntArray],
    grid: FloatArray,
    s_min: float,
    step: float,
    dt: float,
) -> BoolArray:
    """Per sample (n,): whether none of its candidate ``columns`` is feasible at any node of
    ``grid`` (``s_min`` + ``step``·node; the backward pass's test, :func:`_at_nodes`), so every
    path of the grid goes short there. Every sample's columns at the grid's middle node first
    (one evaluation), then every node for the samples left."""
    n = len(columns)
    m = grid.size // 2
    mid = np.full(n, grid[m])
    r_mid = pt.evaluate(
        cands.shaft_speed[:, None], cands.shaft_torque[:, None], cands.motor_torque,
        mid[:, None], dt,
    )  # fmt: skip
    _, feasible_mid = _at_nodes(pt, r_mid, mid[:, None], np.full((n, 1), float(m)), dt, s_min, step)
    out = np.zeros(n, dtype=np.bool_)
    nodes = np.arange(grid.size, dtype=np.float64)[:, None]
    for k in range(n):
        if feasible_mid[k, columns[k]].any():
            continue
        cols = columns[k]
        r = pt.evaluate(
            cands.shaft_speed[k], cands.shaft_torque[k], cands.motor_torque[k, cols][None, :],
            grid[:, None], dt,
        )  # fmt: skip
        out[k] = not _at_nodes(pt, r, grid[:, None], nodes, dt, s_min, step)[1].any()
    return out


def stage_prices(unavoidable: BoolArray, p: DpParams) -> FloatArray:
    """The shortfall price of every sample's stage cost (J per J, (n,)): ``dp.shortfall_j_per_j``,
    but 0 at the ``unavoidable`` samples under ``dp.price_shortfall: avoidable`` (the best effort
    there costs its fuel alone, module docstring)."""
    price = np.full(unavoidable.shape, p.shortfall_j_per_j)
    if p.price_shortfall == "avoidable":
        price[unavoidable] = 0.0
    return price


def _best_effort(
    pt: PowertrainLike,
    cands: Candidates,
    k: int,
    soc: FloatArray,
    dt: float,
    shortfall_price: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The best-effort split of sample ``k`` at SoC values ``soc`` (m,): chosen over *all*
    candidates, exactly as the ECMS does, through the plant's arithmetic; (its stage cost with
    ``shortfall_price`` J per joule of :func:`overload_power`, its next SoC, its motor
    torque)."""
    m = soc.size
    full = Candidates(
        np.full(m, cands.shaft_speed[k]),
        np.full(m, cands.shaft_torque[k]),
        np.broadcast_to(cands.motor_torque[k], (m, cands.motor_torque.shape[1])),
    )
    table = evaluate_table(pt, full, soc, dt)
    idx, _ = choose_index(
        table, full.motor_torque, full.shaft_torque, np.zeros(m), battery_flags(pt)
    )
    rows = np.arange(m)
    r = pt.evaluate(full.shaft_speed, full.shaft_torque, full.motor_torque[rows, idx], soc, dt)
    over = overload_power(pt, r)
    fuel = (table.fuel_power[rows, idx] + shortfall_price * over) * dt
    return fuel, table.soc_next[rows, idx], full.motor_torque[rows, idx]


def _stage(
    pt: PowertrainLike,
    cands: Candidates,
    k: int,
    soc: FloatArray,
    dt: float,
    cols: IntArray,
    shortfall_price: float,
) -> tuple[FloatArray, FloatArray, BoolArray, FloatArray]:
    """Stage cost (J), next SoC, admissibility for SoC values ``soc`` (G,) × (``cols`` + 1),
    through the plant's arithmetic (the forward pass).

    The extra last column is :func:`_best_effort` for the SoC values where no candidate is
    feasible, inadmissible elsewhere; its motor torque per SoC value is the fourth result.
    """
    g = soc.size
    r = pt.evaluate(
        cands.shaft_speed[k],
        cands.shaft_torque[k],
        cands.motor_torque[k, cols][None, :],
        soc[:, None],
        dt,
    )
    shape = (g, cols.size)
    fuel = np.empty((g, cols.size + 1))
    nxt = np.empty((g, cols.size + 1))
    feas = np.zeros((g, cols.size + 1), dtype=np.bool_)
    fuel[:, :-1] = np.broadcast_to(np.asarray(r.fuel_power, dtype=np.float64), shape) * dt
    nxt[:, :-1] = np.broadcast_to(np.asarray(r.soc_next, dtype=np.float64), shape)
    feas[:, :-1] = np.broadcast_to(np.asarray(r.feasible, dtype=np.bool_), shape)
    fuel[:, -1] = 0.0
    nxt[:, -1] = soc
    extra = np.zeros(g)
    none = np.flatnonzero(~feas[:, :-1].any(axis=1))
    if none.size:
        fuel[none, -1], nxt[none, -1], extra[none] = _best_effort(
            pt, cands, k, soc[none], dt, shortfall_price
        )
        feas[none, -1] = True
    return fuel, nxt, feas, extra


def backward_row(
    pt: PowertrainLike,
    cands: Candidates,
    k: int,
    grid: FloatArray,
    dt: float,
    cols: IntArray,
    shortfall_price: float,
    j_next: FloatArray,
    floor: float,
    s_min: float,
    step: float,
) -> FloatArray:
    """The cost-to-go row J_k at every node of ``grid`` (``s_min`` + ``step``·node) from the
    next row ``j_next`` and its feasible floor ``floor``: the minimum over the feasible
    candidates ``cols`` of fuel energy + J_{k+1} at the next SoC (the node step,
    :func:`_at_nodes`), the best effort (:func:`_best_effort`) where none is feasible."""
    g = grid.size
    r = pt.evaluate(
        cands.shaft_speed[k], cands.shaft_torque[k], cands.motor_torque[k, cols][None, :],
        grid[:, None], dt,
    )  # fmt: skip
    nodes = np.arange(g, dtype=np.float64)[:, None]
    nxt, feas = _at_nodes(pt, r, grid[:, None], nodes, dt, s_min, step)
    fuel = np.broadcast_to(np.asarray(r.fuel_power, dtype=np.float64), feas.shape) * dt
    fpos = (floor - s_min) / step
    jn = _interp_pos(j_next, nxt, fpos)
    row = np.asarray(np.min(np.where(feas, fuel + jn, np.inf), axis=1), dtype=np.float64)
    none = np.flatnonzero(~feas.any(axis=1))
    if none.size:
        f, soc_n, _ = _best_effort(pt, cands, k, grid[none], dt, shortfall_price)
        row[none] = f + _interp_pos(j_next, (soc_n - s_min) / step, fpos)
    return row


def solve_dp(
    pt: PowertrainLike,
    demand: ShaftDemand,
    soc0: float,
    params: DpParams | None = None,
    target_soc: float | None = None,
    dt: float = 1.0,
) -> DpResult:
    """Global optimum of fuel energy subject to the terminal SoC (default: SoC_0)."""
    p = params or load_ecms_params().dp
    keep_freed_blocks()  # a process solves many: their tables reuse freed memory (ems.heap)
    s0 = scalar("soc0", soc0)
    target = s0 if target_soc is None else scalar("target_soc", target_soc)
    n_grid = int(np.floor((p.soc_max - p.soc_min) / p.soc_step + 1e-9)) + 1
    grid = p.soc_min + p.soc_step * np.arange(n_grid, dtype=np.float64)
    for name, v in (("soc0", s0), ("target_soc", target)):
        if not grid[0] <= v <= grid[-1]:
            raise ValueError(f"{name}: {v} lies outside the DP SoC grid [{grid[0]}, {grid[-1]}]")
    if p.terminal == "penalty":
        j = p.penalty_j_per_soc * np.abs(grid - target)
    else:
        j = np.where(np.abs(grid - target) <= p.soc_step * (1 + 1e-9), 0.0, np.inf)
    # candidates infeasible for SoC-independent reasons (one evaluation at SoC_0) and duplicate
    # torques are left out; rows with none left keep all (their best effort is chosen in _stage)
    pk = kernels.packed(pt)
    if pk is not None:  # the compiled stages (same arithmetic, the same columns)
        # build_candidates' torques built in the kernel (kernels.static_grid), then the checks
        st = kernels.static_grid(pk, demand.shaft_speed, demand.shaft_torque, p.n_candidates)
        kernels.check(st.shaft_speed, st.shaft_torque, st.motor_torque, s0, dt)
        n = st.size
        csr = kernels.dp_columns(st)
        unavoidable = kernels.unavoidable_shortfall(pk, st, csr, grid, p.soc_min, p.soc_step, dt)
        st = kernels.with_stage_power(st, stage_prices(unavoidable, p))
        flags = battery_flags(pt)
        jt, fl, mt, soc = kernels.dp_passes(
            pk, st, csr, grid, j, s0, p.soc_min, p.soc_step, dt, flags
        )
        j0 = float(_interp(jt[0], np.array([s0]), p.soc_min, p.soc_step, fl[0])[0])
        _check_j0(j0, s0, target, p)
        res = kernels.evaluate_rows(pk, st, mt, soc[:n], dt)  # from the table's sample constants
        from hev_ecms_ros.core.ems._jit.dp import OUTSIDE_READ

        lam = costate_along(jt, soc, p, OUTSIDE_READ)
        return _result(mt, soc, res, dt, grid, j0, target, lam, unavoidable)
    cands = build_candidates(pt, demand.shaft_speed, demand.shaft_torque, p.n_candidates)
    n = cands.shaft_speed.size
    vi = evaluate_table(pt, cands, np.full(n, s0), dt).violation
    static_ok = (np.asarray(vi, dtype=np.int64) & ~soc_dependent_flags(pt)) == 0
    columns: list[IntArray] = []
    for k in range(n):
        ok = np.flatnonzero(static_ok[k])
        if ok.size == 0:
            ok = np.arange(cands.motor_torque.shape[1])
        _, first = np.unique(cands.motor_torque[k, ok], return_index=True)
        columns.append(ok[np.sort(first)].astype(np.int64))
    fl = _floors(pt, cands, columns, grid, j, dt)
    unavoidable = unavoidable_shortfall(pt, cands, columns, grid, p.soc_min, p.soc_step, dt)
    price = stage_prices(unavoidable, p)
    jtab = np.empty((n + 1, n_grid))
    jtab[n] = j
    for k in range(n - 1, -1, -1):
        jtab[k] = backward_row(
            pt, cands, k, grid, dt, columns[k], float(price[k]), jtab[k + 1], float(fl[k + 1]),
            p.soc_min, p.soc_step,
        )  # fmt: skip
    j0 = float(_interp(jtab[0], np.array([s0]), p.soc_min, p.soc_step, fl[0])[0])
    _check_j0(j0, s0, target, p)
    # forward pass through the true plant arithmetic
    soc = np.empty(n + 1)
    soc[0] = s0
    mt = np.empty(n)
    for k in range(n):
        s = soc[k : k + 1]
        fuel, nxt, feas, extra = _stage(pt, cands, k, s, dt, columns[k], float(price[k]))
        jn = _interp(jtab[k + 1], nxt, p.soc_min, p.soc_step, fl[k + 1])
        total = np.where(feas, fuel + jn, np.inf)
        if not np.isfinite(total).any():  # drifted off the admissible set: stay feasible
            total = np.where(feas, fuel, np.inf)
        c = int(np.argmin(total[0]))
        cols = columns[k]
        mt[k] = cands.motor_torque[k, cols[c]] if c < cols.size else extra[0]
        soc[k + 1] = float(nxt[0, c])  # the plant's next SoC of that split (same evaluate)
    res = pt.evaluate(cands.shaft_speed, cands.shaft_torque, mt, soc[:n], dt)
    lam = costate_along(jtab, soc, p)
    return _result(mt, soc, res, dt, grid, j0, target, lam, unavoidable)


def costate(j_row: FloatArray, soc: float, p: DpParams) -> float:
    """dJ/dSoC of a cost-to-go row at ``soc`` (J per unit SoC): the slope of the grid cell
    that holds ``soc`` (the interpolation's own slope; on a node, the cell above it), else
    of the cell below or above it with both ends finite; nan when neither has."""
    g = j_row.size
    i0 = int(min(max(np.floor((soc - p.soc_min) / p.soc_step + 1e-9), 0), g - 2))
    for i in (i0, i0 - 1, i0 + 1):
        if 0 <= i <= g - 2:
            a, b = float(j_row[i]), float(j_row[i + 1])
            if np.isfinite(a) and np.isfinite(b):
                return (b - a) / p.soc_step
    return float("nan")


def costate_along(
    table: FloatArray, soc: FloatArray, p: DpParams, outside: float = -np.inf
) -> FloatArray:
    """:func:`costate` of every row k < n of a cost-to-go ``table`` ((n + 1) × G) at
    ``soc[k]`` (the forward pass's SoC before sample k), vectorised: dJ_k/dSoC along the plan
    (J per unit SoC; nan where no cell next to it has both ends finite). A node at or below
    ``outside`` counts as not finite (the compiled backward pass's nodes outside its band,
    ``_jit.dp.OUTSIDE_READ``)."""
    n = soc.size - 1
    rows = np.asarray(table[:n], dtype=np.float64)
    g = rows.shape[1]
    i0 = np.clip(np.floor((soc[:n] - p.soc_min) / p.soc_step + 1e-9), 0, g - 2).astype(np.int64)
    k = np.arange(n)
    out = np.full(n, np.nan)
    for shift in (1, -1, 0):  # the cell above, below, then the cell itself: the last one wins
        i = i0 + shift
        ok = (i >= 0) & (i <= g - 2)
        ic = np.clip(i, 0, g - 2)
        a, b = rows[k, ic], rows[k, ic + 1]
        ok &= np.isfinite(a) & np.isfinite(b) & (a > outside) & (b > outside)
        with np.errstate(invalid="ignore"):  # inf − inf where not ok
            out = np.where(ok, (b - a) / p.soc_step, out)
    return out


class NoAdmissibleTrajectory(ValueError):
    """No trajectory of the DP's grid keeps the window from the SoC it starts at."""


def _check_j0(j0: float, s0: float, target: float, p: DpParams) -> None:
    if not np.isfinite(j0):
        raise NoAdmissibleTrajectory(
            f"DP: no admissible trajectory from SoC {s0} to {target} on the grid "
            f"[{p.soc_min}, {p.soc_max}] (widen dp.soc_min/soc_max or use terminal: penalty)"
        )


def _result(
    mt: FloatArray,
    soc: FloatArray,
    res: StepResult,
    dt: float,
    grid: FloatArray,
    j0: float,
    target: float,
    lam: FloatArray,
    unavoidable: BoolArray,
) -> DpResult:
    fuel_energy = float(np.sum(np.asarray(res.fuel_power, dtype=np.float64)) * dt)
    short = ~np.asarray(res.feasible, dtype=np.bool_).reshape(-1)
    lam0 = float(lam[0]) if lam.size else float("nan")
    return DpResult(mt, soc, res, short, grid, j0, target, fuel_energy, lam0, unavoidable, lam)


def dp_table_bytes(n_samples: int, params: DpParams) -> int:
    """Size of the stored cost-to-go table in bytes (float64, (n + 1) × G)."""
    n_grid = int(np.floor((params.soc_max - params.soc_min) / params.soc_step + 1e-9)) + 1
    return int((n_samples + 1) * n_grid * 8)


__all__ = [
    "DpResult",
    "NoAdmissibleTrajectory",
    "backward_row",
    "costate",
    "costate_along",
    "dp_table_bytes",
    "floor_step",
    "grid_step",
    "overload_power",
    "solve_dp",
    "stage_prices",
    "unavoidable_shortfall",
]
