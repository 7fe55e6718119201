"""The node graph's topics: names, message types and QoS, in one place.

Only standard message types (common_interfaces) are used, so ``ros2 topic echo`` and
``ros2 bag`` work on every topic of a full ROS 2 install. Importing this module does not import
rclpy; :func:`qos_profile` and :func:`msg_class` do, on demand.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Topic:
    name: str
    type: str  # ROS 2 type name, e.g. "sensor_msgs/msg/NavSatFix"
    latched: bool  # transient-local durability (late joiners get the last message)
    depth: int
    description: str


CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", False, 100, "sim time from replay")
GNSS_FIX = Topic(
    "/gnss/fix", "sensor_msgs/msg/NavSatFix", False, 1000, "GNSS position; altitude in m"
)
GNSS_VEL = Topic(
    "/gnss/vel",
    "geometry_msgs/msg/TwistStamped",
    False,
    1000,
    "GNSS velocity, ENU frame, m/s",
)
DEMAND = Topic(
    "/hev/demand",
    "std_msgs/msg/Float64MultiArray",
    False,
    1000,
    "one sample: [time_s, speed_mps, accel_mps2, slope_rad]",
)
HISTORY = Topic(
    "/hev/history",
    "std_msgs/msg/Float64MultiArray",
    True,
    10,
    "last 2H s of driving, time x [time_s, speed_mps, accel_mps2, slope_rad]",
)
PREDICTED_CYCLE = Topic(
    "/hev/predicted_cycle",
    "std_msgs/msg/Float64MultiArray",
    True,
    10,
    "predicted H s, time x [time_s, speed_mps, accel_mps2, slope_rad] x a size-1 dim "
    "labelled valid=<0|1>,tries=<n> (the predictor's verdict)",
)
BETA = Topic(
    "/hev/beta",
    "std_msgs/msg/Float64",
    True,
    1000,
    "ECMS equivalence factor β of each sample, published just before its torque split",
)
TORQUE_SPLIT = Topic(
    "/hev/torque_split",
    "sensor_msgs/msg/JointState",
    False,
    1000,
    "names [engine, motor]: effort N·m, velocity rad/s (position empty)",
)
GEAR = Topic(
    "/hev/gear",
    "std_msgs/msg/Float64MultiArray",
    False,
    1000,
    "one sample: [time_s, gear] (the gear of the torque split; 0 = neutral)",
)
BATTERY = Topic(
    "/hev/battery",
    "sensor_msgs/msg/BatteryState",
    False,
    1000,
    "percentage = SoC 0..1, voltage V, current A (< 0 discharging, as in sensor_msgs), "
    "charge Ah, capacity Ah",
)
FUEL = Topic(
    "/hev/fuel",
    "std_msgs/msg/Float64MultiArray",
    False,
    1000,
    "plant state after the sample, float64: [time_s, fuel_rate_kgps, fuel_cumulative_kg, soc] "
    "(soc 0..1)",
)
DIAGNOSTICS = Topic(
    "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", False, 100, "node health"
)

ALL_TOPICS: tuple[Topic, ...] = (
    CLOCK,
    GNSS_FIX,
    GNSS_VEL,
    DEMAND,
    HISTORY,
    PREDICTED_CYCLE,
    BETA,
    TORQUE_SPLIT,
    GEAR,
    BATTERY,
    FUEL,
    DIAGNOSTICS,
)
# Topics that carry exactly one message per GNSS sample (what "nothing lost" is counted on).
PER_SAMPLE: tuple[Topic, ...] = (
    GNSS_FIX,
    GNSS_VEL,
    DEMAND,
    BETA,
    TORQUE_SPLIT,
    GEAR,
    BATTERY,
    FUEL,
)
BY_NAME: dict[str, Topic] = {t.name: t for t in ALL_TOPICS}


def msg_class(type_name: str) -> Any:
    """The Python message class for a ROS type name ("pkg/msg/Name")."""
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def qos_profile(topic: Topic) -> Any:
    """Reliable QoS, keep-last ``depth``; transient-local for latched topics."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=topic.depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if topic.latched else DurabilityPolicy.VOLATILE,
    )
