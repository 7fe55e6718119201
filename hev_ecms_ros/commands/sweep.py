"""`hev-ecms sweep`: many evaluate runs on Dask (``core.sweep``).

``hev-ecms sweep --spec SWEEP.yaml --out DIR [--scheduler ADDRESS] [--workers N]
[--no-progress] [--dry-run]``

The spec (``core.sweep.spec``) is checked before anything runs. Cells run on a LocalCluster of
``--workers`` processes (default: the CPU count) or on the Dask scheduler at ``--scheduler``.
Records go to ``DIR/cells.jsonl`` as cells finish; a re-run with the same ``--out`` skips the
finished cells and retries failed ones. Writes ``DIR/sweep.csv``, ``DIR/sweep_updates.csv``,
``DIR/summary.csv``, ``DIR/sweep.md`` and the figures (``core.sweep.table``); prints the summary
and ``key: value`` lines (cells, ran, skipped, failed, wall time).

A spec's ``route`` is read as ``evaluate --route`` reads it (``commands.route_input``) and is
the route preview of every cycle; when a strategy of the spec plans over it, it is compared
with the road of every cycle that loads and a ``route_check:`` line is printed for each one it
parts from, as evaluate prints them (``options.route_checks``).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hev_ecms_ros.core.evaluate import EvalCycle
    from hev_ecms_ros.core.sweep import CycleItem


def load_case(item: CycleItem, road: str) -> EvalCycle:
    """The observed cycle of a spec entry on ``road``, read as ``hev-ecms evaluate`` reads it."""
    from hev_ecms_ros.commands import cycle_input

    if item.kind == "scenario":
        return cycle_input.scenario_input(int(item.value), road)
    if item.kind == "standard":
        return cycle_input.standard_input(item.value, road)
    return cycle_input.read_cycle_file(item.value)


def _with_preview(preview: Any) -> Callable[[CycleItem, str], EvalCycle]:
    """:func:`load_case` with ``preview`` as the route preview of every cycle."""
    from dataclasses import replace

    def load(item: CycleItem, road: str) -> EvalCycle:
        return replace(load_case(item, road), preview=preview)

    return load


def _route_warnings(plan: Any, preview: Any) -> list[str]:
    """The ``route_check:`` lines of the loaded cycles whose road ``preview`` parts from, when a
    strategy of the spec plans over it (evaluate's rule, ``options.route_checks``)."""
    from hev_ecms_ros.commands.cycle_input import is_bag
    from hev_ecms_ros.commands.options import route_checks
    from hev_ecms_ros.core.strategies import get_strategy

    if preview is None or not any(get_strategy(n).uses_preview for n in plan.spec.strategies):
        return []
    driven = [
        (
            c.cycle.cycle,
            c.item.value if c.item.kind == "file" and is_bag(Path(c.item.value)) else None,
        )
        for c in plan.cases.values()
        if c.cycle is not None
    ]
    return route_checks(preview, driven).warnings


def run_sweep_command(args: argparse.Namespace) -> int:
    from hev_ecms_ros.commands.evaluate import _fmt_table
    from hev_ecms_ros.core import sweep
    from hev_ecms_ros.core.sweep.table import SHORT_COLUMNS, summary_rows, table_rows

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise ValueError("--workers starts a local cluster; it does not apply to --scheduler")
    t0 = time.perf_counter()
    spec = sweep.load_spec(args.spec)
    preview = None
    if spec.route is not None:
        from hev_ecms_ros.commands.route_input import read_route_file

        preview = read_route_file(spec.route)
    plan = sweep.make_plan(spec, load_case if preview is None else _with_preview(preview))
    for line in _route_warnings(plan, preview):
        print(line, flush=True)
    broken = [c for c in plan.cases.values() if c.cycle is None]
    for c in broken:
        print(
            f"  {c.label}: does not load, its runs are recorded as failed: {c.error}",
            file=sys.stderr,
        )
    if args.dry_run:
        print(f"cases: {len(plan.cases)}")
        print(f"cells: {len(plan.cells)} at most (seeds of deterministic strategies run once)")
        return 0
    out = Path(args.out)
    result = sweep.run_sweep(
        plan,
        out,
        scheduler=args.scheduler,
        workers=args.workers,
        progress=not args.no_progress,
    )
    result.wall_time_s = time.perf_counter() - t0  # the spec, the cycles and the runs
    files = sweep.write_outputs(result, out)
    rows = table_rows(plan, result.records)
    summary = summary_rows(rows)
    if summary:
        print(_fmt_table(summary, (*SHORT_COLUMNS, "failed")))
    for note in result.notes:
        print(f"note: {note}", file=sys.stderr)
    n_failed = sum(r["status"] != "ok" for r in rows)
    print(f"cells: {len(rows)}")
    print(f"ran: {result.ran}")
    print(f"skipped: {result.skipped}")
    print(f"failed: {n_failed}")
    print(f"wall time: {result.wall_time_s:.1f} s")
    print(f"wrote {', '.join(str(f) for f in files)}")
    if result.interrupted:
        print(
            "interrupted: finished cells are recorded; run the same command to resume",
            file=sys.stderr,
        )
        return 130
    return 0


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="many evaluate runs (cycles x roads x strategies x horizons x seeds x vehicles) "
        "on Dask",
        description="Run the product of a sweep spec's axes, each cell one evaluate run of the "
        "core, on a Dask LocalCluster or a running scheduler. Resumable: a re-run with the same "
        "--out skips finished cells. See docs/sweeps.md for the spec format.",
    )
    p.add_argument("--spec", required=True, metavar="SWEEP.yaml", help="the sweep spec")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (resumable)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="a running Dask scheduler (e.g. tcp://10.0.0.5:8786) instead of a local cluster",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="worker processes of the local cluster (default: the CPU count)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--dry-run", action="store_true", help="check the spec, load the cycles, count the cells"
    )
    p.set_defaults(func=run_sweep_command)
