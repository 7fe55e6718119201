"""Sweep throughput on Dask against calling the core directly, in the same run.

Two cell sets, each run (a) one after the other in this process through ``sweep.run_cell``
(the function the workers run: the core plus the record), and (b) as a sweep
(``sweep.run_sweep``: scatter, submit, store, the stochastic strategies' further seeds after
their first) on a LocalCluster of 1 and of 2 worker processes:

* throughput: JN1015 flat, the two references, ``predictive`` H = 450 s over 4 seeds and
  ``aecms`` (7 runs of ~1 s): runs per second, the ratio to (a) and the 2-worker speed-up;
* overhead: a 100 s cycle, the references, ``predictive`` H = 60 s over 12 seeds and ``aecms``
  (15 runs of 0.1-0.5 s): ((b, 1 worker) − (a)) / runs, and the sweep's wall time outside the
  worker's own ``run_cell`` time (the ``cell_time_s`` of the records) per task: what Dask, the
  scatter and the store add to a cell.

The in-process rounds run while no cluster is alive (a client's event-loop thread in this
process would compete for the GIL), half before the clusters start and half after they close;
the clusters (their start-up printed on its own) are warmed (imports, powertrain, predictor) and
their 1- and 2-worker rounds interleaved. Medians over ``ROUNDS`` rounds are printed, and
whether every record (timing aside) equals the in-process one. Nothing is asserted; the machine
is shared and the figures are noisy.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any

ROUNDS = 3
TRIP = "time_s,speed_kmh\n0,0\n20,40\n60,40\n80,0\n100,0\n"


def _strip(rec: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in rec.items() if k != "cell_time_s"}
    if "figures" in out:
        out["figures"] = {k: v for k, v in out["figures"].items() if k != "compute_time_s"}
    return out


def _direct(plan: Any) -> dict[str, dict[str, Any]]:
    """The plan's cells in this process, in the order and number a sweep runs them."""
    from hev_ecms_ros.core.sweep import cells

    done: dict[str, dict[str, Any]] = {}

    def one(cell: Any) -> None:
        case = plan.cases[cell.case].cycle
        assert case is not None
        done[cell.key] = cells.run_cell(cell, case, plan.config_sha)

    for cell in plan.cells:
        if cell.reference or plan.first_seed(cell):
            one(cell)
    for cell in plan.cells:  # further seeds of the stochastic strategies
        first = None if cell.reference else done.get(plan.first_of(cell).key)
        if first and first["figures"]["stochastic"] and cell.key not in done:
            one(cell)
    bad = [r["error"] for r in done.values() if r["status"] != "ok"]
    assert not bad, f"a benchmark cell failed: {bad[0]}"
    return done


def _timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> None:
    from hev_ecms_ros.commands.sweep import load_case
    from hev_ecms_ros.core import sweep
    from hev_ecms_ros.core.sweep import cells

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "trip.csv").write_text(TRIP, encoding="utf-8")
        specs = {
            "throughput": sweep.parse_spec(
                {
                    "cycles": ["jn1015"],
                    "strategies": ["predictive", "aecms"],
                    "horizons": [450],
                    "seeds": 4,
                }
            ),
            "overhead": sweep.parse_spec(
                {
                    "cycles": ["trip.csv"],
                    "strategies": ["predictive", "aecms"],
                    "horizons": [60],
                    "seeds": 12,
                },
                tmp,
            ),
        }
        plans = {name: sweep.make_plan(s, load_case) for name, s in specs.items()}
    sha = plans["throughput"].config_sha
    cells.warm(sha)
    _direct(plans["overhead"])  # this process as warm as the workers will be
    times: dict[tuple[str, str], list[float]] = {}
    same: dict[tuple[str, str], bool] = {}
    n_runs: dict[str, int] = {}
    in_cell: dict[str, list[float]] = {}  # the workers' own time in run_cell, 1 worker
    direct: dict[str, dict[str, dict[str, Any]]] = {}

    def direct_rounds(rounds: int) -> None:
        for _ in range(rounds):
            for name, plan in plans.items():
                t, direct[name] = _timed(lambda plan=plan: _direct(plan))
                times.setdefault((name, "direct"), []).append(t)
                n_runs[name] = len(direct[name])

    # in-process without a cluster alive (a client's event loop thread would share the GIL),
    # half of the rounds before the clusters and half after them
    direct_rounds((ROUNDS + 1) // 2)
    with ExitStack() as stack:
        clients = {}
        for n in (1, 2):
            t_start, client = _timed(lambda n=n: stack.enter_context(sweep.dask_client(workers=n)))
            client.run(cells.warm, sha)
            clients[n] = client
            print(f"LocalCluster of {n} worker(s): started in {t_start:.2f} s")
        for _ in range(ROUNDS):
            for name, plan in plans.items():
                for n, client in clients.items():
                    with tempfile.TemporaryDirectory() as out:
                        t, run = _timed(
                            lambda plan=plan, out=out, client=client: sweep.run_sweep(
                                plan, Path(out), client=client, progress=False
                            )
                        )
                    mode = f"{n}w"
                    times.setdefault((name, mode), []).append(t)
                    if n == 1:
                        busy = sum(float(r["cell_time_s"]) for r in run.records.values())
                        in_cell.setdefault(name, []).append(t - busy)
                    ok = run.ran == n_runs[name] and all(
                        _strip(run.records[k]) == _strip(direct[name][k]) for k in direct[name]
                    )
                    same[(name, mode)] = same.get((name, mode), True) and ok
    direct_rounds(ROUNDS // 2)
    med = {k: statistics.median(v) for k, v in times.items()}
    runs = n_runs["throughput"]
    rate = {m: runs / med[("throughput", m)] for m in ("direct", "1w", "2w")}
    print(
        f"throughput, JN1015 ({runs} runs, medians of {ROUNDS} rounds): in-process "
        f"{rate['direct']:.3f} runs/s; Dask 1 worker {rate['1w']:.3f} runs/s (ratio to "
        f"in-process {rate['1w'] / rate['direct']:.3f}); Dask 2 workers {rate['2w']:.3f} runs/s "
        f"(ratio to in-process {rate['2w'] / rate['direct']:.3f}, speed-up over 1 worker "
        f"{rate['2w'] / rate['1w']:.2f}x); same records: "
        f"{same[('throughput', '1w')] and same[('throughput', '2w')]}"
    )
    k = n_runs["overhead"]
    per_direct = med[("overhead", "direct")] / k
    per_1w = med[("overhead", "1w")] / k
    outside = statistics.median(in_cell["overhead"]) / k
    per_jn = med[("throughput", "direct")] / runs
    print(
        f"overhead, 100 s cycle ({k} runs, medians of {ROUNDS} rounds): in-process "
        f"{1e3 * per_direct:.1f} ms per run, Dask 1 worker {1e3 * per_1w:.1f} ms per run "
        f"(ratio {per_1w / per_direct:.3f}, difference {1e3 * (per_1w - per_direct):+.1f} ms per "
        f"task); sweep wall time outside the worker's run_cell {1e3 * outside:.1f} ms per task "
        f"({100 * outside / per_jn:.2f} % of a JN1015 run, ratio {outside / per_direct:.3f} to a "
        f"100 s run); Dask 2 workers {1e3 * med[('overhead', '2w')] / k:.1f} ms per run; same "
        f"records: {same[('overhead', '1w')] and same[('overhead', '2w')]}"
    )
