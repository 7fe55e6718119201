"""ros2 launch hev_ecms_ros hev_graph.launch.py bag:=<dir> [horizon_s:=900.0] [lockstep:=true]
[rate:=1.0] [record:=<dir>] [namespace:=<ns>] [strategy:=<law>] [route:=<file>]

The node graph for a full ROS 2 Jazzy install (launch, launch_ros): every node its own process,
parameters from the installed config/nodes.yaml, and the same start-up handshake as
`hev-ecms launch` (hev_ecms_ros.graph.node_parameters: every node waits until each of its
publishers has matched the consumers started and each subscription its publisher, the replay
plays only when every node reported ready). ``namespace`` puts the whole vehicle into one
namespace (topics are relative; /clock is remapped into it). ``strategy`` and ``route`` are
`hev-ecms launch --strategy/--route`: the ecms node's update law (empty: the node's default), and
a route file the replay publishes once on /hev/route_preview; without a route, a strategy that
plans over a preview gets the bag's own road (the replay's ``route_preview``), as the launcher
decides (hev_ecms_ros.launch_options.LaunchOptions). Without ros2launch (the PyPI
wheels) use `hev-ecms launch`, which does the same from hev_ecms_ros.launcher. The imports are
guarded so that this file can be compiled and imported where launch is absent.
"""

from __future__ import annotations

import os
from pathlib import Path

try:  # launch / launch_ros exist only on a full ROS 2 install
    from launch.actions import (
        DeclareLaunchArgument,
        EmitEvent,
        OpaqueFunction,
        RegisterEventHandler,
    )
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node
    from launch_ros.substitutions import FindPackageShare

    from launch import LaunchDescription

    HAVE_LAUNCH = True
except ImportError:  # pragma: no cover - depends on the installation
    HAVE_LAUNCH = False

PACKAGE = "hev_ecms_ros"
PROCESSING_NODES = ("history_node", "predictor_node", "ecms_node", "plant_node")
# the launcher's wait between "every node ready" and the first sample (s): none, the handshake
# covers every publisher -> consumer pair (hev_ecms_ros.launcher.READY_SETTLE_S)
READY_SETTLE_S = 0.0


def _graph(context):  # type: ignore[no-untyped-def]
    from hev_ecms_ros.graph import ECMS, RECORDER, REPLAY, node_parameters
    from hev_ecms_ros.launch_options import LaunchOptions
    from hev_ecms_ros.launcher import FASTDDS_PROFILES_ENV, check_route, discovery_profile

    share = FindPackageShare(PACKAGE).find(PACKAGE)
    params = os.path.join(share, "config", "nodes.yaml")
    # Fast DDS discovery timing of the graph, as `hev-ecms launch` sets it (launcher.graph_env;
    # not when the user has a profile of their own or another RMW)
    base = dict(os.environ)
    base.setdefault("HEV_ECMS_CONFIG_DIR", os.path.join(share, "config"))
    profile = discovery_profile(base)
    env = {FASTDDS_PROFILES_ENV: str(profile)} if profile is not None else {}
    value = {
        k: LaunchConfiguration(k).perform(context)
        for k in (
            "bag",
            "horizon_s",
            "lockstep",
            "rate",
            "record",
            "namespace",
            "strategy",
            "route",
        )
    }
    # the launcher's checks and its rule for the preview (a bad strategy or a live-only
    # combination: ValueError before any process starts)
    options = LaunchOptions(
        bag=value["bag"],
        horizon_s=float(value["horizon_s"]),
        strategy=value["strategy"] or None,
        route=value["route"] or None,
    )
    # a bad route file: one line now, before any process; the preview against the bag's road
    # (the launcher's check): its route_check: line, the run goes on
    check = check_route(options, Path(value["bag"]) if value["bag"] else None)
    if check is not None:
        print(check.line, flush=True)
    ns = value["namespace"].strip("/")
    remap = [("/clock", f"/{ns}/clock")] if ns else []
    started = (REPLAY, *PROCESSING_NODES, *((RECORDER,) if value["record"] else ()))
    handshake = node_parameters(started)
    # use_sim_time: each node's own default (HevNode.USES_SIM_TIME; the nodes that key on
    # message stamps do not subscribe /clock)
    common = {"horizon_s": float(value["horizon_s"])}

    def node(name, extra):  # type: ignore[no-untyped-def]
        p = {k: v for k, v in handshake[name].items() if v}
        return Node(
            package=PACKAGE,
            executable=name,
            name=name,
            namespace=ns or None,
            parameters=[params, {**common, **p, **extra}],
            remappings=remap,
            additional_env=env,
            output="screen",
        )

    per_node = {name: {} for name in PROCESSING_NODES}
    if options.strategy is not None:
        per_node[ECMS] = {"strategy": options.strategy}
    actions = [node(name, per_node[name]) for name in PROCESSING_NODES]
    if value["record"]:
        actions.append(node(RECORDER, {"output": value["record"]}))
    replay = node(
        REPLAY,
        {
            "bag": value["bag"],
            "lockstep": value["lockstep"].lower() == "true",
            "rate": float(value["rate"]),
            "start_delay_s": READY_SETTLE_S,
            "route": str(Path(options.route).resolve()) if options.route is not None else "",
            "route_preview": options.route is None and options.uses_preview,
        },
    )
    actions.append(replay)
    actions.append(
        RegisterEventHandler(
            OnProcessExit(target_action=replay, on_exit=[EmitEvent(event=Shutdown())])
        )
    )
    return actions


def generate_launch_description():  # type: ignore[no-untyped-def]
    if not HAVE_LAUNCH:
        raise RuntimeError("hev_graph.launch.py needs ros2launch (launch, launch_ros)")
    return LaunchDescription(
        [
            DeclareLaunchArgument("bag", description="rosbag2 directory with /gnss topics"),
            DeclareLaunchArgument("horizon_s", default_value="900.0"),
            DeclareLaunchArgument("lockstep", default_value="true"),
            DeclareLaunchArgument("rate", default_value="1.0"),
            DeclareLaunchArgument("record", default_value=""),
            DeclareLaunchArgument("namespace", default_value=""),
            DeclareLaunchArgument(
                "strategy", default_value="", description="the ecms node's update law"
            ),
            DeclareLaunchArgument(
                "route", default_value="", description="route file (GPX, CSV) of the preview"
            ),
            OpaqueFunction(function=_graph),
        ]
    )


__all__ = ["HAVE_LAUNCH", "generate_launch_description"]
