"""`hev-ecms demo`: scenario 1 through the ROS 2 node graph in lock-step, recorded, summarised.

Launches every node as its own process (``hev_ecms_ros.launcher``) on ``bags/scenario1`` (the
paper's scenario 1: WLTC3b twice, flat; made on the fly if absent; ``--road closed`` plays
``bags/scenario1_closed``), H = 900 s, lock-step replay, records the run, then reads the
recording and prints the summary (terminal SoC, L/100 km, β updates) and writes the results table
(results.md/.csv, timeseries.csv) and the figures (PNG) into ``--out`` (default out/demo).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path
from typing import Any

from hev_ecms_ros.commands.options import add_road_argument

# Wall time the replay waits for the plant per lock-step sample: a β update (a charge-sustaining
# root search on the predicted cycle) takes a few seconds on a loaded machine.
LOCKSTEP_TIMEOUT_S = 300.0


def run_demo(
    scenario: int = 1,
    horizon_s: float = 900.0,
    out: str | Path = "out/demo",
    bag: str | Path | None = None,
    env: dict[str, str] | None = None,
    road: str = "flat",
) -> tuple[Any, Any, Any]:
    """Launch, record and summarise; returns (LaunchResult, GraphRun, Summary), the last two
    None when the run failed."""
    from hev_ecms_ros import recording as rec
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    out_dir = Path(out)
    recording = out_dir / "recording"
    if recording.exists():
        shutil.rmtree(recording)  # the demo's own output of a previous run
    out_dir.mkdir(parents=True, exist_ok=True)
    options = LaunchOptions(
        bag=bag,
        scenario=None if bag is not None else scenario,
        road=road,
        horizon_s=horizon_s,
        lockstep=True,
        record=recording,
        env=env,
        log_dir=out_dir / "logs",
        node_args={"replay_node": ["--lockstep-timeout-s", str(LOCKSTEP_TIMEOUT_S)]},
    )
    result = launch(options)
    if not result.ok or not (recording / "metadata.yaml").exists():
        return result, None, None
    run = rec.read_recording(recording, name=Path(result.bag or recording).name)
    summ = rec.summary(run)
    rec.write_results(run, summ, out_dir)
    return result, run, summ


def offline_check(bag: str | Path, horizon_s: float, summ: Any) -> str:
    """The offline ``run_scenario`` on the cycle the bag describes, beside the graph's figures."""
    from hev_ecms_ros.bag.gnss import cycle_from_gnss_bag
    from hev_ecms_ros.core.powertrain import Powertrain
    from hev_ecms_ros.core.scenario.run import run_scenario

    off = run_scenario(
        cycle_from_gnss_bag(bag),
        Powertrain(),
        "predictive",
        horizon_s=horizon_s,
        per_sample=True,
    )
    same_beta = tuple(e.beta for e in off.beta_log) == summ.beta
    d_soc = abs(summ.terminal_soc - off.terminal_soc)
    d_fuel = abs(summ.fuel_kg / off.fuel_kg - 1.0) if off.fuel_kg else float("nan")
    return (
        f"offline run_scenario (same core calls, one process): terminal SoC "
        f"{100 * off.terminal_soc:.3f} %, {off.fuel_l_per_100km:.3f} L/100 km; graph vs offline: "
        f"beta sequence {'identical' if same_beta else 'DIFFERENT'}, |dSoC| {d_soc:.1e} "
        f"(float64 SoC on /hev/fuel), fuel rel. diff {d_fuel:.1e}"
    )


def _cmd_demo(args: argparse.Namespace) -> int:
    from hev_ecms_ros.commands import cycles_cmd
    from hev_ecms_ros.recording import format_summary

    # The ground first: the standard cycles against their published figures and the scenario
    # roads' road load (mean tractive force, eq. 8), then the graph run itself.
    cycles_cmd.run(argparse.Namespace(vehicle=None, scenarios=True))
    print()
    if args.road is not None and args.bag is not None:
        raise ValueError("--road selects the scenario's bag; a --bag carries its own road")
    road = args.road or "flat"
    result, _run, summ = run_demo(args.scenario, args.horizon, args.out, args.bag, road=road)
    if summ is None:
        from hev_ecms_ros.commands.launch import print_summary

        print_summary(result)
        return 1
    where = f"bag {args.bag}" if args.bag else f"scenario {args.scenario} ({road} road)"
    title = f"{where}, H = {args.horizon:g} s, lock-step node graph"
    print(format_summary(summ, title))
    codes = ", ".join(f"{k}={v}" for k, v in result.returncodes.items())
    print(f"wall time:     {result.wall_time_s:.1f} s  (exit codes: {codes})")
    print(f"recording:     {result.recording}")
    print(f"results:       {Path(args.out) / 'results.md'}, figures {Path(args.out)}/*.png")
    if not args.no_offline_check:
        print(offline_check(result.bag, args.horizon, summ))
    return 0 if result.ok and summ.complete else 1


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "demo",
        help="run scenario 1 (flat) through the node graph (lock-step), record and summarise",
    )
    p.add_argument("--scenario", type=int, choices=(1, 2), default=1, help="default 1")
    p.add_argument(
        "--horizon", type=float, default=900.0, help="prediction horizon H in s (default 900)"
    )
    p.add_argument(
        "--out", default="out/demo", help="output directory (table, figures, bag; default out/demo)"
    )
    p.add_argument("--bag", default=None, help="play this GNSS bag instead of the scenario's")
    add_road_argument(p, None, "the scenario's bag (default flat, as the paper tests it)")
    p.add_argument(
        "--no-offline-check",
        action="store_true",
        help="skip the offline run_scenario the graph's figures are compared with",
    )
    p.set_defaults(func=_cmd_demo)
