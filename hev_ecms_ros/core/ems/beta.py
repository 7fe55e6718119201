"""The equivalence factor β: the charge-sustaining solve and the predictive update (eq. 23, 25).

Charge sustaining (eq. 23)
--------------------------
The paper's terminal condition ``∫_0^T P_b dt = 0`` is applied as "the terminal SoC equals
the target" (``target_soc``, default the start SoC): :func:`solve_beta` finds the β whose
fixed-β ECMS run (``ecms.simulate_fixed_beta``, exact for either cost) ends there.
:func:`solve_beta_opt` is that β on the full, known cycle: the paper's conventional ECMS
(β_opt). :func:`solve_beta_ensemble` is the same solve on several cycles from the same SoC:
the β whose *mean* terminal SoC hits the target (the predictive-ensemble's β̂).

The terminal SoC is a step function of β: a finite candidate set, and at 1 Hz a single decision
on a 6 Ah pack moves the SoC by up to ~0.4 pp. The solve brackets the target (widening
``ecms.beta_bracket`` within ``ecms.beta_limits``), then narrows the bracket (false position
with bisection safeguard) until the terminal SoC is within ``ecms.soc_tolerance`` or the bracket
is narrower than ``ecms.beta_xtol``. In the second case the bracket holds the step: the side
closer to the target is returned, and :class:`BetaStep` records β and the terminal SoC on both
sides and the samples whose choice differs across it. Without a bracket inside the limits the
limit that came closest is returned (it pulls the SoC toward the target as far as allowed).

When no β reaches the target because the battery window binds (:func:`window_binds`: even the
limit that came closest drives every run to within one of its own SoC steps of ``soc_min`` or
``soc_max``), the SoC at the end of the horizon is set by the window, not by β: the predicted
road demands more charge than the window holds, or returns more than it can take (a long climb
or descent: m·g·Δh beyond the pack's usable energy). That limit is no estimate of the
equivalence factor, so :func:`beta_from_demands` keeps the previous β̂ and says so; the SoC
feedback then acts on the SoC as it is (docs/design_decisions.md, "Long drives").

The update at the start of horizon k+1 (eq. 25)
-----------------------------------------------
The paper: ``β_{k+1} = β_k + γ (x_1 − x_k)``, x_1 the initial SoC, x_k the SoC at the end of
horizon k. As we read it (docs/design_decisions.md), :func:`beta_from_prediction` replaces
β_k by β̂_{k+1}, the charge-sustaining β on the *predicted* next horizon starting from x_k:
``β_{k+1} = β̂_{k+1} + γ (x_1 − x_k)``, clipped to ``ecms.beta_limits`` (``predictive-paper``;
with γ = 0 it is β̂ alone, what the feedback strategies start from). The order at sample k with
``k % (H/dt) == 0`` (``onboard.UpdateSchedule``): the history window of the samples *before* k
is predicted and β updated, then sample k is split.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hev_ecms_ros.core.cycles import DriveCycle
from hev_ecms_ros.core.ems import kernels
from hev_ecms_ros.core.ems.candidates import (
    Candidates,
    battery_flags,
    build_candidates,
    choose_split,
    soc_window,
)
from hev_ecms_ros.core.ems.ecms import (
    FixedBetaRun,
    check_run,
    kernel_result,
    simulate_fixed_beta,
)
from hev_ecms_ros.core.ems.params import EcmsParams, load_ecms_params
from hev_ecms_ros.core.powertrain.interface import PowertrainLike, ShaftDemand
from hev_ecms_ros.core.types import FloatArray, scalar


@dataclass(frozen=True)
class BetaStep:
    """The step of the terminal SoC the solve ended on: β and SoC_T on both sides of it."""

    beta_low: float
    beta_high: float
    soc_low: float  # mean terminal SoC at beta_low (< target)
    soc_high: float  # mean terminal SoC at beta_high (> target)
    flips: int  # samples whose choice differs between the two runs (all members)
    first_flip: int  # index of the first of them (-1: none)

    def describe(self, target: float) -> str:
        return (
            f"terminal SoC is a step function of beta: beta {self.beta_low:.6f} -> SoC "
            f"{100 * self.soc_low:.4f} %, beta {self.beta_high:.6f} -> {100 * self.soc_high:.4f} "
            f"% (target {100 * target:.4f} %); {self.flips} sample(s) flip across the step, "
            f"the first at k = {self.first_flip}"
        )


@dataclass(frozen=True)
class BetaSolve:
    beta: float
    terminal_soc: float  # mean over the members at ``beta``
    target_soc: float
    converged: bool  # |terminal − target| <= tolerance
    evaluations: int
    reason: str  # "" when converged
    run: FixedBetaRun  # the first member's run at ``beta``
    bracketed: bool = True  # False: no β within the limits reaches the target
    step: BetaStep | None = None  # set when the bracket closed on a step
    runs: tuple[FixedBetaRun, ...] = ()  # every member's run at ``beta``


def solve_beta(
    pt: PowertrainLike,
    demand: ShaftDemand,
    soc0: float,
    target_soc: float | None = None,
    params: EcmsParams | None = None,
    dt: float = 1.0,
) -> BetaSolve:
    """β such that the terminal SoC equals ``target_soc`` (default ``soc0``); see the module
    doc for the bracket, the step and the no-bracket result."""
    return solve_beta_ensemble(pt, [demand], soc0, target_soc, params, dt)


def solve_beta_ensemble(
    pt: PowertrainLike,
    demands: Sequence[ShaftDemand],
    soc0: float,
    target_soc: float | None = None,
    params: EcmsParams | None = None,
    dt: float = 1.0,
    tables: Sequence[kernels.StaticTable] | None = None,
) -> BetaSolve:
    """β such that the mean terminal SoC of fixed-β runs on ``demands`` (each from ``soc0``)
    equals ``target_soc`` (default ``soc0``).

    ``tables`` (compiled path only) are the demands' :class:`kernels.StaticTable` of
    ``ecms.n_candidates`` candidates when the caller has them already (e.g. rows of a whole
    cycle's table: the same numbers); without them each demand's table is built once here.
    Either way every β run of the solve reuses them and only prices the candidates and checks
    the battery, and takes over from the solve's earlier runs the leading samples whose choice
    their β intervals certify (``kernels.RunStore``: the same numbers, bit for bit); only the
    returned β's runs are evaluated in full.
    """
    p = params or load_ecms_params().ecms
    s0 = scalar("soc0", soc0)
    target = s0 if target_soc is None else scalar("target_soc", target_soc)
    if not demands:
        raise ValueError("solve_beta_ensemble: no demand given")
    pk = kernels.packed(pt)
    flags = battery_flags(pt)
    cache: dict[float, tuple[FixedBetaRun, ...]] = {}
    if pk is not None:
        if tables is None:
            tables = [
                kernels.static_grid(pk, d.shaft_speed, d.shaft_torque, p.n_candidates)
                for d in demands
            ]
        elif len(tables) != len(demands):
            raise ValueError(f"tables: {len(tables)} given for {len(demands)} demands")
        check_run(s0, dt)
        cands: list[Candidates] = []
        # the runs of the compiled path, per member (their motor torques taken from the table
        # only where asked for); the returned β's runs are evaluated in full by result()
        light: dict[float, tuple[kernels.CertifiedRun, ...]] = {}
        # per member, every run so far: a run reuses their samples where the β interval of
        # a choice holds its β (kernels.RunStore: the same numbers)
        stores = [kernels.RunStore(t, s0) for t in tables]
    else:
        cands = [
            build_candidates(pt, d.shaft_speed, d.shaft_torque, p.n_candidates) for d in demands
        ]

    def lights(beta: float) -> tuple[kernels.CertifiedRun, ...]:
        assert pk is not None and tables is not None
        if beta not in light:
            light[beta] = tuple(store.run(pk, beta, dt, p.cost, flags) for store in stores)
        return light[beta]

    def runs(beta: float) -> tuple[FixedBetaRun, ...]:
        if beta not in cache and pk is not None:
            assert tables is not None
            cache[beta] = tuple(
                kernel_result(pk, t, r.motor_torque(t), r.soc, dt)
                for t, r in zip(tables, lights(beta), strict=True)
            )
        if beta not in cache:
            near = min(cache, key=lambda b: abs(b - beta)) if cache else None
            cache[beta] = tuple(
                simulate_fixed_beta(
                    pt,
                    c,
                    s0,
                    beta,
                    dt=dt,
                    candidates=c,
                    validate=False,
                    guess=None if near is None else cache[near][i].soc,
                    cost=p.cost,
                )
                for i, c in enumerate(cands)
            )
        return cache[beta]

    def terminal(beta: float) -> list[float]:
        if pk is not None:
            return [float(r.soc[-1]) for r in lights(beta)]
        return [r.terminal_soc for r in runs(beta)]

    def motor_torques(beta: float) -> list[FloatArray]:
        if pk is not None:
            assert tables is not None
            return [r.motor_torque(t) for t, r in zip(tables, lights(beta), strict=True)]
        return [r.motor_torque for r in runs(beta)]

    def soc_t(beta: float) -> float:
        return float(np.mean(terminal(beta)))

    def f(beta: float) -> float:
        return soc_t(beta) - target

    def result(beta: float, reason: str, bracketed: bool, step: BetaStep | None) -> BetaSolve:
        if pk is None:  # the vectorised rounds against the definition (compiled: it is that)
            _check_exact(pt, cands, runs(beta), beta, dt, p.cost)
        ok = abs(f(beta)) <= p.soc_tolerance
        rs = runs(beta)
        return BetaSolve(
            beta,
            soc_t(beta),
            target,
            ok,
            len(cache) if pk is None else len(light),
            "" if ok else reason,
            rs[0],
            bracketed,
            step,
            rs,
        )

    lo, hi = p.beta_bracket
    b_min, b_max = p.beta_limits
    lo, hi = max(lo, b_min), min(hi, b_max)
    f_lo, f_hi = f(lo), f(hi)
    expansions = 0
    while f_lo > 0 or f_hi < 0:  # terminal SoC rises with β: widen toward the target
        at_limit = (f_lo > 0 and lo <= b_min) or (f_hi < 0 and hi >= b_max)
        if expansions >= p.bracket_expansions or at_limit:
            best = lo if f_lo > 0 else hi
            why = "even the lowest" if f_lo > 0 else "even the highest"
            return result(
                best,
                f"{NOTE_NO_BRACKET}: {why} beta in [{lo:.4g}, {hi:.4g}] ends at SoC "
                f"{soc_t(best):.5f} vs target {target:.5f}; beta = {best:.4g}, the end that "
                "came closest",
                False,
                None,
            )
        width = hi - lo
        if f_lo > 0:
            hi, f_hi = lo, f_lo
            lo = max(lo - width, b_min)
            f_lo = f(lo)
        else:
            lo, f_lo = hi, f_hi
            hi = min(hi + width, b_max)
            f_hi = f(hi)
        expansions += 1
    for b, fb in ((lo, f_lo), (hi, f_hi)):
        if abs(fb) <= p.soc_tolerance:
            return result(b, "", True, None)
    # f_lo < 0 < f_hi: false position with a bisection safeguard, keeping the bracket
    halved = True
    for _ in range(p.beta_max_iter):
        if hi - lo <= p.beta_xtol:
            break
        width = hi - lo
        if halved and f_hi != f_lo:
            x = hi - f_hi * (hi - lo) / (f_hi - f_lo)
            x = min(max(x, lo + 0.01 * width), hi - 0.01 * width)
        else:
            x = 0.5 * (lo + hi)
        fx = f(x)
        if abs(fx) <= p.soc_tolerance:
            return result(x, "", True, None)
        if fx < 0:
            lo, f_lo = x, fx
        else:
            hi, f_hi = x, fx
        halved = hi - lo <= 0.5 * width
    flips, first = _flips(motor_torques(lo), motor_torques(hi))
    step = BetaStep(lo, hi, soc_t(lo), soc_t(hi), flips, first)
    best = lo if abs(f_lo) <= abs(f_hi) else hi
    return result(best, step.describe(target), True, step)


def _flips(a: list[FloatArray], b: list[FloatArray]) -> tuple[int, int]:
    """Samples whose choice differs between two runs (summed over members), the first one."""
    count, first = 0, -1
    for ra, rb in zip(a, b, strict=True):
        diff = np.flatnonzero(ra != rb)
        count += int(diff.size)
        if diff.size and (first < 0 or int(diff[0]) < first):
            first = int(diff[0])
    return count, first


def _check_exact(
    pt: PowertrainLike,
    cands: list[Candidates],
    runs: tuple[FixedBetaRun, ...],
    beta: float,
    dt: float,
    cost: str,
) -> None:
    """The returned runs against the full candidate table along their own SoC trajectory (the
    per-sample definition); a disagreement is a bug of the vectorised run, never hidden."""
    for c, r in zip(cands, runs, strict=True):
        full, _ = choose_split(pt, c, r.soc[:-1], beta, dt, cost)
        if not np.array_equal(full, r.motor_torque):
            bad = int(np.flatnonzero(full != r.motor_torque)[0])
            raise RuntimeError(f"fixed-beta run disagrees with the full table at sample {bad}")


def solve_beta_opt(
    pt: PowertrainLike,
    demand: ShaftDemand,
    soc0: float,
    params: EcmsParams | None = None,
    dt: float = 1.0,
) -> BetaSolve:
    """The paper's conventional ECMS: the charge-sustaining β on the full, known cycle."""
    return solve_beta(pt, demand, soc0, None, params, dt)


@dataclass(frozen=True)
class BetaUpdate:
    """One predictive update (eq. 25)."""

    beta: float  # the β applied from now on (predictive-paper), or β̂ (feedback strategies)
    beta_hat: float  # charge-sustaining β on the prediction (nan if none)
    solved: bool  # β̂ was found within tolerance
    used_prediction: bool  # β derived from this prediction (else previous kept)
    reason: str  # what went wrong / which fallback was taken ("" if all fine)


# The phrases of a β update's reason (``BetaUpdate.reason``, the ecms node's ``update_note``),
# written by this module and by ``OnboardEms.plan``, read back by :func:`update_outcome`.
NOTE_NO_BRACKET = "no bracket"
NOTE_INEXACT = "solve inexact"
NOTE_WINDOW_BINDS = "the SoC window binds at any beta"
NOTE_INVALID_NO_FIT = "no beta in the limits fits an invalid prediction"
NOTE_SOLVE_FAILED = "solve failed"
NOTE_INVALID_KEPT = "prediction not valid: previous beta kept"
NOTE_INVALID_USED = "prediction not valid: used anyway"
NOTE_CLIPPED = "eq. 25 gave"
NOTE_PLAN = "look-ahead plan on"
NOTE_PLAN_INVALID = "(the prediction was flagged invalid; planned on it all the same)"
NOTE_NO_COSTATE = "no finite costate: previous beta_hat kept"
# an update of a strategy on the prediction before prior + observed samples fill a window
NOTE_NO_HISTORY = "not enough history: previous beta_hat kept"

SOLVED = "solved"
UNRECOGNISED = "unrecognised note"
WINDOW_BINDS_KEPT = "no bracket: the SoC window binds, previous beta_hat kept"
INVALID_NO_FIT_KEPT = "no bracket: invalid prediction, previous beta_hat kept"
# What an update's reason says happened, the most decisive first (a reason holds several notes:
# an invalid prediction used, then its solve's miss, then what was kept): (outcome, phrase).
UPDATE_OUTCOMES = (
    ("not enough history: previous beta_hat kept", NOTE_NO_HISTORY),
    ("solve failed: previous beta_hat kept", NOTE_SOLVE_FAILED),
    ("invalid prediction: previous beta kept", NOTE_INVALID_KEPT),
    (WINDOW_BINDS_KEPT, NOTE_WINDOW_BINDS),
    (INVALID_NO_FIT_KEPT, NOTE_INVALID_NO_FIT),
    ("look-ahead plan: no finite costate, previous beta_hat kept", NOTE_NO_COSTATE),
    ("no bracket: the limit that came closest", NOTE_NO_BRACKET),
    ("solve inexact: the bracket closed on a step", NOTE_INEXACT),
    ("look-ahead plan on a prediction flagged invalid", NOTE_PLAN_INVALID),
    ("look-ahead plan", NOTE_PLAN),
    ("solved on a prediction flagged invalid", NOTE_INVALID_USED),
)


def update_outcome(reason: str) -> str:
    """The outcome of a β update from its reason (``BetaUpdate.reason``; "ok" or "" when
    solved): one of :data:`UPDATE_OUTCOMES`, :data:`SOLVED`, or :data:`UNRECOGNISED` for a
    reason none of the phrases above wrote. Eq. 25's clip is no outcome of its own (it follows
    any of them): ``"clipped" in reason`` says it."""
    rest = [n for n in reason.split("; ") if n and n != "ok" and not n.startswith(NOTE_CLIPPED)]
    if not rest:
        return SOLVED
    text = "; ".join(rest)
    return next((out for out, phrase in UPDATE_OUTCOMES if phrase in text), UNRECOGNISED)


def beta_hat_target(soc_now: float, soc_initial: float, target: str) -> float:
    """End-of-horizon SoC the β̂ solve aims at: the SoC now ("current") or x_1 ("initial")."""
    if target not in ("current", "initial"):
        raise ValueError(f"target: must be 'current' or 'initial', got {target!r}")
    return float(soc_now) if target == "current" else float(soc_initial)


def beta_from_demands(
    pt: PowertrainLike,
    demands: Sequence[ShaftDemand],
    dt: float,
    soc_now: float,
    soc_initial: float,
    gamma: float,
    previous_beta_hat: float,
    *,
    params: EcmsParams | None = None,
    target: str = "current",
    notes: Sequence[str] = (),
    tables: Sequence[kernels.StaticTable] | None = None,
    valid: bool = True,
) -> BetaUpdate:
    """β̂ on ``demands`` (one prediction, an ensemble, or the true future) from ``soc_now``,
    then β = β̂ + γ (x_1 − x_k) (eq. 25) clipped to ``ecms.beta_limits``.

    Without a bracket β̂ is the limit that came closest (it pulls the SoC toward the target) —
    unless the window binds (:func:`window_binds`) or the demands are a prediction the
    predictor reported as not valid (``valid=False``): then the previous β̂ is kept. A limit
    is no estimate of the equivalence factor when no β in the limits sustains the charge on a
    cycle that the history check itself rejected (e.g. a chain held for the whole horizon in a
    standstill state on a slope: the auxiliary load drains the pack whatever β). If the solve
    cannot run at all (bad demand) the previous β̂ is kept and the reason says so (the γ term
    and any feedback still pull toward the target). ``tables``: the demands' static tables if
    the caller has them (``solve_beta_ensemble``).
    """
    p = params or load_ecms_params().ecms
    x_k = scalar("soc_now", soc_now)
    goal = beta_hat_target(x_k, scalar("soc_initial", soc_initial), target)
    out = list(notes)
    try:
        sol = solve_beta_ensemble(pt, demands, x_k, goal, p, dt, tables)
    except ValueError as exc:
        return _kept(p, soc_now, soc_initial, gamma, previous_beta_hat, notes, exc)
    if not sol.converged:
        out.append(sol.reason if not sol.bracketed else f"{NOTE_INEXACT}: {sol.reason}")
    if not sol.bracketed and window_binds(sol, soc_window(pt)):
        prev = scalar("previous_beta_hat", previous_beta_hat)
        out.append(f"{NOTE_WINDOW_BINDS}: previous beta_hat {prev:.4f} kept")
        return _eq25(p, prev, False, False, soc_now, soc_initial, gamma, out)
    if not sol.bracketed and not valid:
        prev = scalar("previous_beta_hat", previous_beta_hat)
        out.append(f"{NOTE_INVALID_NO_FIT}: previous beta_hat {prev:.4f} kept")
        return _eq25(p, prev, False, False, soc_now, soc_initial, gamma, out)
    return _eq25(p, sol.beta, sol.converged, True, soc_now, soc_initial, gamma, out)


def window_binds(sol: BetaSolve, window: tuple[float, float]) -> bool:
    """True when every run of ``sol`` (at the limit that came closest to the target) comes
    within one of its own largest per-sample SoC steps of the window bound on the side of its
    miss (``soc_min`` when it ends below the target, ``soc_max`` above): the window, not β,
    decides where the horizon ends."""
    below = sol.terminal_soc < sol.target_soc
    for run in sol.runs or (sol.run,):
        soc = np.asarray(run.soc, dtype=np.float64)
        if soc.size < 2:
            return False
        step = float(np.max(np.abs(np.diff(soc))))
        gap = float(np.min(soc)) - window[0] if below else window[1] - float(np.max(soc))
        if not gap <= step:
            return False
    return True


def _eq25(
    p: EcmsParams,
    beta_hat: float,
    solved: bool,
    used: bool,
    soc_now: float,
    soc_initial: float,
    gamma: float,
    notes: list[str],
) -> BetaUpdate:
    beta = beta_hat + float(gamma) * (float(soc_initial) - float(soc_now))
    lo, hi = p.beta_limits
    if not lo <= beta <= hi:
        notes.append(f"{NOTE_CLIPPED} {beta:.4f}: clipped to [{lo:g}, {hi:g}]")
        beta = min(max(beta, lo), hi)
    return BetaUpdate(beta, beta_hat, solved, used, "; ".join(notes))


def _kept(
    params: EcmsParams | None,
    soc_now: float,
    soc_initial: float,
    gamma: float,
    previous_beta_hat: float,
    notes: Sequence[str],
    exc: Exception,
) -> BetaUpdate:
    """The update when the solve cannot run: the previous β̂, the reason."""
    p = params or load_ecms_params().ecms
    prev = scalar("previous_beta_hat", previous_beta_hat)
    out = [*notes, f"{NOTE_SOLVE_FAILED}: {exc}; previous beta_hat {prev:.4f} kept"]
    return _eq25(p, prev, False, False, soc_now, soc_initial, gamma, out)


def beta_from_prediction(
    pt: PowertrainLike,
    predicted: DriveCycle,
    soc_now: float,
    soc_initial: float,
    gamma: float,
    previous_beta: float,
    *,
    valid: bool = True,
    invalid_policy: str = "use",
    params: EcmsParams | None = None,
    target: str = "current",
) -> BetaUpdate:
    """β̂ on the predicted DriveCycle from ``soc_now``, then β = β̂ + γ (x_1 − x_k) (eq. 25).

    ``target="current"`` (docs/design_decisions.md): β̂ makes the prediction end at
    ``soc_now`` (charge sustaining over the horizon). ``target="initial"``: β̂ brings the SoC back to
    ``soc_initial`` by the end of the horizon. An invalid prediction is used anyway
    (``invalid_policy="use"``; its solve's limit is not, see :func:`beta_from_demands`) or the
    previous β is kept (``"keep"``, the reason says so).
    """
    beta_hat_target(0.0, 0.0, target)  # reject a bad target before anything else
    if invalid_policy not in ("use", "keep"):
        raise ValueError(f"invalid_policy: must be 'use' or 'keep', got {invalid_policy!r}")
    prev = scalar("previous_beta", previous_beta)
    if not valid and invalid_policy == "keep":
        return BetaUpdate(prev, float("nan"), False, False, NOTE_INVALID_KEPT)
    notes = [] if valid else [NOTE_INVALID_USED]
    try:
        demand = pt.demand(predicted.speed, predicted.accel, predicted.slope)
    except ValueError as exc:
        return _kept(params, soc_now, soc_initial, gamma, prev, notes, exc)
    return beta_from_demands(
        pt,
        [demand],
        predicted.dt,
        soc_now,
        soc_initial,
        gamma,
        prev,
        params=params,
        target=target,
        notes=notes,
        valid=valid,
    )
