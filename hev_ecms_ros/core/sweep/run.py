"""Planning and running a sweep on Dask (``dask.distributed``).

:func:`make_plan` turns a checked spec into cases (each cycle on each road, loaded on this
machine by the caller's ``load_case``: the workers need no access to the files) and cells, in
the spec's product order: per case × vehicle the two references, then per strategy × horizon
(strategies that use H) the seeds.

:func:`run_sweep` runs the cells that the store does not already hold as ok, on a Dask client:
a ``LocalCluster`` on this machine (``workers`` processes, one thread each, dashboard off,
bound to 127.0.0.1) or the scheduler at ``scheduler``. Whether a strategy is stochastic is what
``evaluate`` finds when it runs (its run calls the predictor): the first seed of every
strategy × horizon runs first, its further seeds are submitted when it comes back stochastic.
Every cell's record goes to the store as soon as it returns; a failed cell is recorded (its
error, its traceback in a side file) and the sweep goes on. A re-run skips the ok cells and
retries the failed ones.
"""

from __future__ import annotations

import logging
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hev_ecms_ros.core.sweep.cells import (
    Cell,
    cell_key,
    config_digest,
    failed_record,
    file_digest,
    run_cell,
)
from hev_ecms_ros.core.sweep.spec import CycleItem, SweepSpec
from hev_ecms_ros.core.sweep.store import CellStore

if TYPE_CHECKING:
    from distributed import Client

    from hev_ecms_ros.core.evaluate import EvalCycle

REFERENCES = ("ecms-opt", "dp")
CaseLoader = Callable[[CycleItem, str], "EvalCycle"]


@dataclass(frozen=True)
class Case:
    """A cycle on a road: loaded, or the error that kept it from loading."""

    label: str
    item: CycleItem
    road: str  # flat, closed, or file
    identity: dict[str, Any]  # what the cell key hashes
    cycle: EvalCycle | None
    error: str = ""
    traceback: str = ""


@dataclass
class Plan:
    spec: SweepSpec
    config_sha: str
    cases: dict[str, Case]
    cells: list[Cell]
    groups: dict[tuple[str, int, str, float | None], list[Cell]] = field(init=False)

    def __post_init__(self) -> None:
        self.groups = {}
        for c in self.cells:
            if not c.reference:
                self.groups.setdefault(c.group, []).append(c)

    def first_seed(self, cell: Cell) -> bool:
        """The seed that runs first and tells whether the strategy is stochastic."""
        return cell.seed_index is not None and cell.seed_index == self.spec.seeds[0]

    def first_of(self, cell: Cell) -> Cell:
        """The first seed of ``cell``'s strategy × horizon."""
        return self.groups[cell.group][0]

    def further_seeds(self, cell: Cell) -> list[Cell]:
        """The other seeds of ``cell``'s strategy × horizon (run when it is stochastic)."""
        return [c for c in self.groups[cell.group] if c.key != cell.key]


def _load_cases(spec: SweepSpec, load_case: CaseLoader) -> list[Case]:
    from hev_ecms_ros.core import evaluate as ev

    cases: list[Case] = []
    for item in spec.cycles:
        for road in spec.roads if item.uses_road else ("file",):
            identity: dict[str, Any] = {"kind": item.kind, "road": road}
            if spec.route is not None:  # the lookahead strategies plan over its preview
                identity["route_sha256"] = file_digest(spec.route)
            try:
                if item.kind == "file":
                    identity["sha256"] = file_digest(Path(item.value))
                    identity["label"] = Path(item.value).stem
                else:
                    identity["value"] = item.value
                loaded = load_case(item, road)
                ev.check_case(loaded, spec.horizons)
                cases.append(Case(loaded.label, item, road, identity, loaded))
            except (ValueError, FileNotFoundError, OSError) as exc:
                label = Path(item.value).stem if item.kind == "file" else item.value
                cases.append(
                    Case(label, item, road, identity, None, str(exc), traceback.format_exc())
                )
    seen: dict[str, int] = {}
    out = []
    for c in cases:  # two files with one stem: keep the labels apart (as evaluate does)
        n = seen.get(c.label, 0)
        seen[c.label] = n + 1
        if n:
            label = f"{c.label}#{n + 1}"
            cyc = c.cycle
            if cyc is not None:
                cyc = replace(cyc, label=label)  # its route preview kept
            ident = {**c.identity, "label": label}
            c = Case(label, c.item, c.road, ident, cyc, c.error, c.traceback)
        out.append(c)
    return out


def make_plan(spec: SweepSpec, load_case: CaseLoader) -> Plan:
    """Cases and cells of ``spec`` (module docstring)."""
    from hev_ecms_ros.core.strategies import get_strategy

    sha = config_digest()
    cases = _load_cases(spec, load_case)
    cells: list[Cell] = []

    def add(case: Case, v: int, strategy: str, h: float | None, seed: int | None) -> None:
        overrides = spec.vehicles[v].canonical
        key = cell_key(sha, case.identity, overrides, strategy, h, seed)
        cells.append(Cell(len(cells), case.label, v, overrides, strategy, h, seed, key))

    for case in cases:
        for v in range(spec.n_vehicles):
            for ref in REFERENCES:
                add(case, v, ref, None, None)
            for name in spec.strategies:
                if name in REFERENCES:
                    continue  # its reference run is its run
                horizons = spec.horizons if get_strategy(name).uses_horizon else (None,)
                for h in horizons:
                    for seed in spec.seeds:
                        add(case, v, name, h, seed)
    return Plan(spec, sha, {c.label: c for c in cases}, cells)


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Client]:
    """A client of the scheduler at ``scheduler``, else of a new LocalCluster (module docstring)."""
    from distributed import Client, LocalCluster

    if scheduler:
        if workers is not None:
            raise ValueError("--workers starts a local cluster; it does not apply to --scheduler")
        with Client(scheduler, timeout="30s") as client:
            try:
                client.wait_for_workers(1, timeout=60)
            except TimeoutError:
                msg = f"no worker joined the scheduler {scheduler} within 60 s"
                raise ValueError(msg) from None
            yield client
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if n < 1:
        raise ValueError(f"--workers must be >= 1, got {n}")
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            # the scheduler's HTTP server (health routes) even without a dashboard: any free
            # loopback port instead of 8787, which another cluster may hold
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,  # closed before the cluster
    ):
        yield client


@dataclass
class SweepRun:
    """What one ``run_sweep`` did."""

    plan: Plan
    records: dict[str, dict[str, Any]]  # key -> record of every cell of the plan that has one
    ran: int = 0  # cells run now (ok or failed)
    skipped: int = 0  # cells found ok in the store
    failed_now: int = 0
    wall_time_s: float = 0.0
    interrupted: bool = False
    notes: list[str] = field(default_factory=list)


def _stochastic(record: dict[str, Any] | None) -> bool:
    return bool(record and record.get("status") == "ok" and record["figures"]["stochastic"])


def _progress(total: int, enabled: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="run", desc="sweep", file=sys.stderr, disable=not enabled)


def run_sweep(
    plan: Plan,
    out: str | Path,
    *,
    client: Client | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> SweepRun:
    """Run the cells of ``plan`` that ``out`` does not hold as ok (module docstring).

    ``client``: an existing Dask client (tests, benchmarks); else :func:`dask_client` with
    ``scheduler`` / ``workers``. No cluster is started when nothing is left to run.
    """
    t0 = time.perf_counter()
    store = CellStore(out)
    with store.lock():
        done = store.load()
        result = SweepRun(plan, {})
        if store.skipped_lines:
            result.notes.append(
                f"{store.skipped_lines} unreadable line(s) in {store.path} skipped (their "
                "cells run again)"
            )

        def ok(cell: Cell) -> bool:
            return done.get(cell.key, {}).get("status") == "ok"

        # cells whose case did not load fail here, without a worker
        todo: list[Cell] = []
        for cell in plan.cells:
            case = plan.cases[cell.case]
            if case.cycle is None:
                if not plan.first_seed(cell) and not cell.reference:
                    continue  # seeds of a case that does not load: its first seed says it
                rec = done.get(cell.key)
                if rec is None or rec.get("error") != case.error:
                    done[cell.key] = store.append(
                        failed_record(cell.key, case.error, case.traceback)
                    )
                continue
            if cell.reference or plan.first_seed(cell):
                if not ok(cell):
                    todo.append(cell)
                elif _stochastic(done[cell.key]):
                    todo += [c for c in plan.further_seeds(cell) if not ok(c)]
        result.skipped = sum(
            1 for c in plan.cells if ok(c) and plan.cases[c.case].cycle is not None
        )
        if todo:
            ctx = dask_client(scheduler, workers) if client is None else _borrowed(client)
            with ctx as cl:
                _execute(plan, cl, todo, done, store, result, progress)
        result.records = {c.key: done[c.key] for c in plan.cells if c.key in done}
    result.wall_time_s = time.perf_counter() - t0
    return result


@contextmanager
def _borrowed(client: Client) -> Iterator[Client]:
    yield client


def _execute(
    plan: Plan,
    client: Client,
    todo: list[Cell],
    done: dict[str, dict[str, Any]],
    store: CellStore,
    result: SweepRun,
    progress: bool,
) -> None:
    from distributed import as_completed

    needed = dict.fromkeys(c.case for c in todo)
    scattered = {label: client.scatter(plan.cases[label].cycle, hash=False) for label in needed}
    running: dict[str, Cell] = {}
    futures = as_completed(loop=client.loop)

    def submit(cell: Cell) -> None:
        fut = client.submit(
            run_cell, cell, scattered[cell.case], plan.config_sha, key=f"hev-cell-{cell.key}"
        )
        running[str(fut.key)] = cell
        futures.add(fut)

    bar = _progress(len(todo), progress)
    try:
        for cell in todo:
            submit(cell)
        for fut in futures:
            cell = running.pop(str(fut.key))
            try:
                rec = fut.result()
            except Exception as exc:  # the worker died, the task could not be unpickled...
                rec = failed_record(
                    cell.key, f"{type(exc).__name__}: {exc}", traceback.format_exc()
                )
            fut.release()
            rec = done[cell.key] = store.append(rec)
            result.ran += 1
            result.failed_now += rec.get("status") != "ok"
            bar.update(1)
            if plan.first_seed(cell) and _stochastic(rec):
                more = [
                    c for c in plan.further_seeds(cell) if done.get(c.key, {}).get("status") != "ok"
                ]
                bar.total += len(more)
                bar.refresh()
                for c in more:
                    submit(c)
    except KeyboardInterrupt:
        result.interrupted = True
        client.cancel(list(futures.futures))
    finally:
        bar.close()
