"""`hev-ecms launch (--scenario N [--road flat|closed|pass|descent|rolling] | --bag PATH |
--live [--fix TOPIC] [--vel TOPIC]) --horizon 900 [--lockstep | --rate R] [--record DIR
[--sim-time-log] [--max-bag-size BYTES] [--max-bag-duration S]] [--seed S] [--namespace NS]
[--params-file FILE] [--timeout S] [--foxglove [PORT]] [--foxglove-host HOST] [--nodes N,...]
[--compose] [--ros-args ARGS...]`: run the node graph as separate processes
(hev_ecms_ros.launcher), or with ``--compose`` in one process (hev_ecms_ros.nodes.container:
every node in one rclpy context and executor, as a ROS 2 component container; the same topics,
handshake, results and recording, about a third of the memory; ``exit codes:`` then has one
entry, ``container=<code>``, the replay's code or 1 when a node failed).
``--scenario N`` plays bags/scenario<N> (flat, the default) or bags/scenario<N>_<road>
(``--road closed`` or a hilly route). ``--foxglove`` also serves the graph to Foxglove
(nodes/foxglove_bridge.py); ``--nodes`` starts only some nodes (the rest run on another host,
README "The graph on two machines"; without the replay the launch runs until SIGINT).
``--live`` runs the graph without the replay on the system clock, fed by a GNSS receiver
driver's NavSatFix and TwistStamped (``--fix`` / ``--vel``: its topics, e.g. nmea_navsat_driver's
``fix`` and ``vel``; default the graph's gnss/fix and gnss/vel), until SIGINT (Ctrl-C), on the
user's ROS_DOMAIN_ID (default 0, where a driver started without one publishes).
``--max-bag-size`` / ``--max-bag-duration`` split the recording into several files as
``ros2 bag record`` does (recorder_node's parameters of the same names).

After the run it prints the paths and exit codes, then the summary of the recording
(``hev_ecms_ros.recording.summarize_recording``) when one was written. Exit code 0 only when
every node exited 0 and the recording is complete with at least one simulated sample; 1 when the
run failed (a node died or failed to start, a stall, ``--timeout``, an incomplete recording, one
without a simulated sample: the failing node's last error lines and its log are printed); 2 when
the input was refused before anything started (arguments, bag, config, a domain another graph
uses).
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from hev_ecms_ros.commands.options import add_road_argument, unused_preview
from hev_ecms_ros.launcher import EXIT_FAILED, EXIT_OK, EXIT_REFUSED


def print_summary(result: Any, uses_preview: bool = False) -> str | None:
    """Default on_finished hook: paths, exit codes, what failed, then the scenario summary if
    recorded (with ``uses_preview``, a strategy that plans over a route preview, a ``route
    preview:`` line: the route file or the bag's own road the ecms node planned over, its
    length against the recorded drive's). Returns what is wrong with the recording
    (:func:`recording_failure`), None when it is complete."""
    from hev_ecms_ros.recording import format_summary as fmt
    from hev_ecms_ros.recording import read_recording, summary
    from hev_ecms_ros.supervisor import last_error_lines, stack_dump_lines

    print(f"bag:        {result.bag if result.bag is not None else 'none (live)'}")
    print(f"recording:  {result.recording}")
    where = f"ROS_DOMAIN_ID={result.domain_id}" + (
        f", namespace {result.namespace}" if result.namespace else ""
    )
    print(f"logs:       {result.log_dir}  ({where})")
    print(f"wall time:  {result.wall_time_s:.1f} s")
    print("exit codes: " + ", ".join(f"{k}={v}" for k, v in result.returncodes.items()))
    if result.composed:
        print(f"composed:   {', '.join(result.composed)} in one process (container)")
    for node, sig in result.escalations.items():
        print(f"stopping:   {node} did not stop on SIGINT: {sig} was needed (see its log)")
        dump = stack_dump_lines(result.log(node))
        if dump:  # where it was stuck (the SIGUSR1 dump before the SIGTERM)
            print(f"  {node} stacks at the last dump in {result.log(node)}:")
            for line in dump:
                print(f"    {line}")
    if result.failure is not None:
        print(f"FAILED:     {result.failure}")
        if result.detect_s is not None:
            at = result.detect_epoch_s
            when = f" (at {at:.3f} s epoch)" if at is not None else ""
            print(f"detected:   {result.detect_s:.1f} s after the launch{when}")
        if result.failed_node is not None:
            log = result.log(result.failed_node)
            print(f"  {result.failed_node} log {log}, last lines:")
            for line in last_error_lines(log):
                print(f"    {line}")
    if result.recording is None or not (result.recording / "metadata.yaml").exists():
        return "the recording was not written"
    try:
        run = read_recording(result.recording)
        s = summary(run)
    except ValueError as exc:
        print(f"recording:  unreadable or empty: {exc}")
        return "the recording is unreadable or empty (see above)"
    print(fmt(s, title=f"recording {result.recording}"))
    if uses_preview and run.speed.size:
        print(f"route preview: {_route_coverage(run)}")
    return recording_failure(s)


def _route_coverage(run: Any) -> str:
    """``FILE, 2.50 km (drive 6.00 km; past 2.50 km the level road)``: the route preview as the
    graph reported it on /diagnostics (the replay's ``route_preview``, ``SOURCE: LENGTH m``:
    what it published; the ecms node's ``route_preview_m``: the length of the preview it
    planned over) against the road the recorded drive travelled (its last demand's distance,
    the road driven across a dropout included)."""
    from hev_ecms_ros.core.cycles import preview_coverage, travelled_distance

    published = run.diagnostics.get("replay_node", {}).get("route_preview")
    received = run.diagnostics.get("ecms_node", {}).get("route_preview_m")
    source = published.rsplit(": ", 1)[0] if published else "no replay_node route_preview"
    if received is None:
        return f"{source}: not received by ecms_node (none in its /diagnostics)"
    # as the ecms node looks the preview up: the demand's distance (a dropout adds the road
    # driven across it); the speeds integrated in a recording whose demand has none
    drive_m = float(run.travelled[-1]) if run.travelled.size else math.nan
    if not math.isfinite(drive_m):
        drive_m = float(travelled_distance(run.speed, run.dt)[-1])
    return f"{source}, {preview_coverage(float(received), drive_m)}"


def recording_failure(s: Any) -> str | None:
    """What makes a recording's summary ``s`` (``recording.Summary``) a failed run, or None: no
    simulated sample at all (nothing reached the plant), or a sample without its split, gear,
    battery or fuel message."""
    if s.samples == 0:
        skipped = f", {s.skipped} skipped by the history node" if s.skipped else ""
        return (
            f"the recording has 0 simulated samples{skipped}: no GNSS sample was simulated "
            "(see history_node's log and the counters above)"
        )
    if not s.complete:
        return "the recording is incomplete (see the summary above)"
    return None


def _cmd_launch(args: argparse.Namespace) -> int:
    from hev_ecms_ros.domain import DomainInUse
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import launch

    if args.rate is not None and args.lockstep:
        raise ValueError("--lockstep and --rate exclude each other")
    if args.road is not None and args.bag is not None:
        raise ValueError("--road selects a scenario's bag; a --bag carries its own road")
    if args.road is not None and args.live:
        raise ValueError("--road selects a scenario's bag; a --live run is on the road it drives")
    if args.live and (args.rate is not None or args.lockstep):
        raise ValueError("--live runs on the system clock: --lockstep and --rate pace a replay")
    lockstep = args.rate is None
    failure: dict[str, str | None] = {"recording": "the run did not finish"}
    split = [
        *(["--max-bag-size", str(args.max_bag_size)] if args.max_bag_size else []),
        *(["--max-bag-duration", str(args.max_bag_duration)] if args.max_bag_duration else []),
    ]
    if split and args.nodes and "recorder_node" not in args.nodes:
        raise ValueError("--max-bag-size / --max-bag-duration split the recording of recorder_node")

    def finished(result: Any) -> None:
        failure["recording"] = print_summary(result, options.uses_preview)

    try:
        options = LaunchOptions(
            bag=args.bag,
            scenario=args.scenario,
            road=args.road or "flat",
            horizon_s=args.horizon,
            lockstep=lockstep,
            rate=1.0 if args.rate is None else args.rate,
            record=args.record,
            seed=args.seed,
            strategy=args.strategy,
            route=args.route,
            log_dir=args.log_dir,
            namespace=args.namespace,
            params_file=args.params_file,
            ros_args=args.ros_args or [],
            run_timeout_s=args.timeout,
            sim_time_log=args.sim_time_log,
            foxglove_port=args.foxglove,
            foxglove_host=args.foxglove_host,
            nodes=[n.strip() for n in args.nodes.split(",")] if args.nodes else None,
            node_args={"recorder_node": split} if split else None,
            live=args.live,
            fix_topic=args.fix,
            vel_topic=args.vel,
            compose=args.compose,
            background_nice=args.background_nice,
        )
        if args.route is not None and not options.uses_preview:
            print(f"route_preview: {unused_preview(_strategy_name(options.strategy))}")
        result = launch(options, on_finished=finished)
    except DomainInUse as exc:
        print(f"hev-ecms launch: refused: {exc}")
        return EXIT_REFUSED
    if not result.ok:
        return EXIT_FAILED
    if result.recording is not None and failure["recording"] is not None:
        print(f"FAILED:     {failure['recording']}")
        return EXIT_FAILED
    return EXIT_OK


def _strategy_name(strategy: str | None) -> str:
    """The ecms node's update law: ``strategy``, else its default (config/nodes.yaml)."""
    if strategy is not None:
        return strategy
    from hev_ecms_ros.nodes.params import node_defaults

    return str(node_defaults("ecms_node").get("strategy", "predictive"))


def _non_negative(kind: type[int] | type[float]) -> Any:
    """An argparse type: a finite number of ``kind`` >= 0."""

    def parse(text: str) -> int | float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not (value >= 0 and value != float("inf")):
            raise argparse.ArgumentTypeError(f"must be >= 0 (0: no split), got {text}")
        return value

    return parse


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("launch", help="run the ROS 2 node graph on a scenario or bag")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", type=int, choices=(1, 2), help="play bags/scenario<N>")
    src.add_argument("--bag", help="play this rosbag2 directory or .mcap file")
    src.add_argument(
        "--live",
        action="store_true",
        help="no replay: a GNSS driver's topics feed the graph on the system clock until Ctrl-C",
    )
    p.add_argument(
        "--background-nice",
        type=int,
        default=None,
        metavar="N",
        help="nice(1) increment of the predictor, plant, recorder and Foxglove bridge processes "
        "(default 10 with --live, else 0; not with --compose: one process)",
    )
    p.add_argument(
        "--fix",
        default=None,
        metavar="TOPIC",
        help="--live: the driver's NavSatFix (default the graph's gnss/fix)",
    )
    p.add_argument(
        "--vel",
        default=None,
        metavar="TOPIC",
        help="--live: its TwistStamped (default the graph's gnss/vel)",
    )
    add_road_argument(
        p, None, "the --scenario bag (flat: bags/scenario<N>, default; other roads: <N>_<road>)"
    )
    p.add_argument(
        "--horizon", type=float, default=900.0, help="prediction horizon H in s (default 900)"
    )
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="lock-step replay (default)")
    mode.add_argument("--rate", type=float, default=None, help="timed replay at R x real time")
    p.add_argument(
        "--record",
        default=None,
        help="recording directory (must not exist; default out/runs/<bag>_<n>, --live: "
        "out/runs/live_<n>, the first n not taken)",
    )
    p.add_argument(
        "--sim-time-log",
        action="store_true",
        help="recorder: log times = sim time (the driving timeline), not wall receive time",
    )
    p.add_argument(
        "--max-bag-size",
        type=_non_negative(int),
        default=None,
        metavar="BYTES",
        help="split the recording when a file reaches BYTES (0: no split; ros2 bag record's)",
    )
    p.add_argument(
        "--max-bag-duration",
        type=_non_negative(float),
        default=None,
        metavar="S",
        help="split the recording when a file spans more than S s of log time (0: no split)",
    )
    p.add_argument("--seed", type=int, default=None, help="predictor seed (-p seed:=S)")
    p.add_argument(
        "--strategy",
        default=None,
        help="the ecms node's update law (-p strategy:=NAME; default its own, predictive): "
        "one of core.onboard.ONBOARD_STRATEGIES",
    )
    p.add_argument(
        "--route",
        default=None,
        metavar="FILE",
        help="route preview (GPX, TCX, or CSV of distance or lat/lon with altitude) the replay "
        "publishes once on the latched /hev/route_preview (for a lookahead strategy compared "
        "with the bag's road first: a route_check: line, the run goes on); a lookahead "
        "strategy without it plans over the bag's own road",
    )
    p.add_argument("--log-dir", default=None, help="per-node log files (default: a temp dir)")
    p.add_argument("--timeout", type=float, default=None, help="give up after S s (exit 1)")
    p.add_argument(
        "--namespace",
        default=None,
        help="run every node in this namespace (one vehicle per namespace; /clock follows)",
    )
    p.add_argument("--params-file", default=None, help="ROS params file passed to every node")
    p.add_argument(
        "--foxglove",
        type=int,
        nargs="?",
        const=8765,
        default=None,
        metavar="PORT",
        help="serve the graph to Foxglove on ws://HOST:PORT (default port 8765; off by default)",
    )
    p.add_argument(
        "--foxglove-host",
        default="127.0.0.1",
        help="address the Foxglove bridge binds (default 127.0.0.1)",
    )
    p.add_argument(
        "--nodes",
        default=None,
        help="start only these comma-separated nodes (the others run on another host)",
    )
    p.add_argument(
        "--compose",
        action="store_true",
        help="every node in one process (one rclpy context and executor; exit codes: container)",
    )
    p.add_argument(
        "--ros-args",
        nargs=argparse.REMAINDER,
        default=[],
        help="everything after it goes to every node's --ros-args (e.g. -r gnss/fix:=/fix)",
    )
    p.set_defaults(func=_cmd_launch)
