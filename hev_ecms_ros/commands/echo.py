"""`hev-ecms echo TOPIC [--once] [--field F] [--bag DIR]`: print messages as YAML.

The output follows ``ros2 topic echo``: each message as a YAML mapping in field order,
followed by a line ``---``; with ``--field a.b`` only that field's value. Live mode subscribes
with the topic's QoS from hev_ecms_ros.topics (a topic not listed there gets its type from
the graph and reliable/volatile QoS); ``--bag DIR`` prints the topic's messages from a bag.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

import yaml


def select_field(data: Any, field: str | None) -> Any:
    """The value at dotted path ``field`` in plain message data (None: everything)."""
    if not field:
        return data
    cur = data
    for part in field.split("."):
        if isinstance(cur, dict) and part in cur:
            cur = cur[part]
        elif isinstance(cur, list) and part.isdigit() and int(part) < len(cur):
            cur = cur[int(part)]
        else:
            raise ValueError(f"--field {field}: no field {part!r}")
    return cur


def format_message(msg: Any, field: str | None = None) -> str:
    """YAML text of one message (or one of its fields) followed by ``---``."""
    from hev_ecms_ros.bag.typesupport import to_plain

    value = select_field(to_plain(msg), field)
    text = yaml.safe_dump(value, sort_keys=False, default_flow_style=False, width=1000)
    if text.endswith("...\n"):  # a bare scalar: yaml adds a document end marker
        text = text[: -len("...\n")]
    return text + "---\n"


def echo_bag(path: str, topic: str, field: str | None, count: int, out: Any) -> int:
    from hev_ecms_ros.bag.reader import BagReader

    reader = BagReader(path)
    if topic not in reader.topics:
        raise ValueError(f"{path}: no topic {topic} (topics: {', '.join(reader.topics)})")
    n = 0
    for _, msg in reader.decoded([topic]):
        out.write(format_message(msg, field))
        n += 1
        if count and n >= count:
            break
    out.flush()
    return 0


def echo_live(topic: str, field: str | None, count: int, timeout_s: float, out: Any) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.utilities import ok, try_shutdown

    from hev_ecms_ros import topics
    from hev_ecms_ros.ament import add_ament_prefix

    add_ament_prefix()
    rclpy.init()
    node = rclpy.create_node("hev_ecms_echo", start_parameter_services=False)
    received = {"n": 0}
    deadline = time.monotonic() + timeout_s if timeout_s > 0 else float("inf")
    try:
        known = topics.BY_NAME.get(topic)
        if known is not None:
            cls, qos = topics.msg_class(known.type), topics.qos_profile(known)
        else:
            type_name = None
            while type_name is None and time.monotonic() < deadline:
                for name, types in node.get_topic_names_and_types():
                    if name == topic and types:
                        type_name = types[0]
                if type_name is None:
                    rclpy.spin_once(node, timeout_sec=0.1)
            if type_name is None:
                print(f"echo: topic {topic} not found in the graph", file=sys.stderr)
                return 1
            cls, qos = topics.msg_class(type_name), 10

        def on_msg(msg: Any) -> None:
            if count and received["n"] >= count:
                return
            out.write(format_message(msg, field))
            out.flush()
            received["n"] += 1

        node.create_subscription(cls, topic, on_msg, qos)
        while ok() and time.monotonic() < deadline:
            if count and received["n"] >= count:
                break
            rclpy.spin_once(node, timeout_sec=min(0.1, max(0.0, deadline - time.monotonic())))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        try_shutdown()
    if not received["n"] and time.monotonic() >= deadline:
        # the time given ran out with nothing to print: say so (no publisher, another domain)
        print(f"echo: no message on {topic} within {timeout_s:g} s", file=sys.stderr)
        return 1
    return 0 if received["n"] or not count else 1


def _cmd_echo(args: argparse.Namespace) -> int:
    count = 1 if args.once else int(args.count)
    if count < 0:
        raise ValueError(f"--count must be >= 0, got {count}")
    if args.bag:
        return echo_bag(args.bag, args.topic, args.field, count, sys.stdout)
    return echo_live(args.topic, args.field, count, float(args.timeout), sys.stdout)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("echo", help="print a topic's messages as YAML (ros2 topic echo)")
    p.add_argument("topic", help="topic name, e.g. /hev/battery")
    p.add_argument("--once", action="store_true", help="print one message and exit")
    p.add_argument("--count", type=int, default=0, help="exit after N messages (0 = no limit)")
    p.add_argument("--field", default=None, help="print only this (dotted) field, e.g. data")
    p.add_argument("--bag", default=None, help="read the topic from this bag instead")
    p.add_argument("--timeout", type=float, default=0.0, help="live: give up after S s (0 = never)")
    p.set_defaults(func=_cmd_echo)
