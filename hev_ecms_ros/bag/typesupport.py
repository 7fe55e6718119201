"""Message type support for bags: ros2msg definitions and RIHS01 type hashes from the installed
interface packages, byte-deterministic CDR serialization, deserialization, and offered QoS
profiles in the form rosbag2 stores them.

Serialization goes through mcap_ros2's CDR encoder (from the message definition), and
deserialization through rclpy; both are imported lazily: reading and writing raw CDR (the
recorder) need neither.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

SEPARATOR = "=" * 80
INFINITE_DURATION = {"sec": 2147483647, "nsec": 4294967295}  # rmw "infinite" as rosbag2 writes


def _share_dirs() -> list[Path]:
    dirs = [Path(sys.prefix) / "share"]
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / "share")
    return dirs


def _interface_file(type_name: str, suffix: str) -> Path:
    pkg, kind, name = _split_type(type_name)
    for share in _share_dirs():
        path = share / pkg / kind / f"{name}{suffix}"
        if path.is_file():
            return path
    raise ValueError(f"message type {type_name!r}: no {kind}/{name}{suffix} in {pkg}'s share dir")


def _split_type(type_name: str) -> tuple[str, str, str]:
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"message type {type_name!r}: expected 'pkg/msg/Name'")
    return parts[0], parts[1], parts[2]


def normalize_type(type_name: str) -> str:
    """'pkg/Name' or 'pkg/msg/Name' -> 'pkg/msg/Name'."""
    return "/".join(_split_type(type_name))


def _dependencies(type_name: str) -> list[str]:
    """Every type the message refers to (transitively), from the rosidl type description."""
    desc = json.loads(_interface_file(type_name, ".json").read_text(encoding="utf-8"))
    refs = desc["type_description_msg"]["referenced_type_descriptions"]
    return [str(r["type_name"]) for r in refs] if refs else []


def message_definition(type_name: str) -> str:
    """ros2msg schema text: the .msg file, then each dependency as ``MSG: pkg/Name``."""
    full = normalize_type(type_name)
    parts = [_interface_file(full, ".msg").read_text(encoding="utf-8")]
    for dep in _dependencies(full):
        pkg, _, name = _split_type(dep)
        text = _interface_file(dep, ".msg").read_text(encoding="utf-8")
        parts.append(f"{SEPARATOR}\nMSG: {pkg}/{name}\n{text}")
    return "\n".join(p.rstrip("\n") for p in parts) + "\n"


def type_hash(type_name: str) -> str:
    """The RIHS01 type description hash shipped with the interface package."""
    full = normalize_type(type_name)
    desc = json.loads(_interface_file(full, ".json").read_text(encoding="utf-8"))
    for entry in desc["type_hashes"]:
        if entry["type_name"] == full:
            return str(entry["hash_string"])
    raise ValueError(f"message type {type_name!r}: no type hash in its .json description")


def qos_dict(depth: int = 10, *, latched: bool = False, reliable: bool = True) -> dict[str, Any]:
    """One offered QoS profile in metadata version 9 form."""
    return {
        "history": "keep_last",
        "depth": int(depth),
        "reliability": "reliable" if reliable else "best_effort",
        "durability": "transient_local" if latched else "volatile",
        "deadline": dict(INFINITE_DURATION),
        "lifespan": dict(INFINITE_DURATION),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(INFINITE_DURATION),
        "avoid_ros_namespace_conventions": False,
    }


# Durations at or above this are "infinite" (rmw's RMW_DURATION_INFINITE is INT64_MAX ns).
_INFINITE_NS = 2147483647 * 1_000_000_000


def _duration_dict(ns: int) -> dict[str, int]:
    if ns >= _INFINITE_NS:
        return dict(INFINITE_DURATION)
    return {"sec": int(ns) // 1_000_000_000, "nsec": int(ns) % 1_000_000_000}


def qos_dict_from_profile(profile: Any) -> dict[str, Any]:
    """An rclpy ``QoSProfile`` (e.g. a publisher's, from ``get_publishers_info_by_topic``) in
    metadata version 9 form. Discovery does not carry the history: a remote publisher's
    profile says ``unknown``, depth 0, and so does the recording, as ``ros2 bag record``'s."""
    return {
        "history": profile.history.name.lower(),
        "depth": int(profile.depth),
        "reliability": profile.reliability.name.lower(),
        "durability": profile.durability.name.lower(),
        "deadline": _duration_dict(profile.deadline.nanoseconds),
        "lifespan": _duration_dict(profile.lifespan.nanoseconds),
        "liveliness": profile.liveliness.name.lower(),
        "liveliness_lease_duration": _duration_dict(profile.liveliness_lease_duration.nanoseconds),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def qos_for_topic(topic: Any) -> list[dict[str, Any]]:
    """Offered QoS of a :class:`hev_ecms_ros.topics.Topic`."""
    return [qos_dict(topic.depth, latched=topic.latched)]


def to_plain(msg: Any) -> Any:
    """An rclpy message as plain Python data (dicts in field order, lists, numbers, str)."""
    fields = getattr(msg, "get_fields_and_field_types", None)
    if fields is not None:
        return {name: to_plain(getattr(msg, name)) for name in fields()}
    if isinstance(msg, bytes | bytearray):  # rclpy: a `byte` scalar is bytes of length 1
        return int(msg[0]) if len(msg) == 1 else list(msg)
    if hasattr(msg, "tolist"):
        return msg.tolist()
    if isinstance(msg, list | tuple):
        return [to_plain(x) for x in msg]
    return msg


_ENCODERS: dict[str, Any] = {}


def serialize(msg: Any, type_name: str | None = None) -> bytes:
    """CDR bytes of an rclpy message, byte-deterministic (alignment padding is zero).

    rclpy's ``serialize_message`` leaves padding bytes uninitialised, so the same message can
    serialize to different bytes; this encodes from the message definition instead (the
    ros2msg schema text written into the bag, via mcap_ros2's CDR encoder). The result
    deserializes with rclpy to an equal message (tested).
    """
    from mcap_ros2._dynamic import serialize_dynamic

    if type_name is None:
        cls = type(msg)
        pkg = cls.__module__.split(".")[0]
        type_name = f"{pkg}/msg/{cls.__name__}"
    full = normalize_type(type_name)
    enc = _ENCODERS.get(full)
    if enc is None:
        enc = _ENCODERS[full] = serialize_dynamic(full, message_definition(full))[full]
    return bytes(enc(to_plain(msg)))


def deserialize(data: bytes, type_name: str) -> Any:
    from rclpy.serialization import deserialize_message

    from hev_ecms_ros.topics import msg_class

    return deserialize_message(data, msg_class(normalize_type(type_name)))
