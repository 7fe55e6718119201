"""Instantaneous ECMS (paper section 4.1, eq. 18-24) and its runs over a cycle.

The split of one sample
-----------------------
The paper's Lagrangian (eq. 24), ``L = ∫ P_f dt + β ∫ P_b dt``, is minimised sample by sample:
:func:`split_sample` chooses the candidate motor torque (``candidates``) that minimises the
Hamiltonian ``P_f + β·P_batt``. ``P_f`` is eq. 18, ``max(0, c1 + c2·P_ice + c3·P_ice²)``, at the
engine power ``P_ice = P_r − P_m`` the split leaves (eq. 19-20); eq. 21-22 write the same
``P_f`` as a quadratic in ``P_b`` (α1 = c3·η_mb², α2 = −c2·η_mb − 2c3·η_mb·P_r, ...). Here every
candidate goes through ``Powertrain.evaluate`` instead (the component maps and limits exactly,
which the closed-form minimum of eq. 21 ignores). ``P_batt`` is what ``ecms.cost`` prices
(``candidates.COSTS``): the electrochemical power ``V_oc·I`` (default) or the terminal power
``P_b`` (eq. 24 as printed). :func:`split_sample` is the whole per-sample step (one vectorised
evaluation of the sample's candidates); :func:`ecms_step` returns its StepResult.

Runs over a cycle
-----------------
:func:`simulate_per_sample` is the definition: sample by sample, β given per sample as a
function of the sample and the SoC before it (the order the node graph runs in), the SoC carried
from each chosen candidate's own evaluation (bit-identical to the ``Plant``).
:func:`simulate_fixed_beta` gives the same choices for β fixed (or given per sample in advance),
vectorised: choices are made for a guessed SoC trajectory, the trajectory of those choices is
computed (a contraction: the SoC increment depends weakly on the SoC), the choices are re-made
along it, and the prefix where both agree is exact (by induction from the known start SoC); the
next round starts at the first disagreement. With the terminal cost the choice depends on the
SoC only through feasibility and a ranking made once at a reference SoC is reused
(:class:`RankedChooser`); with the electrochemical cost it does not (``V_oc(SoC)·I(SoC)``), so
every round chooses from the full candidate table at the SoC values it is given
(:class:`TableChooser`), on windows of ``span`` samples so that a disagreement early in the
cycle does not cost a whole-cycle evaluation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from hev_ecms_ros.core.ems import kernels
from hev_ecms_ros.core.ems.candidates import (
    Candidates,
    CandidateTable,
    battery_flags,
    build_candidates,
    check_cost,
    choose_index,
    choose_split,
    evaluate_table,
    hamiltonian,
    soc_dependent_cost,
    soc_dependent_flags,
    soc_window,
    table_of,
)
from hev_ecms_ros.core.powertrain.interface import PowertrainLike, ShaftDemand
from hev_ecms_ros.core.powertrain.powertrain import StepResult
from hev_ecms_ros.core.types import BoolArray, FloatArray, IndexArray, flat, scalar


def split_sample(
    pt: PowertrainLike, cands: Candidates, soc: float, beta: float, dt: float, cost: str
) -> tuple[float, float, bool]:
    """The ECMS step of one sample: (motor torque, next SoC, feasible).

    ``cands`` holds the candidates of that one sample (``Candidates.rows(k, k + 1)``); one
    vectorised evaluation of them at ``soc`` gives the costs and the chosen split's next SoC.
    """
    pk = kernels.packed(pt)
    if pk is not None:  # the compiled path (same choice, same next SoC)
        check_cost(cost)
        s = np.array([soc])
        kernels.check(cands.shaft_speed, cands.shaft_torque, cands.motor_torque, s, dt)
        st = kernels.static_table(pk, cands.shaft_speed, cands.shaft_torque, cands.motor_torque)
        idx, okk, nxt = kernels.choose(pk, st, s, beta, dt, cost, battery_flags(pt))
        return float(cands.motor_torque[0, idx[0]]), float(nxt[0]), bool(okk[0])
    table = evaluate_table(pt, cands, np.array([soc]), dt)
    b, flags = np.array([beta]), battery_flags(pt)
    idx, ok = choose_index(table, cands.motor_torque, cands.shaft_torque, b, flags, cost=cost)
    j = int(idx[0])
    return float(cands.motor_torque[0, j]), float(table.soc_next[0, j]), bool(ok[0])


def split_demand(
    pt: PowertrainLike,
    shaft_speed: float,
    shaft_torque: float,
    soc: float,
    beta: float,
    n_candidates: int,
    dt: float,
    cost: str,
) -> tuple[StepResult, float]:
    """The ECMS step of one shaft demand: the chosen split's StepResult and the next SoC.

    The split is evaluated once: the compiled path builds, evaluates and chooses the candidates
    in one call; the numpy path takes the chosen column of its one vectorised evaluation.
    """
    check_cost(cost)
    pk = kernels.packed(pt)
    if pk is not None:
        kernels.check_scalars(shaft_speed, shaft_torque, soc, dt)
        _, nxt, _, res = kernels.split_one(
            pk, shaft_speed, shaft_torque, n_candidates, soc, beta, dt, cost, battery_flags(pt)
        )
        return res, nxt
    cands = build_candidates(pt, [shaft_speed], [shaft_torque], n_candidates)
    shape = cands.motor_torque.shape
    r = pt.evaluate(
        cands.shaft_speed[:, None], cands.shaft_torque[:, None], cands.motor_torque, soc, dt
    )
    table = table_of(r, shape)
    b, flags = np.array([beta]), battery_flags(pt)
    idx, _ = choose_index(table, cands.motor_torque, cands.shaft_torque, b, flags, cost=cost)
    j = int(idx[0])
    if not isinstance(r, StepResult):  # a stand-in model: its own result type, evaluated again
        return pt.evaluate(shaft_speed, shaft_torque, cands.motor_torque[0, j], soc, dt), float(
            table.soc_next[0, j]
        )
    picked = {
        f: np.asarray(np.broadcast_to(np.asarray(getattr(r, f)), shape)[0, j])
        for f in r.__dataclass_fields__
    }
    return StepResult(**picked), float(table.soc_next[0, j])


def ecms_step(
    pt: PowertrainLike,
    demand_k: ShaftDemand,
    soc: float,
    beta: float,
    n_candidates: int = 61,
    dt: float = 1.0,
    cost: str = "electrochemical",
) -> StepResult:
    """The ECMS split for one sample: the powertrain's StepResult of the chosen motor torque.

    ``demand_k`` is a one-sample ``Demand`` (``shaft_speed``, ``shaft_torque``). A shortfall
    (no feasible candidate) returns the best-effort split with ``feasible`` False.
    """
    w = scalar("demand.shaft_speed", demand_k.shaft_speed)
    t = scalar("demand.shaft_torque", demand_k.shaft_torque)
    s = scalar("soc", soc)
    b = scalar("beta", beta)
    return split_demand(pt, w, t, s, b, n_candidates, dt, cost)[0]


@dataclass(frozen=True)
class FixedBetaRun:
    """A run of n samples: ``soc[k]`` is the SoC *before* sample k, ``soc[n]`` the final one."""

    motor_torque: FloatArray  # (n,)
    soc: FloatArray  # (n + 1,)
    result: StepResult  # arrays (n,) for the chosen splits at soc[:-1]
    shortfall: BoolArray  # (n,) no feasible split existed
    iterations: int  # vectorised rounds (0 = per-sample fallback)

    @property
    def terminal_soc(self) -> float:
        return float(self.soc[-1])


def soc_trajectory(
    pt: PowertrainLike,
    shaft_speed: FloatArray,
    shaft_torque: FloatArray,
    motor_torque: FloatArray,
    soc0: float,
    dt: float = 1.0,
    guess: FloatArray | None = None,
    tol: float = 1e-12,
    max_iter: int = 40,
    window: tuple[float, float] = (0.0, 1.0),
) -> tuple[FloatArray, int]:
    """SoC before every sample (n + 1 values) for given splits, vectorised over time.

    Solves ``s[k+1] = s0 + Σ_{j<=k} (soc_next(s[j]) − s[j])`` by Newton iterations (the
    increment depends weakly and smoothly on the SoC, so a few suffice); the result equals the
    sequential plant to rounding (``tol`` 1e-12: the cumulative sum's own rounding over
    thousands of samples is ~1e-13). Returns ``(soc, valid)``: ``soc[1 : valid + 1]`` are exact;
    the computation stops at the first sample whose next SoC leaves ``window`` (splits that
    ignore the SoC limits cannot be right beyond it) and the rest is only a guess.
    """
    n = shaft_speed.size
    lo, hi = window
    s = np.full(n, soc0) if guess is None else np.array(guess[:n], dtype=np.float64)
    s = np.clip(s, 0.0, 1.0)
    s[0] = soc0
    act = n
    s_new = np.empty(n + 1)
    for _ in range(max_iter):
        ss = s[:act]
        r = pt.evaluate(shaft_speed[:act], shaft_torque[:act], motor_torque[:act], ss, dt)
        nxt = np.broadcast_to(np.asarray(r.soc_next, dtype=np.float64), (act,))
        s_new = np.empty(act + 1)
        s_new[0] = soc0
        s_new[1:] = soc0 + np.cumsum(nxt - ss)
        out = np.flatnonzero((s_new[1:] < lo) | (s_new[1:] > hi))
        if out.size and out[0] + 1 < act:
            act = int(out[0]) + 1  # keep the exiting sample, drop what follows
            s_new = s_new[: act + 1]
            nxt = nxt[:act]
            ss = ss[:act]
        if np.max(np.abs(s_new[:act] - ss)) <= tol:
            soc = np.empty(n + 1)
            soc[0] = soc0
            soc[1 : act + 1] = nxt  # every step as the plant computes it (from ss ≈ s_new)
            soc[act + 1 :] = np.clip(s_new[act], 0.0, 1.0)
            valid = int(out[0]) if out.size else act
            return soc, valid
        # Newton step on G(s) - s = 0 with G(s)_k = s0 + sum_{j<k} inc_j(s_j): the Jacobian of G
        # is strictly lower triangular with d_j = d inc_j / d s_j in every column, so
        # (I - J) delta = res is the linear recurrence S_{k+1} = (1 + d_k) S_k + d_k res_k,
        # delta = res + S, solved in closed form with cumprod / cumsum.
        ssc = np.clip(ss, 0.0, 1.0)
        h = np.where(ssc > 0.5, -1e-7, 1e-7)
        r2 = pt.evaluate(shaft_speed[:act], shaft_torque[:act], motor_torque[:act], ssc + h, dt)
        nxt2 = np.broadcast_to(np.asarray(r2.soc_next, dtype=np.float64), (act,))
        d = ((nxt2 - (ssc + h)) - (nxt - ssc)) / h
        res = s_new[:act] - ss
        p = np.concatenate([[1.0], np.cumprod(1.0 + d)])
        acc = np.concatenate([[0.0], np.cumsum(d * res / p[1:])[:-1]])
        s[:act] = np.clip(ss + res + p[:act] * acc, 0.0, 1.0)
        s[0] = soc0
    soc = np.empty(n + 1)
    soc[0] = soc0
    soc[1 : act + 1] = np.clip(s_new[1:], 0.0, 1.0)
    soc[act + 1 :] = soc[act]
    return soc, 0


class TableChooser:
    """Exact ECMS choice for β given per sample: the full candidate table at the SoC given.

    Valid for every cost (the electrochemical one depends on the SoC through V_oc and R).
    """

    def __init__(
        self, pt: PowertrainLike, cands: Candidates, beta: FloatArray, dt: float, cost: str
    ) -> None:
        self.pt, self.cands, self.beta, self.dt, self.cost = pt, cands, beta, dt, cost

    def choose(self, start: int, soc: FloatArray) -> FloatArray:
        """Motor torques for samples start .. start + len(soc) - 1 at those SoC values."""
        stop = start + soc.size
        mt, _ = choose_split(
            self.pt,
            self.cands.rows(start, stop),
            soc,
            self.beta[start:stop],
            self.dt,
            self.cost,
        )
        return mt


class RankedChooser:
    """Fast exact ECMS choice for β given per sample when the cost does not depend on the SoC.

    The candidates of every sample are ranked once by cost ``P_f + β P_b`` (stable sort: ties
    in candidate order, as ``argmin``), dropping those infeasible for SoC-independent reasons
    (from one evaluation at a reference SoC). For a given SoC only the best-ranked candidates
    are evaluated until a feasible one is found. This equals the full argmin as long as cost and
    the SoC-independent flags do not depend on the SoC: the terminal cost only (``cost``
    "electrochemical" is rejected).
    """

    def __init__(
        self,
        pt: PowertrainLike,
        cands: Candidates,
        beta: FloatArray,
        dt: float,
        reference: CandidateTable | None = None,
        ref_soc: float = 0.7,
        cost: str = "terminal",
    ) -> None:
        if soc_dependent_cost(cost):
            raise ValueError(f"RankedChooser: the {cost} cost depends on the SoC; use TableChooser")
        self.pt, self.cands, self.beta, self.dt, self.cost = pt, cands, beta, dt, cost
        n = cands.shaft_speed.size
        table = reference or evaluate_table(pt, cands, np.full(n, ref_soc), dt)
        static_ok = (np.asarray(table.violation, dtype=np.int64) & ~soc_dependent_flags(pt)) == 0
        cost_v = np.where(static_ok, hamiltonian(table, beta, cost), np.inf)
        cost_v = np.where(np.isfinite(cost_v), cost_v, np.inf)
        self.order = np.argsort(cost_v, axis=1, kind="stable")
        self.sorted_cost = np.take_along_axis(cost_v, self.order, axis=1)

    def choose(self, start: int, soc: FloatArray) -> FloatArray:
        """Motor torques for samples start .. start + len(soc) - 1 at those SoC values."""
        c = self.cands
        m = soc.size
        rows = start + np.arange(m)
        out = np.empty(m)
        pending = np.arange(m)
        failed: list[IndexArray] = []
        for r in range(min(2, self.order.shape[1])):  # the best two ranks, vectorised
            if pending.size == 0:
                break
            pr = rows[pending]
            cand = c.motor_torque[pr, self.order[pr, r]]
            ev = self.pt.evaluate(
                c.shaft_speed[pr], c.shaft_torque[pr], cand, soc[pending], self.dt
            )
            ok = np.broadcast_to(np.asarray(ev.feasible, dtype=np.bool_), pending.shape)
            ok = ok & np.isfinite(self.sorted_cost[pr, r])
            out[pending[ok]] = cand[ok]
            pending = pending[~ok]
        failed.append(pending)
        bad = np.concatenate(failed)
        if bad.size:  # the rest: the full table of those rows (exact, incl. best effort)
            sub = Candidates(
                c.shaft_speed[rows[bad]], c.shaft_torque[rows[bad]], c.motor_torque[rows[bad]]
            )
            mt, _ = choose_split(self.pt, sub, soc[bad], self.beta[rows[bad]], self.dt, self.cost)
            out[bad] = mt
        return out


def simulate_fixed_beta(
    pt: PowertrainLike,
    demand: ShaftDemand,
    soc0: float,
    beta: ArrayLike,
    n_candidates: int = 61,
    dt: float = 1.0,
    candidates: Candidates | None = None,
    burst: int = 10,
    margin: float = 0.006,
    validate: bool = True,
    reference: CandidateTable | None = None,
    guess: FloatArray | None = None,
    cost: str = "electrochemical",
    span: int | None = None,
) -> FixedBetaRun:
    """ECMS over a whole demand with β fixed (scalar) or given per sample, vectorised.

    Same choices as :func:`split_sample` per sample with the SoC carried sequentially
    (:func:`simulate_per_sample` with that β). Rounds: choose for a guessed SoC over the next
    ``span`` samples, compute that choice's trajectory, re-choose along it; the prefix where
    both agree is final (its SoC is exact). At a disagreement next to an SoC limit ``burst``
    samples are run one by one, then the vectorised rounds resume. ``iterations`` counts the
    rounds. With ``validate`` the result is checked against the full candidate table at the
    final SoC trajectory and, should it ever disagree, recomputed per sample. ``span``
    defaults to the whole demand with the ranked chooser (terminal cost) and to 600 samples
    with the full table (electrochemical cost).
    """
    s0 = scalar("soc0", soc0)
    check_cost(cost)
    pk = kernels.packed(pt)
    if pk is not None and candidates is None:  # compiled, from the demand: one pass, no table
        w, t = kernels.grid_inputs(demand.shaft_speed, demand.shaft_torque, n_candidates)
        b = _finite_beta(beta, w.size)
        check_run(s0, dt)
        mt, soc, res = kernels.run_fused(pk, w, t, n_candidates, s0, b, dt, cost, battery_flags(pt))
        return FixedBetaRun(mt, soc, res, ~np.asarray(res.feasible, dtype=np.bool_), 1)
    cands = candidates or build_candidates(
        pt, demand.shaft_speed, demand.shaft_torque, n_candidates
    )
    n = cands.shaft_speed.size
    b = _finite_beta(beta, n)
    if pk is not None:  # the compiled path: the definition, sample by sample
        st = kernels.static_table(pk, cands.shaft_speed, cands.shaft_torque, cands.motor_torque)
        return kernel_run(pk, st, s0, b, dt, cost, battery_flags(pt))
    chooser: TableChooser | RankedChooser
    if soc_dependent_cost(cost):
        chooser = TableChooser(pt, cands, b, dt, cost)
        width = 600 if span is None else int(span)
    else:
        chooser = RankedChooser(pt, cands, b, dt, reference, ref_soc=s0, cost=cost)
        width = n if span is None else int(span)
    if width < 1:
        raise ValueError(f"span: must be at least 1 sample, got {span}")
    lo_soc, hi_soc = soc_window(pt)
    mt = np.empty(n)
    soc = np.empty(n + 1)
    soc[0] = s0
    guess = np.full(n, s0) if guess is None else np.array(guess[:n], dtype=np.float64)
    start, rounds = 0, 0
    while start < n:
        rounds += 1
        stop = min(n, start + width)
        g = guess[start:stop].copy()
        g[0] = soc[start]
        m1 = chooser.choose(start, g)
        traj, valid = soc_trajectory(
            pt,
            cands.shaft_speed[start:stop],
            cands.shaft_torque[start:stop],
            m1,
            float(soc[start]),
            dt,
            guess=g,
            window=(lo_soc, hi_soc),
        )
        m2 = chooser.choose(start, traj[:valid])
        diff = np.flatnonzero(m2 != m1[:valid])
        first = int(diff[0]) if diff.size else valid
        mt[start : start + first] = m1[:first]
        soc[start + 1 : start + first + 1] = traj[1 : first + 1]
        guess[start:stop] = np.clip(traj[:-1], lo_soc, hi_soc)
        if first == stop - start:  # the whole window agrees: exact, on to the next one
            start = stop
            if start < n:  # the old guess shifted to the SoC reached
                guess[start:] = np.clip(guess[start:] + (soc[start] - guess[start]), lo_soc, hi_soc)
            continue
        start += first
        near = not lo_soc + margin < soc[start] < hi_soc - margin
        if first > 0 and not near:
            continue  # progress: another vectorised round with the improved guess
        # stuck or at a limit: one by one for `burst` samples and while near a limit
        k = start
        while k < n and (k < start + burst or not lo_soc + margin < soc[k] < hi_soc - margin):
            mt[k], soc[k + 1], _ = split_sample(
                pt, cands.rows(k, k + 1), float(soc[k]), float(b[k]), dt, cost
            )
            k += 1
        if k < n:  # the old guess shifted to the SoC reached: increments barely depend on SoC
            guess[k:] = np.clip(guess[k:] + (soc[k] - guess[k]), lo_soc, hi_soc)
        start = k
    if validate:
        full, _ = choose_split(pt, cands, soc[:n], b, dt, cost)
        if not np.array_equal(full, mt):
            mt, _, soc = simulate_per_sample(
                pt, cands, s0, lambda k, s: float(b[k]), dt=dt, cost=cost, candidates=cands
            )
            rounds = 0
    res = pt.evaluate(cands.shaft_speed, cands.shaft_torque, mt, soc[:n], dt)
    short = ~np.asarray(res.feasible, dtype=np.bool_).reshape(-1)
    return FixedBetaRun(mt, soc, res, short, rounds)


def _finite_beta(beta: ArrayLike, n: int) -> FloatArray:
    b = np.broadcast_to(np.asarray(beta, dtype=np.float64), (n,)).copy()
    if not np.all(np.isfinite(b)):
        raise ValueError("beta: must be finite")
    return b


def check_run(soc0: float, dt: float) -> None:
    """What a compiled run checks beyond its (already checked) table: start SoC, time step."""
    if not 0.0 <= soc0 <= 1.0:
        raise ValueError(f"soc: must lie in [0, 1], got {soc0}")
    kernels.check_dt(dt)


def kernel_run(
    pk: kernels.Packed,
    table: kernels.StaticTable,
    soc0: float,
    beta: FloatArray,
    dt: float,
    cost: str,
    flags: int,
) -> FixedBetaRun:
    """The compiled fixed-β run over a :class:`kernels.StaticTable` (``iterations`` 1)."""
    check_run(soc0, dt)
    mt, soc, _ = kernels.run_fixed(pk, table, soc0, beta, dt, cost, flags)
    return kernel_result(pk, table, mt, soc, dt)


def kernel_result(
    pk: kernels.Packed, table: kernels.StaticTable, mt: FloatArray, soc: FloatArray, dt: float
) -> FixedBetaRun:
    """The FixedBetaRun of the chosen motor torques ``mt`` along ``soc`` (their evaluation)."""
    res = kernels.evaluate_rows(pk, table, mt, soc[:-1], dt)
    short = ~np.asarray(res.feasible, dtype=np.bool_)
    return FixedBetaRun(mt, soc, res, short, 1)


def simulate_per_sample(
    pt: PowertrainLike,
    demand: ShaftDemand,
    soc0: float,
    beta_of: Callable[[int, float], float],
    n_candidates: int = 61,
    dt: float = 1.0,
    cost: str = "electrochemical",
    candidates: Candidates | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The definition, sample by sample as the node graph runs it: β = ``beta_of(k, SoC)``
    for sample k at the SoC before it, then :func:`split_sample`. Returns motor torque, β and
    SoC (n + 1); each next SoC is the chosen candidate's own (the Plant's arithmetic)."""
    check_cost(cost)
    w = flat("shaft_speed", demand.shaft_speed)
    t = flat("shaft_torque", demand.shaft_torque)
    cands = candidates or build_candidates(pt, w, t, n_candidates)
    n = w.size
    mt, betas, soc = np.empty(n), np.empty(n), np.empty(n + 1)
    soc[0] = scalar("soc0", soc0)
    if not 0.0 <= soc[0] <= 1.0:
        raise ValueError(f"soc0: must be within [0, 1], got {soc[0]}")
    for k in range(n):
        betas[k] = beta_of(k, float(soc[k]))
        mt[k], soc[k + 1], _ = split_sample(
            pt, cands.rows(k, k + 1), float(soc[k]), float(betas[k]), dt, cost
        )
    return mt, betas, soc
