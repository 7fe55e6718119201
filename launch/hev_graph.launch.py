"""ros2 launch hev_ecms_ros hev_graph.launch.py bag:=<dir> [horizon_s:=900.0] [lockstep:=true]
[rate:=1.0] [record:=<dir>]

The node graph for a full ROS 2 Jazzy install (launch, launch_ros): every node its own process,
parameters from the installed config/nodes.yaml. Without ros2launch (the PyPI wheels) use
`hev-ecms launch`, which does the same from hev_ecms_ros.launcher. The imports are guarded so
that this file can be compiled and imported where launch is absent.
"""

from __future__ import annotations

import os

try:  # launch / launch_ros exist only on a full ROS 2 install
    from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
    from launch.conditions import IfCondition, UnlessCondition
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


def generate_launch_description():  # type: ignore[no-untyped-def]
    if not HAVE_LAUNCH:
        raise RuntimeError("hev_graph.launch.py needs ros2launch (launch, launch_ros)")
    params = os.path.join(FindPackageShare(PACKAGE).find(PACKAGE), "config", "nodes.yaml")
    bag = LaunchConfiguration("bag")
    horizon = LaunchConfiguration("horizon_s")
    lockstep = LaunchConfiguration("lockstep")
    rate = LaunchConfiguration("rate")
    record = LaunchConfiguration("record")
    common = [params, {"use_sim_time": True, "horizon_s": horizon}]
    nodes = [
        Node(package=PACKAGE, executable=name, name=name, parameters=common, output="screen")
        for name in PROCESSING_NODES
    ]
    recorder = Node(
        package=PACKAGE,
        executable="recorder_node",
        name="recorder_node",
        parameters=[params, {"use_sim_time": True, "output": record}],
        output="screen",
        condition=UnlessCondition(PythonEq(record, "")),
    )
    replay_params = [
        params,
        {
            "use_sim_time": True,
            "bag": bag,
            "lockstep": lockstep,
            "rate": rate,
            "expected_subscribers": 1,
        },
    ]
    replay = Node(
        package=PACKAGE,
        executable="replay_node",
        name="replay_node",
        parameters=replay_params,
        output="screen",
    )
    stop_when_replay_done = RegisterEventHandler(
        OnProcessExit(target_action=replay, on_exit=[EmitEvent(event=Shutdown())])
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument("bag", description="rosbag2 directory with /gnss topics"),
            DeclareLaunchArgument("horizon_s", default_value="900.0"),
            DeclareLaunchArgument("lockstep", default_value="true"),
            DeclareLaunchArgument("rate", default_value="1.0"),
            DeclareLaunchArgument("record", default_value=""),
            *nodes,
            recorder,
            replay,
            stop_when_replay_done,
        ]
    )


def PythonEq(config, value):  # type: ignore[no-untyped-def]
    """IfCondition-compatible 'config == value' substitution."""
    from launch.substitutions import PythonExpression

    return PythonExpression(["'", config, "' == '", value, "'"])


__all__ = ["HAVE_LAUNCH", "IfCondition", "generate_launch_description"]
