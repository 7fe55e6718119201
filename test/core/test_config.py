"""The shared config validators: one rule per kind of value, messages naming key and value."""

from __future__ import annotations

import copy
import re
import shutil
from typing import Any

import pytest

from hev_ecms_ros.core.config import (
    check_bool,
    check_choice,
    check_int,
    check_keys,
    check_mapping,
    check_pair,
    check_range,
    check_table,
    config_dir,
    load_yaml,
)


@pytest.mark.parametrize("value", [64.0, 61.0, 2.5, True, False, "64", None, [3]])
def test_integers_are_yaml_integers_only(value: Any) -> None:
    with pytest.raises(ValueError, match=re.escape(f"sec.n: expected an integer, got {value!r}")):
        check_int("sec", "n", value, 0, 100)


def test_integer_range_and_type_of_the_result() -> None:
    assert check_int("sec", "n", 64, 0, 100) == 64
    assert type(check_int("sec", "n", 0, 0)) is int
    with pytest.raises(ValueError, match=re.escape("sec.n: must be >= 3, got 2")):
        check_int("sec", "n", 2, 3)
    with pytest.raises(ValueError, match=re.escape("sec.n: must be <= 10, got 11")):
        check_int("sec", "n", 11, None, 10)


@pytest.mark.parametrize(("value", "expected"), [(1, 1.0), (0.25, 0.25), ("1e-4", 1e-4)])
def test_numbers(value: Any, expected: float) -> None:
    # "1e-4" is what YAML 1.1 (PyYAML) reads for 1e-4 written without a dot: still a number
    assert check_range("sec", "x", value, 0.0, 1.0) == expected


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (True, "sec.x: expected a number, got True"),
        ("x", "sec.x: expected a number, got 'x'"),
        (None, "sec.x: expected a number, got None"),
        (float("nan"), "sec.x: must be finite, got nan"),
        (float("inf"), "sec.x: must be finite, got inf"),
        (-0.5, "sec.x: must be >= 0.0, got -0.5"),
        (1.5, "sec.x: must be <= 1.0, got 1.5"),
    ],
)
def test_bad_numbers_are_named(value: Any, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)):
        check_range("sec", "x", value, 0.0, 1.0)


def test_open_lower_bound() -> None:
    assert check_range("sec", "x", 1e-12, 0.0, lo_open=True) == 1e-12
    with pytest.raises(ValueError, match=re.escape("sec.x: must be > 0.0, got 0.0")):
        check_range("sec", "x", 0, 0.0, lo_open=True)


def test_choice_bool_mapping_and_keys() -> None:
    assert check_choice("sec", "mode", "use", ("use", "keep")) == "use"
    for bad in ("maybe", 1, None):
        with pytest.raises(
            ValueError, match=re.escape(f"sec.mode: must be one of use, keep, got {bad!r}")
        ):
            check_choice("sec", "mode", bad, ("use", "keep"))
    assert check_bool("sec", "on", False) is False
    for bad in (0, 1, "true"):
        with pytest.raises(
            ValueError, match=re.escape(f"sec.on: expected true or false, got {bad!r}")
        ):
            check_bool("sec", "on", bad)
    assert check_mapping("sec", {"a": 1}) == {"a": 1}
    with pytest.raises(ValueError, match="sec: expected a mapping, got list"):
        check_mapping("sec", [1])
    with pytest.raises(ValueError, match="sec: unknown key"):
        check_keys("sec", {"a": 1, "b": 2}, {"a"})
    with pytest.raises(ValueError, match="sec: missing key"):
        check_keys("sec", {}, {"a"})


def test_pairs() -> None:
    assert check_pair("sec", "b", [1, 3.5], 0.0) == (1.0, 3.5)
    with pytest.raises(ValueError, match=re.escape("sec.b: low must be < high, got [3, 3]")):
        check_pair("sec", "b", [3, 3], 0.0)
    with pytest.raises(ValueError, match=re.escape("sec.b: expected [low, high], got [1]")):
        check_pair("sec", "b", [1], 0.0)
    with pytest.raises(ValueError, match=re.escape("sec.b[1]: must be >= 0.0, got -1.0")):
        check_pair("sec", "b", [1, -1], 0.0)
    with pytest.raises(ValueError, match=re.escape("sec.b[0]: expected a number, got True")):
        check_pair("sec", "b", [True, 2], 0.0)


def test_tables() -> None:
    assert check_table("sec", "t", [0, 1, 2], 0, 5, increasing=True, length=3) == (0.0, 1.0, 2.0)
    cases = [
        ([], {}, "sec.t: expected a non-empty list of numbers, got []"),
        ((1, 2), {}, "sec.t: expected a non-empty list of numbers, got (1, 2)"),
        ([1, 7], {"hi": 5}, "sec.t[1]: must be <= 5, got 7.0"),
        ([1, 2], {"length": 3}, "sec.t: expected 3 values, got 2"),
        ([1, 1], {"increasing": True}, "sec.t: values must be strictly increasing, got [1.0, 1.0]"),
        ([0, 1], {"lo": 0, "lo_open": True}, "sec.t[0]: must be > 0, got 0.0"),
    ]
    for value, kwargs, message in cases:
        with pytest.raises(ValueError, match=re.escape(message)):
            check_table("sec", "t", value, **kwargs)


# --- every loader applies the integer rule ---------------------------------------------------
def _set(data: dict[str, Any], path: tuple[str, ...], value: Any) -> dict[str, Any]:
    out = copy.deepcopy(data)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


@pytest.mark.parametrize("value", [61.0, True])
@pytest.mark.parametrize(
    ("name", "path", "message"),
    [
        ("ecms", ("ecms", "n_candidates"), "ecms.n_candidates"),
        ("ecms", ("predictive", "base_seed"), "predictive.base_seed"),
        ("ecms", ("dp", "n_candidates"), "dp.n_candidates"),
        ("ecms", ("lookahead", "n_candidates"), "lookahead.n_candidates"),
        ("predictor", ("generation", "batch_size"), "generation.batch_size"),
        ("predictor", ("study", "generations"), "study.generations"),
        ("vehicle", ("battery", "cells_in_series"), "battery.cells_in_series"),
        ("scenario", ("database", "seed"), "scenario.database.seed"),
    ],
)
def test_every_loader_rejects_float_and_bool_integers(
    tmp_path: Any, name: str, path: tuple[str, ...], message: str, value: Any
) -> None:
    import yaml

    from hev_ecms_ros.core.cycle_predictor import load_predictor_params
    from hev_ecms_ros.core.ems import load_ecms_params
    from hev_ecms_ros.core.powertrain import load_vehicle_params
    from hev_ecms_ros.core.scenario import load_scenario_config
    from hev_ecms_ros.core.studies import load_study_params

    loaders = {
        "ecms": [load_ecms_params],
        "predictor": [load_predictor_params, load_study_params],
        "vehicle": [load_vehicle_params],
        "scenario": [load_scenario_config],
    }
    file = tmp_path / f"{name}.yaml"
    file.write_text(yaml.safe_dump(_set(load_yaml(name), path, value)), encoding="utf-8")
    if name == "vehicle":  # its data files resolve next to the yaml
        shutil.copytree(config_dir() / "data", tmp_path / "data")
    errors = []
    for load in loaders[name]:
        try:
            load(file)
        except ValueError as exc:
            errors.append(str(exc))
    expected = f"{message}: expected an integer, got {value!r}"
    assert any(expected in e for e in errors), errors


def test_load_yaml_returns_independent_copies_and_sees_every_edit(tmp_path: Any) -> None:
    # the parse is remembered by the file's text: a second load equals the first, a caller
    # that mutates its mapping does not change the next one, and an edit that keeps the size
    # and may keep the timestamp (same second) is still seen
    file = tmp_path / "x.yaml"
    file.write_text("a: {b: [1, 2]}\nc: 1.5\n", encoding="utf-8")
    first = load_yaml(file)
    assert first == {"a": {"b": [1, 2]}, "c": 1.5}
    first["a"]["b"].append(3)
    assert load_yaml(file) == {"a": {"b": [1, 2]}, "c": 1.5}
    file.write_text("a: {b: [1, 2]}\nc: 2.5\n", encoding="utf-8")
    assert load_yaml(file)["c"] == 2.5
    file.write_text("- 1\n", encoding="utf-8")
    with pytest.raises(ValueError, match="expected a YAML mapping"):
        load_yaml(file)
