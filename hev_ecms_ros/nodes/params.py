"""Node parameters: declared from :class:`ParamSpec` descriptors, defaults from
``config/nodes.yaml``, overrides from ``--ros-args`` and from plain ``--name value`` options.

Parameter defaults come from ``config/nodes.yaml`` (``<node_name>: ros__parameters: {...}``,
the format ``--params-file`` reads), ROS overrides (``--ros-args -p k:=v``, ``--params-file``)
win over them; every value is checked against its descriptor's range and a bad one raises
:class:`InvalidParameter`, which :func:`hev_ecms_ros.nodes.process.run_node` turns into a log
line naming the parameter and exit code :data:`EXIT_BAD_PARAMETER`.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rclpy.parameter import Parameter

from hev_ecms_ros.core.config import config_dir, load_yaml

EXIT_BAD_PARAMETER = 2


class InvalidParameter(ValueError):
    """A node parameter (from nodes.yaml, --ros-args or argv) is missing, unknown or invalid."""


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: name, default (its type fixes the parameter type), description,
    optional inclusive range ``[lo, hi]`` (float or int parameters) or allowed ``choices``
    (strings). Parameters are read-only by default: a node reads them when it starts, so a
    runtime ``set_parameters`` is refused ("parameter is read-only") instead of being accepted
    and ignored."""

    name: str
    default: bool | int | float | str | list[float] | list[int] | list[str]
    description: str
    lo: float | None = None
    hi: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True

    def check(self, value: Any, source: str = "") -> Any:
        """Return ``value`` coerced to the spec's type, or raise InvalidParameter."""
        where = f" ({source})" if source else ""
        d = self.default
        if isinstance(d, bool):
            if not isinstance(value, bool):
                raise InvalidParameter(f"{self.name}{where}: expected a bool, got {value!r}")
            return value
        if isinstance(d, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise InvalidParameter(f"{self.name}{where}: expected an integer, got {value!r}")
            self._check_range(float(value), where)
            return int(value)
        if isinstance(d, float):
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise InvalidParameter(f"{self.name}{where}: expected a number, got {value!r}")
            x = float(value)
            if not math.isfinite(x):
                raise InvalidParameter(f"{self.name}{where}: must be finite, got {value!r}")
            self._check_range(x, where)
            return x
        if isinstance(d, str):
            if not isinstance(value, str):
                raise InvalidParameter(f"{self.name}{where}: expected a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise InvalidParameter(
                    f"{self.name}{where}: must be one of {', '.join(self.choices)}, got {value!r}"
                )
            return value
        if not isinstance(value, list | tuple):
            raise InvalidParameter(f"{self.name}{where}: expected a list, got {value!r}")
        return list(value)

    def _check_range(self, x: float, where: str) -> None:
        if self.lo is not None and x < self.lo:
            raise InvalidParameter(f"{self.name}{where}: must be >= {self.lo}, got {x:g}")
        if self.hi is not None and x > self.hi:
            raise InvalidParameter(f"{self.name}{where}: must be <= {self.hi}, got {x:g}")

    def descriptor(self) -> Any:
        """The rcl_interfaces ParameterDescriptor (with Floating/IntegerRange)."""
        from rcl_interfaces.msg import (
            FloatingPointRange,
            IntegerRange,
            ParameterDescriptor,
            ParameterType,
        )

        d = self.default
        types = {
            bool: ParameterType.PARAMETER_BOOL,
            int: ParameterType.PARAMETER_INTEGER,
            float: ParameterType.PARAMETER_DOUBLE,
            str: ParameterType.PARAMETER_STRING,
        }
        desc = ParameterDescriptor(
            name=self.name,
            description=self.description,
            read_only=self.read_only,
        )
        if isinstance(d, bool):
            desc.type = types[bool]
        elif isinstance(d, int):
            desc.type = types[int]
            if self.lo is not None or self.hi is not None:
                lo = int(self.lo) if self.lo is not None else -(2**63)
                hi = int(self.hi) if self.hi is not None else 2**63 - 1
                desc.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=0)]
        elif isinstance(d, float):
            desc.type = types[float]
            if self.lo is not None or self.hi is not None:
                lo_f = float(self.lo) if self.lo is not None else -sys.float_info.max
                hi_f = float(self.hi) if self.hi is not None else sys.float_info.max
                desc.floating_point_range = [
                    FloatingPointRange(from_value=lo_f, to_value=hi_f, step=0.0)
                ]
        elif isinstance(d, str):
            desc.type = types[str]
            if self.choices:
                desc.additional_constraints = "one of: " + ", ".join(self.choices)
        else:
            first = d[0] if d else 0.0
            desc.type = (
                ParameterType.PARAMETER_STRING_ARRAY
                if isinstance(first, str)
                else ParameterType.PARAMETER_INTEGER_ARRAY
                if isinstance(first, int)
                else ParameterType.PARAMETER_DOUBLE_ARRAY
            )
        return desc


def nodes_yaml_path() -> Path:
    """``config/nodes.yaml`` (via :func:`hev_ecms_ros.core.config.config_dir`)."""
    return config_dir() / "nodes.yaml"


def node_defaults(node_name: str, path: str | Path | None = None) -> dict[str, Any]:
    """The ``ros__parameters`` mapping of ``node_name`` in nodes.yaml (empty if none)."""
    p = Path(path) if path is not None else nodes_yaml_path()
    data = load_yaml(p)
    section = data.get(node_name)
    if section is None:
        return {}
    if not isinstance(section, dict) or set(section) - {"ros__parameters"}:
        raise InvalidParameter(
            f"{p}: section {node_name!r} must hold only 'ros__parameters', got {section!r}"
        )
    params = section.get("ros__parameters") or {}
    if not isinstance(params, dict):
        raise InvalidParameter(f"{p}: {node_name}.ros__parameters must be a mapping")
    return dict(params)


def resolve_defaults(
    node_name: str, specs: Sequence[ParamSpec], path: str | Path | None = None
) -> dict[str, Any]:
    """Spec defaults overridden by nodes.yaml; unknown or invalid yaml keys raise, naming them."""
    known = {s.name: s for s in specs}
    values: dict[str, Any] = {s.name: s.default for s in specs}
    yaml_values = node_defaults(node_name, path)
    yaml_values.pop("use_sim_time", None)
    unknown = sorted(set(yaml_values) - set(known))
    if unknown:
        raise InvalidParameter(
            f"nodes.yaml: {node_name}: unknown parameter(s) {', '.join(unknown)}"
        )
    for k, v in yaml_values.items():
        spec = known[k]
        if isinstance(spec.default, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        values[k] = spec.check(v, f"nodes.yaml {node_name}")
    return values


def declare_parameters(
    node: Any, specs: Sequence[ParamSpec], defaults: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """Declare every spec on ``node`` (defaults from ``defaults``), return the effective values.

    ROS overrides (``-p``, ``--params-file``) are validated by rclpy against the descriptor and
    again here; any bad value raises :class:`InvalidParameter` naming the parameter. Later
    ``set_parameters`` calls are validated by the same check (a callback rejects them).
    """
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
    )

    specs_by_name = {s.name: s for s in specs}
    values: dict[str, Any] = {}
    for spec in specs:
        default = spec.default if defaults is None else defaults.get(spec.name, spec.default)
        try:
            param = node.declare_parameter(spec.name, default, spec.descriptor())
        except InvalidParameterTypeException as exc:
            raise InvalidParameter(f"{spec.name}: wrong type ({exc})") from None
        except InvalidParameterValueException as exc:
            raise InvalidParameter(f"{spec.name}: invalid value ({exc})") from None
        values[spec.name] = spec.check(param.value, "ROS parameter")

    def on_set(params: list[Any]) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            spec = specs_by_name.get(p.name)
            if spec is None:
                continue
            try:
                spec.check(p.value, "set_parameters")
            except InvalidParameter as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return values


def argv_overrides(argv: Sequence[str], specs: Sequence[ParamSpec], prog: str) -> list[Parameter]:
    """Plain ``--name value`` options (``--name``/``--no-name`` for bools) for every spec.

    Returns rclpy Parameter overrides for the options given (pass them to HevNode). Lets a
    node be run as ``replay_node --bag DIR --rate 50`` as well as with
    ``--ros-args -p bag:=DIR``; ROS arguments after ``--ros-args`` are ignored here. Explicit
    options win over ``-p`` and nodes.yaml. ``--help`` prints the options and exits 0.
    """
    from rclpy.utilities import remove_ros_args

    all_args = list(argv)
    non_ros = remove_ros_args(args=["prog", *all_args])[1:]
    parser = argparse.ArgumentParser(prog=prog)
    for spec in specs:
        flag = "--" + spec.name.replace("_", "-")
        if isinstance(spec.default, bool):
            parser.add_argument(
                flag,
                dest=spec.name,
                action=argparse.BooleanOptionalAction,
                default=None,
                help=spec.description,
            )
        elif isinstance(spec.default, list):
            parser.add_argument(
                flag, dest=spec.name, nargs="*", default=None, help=spec.description
            )
        else:
            kind: Callable[[str], Any] = type(spec.default)
            parser.add_argument(
                flag,
                dest=spec.name,
                type=kind,
                default=None,
                help=f"{spec.description} (default {spec.default!r})",
            )
    ns = parser.parse_args(non_ros)
    overrides = []
    for spec in specs:
        v = getattr(ns, spec.name)
        if v is not None:
            if (
                isinstance(spec.default, list)
                and spec.default
                and isinstance(spec.default[0], float)
            ):
                v = [float(x) for x in v]
            try:
                checked = spec.check(v, "command line")
            except InvalidParameter as exc:
                parser.error(str(exc))
            overrides.append(Parameter(spec.name, value=checked))
    return overrides


def parse_topic_counts(text: str, name: str = "wait_readers") -> list[tuple[str, int]]:
    """``"hev/demand:3,/clock:2"`` -> [("hev/demand", 3), ("/clock", 2)] (topic names as the
    node creates them: relative, or absolute); a malformed item raises
    :class:`InvalidParameter` naming the parameter ``name``."""
    out: list[tuple[str, int]] = []
    for item in (x.strip() for x in text.split(",")):
        if not item:
            continue
        topic, sep, count = item.rpartition(":")
        bad_name = not topic.strip("/") or any(c.isspace() or c in ":," for c in topic)
        if not sep or bad_name or not count.isdigit():
            raise InvalidParameter(f"{name}: expected 'topic:count', got {item!r}")
        out.append((topic, int(count)))
    return out


def parse_graph_topics(text: str, name: str = "topics") -> list[Any]:
    """``"/hev/beta,/hev/fuel"`` -> those ``topics.Topic``s; ``""`` -> every topic of
    ``topics.ALL_TOPICS``. An unknown name raises :class:`InvalidParameter` naming ``name``."""
    from hev_ecms_ros import topics

    names = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [n for n in names if n not in topics.BY_NAME]
    if unknown:
        raise InvalidParameter(f"{name}: unknown topic(s) {', '.join(unknown)}")
    return [topics.BY_NAME[n] for n in names] if names else list(topics.ALL_TOPICS)
