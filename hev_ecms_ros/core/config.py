"""Locating, loading and validating the YAML parameter files in ``config/``.

One place decides where configuration lives, so the core, the CLI and the nodes read the same
files: ``$HEV_ECMS_CONFIG_DIR`` if set, else the source tree's ``config/`` (editable install,
tests), else ``<prefix>/share/hev_ecms_ros/config`` (pip or colcon install).

One set of validators serves every loader (vehicle, predictor, study, ecms, scenario). Each
returns the checked value or raises ``ValueError`` naming ``section.key`` and the value:

* :func:`check_keys` unknown and missing keys; :func:`check_mapping` a section is a mapping;
* :func:`check_range` a finite number (``bool`` is not a number) within ``[lo, hi]``;
* :func:`check_int` an integer: YAML integers only. ``True`` and floats, even ``64.0``, are
  rejected (an integer written as ``64.0`` is a typo or a unit mix-up, never silently rounded);
* :func:`check_choice` one of a few strings; :func:`check_bool` ``true`` or ``false``;
* :func:`check_pair` ``[low, high]`` with low < high; :func:`check_table` a list of numbers
  (length, strictly increasing).
"""

from __future__ import annotations

import copy
import itertools
import math
import os
import sys
from collections.abc import Collection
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


_PARSED: dict[str, Any] = {}  # file text -> its parsed YAML (read-only: callers get a copy)
_PARSED_MAX = 32


def load_yaml(name_or_path: str | Path) -> dict[str, Any]:
    """Load a YAML mapping: a bare name (``"vehicle"``) resolves inside :func:`config_dir`.

    The file is read at every call; its parse is remembered by the text (the same text parses
    to the same mapping), so a run that loads the same files many times parses each once, and
    an edited file is parsed anew. Every call returns its own copy.
    """
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = config_dir() / f"{name_or_path}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    text = path.read_text(encoding="utf-8")
    if text not in _PARSED:
        if len(_PARSED) >= _PARSED_MAX:
            _PARSED.pop(next(iter(_PARSED)))
        _PARSED[text] = yaml.safe_load(text)
    data = copy.deepcopy(_PARSED[text])
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a YAML mapping at top level, got {type(data).__name__}")
    return data


def check_mapping(section: str, value: Any) -> dict[str, Any]:
    """``value`` if it is a mapping, else raise naming ``section``."""
    if not isinstance(value, dict):
        raise ValueError(f"{section}: expected a mapping, got {type(value).__name__}")
    return value


def check_keys(section: str, data: dict[str, Any], allowed: set[str]) -> None:
    """Reject unknown and missing keys with a message naming them."""
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ValueError(f"{section}: unknown key(s) {', '.join(unknown)}")
    missing = sorted(allowed - set(data))
    if missing:
        raise ValueError(f"{section}: missing key(s) {', '.join(missing)}")


def parse_finite(text: str, where: str) -> float:
    """A data file's cell ``text`` as a finite float, else a ValueError that starts with
    ``where`` (file, line, column) and says what the cell holds."""
    try:
        x = float(text)
    except ValueError:
        raise ValueError(f"{where}: not a number: {text.strip()!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{where}: must be finite, got {text.strip()!r}")
    return x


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
    if isinstance(value, bool):
        raise ValueError(f"{section}.{key}: expected a number, got {value!r}")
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


def check_int(
    section: str, key: str, value: Any, lo: int | None = None, hi: int | None = None
) -> int:
    """A YAML integer within ``[lo, hi]``: ``bool`` and floats (even ``64.0``) are rejected."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{section}.{key}: expected an integer, got {value!r}")
    if lo is not None and value < lo:
        raise ValueError(f"{section}.{key}: must be >= {lo}, got {value}")
    if hi is not None and value > hi:
        raise ValueError(f"{section}.{key}: must be <= {hi}, got {value}")
    return int(value)


def check_choice(section: str, key: str, value: Any, allowed: Collection[str]) -> str:
    """One of the strings ``allowed``."""
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{section}.{key}: must be one of {', '.join(allowed)}, got {value!r}")
    return value


def check_bool(section: str, key: str, value: Any) -> bool:
    """YAML ``true`` or ``false`` (not 0/1, not a string)."""
    if not isinstance(value, bool):
        raise ValueError(f"{section}.{key}: expected true or false, got {value!r}")
    return value


def check_pair(
    section: str, key: str, value: Any, lo: float | None = None, hi: float | None = None
) -> tuple[float, float]:
    """``[low, high]``, both within ``[lo, hi]``, with low < high."""
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ValueError(f"{section}.{key}: expected [low, high], got {value!r}")
    a = check_range(section, f"{key}[0]", value[0], lo, hi)
    b = check_range(section, f"{key}[1]", value[1], lo, hi)
    if not a < b:
        raise ValueError(f"{section}.{key}: low must be < high, got {value!r}")
    return a, b


def check_table(
    section: str,
    key: str,
    value: Any,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    increasing: bool = False,
    length: int | None = None,
) -> tuple[float, ...]:
    """A non-empty list of numbers in range; optionally of ``length`` and strictly increasing."""
    if not isinstance(value, list) or len(value) < 1:
        raise ValueError(f"{section}.{key}: expected a non-empty list of numbers, got {value!r}")
    out = tuple(
        check_range(section, f"{key}[{i}]", v, lo, hi, lo_open=lo_open) for i, v in enumerate(value)
    )
    if length is not None and len(out) != length:
        raise ValueError(f"{section}.{key}: expected {length} values, got {len(out)}")
    if increasing and any(b <= a for a, b in itertools.pairwise(out)):
        raise ValueError(f"{section}.{key}: values must be strictly increasing, got {list(out)}")
    return out
