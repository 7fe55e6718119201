"""`hev-ecms evaluate`: every strategy on any cycle, against β_opt and DP (``core.evaluate``).

``hev-ecms evaluate [--cycle FILE ...] [--scenario N ...] [--standard NAME ...]
[--strategy NAME ...] [--seeds K] [--road flat|closed ...] [--horizon H ...] --out DIR``

Writes ``DIR/evaluate.md`` (method, summary with mean and spread over seeds, every run, every
β̂ update), ``DIR/evaluate.csv`` (one row per cycle × strategy × horizon × seed: every input
column and metric), ``DIR/evaluate_updates.csv`` (one row per β̂ update against the oracle) and
the figures ``DIR/soc_<cycle>.png`` (SoC of every run) and ``DIR/fuel_gap.png`` (SoC-corrected
fuel gap to DP); prints the summary table.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hev_ecms_ros.commands.cycle_input import FILE_HELP
from hev_ecms_ros.commands.options import (
    ROAD_HELP,
    ROADS,
    add_route_argument,
    preview_text,
    route_preview,
)

SHORT_COLUMNS = (
    "cycle",
    "strategy",
    "runs",
    "terminal_soc_pct",
    "soc_corrected_l_per_100km",
    "gap_to_beta_opt_pct",
    "gap_to_dp_pct",
)


@dataclass(frozen=True)
class _Inputs:
    """The cycles of the arguments, each with the ``--route`` preview, and the ``route_check:``
    warnings of the cycles whose road that preview parts from (``options.RouteArgument``)."""

    cases: list[Any]
    warnings: list[str]


def _cases(args: argparse.Namespace, uses_preview: bool = True) -> _Inputs:
    """The cycles of the arguments, each with the ``--route`` preview; the preview is compared
    with each one's road when a strategy run (``uses_preview``) plans over it."""
    from dataclasses import replace

    from hev_ecms_ros.commands import cycle_input

    cases = [cycle_input.read_cycle_file(f) for f in args.cycle or []]
    bags = [f if cycle_input.is_bag(Path(f)) else None for f in args.cycle or []]
    for road in dict.fromkeys(args.road):
        cases += [cycle_input.standard_input(n, road) for n in args.standard or []]
        cases += [cycle_input.scenario_input(n, road) for n in args.scenario or []]
    if not cases:
        raise ValueError("evaluate: give at least one --cycle, --scenario or --standard")
    seen: dict[str, int] = {}
    out = []
    for c in cases:  # two files with one stem: keep the labels apart
        n = seen.get(c.label, 0)
        seen[c.label] = n + 1
        out.append(c if n == 0 else replace(c, label=f"{c.label}#{n + 1}"))
    bags += [None] * (len(out) - len(bags))  # the standard cycles and scenarios
    driven = [(c.cycle, b) for c, b in zip(out, bags, strict=True)]
    route = route_preview(args, driven if uses_preview else [])
    preview = route.preview
    cases = out if preview is None else [replace(c, preview=preview) for c in out]
    return _Inputs(cases, route.warnings)


def _fmt_table(rows: list[dict[str, Any]], columns: tuple[str, ...]) -> str:
    widths = {c: max(len(c), *(len(str(r.get(c, ""))) for r in rows)) for c in columns}
    lines = ["  ".join(c.ljust(widths[c]) for c in columns)]
    lines.append("  ".join("-" * widths[c] for c in columns))
    lines += ["  ".join(str(r.get(c, "")).ljust(widths[c]) for c in columns) for r in rows]
    return "\n".join(lines)


METHOD = """\
- Cycles are run as the onboard history observes them (slope re-derived from altitude).
  A CSV is resampled to {dt:g} s by {resampling}; a GNSS bag is read through the history
  node's own step, its repairs included (`bag.steps.read_gnss_bag_as_history`; a bag with
  dropouts, which no cycle holds, is refused with its drive time). `--road` applies to scenarios and
  standard cycles; a file carries its own road (its altitude; flat without one).
- Route preview (the strategies with `lookahead` in their name, column `uses_preview`):
  {preview}.
- References on every cycle: `ecms-opt` (β_opt: the charge-sustaining β on the whole known
  cycle) and `dp` (the global optimum with SoC_T = SoC_0).
- SoC-corrected fuel: `fuel − (SoC_T − SoC_0)·fuel_kg_per_soc`, fuel_kg_per_soc =
  β_opt·Q·3600·Voc(SoC_0)/LHV of that cycle (`core.report`); the gaps compare corrected fuel.
- Stochastic strategies (their run calls the Markov predictor) run over {seeds} seed(s): seed k
  uses the predictor base seed `predictive.base_seed + k·{stride}`; mean (±std, min…max).
- β̂ error: per update, the strategy's β̂ against the oracle β̂ = the charge-sustaining β on the
  TRUE next H s of the cycle (truncated at its end) from the run's SoC at that update. The
  mean and max of |error| count the comparable updates only: a full H ahead, an oracle that
  brackets (`oracle_bracketed` False: no β in the limits holds the SoC over the true future,
  e.g. at the SoC floor) and is unique (`oracle_unique` False: β·(1 ± 5 %) also holds it, the
  SoC sits at a limit). `oracle_converged` False with a bracket: SoC(β) steps over the
  0.01 pp tolerance and the closest side is taken.
- History at the start: until {factor:g}H s have been driven, the predictor's window is filled
  from the prior (the tail of the database cycle, docs/design_decisions.md); the update table
  gives prior + observed seconds of every window. The database cycle is {prior:g} s long: with
  H above {longest:g} s it cannot fill a window at the first update, so a strategy on the Markov
  prediction (`predictive*`, `lookahead`) keeps its previous β̂ at those updates ("not enough
  history") until prior + observed fill one; the ones that read no history (`oracle`,
  `lookahead-oracle`: the true future; `aecms*`, `ecms-opt`, `dp`) are not held back.
"""


def run_evaluate(args: argparse.Namespace) -> int:
    from hev_ecms_ros.core import cycles, report
    from hev_ecms_ros.core import evaluate as ev
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.report import markdown_table, write_csv
    from hev_ecms_ros.core.strategies import get_strategy, strategy_names

    names = list(dict.fromkeys(args.strategy or strategy_names()))
    for n in names:
        get_strategy(n)
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    horizons = [float(h) for h in dict.fromkeys(args.horizon)]
    for h in horizons:
        if not (h > 0 and abs(h - round(h)) < 1e-9):
            raise ValueError(f"--horizon: must be a positive whole number of seconds, got {h:g}")
    given = _cases(args, any(get_strategy(n).uses_preview for n in names))
    cases = given.cases
    for line in given.warnings:
        print(line, flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pt = Powertrain(load_vehicle_params())

    def progress(msg: str) -> None:
        print(f"  {msg}", file=sys.stderr, flush=True)

    results = [
        ev.evaluate_case(c, names, horizons, args.seeds, pt, progress=progress) for c in cases
    ]
    rows = [ev.run_row(cr, run) for cr in results for run in cr.runs]
    updates = [u for cr in results for u in ev.update_rows(cr)]
    summary = ev.summary_rows(rows)
    write_csv(rows, out / "evaluate.csv")
    if updates:
        write_csv(updates, out / "evaluate_updates.csv")
    figures = [
        report.soc_figure(
            [(ev.run_label(run), run.result) for run in cr.runs],
            f"{cr.case.label} ({cr.case.road})",
            out / f"soc_{cr.case.label}.png",
        )
        for cr in results
    ]
    figures.append(report.gap_figure(rows, out / "fuel_gap.png"))
    inputs = [
        {
            "cycle": cr.case.label,
            "source": cr.case.source,
            "road": cr.case.road,
            "samples": cr.case.cycle.n_samples,
            "duration_s": cr.case.cycle.duration,
            "distance_km": round(cr.case.cycle.distance / 1e3, 4),
        }
        for cr in results
    ]
    from hev_ecms_ros.core.ems import load_ecms_params
    from hev_ecms_ros.core.scenario import database_cycle

    factor = load_ecms_params().predictive.history_factor
    prior_s = database_cycle().duration
    md = [
        "# hev-ecms evaluate",
        "",
        f"Strategies: {', '.join(names)}; horizons: {', '.join(f'{h:g}' for h in horizons)} s; "
        f"seeds: {args.seeds}.",
        "",
        "## Method",
        "",
        METHOD.format(
            dt=cycles.MODEL_DT,
            resampling=cycles.RESAMPLING,
            seeds=args.seeds,
            stride=ev.SEED_STRIDE,
            preview=preview_text(cases[0].preview, warnings=given.warnings),
            factor=factor,
            prior=prior_s,
            longest=prior_s / factor,
        ),
        "## Cycles",
        "",
        markdown_table(inputs),
        "## Summary (mean (±std, min…max) over seeds)",
        "",
        markdown_table(summary),
        "## Every run",
        "",
        markdown_table(rows),
    ]
    if updates:
        md += ["## β̂ against the oracle, every update", "", markdown_table(updates)]
    md += ["## Figures", "", *[f"- `{f.name}`" for f in figures], ""]
    (out / "evaluate.md").write_text("\n".join(md), encoding="utf-8")
    print(_fmt_table(summary, SHORT_COLUMNS))
    print(f"wrote {out / 'evaluate.md'}, {out / 'evaluate.csv'} and {len(figures)} figures")
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="every strategy on any cycle (CSV, GNSS bag, scenario, standard) vs beta_opt and DP",
        description="Run the registered strategies on cycle files, scenarios and standard "
        "cycles; ecms-opt and dp always run as references. Stochastic strategies (those using "
        "the Markov predictor) run over --seeds seeds and are reported as mean and spread.",
    )
    p.add_argument("--cycle", nargs="+", metavar="FILE", default=[], help=FILE_HELP)
    p.add_argument("--scenario", nargs="+", type=int, choices=(1, 2), default=[])
    p.add_argument(
        "--standard",
        nargs="+",
        choices=("wltc3b", "nedc", "jn1015"),
        default=[],
        help="standard cycles by name",
    )
    p.add_argument(
        "--strategy",
        nargs="+",
        default=None,
        help="registered strategies (default: all of core.strategies)",
    )
    p.add_argument("--seeds", type=int, default=3, help="seeds K of stochastic strategies (3)")
    p.add_argument(
        "--road",
        nargs="+",
        choices=ROADS,
        default=["flat"],
        help="road(s) of the scenarios and standard cycles (default flat; a --cycle file keeps "
        f"its own): {ROAD_HELP}",
    )
    p.add_argument(
        "--horizon", nargs="+", type=float, default=[900.0], help="horizons H in s (900)"
    )
    add_route_argument(p)
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=run_evaluate)
