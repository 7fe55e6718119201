"""Locating and loading the YAML parameter files in ``config/``.

One place decides where configuration lives, so the core, the CLI and the nodes read the same
files: ``$HEV_ECMS_CONFIG_DIR`` if set, else the source tree's ``config/`` (editable install,
tests), else ``<prefix>/share/hev_ecms_ros/config`` (pip or colcon install).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

import yaml

PACKAGE = "hev_ecms_ros"


def config_dir() -> Path:
    """Directory holding vehicle.yaml, predictor.yaml, ecms.yaml, scenario.yaml, nodes.yaml."""
    env = os.environ.get("HEV_ECMS_CONFIG_DIR")
    if env:
        path = Path(env)
        if not path.is_dir():
            raise FileNotFoundError(f"HEV_ECMS_CONFIG_DIR={env!r} is not a directory")
        return path
    source_tree = Path(__file__).resolve().parents[2] / "config"
    if source_tree.is_dir() and any(source_tree.glob("*.yaml")):
        return source_tree
    for prefix in [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]:
        if prefix:
            candidate = Path(prefix) / "share" / PACKAGE / "config"
            if candidate.is_dir() and any(candidate.glob("*.yaml")):
                return candidate
    raise FileNotFoundError(
        "cannot find the hev_ecms_ros config directory; set HEV_ECMS_CONFIG_DIR"
    )


def load_yaml(name_or_path: str | Path) -> dict[str, Any]:
    """Load a YAML mapping: a bare name (``"vehicle"``) resolves inside :func:`config_dir`."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = config_dir() / f"{name_or_path}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    with path.open(encoding="utf-8") as fh:
        data = yaml.safe_load(fh)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a YAML mapping at top level, got {type(data).__name__}")
    return data


def check_keys(section: str, data: dict[str, Any], allowed: set[str]) -> None:
    """Reject unknown and missing keys with a message naming them."""
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ValueError(f"{section}: unknown key(s) {', '.join(unknown)}")
    missing = sorted(allowed - set(data))
    if missing:
        raise ValueError(f"{section}: missing key(s) {', '.join(missing)}")


def check_range(
    section: str,
    key: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
) -> float:
    """Return ``value`` as float if finite and in range, else raise naming ``section.key``."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{section}.{key}: expected a number, got {value!r}") from None
    if x != x or x in (float("inf"), float("-inf")):
        raise ValueError(f"{section}.{key}: must be finite, got {value!r}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        op = ">" if lo_open else ">="
        raise ValueError(f"{section}.{key}: must be {op} {lo}, got {x}")
    if hi is not None and x > hi:
        raise ValueError(f"{section}.{key}: must be <= {hi}, got {x}")
    return x
