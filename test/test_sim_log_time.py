"""Sim-time log times (hev_ecms_ros.nodes.sim_log_time) on hand-made CDR messages, serialized by
rosbags (a serializer independent of rclpy and of our codec)."""

from __future__ import annotations

from typing import Any

import pytest

pytest.importorskip("rclpy")

T0 = 1_700_000_000 * 1_000_000_000  # an arbitrary epoch in ns


@pytest.fixture(scope="module")
def store() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def _stamp(store: Any, ns: int):
    return store.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(store: Any, ns: int):
    return store.types["std_msgs/msg/Header"](stamp=_stamp(store, ns), frame_id="base_link")


def _battery(store: Any, ns: int) -> bytes:
    import numpy as np

    cls = store.types["sensor_msgs/msg/BatteryState"]
    msg = cls(
        header=_header(store, ns),
        voltage=300.0,
        temperature=25.0,
        current=-10.0,
        charge=4.0,
        capacity=6.5,
        design_capacity=6.5,
        percentage=0.6,
        power_supply_status=0,
        power_supply_health=0,
        power_supply_technology=0,
        present=True,
        cell_voltage=np.array([], dtype=np.float32),
        cell_temperature=np.array([], dtype=np.float32),
        location="",
        serial_number="",
    )
    return bytes(store.serialize_cdr(msg, "sensor_msgs/msg/BatteryState"))


def _sample(store: Any, values: list[float], label: str) -> bytes:
    import numpy as np

    dim = store.types["std_msgs/msg/MultiArrayDimension"](
        label=label, size=len(values), stride=len(values)
    )
    layout = store.types["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
    msg = store.types["std_msgs/msg/Float64MultiArray"](
        layout=layout, data=np.array(values, dtype=np.float64)
    )
    return bytes(store.serialize_cdr(msg, "std_msgs/msg/Float64MultiArray"))


def _float64(store: Any, x: float) -> bytes:
    return bytes(
        store.serialize_cdr(store.types["std_msgs/msg/Float64"](data=x), "std_msgs/msg/Float64")
    )


def test_rules_in_order(store: Any) -> None:
    from hev_ecms_ros.nodes.sim_log_time import SimLogTime

    s = SimLogTime()
    beta = _float64(store, 2.5)
    # nothing seen yet: no sim time
    assert s.log_time("std_msgs/msg/Float64", beta) is None
    # a header stamp: exactly the stamp
    t1 = T0 + 17 * 10**9 + 250_000_000
    assert s.log_time("sensor_msgs/msg/BatteryState", _battery(store, t1)) == t1
    # a message without time: the newest sim time seen
    assert s.log_time("std_msgs/msg/Float64", beta) == t1
    # a one-sample array labelled time_s,...: its time_s (float64 s, rounded to the ns)
    t2_s = (T0 + 18 * 10**9) / 1e9
    demand = _sample(store, [t2_s, 3.0, 0.1, 0.0], "time_s,speed_mps,accel_mps2,slope_rad")
    got = s.log_time("std_msgs/msg/Float64MultiArray", demand)
    assert abs(got - (T0 + 18 * 10**9)) < 1_000  # float64 s at 1.7e9 s: ~0.2 us resolution
    assert s.log_time("std_msgs/msg/Float64", beta) == got
    # an array whose first column is not time_s (a history series): the newest
    series = _sample(store, [5.0, 6.0], "speed_mps,accel_mps2")
    assert s.log_time("std_msgs/msg/Float64MultiArray", series) == got
    # an older stamp keeps its own time but does not move the newest back
    assert s.log_time("sensor_msgs/msg/BatteryState", _battery(store, t1)) == t1
    assert s.log_time("std_msgs/msg/Float64", beta) == got


def test_zero_stamp_is_no_sim_time(store: Any) -> None:
    from hev_ecms_ros.nodes.sim_log_time import SimLogTime

    s = SimLogTime()
    assert s.log_time("sensor_msgs/msg/BatteryState", _battery(store, 0)) is None
    t = T0 + 5
    assert s.log_time("sensor_msgs/msg/BatteryState", _battery(store, t)) == t
    assert s.log_time("sensor_msgs/msg/BatteryState", _battery(store, 0)) == t


def test_clock_counts_as_stamped(store: Any) -> None:
    from hev_ecms_ros.nodes.sim_log_time import SimLogTime, starts_with_stamp

    clock = store.types["rosgraph_msgs/msg/Clock"](clock=_stamp(store, T0 + 3))
    cdr = bytes(store.serialize_cdr(clock, "rosgraph_msgs/msg/Clock"))
    assert SimLogTime().log_time("rosgraph_msgs/msg/Clock", cdr) == T0 + 3
    assert starts_with_stamp("sensor_msgs/msg/JointState")
    assert not starts_with_stamp("std_msgs/msg/Float64")


def test_timed_holds_messages_until_the_first_sim_time(store: Any) -> None:
    from hev_ecms_ros.nodes.sim_log_time import SimLogTime

    s: SimLogTime[str] = SimLogTime()
    assert s.timed("std_msgs/msg/Float64", _float64(store, 1.0), "a") == []
    assert s.timed("sensor_msgs/msg/BatteryState", _battery(store, 0), "b") == []
    assert s.pending == ["a", "b"]
    t = T0 + 7
    got = s.timed("sensor_msgs/msg/BatteryState", _battery(store, t), "c")
    assert got == [(t, "a"), (t, "b"), (t, "c")]
    assert s.pending == []
    assert s.timed("std_msgs/msg/Float64", _float64(store, 1.0), "d") == [(t, "d")]


def test_a_foreign_stamp_does_not_move_sim_time(store: Any) -> None:
    """``own_time=False`` (the bridge's /rosout, stamped with the wall clock)."""
    from hev_ecms_ros.nodes.sim_log_time import SimLogTime

    s: SimLogTime[str] = SimLogTime()
    t = T0 + 9
    assert s.timed("sensor_msgs/msg/BatteryState", _battery(store, t), "a") == [(t, "a")]
    wall = _battery(store, 1_797_000_000 * 10**9)
    assert s.timed("sensor_msgs/msg/BatteryState", wall, "b", own_time=False) == [(t, "b")]
    assert s.newest_ns == t
