"""Sweep throughput on Dask against calling the core directly, in the same run.

The same cells (JN1015 flat: the two references, ``predictive`` H = 450 s over 4 seeds,
``aecms``) run (a) one after the other in this process through ``sweep.run_cell``, the function
the workers run, and (b) as a sweep (``sweep.run_sweep``: scatter, submit, store, the stochastic
strategy's further seeds after its first) on a LocalCluster of 1 and of 2 worker processes.
Workers and this process are warmed first (imports, powertrain, predictor), so the figures are
steady-state throughput; the cluster start is printed on its own. Printed: runs per second,
the ratios against (a), the overhead per task ((b, 1 worker) − (a)) / cells, and whether every
record (timing aside) is the same. Nothing is asserted; the machine is shared, figures are noisy.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any


def _strip(rec: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in rec.items() if k != "cell_time_s"}
    if "figures" in out:
        out["figures"] = {k: v for k, v in out["figures"].items() if k != "compute_time_s"}
    return out


def main() -> None:
    from hev_ecms_ros.commands.sweep import load_case
    from hev_ecms_ros.core import sweep
    from hev_ecms_ros.core.sweep import cells

    spec = sweep.parse_spec(
        {"cycles": ["jn1015"], "strategies": ["predictive", "aecms"], "horizons": [450], "seeds": 4}
    )
    plan = sweep.make_plan(spec, load_case)
    cells.warm(plan.config_sha)
    direct: dict[str, dict[str, Any]] = {}

    def one(cell: Any) -> None:
        case = plan.cases[cell.case].cycle
        assert case is not None
        direct[cell.key] = cells.run_cell(cell, case, plan.config_sha)

    t0 = time.perf_counter()
    for cell in plan.cells:
        if cell.reference or plan.first_seed(cell):
            one(cell)
    for cell in plan.cells:  # further seeds of the stochastic strategies, as a sweep runs them
        first = None if cell.reference else direct.get(plan.first_of(cell).key)
        if first and first["figures"]["stochastic"] and cell.key not in direct:
            one(cell)
    t_direct = time.perf_counter() - t0
    n = len(direct)
    assert all(r["status"] == "ok" for r in direct.values()), "a benchmark cell failed"
    r_direct = n / t_direct
    print(
        f"in-process (run_cell, one after the other): {n} runs in {t_direct:.2f} s = "
        f"{r_direct:.3f} runs/s ({1e3 * t_direct / n:.0f} ms per run)"
    )
    rates: dict[int, float] = {}
    for workers in (1, 2):
        t0 = time.perf_counter()
        with sweep.dask_client(workers=workers) as client:
            t_start = time.perf_counter() - t0
            client.run(cells.warm, plan.config_sha)
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                run = sweep.run_sweep(plan, Path(tmp), client=client, progress=False)
                t_run = time.perf_counter() - t0
        same = run.ran == n and all(_strip(run.records[k]) == _strip(direct[k]) for k in direct)
        rates[workers] = run.ran / t_run
        line = (
            f"Dask LocalCluster, {workers} worker(s) (start {t_start:.2f} s): {run.ran} runs in "
            f"{t_run:.2f} s = {rates[workers]:.3f} runs/s; ratio to in-process "
            f"{rates[workers] / r_direct:.3f}"
        )
        if workers == 1:
            over = (t_run - t_direct) / n
            line += (
                f"; overhead per task {1e3 * over:+.0f} ms ({100 * over / (t_direct / n):+.1f} % "
                "of a run)"
            )
        else:
            line += f"; speed-up over 1 worker {rates[2] / rates[1]:.2f}x"
        print(line + f"; same records as in-process: {same}")
