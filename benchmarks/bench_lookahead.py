"""One look-ahead plan (``ems.lookahead.plan_lookahead``) over a 900 s horizon, compiled
(numba) against the numpy reference, both measured in this run.

The plan: scenario 1 on the descent route (config/routes.yaml), the true speed of its first
900 s placed on the route's own preview from 70 % SoC, the SoC grid of ``lookahead.soc_step``
and the ``lookahead.n_candidates`` torques (config/ecms.yaml; ``--soc-step S`` and
``--n-candidates N`` replace them, to time the plans the closed-loop criterion there compares).
Compiled: the median of several calls (code loaded by one call before);
numpy: one call (the reference is slow). Prints both, the ratio numpy / numba, the compiled
calls' median CPU time of this process (on a shared machine the wall time also holds the
waits for a core) and the load average; the goal of the look-ahead plan is stated beside the
figure, nothing is asserted.

``--plan-steps M [M ...]``: instead, the study of a coarser plan step. The same plan with the
speed ahead averaged over blocks of M samples (each block's mean speed, so the distance at every
block's end is the 1 s trace's) and a time step of M s, on the benchmark's case and on plans
started elsewhere (later on ``pass``, on ``rolling``, scenario 2), compiled: per case and M the
median CPU time, the planned fuel and its change against M = 1, β̂ and the largest difference
of the planned SoC from the 1 s plan's along distance. ``--soc-steps S [S ...]`` adds SoC grids
of step S to the study (each with every plan step; the reference plan stays the 1 s plan on the
configured grid). The plan's own fuel is what this study compares; the grid in config/ecms.yaml
(``lookahead``) is chosen by the closed loop instead, since that fuel is a few engine-on
samples and moves by whole samples with the grid.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import replace
from typing import Any

GOAL_S = 0.030  # one plan over 900 s, compiled


# (scenario, road, first sample, SoC now): the benchmark's plan first, the criterion's case
CASES = ((1, "descent", 0, 0.7), (1, "pass", 0, 0.7), (1, "pass", 900, 0.6),
         (1, "rolling", 300, 0.65), (2, "pass", 600, 0.55))  # fmt: skip


def block_mean(speed: Any, m: int) -> Any:
    """The speed trace on a step of m samples: the first sample, then the mean of each block of
    m samples that follows it (travelled_distance of it at step m·dt is the 1 s trace's at every
    block's end); a last partial block is left out."""
    import numpy as np

    v = np.asarray(speed, dtype=np.float64)
    nb = (v.size - 1) // m
    return np.concatenate((v[:1], v[1 : nb * m + 1].reshape(nb, m).mean(axis=1)))


def plan_steps(steps: list[int], soc_steps: list[float]) -> None:
    from dataclasses import replace

    from hev_ecms_ros.core.cycles import RoutePreview, observed, travelled_distance
    from hev_ecms_ros.core.ems import kernels, load_ecms_params
    from hev_ecms_ros.core.ems.lookahead import plan_lookahead
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.scenario import scenario_cycle

    os.environ[kernels.ENV] = "numba"
    pt = Powertrain(load_vehicle_params())
    p0 = load_ecms_params()
    grids = [p0.lookahead.soc_step, *[g for g in soc_steps if g != p0.lookahead.soc_step]]
    for scenario, road, start, soc in CASES:
        c = observed(scenario_cycle(scenario, road=road))
        preview = RoutePreview.from_cycle(c)
        d0 = float(travelled_distance(c.speed, c.dt)[start])
        r1 = None
        for g in grids:
            p = replace(p0, lookahead=replace(p0.lookahead, soc_step=g))
            for m in sorted({1, *steps}):
                v = block_mean(c.speed[start : start + 900], m)
                cpu = []
                for _ in range(4):
                    c0 = time.process_time()
                    try:
                        r = plan_lookahead(pt, p, v, c.dt * m, soc, 0.7, preview, d0)
                    except ValueError as e:  # no admissible plan on this grid
                        r = None
                        print(f"scenario {scenario} on {road} from {start} s, grid {g:g}, step "
                              f"{m * c.dt:g} s: {e}")  # fmt: skip
                        break
                    cpu.append(time.process_time() - c0)
                if r is None:
                    continue
                r1 = r if r1 is None else r1
                _print_plan(scenario, road, start, soc, g, m * c.dt, cpu, r, r1)
    load = os.getloadavg()
    print(f"(load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})")


def _print_plan(
    scenario: int, road: str, start: int, soc: float, grid: float, step: float,
    cpu: list[float], r: Any, r1: Any,
) -> None:  # fmt: skip
    import numpy as np

    ref = r1.reference
    soc_m = np.interp(ref.distance, r.reference.distance, r.reference.soc)
    print(
        f"scenario {scenario} on {road} from {start} s, SoC {100 * soc:.0f} %, grid "
        f"{grid:g}, step {step:g} s: CPU {1e3 * statistics.median(cpu[1:]):.1f} ms, planned fuel "
        f"{r.fuel_energy / 1e3:.1f} kJ ({100 * (r.fuel_energy / r1.fuel_energy - 1):+.2f} "
        f"%), beta_hat {r.beta_hat:.4f} ({r.beta_hat - r1.beta_hat:+.4f}), planned SoC "
        f"off the reference plan by <= {100 * np.max(np.abs(soc_m - ref.soc)):.2f} pp"
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks lookahead")
    ap.add_argument(
        "--plan-steps", type=int, nargs="+", metavar="M",
        help="study plan steps of M samples instead (the speed averaged over M samples)",
    )  # fmt: skip
    ap.add_argument(
        "--soc-steps", type=float, nargs="+", metavar="S", default=[],
        help="with --plan-steps: also study SoC grids of step S (fractions)",
    )  # fmt: skip
    ap.add_argument(
        "--soc-step", type=float, metavar="S",
        help="the plan's SoC grid instead of lookahead.soc_step (a fraction)",
    )  # fmt: skip
    ap.add_argument(
        "--n-candidates", type=int, metavar="N",
        help="the plan's motor-torque grid instead of lookahead.n_candidates",
    )  # fmt: skip
    args = ap.parse_args(argv or [])
    if args.soc_steps and not args.plan_steps:
        ap.error("--soc-steps: only with --plan-steps (e.g. --plan-steps 1 2)")
    if args.plan_steps:
        if args.soc_step is not None or args.n_candidates is not None:
            ap.error("--soc-step / --n-candidates: not with --plan-steps (use --soc-steps)")
        if min(args.plan_steps) < 1:
            ap.error("--plan-steps: each step is a whole number of samples >= 1")
        if args.soc_steps and not all(0.0 < g < 0.3 for g in args.soc_steps):
            ap.error("--soc-steps: each step is a SoC fraction in (0, 0.3)")
        plan_steps(args.plan_steps, args.soc_steps)
        return
    from hev_ecms_ros.core.cycles import RoutePreview, observed
    from hev_ecms_ros.core.ems import kernels, load_ecms_params
    from hev_ecms_ros.core.ems.lookahead import plan_lookahead
    from hev_ecms_ros.core.powertrain import Powertrain, load_vehicle_params
    from hev_ecms_ros.core.scenario import scenario_cycle

    pt = Powertrain(load_vehicle_params())
    p = load_ecms_params()
    la = replace(
        p.lookahead,
        soc_step=p.lookahead.soc_step if args.soc_step is None else args.soc_step,
        n_candidates=p.lookahead.n_candidates if args.n_candidates is None else args.n_candidates,
    )
    if not 0.0 < la.soc_step < 0.3 or la.n_candidates < 3:
        ap.error("--soc-step: a SoC fraction in (0, 0.3); --n-candidates: at least 3")
    if (p.ecms.n_candidates - 1) % (la.n_candidates - 1):
        ap.error(
            f"--n-candidates: {la.n_candidates} is not a subset of the ECMS's "
            f"{p.ecms.n_candidates} torques (lookahead.n_candidates in config/ecms.yaml)"
        )
    p = replace(p, lookahead=la)
    c = observed(scenario_cycle(1, road="descent"))
    preview = RoutePreview.from_cycle(c)
    speed = c.speed[:900]

    cpu: list[float] = []

    def plan() -> float:
        t0, c0 = time.perf_counter(), time.process_time()
        plan_lookahead(pt, p, speed, c.dt, 0.7, 0.7, preview, 0.0)
        cpu.append(time.process_time() - c0)
        return time.perf_counter() - t0

    old = os.environ.get(kernels.ENV)
    try:
        os.environ[kernels.ENV] = "numba"
        plan()  # load the compiled code
        fast = [plan() for _ in range(7)]
        cpu_med = statistics.median(cpu[1:])
        os.environ[kernels.ENV] = "numpy"
        ref = plan()
    finally:
        if old is None:
            os.environ.pop(kernels.ENV, None)
        else:
            os.environ[kernels.ENV] = old
    med = statistics.median(fast)
    load = os.getloadavg()
    print(
        f"look-ahead plan, 900 s horizon, SoC grid {la.soc_step:g}, {la.n_candidates} "
        f"candidates: compiled median "
        f"{1e3 * med:.1f} ms (min {1e3 * min(fast):.1f}, max {1e3 * max(fast):.1f}, 7 calls), "
        f"CPU {1e3 * cpu_med:.1f} ms; numpy reference {ref:.2f} s, ratio {ref / med:.0f}x; "
        f"goal <= {1e3 * GOAL_S:.0f} ms "
        f"compiled: {'met' if med <= GOAL_S else 'missed'} "
        f"(load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})"
    )


if __name__ == "__main__":
    main()
