"""Any-cycle evaluation: every named strategy on every cycle, against β_opt and DP.

:func:`evaluate_case` runs one (observed) cycle:

* the references, always: ``ecms-opt`` (β_opt solved on the whole known cycle) and ``dp``;
* every requested strategy of the registry (``core.strategies``), once per horizon H if it
  follows the onboard schedule (``uses_horizon``), else once;
* a strategy is *stochastic* when its run calls the Markov predictor (the run is given a
  counting wrapper of ``CyclePredictor``; nothing about the strategy is assumed). A stochastic
  strategy runs over K seeds: seed k sets the predictor's base seed to
  ``predictive.base_seed + k·SEED_STRIDE`` (update j then predicts with that + j; the stride
  keeps the seeds of different k apart), so the same inputs and K give the same table.
  A deterministic strategy runs once.

Metrics per run (:func:`run_row`): terminal SoC, raw and SoC-corrected fuel in L/100 km
(``report.corrected_fuel_kg`` with ``report.fuel_kg_per_soc`` at the cycle's β_opt), the gaps
of the corrected fuel to β_opt and to DP, the shortfall samples, and for a run whose log has a
β̂ per update the β̂ error against the oracle (:func:`beta_hat_errors`): the oracle β̂ of an
update is the charge-sustaining β (``ems.solve_beta``, end SoC = the run's SoC at the update) on
the TRUE next H s of the cycle (truncated at the cycle's end), with the run's own powertrain.
Every update with at least 2 samples ahead is listed; the mean and max of |error| count only
the *comparable* ones: a full H ahead, an oracle that brackets (at the SoC floor or ceiling
no β may hold the SoC over the true future: the oracle is then only the nearest β limit) and
a unique one (β·(1 ± 5 %) misses the target; at an SoC limit a whole range of β holds the SoC
there, and the error against one point of that range means nothing).

One run at a time (what a sweep cell runs, ``core.sweep``): :func:`reference_run`,
:func:`strategy_run` (one seed index), :func:`check_case`; a run's row is built from its
scalars (:class:`RunFigures`) and those of the references (:func:`figure_columns`), so the rows
of ``evaluate`` and of a sweep are one computation.

History at the start (docs/design_decisions.md): before 2H s have been driven the predictor's
window is filled from the prior, the tail of the database cycle (``scenario.prior_history``);
:func:`history_fill` says how many seconds of each update's window are prior and observed. A
strategy that reads no history (``OnboardStrategy.reads_history`` False) never waits for it.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hev_ecms_ros.core.cycle_predictor import CyclePredictor, Prediction
from hev_ecms_ros.core.cycles import DriveCycle, RoutePreview
from hev_ecms_ros.core.ems.beta import solve_beta
from hev_ecms_ros.core.ems.ecms import simulate_fixed_beta
from hev_ecms_ros.core.ems.params import EnergyManagementParams, load_ecms_params
from hev_ecms_ros.core.powertrain import Powertrain
from hev_ecms_ros.core.report import fuel_kg_per_soc, label, row_label
from hev_ecms_ros.core.scenario import prior_history
from hev_ecms_ros.core.scenario.run import ScenarioResult, litres_per_100km, run_scenario
from hev_ecms_ros.core.strategies import PredictorLike, get_strategy
from hev_ecms_ros.core.types import FloatArray

REFERENCES = ("ecms-opt", "dp")
# The oracle is unique when β·(1 ± ORACLE_PROBE) no longer ends at the target SoC; at an SoC
# limit a whole range of β holds the SoC there and the oracle is any point of that range.
ORACLE_PROBE = 0.05
SEED_STRIDE = 10_000  # base-seed shift per seed index; more updates per run are rejected


@dataclass(frozen=True)
class EvalCycle:
    """One cycle to evaluate: its label, where it came from and the observed cycle."""

    label: str  # e.g. scenario1, wltc3b@closed3, my_trip
    source: str  # e.g. "scenario 1", "standard wltc3b", "csv trips/my_trip.csv"
    road: str  # flat, closed, or "file" (the file's own altitude; flat if it has none)
    cycle: DriveCycle  # as the onboard history observes it (cycles.observed)
    # the route preview of the lookahead strategies (None: the cycle's own road)
    preview: RoutePreview | None = None
    # a GNSS bag's: what the history node counts on /diagnostics for it (the graph's repairs)
    history_counters: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class UpdateError:
    """The β̂ of one update against the oracle β̂ on the true next H s."""

    time_s: float
    soc: float
    beta_hat: float
    oracle_beta_hat: float
    oracle_converged: bool  # the oracle's end SoC is within ecms.soc_tolerance of its start
    oracle_reason: str  # why not ("" when converged): a step of SoC(β), or no bracket
    oracle_unique: bool  # β·(1 ± ORACLE_PROBE) misses the target: the root is not a flat range
    oracle_samples: int  # samples of the true future the oracle saw (H/dt, less at the end)
    horizon_samples: int  # H/dt
    prior_s: float  # seconds of the update's history window taken from the prior
    observed_s: float  # seconds of it observed on this cycle

    @property
    def full_horizon(self) -> bool:
        """The cycle still had the whole H s ahead of this update."""
        return self.oracle_samples == self.horizon_samples

    @property
    def bracketed(self) -> bool:
        """Some β in the limits is charge sustaining on the true future (else the oracle is only
        the nearest limit, e.g. at the SoC floor, where no β can hold the SoC)."""
        return not self.oracle_reason.startswith("no bracket")

    @property
    def comparable(self) -> bool:
        """Counted in the mean and max of |error|: a full horizon, a bracketed and unique
        oracle."""
        return self.full_horizon and self.bracketed and self.oracle_unique

    @property
    def error(self) -> float:
        return self.beta_hat - self.oracle_beta_hat

    @property
    def error_pct(self) -> float:
        return 100.0 * self.error / self.oracle_beta_hat


@dataclass(frozen=True)
class Run:
    """One run of one strategy on one cycle."""

    case: EvalCycle
    result: ScenarioResult
    stochastic: bool
    seed_index: int | None  # None: deterministic (run once)
    base_seed: int | None  # the predictor's base seed of the run (stochastic runs)
    updates: list[UpdateError] = field(default_factory=list)
    reference: bool = False  # run as a reference (ecms-opt, dp)


@dataclass(frozen=True)
class CaseResult:
    case: EvalCycle
    runs: list[Run]
    kg_per_soc: float  # the SoC correction of this cycle (report.fuel_kg_per_soc at β_opt)

    def reference(self, name: str) -> ScenarioResult:
        return next(r.result for r in self.runs if r.reference and r.result.strategy == name)


class CountingPredictor:
    """A predictor that counts its calls (how a stochastic strategy is recognised)."""

    def __init__(self, inner: PredictorLike) -> None:
        self.inner = inner
        self.calls = 0

    def predict(self, history: DriveCycle, horizon_s: float, seed: int, /) -> Prediction:
        self.calls += 1
        return self.inner.predict(history, horizon_s, seed)


def history_fill(
    update_sample: int, horizon_s: float, dt: float, params: EnergyManagementParams
) -> tuple[float, float]:
    """(prior s, observed s) of the history window of the update at sample ``update_sample``.

    The window is the last history_factor·H s before the update; what the cycle has not yet
    provided comes from the prior (``scenario.prior_history``; 0 s if the prior is "none" or
    too short, in which case the update keeps the previous β, as the run log says).
    """
    window = round(params.predictive.history_factor * horizon_s / dt)
    observed = min(update_sample, window)
    prior = prior_history(horizon_s, params)
    available = 0 if prior is None else prior.n_samples
    return min(window - observed, available) * dt, observed * dt


@dataclass(frozen=True)
class _Shaft:
    shaft_speed: FloatArray
    shaft_torque: FloatArray


def beta_hat_errors(
    pt: Powertrain,
    cycle: DriveCycle,
    result: ScenarioResult,
    params: EnergyManagementParams,
) -> list[UpdateError]:
    """The oracle β̂ of every update of ``result`` whose log has a finite β̂ (module docstring)."""
    if result.horizon_s is None:
        return []
    demand = pt.demand(cycle.speed, cycle.accel, cycle.slope)
    steps = round(result.horizon_s / cycle.dt)
    out = []
    for e in result.beta_log:
        if not math.isfinite(e.beta_hat):
            continue
        k0 = round((e.time - float(cycle.time[0])) / cycle.dt)
        k1 = min(k0 + steps, cycle.n_samples)
        if k1 - k0 < 2:
            continue  # no future left to be charge sustaining over
        shaft = _Shaft(
            np.asarray(demand.shaft_speed[k0:k1], dtype=np.float64),
            np.asarray(demand.shaft_torque[k0:k1], dtype=np.float64),
        )
        sol = solve_beta(pt, shaft, e.soc, None, params.ecms, cycle.dt)
        tol = params.ecms.soc_tolerance
        unique = not all(
            abs(
                simulate_fixed_beta(
                    pt,
                    shaft,
                    e.soc,
                    sol.beta * f,
                    params.ecms.n_candidates,
                    cycle.dt,
                    cost=params.ecms.cost,
                ).terminal_soc
                - e.soc
            )
            <= tol
            for f in (1.0 - ORACLE_PROBE, 1.0 + ORACLE_PROBE)
        )
        prior_s, observed_s = history_fill(k0, result.horizon_s, cycle.dt, params)
        out.append(
            UpdateError(
                e.time,
                e.soc,
                e.beta_hat,
                sol.beta,
                sol.converged,
                sol.reason,
                unique,
                k1 - k0,
                steps,
                prior_s,
                observed_s,
            )
        )
    return out


def _seeded(params: EnergyManagementParams, k: int) -> EnergyManagementParams:
    base = params.predictive.base_seed + k * SEED_STRIDE
    return replace(params, predictive=replace(params.predictive, base_seed=base))


def check_case(case: EvalCycle, horizons: Sequence[float]) -> None:
    """ValueError when ``case`` cannot be evaluated: 0 m travelled, too many updates per seed."""
    c = case.cycle
    if not c.distance > 0:
        raise ValueError(f"{case.label}: the cycle travels 0 m; fuel per 100 km is undefined")
    for horizon in horizons:
        if round(c.duration / horizon) + 1 >= SEED_STRIDE:
            raise ValueError(
                f"horizon {horizon:g} s: more than {SEED_STRIDE} updates on {case.label}"
            )


def reference_run(
    case: EvalCycle, name: str, pt: Powertrain, params: EnergyManagementParams
) -> Run:
    """The run of the reference ``name`` (one of :data:`REFERENCES`) on ``case``."""
    if name not in REFERENCES:
        raise ValueError(f"reference: must be one of {', '.join(REFERENCES)}, got {name!r}")
    return Run(case, run_scenario(case.cycle, pt, name, params=params), False, None, None, [], True)


def reference_kg_per_soc(beta_opt_run: Run, pt: Powertrain) -> float:
    """The SoC correction of a cycle (``report.fuel_kg_per_soc``) from its ``ecms-opt`` run."""
    r = beta_opt_run.result
    return fuel_kg_per_soc(pt, r.soc_initial, r.beta_log[0].beta)


def strategy_run(
    case: EvalCycle,
    name: str,
    horizon_s: float | None,
    seed_index: int,
    pt: Powertrain,
    params: EnergyManagementParams,
    predictor: PredictorLike,
) -> Run:
    """One run of the strategy ``name`` with seed index ``seed_index`` (module docstring).

    ``horizon_s`` is used by strategies that follow the onboard schedule (None: 900 s).
    The run is stochastic when it called ``predictor``; then ``seed_index`` and the predictor
    base seed are part of the run, else both are None.
    """
    counting = CountingPredictor(predictor)
    pk = _seeded(params, seed_index)
    h = horizon_s or 900.0
    r = run_scenario(
        case.cycle, pt, name, horizon_s=h, params=pk, predictor=counting, preview=case.preview
    )
    stochastic = counting.calls > 0
    return Run(
        case,
        r,
        stochastic,
        seed_index if stochastic else None,
        pk.predictive.base_seed if stochastic else None,
        beta_hat_errors(pt, case.cycle, r, pk),
    )


def evaluate_case(
    case: EvalCycle,
    strategies: Sequence[str],
    horizons: Sequence[float],
    seeds: int,
    pt: Powertrain,
    params: EnergyManagementParams | None = None,
    predictor: PredictorLike | None = None,
    progress: Callable[[str], None] | None = None,
) -> CaseResult:
    """Every strategy on ``case`` (module docstring); the references run first."""
    p = params or load_ecms_params()
    if seeds < 1:
        raise ValueError(f"seeds: must be >= 1, got {seeds}")
    for name in strategies:
        get_strategy(name)  # unknown names fail before anything runs
    check_case(case, horizons)
    inner = predictor or CyclePredictor()
    note = progress or (lambda _msg: None)
    runs: list[Run] = []
    for name in REFERENCES:
        note(f"{case.label}: {name} (reference)")
        runs.append(reference_run(case, name, pt, p))
    kg = reference_kg_per_soc(runs[0], pt)
    for name in strategies:
        strat = get_strategy(name)
        if name in REFERENCES:
            continue  # the reference run is the run of this strategy
        for h in list(horizons) if strat.uses_horizon else [None]:
            k = 0
            while True:
                note(f"{case.label}: {name}" + (f" H={h:g}" if h else "") + f" seed {k}")
                run = strategy_run(case, name, h, k, pt, p, inner)
                runs.append(run)
                k += 1
                if not run.stochastic or k >= seeds:
                    break
    return CaseResult(case, runs, kg)


# --- rows ---------------------------------------------------------------------------------
def _r(x: float, nd: int) -> float:
    return round(float(x), nd) if math.isfinite(x) else float("nan")


def run_label(run: Run) -> str:
    return label(run.result)


@dataclass(frozen=True)
class RunFigures:
    """The scalars of one run that its table row is made of (what a sweep cell sends back).

    The SoC correction and L/100 km follow ``report.corrected_fuel_kg`` and
    ``ScenarioResult.fuel_l_per_100km`` (a test holds them equal).
    """

    strategy: str
    horizon_s: float | None
    stochastic: bool
    seed_index: int | None
    base_seed: int | None
    reference: bool
    soc_initial: float
    terminal_soc: float
    fuel_kg: float
    fuel_density: float  # kg/m³
    distance_m: float
    shortfall_samples: int
    updates: int  # entries of the β log
    beta_hat_updates: int  # updates with a β̂ checked against the oracle
    comparable_errors_pct: tuple[float, ...]  # |β̂ − oracle| in % of the comparable updates
    compute_time_s: float

    @classmethod
    def of(cls, run: Run) -> RunFigures:
        r = run.result
        return cls(
            strategy=r.strategy,
            horizon_s=r.horizon_s,
            stochastic=run.stochastic,
            seed_index=run.seed_index,
            base_seed=run.base_seed,
            reference=run.reference,
            soc_initial=r.soc_initial,
            terminal_soc=r.terminal_soc,
            fuel_kg=r.fuel_kg,
            fuel_density=r.fuel_density,
            distance_m=r.distance_m,
            shortfall_samples=r.shortfall_count,
            updates=len(r.beta_log),
            beta_hat_updates=len(run.updates),
            comparable_errors_pct=tuple(abs(u.error_pct) for u in run.updates if u.comparable),
            compute_time_s=r.compute_time_s,
        )

    def corrected_fuel_kg(self, kg_per_soc: float) -> float:
        """Fuel brought to the initial SoC (``report.corrected_fuel_kg``)."""
        return self.fuel_kg - (self.terminal_soc - self.soc_initial) * kg_per_soc

    def l_per_100km(self, fuel_kg: float) -> float:
        """``fuel_kg`` over this run's distance in L/100 km."""
        return litres_per_100km(fuel_kg, self.fuel_density, self.distance_m)


def case_columns(case: EvalCycle) -> dict[str, Any]:
    """The input columns of a cycle: label, source, road, samples, duration, distance, dt."""
    c = case.cycle
    return {
        "cycle": case.label,
        "source": case.source,
        "road": case.road,
        "samples": c.n_samples,
        "duration_s": c.duration,
        "distance_km": _r(c.distance / 1e3, 4),
        "dt_s": c.dt,
    }


def _uses_preview(name: str) -> bool | str:
    """The strategy plans over a route preview (``Strategy.uses_preview``); "" for no name."""
    return get_strategy(name).uses_preview if name else ""


def figure_columns(
    f: RunFigures,
    opt: RunFigures | None,
    dp: RunFigures | None,
    kg_per_soc: float | None,
) -> dict[str, Any]:
    """The run's columns from ``strategy`` on; a reference that is missing (None, e.g. a failed
    sweep cell) leaves the columns that need it empty."""
    corr = f.corrected_fuel_kg(kg_per_soc) if kg_per_soc is not None else None

    def gap(ref: RunFigures | None) -> float | str:
        if corr is None or ref is None or kg_per_soc is None:
            return ""
        return _r(100 * (corr / ref.corrected_fuel_kg(kg_per_soc) - 1), 3)

    def raw_gap(ref: RunFigures | None) -> float | str:
        return "" if ref is None else _r(100.0 * (f.fuel_kg / ref.fuel_kg - 1.0), 3)

    errs = f.comparable_errors_pct
    return {
        "strategy": f.strategy,
        "horizon_s": f.horizon_s if f.horizon_s is not None else "",
        "stochastic": f.stochastic,
        "seed_index": f.seed_index if f.seed_index is not None else "",
        "predictor_base_seed": f.base_seed if f.base_seed is not None else "",
        "reference": f.reference,
        "uses_preview": _uses_preview(f.strategy),
        "terminal_soc_pct": _r(100 * f.terminal_soc, 4),
        "fuel_l_per_100km": _r(f.l_per_100km(f.fuel_kg), 4),
        "soc_corrected_l_per_100km": "" if corr is None else _r(f.l_per_100km(corr), 4),
        "gap_to_beta_opt_pct": gap(opt),
        "gap_to_dp_pct": gap(dp),
        "raw_gap_to_beta_opt_pct": raw_gap(opt),
        "raw_gap_to_dp_pct": raw_gap(dp),
        "shortfall_samples": f.shortfall_samples,
        "updates": f.updates,
        "beta_hat_updates": f.beta_hat_updates,
        "beta_hat_comparable_updates": len(errs),
        "beta_hat_abs_err_mean_pct": _r(statistics.fmean(errs), 3) if errs else "",
        "beta_hat_abs_err_max_pct": _r(max(errs), 3) if errs else "",
        "fuel_kg_per_soc": "" if kg_per_soc is None else _r(kg_per_soc, 6),
        "compute_time_s": _r(f.compute_time_s, 3),
    }


def run_row(cr: CaseResult, run: Run) -> dict[str, Any]:
    """One row: every input column and metric of ``run`` on ``cr``'s cycle."""
    opt, dp = (
        RunFigures.of(next(r for r in cr.runs if r.reference and r.result.strategy == n))
        for n in REFERENCES
    )
    return {**case_columns(cr.case), **figure_columns(RunFigures.of(run), opt, dp, cr.kg_per_soc)}


def update_rows(cr: CaseResult) -> list[dict[str, Any]]:
    """One row per β̂ update of every run of ``cr``."""
    rows = []
    for run in cr.runs:
        for i, u in enumerate(run.updates):
            rows.append(
                {
                    "cycle": cr.case.label,
                    "strategy": run_label(run),
                    "seed_index": run.seed_index if run.seed_index is not None else "",
                    "update": i,
                    "time_s": u.time_s,
                    "soc_pct": _r(100 * u.soc, 4),
                    "history_prior_s": u.prior_s,
                    "history_observed_s": u.observed_s,
                    "beta_hat": _r(u.beta_hat, 5),
                    "oracle_beta_hat": _r(u.oracle_beta_hat, 5),
                    "oracle_samples": u.oracle_samples,
                    "oracle_full_horizon": u.full_horizon,
                    "oracle_bracketed": u.bracketed,
                    "oracle_unique": u.oracle_unique,
                    "oracle_converged": u.oracle_converged,
                    "counted": u.comparable,
                    "error": _r(u.error, 5),
                    "error_pct": _r(u.error_pct, 3),
                    "oracle_reason": u.oracle_reason,
                }
            )
    return rows


SPREAD_METRICS = (
    "terminal_soc_pct",
    "soc_corrected_l_per_100km",
    "gap_to_beta_opt_pct",
    "gap_to_dp_pct",
    "beta_hat_abs_err_mean_pct",
    "beta_hat_abs_err_max_pct",
)


def summary_rows(rows: Sequence[dict[str, Any]], by: Sequence[str] = ()) -> list[dict[str, Any]]:
    """Per cycle × ``by`` columns × strategy × horizon: runs and, per metric, mean (std, min,
    max over seeds)."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        key = (r["cycle"], *(r[b] for b in by), r["strategy"], r["horizon_s"])
        groups.setdefault(key, []).append(r)
    out = []
    for rs in groups.values():
        row: dict[str, Any] = {"cycle": rs[0]["cycle"], **{b: rs[0][b] for b in by}}
        row |= {"strategy": row_label(rs[0]), "runs": len(rs)}
        for m in SPREAD_METRICS:
            xs = [float(r[m]) for r in rs if r[m] != ""]
            if not xs:
                row[m] = "–"
            elif len(xs) == 1:
                row[m] = f"{xs[0]:.3f}"
            else:
                sd = statistics.stdev(xs)
                row[m] = f"{statistics.fmean(xs):.3f} (±{sd:.3f}, {min(xs):.3f}…{max(xs):.3f})"
        row["shortfall_samples"] = max(int(r["shortfall_samples"]) for r in rs)
        out.append(row)
    return out
