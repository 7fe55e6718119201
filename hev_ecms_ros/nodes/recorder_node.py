"""recorder_node: records the graph's topics as raw CDR into a rosbag2 directory.

Subscribes (``raw=True``, the topic's QoS from hev_ecms_ros.topics) to every topic in
``topics.ALL_TOPICS`` (or the comma-separated ``topics`` parameter) and writes each message
as it arrives into ``output`` (metadata.yaml version 9 + ``<name>_0.mcap``; see
hev_ecms_ros.bag.writer). Log time = receive time, publish time = the publisher's source time
(both system clock, as ``ros2 bag record`` stores them).

On SIGINT/SIGTERM the node keeps taking messages until none arrived for 0.3 s, then closes
the bag (MCAP summary + metadata.yaml): nothing that reached the process is lost.

Run: ``recorder_node --output run1`` (or ``--ros-args -p output:=run1``).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from hev_ecms_ros import topics
from hev_ecms_ros.bag.typesupport import qos_for_topic
from hev_ecms_ros.bag.writer import BagWriter
from hev_ecms_ros.nodes.params import InvalidParameter, ParamSpec, argv_overrides
from hev_ecms_ros.nodes.runtime import HevNode, run_node

NAME = "recorder_node"

PARAMS = (
    ParamSpec("output", "", "rosbag2 directory to create (must not exist); '' = rosbag2_<time>"),
    ParamSpec("storage_name", "", "stem of the .mcap file; '' = the directory name"),
    ParamSpec("topics", "", "comma-separated topics to record; '' = every topic in topics.py"),
)


class RecorderNode(HevNode):
    def __init__(self, argv: list[str]) -> None:
        super().__init__(NAME, PARAMS, argv_overrides(argv, PARAMS, NAME))
        p = self.params
        names = [t.strip() for t in str(p["topics"]).split(",") if t.strip()]
        unknown = [n for n in names if n not in topics.BY_NAME]
        if unknown:
            raise InvalidParameter(f"topics: unknown topic(s) {', '.join(unknown)}")
        selected = [topics.BY_NAME[n] for n in names] if names else list(topics.ALL_TOPICS)
        out = str(p["output"]) or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
        if Path(out).exists():
            raise InvalidParameter(f"output: {out} already exists")
        self.writer = BagWriter(out, storage_name=str(p["storage_name"]) or None)
        self.received: dict[str, int] = {}
        for topic in selected:
            # the resolved name (namespace and remaps applied), as ros2 bag record stores it
            name = self.resolve_topic_name(topic.relative)
            self.writer.add_topic(name, topic.type, qos_for_topic(topic))
            self.received[name] = 0
            self.subscription(topic, self._callback(name), raw=True)
        self.closed = False
        self.diag.set("output", out)
        self.get_logger().info(f"recording {len(selected)} topics to {out}")

    def _callback(self, name: str) -> Any:
        def on_message(data: bytes, info: Any) -> None:
            recv = int(info.get("received_timestamp", 0)) or time.time_ns()
            sent = int(info.get("source_timestamp", 0)) or recv
            self.writer.write(name, data, recv, sent)
            self.received[name] += 1

        return on_message

    def messages_received(self) -> int:
        return sum(self.received.values())

    def on_shutdown(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.writer.close()
        self.get_logger().info(
            f"wrote {self.writer.message_count} messages to {self.writer.path}: {self.received}"
        )


def main(argv: list[str] | None = None) -> int:
    return run_node(RecorderNode, argv, drain_on_shutdown=True)


if __name__ == "__main__":
    sys.exit(main())
