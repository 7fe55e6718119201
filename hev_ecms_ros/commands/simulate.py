"""`hev-ecms simulate` and `hev-ecms report`.

simulate runs one strategy on scenario N (flat by default, ``--road closed`` for the stress
case) or on a cycle file (``--cycle FILE``: CSV or GNSS bag, see ``commands.cycle_input``) and
prints ``key: value`` lines (``terminal_soc_pct``, ``fuel_l_per_100km``, ``compute_time_s``, ...),
then one line per β update with how its history window was filled (prior + observed seconds).
A GNSS bag the history node leaves samples out of (a dropout, a skipped sample) is no cycle: with
an update law of the ecms node it runs through the lock-step graph's steps in one process
(``bag.steps.run_bag_steps``, with the route preview the replay publishes: ``--route``, else the
bag's own road for ``lookahead``), printing the same keys plus ``skipped_samples``. On a bag,
``history_node:`` gives what the history node counts on /diagnostics in the graph's run of it
(its repairs: the launch summary's line of that node), when it counts anything.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from pathlib import Path

from hev_ecms_ros.commands.cycle_input import FILE_HELP
from hev_ecms_ros.commands.options import (
    ROAD_HELP,
    ROADS,
    add_road_argument,
    add_route_argument,
    preview_text,
    route_preview,
    route_start,
    unused_preview,
)


def _road(args: argparse.Namespace) -> str:
    if args.flat and args.road != "flat":
        raise ValueError(f"--flat and --road {args.road} exclude each other")
    return "flat" if args.flat else str(args.road)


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
    from hev_ecms_ros.commands import cycle_input
    from hev_ecms_ros.core.cycles import travelled_distance
    from hev_ecms_ros.core.ems import load_ecms_params
    from hev_ecms_ros.core.evaluate import history_fill
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.scenario import prior_history
    from hev_ecms_ros.core.scenario.run import road_ahead, run_scenario
    from hev_ecms_ros.core.strategies import get_strategy
    from hev_ecms_ros.recording import format_counters

    strat = get_strategy(args.strategy)
    road = _road(args)
    if args.cycle is not None:
        if args.road != "flat" or args.flat or args.seed is not None:
            raise ValueError("--road/--flat/--seed select a scenario's road; a --cycle has its own")
        from hev_ecms_ros.bag.steps import LeftOut

        try:
            case = cycle_input.read_cycle_file(args.cycle)
        except LeftOut as left_out:
            return _run_bag_steps(args, strat.name, strat.uses_preview, left_out)
    else:
        case = cycle_input.scenario_input(args.scenario, road, args.seed)
    cycle = case.cycle
    if not cycle.distance > 0:
        raise ValueError(f"{case.label}: the cycle travels 0 m; fuel per 100 km is undefined")
    pt = Powertrain(load_vehicle_params())
    bag = args.cycle if args.cycle is not None and cycle_input.is_bag(Path(args.cycle)) else None
    route = route_preview(args, [(cycle, bag)] if strat.uses_preview else [])
    preview = route.preview
    r = run_scenario(cycle, pt, strat.name, horizon_s=args.horizon, preview=preview)
    dp = run_scenario(cycle, pt, "dp") if args.gap_to_dp and strat.name != "dp" else None
    for k, v in r.summary(dp).items():
        print(f"{k}: {v}")
    print(f"source: {case.source}")
    print(f"road: {case.road}")
    print(f"samples: {cycle.n_samples}")
    if case.history_counters:
        print(f"history_node: {format_counters(case.history_counters)}")
    print(f"distance_km: {cycle.distance / 1e3}")
    if strat.uses_preview:
        print(f"route_preview: {args.route or 'the road of the cycle'}")
        start = None if preview is None else route_start(preview)
        if start is not None:
            print(f"route_start: {start}")
        ahead = road_ahead(cycle, preview)
        drive_m = float(travelled_distance(cycle.speed, cycle.dt)[-1])  # as the plan looks up
        print(f"route_coverage: {ahead.coverage(drive_m)}")
        for check in route.checks:
            print(check.line)
    elif args.route is not None:
        print(f"route_preview: {unused_preview(strat.name)}")
    p = load_ecms_params()
    # how the history window was filled: only for a strategy that reads one (an oracle plans
    # on the true future, aecms on nothing)
    reads = strat.uses_horizon and strat.reads_history
    if reads:
        prior = prior_history(args.horizon, p)
        what = "none" if prior is None else f"{prior.name} tail, {prior.n_samples * prior.dt:g} s"
        print(f"history_prior: {what}")
    for e in r.beta_log:
        oracle = (
            f" oracle_beta_hat={e.beta_hat_oracle:.4f}"
            if e.beta_hat_oracle == e.beta_hat_oracle
            else ""
        )
        line = (
            f"update t={e.time:.0f} s soc={100 * e.soc:.3f} % beta_hat={e.beta_hat:.4f} "
            f"beta={e.beta:.4f}{oracle} valid={e.valid} {e.reason}"
        )
        if reads:
            k0 = round((e.time - float(cycle.time[0])) / cycle.dt)
            prior_s, observed_s = history_fill(k0, args.horizon, cycle.dt, p)
            line += f" [history {prior_s:g} s prior + {observed_s:g} s observed]"
        print(line.rstrip())
    return 0


def _run_bag_steps(
    args: argparse.Namespace, strategy: str, uses_preview: bool, left_out: ValueError
) -> int:
    """A bag the history step leaves samples out of, run through the graph's steps
    (``bag.steps.run_bag_steps``: the lock-step graph's run); the same summary keys."""
    import time

    from hev_ecms_ros.bag.steps import run_bag_steps
    from hev_ecms_ros.core.onboard import ONBOARD_STRATEGIES
    from hev_ecms_ros.recording import format_counters

    if strategy not in ONBOARD_STRATEGIES or args.gap_to_dp:
        raise ValueError(
            f"{left_out}; offline such a bag runs only through the graph's steps, with an update "
            f"law of the ecms node ({', '.join(ONBOARD_STRATEGIES)}) and without --gap-to-dp"
        )
    t0 = time.perf_counter()
    # the route preview the replay publishes: --route, else (a strategy that plans over one)
    # the bag's own road
    r = run_bag_steps(args.cycle, strategy, args.horizon, args.route)
    summary = {
        "strategy": strategy,
        "cycle": Path(args.cycle).stem,
        "horizon_s": r.horizon_s,
        "terminal_soc_pct": 100.0 * r.terminal_soc,
        "fuel_l_per_100km": r.fuel_l_per_100km,
        "fuel_kg": r.fuel_kg,
        "shortfall_count": int((r.feasible == 0.0).sum()),
        "compute_time_s": time.perf_counter() - t0,
    }
    for k, v in summary.items():
        print(f"{k}: {v}")
    print(f"source: bag {args.cycle} (the graph's steps: samples left out)")
    print("road: file")
    print(f"samples: {r.soc.size}")
    print(f"skipped_samples: {r.skipped}")
    if r.counters:
        print(f"history_node: {format_counters(r.counters)}")
    print(f"distance_km: {r.distance_m / 1e3}")
    if uses_preview and r.preview is not None:
        print(f"route_preview: {args.route or 'the road of the bag'}")
        # as the ecms step looks the preview up: the road driven across a dropout included
        print(f"route_coverage: {r.preview.coverage(float(r.travelled[-1]))}")
        if args.route is not None:
            # the route against the bag's own road and fixes, as launch --bag compares them
            # (the file's own preview: the one through the codec carries no places)
            from hev_ecms_ros.bag.replay_input import bag_road
            from hev_ecms_ros.commands.route_input import read_route_file
            from hev_ecms_ros.core.cycles.road_check import compare_with_road

            road, where = bag_road(Path(args.cycle), r.dt)
            print(compare_with_road(read_route_file(args.route), road, positions=where).line)
    elif args.route is not None:
        print(f"route_preview: {unused_preview(strategy)}")
    for e in r.updates:
        up = e.result
        print(
            f"update t={e.update * r.horizon_s:.0f} s soc={100 * e.soc:.3f} % "
            f"beta_hat={up.beta_hat:.4f} beta={up.beta:.4f} valid={e.valid} {up.reason}".rstrip()
        )
    return 0


def _report(args: argparse.Namespace) -> int:
    from hev_ecms_ros.core import report
    from hev_ecms_ros.core.cycles import observed
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.scenario import scenario_cycle
    from hev_ecms_ros.core.scenario.run import run_scenario
    from hev_ecms_ros.core.strategies import get_strategy

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pt = Powertrain(load_vehicle_params())
    roads = list(dict.fromkeys([*args.road, *(["flat"] if args.with_flat else [])]))
    uses_preview = any(get_strategy(n).uses_preview for n in args.strategies)
    cycles = {
        (number, road): observed(scenario_cycle(number, road=road))
        for number in args.scenarios
        for road in roads
    }
    route = route_preview(args, [(c, None) for c in cycles.values()] if uses_preview else [])
    preview = route.preview
    for line in route.warnings:
        print(line, flush=True)
    summary = ["# hev-ecms report", ""]
    if uses_preview:
        text = preview_text(preview, "scenario", route.warnings)
        summary += [f"Route preview of the lookahead strategies: {text}.", ""]
    for number in args.scenarios:
        for road in roads:
            tag = f"s{number}{'' if road == 'flat' else '_' + road}"
            cycle = cycles[number, road]
            results = [run_scenario(cycle, pt, "ecms-opt")]
            for name in args.strategies:
                if name in ("ecms-opt",):
                    continue
                if get_strategy(name).uses_horizon:
                    for h in (900.0, 450.0):
                        results.append(
                            run_scenario(
                                cycle, pt, name, horizon_s=h, keep_predictions=True, preview=preview
                            )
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
            "| beta | " + " | ".join(["closed road", "flat"]) + " |",
            "|---|---|---|",
        ]
        for road in ("closed", "flat"):
            cyc = observed(scenario_cycle(1, road=road))
            end, _, _ = report.beta_sensitivity(pt, cyc, 0.70, betas)
            rows.append((f"scenario 1 {road}", betas, end))
        for i, b in enumerate(betas):
            summary.append(f"| {b:.3f} | {100 * rows[0][2][i]:.3f} | {100 * rows[1][2][i]:.3f} |")
        summary.append("")
        print(f"wrote {report.sensitivity_figure(rows, out / 'soc_vs_beta_s1.png')}")
    (out / "report.md").write_text("\n".join(summary), encoding="utf-8")
    print(f"wrote {out / 'report.md'}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser(
        "simulate", help="run one strategy on a scenario or a cycle file and print a summary"
    )
    src = p.add_mutually_exclusive_group()
    src.add_argument("--scenario", type=int, choices=(1, 2), default=1, help="default 1")
    src.add_argument("--cycle", default=None, metavar="FILE", help=FILE_HELP)
    p.add_argument(
        "--strategy",
        choices=StrategyNames(),
        default="predictive",
        help="a registered strategy (core/strategies; default predictive)",
    )
    p.add_argument(
        "--horizon", type=float, default=900.0, help="prediction horizon H in s (default 900)"
    )
    add_road_argument(p, "flat", "the scenario (default flat)")
    p.add_argument("--flat", action="store_true", help="the flat road (the default; = --road flat)")
    p.add_argument(
        "--seed", type=int, default=None, help="closed-road seed (default: scenario.yaml)"
    )
    p.add_argument("--gap-to-dp", action="store_true", help="also run DP and print the gap")
    add_route_argument(p)
    p.set_defaults(func=_run)
    r = sub.add_parser("report", help="all strategies on both scenarios: tables and figures")
    r.add_argument("--out", required=True, help="output directory (tables, figures)")
    r.add_argument("--scenarios", type=int, nargs="+", default=[1, 2], help="default 1 2")
    r.add_argument(
        "--strategies",
        nargs="+",
        choices=StrategyNames(),
        default=["predictive", "predictive-paper", "oracle", "aecms", "aecms-terrain", "dp"],
        help="strategies besides ecms-opt (always run: the SoC correction prices with its "
        "beta); those on the update schedule run with H = 900 and 450 s",
    )
    r.add_argument(
        "--road",
        nargs="+",
        choices=ROADS,
        default=["flat"],
        help=f"road(s) of the scenarios (default flat): {ROAD_HELP}",
    )
    r.add_argument(
        "--with-flat", action="store_true", help="also the flat road (= --road ... flat)"
    )
    r.add_argument("--no-sensitivity", action="store_true", help="skip the SoC-over-beta scan")
    add_route_argument(r)
    r.set_defaults(func=_report)
