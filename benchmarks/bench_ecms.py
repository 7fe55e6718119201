"""ECMS / DP timings on scenario 1 (3600 s), each with a ratio against a baseline of this run.

Nothing is asserted; figures are for reading. FASTSim 3 is an optional anchor.
"""

from __future__ import annotations

import time
import tracemalloc


def _t(fn, repeat=1):  # type: ignore[no-untyped-def]
    """Best wall time of ``repeat`` calls (the machine is shared) and the last result."""
    best = float("inf")
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    import numpy as np

    from hev_ecms_ros.core import ems as ecms
    from hev_ecms_ros.core.cycles import observed
    from hev_ecms_ros.core.ems import dp_table_bytes, solve_dp
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.scenario import scenario_cycle
    from hev_ecms_ros.core.scenario.run import run_scenario

    pt = Powertrain(load_vehicle_params())
    p = ecms.load_ecms_params()
    c = observed(scenario_cycle(1, road="closed"))
    d = pt.demand(c.speed, c.accel, c.slope)
    sol = ecms.solve_beta_opt(pt, d, 0.70, p.ecms)
    beta = sol.beta
    t_fix, run = _t(lambda: ecms.simulate_fixed_beta(pt, d, 0.70, beta), 3)
    t_fast, _ = _t(lambda: ecms.simulate_fixed_beta(pt, d, 0.70, beta, validate=False), 3)
    t_naive, (mt, _, _) = _t(lambda: ecms.simulate_per_sample(pt, d, 0.70, lambda k, s: beta))
    print(
        f"fixed-beta 3600 s run (closed road, beta_opt): {t_fix * 1e3:.1f} ms with the full-"
        f"table check, {t_fast * 1e3:.1f} ms without (target 50 ms); per-sample loop (Plant + "
        f"full table per sample) {t_naive * 1e3:.0f} ms; ratio {t_fix / t_naive:.3f}; same "
        f"choices: {bool(np.array_equal(mt, run.motor_torque))}; rounds {run.iterations}"
    )
    cf = observed(scenario_cycle(1))
    df = pt.demand(cf.speed, cf.accel, cf.slope)
    bf = ecms.solve_beta_opt(pt, df, 0.70, p.ecms).beta
    t_flat, runf = _t(lambda: ecms.simulate_fixed_beta(pt, df, 0.70, bf), 3)
    t_flat_naive, _ = _t(lambda: ecms.simulate_per_sample(pt, df, 0.70, lambda k, s: bf))
    print(
        f"fixed-beta 3600 s run (flat): {t_flat * 1e3:.1f} ms; per-sample loop "
        f"{t_flat_naive * 1e3:.0f} ms; ratio {t_flat / t_flat_naive:.3f}; rounds {runf.iterations}"
    )
    t_sol, sol = _t(lambda: ecms.solve_beta_opt(pt, d, 0.70, p.ecms))
    print(
        f"beta_opt solve: {t_sol:.2f} s (target 1 s), {sol.evaluations} runs, ratio to one "
        f"fixed run {t_sol / t_fix:.1f}; beta {sol.beta:.5f} terminal SoC "
        f"{100 * sol.terminal_soc:.4f} %"
    )
    t_pred, _r = _t(lambda: run_scenario(c, pt, "predictive", horizon_s=900.0))
    print(
        f"predictive run H=900: {t_pred:.2f} s (target 2 s), ratio to beta_opt solve "
        f"{t_pred / t_sol:.2f}"
    )
    t_dp, _dpr = _t(lambda: solve_dp(pt, d, 0.70, p.dp))
    tracemalloc.start()  # a second run: tracemalloc slows allocation-heavy code several-fold
    solve_dp(pt, d, 0.70, p.dp)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(
        f"DP {p.dp.soc_step * 100:g} %-SoC grid [{p.dp.soc_min}, {p.dp.soc_max}], "
        f"{p.dp.n_candidates} candidates: {t_dp:.2f} s (target 15 s), ratio to the "
        f"per-sample ECMS loop {t_dp / t_naive:.1f}; peak memory (tracemalloc, separate run) "
        f"{peak / 1e6:.1f} MB "
        f"(cost-to-go table {dp_table_bytes(c.n_samples, p.dp) / 1e6:.1f} MB)"
    )
    fs = _fastsim_seconds(c.speed)
    if isinstance(fs, str):
        print(f"FASTSim 3 anchor: not run ({fs})")
    else:
        best, version = fs
        ours = t_fix / c.n_samples
        theirs = best / c.n_samples
        print(
            f"FASTSim {version} anchor (2016 Prius, same speed trace, flat, its own HEV "
            f"controller): {best * 1e3:.1f} ms for {c.n_samples} s; our time per simulated "
            f"second over FASTSim's: fixed-beta ECMS {ours / theirs:.2f}, predictive run "
            f"{(t_pred / c.n_samples) / theirs:.1f}, DP {(t_dp / c.n_samples) / theirs:.0f}"
        )


_ANCHOR = """
import json, sys, time
import numpy as np
import fastsim as fsim
speed = np.load(sys.argv[1])
veh = fsim.Vehicle.from_resource("2016_TOYOTA_Prius_Two.yaml")
cyc = fsim.Cycle.from_dict({"time_seconds": list(np.arange(speed.size, dtype=float)),
                            "speed_meters_per_second": list(speed)})
sp = fsim.SimParams.default().to_dict()
sp["trace_miss_opts"] = "Allow"
sp = fsim.SimParams.from_dict(sp)
times = []
for _ in range(3):
    sd = fsim.SimDrive(veh, cyc, sp)
    t = time.perf_counter(); sd.walk(); times.append(time.perf_counter() - t)
print(json.dumps({"best_s": min(times), "version": getattr(fsim, "__version__", "3")}))
"""


def _fastsim_seconds(speed):  # type: ignore[no-untyped-def]
    """FASTSim 3 wall time over ``speed`` (best of 3), or a reason string.

    fastsim is a benchmark-only dependency: used from this interpreter if importable, else from
    the interpreter named by $FASTSIM_PYTHON (e.g. a throwaway venv with ``pip install
    fastsim``), run as a subprocess.
    """
    import importlib.util
    import json
    import os
    import subprocess
    import sys
    import tempfile

    import numpy as np

    if importlib.util.find_spec("fastsim"):
        python = sys.executable
    else:
        python = os.environ.get("FASTSIM_PYTHON", "")
    if not python:
        return "fastsim not importable here and $FASTSIM_PYTHON not set"
    with tempfile.TemporaryDirectory() as tmp:
        np.save(os.path.join(tmp, "speed.npy"), np.asarray(speed))
        script = os.path.join(tmp, "anchor.py")
        with open(script, "w", encoding="utf-8") as fh:
            fh.write(_ANCHOR)
        try:
            out = subprocess.run(
                [python, script, os.path.join(tmp, "speed.npy")],
                capture_output=True,
                text=True,
                timeout=600,
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            return f"fastsim run failed: {exc}"
    if out.returncode != 0:
        return f"fastsim run failed: {out.stderr.strip().splitlines()[-1:]}"
    data = json.loads(out.stdout.strip().splitlines()[-1])
    return float(data["best_s"]), str(data["version"])
