"""Strategy measurements behind docs/design_decisions.md (issue 9): flat scenarios, every
strategy, the cost, the gains and the β̂ error. Slow (minutes to an hour): not part of
``python -m benchmarks``; run one part at a time, e.g.

    python -m benchmarks.strategy_study baselines
    python -m benchmarks.strategy_study kinetic
    python -m benchmarks.strategy_study tune --kp 0 5 10 20 40 80 --eta 0 0.5
    python -m benchmarks.strategy_study seeds --strategies predictive aecms --seeds 10
    python -m benchmarks.strategy_study ensemble --sizes 1 2 4 8 16

Fuel is SoC-corrected as ``core.report`` does (the deviation of SoC_T from 70 % priced at that
scenario's β_opt with V_oc(70 %)·Q); gaps are of the corrected fuel. "Seeds" are predictor base
seeds (``predictive.base_seed`` = 1000·i, i = 1..K; update j of a run uses base + j).
Every row is also appended as JSON to ``--out`` (default: none).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from typing import Any

import numpy as np


def _flat(number: int) -> Any:
    from hev_ecms_ros.core.cycles import observed
    from hev_ecms_ros.core.scenario import scenario_cycle

    return observed(scenario_cycle(number, road="flat"))


class Bench:
    """β_opt, DP and the SoC correction of one flat scenario under one parameter set."""

    def __init__(self, number: int, params: Any) -> None:
        from hev_ecms_ros.core import report
        from hev_ecms_ros.core.powertrain import Powertrain
        from hev_ecms_ros.core.scenario.run import run_scenario

        self.number, self.params = number, params
        self.pt = Powertrain()
        self.cycle = _flat(number)
        self.opt = run_scenario(self.cycle, self.pt, "ecms-opt", params=params)
        self.dp = run_scenario(self.cycle, self.pt, "dp", params=params)
        self.kg_per_soc = report.fuel_kg_per_soc(self.pt, 0.70, self.opt.beta_log[0].beta)

    def corrected(self, r: Any) -> float:
        from hev_ecms_ros.core import report

        return float(report.corrected_fuel_kg(r, self.kg_per_soc))

    def row(self, r: Any, **extra: Any) -> dict[str, Any]:
        c = self.corrected(r)
        err = [e.beta_hat_error for e in r.beta_log if np.isfinite(e.beta_hat_error)]
        km = r.distance_m / 1e3
        return {
            "scenario": self.number,
            "strategy": r.strategy,
            "horizon_s": r.horizon_s,
            **extra,
            "soc_t_pct": 100 * r.terminal_soc,
            "abs_dsoc_pp": abs(100 * (r.terminal_soc - 0.70)),
            "fuel_l_100km": r.fuel_l_per_100km,
            "corr_l_100km": c / r.fuel_density * 1e3 / km * 100.0,
            "gap_opt_pct": 100 * (c / self.corrected(self.opt) - 1),
            "gap_dp_pct": 100 * (c / self.corrected(self.dp) - 1),
            "beta_hat_abs_err_pct": 100 * float(np.mean(np.abs(err))) if err else float("nan"),
            "shortfall": r.shortfall_count,
            "compute_s": r.compute_time_s,
        }


def _emit(rows: list[dict[str, Any]], out: str | None) -> None:
    if not rows:
        return
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        cells = [f"{v:.3f}" if isinstance(v, float) else str(v) for v in r.values()]
        print("| " + " | ".join(cells) + " |")
    sys.stdout.flush()
    if out:
        with open(out, "a", encoding="utf-8") as fh:
            for r in rows:
                fh.write(json.dumps(r) + "\n")


def baselines(args: argparse.Namespace) -> None:
    """β_opt (both costs) against DP, convergence, SoC_T sensitivity per 1 % of β."""
    from hev_ecms_ros.core.ems import load_ecms_params, simulate_fixed_beta

    rows = []
    for number in args.scenarios:
        for cost in ("electrochemical", "terminal"):
            p = load_ecms_params()
            p = replace(p, ecms=replace(p.ecms, cost=cost))
            t0 = time.perf_counter()
            b = Bench(number, p)
            beta = b.opt.beta_log[0].beta
            d = b.pt.demand(b.cycle.speed, b.cycle.accel, b.cycle.slope)

            def end(
                f: float, b: Bench = b, beta: float = beta, d: Any = d, cost: str = cost
            ) -> float:
                return simulate_fixed_beta(b.pt, d, 0.70, beta * f, cost=cost).terminal_soc

            s05 = 100 * (end(1.005) - end(0.995)) / 1.0
            s1 = 100 * (end(1.01) - end(0.99)) / 2.0
            row = b.row(b.opt, cost=cost)
            row.update(
                beta_opt=beta,
                converged=b.opt.beta_log[0].reason == "",
                pp_per_pct_beta_05=s05,
                pp_per_pct_beta_1=s1,
                dp_l_100km=b.dp.fuel_l_per_100km,
                dp_soc_t_pct=100 * b.dp.terminal_soc,
                wall_s=time.perf_counter() - t0,
            )
            rows.append(row)
            print(f"scenario {number} {cost}: {b.opt.beta_log[0].reason or 'converged'}")
    _emit(rows, args.out)


def kinetic(args: argparse.Namespace) -> None:
    """η measured: chemical energy back in the battery during decelerations over the kinetic
    energy the vehicle lost in them, with β_opt on the database cycle (the prior) and the
    flat scenarios."""
    from hev_ecms_ros.core.cycles import observed
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario import database_cycle
    from hev_ecms_ros.core.scenario.run import run_scenario

    pt = Powertrain()
    m = pt.params.body.mass
    rows = []
    cycles = [("database", observed(database_cycle()))] + [
        (f"scenario {n} flat", _flat(n)) for n in args.scenarios
    ]
    for name, c in cycles:
        r = run_scenario(c, pt, "ecms-opt")
        chem = np.asarray(r.raw.chemical_power) if r.raw is not None else np.zeros(0)
        v = c.speed
        dek = np.diff(0.5 * m * v**2, prepend=0.5 * m * v[0] ** 2)  # ΔE_kin into sample k
        dec = dek < 0
        back = -np.sum(np.minimum(chem[dec], 0.0)) * c.dt  # J charged while decelerating
        lost = -np.sum(dek[dec])
        rows.append({"cycle": name, "kinetic_lost_mj": lost / 1e6, "charged_mj": back / 1e6,
                     "eta": back / lost})  # fmt: skip
    _emit(rows, args.out)


def _params(kp: float | None = None, eta: float | None = None, base_seed: int | None = None) -> Any:
    from hev_ecms_ros.core.ems import load_ecms_params

    p = load_ecms_params()
    fb = p.feedback
    if kp is not None:
        fb = replace(fb, kp=kp)
    if eta is not None:
        fb = replace(fb, kinetic_recovery=eta)
    pp = p.predictive if base_seed is None else replace(p.predictive, base_seed=base_seed)
    return replace(p, feedback=fb, predictive=pp)


def _strategy_rows(
    b: Bench, strategy: str, horizons: list[float], seeds: int, p: Any, **extra: Any
) -> list[dict[str, Any]]:
    from hev_ecms_ros.core.scenario.run import run_scenario
    from hev_ecms_ros.core.strategies import get_strategy

    s = get_strategy(strategy)
    rows = []
    for h in horizons if s.uses_horizon else [None]:
        stochastic = strategy in ("predictive", "predictive-paper", "predictive-ensemble")
        for i in range(1, seeds + 1) if stochastic else [0]:
            q = replace(p, predictive=replace(p.predictive, base_seed=1000 * i)) if i else p
            r = run_scenario(b.cycle, b.pt, strategy, params=q, horizon_s=h or 900.0)
            rows.append(b.row(r, seed=i, **extra))
    return rows


def tune(args: argparse.Namespace) -> None:
    """Coarse grid on kp (and η) for predictive and aecms, scenario 1 flat only."""
    rows = []
    b = Bench(1, _params())
    for eta in args.eta:
        for kp in args.kp:
            p = _params(kp=kp, eta=eta)
            p = replace(p, predictive=replace(p.predictive, oracle_diagnostic=False))
            for strategy in args.strategies:
                got = _strategy_rows(b, strategy, args.horizons, args.seeds, p, kp=kp, eta=eta)
                rows += got
                _emit(_summarise(got, ("strategy", "horizon_s", "kp", "eta")), None)
    _emit(rows, args.out)


def _summarise(rows: list[dict[str, Any]], by: tuple[str, ...]) -> list[dict[str, Any]]:
    """Mean and max over seeds of each group."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in by), []).append(r)
    out = []
    for key, rs in groups.items():
        row: dict[str, Any] = dict(zip(by, key, strict=True))
        row["n"] = len(rs)
        for k in ("abs_dsoc_pp", "corr_l_100km", "gap_opt_pct", "gap_dp_pct"):
            vals = np.array([r[k] for r in rs], dtype=float)
            row[f"mean_{k}"] = float(np.mean(vals))
            row[f"max_{k}"] = float(np.max(vals))
        e = np.array([r["beta_hat_abs_err_pct"] for r in rs], dtype=float)
        row["mean_beta_hat_abs_err_pct"] = float(np.nanmean(e)) if np.isfinite(e).any() else np.nan
        out.append(row)
    return out


def seeds(args: argparse.Namespace) -> None:
    """Every strategy on the flat scenarios over K predictor seeds (config/ecms.yaml gains)."""
    rows = []
    for number in args.scenarios:
        b = Bench(number, _params())
        base = b.row(b.opt)
        base["seed"] = 0
        dp = b.row(b.dp)
        dp["seed"] = 0
        rows += [base, dp]
        for strategy in args.strategies:
            got = _strategy_rows(b, strategy, args.horizons, args.seeds, _params())
            rows += got
            _emit(_summarise(got, ("scenario", "strategy", "horizon_s")), None)
    _emit(rows, args.out)
    _emit(_summarise(rows, ("scenario", "strategy", "horizon_s")), None)


def ensemble(args: argparse.Namespace) -> None:
    """β̂ error against the true-future β̂ as the ensemble grows, scenario 1 flat, along the
    predictive run of each seed (same history windows and SoC at every update)."""
    from hev_ecms_ros.core.ems import beta_from_demands
    from hev_ecms_ros.core.onboard import OnboardHistory, UpdateSchedule
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.predictor import CyclePredictor
    from hev_ecms_ros.core.scenario import prior_history
    from hev_ecms_ros.core.scenario.run import run_scenario
    from hev_ecms_ros.core.strategies.ensemble import ENSEMBLE_SEED_STRIDE

    pt = Powertrain()
    c = _flat(1)
    predictor = CyclePredictor()
    rows = []
    d = pt.demand(c.speed, c.accel, c.slope)
    for h in args.horizons:
        errs: dict[int, list[float]] = {n: [] for n in args.sizes}
        for i in range(1, args.seeds + 1):
            p = _params(base_seed=1000 * i)
            r = run_scenario(c, pt, "predictive", params=p, horizon_s=h)
            schedule = UpdateSchedule(h, c.dt, p.predictive.base_seed)
            history = OnboardHistory(schedule, p.predictive.history_factor, prior_history(h, p))
            for j, k0, k1 in schedule.segments(c.n_samples):
                if k1 - k0 == schedule.steps:  # full horizons only
                    soc = float(r.soc_initial if k0 == 0 else r.soc[k0 - 1])
                    tf = _rows(d, k0, schedule.steps)
                    oracle = beta_from_demands(pt, [tf], c.dt, soc, 0.70, 0.0, 2.8, params=p.ecms)
                    w = history.window(k0)
                    preds = [
                        predictor.predict(w, h, schedule.seed(j) + m * ENSEMBLE_SEED_STRIDE)
                        for m in range(max(args.sizes))
                    ]
                    valid = [q for q in preds if q.valid] or preds
                    for n in args.sizes:
                        members = [pt.demand(q.cycle.speed, q.cycle.accel, q.cycle.slope)
                                   for q in valid[:n]]  # fmt: skip
                        up = beta_from_demands(
                            pt, members, c.dt, soc, 0.70, 0.0, 2.8, params=p.ecms
                        )
                        errs[n].append(up.beta_hat / oracle.beta_hat - 1.0)
                for k in range(k0, k1):
                    history.append(k, float(c.speed[k]), float(c.accel[k]), float(c.slope[k]))
        for n in args.sizes:
            e = np.array(errs[n])
            rows.append({"horizon_s": h, "members": n, "updates": int(e.size),
                         "mean_abs_err_pct": 100 * float(np.mean(np.abs(e))),
                         "rms_err_pct": 100 * float(np.sqrt(np.mean(e**2))),
                         "mean_err_pct": 100 * float(np.mean(e))})  # fmt: skip
        _emit(rows[-len(args.sizes) :], None)
    _emit(rows, args.out)


def _rows(d: Any, k0: int, steps: int) -> Any:
    """The true demand of samples [k0, k0 + steps), as ``onboard_run.true_future``."""
    from hev_ecms_ros.core.ems.candidates import Candidates

    k1 = min(k0 + steps, np.asarray(d.shaft_speed).size)
    return Candidates(d.shaft_speed[k0:k1], d.shaft_torque[k0:k1], np.empty((k1 - k0, 0)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.strategy_study")
    ap.add_argument("part", choices=("baselines", "kinetic", "tune", "seeds", "ensemble"))
    ap.add_argument("--scenarios", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--horizons", type=float, nargs="+", default=[900.0, 450.0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--strategies", nargs="+", default=["predictive", "aecms"])
    ap.add_argument("--kp", type=float, nargs="+", default=[0.0, 5.0, 10.0, 20.0, 40.0, 80.0])
    ap.add_argument("--eta", type=float, nargs="+", default=[0.0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    ap.add_argument("--out", default=None, help="append every row as JSON to this file")
    args = ap.parse_args(argv)
    {"baselines": baselines, "kinetic": kinetic, "tune": tune, "seeds": seeds,
     "ensemble": ensemble}[args.part](args)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
