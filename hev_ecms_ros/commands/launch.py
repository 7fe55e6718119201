"""`hev-ecms launch (--scenario N [--road flat|closed] | --bag PATH) --horizon 900
[--lockstep | --rate R] [--record DIR [--sim-time-log]] [--seed S] [--foxglove [PORT]]
[--nodes N,...]`: run the node graph as separate processes (hev_ecms_ros.launcher).
``--foxglove`` also serves the graph to Foxglove (nodes/foxglove_bridge.py); ``--nodes`` starts
only some nodes (the rest run on another host, README "The graph on two machines").
``--scenario N`` plays bags/scenario<N> (flat, the default) or bags/scenario<N>_closed
(``--road closed``).

After the run it prints the paths and exit codes, then the summary of the recording
(``hev_ecms_ros.recording.summarize_recording``) when one was written.
"""

from __future__ import annotations

import argparse
from typing import Any

from hev_ecms_ros.commands.options import add_road_argument


def print_summary(result: Any) -> None:
    """Default on_finished hook: paths, exit codes, then the scenario summary if recorded."""
    from hev_ecms_ros.recording import summarize_recording

    print(f"bag:        {result.bag}")
    print(f"recording:  {result.recording}")
    print(f"logs:       {result.log_dir}  (ROS_DOMAIN_ID={result.domain_id})")
    print(f"wall time:  {result.wall_time_s:.1f} s")
    print("exit codes: " + ", ".join(f"{k}={v}" for k, v in result.returncodes.items()))
    if result.recording is not None and result.recording.exists():
        print(summarize_recording(result.recording))


def _cmd_launch(args: argparse.Namespace) -> int:
    from hev_ecms_ros.launcher import launch

    if args.rate is not None and args.lockstep:
        raise ValueError("--lockstep and --rate exclude each other")
    if args.road is not None and args.bag is not None:
        raise ValueError("--road selects a scenario's bag; a --bag carries its own road")
    lockstep = args.rate is None
    result = launch(
        bag=args.bag,
        scenario=args.scenario,
        road=args.road or "flat",
        horizon_s=args.horizon,
        lockstep=lockstep,
        rate=args.rate or 1.0,
        record=args.record,
        seed=args.seed,
        log_dir=args.log_dir,
        run_timeout_s=args.timeout,
        on_finished=print_summary,
        node_args={"recorder_node": ["--sim-time-log"]} if args.sim_time_log else None,
        foxglove_port=args.foxglove,
        foxglove_host=args.foxglove_host,
        nodes=args.nodes.split(",") if args.nodes else None,
    )
    return 0 if result.ok else 1


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("launch", help="run the ROS 2 node graph on a scenario or bag")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", type=int, choices=(1, 2), help="play bags/scenario<N>")
    src.add_argument("--bag", help="play this rosbag2 directory or .mcap file")
    add_road_argument(
        p, None, "the --scenario bag (flat: bags/scenario<N>, default; closed: <N>_closed)"
    )
    p.add_argument("--horizon", type=float, default=900.0, help="prediction horizon H in s")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="lock-step replay (default)")
    mode.add_argument("--rate", type=float, default=None, help="timed replay at R x real time")
    p.add_argument("--record", default=None, help="recording directory (must not exist)")
    p.add_argument(
        "--sim-time-log",
        action="store_true",
        help="recorder: log times = sim time (the driving timeline), not wall receive time",
    )
    p.add_argument("--seed", type=int, default=None, help="predictor seed (-p seed:=S)")
    p.add_argument("--log-dir", default=None, help="per-node log files (default: a temp dir)")
    p.add_argument("--timeout", type=float, default=None, help="give up after S s of replay")
    p.add_argument(
        "--foxglove",
        type=int,
        nargs="?",
        const=8765,
        default=None,
        metavar="PORT",
        help="serve the graph to Foxglove on ws://HOST:PORT (default port 8765; off by default)",
    )
    p.add_argument("--foxglove-host", default="127.0.0.1", help="address the Foxglove bridge binds")
    p.add_argument(
        "--nodes",
        default=None,
        help="start only these comma-separated nodes (the others run on another host)",
    )
    p.set_defaults(func=_cmd_launch)
