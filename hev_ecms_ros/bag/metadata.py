"""The rosbag2 metadata format: ``metadata.yaml`` version 9 (``rosbag2_bagfile_information``),
the per-topic record, the per-file record of a split bag, and the YAML the offered QoS profiles
are stored in.

A bag split into several files (``ros2 bag record --max-bag-size / --max-bag-duration``) lists
them in recording order in ``relative_file_paths`` and again under ``files``, each with the log
time of its first message (``starting_time``), the span to its last (``duration``) and its
message count; the bag's own ``starting_time``, ``duration`` and ``message_count`` cover every
file (rosbag2_storage's ``BagMetadata`` and ``FileInformation``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
INFORMATION_KEY = "rosbag2_bagfile_information"


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    message_count: int
    serialization_format: str = "cdr"
    offered_qos_profiles: list[dict[str, Any]] = field(default_factory=list)
    type_description_hash: str = ""


@dataclass(frozen=True)
class BagFile:
    """One file of a bag as metadata.yaml lists it (``files:``): its path relative to the bag
    directory, the log time of its first message, the span to its last and its message count."""

    path: str
    start_ns: int
    duration_ns: int
    message_count: int


def dump_yaml(data: Any) -> str:
    """YAML as rosbag2 writes it: keys in insertion order, block style, no line wrapping."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False, width=1000)


def parse_qos(text_or_list: Any) -> list[dict[str, Any]]:
    """Offered QoS profiles from their YAML text (MCAP channel metadata) or a parsed list."""
    if isinstance(text_or_list, str):
        loaded = yaml.safe_load(text_or_list) if text_or_list.strip() else []
    else:
        loaded = text_or_list
    return list(loaded or []) if isinstance(loaded, list) else []


def bagfile_information(
    topics: Sequence[TopicInfo], files: Sequence[BagFile], start_ns: int, duration_ns: int
) -> dict[str, Any]:
    """The ``metadata.yaml`` mapping of an MCAP bag of ``files`` (in recording order; one for
    a bag that was not split), ``topics`` with their counts over every file."""
    count = sum(t.message_count for t in topics)
    return {
        INFORMATION_KEY: {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration_ns},
            "starting_time": {"nanoseconds_since_epoch": start_ns},
            "message_count": count,
            "topics_with_message_count": [
                {
                    "topic_metadata": {
                        "name": t.name,
                        "type": t.type,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": t.offered_qos_profiles,
                        "type_description_hash": t.type_description_hash,
                    },
                    "message_count": t.message_count,
                }
                for t in topics
            ],
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [f.path for f in files],
            "files": [
                {
                    "path": f.path,
                    "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                    "duration": {"nanoseconds": f.duration_ns},
                    "message_count": f.message_count,
                }
                for f in files
            ],
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }
    }


def read_metadata(path: Path) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a metadata.yaml; ValueError if it is none."""
    loaded = yaml.safe_load(path.read_text(encoding="utf-8"))
    if not isinstance(loaded, dict) or INFORMATION_KEY not in loaded:
        raise ValueError(f"{path}: not a rosbag2 metadata file")
    info = loaded[INFORMATION_KEY]
    if not isinstance(info, dict):
        raise ValueError(f"{path}: not a rosbag2 metadata file")
    return info
