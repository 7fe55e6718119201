"""`hev-ecms simulate` and `hev-ecms report`."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path


class StrategyNames:
    """``choices`` for ``--strategy``: the registry's names, imported on first use (when the
    option is parsed or help is printed), so that ``hev-ecms --help`` stays fast."""

    def _names(self) -> tuple[str, ...]:
        from hev_ecms_ros.core.strategies import strategy_names

        return strategy_names()

    def __contains__(self, name: object) -> bool:
        return name in self._names()

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())


def _run(args: argparse.Namespace) -> int:
    from hev_ecms_ros.core.cycles import observed
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.scenario import run_scenario, scenario_cycle

    pt = Powertrain(load_vehicle_params())
    cycle = observed(scenario_cycle(args.scenario, flat=args.flat, seed=args.seed))
    r = run_scenario(cycle, pt, args.strategy, horizon_s=args.horizon)
    dp = run_scenario(cycle, pt, "dp") if args.gap_to_dp and args.strategy != "dp" else None
    for k, v in r.summary(dp).items():
        print(f"{k}: {v}")
    for e in r.beta_log:
        oracle = (
            f" oracle_beta_hat={e.beta_hat_oracle:.4f}"
            if e.beta_hat_oracle == e.beta_hat_oracle
            else ""
        )
        print(
            f"update t={e.time:.0f} s soc={100 * e.soc:.3f} % beta_hat={e.beta_hat:.4f} "
            f"beta={e.beta:.4f}{oracle} valid={e.valid} {e.reason}"
        )
    return 0


def _report(args: argparse.Namespace) -> int:
    from hev_ecms_ros.core import report
    from hev_ecms_ros.core.cycles import observed
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.scenario import run_scenario, scenario_cycle
    from hev_ecms_ros.core.strategies import get_strategy

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pt = Powertrain(load_vehicle_params())
    summary = ["# hev-ecms report", ""]
    for number in args.scenarios:
        for flat in (False, True) if args.with_flat else (False,):
            tag = f"s{number}{'_flat' if flat else ''}"
            cycle = observed(scenario_cycle(number, flat=flat))
            results = [run_scenario(cycle, pt, "ecms-opt")]
            for name in args.strategies:
                if name in ("ecms-opt",):
                    continue
                if get_strategy(name).uses_horizon:
                    for h in (900.0, 450.0):
                        results.append(
                            run_scenario(cycle, pt, name, horizon_s=h, keep_predictions=True)
                        )
                else:
                    results.append(run_scenario(cycle, pt, name))
            kg_soc = report.fuel_kg_per_soc(pt, results[0].soc_initial, results[0].beta_log[0].beta)
            t2 = report.write_table(report.table2_rows(results, kg_soc), out / f"table2_{tag}")
            t3 = report.write_table(report.table3_rows(results), out / f"table3_{tag}")
            summary += [
                f"## {tag}: Table 2 analogue",
                "",
                t2,
                f"## {tag}: Table 3 analogue",
                "",
                t3,
                f"## {tag}: beta updates",
                "",
            ]
            for r in results:
                for e in r.beta_log:
                    summary.append(
                        f"- {report.label(r)} t={e.time:.0f} s SoC {100 * e.soc:.2f} % "
                        f"beta_hat {e.beta_hat:.4f} beta {e.beta:.4f} valid {e.valid} {e.reason}"
                    )
            summary.append("")
            print(f"## {tag}\n{t2}\n{t3}")
            for p in report.figures(results, out, tag):
                print(f"wrote {p}")
    if not args.no_sensitivity:
        import numpy as np

        betas = np.linspace(2.0, 3.2, 25)
        rows = []
        summary += [
            "## terminal SoC over fixed beta (scenario 1)",
            "",
            "| beta | " + " | ".join(["random road", "flat"]) + " |",
            "|---|---|---|",
        ]
        for flat in (False, True):
            cyc = observed(scenario_cycle(1, flat=flat))
            end, _, _ = report.beta_sensitivity(pt, cyc, 0.70, betas)
            rows.append(("scenario 1 flat" if flat else "scenario 1 random road", betas, end))
        for i, b in enumerate(betas):
            summary.append(f"| {b:.3f} | {100 * rows[0][2][i]:.3f} | {100 * rows[1][2][i]:.3f} |")
        summary.append("")
        print(f"wrote {report.sensitivity_figure(rows, out / 'soc_vs_beta_s1.png')}")
    (out / "report.md").write_text("\n".join(summary), encoding="utf-8")
    print(f"wrote {out / 'report.md'}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("simulate", help="run one strategy on a scenario and print a summary")
    p.add_argument("--scenario", type=int, choices=(1, 2), default=1)
    p.add_argument(
        "--strategy",
        choices=StrategyNames(),
        default="predictive",
        help="a registered strategy (core/strategies; default predictive)",
    )
    p.add_argument("--horizon", type=float, default=900.0)
    p.add_argument("--flat", action="store_true")
    p.add_argument("--seed", type=int, default=None, help="road seed (default: scenario.yaml)")
    p.add_argument("--gap-to-dp", action="store_true", help="also run DP and print the gap")
    p.set_defaults(func=_run)
    r = sub.add_parser("report", help="all strategies on both scenarios: tables and figures")
    r.add_argument("--out", required=True)
    r.add_argument("--scenarios", type=int, nargs="+", default=[1, 2])
    r.add_argument(
        "--strategies",
        nargs="+",
        choices=StrategyNames(),
        default=["predictive", "predictive-paper", "oracle", "aecms", "dp"],
        help="strategies besides ecms-opt (always run: the SoC correction prices with its "
        "beta); those on the update schedule run with H = 900 and 450 s",
    )
    r.add_argument("--with-flat", action="store_true")
    r.add_argument("--no-sensitivity", action="store_true", help="skip the SoC-over-beta scan")
    r.set_defaults(func=_report)
