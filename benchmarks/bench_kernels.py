"""Compiled kernels (numba) against the numpy reference, both measured in this run.

Figures: fixed-β 3600 s run (scenario 1, flat and closed road), β_opt solve, predictive run
(H = 900 s), DP (dp.soc_step of config/ecms.yaml), one ecms-node step; each as the best of a few
calls (steady state, compiled code loaded), with the ratio numpy / numba. First-call cost is
reported separately: a fresh process with an empty numba cache (compile) and one with the
cache filled (load). The external anchor: FASTSim 3's HEV on the same speed trace
(``bench_ecms._fastsim_seconds``: fastsim importable here or $FASTSIM_PYTHON, e.g. the
.venv-fastsim of ``make bench``), its time per simulated second against the compiled fixed-β
run's. Nothing is asserted.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

_FIRST_CALL = """
import time, numpy as np
t0 = time.perf_counter()
from hev_ecms_ros.core.ems import simulate_fixed_beta, solve_dp, load_ecms_params, ecms_step
from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
pt = Powertrain(load_vehicle_params())
d = pt.demand(np.linspace(0, 20, 60), np.full(60, 0.3), np.zeros(60))
t1 = time.perf_counter()
simulate_fixed_beta(pt, d, 0.7, 2.8)
ecms_step(pt, pt.demand(10.0, 0.1, 0.0), 0.7, 2.8)
p = load_ecms_params().dp
solve_dp(pt, d, 0.7, p)
t2 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f}")
"""


def _best(fn: Callable[[], Any], repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _first_call(cache_dir: str) -> tuple[float, float]:
    env = dict(os.environ, HEV_ECMS_KERNELS="numba", NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run(
        [sys.executable, "-c", _FIRST_CALL], capture_output=True, text=True, env=env, check=True
    )
    a, b = out.stdout.split()
    return float(a), float(b)


def main() -> None:
    import numpy as np

    from hev_ecms_ros.core import ems
    from hev_ecms_ros.core.cycles import observed
    from hev_ecms_ros.core.ems import kernels
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.scenario import scenario_cycle
    from hev_ecms_ros.core.scenario.run import run_scenario

    with tempfile.TemporaryDirectory() as tmp:
        imp, cold = _first_call(tmp)
        _, warm = _first_call(tmp)
    print(
        f"first call in a fresh process (fixed-beta + node step + DP on 60 s): compile "
        f"{cold:.2f} s with an empty numba cache, {warm:.2f} s with the cache filled "
        f"(imports {imp:.2f} s)"
    )
    pt = Powertrain(load_vehicle_params())
    p = ems.load_ecms_params()
    flat = observed(scenario_cycle(1))
    closed = observed(scenario_cycle(1, road="closed"))
    d_flat = pt.demand(flat.speed, flat.accel, flat.slope)
    d_closed = pt.demand(closed.speed, closed.accel, closed.slope)
    beta = ems.solve_beta_opt(pt, d_flat, 0.70, p.ecms).beta
    step_demand = pt.demand(15.0, 0.3, 0.0)
    cases: list[tuple[str, Callable[[], Any], int, str]] = [
        (
            "fixed-beta 3600 s (flat)",
            lambda: ems.simulate_fixed_beta(pt, d_flat, 0.7, beta, cost=p.ecms.cost),
            5,
            "5 ms",
        ),
        (
            "fixed-beta 3600 s (closed road)",
            lambda: ems.simulate_fixed_beta(pt, d_closed, 0.7, beta, cost=p.ecms.cost),
            5,
            "5 ms",
        ),
        ("beta_opt solve (flat)", lambda: ems.solve_beta_opt(pt, d_flat, 0.7, p.ecms), 2, "20 ms"),
        (
            "predictive run H=900 (flat)",
            lambda: run_scenario(flat, pt, "predictive", horizon_s=900.0),
            1,
            "100 ms",
        ),
        (
            f"DP {100 * p.dp.soc_step:g} %-SoC grid (flat)",
            lambda: ems.solve_dp(pt, d_flat, 0.7, p.dp),
            1,
            "1 s",
        ),
        (
            "one ecms node step (ecms_step)",
            lambda: [ems.ecms_step(pt, step_demand, 0.7, beta) for _ in range(1000)],
            3,
            "-",
        ),
    ]
    measured: dict[str, dict[str, float]] = {}
    for name, fn, repeat, goal in cases:
        times = measured.setdefault(name, {})
        for backend in ("numba", "numpy"):
            os.environ[kernels.ENV] = backend
            fn()  # warm: compiled code loaded, caches filled
            times[backend] = _best(fn, repeat)
        os.environ.pop(kernels.ENV, None)
        scale, unit = (1e3, "ms") if "node step" not in name else (1e3, "us")
        fast, ref = times["numba"] * scale, times["numpy"] * scale
        print(
            f"{name}: numba {fast:.1f} {unit}, numpy {ref:.1f} {unit}, ratio numpy/numba "
            f"{ref / fast:.1f} (goal {goal})" + (" [per step]" if unit == "us" else "")
        )
    print(_fastsim_line(flat.speed, measured["fixed-beta 3600 s (flat)"]["numba"]))
    del np


def _fastsim_line(speed: Any, numba_s: float) -> str:
    """FASTSim 3's HEV on ``speed`` (1 s samples) against the compiled fixed-β run that took
    ``numba_s`` on the same trace, per simulated second."""
    from benchmarks.bench_ecms import _fastsim_seconds

    fs = _fastsim_seconds(speed)
    if isinstance(fs, str):
        return f"FASTSim 3 anchor: not run ({fs})"
    best, version = fs
    n = len(speed)
    ours, theirs = numba_s / n, best / n
    return (
        f"FASTSim {version} anchor (2016 Prius, its own HEV controller, the scenario-1 speed "
        f"trace, {n} s): {best * 1e3:.1f} ms = {theirs * 1e6:.2f} us per simulated s; numba "
        f"fixed-beta (flat) {ours * 1e6:.2f} us per simulated s; ratio FASTSim/numba "
        f"{theirs / ours:.1f} (goal >= 25)"
    )


if __name__ == "__main__":
    main()
