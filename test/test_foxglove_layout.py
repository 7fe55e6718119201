"""The shipped Foxglove layout (foxglove/hev_ecms.json) is well formed and plots what it says.

There is no official offline validator, so this checks what can be checked without the app: the
export format (``configById``, ``layout`` mosaic, ``userNodes``, ``playbackConfig``), that every
mosaic leaf is a configured panel of a known type, and that every message path resolves, field
by field, against the message type of its topic in hev_ecms_ros.topics (read from the rosbags
typestore, not from our code), with the array columns the codec defines (speed is column
``speed_mps`` of /hev/demand, and so on). The user script's inputs must be graph topics and its
output fields what the plots read. test/nodes/test_foxglove_bridge.py evaluates the same paths
on a real recording. What the app renders is not checkable here (README describes the panels).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from .conftest import REPO

LAYOUT = REPO / "foxglove" / "hev_ecms.json"
PANEL_TYPES = {"Plot", "RawMessages", "Indicator", "Gauge", "StateTransitions", "Table"}
NUMERIC = {"float32", "float64", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32"}
SCRIPT_PREFIX = "/studio_script/"


def load_layout(path: Path = LAYOUT) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return doc


def mosaic_leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) >= {"first", "second", "direction"}, node
    assert node["direction"] in ("row", "column")
    assert 0 < node.get("splitPercentage", 50) < 100
    return mosaic_leaves(node["first"]) + mosaic_leaves(node["second"])


def plot_paths(doc: dict[str, Any]) -> list[str]:
    return [
        s["value"]
        for pid, cfg in doc["configById"].items()
        if pid.startswith("Plot!")
        for s in cfg["paths"]
    ]


PATH_RE = re.compile(r"^(?P<topic>/[\w/]+?)\.(?P<fields>[\w.\[\]]+)$")
FIELD_RE = re.compile(r"^(?P<name>\w+)(\[(?P<index>\d+)\])?$")


def split_path(path: str) -> tuple[str, list[tuple[str, int | None]]]:
    """'/hev/demand.data[1]' -> ('/hev/demand', [('data', 1)])."""
    m = PATH_RE.match(path)
    assert m, f"not a message path: {path}"
    fields = []
    for part in m["fields"].split("."):
        f = FIELD_RE.match(part)
        assert f, f"{path}: bad field {part!r}"
        fields.append((f["name"], None if f["index"] is None else int(f["index"])))
    return m["topic"], fields


def resolve(store: Any, type_name: str, fields: list[tuple[str, int | None]]) -> str:
    """The ROS type of the path's end, walking the typestore's field definitions; arrays must
    be indexed, the end must be a number."""
    current = type_name
    for k, (name, index) in enumerate(fields):
        defs = dict(store.fielddefs[current][1])
        assert name in defs, f"{current} has no field {name!r}"
        kind, spec = defs[name]
        if kind.name in ("ARRAY", "SEQUENCE"):
            assert index is not None, f"{current}.{name}: an array must be indexed"
            kind, spec = spec[0]
        else:
            assert index is None, f"{current}.{name} is not an array"
        if kind.name == "BASE":
            assert k == len(fields) - 1, f"{current}.{name} is a {spec}: no fields below"
            base = spec[0] if isinstance(spec, tuple) else spec
            return str(base)
        current = spec if isinstance(spec, str) else spec[0]
    raise AssertionError(f"path ends in the message type {current}, not a number")


def script_of(doc: dict[str, Any]) -> tuple[str, list[str], dict[str, str]]:
    """(output topic, input topics, Output fields) of the layout's user script."""
    (node,) = doc["userNodes"].values()
    src = node["sourceCode"]
    out = re.search(r'export const output = "([^"]+)"', src)
    ins = re.search(r"export const inputs = \[([^\]]*)\]", src)
    typ = re.search(r"type Output = \{([^}]*)\}", src)
    assert out and ins and typ, "the script declares inputs, output and its Output type"
    fields = dict(
        (k.strip(), v.strip()) for k, v in (f.split(":") for f in typ[1].split(";") if ":" in f)
    )
    return out[1], re.findall(r'"([^"]+)"', ins[1]), fields


def test_export_format_and_panels() -> None:
    doc = load_layout()
    assert set(doc) >= {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    leaves = mosaic_leaves(doc["layout"])
    assert sorted(leaves) == sorted(doc["configById"]), "every panel placed once, none orphaned"
    for pid, cfg in doc["configById"].items():
        kind, _, _ = pid.partition("!")
        assert kind in PANEL_TYPES, pid
        assert cfg.get("foxglovePanelTitle"), f"{pid}: no title"
        if kind == "Plot":
            assert cfg["paths"], pid
            for s in cfg["paths"]:
                assert s["enabled"] is True and s["label"]
                # sim-time log times (bridge default, recorder --sim-time-log): the drive's time
                assert s["timestampMethod"] == "receiveTime"


def test_every_path_resolves_against_the_topic_types() -> None:
    from rosbags.typesys import Stores, get_typestore

    from hev_ecms_ros import topics

    store = get_typestore(Stores.ROS2_JAZZY)
    doc = load_layout()
    output, inputs, out_fields = script_of(doc)
    assert output.startswith(SCRIPT_PREFIX)
    assert inputs and all(t in topics.BY_NAME for t in inputs), inputs
    paths = plot_paths(doc) + [
        cfg["topicPath"] for cfg in doc["configById"].values() if "topicPath" in cfg
    ]
    for path in paths:
        if "." not in path:  # a RawMessages topic
            assert path in topics.BY_NAME, path
            continue
        topic, fields = split_path(path)
        if topic.startswith(SCRIPT_PREFIX):
            assert topic == output and len(fields) == 1, path
            assert out_fields.get(fields[0][0]) == "number", path
            continue
        assert topic in topics.BY_NAME, path
        assert resolve(store, topics.BY_NAME[topic].type, fields) in NUMERIC, path


def test_the_requested_quantities_are_plotted() -> None:
    """Speed + predicted speed, SoC, β, engine/motor torque, fuel -- at the columns the codec
    defines for those quantities."""
    from hev_ecms_ros.codec import DEMAND_COLUMNS, FUEL_COLUMNS

    doc = load_layout()
    paths = set(plot_paths(doc))
    output, _, _ = script_of(doc)
    expected = {
        f"/hev/demand.data[{DEMAND_COLUMNS.index('speed_mps')}]",
        f"{output}.predicted_speed_mps",
        "/hev/battery.percentage",
        "/hev/beta.data",
        "/hev/torque_split.effort[0]",  # names [engine, motor] (topics.py, codec)
        "/hev/torque_split.effort[1]",
        f"/hev/fuel.data[{FUEL_COLUMNS.index('fuel_cumulative_kg')}]",
    }
    assert expected <= paths, expected - paths


def test_the_checks_catch_errors() -> None:
    """The resolver rejects an unknown field, an unindexed array and a path into a message."""
    import pytest
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for path in ("/x.soc", "/x.effort", "/x.header"):
        _, fields = split_path(path)
        with pytest.raises(AssertionError):
            resolve(store, "sensor_msgs/msg/JointState", fields)
    assert resolve(store, "sensor_msgs/msg/JointState", split_path("/x.effort[1]")[1]) == (
        "float64"
    )
    assert resolve(store, "sensor_msgs/msg/BatteryState", split_path("/x.header.stamp.sec")[1])
    with pytest.raises(AssertionError):
        mosaic_leaves({"first": "a", "direction": "row"})
